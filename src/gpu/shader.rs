//! Every WGSL module the crate compiles, declared in one place.
//!
//! A stage's source is `shaders/common.wgsl` (the `Params` block, `NO_LABEL`, `dist2`)
//! followed by the stage's file; a variant prepends `const NAME: TYPE = VALUE;` lines (WGSL
//! `override` constants were ignored on the lavapipe path, so variants are plain constants).
//! The stages build their pipelines from these declarations through
//! [`crate::gpu::GpuContext::stage_pipeline`], and `tests/shaders.rs` parses and validates
//! every one of them with naga on any machine, no adapter needed, and checks that the
//! constants and struct layouts the Rust side relies on agree with the WGSL.

/// One `const` line prepended to a variant.
#[derive(Clone, Copy, Debug)]
pub struct Define {
    /// The constant's name in WGSL.
    pub name: &'static str,
    /// Its WGSL type (`bool`, `u32`, ...).
    pub ty: &'static str,
    /// Its value as WGSL source.
    pub value: &'static str,
}

/// One compiled module: a stage's file, whether it takes the common prelude, its variant
/// constants and the entry points the Rust side builds pipelines for.
#[derive(Clone, Copy, Debug)]
pub struct ShaderModule {
    /// A label for wgpu objects and error messages.
    pub label: &'static str,
    /// The file under `shaders/`, for messages.
    pub file: &'static str,
    /// The file's text.
    pub body: &'static str,
    /// Whether `shaders/common.wgsl` is prepended.
    pub common: bool,
    /// Variant constants, prepended first.
    pub defines: &'static [Define],
    /// The compute entry points used.
    pub entries: &'static [&'static str],
}

impl ShaderModule {
    /// The full WGSL source: defines, then the prelude (when used), then the body.
    pub fn source(&self) -> String {
        let mut s = String::new();
        for d in self.defines {
            s.push_str(&format!("const {}: {} = {};\n", d.name, d.ty, d.value));
        }
        if self.common {
            s.push_str(COMMON);
        }
        s.push_str(self.body);
        s
    }
}

/// The prelude every coverage stage shares.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// Side of the square workgroups of the per-cell passes (`@workgroup_size(16, 16)`).
pub const TILE_2D: u32 = 16;
/// Workgroup size of the per-agent binning pass (`@workgroup_size(256)`).
pub const BINS_WORKGROUP: u32 = 256;
/// Workgroup width of the reduction, in row segments (`@workgroup_size(64, 1)`).
pub const INTEGRALS_WORKGROUP: u32 = 64;
/// Workgroup size of the per-agent finalisation (`finalise.wgsl`, `@workgroup_size(64)`).
pub const FINALISE_WORKGROUP: u32 = 64;
/// Workgroup size of the exact pass over queued cells (`certify.wgsl`'s `exact_query`).
pub const EXACT_QUERY_WORKGROUP: u32 = 64;
/// Workgroup size of the brute-force fallback over queued cells (`overflow`).
pub const OVERFLOW_WORKGROUP: u32 = 256;
/// Workgroup size of the fused reduction's pass over queued cells (`queued_moments`).
pub const QUEUED_MOMENTS_WORKGROUP: u32 = 64;
/// Storage buffers the fused tree query (`certify_fused`) binds: where the device allows
/// fewer, the tree query keeps the separate reduction pass.
pub const CERTIFY_FUSED_STORAGE_BUFFERS: u32 = 9;
/// Storage buffers the fused tree query that also evaluates the density
/// (`certify_fused_density`) binds: more than wgpu's default limit of 8, so only devices that
/// allow them (lavapipe and hardware GPUs do) skip the density pass for the tree query.
pub const CERTIFY_FUSED_DENSITY_STORAGE_BUFFERS: u32 = 11;
/// Storage buffers brute force with the reduction and the density fused in
/// (`brute_fused_density`) binds: within the default limit, so every device can take it.
pub const BRUTE_FUSED_DENSITY_STORAGE_BUFFERS: u32 = 7;

/// Workgroup size of the geodesic seeding pass and of its passes over the cell lists
/// (`geodesic.wgsl`'s `seed`, `mark`, `relax` and `apply`; `list_groups` there sizes the
/// indirect dispatches by it).
pub const GEODESIC_LIST_WORKGROUP: u32 = 64;

/// Psi at every cell centre (with the evaluation of `density_terms.wgsl` before it).
pub const DENSITY: ShaderModule = ShaderModule {
    label: "density",
    file: "density.wgsl",
    body: concat!(
        include_str!("../../shaders/density_terms.wgsl"),
        include_str!("../../shaders/density.wgsl")
    ),
    common: true,
    defines: &[],
    entries: &["main"],
};

/// Exact labels: the k-d tree query with error bounds, the exact fixed-point pass for the
/// cells it cannot decide, and the brute-force fallback (`certify.wgsl`); and the variants
/// of its first pass with the reduction, and the density, fused in (`certify_fused.wgsl`).
/// With the wide-integer helpers of `wide.wgsl`, the moments of `moments.wgsl` and the
/// density's evaluation (`density_terms.wgsl`) before them.
pub const CERTIFY: ShaderModule = ShaderModule {
    label: "certify",
    file: "certify.wgsl",
    body: concat!(
        include_str!("../../shaders/wide.wgsl"),
        include_str!("../../shaders/moments.wgsl"),
        include_str!("../../shaders/density_terms.wgsl"),
        include_str!("../../shaders/certify.wgsl"),
        include_str!("../../shaders/certify_fused.wgsl")
    ),
    common: true,
    defines: &[],
    entries: &[
        "certify",
        "brute",
        "exact_args",
        "exact_query",
        "overflow_args",
        "overflow",
        "certify_fused",
        "brute_fused",
        "certify_fused_density",
        "brute_fused_density",
        "queued_args",
        "queued_moments",
    ],
};

/// Agents binned by grid cell (linked lists).
pub const BINS: ShaderModule = ShaderModule {
    label: "bins",
    file: "bins.wgsl",
    body: include_str!("../../shaders/bins.wgsl"),
    common: true,
    defines: &[],
    entries: &["main"],
};

const JFA: &str = include_str!("../../shaders/jfa.wgsl");

/// Jump flooding, single agents per candidate: the init passes and the flood after a
/// reach-1 init.
pub const JFA_SINGLE: ShaderModule = ShaderModule {
    label: "jfa",
    file: "jfa.wgsl",
    body: JFA,
    common: true,
    defines: &[Define {
        name: "EXPAND_BINS",
        ty: "bool",
        value: "false",
    }],
    entries: &["init", "init_warm", "flood"],
};

/// Jump flooding where each candidate brings in every agent of its bin (after a reach-0
/// init).
pub const JFA_EXPAND_BINS: ShaderModule = ShaderModule {
    label: "jfa (bins)",
    file: "jfa.wgsl",
    body: JFA,
    common: true,
    defines: &[Define {
        name: "EXPAND_BINS",
        ty: "bool",
        value: "true",
    }],
    entries: &["flood"],
};

/// The exact fixed-point reduction and its per-agent finalisation into compact records
/// (with the wide-integer helpers of `wide.wgsl` before them).
pub const INTEGRALS: ShaderModule = ShaderModule {
    label: "integrals",
    file: "integrals.wgsl",
    body: concat!(
        include_str!("../../shaders/wide.wgsl"),
        include_str!("../../shaders/moments.wgsl"),
        include_str!("../../shaders/integrals.wgsl"),
        include_str!("../../shaders/finalise.wgsl")
    ),
    common: true,
    defines: &[],
    entries: &["main", "finalise"],
};

/// Neighbour pairs from the label grid.
pub const NEIGHBOURS: ShaderModule = ShaderModule {
    label: "neighbours",
    file: "neighbours.wgsl",
    body: include_str!("../../shaders/neighbours.wgsl"),
    common: true,
    defines: &[],
    entries: &["main"],
};

/// Geodesic labels: the Jacobi relaxation with line of sight (its own uniform block, with the
/// wide-integer helpers of `wide.wgsl` before it).
pub const GEODESIC: ShaderModule = ShaderModule {
    label: "geodesic",
    file: "geodesic.wgsl",
    body: concat!(
        include_str!("../../shaders/wide.wgsl"),
        include_str!("../../shaders/geodesic.wgsl")
    ),
    common: false,
    defines: &[],
    entries: &[
        "seed_visible",
        "seed",
        "frontier",
        "changed_size",
        "mark",
        "mark_frontier",
        "work_size",
        "relax",
        "apply",
        "finish",
    ],
};

/// The frame renderer (its own bindings; no coverage prelude).
pub const RENDER: ShaderModule = ShaderModule {
    label: "render",
    file: "render.wgsl",
    body: include_str!("../../shaders/render.wgsl"),
    common: false,
    defines: &[],
    entries: &["main"],
};

/// Every module, every variant.
pub const ALL: &[ShaderModule] = &[
    DENSITY,
    CERTIFY,
    BINS,
    JFA_SINGLE,
    JFA_EXPAND_BINS,
    INTEGRALS,
    NEIGHBOURS,
    GEODESIC,
    RENDER,
];
