//! The per-pixel reference the CPU renderer is tested against: the shader's `main()` for
//! one pixel (`shaders/render.wgsl`), as the CPU renderer drew every pixel before it drew
//! rows from cell runs, kept as it was (the cell colour included) so that the fast paths
//! are compared with the old drawing, not with themselves.
//!
//! Input: an [`Encoded`] scene, the host density and labels, a pixel. Output: its RGBA8.

use super::encode::{Encoded, NO_CELL, TILE};
use super::overlay::coverage;
use super::paint::{mix, quantise, rgb, Rgb};
use super::{BLOCKED_LABEL, NO_LABEL};

/// The colour map lookup, as the shader's `lut()`.
fn lut(enc: &Encoded, t: f32) -> Rgb {
    super::colour::lut_lookup(enc.params.lut_len as usize, |i| rgb(enc.colours[i]), t)
}

/// A pixel's colour before borders and primitives: the heat map of its grid cell, tinted by
/// the cell's owner, or the flat blocked / unreached colour; with that label. Background
/// (and no label) outside the grid.
fn cell_colour(enc: &Encoded, density: &[f32], labels: &[u32], ci: u32, cj: u32) -> (Rgb, u32) {
    let p = &enc.params;
    if ci == NO_CELL || cj == NO_CELL {
        return (rgb(p.background), NO_CELL);
    }
    let cell = (cj * p.grid_w + ci) as usize;
    let label = labels[cell];
    // Blocked and unreached cells are flat (as in the shader).
    if label == BLOCKED_LABEL || label == NO_LABEL {
        let k = p.lut_len + p.palette_len + u32::from(label == NO_LABEL);
        return (rgb(enc.colours[k as usize]), label);
    }
    let t = ((density[cell] - p.cmin) * p.inv_range).clamp(0.0, 1.0);
    let mut c = lut(enc, t);
    if p.tint != 0 {
        let tint = rgb(enc.colours[(p.lut_len + label % p.palette_len) as usize]);
        c = mix(c, tint, p.tint_alpha);
    }
    (c, label)
}

/// Pixel `(px, py)` as the shader's `main()` draws it.
pub(super) fn shade(enc: &Encoded, density: &[f32], labels: &[u32], px: u32, py: u32) -> [u8; 4] {
    let p = &enc.params;
    let ci = enc.pixel_cells[px as usize];
    let cj = enc.pixel_cells[(p.width + py) as usize];
    let (colour, label) = cell_colour(enc, density, labels, ci, cj);
    let mut c = colour;
    if ci != NO_CELL && cj != NO_CELL {
        let mut border = false;
        if px + 1 < p.width {
            let ci2 = enc.pixel_cells[(px + 1) as usize];
            border |= ci2 != NO_CELL && labels[(cj * p.grid_w + ci2) as usize] != label;
        }
        if py + 1 < p.height {
            let cj2 = enc.pixel_cells[(p.width + py + 1) as usize];
            border |= cj2 != NO_CELL && labels[(cj2 * p.grid_w + ci) as usize] != label;
        }
        if border {
            c = mix(c, [1.0; 3], p.border_alpha);
        }
    }
    let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
    let tile = ((py / TILE) * p.tiles_x + px / TILE) as usize;
    for &k in &enc.tile_prims[enc.tile_offsets[tile] as usize..enc.tile_offsets[tile + 1] as usize]
    {
        let prim = &enc.prims[k as usize];
        let b = prim.bbox;
        if x < b[0] || x > b[2] || y < b[1] || y > b[3] {
            continue;
        }
        let a = prim.colour[3] * coverage(prim, x, y);
        // Mixing with a = 0 returns c bit for bit (c + 0 * (..)), so it can be skipped.
        if a > 0.0 {
            c = mix(c, rgb(prim.colour), a);
        }
    }
    // Nothing mixed in: the cell's colour quantised, as the cell's cached colour was.
    quantise(c)
}
