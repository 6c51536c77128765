//! The uniform block every coverage shader sees as `params` (`struct Params` in
//! `shaders/common.wgsl`). `tests/shaders.rs` checks that this layout and the WGSL one agree
//! field by field.

/// Grid, agent and term counts, cell size and the reduction's scale of one step.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Params {
    /// Grid width (cells).
    pub width: u32,
    /// Grid height (cells).
    pub height: u32,
    /// Agents.
    pub n_agents: u32,
    /// Density terms.
    pub n_terms: u32,
    /// Cell width (m).
    pub cell_w: f32,
    /// Cell height (m).
    pub cell_h: f32,
    /// The fixed-point weight of Psi (see `integrals::fixed_twin::Quantisation`).
    pub weight_scale: f32,
    /// Row segments of `integrals::gpu::RUN` cells per row.
    pub seg_per_row: u32,
    /// Neighbour pairs the pair buffer holds.
    pub pair_capacity: u32,
    /// Padding to 16 bytes (`_pad0`.. `_pad2` in WGSL).
    pub _pad: [u32; 3],
}

/// Byte offset of every named field of [`Params`], in declaration order (padding left out),
/// for the layout check against the WGSL struct.
pub const PARAMS_FIELDS: [(&str, usize); 9] = [
    ("width", std::mem::offset_of!(Params, width)),
    ("height", std::mem::offset_of!(Params, height)),
    ("n_agents", std::mem::offset_of!(Params, n_agents)),
    ("n_terms", std::mem::offset_of!(Params, n_terms)),
    ("cell_w", std::mem::offset_of!(Params, cell_w)),
    ("cell_h", std::mem::offset_of!(Params, cell_h)),
    ("weight_scale", std::mem::offset_of!(Params, weight_scale)),
    ("seg_per_row", std::mem::offset_of!(Params, seg_per_row)),
    ("pair_capacity", std::mem::offset_of!(Params, pair_capacity)),
];
