//! What one step asks of a backend: built by [`crate::Engine`] from its configuration and
//! handed to the CPU or GPU backend, so that neither backend reads (or imports) the engine.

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
}
