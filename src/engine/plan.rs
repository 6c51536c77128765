//! What one step asks of a backend: built by [`crate::Engine`] from its configuration and
//! handed to the CPU or GPU backend, so that neither backend reads (or imports) the engine.
//! Also the transfer counts a GPU step reports back ([`TransferCounts`]).

use crate::labels::LabelMethod;

/// The outputs and methods of one step. Plain data: the engine builds one per call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepPlan {
    /// How the GPU labels cells (the CPU backend always labels exactly).
    pub labels: LabelMethod,
    /// Whether to extract neighbour pairs.
    pub neighbours: bool,
    /// Whether to return the label grid.
    pub read_labels: bool,
    /// Whether the GPU flood may start from the previous step's labels.
    pub warm_start: bool,
    /// Whether the GPU's exact labelling takes the reduction in (where the device allows).
    pub fused_reduction: bool,
    /// Whether the fused first pass also evaluates the density where it can.
    pub fused_density: bool,
    /// Whether to compute per-agent costs (off, the GPU reads back 20 bytes per agent
    /// instead of 24, and every cost is 0).
    pub costs: bool,
}

/// Traffic of the GPU backend: command-buffer submits, buffer mappings read back and the
/// bytes those mappings held (host-device), and the passes over the grid and the bytes of
/// per-cell buffers they touch on the device (counted as the passes are recorded: see
/// [`crate::gpu::traffic`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct TransferCounts {
    /// Queue submits.
    pub submits: u64,
    /// Staging-buffer mappings read back to the host.
    pub readbacks: u64,
    /// Bytes read back.
    pub readback_bytes: u64,
    /// Passes over the whole grid (dispatches and clears).
    pub grid_passes: u64,
    /// Bytes of per-cell buffers the passes read and wrote (a model count, see
    /// [`crate::gpu::traffic`]).
    pub grid_bytes: u64,
}

impl TransferCounts {
    /// The counts accumulated since `earlier` (a snapshot of the same counter).
    pub fn since(&self, earlier: &TransferCounts) -> TransferCounts {
        TransferCounts {
            submits: self.submits - earlier.submits,
            readbacks: self.readbacks - earlier.readbacks,
            readback_bytes: self.readback_bytes - earlier.readback_bytes,
            grid_passes: self.grid_passes - earlier.grid_passes,
            grid_bytes: self.grid_bytes - earlier.grid_bytes,
        }
    }

    /// Both counts added.
    pub fn plus(&self, other: &TransferCounts) -> TransferCounts {
        TransferCounts {
            submits: self.submits + other.submits,
            readbacks: self.readbacks + other.readbacks,
            readback_bytes: self.readback_bytes + other.readback_bytes,
            grid_passes: self.grid_passes + other.grid_passes,
            grid_bytes: self.grid_bytes + other.grid_bytes,
        }
    }

    /// Adds a step's grid traffic.
    pub(crate) fn add_grid(&mut self, t: crate::gpu::traffic::GridTraffic) {
        self.grid_passes += t.passes;
        self.grid_bytes += t.bytes;
    }
}
