//! Bit-for-bit checks of the row kernels and shortcuts against the pointwise values.

use super::rows::*;
use super::*;
use crate::world::{Frame, Grid, World};
use glam::DVec2;

fn uniform(seed: &mut u64) -> f64 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 7;
    *seed ^= *seed << 17;
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

/// The row loops skip `exp` outside each ring's band and evaluate mirror-symmetric rows
/// by halves; neither may change a single bit against the pointwise values. Random
/// rings, narrow to wide, with and without floor, centred (mirrored rows) or not,
/// inside the world or outside, after another term or first.
#[test]
fn ring_shortcuts_equal_pointwise_values_bit_for_bit() {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut mirrored_cases = 0;
    for case in 0..400 {
        let u = |s: &mut u64| uniform(s);
        let w = [16, 32, 64, 256, 7, 33, 100][case % 7];
        let h = 1 + (u(&mut seed) * 12.0) as u32;
        let centred = case % 2 == 0;
        let world = if centred {
            World::new(0.0, 0.0, 10.0, 10.0).unwrap()
        } else {
            let x0 = -3.0 + 6.0 * u(&mut seed);
            World::new(x0, -1.0, x0 + 0.5 + 20.0 * u(&mut seed), 4.0).unwrap()
        };
        let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
        let centre = if centred {
            DVec2::new(5.0, 10.0 * u(&mut seed))
        } else {
            DVec2::new(-10.0 + 30.0 * u(&mut seed), -5.0 + 14.0 * u(&mut seed))
        };
        let ring = Ring {
            centre,
            radius: Radius::Fixed(8.0 * u(&mut seed)),
            sigma2: 10f64.powf(-3.0 + 4.0 * u(&mut seed)),
            peak: [0.0, 1.0, 10f64.powf(-3.0 + 6.0 * u(&mut seed))][case % 3],
            floor: [0.0, 1e-3, 10f64.powf(-8.0 + 8.0 * u(&mut seed)), 5.0][case % 4],
        };
        let mut terms = vec![Term::always(Shape::Ring(ring))];
        if case % 5 == 0 {
            terms.insert(
                0,
                Term::always(Shape::Gaussian(Gaussian::isotropic(centre, 2.0, 1.0))),
            );
        }
        let d = Density::new(terms).unwrap();
        let r = d.at(0.0);
        let dx = frame.cell_size().x;
        let ex = |i: usize| frame.world.x0 + ((i as i32) as f64 + 0.5) * dx - centre.x;
        mirrored_cases += usize::from(is_mirrored(w as usize, ex));
        let grid = r.sample_grid(&frame);
        let mut row = vec![0.0; w as usize];
        for j in 0..h {
            let y = frame.world.y0 + (j as f64 + 0.5) * frame.cell_size().y;
            r.fill_row_portable(frame.world.x0, dx, y, &mut row);
            for i in 0..w {
                let v = r.value(frame.cell_centre(i, j));
                let k = (j * w + i) as usize;
                assert_eq!(
                    grid[k].to_bits(),
                    v.to_bits(),
                    "case {case}, cell ({i}, {j})"
                );
                assert_eq!(
                    row[i as usize].to_bits(),
                    v.to_bits(),
                    "case {case}, portable"
                );
            }
        }
    }
    // The power-of-two widths of a 10 m world centred at 5 m are exactly symmetric.
    assert!(mirrored_cases >= 100, "{mirrored_cases} mirrored cases");
}

/// `same_rows` may only claim rows whose samples are bit-identical; for densities
/// centred in the world it finds the mirror pairs.
#[test]
fn same_rows_means_bit_identical_rows() {
    let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
    let mut seed = 0x853c_49e6_748f_ea9bu64;
    let mut paired = 0;
    for case in 0..60 {
        let h = [64u32, 100, 33, 256][case % 4];
        let frame = Frame::new(world, Grid::new(48, h).unwrap()).unwrap();
        let cy = if case % 3 == 0 {
            5.0
        } else {
            10.0 * uniform(&mut seed)
        };
        let ring = Shape::Ring(Ring {
            centre: DVec2::new(3.0, cy),
            radius: Radius::Fixed(4.0 * uniform(&mut seed)),
            sigma2: 0.05 + uniform(&mut seed),
            peak: 1.0,
            floor: 1e-3,
        });
        let sxy = if case % 2 == 0 { 0.0 } else { 0.3 };
        let gauss = Shape::Gaussian(Gaussian {
            mean: DVec2::new(7.0, cy),
            cov: [1.0, sxy, 2.0],
            weight: 1.0,
        });
        let d = Density::new(vec![Term::always(ring), Term::always(gauss)]).unwrap();
        let r = d.at(0.0);
        let dy = frame.cell_size().y;
        let y = |j: u32| (j as f64 + 0.5) * dy;
        let (mut a, mut b) = (vec![0.0; 48], vec![0.0; 48]);
        for j in 0..h {
            let m = h - 1 - j;
            if r.same_rows(y(j), y(m)) {
                paired += usize::from(j != m);
                r.fill_row(0.0, frame.cell_size().x, y(j), &mut a);
                r.fill_row(0.0, frame.cell_size().x, y(m), &mut b);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "case {case}: rows {j} and {m}");
            }
        }
    }
    assert!(paired >= 200, "{paired} mirror pairs found");
}

#[test]
fn mirror_check_needs_exact_symmetry() {
    let ex = |c: f64| move |i: usize| ((i as f64) + 0.5) * (10.0 / 256.0) - c;
    assert!(is_mirrored(256, ex(5.0)));
    assert!(!is_mirrored(256, ex(5.01)));
    assert!(!is_mirrored(1, ex(0.5 * 10.0 / 256.0)));
}

#[test]
fn row_evaluation_equals_pointwise_values_bit_for_bit() {
    let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
    let frame = Frame::new(world, Grid::new(37, 23).unwrap()).unwrap();
    let img =
        ImageField::from_luminance(3, 2, vec![0.1, 0.5, 0.9, 0.3, 0.0, 1.0], 2.0, world).unwrap();
    let d = Density::new(vec![
        Term::always(Shape::Uniform(0.25)),
        Term::always(Shape::Ring(Ring {
            centre: DVec2::new(5.0, 5.0),
            radius: Radius::Fixed(3.0),
            sigma2: 0.05,
            peak: 1.0,
            floor: 1e-3,
        })),
        Term::always(Shape::Gaussian(Gaussian {
            mean: DVec2::new(3.0, 4.0),
            cov: [1.5, 0.6, 0.8],
            weight: 2.0,
        })),
        Term::always(Shape::Image(img)),
    ])
    .unwrap();
    let r = d.at(0.0);
    let grid = r.sample_grid(&frame);
    let mut sums = crate::integrals::rows::RowSums::empty();
    let mut psi = Vec::new();
    sums.sample(&r, &frame, &mut psi);
    // The recorder's serial f32 grid, into reused buffers of other sizes.
    let (mut psi32, mut row) = (vec![7.0f32; 5], vec![1.0; 99]);
    r.sample_grid_f32_into(&frame, &mut psi32, &mut row);
    assert_eq!(psi32.len(), 37 * 23);
    for j in 0..23u32 {
        for i in 0..37u32 {
            let v = r.value(frame.cell_centre(i, j));
            let k = (j * 37 + i) as usize;
            assert_eq!(grid[k].to_bits(), v.to_bits(), "cell ({i}, {j})");
            assert_eq!(psi[k].to_bits(), v.to_bits(), "cell ({i}, {j})");
            assert_eq!(psi32[k].to_bits(), (v as f32).to_bits(), "cell ({i}, {j})");
        }
    }
}
