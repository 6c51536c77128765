//! The exact integer arithmetic of the GPU reduction, and its f64 finalisation.
//!
//! A cell's weight is `w = min(round(Psi' * s), 2^31)` (ties to even) computed in f32 exactly
//! as the shader does (one rounded product and one rounding, so no FMA contraction can change
//! it), where `Psi'` is Psi evaluated from terms prescaled by a power of two and
//! `s = 2^31 / bound'` ([`Quantisation`]). Per agent the shader accumulates, in 96-bit
//! unsigned integers, `S0 = sum w`, `Si = sum w i`, `Sj = sum w j`, `Sii = sum w i^2`,
//! `Sjj = sum w j^2` (i, j the cell's column and row) and the cell count. With sides up to
//! 16384 cells and at most 2^28 cells, every sum stays below 2^31 * 2^28 * 2^28 = 2^87.

use super::AgentCell;
use crate::pow2::{exponent_above, scale_pow2};
use crate::world::Frame;
use glam::DVec2;

/// The weight of Psi = bound.
pub const WEIGHT_ONE: f64 = 2147483648.0;

/// u32 words per agent in the GPU accumulator: five 96-bit sums and a count.
pub const WORDS_PER_AGENT: usize = 16;

/// How one step's Psi becomes integer weights. The density's terms are multiplied by
/// `2^-exp` before the f32 evaluation, with `exp` chosen so that the scaled bound lies in
/// `[0.5, 1)`: any finite magnitude, 1e-300 or 1e300, is then evaluated in f32's range and
/// quantised with the same relative resolution; weights are `min(round(Psi' * scale), 2^31)`
/// for the scaled values `Psi'`, and each unit of weight stands for `2^exp / scale` of Psi.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantisation {
    /// The power of two the terms are divided by.
    pub exp: i32,
    /// The weight scale the shader multiplies the scaled Psi by (0: the density is zero).
    pub scale: f32,
}

impl Quantisation {
    /// The quantisation for a density bound (scale 0 when the density is identically 0).
    pub fn for_bound(bound: f64) -> Quantisation {
        if !(bound > 0.0 && bound.is_finite()) {
            return Quantisation { exp: 0, scale: 0.0 };
        }
        let exp = exponent_above(bound);
        Quantisation {
            exp,
            scale: (WEIGHT_ONE / scale_pow2(bound, -exp)) as f32,
        }
    }

    /// The factor the density's terms are multiplied by before the f32 evaluation.
    pub fn prescale(&self) -> f64 {
        scale_pow2(1.0, -self.exp)
    }

    /// Psi (physical) per unit of weight.
    pub fn per_weight(&self) -> f64 {
        scale_pow2(1.0 / self.scale as f64, self.exp)
    }
}

/// The weight the shader computes for one f32 Psi value.
pub fn weight(psi: f32, scale: f32) -> u32 {
    (psi * scale)
        .round_ties_even()
        .clamp(0.0, WEIGHT_ONE as f32) as u32
}

/// Exact integer moments of one agent's cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Moments {
    /// sum w
    pub s0: u128,
    /// sum w i
    pub si: u128,
    /// sum w j
    pub sj: u128,
    /// sum w i^2
    pub sii: u128,
    /// sum w j^2
    pub sjj: u128,
    /// number of cells
    pub cells: u32,
}

impl Moments {
    /// Adds one cell.
    pub fn add(&mut self, w: u32, i: u32, j: u32) {
        let (w, i, j) = (w as u128, i as u128, j as u128);
        self.s0 += w;
        self.si += w * i;
        self.sj += w * j;
        self.sii += w * i * i;
        self.sjj += w * j * j;
        self.cells += 1;
    }

    /// Decodes one agent's 16 accumulator words as written by the shader.
    pub fn from_words(words: &[u32]) -> Moments {
        let wide = |k: usize| {
            words[3 * k] as u128
                | (words[3 * k + 1] as u128) << 32
                | (words[3 * k + 2] as u128) << 64
        };
        Moments {
            s0: wide(0),
            si: wide(1),
            sj: wide(2),
            sii: wide(3),
            sjj: wide(4),
            cells: words[15],
        }
    }

    /// The physical integrals for the agent at `p`, with weights quantised by `q`.
    pub fn finish(&self, frame: &Frame, q: &Quantisation, p: DVec2) -> AgentCell {
        let empty = self.cells == 0 || self.s0 == 0 || q.scale <= 0.0;
        if empty {
            return AgentCell::empty_at(p, self.cells);
        }
        let d = frame.cell_size();
        let area = d.x * d.y;
        let s0 = self.s0 as f64;
        let per_weight = area * q.per_weight();
        // Means in cell-index units, then second moments about the mean (no cancellation
        // against the agent's offset).
        let mi = self.si as f64 / s0;
        let mj = self.sj as f64 / s0;
        let var_i = (self.sii as f64 - mi * self.si as f64).max(0.0);
        let var_j = (self.sjj as f64 - mj * self.sj as f64).max(0.0);
        let centroid = DVec2::new(
            frame.world.x0 + (mi + 0.5) * d.x,
            frame.world.y0 + (mj + 0.5) * d.y,
        );
        let off = (centroid - p) / d;
        let cost = per_weight
            * (d.x * d.x * (var_i + s0 * off.x * off.x) + d.y * d.y * (var_j + s0 * off.y * off.y));
        AgentCell {
            mass: s0 * per_weight,
            centroid,
            cost,
            cells: self.cells,
            empty: false,
        }
    }
}

/// CPU twin of the GPU reduction: the same integer moments from f32 Psi and labels.
pub fn moments(
    frame: &Frame,
    psi: &[f32],
    labels: &[u32],
    scale: f32,
    agents: usize,
) -> Vec<Moments> {
    let w = frame.grid.width as usize;
    let mut out = vec![Moments::default(); agents];
    for (idx, (&v, &l)) in psi.iter().zip(labels).enumerate() {
        if let Some(m) = out.get_mut(l as usize) {
            m.add(weight(v, scale), (idx % w) as u32, (idx / w) as u32);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};

    #[test]
    fn moments_finish_matches_direct_sums() {
        let frame = Frame::new(
            World::new(-1.0, 2.0, 3.0, 4.0).unwrap(),
            Grid::new(8, 5).unwrap(),
        )
        .unwrap();
        let mut m = Moments::default();
        let scale = 1024.0f32;
        let (mut mass, mut mx, mut my) = (0.0, 0.0, 0.0);
        let p = DVec2::new(0.3, 3.1);
        let mut cells = Vec::new();
        for (i, j, psi) in [(1u32, 1u32, 0.5f32), (2, 1, 0.25), (7, 4, 1.0)] {
            let w = weight(psi, scale);
            m.add(w, i, j);
            let c = frame.cell_centre(i, j);
            let wm = w as f64 / scale as f64 * frame.cell_area();
            mass += wm;
            mx += c.x * wm;
            my += c.y * wm;
            cells.push((c, wm));
        }
        let a = m.finish(&frame, &Quantisation { exp: 0, scale }, p);
        let cost: f64 = cells
            .iter()
            .map(|(c, wm)| (*c - p).length_squared() * wm)
            .sum();
        assert!((a.mass - mass).abs() < 1e-12);
        assert!(
            (a.centroid.x - mx / mass).abs() < 1e-12 && (a.centroid.y - my / mass).abs() < 1e-12
        );
        assert!((a.cost - cost).abs() < 1e-10 * cost, "{} vs {cost}", a.cost);
        assert_eq!(a.cells, 3);
    }

    #[test]
    fn words_decode_little_endian_96_bit() {
        let mut words = [0u32; WORDS_PER_AGENT];
        words[0] = 5;
        words[1] = 1;
        words[2] = 2;
        words[15] = 9;
        let m = Moments::from_words(&words);
        assert_eq!(m.s0, 5 + (1u128 << 32) + (2u128 << 64));
        assert_eq!(m.cells, 9);
    }
}
