//! An exact nearest-agent k-d tree: the search behind [`super::Locator`] wherever its bucket
//! grid cannot certify an answer from the 3x3 buckets around a query.
//!
//! Input: agent positions (finite). Output: for a query point, the agent with the smallest
//! f64 squared distance `(q - p).length_squared()`, ties to the lowest index: the same answer
//! as a brute-force scan, for any arrangement of agents.
//!
//! Why a tree: the bucket grid's cost depends on how evenly the agents fill their bounding
//! box. 1e5 agents at one point, in a tight cluster or on a line put thousands in one bucket,
//! and a query outside the agents' box searched ring after ring of buckets (54 s for 1e5
//! coincident agents on 256^2 against 0.1 s for random ones). The tree splits at the median
//! of the wider side of each node's box, so every leaf holds at most [`LEAF`] agents however
//! they lie, and a query visits only the nodes whose box could hold an agent at least as
//! near as the best so far.
//!
//! Agents on a line or a curve at an angle to the axes need more than boxes: a leaf's box
//! around a short diagonal segment is as wide as it is long, so a query far away cannot rule
//! out the thousand agents whose distances differ from the best by less than that width
//! (9.6 s for 1e5 agents on the diagonal of 1024^2). Every node therefore also keeps an
//! oriented box, aligned with its agents' direction of greatest spread, which is as thin as
//! the segment (or an arc's sagitta); a node whose oriented box is much thinner than its
//! axis-aligned one is bounded by it, any other by the axis-aligned box (cheaper).
//!
//! Invariants: a node's boxes contain its agents and `min_index` is the lowest index among
//! them. A node is skipped when its lower bound is farther than the best distance, or
//! exactly as far and it holds no lower index. The axis-aligned box distance is computed
//! with the same f64 operations as a point's, and rounding is monotone, so it never exceeds
//! the computed distance of an agent inside; the oriented box distance is shrunk by a bound
//! on its rounding first. So the search is exact. Coincident agents split by index, so even a million agents
//! at one point cost O(log N) per query: the lower-index half is searched first and the rest
//! is skipped by its `min_index`.

use glam::DVec2;

/// Most agents in a leaf.
const LEAF: usize = 8;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec2,
    hi: DVec2,
    /// The oriented box holding the node's agents: `along.0 <= axis . p <= along.1` and
    /// `across.0 <= axis.perp() . p <= across.1`, `axis` (about) a unit vector along their
    /// direction of greatest spread.
    axis: DVec2,
    along: (f64, f64),
    across: (f64, f64),
    /// Whether the oriented box is the tighter bound, by area.
    oriented: bool,
    /// The lowest agent index below this node.
    min_index: u32,
    /// Leaf: the agents `start..end` of [`KdTree::items`]. Unused for an inner node.
    start: u32,
    end: u32,
    /// An inner node's first child; the second follows it. 0 for a leaf.
    child: u32,
}

impl Node {
    /// A leaf with no agents, before [`KdTree::build`] fills it.
    const EMPTY: Node = Node {
        lo: DVec2::ZERO,
        hi: DVec2::ZERO,
        axis: DVec2::X,
        along: (f64::NEG_INFINITY, f64::INFINITY),
        across: (f64::NEG_INFINITY, f64::INFINITY),
        oriented: false,
        min_index: u32::MAX,
        start: 0,
        end: 0,
        child: 0,
    };
}

/// The tree over a fixed set of agents.
#[derive(Debug)]
pub(crate) struct KdTree {
    nodes: Vec<Node>,
    /// Agent indices in leaf order.
    items: Vec<u32>,
    /// Their positions, in the same order.
    points: Vec<DVec2>,
    /// The part of an oriented box distance's rounding allowance due to the agents:
    /// [`ROTATION_ROUNDING`] times their largest `|p.x| + |p.y|`.
    slack: f64,
}

/// Relative rounding allowance of oriented box distances (per metre of the coordinates'
/// magnitude): far above the few ulps a dot product and its comparison can be off by, far
/// below anything that would weaken the bound.
const ROTATION_ROUNDING: f64 = 1e-13;

/// Squared distance from `q` to the box `[lo, hi]`, with the operations of
/// `(q - p).length_squared()` so that it bounds the computed distance of any point inside.
#[inline(always)]
fn box_distance(q: DVec2, lo: DVec2, hi: DVec2) -> f64 {
    let axis = |v: f64, lo: f64, hi: f64| {
        if v < lo {
            v - lo
        } else if v > hi {
            v - hi
        } else {
            0.0
        }
    };
    DVec2::new(axis(q.x, lo.x, hi.x), axis(q.y, lo.y, hi.y)).length_squared()
}

impl KdTree {
    /// Builds the tree over `agents` (index, position); O(N log N).
    pub(crate) fn new(mut agents: Vec<(u32, DVec2)>) -> KdTree {
        let largest = agents
            .iter()
            .fold(0.0f64, |m, a| m.max(a.1.x.abs() + a.1.y.abs()));
        let mut tree = KdTree {
            nodes: Vec::with_capacity(2 * agents.len().div_ceil(LEAF) + 1),
            items: Vec::new(),
            points: Vec::new(),
            slack: ROTATION_ROUNDING * largest,
        };
        tree.nodes.push(Node::EMPTY);
        tree.build(0, &mut agents, 0);
        tree.items = agents.iter().map(|a| a.0).collect();
        tree.points = agents.iter().map(|a| a.1).collect();
        tree
    }

    /// Fills node `at` with `agents` (which start at `offset` in leaf order) and its subtree.
    fn build(&mut self, at: usize, agents: &mut [(u32, DVec2)], offset: usize) {
        let (lo, hi, min_index) = agents.iter().fold(
            (
                DVec2::splat(f64::INFINITY),
                DVec2::splat(f64::NEG_INFINITY),
                u32::MAX,
            ),
            |(lo, hi, m), &(k, p)| (lo.min(p), hi.max(p), m.min(k)),
        );
        let axis = major_axis(agents);
        let range = |v: DVec2| {
            agents
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    let s = v.dot(p.1);
                    (a.min(s), b.max(s))
                })
        };
        let (along, across) = (range(axis), range(axis.perp()));
        let extent = hi - lo;
        let oriented = (along.1 - along.0) * (across.1 - across.0) < 0.25 * extent.x * extent.y;
        let node = &mut self.nodes[at];
        (node.lo, node.hi, node.min_index) = (lo, hi, min_index);
        (node.axis, node.along, node.across, node.oriented) = (axis, along, across, oriented);
        if agents.len() <= LEAF {
            node.start = offset as u32;
            node.end = (offset + agents.len()) as u32;
            return;
        }
        // The median of the wider side; equal coordinates split by index, so coincident
        // agents still form a balanced subtree ordered by index.
        let extent = hi - lo;
        let key = |a: &(u32, DVec2)| if extent.x >= extent.y { a.1.x } else { a.1.y };
        let mid = agents.len() / 2;
        agents.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)).then(a.0.cmp(&b.0)));
        let child = self.nodes.len();
        self.nodes[at].child = child as u32;
        self.nodes.extend([Node::EMPTY; 2]);
        let (left, right) = agents.split_at_mut(mid);
        self.build(child, left, offset);
        self.build(child + 1, right, offset + mid);
    }

    /// The nearest agent to `q` as `(squared distance, index)`, starting from `best`: a
    /// candidate already known, such as the previous query's answer (its exact distance from
    /// `q`, computed as `(q - p).length_squared()`), or `(f64::INFINITY, u32::MAX)`.
    pub(crate) fn nearest(&self, q: DVec2, mut best: (f64, u32)) -> (f64, u32) {
        let skip = |d: f64, node: &Node, best: (f64, u32)| {
            d > best.0 || (d == best.0 && node.min_index > best.1)
        };
        let slack = ROTATION_ROUNDING * (q.x.abs() + q.y.abs()) + self.slack;
        let outside = |s: f64, (lo, hi): (f64, f64)| ((lo - s).max(s - hi) - slack).max(0.0);
        let bound = |n: &Node| {
            if n.oriented {
                let u = outside(n.axis.dot(q), n.along);
                let v = outside(n.axis.perp().dot(q), n.across);
                (u * u + v * v) * (1.0 - ROTATION_ROUNDING)
            } else {
                box_distance(q, n.lo, n.hi)
            }
        };
        // Pending far children with their box distances; the depth is at most
        // log2(N / LEAF) + 1 < 64 for any u32 agent count.
        let mut stack = [(0u32, 0.0f64); 64];
        let mut top = 0;
        let mut at = 0usize;
        let root = &self.nodes[0];
        if skip(bound(root), root, best) {
            return best;
        }
        loop {
            let node = &self.nodes[at];
            if node.child == 0 {
                let span = node.start as usize..node.end as usize;
                for (&k, &p) in self.items[span.clone()].iter().zip(&self.points[span]) {
                    let d = (q - p).length_squared();
                    if d < best.0 || (d == best.0 && k < best.1) {
                        best = (d, k);
                    }
                }
            } else {
                let (a, b) = (node.child as usize, node.child as usize + 1);
                let (na, nb) = (&self.nodes[a], &self.nodes[b]);
                let (da, db) = (bound(na), bound(nb));
                let a_first = da < db || (da == db && na.min_index < nb.min_index);
                let ((near, dn), (far, df)) = if a_first {
                    ((a, da), (b, db))
                } else {
                    ((b, db), (a, da))
                };
                if !skip(df, &self.nodes[far], best) {
                    stack[top] = (far as u32, df);
                    top += 1;
                }
                if !skip(dn, &self.nodes[near], best) {
                    at = near;
                    continue;
                }
            }
            // The next pending node that can still hold a better agent.
            loop {
                if top == 0 {
                    return best;
                }
                top -= 1;
                let (n, d) = stack[top];
                if !skip(d, &self.nodes[n as usize], best) {
                    at = n as usize;
                    break;
                }
            }
        }
    }
}

/// A unit vector along the direction in which `agents` spread most (the eigenvector of the
/// largest eigenvalue of their covariance), so the box aligned with it is thinnest across.
fn major_axis(agents: &[(u32, DVec2)]) -> DVec2 {
    let n = agents.len() as f64;
    let mean = agents.iter().fold(DVec2::ZERO, |m, a| m + a.1) / n;
    let (sxx, sxy, syy) = agents.iter().fold((0.0, 0.0, 0.0), |(xx, xy, yy), a| {
        let d = a.1 - mean;
        (xx + d.x * d.x, xy + d.x * d.y, yy + d.y * d.y)
    });
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let axis = DVec2::new(angle.cos(), angle.sin());
    if axis.is_finite() {
        axis
    } else {
        DVec2::X
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[DVec2], q: DVec2) -> (f64, u32) {
        points
            .iter()
            .enumerate()
            .fold((f64::INFINITY, u32::MAX), |best, (k, &p)| {
                let d = (q - p).length_squared();
                if d < best.0 || (d == best.0 && (k as u32) < best.1) {
                    (d, k as u32)
                } else {
                    best
                }
            })
    }

    fn lcg(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn matches_brute_force_on_degenerate_sets() {
        let mut r = lcg(7);
        let sets: Vec<Vec<DVec2>> = vec![
            vec![DVec2::new(3.0, 4.0); 500],
            (0..500).map(|_| DVec2::new(r() * 10.0, 5.0)).collect(),
            (0..500).map(|_| DVec2::new(2.0, r() * 10.0)).collect(),
            (0..500)
                .map(|k| DVec2::splat((k % 50) as f64 * 0.2))
                .collect(),
            (0..400)
                .map(|k| DVec2::new((k % 20) as f64 * 0.5, (k / 20) as f64 * 0.5))
                .collect(),
            (0..500)
                .map(|_| DVec2::new(5.0 + r() * 1e-9, 5.0 + r() * 1e-9))
                .collect(),
            (0..500)
                .map(|_| DVec2::new(r() * 10.0, r() * 10.0))
                .collect(),
        ];
        for (s, points) in sets.iter().enumerate() {
            let tree = KdTree::new(
                points
                    .iter()
                    .enumerate()
                    .map(|(k, &p)| (k as u32, p))
                    .collect(),
            );
            for t in 0..2000 {
                // Queries on the lattice (exact ties) and at random, inside and far outside.
                let q = if t % 2 == 0 {
                    DVec2::new((t % 80) as f64 * 0.25 - 5.0, (t / 80) as f64 * 0.25 - 1.0)
                } else {
                    DVec2::new(r() * 40.0 - 15.0, r() * 40.0 - 15.0)
                };
                let want = brute(points, q);
                assert_eq!(
                    tree.nearest(q, (f64::INFINITY, u32::MAX)),
                    want,
                    "set {s} {q}"
                );
                // Any true candidate as a start gives the same answer.
                let k = (t * 7919) % points.len();
                let hint = ((q - points[k]).length_squared(), k as u32);
                assert_eq!(tree.nearest(q, hint), want, "set {s} {q} from {k}");
            }
        }
    }
}
