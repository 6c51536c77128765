//! Grid traffic of one GPU step, tallied as the passes are recorded: each pass over the
//! whole grid (a dispatch or a clear), and the bytes of per-cell buffers (4 bytes a cell)
//! the passes read and write, counting each per-cell buffer a shader touches once per cell
//! it visits (the flood's neighbour taps and the tree are not counted). A model of the
//! step's grid memory traffic, not a measurement: it makes a fused pass visible in
//! `bench --json` and lets tests pin what each plan touches.

/// Per-cell buffers (4 bytes a cell) each pass reads or writes.
pub mod buffers {
    /// The density evaluation: writes Psi.
    pub const DENSITY: u64 = 1;
    /// The flood's bin-head clear.
    pub const CLEAR_HEADS: u64 = 1;
    /// The flood's cold init: reads the bin heads, writes labels.
    pub const FLOOD_INIT: u64 = 2;
    /// The warm init: reads the bin heads and the previous labels, writes labels.
    pub const FLOOD_INIT_WARM: u64 = 3;
    /// A flood step: reads one label grid, writes the other.
    pub const FLOOD_STEP: u64 = 2;
    /// A flood step that walks bins: also reads the bin heads.
    pub const FLOOD_STEP_BINS: u64 = 3;
    /// The tree query: reads the hint grid, writes labels.
    pub const CERTIFY: u64 = 2;
    /// Brute force: writes labels.
    pub const BRUTE: u64 = 1;
    /// What fusing the reduction adds to the tree query or brute force: reads Psi.
    pub const FUSED_REDUCTION: u64 = 1;
    /// What fusing the reduction and the density's evaluation adds to the tree query or
    /// brute force: writes Psi (for the queued cells, frames and a static density's later
    /// steps), which the density pass then does not write nor this pass read.
    pub const FUSED_DENSITY: u64 = 1;
    /// The separate reduction pass: reads Psi and labels.
    pub const INTEGRALS: u64 = 2;
    /// The neighbour pass: reads labels.
    pub const NEIGHBOURS: u64 = 1;
    /// The exact pass, per queued cell: reads its queue slot and hint, writes its label.
    pub const EXACT_QUERY: u64 = 3;
    /// The fallback, per queued cell: reads its queue slot, writes its label.
    pub const OVERFLOW: u64 = 2;
    /// The fused reduction of a queued cell: reads its queue slot, label and Psi.
    pub const QUEUED_MOMENTS: u64 = 3;
}

/// Grid passes and bytes, summed over a step's passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GridTraffic {
    /// Passes over the whole grid.
    pub passes: u64,
    /// Bytes of per-cell buffers read and written.
    pub bytes: u64,
}

impl GridTraffic {
    /// Adds a pass over all `cells` touching `buffers` per-cell buffers.
    pub fn pass(&mut self, cells: u64, buffers: u64) {
        self.passes += 1;
        self.visit(cells, buffers);
    }

    /// Adds `cells` visits touching `buffers` per-cell buffers each (a pass over queued
    /// cells, not over the whole grid).
    pub fn visit(&mut self, cells: u64, buffers: u64) {
        self.bytes += 4 * cells * buffers;
    }

    /// Both tallies added.
    pub fn plus(self, other: GridTraffic) -> GridTraffic {
        GridTraffic {
            passes: self.passes + other.passes,
            bytes: self.bytes + other.bytes,
        }
    }
}
