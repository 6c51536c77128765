//! Degenerate swarm shapes for tests and benchmarks (shared by `#[path]`, so the benchmark
//! times exactly what the tests check): every shape that once made a labeller fall off a
//! cliff or could, beside uniform random agents for comparison.
#![allow(dead_code)]

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarmcover::World;

/// How the agents lie.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// Uniform over the world.
    Random,
    /// All at one point.
    Coincident,
    /// A Gaussian cluster of standard deviation 1e-4 of the world: far below a cell.
    Cluster,
    /// Four clusters of standard deviation 1e-3 of the world, one per quadrant.
    Clusters,
    /// On one horizontal line.
    Collinear,
    /// On the diagonal.
    Diagonal,
    /// On a circle (the paper's ring), where cells near the centre are nearly equidistant.
    Ring,
    /// On a square lattice aligned with the grid's cell centres (exact distance ties).
    Lattice,
    /// A uniform patch outside the world, so every cell is far from all agents.
    Outside,
}

impl Shape {
    /// Every shape.
    pub const ALL: [Shape; 9] = [
        Shape::Random,
        Shape::Coincident,
        Shape::Cluster,
        Shape::Clusters,
        Shape::Collinear,
        Shape::Diagonal,
        Shape::Ring,
        Shape::Lattice,
        Shape::Outside,
    ];

    /// A short name for ids and messages.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Random => "random",
            Shape::Coincident => "coincident",
            Shape::Cluster => "cluster",
            Shape::Clusters => "clusters",
            Shape::Collinear => "collinear",
            Shape::Diagonal => "diagonal",
            Shape::Ring => "ring",
            Shape::Lattice => "lattice",
            Shape::Outside => "outside",
        }
    }

    /// `n` agents of this shape over `world`, whose grid is `side` cells on its x side
    /// (for the lattice), from `seed`.
    pub fn positions(self, n: usize, world: &World, side: u32, seed: u64) -> Vec<DVec2> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (world.width(), world.height());
        let c = world.centre();
        (0..n)
            .map(|k| match self {
                Shape::Random => DVec2::new(
                    world.x0 + w * rng.random::<f64>(),
                    world.y0 + h * rng.random::<f64>(),
                ),
                Shape::Coincident => DVec2::new(world.x0 + 0.33 * w, world.y0 + 0.44 * h),
                Shape::Cluster => {
                    c + DVec2::new(normal(&mut rng) * 1e-4 * w, normal(&mut rng) * 1e-4 * h)
                }
                Shape::Clusters => {
                    let q = DVec2::new(
                        if k % 2 == 0 { 0.2 } else { 0.8 },
                        if k % 4 < 2 { 0.2 } else { 0.8 },
                    );
                    DVec2::new(
                        world.x0 + w * (q.x + 1e-3 * normal(&mut rng)),
                        world.y0 + h * (q.y + 1e-3 * normal(&mut rng)),
                    )
                }
                Shape::Collinear => DVec2::new(world.x0 + w * rng.random::<f64>(), c.y),
                Shape::Diagonal => {
                    let t: f64 = rng.random();
                    DVec2::new(world.x0 + w * t, world.y0 + h * t)
                }
                Shape::Ring => {
                    let a = std::f64::consts::TAU * rng.random::<f64>();
                    c + 0.35 * w.min(h) * DVec2::new(a.cos(), a.sin())
                }
                Shape::Lattice => {
                    // Every other cell centre along x, rows filled in order.
                    let d = w / side as f64;
                    let per_row = side.div_ceil(2) as usize;
                    let (i, j) = ((k % per_row) * 2, k / per_row);
                    DVec2::new(
                        world.x0 + (i as f64 + 0.5) * d,
                        world.y0 + ((j % side as usize) as f64 + 0.5) * d,
                    )
                }
                Shape::Outside => DVec2::new(
                    world.x1 + w * (2.0 + rng.random::<f64>()),
                    world.y1 + h * (1.0 + rng.random::<f64>()),
                ),
            })
            .collect()
    }
}

/// A standard normal number (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}
