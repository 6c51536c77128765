//! Host memory: what a grid needs, what the machine offers, and a refusal up front.
//!
//! A 16384^2 grid under a 3 GB limit used to abort with an allocation failure and a
//! backtrace halfway through a step. [`Engine::new`](crate::Engine::new) now estimates the
//! bytes its backend will hold per cell ([`engine_bytes`]) and refuses with
//! [`Error::OutOfMemory`], naming the need and what is available, before allocating anything.
//! With obstacles the geodesic step's per-cell state is added ([`GEODESIC_BYTES_PER_CELL`],
//! [`crate::EngineConfig::host_bytes`]).
//!
//! Available memory is the smallest of: `MemAvailable` in `/proc/meminfo`, the cgroup v2
//! limit `/sys/fs/cgroup/memory.max` less `memory.current` (when a limit is set), and the
//! environment variable `SWARMCOVER_MEMORY_LIMIT` (bytes, or with a `K`, `M`, `G` or `T`
//! suffix, powers of 1024), which lets a user cap a run and the tests exercise the refusal
//! without allocating gigabytes. Where none can be read, nothing is refused.

use crate::error::{Error, Result};

/// The environment variable that caps the memory swarmcover plans to use.
pub const LIMIT_ENV: &str = "SWARMCOVER_MEMORY_LIMIT";

/// Bytes per grid cell the CPU backend holds at most: the density samples (8), their row
/// prefix sums (24), the label grid (4), its read-back copy (4) and neighbour pairs before
/// de-duplication (up to two per cell, 16).
pub const CPU_BYTES_PER_CELL: u64 = 8 + 24 + 4 + 4 + 16;

/// Bytes per grid cell the GPU backend holds on the host: the read-back label grid (4)
/// and the f32 density samples for rendering (4).
pub const GPU_HOST_BYTES_PER_CELL: u64 = 8;

/// Bytes per grid cell the geodesic step adds when the world has obstacles (CPU, host):
/// the propagation's state of every cell (56: distance 8, owner 4 and its padding 4,
/// anchor 16, path length 8, first bend 16; `labels::geodesic`), its heap (24 per entry:
/// distance bits 8, owner 4 and padding 4, cell index 8; every reached cell is pushed at
/// least once), the labels, distances and first bends it hands back (4 + 8 + 16) and the two
/// masks (blocked, and grown for motion: 1 each; `engine::geo`). The steering targets'
/// single-source propagations need the state and heap again, one agent at a time, while the
/// step's labels, distances and bends are held: the same sum.
pub const GEODESIC_BYTES_PER_CELL: u64 = 56 + 24 + (4 + 8 + 16) + 2;

/// The extra host bytes of the geodesic step over `cells` grid cells
/// ([`GEODESIC_BYTES_PER_CELL`] each), added to [`engine_bytes`] when there are obstacles.
pub fn geodesic_bytes(cells: usize) -> u64 {
    (cells as u64).saturating_mul(GEODESIC_BYTES_PER_CELL)
}

/// The host bytes an engine over `cells` grid cells needs on the CPU backend (`cpu`) or
/// the GPU backend's host side, plus a fixed allowance for the program itself.
pub fn engine_bytes(cells: usize, cpu: bool) -> u64 {
    let per_cell = if cpu {
        CPU_BYTES_PER_CELL
    } else {
        GPU_HOST_BYTES_PER_CELL
    };
    (cells as u64).saturating_mul(per_cell) + (64 << 20)
}

/// The available memory in bytes and where the figure comes from, or `None` where no
/// source can be read.
pub fn available() -> Option<(u64, String)> {
    let mut best: Option<(u64, String)> = None;
    let mut offer = |bytes: u64, source: String| {
        if best.as_ref().is_none_or(|(b, _)| bytes < *b) {
            best = Some((bytes, source));
        }
    };
    if let Some(v) = std::env::var_os(LIMIT_ENV) {
        if let Some(bytes) = v.to_str().and_then(parse_bytes) {
            offer(bytes, format!("{LIMIT_ENV}={}", v.to_string_lossy()));
        }
    }
    if let Some(kb) = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        t.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    }) {
        offer(kb * 1024, "MemAvailable in /proc/meminfo".into());
    }
    let read = |p: &str| std::fs::read_to_string(p).ok();
    if let Some(max) = read("/sys/fs/cgroup/memory.max").and_then(|t| t.trim().parse::<u64>().ok())
    {
        let used = read("/sys/fs/cgroup/memory.current")
            .and_then(|t| t.trim().parse::<u64>().ok())
            .unwrap_or(0);
        offer(
            max.saturating_sub(used),
            "the cgroup limit /sys/fs/cgroup/memory.max less memory.current".into(),
        );
    }
    best
}

/// Parses `123`, `512M`, `3G`, `1.5G` (powers of 1024) into bytes.
fn parse_bytes(s: &str) -> Option<u64> {
    let s = s.trim();
    let (number, unit) = match s.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&s[..i], c.to_ascii_uppercase()),
        _ => (s, 'B'),
    };
    let scale = match unit {
        'B' => 1u64,
        'K' => 1 << 10,
        'M' => 1 << 20,
        'G' => 1 << 30,
        'T' => 1 << 40,
        _ => return None,
    };
    let v: f64 = number.trim().parse().ok()?;
    (v.is_finite() && v >= 0.0).then_some((v * scale as f64) as u64)
}

/// Refuses `needed` bytes for `what` when more than the available memory.
pub fn check(what: &str, needed: u64) -> Result<()> {
    match available() {
        Some((available, source)) if needed > available => Err(Error::OutOfMemory {
            what: what.to_string(),
            needed,
            available,
            origin: source,
        }),
        _ => Ok(()),
    }
}

/// Reserves room for `len` elements in `v` (beyond its length) without aborting: the
/// allocator's refusal becomes [`Error::AllocationRefused`] naming `what`, so a grid that passed
/// the estimate of [`check`] but still does not fit (another process took the memory, an
/// overcommit limit) is a clear error instead of an abort with a backtrace.
pub fn try_reserve<T>(v: &mut Vec<T>, len: usize, what: &str) -> Result<()> {
    let needed = (len as u64).saturating_mul(std::mem::size_of::<T>() as u64);
    v.try_reserve_exact(len.saturating_sub(v.len()))
        .map_err(|e| Error::AllocationRefused {
            what: what.to_string(),
            needed,
            reason: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_reservation_is_an_error_naming_the_buffer() {
        let mut v: Vec<[f64; 3]> = Vec::new();
        let err = try_reserve(&mut v, usize::MAX / 8, "the test's grid").unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, Error::AllocationRefused { .. }), "{msg}");
        assert!(msg.contains("the test's grid"), "{msg}");
        assert!(v.capacity() == 0);
        // A reservation that fits is kept, so later resizes do not allocate.
        try_reserve(&mut v, 1000, "a small grid").unwrap();
        assert!(v.capacity() >= 1000);
    }

    #[test]
    fn byte_sizes_parse() {
        assert_eq!(parse_bytes("123"), Some(123));
        assert_eq!(parse_bytes("3G"), Some(3 << 30));
        assert_eq!(parse_bytes("1.5k"), Some(1536));
        assert_eq!(parse_bytes("512 M"), Some(512 << 20));
        assert_eq!(parse_bytes("lots"), None);
        assert_eq!(parse_bytes("-1G"), None);
    }

    #[test]
    fn obstacles_add_the_geodesic_state_to_the_estimate() {
        use crate::obstacles::Obstacles;
        use crate::{EngineConfig, Grid, World};
        let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
        let grid = Grid::new(300, 200).unwrap();
        let free = EngineConfig::new(world, grid).backend(crate::Backend::Cpu);
        let wall = Obstacles::parse("rect:x0=4.6,y0=0,x1=5.4,y1=6", &world).unwrap();
        let walled = free.clone().obstacles(Some(wall));
        assert_eq!(free.host_bytes(), engine_bytes(60_000, true));
        assert_eq!(
            walled.host_bytes() - free.host_bytes(),
            60_000 * GEODESIC_BYTES_PER_CELL
        );
        // A range alone keeps the obstacle-free labels (cut to the range): nothing added.
        assert_eq!(
            free.clone().range(Some(3.0)).host_bytes(),
            free.host_bytes()
        );
    }

    #[test]
    fn a_16384_squared_cpu_grid_needs_gigabytes() {
        let bytes = engine_bytes(16384 * 16384, true);
        assert!(bytes > 14 << 30 && bytes < 16 << 30, "{bytes}");
    }
}
