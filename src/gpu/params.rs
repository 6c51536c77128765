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
    /// Fractional bits of the compact record's mean column (`integrals::compact`).
    pub fix_shift_x: u32,
    /// Fractional bits of the compact record's mean row.
    pub fix_shift_y: u32,
    /// u32 words per agent of the compact record (5, or 6 with the cost).
    pub record_words: u32,
}

/// Byte offset of every named field of [`Params`], in declaration order (padding left out),
/// for the layout check against the WGSL struct.
pub const PARAMS_FIELDS: [(&str, usize); 12] = [
    ("width", std::mem::offset_of!(Params, width)),
    ("height", std::mem::offset_of!(Params, height)),
    ("n_agents", std::mem::offset_of!(Params, n_agents)),
    ("n_terms", std::mem::offset_of!(Params, n_terms)),
    ("cell_w", std::mem::offset_of!(Params, cell_w)),
    ("cell_h", std::mem::offset_of!(Params, cell_h)),
    ("weight_scale", std::mem::offset_of!(Params, weight_scale)),
    ("seg_per_row", std::mem::offset_of!(Params, seg_per_row)),
    ("pair_capacity", std::mem::offset_of!(Params, pair_capacity)),
    ("fix_shift_x", std::mem::offset_of!(Params, fix_shift_x)),
    ("fix_shift_y", std::mem::offset_of!(Params, fix_shift_y)),
    ("record_words", std::mem::offset_of!(Params, record_words)),
];
