// Shared by every coverage stage: prepended to each stage's source by the Rust side.
// Coordinates: cell (i, j) has its centre at ((i + 0.5) cell_w, (j + 0.5) cell_h) metres
// from the world's lower-left corner; agents are uploaded in grid units, where cell (i, j)'s
// centre is (i, j). Labels are agent indices; NO_LABEL marks a cell no agent reached yet.

struct Params {
    width: u32,
    height: u32,
    n_agents: u32,
    n_terms: u32,
    cell_w: f32,
    cell_h: f32,
    weight_scale: f32,
    seg_per_row: u32,
    pair_capacity: u32,
    fix_shift_x: u32,
    fix_shift_y: u32,
    record_words: u32,
}

const NO_LABEL: u32 = 0xffffffffu;

// Squared distance in m^2 from offsets in grid units: the one formula for agents and for
// boxes of agents (src/labels/tree.rs relies on both using the same operations).
fn dist2_offsets(ox: f32, oy: f32) -> f32 {
    let dx = ox * params.cell_w;
    let dy = oy * params.cell_h;
    return dx * dx + dy * dy;
}

// Squared distance in m^2 from the centre of cell (i, j) to an agent at grid position g.
fn dist2(i: u32, j: u32, g: vec2<f32>) -> f32 {
    return dist2_offsets(f32(i) - g.x, f32(j) - g.y);
}

