//! What the criterion benches share (included as `mod common;`: a folder, so that Cargo does
//! not take it for a bench of its own).

use glam::DVec2;
use swarmcover::World;

/// An endless seeded stream of points uniform in `world` (xorshift64, the same stream on
/// every machine and in every bench, so their inputs can be compared).
pub fn uniform_points(world: &World) -> impl Iterator<Item = DVec2> + '_ {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    std::iter::repeat_with(move || {
        let (u, v) = (next(), next());
        DVec2::new(world.x0 + world.width() * u, world.y0 + world.height() * v)
    })
}
