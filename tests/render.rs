//! Pixel checks of the frame renderers and their GPU/CPU agreement (the frame writer, the
//! recorder and `swarmcover plot`'s errors: tests/frame_writer.rs).
//!
//! Each pixel check runs once per renderer: `*_cpu` on the CPU renderer, `*_gpu` on whatever
//! adapter `GpuRenderer::open()` finds (lavapipe on CI). Without an adapter a GPU test reports
//! itself as ignored (tests/common/harness.rs), and fails when `SWARMCOVER_REQUIRE_GPU` is set.

mod common;

use glam::DVec2;
use swarmcover::render::colour::{self, agent_colour};
use swarmcover::render::{
    AgentView, Cells, ColourScale, CpuRenderer, GpuRenderer, RenderOptions, Scene, BLOCKED_LABEL,
    NO_LABEL,
};
use swarmcover::{Error, Frame, Grid, World};

fn frame(w: f64, h: f64, gw: u32, gh: u32) -> Frame {
    Frame::new(
        World::new(0.0, 0.0, w, h).unwrap(),
        Grid::new(gw, gh).unwrap(),
    )
    .unwrap()
}

fn quantise(c: [f32; 3]) -> [u8; 3] {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5).floor() as u8)
}

fn rgb(img: &image::RgbaImage, x: u32, y: u32) -> [u8; 3] {
    let p = img.get_pixel(x, y).0;
    [p[0], p[1], p[2]]
}

fn gpu() -> Option<GpuRenderer> {
    match GpuRenderer::open() {
        Ok(r) => {
            eprintln!("GPU renderer on {}", r.adapter());
            Some(r)
        }
        Err(Error::NoAdapter { .. }) => {
            // Reports the test as ignored (a failure under SWARMCOVER_REQUIRE_GPU).
            common::harness::skip_no_adapter("GPU renderer");
            None
        }
        Err(e) => panic!("GPU renderer failed to open: {e}"),
    }
}

/// A world of 8 x 6 m on a 64 x 48 picture: exactly 8 px per metre, no letterbox.
fn small_scene<'a>(
    fr: Frame,
    density: &'a [f32],
    labels: &'a [u32],
    agents: &'a [AgentView<'a>],
) -> Scene<'a> {
    Scene {
        frame: fr,
        cells: Cells::Host { density, labels },
        agents,
        time: 0.0,
        scale: ColourScale { min: 0.0, max: 1.0 },
        options: RenderOptions {
            width: 64,
            height: 48,
            tint: false,
            show_time: false,
        },
    }
}

/// Renders a scene to an image: the CPU or the GPU renderer.
type Render<'r> = &'r mut dyn FnMut(&Scene<'_>) -> image::RgbaImage;

fn cpu_render(scene: &Scene<'_>) -> image::RgbaImage {
    CpuRenderer::new().render(scene).unwrap()
}

/// Runs `check` with the CPU renderer.
fn on_cpu(check: fn(Render<'_>)) {
    check(&mut cpu_render)
}

/// Runs `check` with the GPU renderer, or skips without an adapter.
fn on_gpu(check: fn(Render<'_>)) {
    if let Some(mut g) = gpu() {
        check(&mut |scene: &Scene<'_>| g.render(scene).unwrap())
    }
}

fn triangle_sits_on_the_agent_and_points_along_its_heading(render: Render<'_>) {
    let fr = frame(8.0, 6.0, 8, 6);
    let density = vec![0.5f32; 48];
    let labels = vec![0u32; 48];
    let background = quantise(colour::viridis(0.5));
    for phi in [0.0, 0.5, std::f64::consts::FRAC_PI_2, 2.4, 3.1, -1.0, -2.2] {
        let agents = [AgentView {
            x: 3.5,
            y: 2.75,
            phi,
            target: None,
            trail: &[],
        }];
        // The agent's pixel position: x = 3.5 * 8, y = (6 - 2.75) * 8.
        let centre = DVec2::new(28.0, 26.0);
        let scene = small_scene(fr, &density, &labels, &agents);
        {
            let img = render(&scene);
            let heading = DVec2::new(phi.cos(), -phi.sin());
            let mut sum = DVec2::ZERO;
            let (mut n, mut ahead, mut behind) = (0.0, f64::MIN, f64::MAX);
            for (x, y, p) in img.enumerate_pixels() {
                let c = [p[0], p[1], p[2]];
                let changed = c.iter().zip(&background).any(|(a, b)| a.abs_diff(*b) > 8);
                if changed {
                    let q = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                    sum += q;
                    n += 1.0;
                    ahead = ahead.max((q - centre).dot(heading));
                    behind = behind.min((q - centre).dot(heading));
                }
            }
            let mean = sum / n;
            assert!(
                (mean - centre).length() < 1.0,
                "phi {phi}: drawn agent centred at {mean}, expected {centre}"
            );
            // Length 10 px: tip 6.7 px ahead of the centroid, base 3.3 px behind.
            assert!(
                ahead > 6.0 && behind > -5.0 && ahead > -behind + 2.0,
                "phi {phi}: extent along the heading {behind}..{ahead}"
            );
            let at = |d: f64| {
                let q = centre + heading * d;
                rgb(&img, q.x.floor() as u32, q.y.floor() as u32)
            };
            assert_ne!(at(5.0), background, "phi {phi}: nothing at the tip side");
            assert_eq!(at(-6.0), background, "phi {phi}: something behind the tail");
            assert_eq!(
                at(0.0),
                quantise(agent_colour(0)),
                "phi {phi}: the agent's own pixel is not its colour"
            );
        }
    }
}

/// The border rule, computed independently of the renderer: label under pixel (x, y) of a
/// picture showing the whole grid with no letterbox.
fn expected_border(lab: &dyn Fn(u32, u32) -> u32, w: u32, h: u32, x: u32, y: u32) -> bool {
    (x + 1 < w && lab(x + 1, y) != lab(x, y)) || (y + 1 < h && lab(x, y + 1) != lab(x, y))
}

fn borders_lie_exactly_where_labels_change(render: Render<'_>) {
    // Aligned: 8 x 8 px cells. Left half agent 0; right half agent 1 below row 3, 2 above.
    // Unaligned: a 5 x 3 grid of scattered labels on the same 64 x 48 picture.
    type LabelOf = fn(u32, u32) -> u32;
    let cases: [(u32, u32, LabelOf); 2] = [
        (8, 6, |i, j| {
            if i < 4 {
                0
            } else if j < 3 {
                1
            } else {
                2
            }
        }),
        (5, 3, |i, j| (i * 7 + j * 3) % 4 / 2),
    ];
    for (gw, gh, label_of) in cases {
        let fr = frame(8.0, 6.0, gw, gh);
        let density = vec![0.25f32; (gw * gh) as usize];
        let labels: Vec<u32> = (0..gh)
            .flat_map(|j| (0..gw).map(move |i| label_of(i, j)))
            .collect();
        let scene = small_scene(fr, &density, &labels, &[]);
        let base = quantise(colour::viridis(0.25));
        // Pixel centre to grid cell, independently: column (x + 0.5) / 64 * gw, row counted
        // from the bottom.
        let lab = |x: u32, y: u32| {
            let i = ((x as f64 + 0.5) / 64.0 * gw as f64).floor() as u32;
            let j = ((48.0 - (y as f64 + 0.5)) / 48.0 * gh as f64).floor() as u32;
            label_of(i, j)
        };
        {
            let img = &render(&scene);
            let mut count = 0;
            for y in 0..48 {
                for x in 0..64 {
                    let border = expected_border(&lab, 64, 48, x, y);
                    count += border as u32;
                    let c = rgb(img, x, y);
                    if border {
                        assert_ne!(c, base, "grid {gw}x{gh}: no border at ({x}, {y})");
                        assert!(c[0] > 180, "grid {gw}x{gh}: border at ({x}, {y}) not light");
                    } else {
                        assert_eq!(c, base, "grid {gw}x{gh}: stray mark at ({x}, {y})");
                    }
                }
            }
            if gw == 8 {
                // Column 31 (48 px) plus row 23 over the right half (32 px).
                assert_eq!(count, 80);
            }
        }
    }
}

/// Agent position, heading and target.
type Pose = (DVec2, f64, DVec2);

/// A busy scene: ring density, nearest-agent labels, five agents (to get trails and
/// targets), a wall of blocked cells (x 4.5..5.5 m, y below 6 m) and unreached cells beyond
/// 4.6 m of the centre; the test turns tint and clock on.
fn busy_scene_data() -> (Frame, Vec<f32>, Vec<u32>, Vec<Pose>) {
    let fr = frame(10.0, 10.0, 48, 40);
    let agents: Vec<Pose> = (0..5)
        .map(|k| {
            let a = k as f64 * 1.3;
            let p = DVec2::new(5.0 + 3.0 * a.cos(), 5.0 + 2.5 * a.sin());
            (
                p,
                a + 2.0,
                DVec2::new(5.0 + 2.0 * a.sin(), 5.0 + 2.0 * a.cos()),
            )
        })
        .collect();
    let mut density = Vec::new();
    let mut labels = Vec::new();
    for j in 0..fr.grid.height {
        for i in 0..fr.grid.width {
            let c = fr.cell_centre(i, j);
            let r = (c - DVec2::splat(5.0)).length();
            density.push((0.01 + (-(r - 3.0).powi(2) / 0.4).exp()) as f32);
            let k = (0..agents.len())
                .min_by(|&a, &b| {
                    (c - agents[a].0)
                        .length()
                        .total_cmp(&(c - agents[b].0).length())
                })
                .unwrap();
            labels.push(if (4.5..5.5).contains(&c.x) && c.y < 6.0 {
                BLOCKED_LABEL
            } else if r > 4.6 {
                NO_LABEL
            } else {
                k as u32
            });
        }
    }
    (fr, density, labels, agents)
}

fn gpu_and_cpu_renderers_agree() {
    let Some(mut gpu) = gpu() else { return };
    let mut cpu = CpuRenderer::new();
    // Sizes vary so buffers grow and are reused; 160 x 120 letterboxes the square world;
    // 40 x 30 has fewer pixels than the 48 x 40 grid has cells (the CPU renderer then
    // colours pixel by pixel instead of cell by cell).
    for (w, h) in [(64, 48), (160, 120), (64, 48), (97, 131), (40, 30)] {
        let (fr, density, labels, agents) = busy_scene_data();
        let trails: Vec<Vec<DVec2>> = agents
            .iter()
            .map(|(p, _, _)| {
                (0..30)
                    .map(|i| *p + DVec2::new(0.05 * i as f64, 0.04 * (i as f64 * 0.4).sin()))
                    .collect()
            })
            .collect();
        let views: Vec<AgentView> = agents
            .iter()
            .zip(&trails)
            .enumerate()
            .map(|(k, ((p, phi, t), trail))| AgentView {
                x: p.x,
                y: p.y,
                phi: if k == 4 { f64::NAN } else { *phi },
                target: Some(*t),
                trail,
            })
            .collect();
        let scene = Scene {
            frame: fr,
            cells: Cells::Host {
                density: &density,
                labels: &labels,
            },
            agents: &views,
            time: 12.34,
            scale: ColourScale::of(&density),
            options: RenderOptions {
                width: w,
                height: h,
                tint: true,
                show_time: true,
            },
        };
        let a = cpu.render(&scene).unwrap();
        let b = gpu.render(&scene).unwrap();
        assert_eq!(a.dimensions(), b.dimensions());
        let mut max = 0u8;
        let mut differing = 0usize;
        for (p, q) in a.pixels().zip(b.pixels()) {
            let d =
                p.0.iter()
                    .zip(&q.0)
                    .map(|(x, y)| x.abs_diff(*y))
                    .max()
                    .unwrap();
            max = max.max(d);
            differing += (d > 0) as usize;
        }
        let fraction = differing as f64 / (w * h) as f64;
        println!(
            "GPU vs CPU at {w}x{h}: max channel difference {max}, {differing} of {} pixels differ ({:.4} %)",
            w * h,
            100.0 * fraction
        );
        // Stated bound: at most 2 units per channel, on at most 0.5 % of the pixels.
        assert!(max <= 2, "max channel difference {max} > 2 at {w}x{h}");
        assert!(fraction <= 0.005, "{differing} pixels differ at {w}x{h}");
    }
}

fn clock_is_drawn_in_the_top_left_corner() {
    let fr = frame(8.0, 6.0, 8, 6);
    let density = vec![0.0f32; 48];
    let labels = vec![0u32; 48];
    let mut scene = small_scene(fr, &density, &labels, &[]);
    scene.options = RenderOptions::sized(120, 90);
    scene.time = 12.34;
    let img = CpuRenderer::new().render(&scene).unwrap();
    let white = |x0: u32, x1: u32, y0: u32, y1: u32| {
        (x0..x1)
            .flat_map(|x| (y0..y1).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0[..3] == [255, 255, 255])
            .count()
    };
    assert!(white(0, 80, 0, 16) > 30, "no clock text at the top left");
    assert_eq!(white(0, 120, 30, 90), 0, "white pixels outside the clock");
}

fn bad_scenes_are_refused() {
    let fr = frame(8.0, 6.0, 8, 6);
    let density = vec![0.0f32; 47];
    let labels = vec![0u32; 48];
    let scene = small_scene(fr, &density, &labels, &[]);
    let e = CpuRenderer::new().render(&scene).unwrap_err().to_string();
    assert!(e.contains("47 density values"), "{e}");
    let mut density = vec![0.0f32; 48];
    density[5] = f32::NAN;
    let scene = small_scene(fr, &density, &labels, &[]);
    let e = CpuRenderer::new().render(&scene).unwrap_err().to_string();
    assert!(e.contains("cell 5"), "{e}");
}

/// Distance of two colours (max channel difference).
fn dist(a: [u8; 3], b: [u8; 3]) -> u8 {
    a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap()
}

fn trail_fades_in_and_target_cross_is_joined_to_the_agent(render: Render<'_>) {
    let fr = frame(8.0, 6.0, 8, 6);
    let density = vec![0.0f32; 48];
    let labels = vec![0u32; 48];
    let background = quantise(colour::viridis(0.0));
    let red = quantise(agent_colour(0));
    // A straight trail along y = 1 m from x = 0.5 m (oldest) to 5.5 m (newest), the agent at
    // its end heading +x, its target at (6.5, 4.5) m.
    let trail: Vec<DVec2> = (0..=10)
        .map(|i| DVec2::new(0.5 + 0.5 * i as f64, 1.0))
        .collect();
    let agents = [AgentView {
        x: 6.0,
        y: 1.0,
        phi: 0.0,
        target: Some(DVec2::new(6.5, 4.5)),
        trail: &trail,
    }];
    let scene = small_scene(fr, &density, &labels, &agents);
    {
        let img = render(&scene);
        // The trail runs along picture row y = (6 - 1) * 8 = 40: pixel row 39/40 straddles it.
        let strength =
            |x: u32| dist(rgb(&img, x, 40), background).max(dist(rgb(&img, x, 39), background));
        let (old, mid, new) = (strength(6), strength(20), strength(38));
        assert!(
            old < mid && mid < new,
            "trail should fade in towards the agent: {old} {mid} {new}"
        );
        // The cross is centred on the target (52, 12) in the agent's colour.
        assert!(dist(rgb(&img, 52, 12), red) < 40, "no cross at the target");
        assert!(dist(rgb(&img, 55, 15), background) > 40, "no cross arm");
        // The line joins agent (48, 40) and target: its midpoint (50, 26) is marked.
        assert!(
            dist(rgb(&img, 50, 26), background) > 20,
            "no line to the target"
        );
        // Far from everything nothing is drawn.
        assert_eq!(rgb(&img, 20, 10), background);
    }
}

fn tint_blends_each_cell_towards_its_agent_colour() {
    let fr = frame(8.0, 6.0, 8, 6);
    let density = vec![0.5f32; 48];
    let labels: Vec<u32> = (0..48).map(|c| (c % 8 >= 4) as u32).collect();
    let mut scene = small_scene(fr, &density, &labels, &[]);
    scene.options.tint = true;
    let img = CpuRenderer::new().render(&scene).unwrap();
    let base = colour::viridis(0.5);
    for (x, k) in [(10, 0), (50, 1)] {
        let c = agent_colour(k);
        let expect: [f32; 3] = std::array::from_fn(|i| base[i] + (c[i] - base[i]) * 0.18);
        assert_eq!(rgb(&img, x, 20), quantise(expect), "cell of agent {k}");
    }
}

/// Blocked cells (left two columns of an 8 x 6 grid) are the flat dark colour and unreached
/// ones (right two columns) the flat pale one, whatever the density and tint under them; a
/// border lies where they meet owned cells, none between two blocked cells.
fn blocked_and_unreached_cells_are_flat(render: Render<'_>) {
    let fr = frame(8.0, 6.0, 8, 6);
    let labels: Vec<u32> = (0..6)
        .flat_map(|_| {
            (0..8).map(|i| match i {
                0 | 1 => BLOCKED_LABEL,
                6 | 7 => NO_LABEL,
                _ => 0,
            })
        })
        .collect();
    // A density rising to the right, so a heat-mapped cell would differ column by column.
    let density: Vec<f32> = (0..48).map(|c| (c % 8) as f32 / 7.0).collect();
    let mut scene = small_scene(fr, &density, &labels, &[]);
    scene.options.tint = true;
    let img = render(&scene);
    // Cells are 8 x 8 px; row 20 is inside a cell row (no border below it).
    let (y, cell) = (20, |i: u32| i * 8 + 3);
    for i in [0, 1] {
        assert_eq!(rgb(&img, cell(i), y), colour::BLOCKED, "blocked column {i}");
    }
    for i in [6, 7] {
        assert_eq!(
            rgb(&img, cell(i), y),
            colour::UNREACHED,
            "unreached column {i}"
        );
    }
    // The last pixel of blocked column 0 (no border: column 1 is blocked too) and of
    // blocked column 1 (a border: column 2 is owned).
    assert_eq!(rgb(&img, 7, y), colour::BLOCKED);
    let wall_edge = rgb(&img, 15, y);
    assert!(
        wall_edge
            .iter()
            .zip(colour::BLOCKED)
            .all(|(&e, b)| e > b + 40),
        "no light border at the wall's edge: {wall_edge:?}"
    );
    // Owned cells keep the heat map: columns 2 and 5 differ and neither is flat.
    let (a, b) = (rgb(&img, cell(2), y), rgb(&img, cell(5), y));
    assert_ne!(a, b);
    for c in [a, b] {
        assert!(c != colour::BLOCKED && c != colour::UNREACHED);
    }
    // The owned cell's last pixel before the unreached column is a border.
    assert_ne!(rgb(&img, 47, y), b);
}

fn blocked_cpu() {
    on_cpu(blocked_and_unreached_cells_are_flat)
}

fn blocked_gpu() {
    on_gpu(blocked_and_unreached_cells_are_flat)
}

fn triangle_cpu() {
    on_cpu(triangle_sits_on_the_agent_and_points_along_its_heading)
}

fn triangle_gpu() {
    on_gpu(triangle_sits_on_the_agent_and_points_along_its_heading)
}

fn borders_cpu() {
    on_cpu(borders_lie_exactly_where_labels_change)
}

fn borders_gpu() {
    on_gpu(borders_lie_exactly_where_labels_change)
}

fn trail_and_target_cpu() {
    on_cpu(trail_fades_in_and_target_cross_is_joined_to_the_agent)
}

fn trail_and_target_gpu() {
    on_gpu(trail_fades_in_and_target_cross_is_joined_to_the_agent)
}

harness_main!(
    blocked_cpu,
    blocked_gpu,
    triangle_cpu,
    triangle_gpu,
    borders_cpu,
    borders_gpu,
    trail_and_target_cpu,
    trail_and_target_gpu,
    gpu_and_cpu_renderers_agree,
    clock_is_drawn_in_the_top_left_corner,
    bad_scenes_are_refused,
    tint_blends_each_cell_towards_its_agent_colour,
);
