//! Stage 2: Voronoi labels, the owning agent of every grid cell.
//!
//! Input: agent positions (m) and the frame. Output: a row-major `u32` label per cell, the
//! index of the agent nearest to the cell centre (ties go to the lower index).
//!
//! Methods:
//! - exact on the CPU ([`bucket_search`]: a bucket-grid search in f64, the reference; [`sweep`]: row
//!   sweeps).
//! - exact on the GPU ([`gpu_certify`]): each cell's nearest agent by a k-d tree query
//!   ([`tree`]), or by brute force for small N, in f32 with an error bound per comparison and
//!   the exact fixed-point metric of [`exact`] wherever the bounds overlap. The answer is the
//!   nearest agent between the very f64 points the CPU compares, so the backends agree except
//!   where two agents are equally near to within the CPU's own rounding (about 1e-16
//!   relative).
//! - jump flooding ([`jfa_twin`] on the CPU, `shaders/jfa.wgsl` on the GPU), approximate unless
//!   certified by the tree query ([`LabelMethod::JfaCertified`]): agents are binned by the
//!   grid cell they fall in (a linked list per cell) and the first pass gives each cell the
//!   best agent of nearby bins, so agents sharing a grid cell all start with cells; labels are
//!   then ping-ponged between two buffers with steps n/2, n/4, ..., 1. See [`JfaVariant`] for
//!   the correction passes and the docs for the measured mislabelled fraction.

pub mod bucket_search;
pub mod exact;
pub mod flood_walk;
pub mod geodesic;
pub mod geodesic_gpu;
mod geodesic_parts;
mod geodesic_queue;
mod geodesic_reach;
mod geodesic_relax;
mod geodesic_seed;
pub mod geodesic_sweep;
pub mod gpu;
pub mod gpu_certify;
pub mod jfa_twin;
pub mod sweep;
pub mod tree;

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
    /// Brute force for N up to [`EXACT_MAX_AGENTS`], [`LabelMethod::Certified`] above: exact
    /// either way.
    #[default]
    Auto,
    /// Always brute force on the GPU (every cell compares every agent: cost grows with N).
    Exact,
    /// Exact labels for any N: each cell's nearest agent by a k-d tree query ([`tree`]),
    /// started from the previous step's label of the cell (which only speeds it up).
    Certified,
    /// Always jump flooding with the given variant, uncertified: approximate (see
    /// [`JFA_MISLABEL_BOUND`]); for comparison.
    Jfa(JfaVariant),
    /// The jump flood with the given variant, then every cell certified by the tree query
    /// started from the flood's label: exact, for comparing costs with
    /// [`LabelMethod::Certified`].
    JfaCertified(JfaVariant),
}

/// Largest N for which [`LabelMethod::Auto`] labels by brute force on the GPU. Picked by
/// measurement on lavapipe (`cargo bench --bench integrate -- labels_threshold`, see README).
pub const EXACT_MAX_AGENTS: usize = 32;

/// What the GPU runs for one step, resolved from a [`LabelMethod`] and N.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelPlan {
    /// Brute force over all agents.
    BruteForce,
    /// A jump flood; `certify` adds the tree query after it.
    Flood {
        /// The flood's variant.
        variant: JfaVariant,
        /// Whether the tree query certifies the flood's labels.
        certify: bool,
    },
    /// The tree query alone, from the previous labels.
    Tree,
}

impl LabelPlan {
    /// Whether the labels are exact (in the GPU's f32 metric).
    pub fn is_exact(self) -> bool {
        !matches!(self, LabelPlan::Flood { certify: false, .. })
    }

    /// Whether the tree query runs.
    pub fn uses_tree(self) -> bool {
        matches!(
            self,
            LabelPlan::Tree | LabelPlan::Flood { certify: true, .. }
        )
    }

    /// The flood's variant, if a flood runs.
    pub fn flood(self) -> Option<JfaVariant> {
        match self {
            LabelPlan::Flood { variant, .. } => Some(variant),
            _ => None,
        }
    }
}

impl LabelMethod {
    /// The plan for `n` agents.
    pub fn resolve(self, n: usize) -> LabelPlan {
        match self {
            LabelMethod::Auto if n <= EXACT_MAX_AGENTS => LabelPlan::BruteForce,
            LabelMethod::Auto | LabelMethod::Certified => LabelPlan::Tree,
            LabelMethod::Exact => LabelPlan::BruteForce,
            LabelMethod::Jfa(variant) => LabelPlan::Flood {
                variant,
                certify: false,
            },
            LabelMethod::JfaCertified(variant) => LabelPlan::Flood {
                variant,
                certify: true,
            },
        }
    }
}
