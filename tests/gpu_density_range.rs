//! Densities of any finite magnitude integrate on the GPU to the CPU's answer within the
//! stated tolerance (README, "Exact, order-independent reduction"): the terms are prescaled by
//! a power of two before the f32 evaluation, so 1e-300 and 1e300 are quantised alike; a
//! density whose integral overflows f64 is refused with a typed error.

mod common;

use common::*;
use swarmcover::{Density, Error, Grid, LabelMethod};

/// GPU and CPU per-agent results for `spec`: mass to `tol` relative plus half a quantum
/// (`bound * 2^-31 * dA`) per cell, centroid to 100 `tol` cell widths, cost to 10 `tol`.
/// `tol` covers the f32 evaluation of the terms (exact for uniform terms; about 1e-6
/// relative for Gaussians and rings, more in their far tails), the rest is the reduction's
/// own tolerance.
fn compare(spec: &str, tol: f64) {
    let world = world10();
    let grid = Grid::new(64, 48).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
        return;
    };
    let mut cpu = cpu_engine(world, grid);
    let density = Density::parse(spec, &world).unwrap();
    let bound = density.at(0.0).bound();
    let positions = random_positions(&mut rng(41), &world, 40);
    let g = gpu.integrate(&density, 0.0, &positions).unwrap();
    let c = cpu.integrate(&density, 0.0, &positions).unwrap();
    let cell = 10.0 / 64.0_f64.max(48.0);
    let area = world.width() * world.height() / grid.cells() as f64;
    for (k, (a, b)) in g.agents.iter().zip(&c.agents).enumerate() {
        assert_eq!(a.cells, b.cells, "{spec}: agent {k} cells");
        let rounding = 0.5 * a.cells as f64 * area * bound * 2f64.powi(-31);
        assert!(
            (a.mass - b.mass).abs() <= tol * b.mass + rounding,
            "{spec}: agent {k} mass GPU {:e} vs CPU {:e}",
            a.mass,
            b.mass
        );
        if b.mass > 1e3 * rounding {
            let off = (a.centroid - b.centroid).abs().max_element();
            assert!(
                off <= 100.0 * tol * cell,
                "{spec}: agent {k} centroid off by {off:e} m"
            );
            assert!(
                rel(a.cost, b.cost) <= 10.0 * tol,
                "{spec}: agent {k} cost {:e} vs {:e}",
                a.cost,
                b.cost
            );
        }
    }
    assert!(rel(g.total_mass, c.total_mass) <= tol, "{spec}: total");
}

fn uniform_densities_of_every_magnitude_integrate_alike() {
    for value in ["1e-300", "1e-30", "1", "1e30", "1e55", "1e300"] {
        compare(&format!("uniform:value={value}"), 1e-6);
    }
}

fn mixtures_with_a_huge_dynamic_range_integrate_alike() {
    for spec in [
        "ring:cx=5,cy=5,r=3,sigma2=0.5,peak=1e45,floor=1e-45",
        "gauss:cx=3,cy=4,sigma2=0.7,w=1e-250 + uniform:value=1e-262",
        "uniform:value=1e300 + gauss:cx=6,cy=6,sigma2=1,w=1e299",
        "gauss:cx=2,cy=8,sigma2=0.3,w=1e-300",
    ] {
        compare(spec, 1e-5);
    }
}

fn a_density_whose_integral_overflows_is_refused() {
    let world = world10();
    let grid = Grid::new(32, 32).unwrap();
    let Some(mut gpu) = gpu_engine(world, grid, LabelMethod::Auto) else {
        return;
    };
    let density = Density::parse("uniform:value=1e308", &world).unwrap();
    let positions = random_positions(&mut rng(1), &world, 3);
    // The engine's input checks refuse it before the GPU runs (the same refusal as on the
    // CPU backend); the GPU's own overflow check stands behind them.
    match gpu.integrate(&density, 0.0, &positions) {
        Err(Error::InvalidDensity(m)) => assert!(m.contains("beyond the largest f64"), "{m}"),
        Err(Error::BeyondGpuRange(m)) => assert!(m.contains("too large"), "{m}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

harness_main!(
    uniform_densities_of_every_magnitude_integrate_alike,
    mixtures_with_a_huge_dynamic_range_integrate_alike,
    a_density_whose_integral_overflows_is_refused,
);
