//! A k-d tree over the agents for exact nearest-agent queries, and the CPU twin of the
//! shader's query (`shaders/certify.wgsl`).
//!
//! Input: agent positions in grid units as f32 (cell (i, j)'s centre is (i, j)), exactly the
//! values the shaders see, and their fixed-point twins ([`ExactFrame`]). Output: the tree as
//! two flat arrays the shader reads — nodes in heap order (node `n` has children `2n + 1` and
//! `2n + 2`, every leaf at depth [`AgentTree::depth`]) and the agents in leaf order — and, on
//! the CPU, the label of a cell.
//!
//! Only agents that can be nearest to some cell ([`ExactFrame::relevant`]) enter the tree.
//! Every node holds the f32 and the fixed-point bounding box of its agents and their lowest
//! index. A query compares f32 distances, each with its error bound ([`err_bound`]), and falls
//! back to the exact integer distances only where two intervals overlap; it skips a node only
//! when no agent in it can be nearer than the best so far, or as near with a lower index. The
//! answer is therefore the exact nearest agent with ties to the lower index, whatever the
//! tree's shape and whatever candidate the query starts from; the shape only decides the cost.
//! Leaves hold at most [`LEAF_SIZE`] agents, split at the median of the wider side of the
//! node's box, so dense clusters, duplicates and sparse swarms all cost about
//! `log2(N / LEAF_SIZE)` node visits per cell. The traversal needs no stack: the path to the
//! current node and the child taken first at each level are two bit strings.

use super::exact::{dist2_offsets, err_bound, ExactFrame};
use super::NO_LABEL;
use rayon::prelude::*;

/// Most agents in one leaf.
pub const LEAF_SIZE: usize = 8;

/// One node as the shader reads it (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TreeNode {
    /// Lower corner of the agents' f32 bounding box (grid units).
    pub lo: [f32; 2],
    /// Upper corner.
    pub hi: [f32; 2],
    /// A leaf's first slot in [`AgentTree::agents`]; an inner node's split coordinate (f32
    /// bits), which decides the child searched first.
    pub a: u32,
    /// A leaf's number of agents; an inner node's split axis (0: x, 1: y).
    pub b: u32,
    /// The lowest agent index in the node.
    pub min_index: u32,
    /// Padding.
    pub pad: u32,
}

/// A node's fixed-point box as the shader reads it (32 bytes): x lo, y lo, x hi, y hi, each
/// as the (low, high) words of an i64. Only the exact pass reads these.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FixedBox {
    /// The words.
    pub words: [u32; 8],
}

/// One agent in leaf order (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TreeAgent {
    /// Position in grid units (the same f32 values as the shaders' agent buffer).
    pub pos: [f32; 2],
    /// The agent's index in the input order.
    pub index: u32,
    /// Padding to 16 bytes.
    pub pad: u32,
}

/// The tree: nodes in heap order and agents in leaf order.
#[derive(Clone, Debug, Default)]
pub struct AgentTree {
    /// `2^(depth + 1) - 1` nodes; the last `2^depth` are the leaves.
    pub nodes: Vec<TreeNode>,
    /// Each node's fixed-point box, in the same order.
    pub boxes: Vec<FixedBox>,
    /// The relevant agents, each leaf's contiguous.
    pub agents: Vec<TreeAgent>,
    /// Each agent's leaf (its position among the leaves), by agent index; [`NO_LABEL`] for
    /// agents outside the tree.
    pub leaf_of: Vec<u32>,
    /// Levels below the root.
    pub depth: u32,
}

/// Below this many agents a subtree is partitioned on the calling thread.
const PARALLEL_MIN: usize = 1 << 14;

/// An i64 as the shader's (low, high) words.
pub fn split(v: i64) -> [u32; 2] {
    [v as u32, (v >> 32) as u32]
}

fn join(w: &[u32]) -> i64 {
    (w[0] as u64 | (w[1] as u64) << 32) as i64
}

impl FixedBox {
    fn new(lo: [i64; 2], hi: [i64; 2]) -> FixedBox {
        let mut words = [0u32; 8];
        for axis in 0..2 {
            words[2 * axis..2 * axis + 2].copy_from_slice(&split(lo[axis]));
            words[4 + 2 * axis..6 + 2 * axis].copy_from_slice(&split(hi[axis]));
        }
        FixedBox { words }
    }

    fn lo(&self) -> [i64; 2] {
        [join(&self.words[0..2]), join(&self.words[2..4])]
    }

    fn hi(&self) -> [i64; 2] {
        [join(&self.words[4..6]), join(&self.words[6..8])]
    }

    fn union(&self, other: &FixedBox) -> FixedBox {
        let (a, b, c, d) = (self.lo(), self.hi(), other.lo(), other.hi());
        FixedBox::new(
            [a[0].min(c[0]), a[1].min(c[1])],
            [b[0].max(d[0]), b[1].max(d[1])],
        )
    }
}

impl TreeNode {
    /// Magnitude of the box's largest f32 coordinate (for the error bound).
    fn magnitude(&self) -> f32 {
        self.lo[0]
            .abs()
            .max(self.lo[1].abs())
            .max(self.hi[0].abs())
            .max(self.hi[1].abs())
    }
}

impl AgentTree {
    /// The node and agent counts of the tree over at most `n` agents (buffer sizes).
    pub fn sizes(n: usize) -> (usize, usize) {
        ((2usize << Self::depth_for(n)) - 1, n.max(1))
    }

    /// Levels below the root for `n` agents: the fewest that keep leaves at most
    /// [`LEAF_SIZE`].
    fn depth_for(n: usize) -> u32 {
        n.div_ceil(LEAF_SIZE)
            .max(1)
            .next_power_of_two()
            .trailing_zeros()
    }

    /// Builds the tree over the relevant agents of `exact` at `grid_pos` (agent `k` at
    /// `grid_pos[k]`).
    pub fn build(grid_pos: &[[f32; 2]], exact: &ExactFrame) -> AgentTree {
        let mut agents: Vec<TreeAgent> = grid_pos
            .iter()
            .enumerate()
            .filter(|&(k, _)| exact.relevant[k])
            .map(|(k, &pos)| TreeAgent {
                pos,
                index: k as u32,
                pad: 0,
            })
            .collect();
        let depth = Self::depth_for(agents.len());
        partition(&mut agents, depth);
        let mut leaf_of = vec![NO_LABEL; grid_pos.len()];
        for (leaf, (a, b)) in leaf_ranges(agents.len(), depth).into_iter().enumerate() {
            for agent in &agents[a..b] {
                leaf_of[agent.index as usize] = leaf as u32;
            }
        }
        let mut tree = AgentTree {
            nodes: vec![TreeNode::default(); (2usize << depth) - 1],
            boxes: vec![FixedBox::default(); (2usize << depth) - 1],
            agents,
            leaf_of,
            depth,
        };
        tree.fit(exact);
        tree
    }

    /// Moves the agents to `grid_pos` and refits every box, keeping the tree's shape (its
    /// cost grows slowly as agents drift; the answers stay exact). Returns `false`, changing
    /// nothing, when the set of relevant agents differs from the tree's: then rebuild.
    pub fn refit(&mut self, grid_pos: &[[f32; 2]], exact: &ExactFrame) -> bool {
        let relevant = exact.relevant.iter().filter(|&&r| r).count();
        let same = relevant == self.agents.len()
            && self.leaf_of.len() == grid_pos.len()
            && self
                .agents
                .iter()
                .all(|a| exact.relevant.get(a.index as usize) == Some(&true));
        if !same {
            return false;
        }
        self.agents
            .par_iter_mut()
            .for_each(|a| a.pos = grid_pos[a.index as usize]);
        self.fit(exact);
        true
    }

    /// Recomputes every box, split and minimum index from the agents' slots (leaf ranges
    /// follow from `depth` and the agent count alone).
    fn fit(&mut self, exact: &ExactFrame) {
        let first_leaf = (1usize << self.depth) - 1;
        let ranges = leaf_ranges(self.agents.len(), self.depth);
        let agents = &self.agents;
        self.nodes[first_leaf..]
            .par_iter_mut()
            .zip(self.boxes[first_leaf..].par_iter_mut())
            .zip(ranges.par_iter())
            .for_each(|((node, fixed), &(a, b))| {
                (*node, *fixed) = leaf_node(&agents[a..b], a, exact)
            });
        // Inner nodes bottom-up (children follow their parents in heap order).
        for n in (0..first_leaf).rev() {
            let (l, r) = (2 * n + 1, 2 * n + 2);
            self.nodes[n] = union(&self.nodes[l], &self.nodes[r]);
            self.boxes[n] = self.boxes[l].union(&self.boxes[r]);
        }
    }

    /// The exact nearest agent to cell (i, j), ties to the lower index, starting from the
    /// candidate `hint` (an agent index, or [`NO_LABEL`]), for agents at `grid_pos` as the
    /// tree was built or refitted with `exact`; and which of the shader's three passes
    /// decided it. `budget` bounds each pass's loop iterations as in the shader. A hint in
    /// the tree starts the search at its leaf, climbing from there (a good hint then costs
    /// about one visit per level), else at the root.
    pub fn nearest(
        &self,
        grid_pos: &[[f32; 2]],
        exact: &ExactFrame,
        i: u32,
        j: u32,
        hint: u32,
        budget: u32,
    ) -> (u32, Decided) {
        let cell = Cell {
            q: [i as f32, j as f32],
            i,
            j,
            exact,
        };
        let start = if (hint as usize) < grid_pos.len() {
            cell.candidate(hint, grid_pos[hint as usize])
        } else {
            Best::NONE
        };
        let leaf = self.leaf_of.get(hint as usize).copied().unwrap_or(NO_LABEL);
        if let Some(k) = self.search(&cell, start, leaf, budget, false) {
            return (k, Decided::Fast);
        }
        if let Some(k) = self.search(&cell, start, leaf, budget, true) {
            return (k, Decided::Exact);
        }
        let best = grid_pos
            .iter()
            .enumerate()
            .fold(Best::NONE, |b, (k, &g)| {
                cell.better(b, cell.candidate(k as u32, g))
            })
            .k;
        (best, Decided::Fallback)
    }

    /// One pass of the shader's query (`certify` when `exact` is false, `exact_query` when
    /// true), from leaf `leaf` or, given [`NO_LABEL`], the root: `None` when the f32 pass meets a comparison only the exact distances decide, or
    /// when either pass would exceed `budget` iterations (one per node visit, a leaf's agents
    /// included).
    fn search(
        &self,
        cell: &Cell<'_>,
        start: Best,
        leaf: u32,
        budget: u32,
        exact: bool,
    ) -> Option<u32> {
        let mut best = start;
        // Stackless traversal: the current node is (level t, position p in its level); bit
        // b of `first` says which child was taken first `b` levels above the current one.
        // From a leaf, as if every level's first choice had led there.
        let (mut t, mut p, mut first) = if leaf == NO_LABEL {
            (0u32, 0u32, 0u32)
        } else {
            (self.depth, leaf, leaf)
        };
        let mut iterations = 0u32;
        loop {
            let n = ((1usize << t) - 1) + p as usize;
            let node = &self.nodes[n];
            let mut advance = true;
            if cell.may_hold_better(node, &self.boxes[n], &mut best, exact) {
                if t == self.depth {
                    for a in &self.agents[node.a as usize..(node.a + node.b) as usize] {
                        let c = cell.candidate(a.index, a.pos);
                        if exact {
                            best = cell.better(best, c);
                        } else {
                            match cell.order(&best, &c) {
                                Order::Better => best = c,
                                Order::Worse => {}
                                Order::Unsure => return None,
                            }
                        }
                    }
                } else {
                    let split = f32::from_bits(node.a);
                    let right = u32::from(cell.q[node.b as usize] >= split);
                    first = (first << 1) | right;
                    p = (p << 1) | right;
                    t += 1;
                    advance = false;
                }
            }
            if advance {
                // Climb past the levels where the current node is the second child taken,
                // then cross to the sibling.
                let taken_first = !(p ^ first) & ((1u32 << t) - 1);
                if taken_first == 0 {
                    return Some(best.k);
                }
                let c = taken_first.trailing_zeros();
                p = (p >> c) ^ 1;
                first >>= c;
                t -= c;
            }
            iterations += 1;
            if iterations > budget {
                return None;
            }
        }
    }
}

/// Which pass of the shader's query labelled a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decided {
    /// The f32 pass: every comparison's intervals were apart.
    Fast,
    /// The exact pass.
    Exact,
    /// The brute-force fallback (the exact pass ran out of budget).
    Fallback,
}

/// The f32 box, minimum index and split of two children.
fn union(l: &TreeNode, r: &TreeNode) -> TreeNode {
    let lo = [l.lo[0].min(r.lo[0]), l.lo[1].min(r.lo[1])];
    let hi = [l.hi[0].max(r.hi[0]), l.hi[1].max(r.hi[1])];
    // The axis `partition` split on: the wider side of the union (the same agents' box).
    let axis = usize::from(hi[1] - lo[1] > hi[0] - lo[0]);
    // On a box that is one point (duplicates) both children are as near: take the left,
    // which holds the lower indices, first.
    let split = if hi[axis] == lo[axis] {
        f32::INFINITY
    } else {
        r.lo[axis]
    };
    TreeNode {
        lo,
        hi,
        a: split.to_bits(),
        b: axis as u32,
        min_index: l.min_index.min(r.min_index),
        pad: 0,
    }
}

fn leaf_node(agents: &[TreeAgent], first: usize, exact: &ExactFrame) -> (TreeNode, FixedBox) {
    let mut node = TreeNode {
        lo: [f32::INFINITY; 2],
        hi: [f32::NEG_INFINITY; 2],
        a: first as u32,
        b: agents.len() as u32,
        min_index: NO_LABEL,
        pad: 0,
    };
    let (mut flo, mut fhi) = ([i64::MAX; 2], [i64::MIN; 2]);
    for a in agents {
        let f = exact.agents[a.index as usize];
        for axis in 0..2 {
            node.lo[axis] = node.lo[axis].min(a.pos[axis]);
            node.hi[axis] = node.hi[axis].max(a.pos[axis]);
            flo[axis] = flo[axis].min(f[axis]);
            fhi[axis] = fhi[axis].max(f[axis]);
        }
        node.min_index = node.min_index.min(a.index);
    }
    (node, FixedBox::new(flo, fhi))
}

/// The slots `[a, b)` of every leaf, left to right: each node's range is split at
/// `len / 2`, as [`partition`] splits.
fn leaf_ranges(n: usize, depth: u32) -> Vec<(usize, usize)> {
    let mut ranges = vec![(0usize, n)];
    for _ in 0..depth {
        ranges = ranges
            .into_iter()
            .flat_map(|(a, b)| {
                let mid = a + (b - a) / 2;
                [(a, mid), (mid, b)]
            })
            .collect();
    }
    ranges
}

/// Orders `agents` so that every node of a `depth`-level tree owns a contiguous slice, split
/// at its median along the wider side of its bounding box (ties by index, so the order is a
/// function of the input).
fn partition(agents: &mut [TreeAgent], depth: u32) {
    if depth == 0 || agents.len() < 2 {
        return;
    }
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for a in agents.iter() {
        for axis in 0..2 {
            lo[axis] = lo[axis].min(a.pos[axis]);
            hi[axis] = hi[axis].max(a.pos[axis]);
        }
    }
    let axis = usize::from(hi[1] - lo[1] > hi[0] - lo[0]);
    let mid = agents.len() / 2;
    agents.select_nth_unstable_by(mid, |a, b| {
        a.pos[axis]
            .total_cmp(&b.pos[axis])
            .then(a.index.cmp(&b.index))
    });
    let (left, right) = agents.split_at_mut(mid);
    if left.len() + right.len() >= PARALLEL_MIN {
        rayon::join(
            || partition(left, depth - 1),
            || partition(right, depth - 1),
        );
    } else {
        partition(left, depth - 1);
        partition(right, depth - 1);
    }
}

/// The best candidate so far: its f32 distance, that distance's error bound, its index and,
/// once computed, its exact distance.
#[derive(Clone, Copy, Debug)]
struct Best {
    d: f32,
    e: f32,
    k: u32,
    exact: Option<u128>,
}

impl Best {
    const NONE: Best = Best {
        d: f32::INFINITY,
        e: 0.0,
        k: NO_LABEL,
        exact: None,
    };
}

/// How a candidate compares with the best so far, by f32 intervals.
enum Order {
    Better,
    Worse,
    Unsure,
}

/// One query cell and what its comparisons need.
struct Cell<'a> {
    q: [f32; 2],
    i: u32,
    j: u32,
    exact: &'a ExactFrame,
}

impl Cell<'_> {
    /// Agent `k` at `g` as a candidate: its f32 distance and error bound.
    fn candidate(&self, k: u32, g: [f32; 2]) -> Best {
        let d = dist2_offsets(self.q[0] - g[0], self.q[1] - g[1], self.exact.metric);
        let mag = g[0].abs().max(g[1].abs()) + self.exact.g_floor;
        Best {
            d,
            e: err_bound(d, mag),
            k,
            exact: None,
        }
    }

    fn exact_of(&self, b: &mut Best) -> u128 {
        *b.exact
            .get_or_insert_with(|| self.exact.dist2(self.i, self.j, b.k))
    }

    /// Candidate `b` against the best so far `a` by their f32 intervals.
    fn order(&self, a: &Best, b: &Best) -> Order {
        if b.k == a.k {
            // The same agent again (the hint, met in its leaf).
            Order::Worse
        } else if a.k == NO_LABEL || b.d + b.e < a.d - a.e {
            Order::Better
        } else if b.d - b.e > a.d + a.e {
            Order::Worse
        } else {
            Order::Unsure
        }
    }

    /// The better of the best so far `a` and a candidate `b`: by f32 intervals where they
    /// are apart, else exactly (ties to the lower index).
    fn better(&self, mut a: Best, mut b: Best) -> Best {
        if b.k == NO_LABEL {
            return a;
        }
        match self.order(&a, &b) {
            Order::Better => b,
            Order::Worse => a,
            Order::Unsure => {
                let (xa, xb) = (self.exact_of(&mut a), self.exact_of(&mut b));
                if xb < xa || (xb == xa && b.k < a.k) {
                    b
                } else {
                    a
                }
            }
        }
    }

    /// Whether an agent of `node` could beat `best`. The f32 pass opens every node it
    /// cannot rule out; the exact pass also rules out, by the exact box distance, nodes that
    /// could only tie and hold no lower index (duplicates), computing `best`'s exact distance
    /// when only that decides.
    fn may_hold_better(
        &self,
        node: &TreeNode,
        fixed: &FixedBox,
        best: &mut Best,
        exact: bool,
    ) -> bool {
        if best.k == NO_LABEL {
            return true;
        }
        let off = |axis: usize| {
            let q = self.q[axis];
            if q < node.lo[axis] {
                node.lo[axis] - q
            } else if q > node.hi[axis] {
                q - node.hi[axis]
            } else {
                0.0
            }
        };
        let d = dist2_offsets(off(0), off(1), self.exact.metric);
        let e = err_bound(d, node.magnitude() + self.exact.g_floor);
        if d - e > best.d + best.e {
            return false;
        }
        if !exact || node.min_index < best.k {
            return true;
        }
        // Only a strictly nearer agent could win here.
        if d - e >= best.d + best.e {
            return false;
        }
        let bx = self.exact.box_dist2(self.i, self.j, fixed.lo(), fixed.hi());
        bx < self.exact_of(best)
    }
}

/// Exact labels (the CPU twin of the certified GPU labels), row-major, for agents at
/// `grid_pos` (grid units, f32, as the GPU sees them) with their fixed-point frame `exact`.
pub fn exact_labels(
    width: u32,
    height: u32,
    grid_pos: &[[f32; 2]],
    exact: &ExactFrame,
) -> Vec<u32> {
    let tree = AgentTree::build(grid_pos, exact);
    let mut out = vec![0u32; width as usize * height as usize];
    out.par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(j, row)| {
            for (i, label) in row.iter_mut().enumerate() {
                let (k, _) = tree.nearest(grid_pos, exact, i as u32, j as u32, NO_LABEL, u32::MAX);
                *label = k;
            }
        });
    out
}

#[cfg(test)]
mod tests;
