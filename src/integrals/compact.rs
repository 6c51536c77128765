//! The compact per-agent record the GPU reads back (`shaders/finalise.wgsl`), its CPU twin
//! and its f64 finalisation.
//!
//! Input: one agent's exact 96-bit [`Moments`]. Output: 20 bytes (`S0`, cell count, mean
//! column and row in fixed point) or 24 with the cost's central second moment, instead of
//! the 64 bytes of raw moments. [`Record::of`] computes on the CPU what the shader computes
//! on the device: every word bit for bit but the central moment, whose last f32 products and
//! sum a GPU may contract into a fused multiply-add (a difference of at most an ulp of it).
//!
//! Bounds against [`Moments::finish`] (the full-precision twin), which tests assert:
//! - mass and cell count: identical (`S0` travels whole).
//! - centroid: within `2^-(shift+1)` cells per axis, `shift` = [`fix_shift`] of the side
//!   (`2^-19` cells on a 16384-cell side, `2^-24` on 512).
//! - cost: the central moment is the floor of `sum w (i - mean)^2` in integers, truncated
//!   to 24 bits: relative `2^-22` of the cost plus one weight unit per cell squared, and the
//!   centroid's bound in the distance term.

use super::fixed_twin::{Moments, Quantisation};
use super::AgentCell;
use crate::world::Frame;
use glam::DVec2;

/// Words per agent without the cost.
pub const RECORD_WORDS: usize = 5;
/// Words per agent with the cost's central moment.
pub const RECORD_WORDS_WITH_COST: usize = 6;

/// Words per agent of a record with or without the cost.
pub fn record_words(cost: bool) -> usize {
    if cost {
        RECORD_WORDS_WITH_COST
    } else {
        RECORD_WORDS
    }
}

/// Fractional bits of the fixed-point mean along a side of `side` cells: the mean is below
/// `side`, so `floor(mean * 2^shift)` fits in 32 bits.
pub fn fix_shift(side: u32) -> u32 {
    let bits = 32 - side.saturating_sub(1).leading_zeros();
    (32 - bits).min(31)
}

/// One agent's compact record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    /// `sum w`, exact.
    pub s0: u64,
    /// Cells owned.
    pub cells: u32,
    /// `floor(sum w i * 2^shift_x / S0)`.
    pub cx: u32,
    /// `floor(sum w j * 2^shift_y / S0)`.
    pub cy: u32,
    /// `cell_w^2 var_i + cell_h^2 var_j` (weight units times m^2), when the cost was asked.
    pub central: Option<f32>,
}

/// The fixed-point shifts of a frame's grid: `[columns, rows]`.
pub fn shifts(frame: &Frame) -> [u32; 2] {
    [fix_shift(frame.grid.width), fix_shift(frame.grid.height)]
}

/// `v` truncated to its 24 leading bits, as f32 (the shader's `to_f32_trunc`).
fn to_f32_trunc(v: u128) -> f32 {
    if v < 1 << 24 {
        return v as f32;
    }
    let s = 127 - v.leading_zeros() - 23;
    ((v >> s) as u32 as f64 * 2f64.powi(s as i32)) as f32
}

/// `floor(sum w (k - mean)^2)` from `S0`, `S1 = sum w k`, `S2 = sum w k^2` and
/// `q = floor(mean)` (the shader's `central_var`).
fn central_var(s1: u128, s2: u128, s0: u128, q: u128) -> u128 {
    // Modulo 2^128 as in the shader: B's partial sums may wrap, B itself does not.
    let a = s1 - q * s0;
    let b = s2.wrapping_sub(2 * q * s1).wrapping_add(q * q * s0);
    b - a * a / s0
}

impl Record {
    /// What the shader writes for `m`, with the cost's central moment when `cost`. `cell` is
    /// the cell size in f32 as the shader sees it (`Params::cell_w`, `cell_h`).
    pub fn of(m: &Moments, shifts: [u32; 2], cell: [f32; 2], cost: bool) -> Record {
        let s0 = m.s0;
        let mut r = Record {
            s0: s0 as u64,
            cells: m.cells,
            cx: 0,
            cy: 0,
            central: cost.then_some(0.0),
        };
        if s0 == 0 {
            return r;
        }
        r.cx = ((m.si << shifts[0]) / s0) as u32;
        r.cy = ((m.sj << shifts[1]) / s0) as u32;
        if cost {
            let vi = to_f32_trunc(central_var(m.si, m.sii, s0, (r.cx >> shifts[0]) as u128));
            let vj = to_f32_trunc(central_var(m.sj, m.sjj, s0, (r.cy >> shifts[1]) as u128));
            r.central = Some(cell[0] * cell[0] * vi + cell[1] * cell[1] * vj);
        }
        r
    }

    /// Decodes one agent's words as the shader wrote them.
    pub fn from_words(w: &[u32], cost: bool) -> Record {
        Record {
            s0: w[0] as u64 | (w[1] as u64) << 32,
            cells: w[2],
            cx: w[3],
            cy: w[4],
            central: cost.then(|| f32::from_bits(w[5])),
        }
    }

    /// The physical integrals for the agent at `p` (cost 0 when the record has none), with
    /// the same empty rule and the same formulas as [`Moments::finish`].
    pub fn finish(&self, frame: &Frame, q: &Quantisation, shifts: [u32; 2], p: DVec2) -> AgentCell {
        if self.cells == 0 || self.s0 == 0 || q.scale <= 0.0 {
            return AgentCell::empty_at(p, self.cells);
        }
        let d = frame.cell_size();
        let per_weight = d.x * d.y * q.per_weight();
        let s0 = self.s0 as f64;
        let mean = |fix: u32, shift: u32| (fix as f64 + 0.5) * 2f64.powi(-(shift as i32));
        let centroid = DVec2::new(
            frame.world.x0 + (mean(self.cx, shifts[0]) + 0.5) * d.x,
            frame.world.y0 + (mean(self.cy, shifts[1]) + 0.5) * d.y,
        );
        let cost = self.central.map_or(0.0, |central| {
            let off = (centroid - p) / d;
            per_weight
                * (central as f64 + s0 * (d.x * d.x * off.x * off.x + d.y * d.y * off.y * off.y))
        });
        AgentCell {
            mass: s0 * per_weight,
            centroid,
            cost,
            cells: self.cells,
            empty: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};

    #[test]
    fn shifts_fit_the_mean_in_32_bits() {
        assert_eq!(fix_shift(1), 31);
        assert_eq!(fix_shift(2), 31);
        assert_eq!(fix_shift(512), 23);
        assert_eq!(fix_shift(513), 22);
        assert_eq!(fix_shift(16384), 18);
        for side in [1u32, 2, 3, 255, 256, 257, 16384] {
            let top = (side as u128 - 1) << fix_shift(side);
            assert!(top < 1 << 32, "side {side}");
        }
    }

    #[test]
    fn truncation_keeps_24_leading_bits() {
        assert_eq!(to_f32_trunc(0), 0.0);
        assert_eq!(to_f32_trunc((1 << 24) - 1), 16777215.0);
        assert_eq!(to_f32_trunc((1 << 25) + 1), 33554432.0);
        let big = (1u128 << 86) + (1 << 70);
        assert_eq!(to_f32_trunc(big) as f64, big as f64);
        let v = (1u128 << 80) - 1;
        let t = to_f32_trunc(v) as f64;
        assert!(t < v as f64 && t > (v as f64) * (1.0 - 2f64.powi(-23)));
    }

    /// A cell of random weights: the record's finish stays within the stated bounds of the
    /// full-precision finish, and a wrong fixed point would not.
    #[test]
    fn record_finish_is_within_bounds_of_full_moments() {
        let frame = Frame::new(
            World::new(-1.0, 2.0, 3.0, 4.0).unwrap(),
            Grid::new(300, 40).unwrap(),
        )
        .unwrap();
        let q = Quantisation {
            exp: 0,
            scale: 2f32.powi(31),
        };
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let sh = shifts(&frame);
        let cell = frame.cell_size();
        let cell32 = [cell.x as f32, cell.y as f32];
        for case in 0..50 {
            let mut m = Moments::default();
            let cells = 1 + next() % 400;
            let (i0, j0) = (next() % 200, next() % 30);
            for _ in 0..cells {
                let w = if case % 5 == 0 { 1u32 << 31 } else { next() };
                m.add(w, i0 + next() % (1 + case), j0 + next() % 10);
            }
            let p = DVec2::new(0.5 + case as f64 * 0.01, 3.0);
            let full = m.finish(&frame, &q, p);
            let rec = Record::of(&m, sh, cell32, true);
            let again = Record::from_words(
                &[
                    rec.s0 as u32,
                    (rec.s0 >> 32) as u32,
                    rec.cells,
                    rec.cx,
                    rec.cy,
                    rec.central.unwrap().to_bits(),
                ],
                true,
            );
            assert_eq!(rec, again);
            let a = rec.finish(&frame, &q, sh, p);
            assert_eq!(a.mass, full.mass);
            assert_eq!(a.cells, full.cells);
            let tol = DVec2::new(
                cell.x * 2f64.powi(-(sh[0] as i32 + 1)),
                cell.y * 2f64.powi(-(sh[1] as i32 + 1)),
            );
            let off = (a.centroid - full.centroid).abs();
            assert!(
                off.x <= tol.x * 1.001 && off.y <= tol.y * 1.001,
                "case {case}: {off:?} vs {tol:?}"
            );
            let per_weight = frame.cell_area() * q.per_weight();
            let cost_tol = 2f64.powi(-21) * full.cost
                + per_weight * (cell.x * cell.x + cell.y * cell.y) * (1.0 + full.cells as f64)
                + 2.0 * full.mass * (full.centroid - p).length() * tol.length();
            assert!(
                (a.cost - full.cost).abs() <= cost_tol,
                "case {case}: cost {} vs {} (tol {cost_tol:e})",
                a.cost,
                full.cost
            );
            let without = Record::of(&m, sh, cell32, false).finish(&frame, &q, sh, p);
            assert_eq!(without.cost, 0.0);
            assert_eq!(without.centroid, a.centroid);
        }
    }
}
