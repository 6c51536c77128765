//! Stage 2: Voronoi labels, the owning agent of every grid cell.
//!
//! Input: agent positions (m) and the frame. Output: a row-major `u32` label per cell, the
//! index of the agent nearest to the cell centre (ties go to the lower index).
//!
//! Methods:
//! - exact: every cell compares every candidate agent. On the GPU a brute-force pass over all
//!   agents (used for small N); on the CPU ([`cpu`]) an exact bucket-grid search, the reference.
//! - jump flooding ([`jfa`] on the CPU, `shaders/jfa.wgsl` on the GPU): agents are binned by
//!   the grid cell they fall in (a linked list per cell) and the first pass gives each cell the
//!   best agent of nearby bins, so agents sharing a grid cell all start with cells; labels are
//!   then ping-ponged between two buffers with steps n/2, n/4, ..., 1. See [`JfaVariant`] for the
//!   correction passes and the docs for the measured mislabelled fraction.

pub mod cpu;
pub mod gpu;
pub mod jfa;
pub mod sweep;

/// The label value of a cell no agent has reached (only seen mid-flood).
pub const NO_LABEL: u32 = u32::MAX;

/// Upper bound on the fraction of cells whose jump-flood label differs from the exact label,
/// over the grids and agent densities measured in `examples/jfa_accuracy.rs` (see README);
/// the tests hold every variant to it.
pub const JFA_MISLABEL_BOUND: f64 = 5e-3;

/// Correction passes around the jump flood.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JfaVariant {
    /// Seeds only in the agents' own cells, then steps n/2 .. 1.
    Plain,
    /// "1+JFA": every cell first takes the best agent binned within one cell of it, then the
    /// flood. This guarantees each agent the grid cells of its exact region that lie within
    /// one cell of its own.
    #[default]
    OnePlusJfa,
    /// "JFA+1": the flood followed by one more pass of step 1.
    JfaPlusOne,
    /// "JFA+2": the flood followed by passes of step 2 and 1.
    JfaPlusTwo,
}

impl JfaVariant {
    /// Every variant, for comparisons.
    pub const ALL: [JfaVariant; 4] = [
        JfaVariant::Plain,
        JfaVariant::OnePlusJfa,
        JfaVariant::JfaPlusOne,
        JfaVariant::JfaPlusTwo,
    ];

    /// Whether the initial pass seeds from the 3x3 neighbourhood of bins.
    pub fn seeds_neighbourhood(self) -> bool {
        self == JfaVariant::OnePlusJfa
    }

    /// Whether every flood pass walks the bins of its candidates: needed, so that agents
    /// sharing a grid cell are not lost, whenever the first pass seeds only own cells.
    pub fn expands_bins(self) -> bool {
        !self.seeds_neighbourhood()
    }

    /// The step lengths (in cells) of the flood for a `width x height` grid.
    pub fn steps(self, width: u32, height: u32) -> Vec<u32> {
        let n = width.max(height).next_power_of_two();
        let mut steps = Vec::new();
        let mut k = n / 2;
        while k >= 1 {
            steps.push(k);
            k /= 2;
        }
        match self {
            JfaVariant::Plain | JfaVariant::OnePlusJfa => {}
            JfaVariant::JfaPlusOne => steps.push(1),
            JfaVariant::JfaPlusTwo => steps.extend([2, 1]),
        }
        steps
    }
}

/// How cells are labelled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LabelMethod {
    /// Exact for N up to [`EXACT_MAX_AGENTS`], jump flooding ([`JfaVariant::default`]) above.
    #[default]
    Auto,
    /// Always exact (brute force on the GPU: cost grows with N).
    Exact,
    /// Always jump flooding with the given variant.
    Jfa(JfaVariant),
}

/// Largest N for which [`LabelMethod::Auto`] labels exactly on the GPU. Picked by measurement
/// on lavapipe (`cargo bench --bench integrate -- labels_threshold`, see README): one
/// brute-force pass over N agents costs about as much as the log2(n) + 1 flood passes at
/// N = 512-1024 on 512^2 and 1024^2 grids, and less below.
pub const EXACT_MAX_AGENTS: usize = 512;

impl LabelMethod {
    /// The concrete method for `n` agents: `None` for exact, `Some(variant)` for JFA.
    pub fn resolve(self, n: usize) -> Option<JfaVariant> {
        match self {
            LabelMethod::Auto if n <= EXACT_MAX_AGENTS => None,
            LabelMethod::Auto => Some(JfaVariant::default()),
            LabelMethod::Exact => None,
            LabelMethod::Jfa(v) => Some(v),
        }
    }
}
