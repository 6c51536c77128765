//! The steps a free cell can take to its 8 neighbours through free space, one byte per
//! cell, built once with the mask: what the geodesic propagation tests at every cell it
//! relaxes (`labels/geodesic_relax.rs`), where building it from the 3 x 3 blocked flags
//! at each pop cost about 50 instructions and a division.
//!
//! Inputs: the row-major blocked flags and the grid's width. Output: for every cell, bit `t`
//! set when the step to `cell + STEPS[t]` stays in free space; 0 at a blocked cell.
//! Invariant: a step is open when the neighbour is in the grid and free and, for a
//! diagonal step, the corner it passes through is not a pinch (both cells beside the step
//! blocked: `Mask::corner_blocked_between`, with both ends free).

use rayon::prelude::*;

/// The 8 neighbour offsets `(di, dj)`, row below first: bit `t` of a cell's steps is the
/// step to `(i + di, j + dj)` for `STEPS[t]` (the geodesic propagation's candidate order,
/// `labels::geodesic::NEIGHBOURS`).
pub const STEPS: [(i64, i64); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Whether the cell at `(di, dj)` from a cell is blocked, from its 3 x 3 flags `near` (bit
/// `3 (dj + 1) + di + 1`, as `Mask::blocked_around`).
const fn blocked_in(near: u16, di: i64, dj: i64) -> bool {
    near >> (3 * (dj + 1) + di + 1) & 1 != 0
}

/// For every 3 x 3 pattern of blocked flags around a free cell, its open steps.
const OPEN: [u8; 512] = open_steps_of_patterns();

const fn open_steps_of_patterns() -> [u8; 512] {
    let mut table = [0u8; 512];
    let mut near = 0;
    while near < 512 {
        let mut t = 0;
        while t < 8 {
            let (di, dj) = STEPS[t];
            let b = near as u16;
            let pinch = di != 0 && dj != 0 && blocked_in(b, di, 0) && blocked_in(b, 0, dj);
            if !blocked_in(b, di, dj) && !pinch {
                table[near] |= 1 << t;
            }
            t += 1;
        }
        near += 1;
    }
    table
}

/// Rows per parallel piece of [`open_steps`].
const ROWS_PER_PIECE: usize = 64;

/// The open steps of every cell (see the module docs); cells outside the grid count as
/// blocked. `blocked.len()` is a multiple of `w`.
pub(super) fn open_steps(blocked: &[bool], w: usize) -> Vec<u8> {
    let mut steps = vec![0u8; blocked.len()];
    if w == 0 {
        return steps;
    }
    let h = blocked.len() / w;
    // A row's flags as bits (`row(j)[i]`), rows outside the grid all blocked.
    let row = |j: isize, i: isize| -> u16 {
        if j < 0 || j as usize >= h || i < 0 || i as usize >= w {
            1
        } else {
            u16::from(blocked[j as usize * w + i as usize])
        }
    };
    steps
        .par_chunks_mut(w * ROWS_PER_PIECE)
        .enumerate()
        .for_each(|(p, piece)| {
            for (r, out) in piece.chunks_mut(w).enumerate() {
                let j = (p * ROWS_PER_PIECE + r) as isize;
                // The 3 x 3 flags slide along the row: each column's three bits come in
                // at the right.
                let column = |i: isize| row(j - 1, i) | row(j, i) << 1 | row(j + 1, i) << 2;
                let (mut left, mut mid) = (column(-1), column(0));
                for (i, o) in out.iter_mut().enumerate() {
                    let right = column(i as isize + 1);
                    // Bit 3 (dj + 1) + di + 1: column di's bit dj + 1 goes to 3 (dj + 1).
                    let spread = |c: u16| (c & 1) | (c & 2) << 2 | (c & 4) << 4;
                    let near = spread(left) | spread(mid) << 1 | spread(right) << 2;
                    *o = if mid & 2 != 0 { 0 } else { OPEN[near as usize] };
                    (left, mid) = (mid, right);
                }
            }
        });
    steps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacles::Mask;
    use crate::world::Grid;
    use rand::{Rng, SeedableRng};

    /// Every cell's open steps are those of the rule, on random masks (walls at the grid's
    /// edges, pinches, blocked cells with 0): the neighbour in the grid and free, and a
    /// diagonal step not through a pinch corner (against the mask's own tests).
    #[test]
    fn open_steps_follow_the_rule() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut pinched, mut open) = (0, 0);
        for _ in 0..60 {
            let (w, h) = (r.random_range(1..12i64), r.random_range(1..12i64));
            let mut blocked: Vec<bool> = (0..w * h).map(|_| r.random_bool(0.35)).collect();
            blocked[0] = false;
            let m = Mask::new(Grid::new(w as u32, h as u32).unwrap(), blocked.clone()).unwrap();
            for j in 0..h {
                for i in 0..w {
                    let got = m.open_steps()[(j * w + i) as usize];
                    for (t, &(di, dj)) in STEPS.iter().enumerate() {
                        let (ni, nj) = (i + di, j + dj);
                        let corner = di != 0 && dj != 0 && m.corner_blocked_between(i, j, ni, nj);
                        let want = !m.blocked(i, j) && !m.blocked(ni, nj) && !corner;
                        assert_eq!(got >> t & 1 == 1, want, "{w}x{h} ({i},{j}) step {t}");
                        pinched += usize::from(!m.blocked(ni, nj) && !m.blocked(i, j) && corner);
                        open += usize::from(want);
                    }
                }
            }
        }
        assert!(pinched > 50 && open > 1000, "{pinched} {open}");
    }

    /// Every 3 x 3 pattern around a free cell gives the table's steps, the grid split into
    /// pieces of rows included (a tall grid of all patterns side by side).
    #[test]
    fn every_pattern_in_any_piece() {
        // Pattern p as the 3 x 3 block centred at (4 (p % 8) + 1, 4 (p / 8) + 1), the blocks
        // one free cell apart: 64 rows of blocks, 256 grid rows (several pieces).
        let (cols, w) = (8usize, 32usize);
        let rows = 512 / cols;
        let h = 4 * rows;
        let mut blocked = vec![false; w * h];
        for p in 0..512usize {
            let (bi, bj) = (4 * (p % cols) + 1, 4 * (p / cols) + 1);
            for b in 0..9 {
                let (di, dj) = (b % 3, b / 3);
                blocked[(bj + dj - 1) * w + bi + di - 1] = p >> b & 1 != 0;
            }
        }
        let steps = open_steps(&blocked, w);
        for (p, &table) in OPEN.iter().enumerate() {
            let c = (4 * (p / cols) + 1) * w + 4 * (p % cols) + 1;
            let want = if p & 1 << 4 != 0 { 0 } else { table };
            assert_eq!(steps[c], want, "pattern {p:09b}");
        }
        assert!(h > 2 * ROWS_PER_PIECE);
    }
}
