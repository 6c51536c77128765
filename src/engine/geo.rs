//! The CPU step with obstacles or a limited range: the one branch the CPU backend takes
//! off its obstacle-free path ([`super::cpu`]), so that path labels exactly as before.
//!
//! Inputs: the sampled Psi grid, the mask (when there are obstacles), the range (m, when
//! limited), agent positions. Labels: geodesic with obstacles
//! ([`crate::labels::geodesic::labels`]), else the exact Euclidean labels cut to the range
//! ([`crate::labels::geodesic::limit_to_range`]). Outputs: [`CellStats`] whose masses,
//! centroids and costs cover each agent's own cells only (the cost stays Euclidean:
//! `sum |c - p_k|^2 Psi dA` over the cell), neighbour pairs only between agents whose
//! cells share a side (a blocked or unowned cell between two cells separates them), and
//! [`CellStats::uncovered_mass`]: Psi over the free cells nobody owns. Blocked cells carry
//! no density.

use super::plan::StepPlan;
use crate::integrals::rows::RowSums;
use crate::integrals::{self, label_runs, AgentCell, CellStats};
use crate::labels::geodesic::{Bends, FirstBend};
use crate::labels::{self, geodesic, NO_LABEL};
use crate::obstacles::{Mask, AGENT_RADIUS};
use crate::world::Frame;
use glam::DVec2;

/// What the geodesic or range-limited step needs besides the density.
#[derive(Clone, Debug)]
pub(crate) struct GeoStep {
    /// The blocked cells, when there are obstacles.
    pub mask: Option<Mask>,
    /// The sensing range (m), when limited.
    pub range: Option<f64>,
    /// The mask grown for motion ([`GeoStep::new`]), when there are obstacles and
    /// something stays free.
    pub motion: Option<Mask>,
    /// The geodesic labelling's buffers, kept between steps.
    buffers: Scratch,
}

/// [`geodesic::Buffers`] behind a lock (a step is `&self`); a clone starts with none.
#[derive(Debug, Default)]
struct Scratch(std::sync::Mutex<geodesic::Buffers>);

impl Clone for Scratch {
    fn clone(&self) -> Scratch {
        Scratch::default()
    }
}

impl Scratch {
    fn lock(&self) -> std::sync::MutexGuard<'_, geodesic::Buffers> {
        // The buffers hold no invariant a panic mid-step could break beyond what the next
        // labelling restores (it overwrites every cell, and resizes wrong-sized slots).
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl GeoStep {
    /// The step for `mask` and `range`, with the motion mask: the obstacles grown by
    /// [`AGENT_RADIUS`] plus half a cell, rounded up to whole cells (the true obstacle edge
    /// lies within half a cell of the mask's, by the cell-centre rule), so a path through
    /// its free space keeps the agent's body out of every obstacle.
    pub fn new(frame: &Frame, mask: Option<Mask>, range: Option<f64>) -> GeoStep {
        let cell = frame.cell_size().min_element();
        let grow = ((AGENT_RADIUS + 0.5 * frame.cell_size().max_element()) / cell).ceil() as u32;
        let motion = mask.as_ref().and_then(|m| m.dilated(grow));
        GeoStep {
            mask,
            range,
            motion,
            buffers: Scratch::default(),
        }
    }

    /// The owner of every cell, [`NO_LABEL`] for blocked, unreached and out-of-range cells,
    /// and with obstacles the first path bends ([`geodesic::Geodesic::first`]). The
    /// distances are built only for a range's cut (and handed back to the buffers at once).
    fn labels(&self, frame: &Frame, positions: &[DVec2]) -> (Vec<u32>, Option<Bends>) {
        match &self.mask {
            Some(mask) => {
                let buffers = &mut *self.buffers.lock();
                match self.range {
                    None => {
                        let o = geodesic::owners_reusing(frame, mask, positions, buffers);
                        (o.labels, Some(o.first))
                    }
                    Some(r) => {
                        let g = geodesic::labels_reusing(frame, mask, positions, Some(r), buffers);
                        buffers.recycle(Vec::new(), g.distance);
                        (g.labels, Some(g.first))
                    }
                }
            }
            None => {
                // Not the row sweeps of the obstacle-free step, though they cost 15x less at
                // 1024^2, N = 100: they may settle a near-tie (to rounding) either way, and
                // the r-limited labels are exact against brute force, ties to the lower index.
                let mut l = labels::bucket_search::exact_labels(frame, positions);
                if let Some(r) = self.range {
                    geodesic::limit_to_range(frame, &mut l, positions, r);
                }
                (l, None)
            }
        }
    }

    /// One step's statistics from the sampled `psi` (row-major, f64) and its row sums
    /// `sums`: the label grid is integrated, searched for neighbours and for steering goals
    /// by its row runs ([`label_runs`]).
    pub fn integrate(
        &self,
        frame: &Frame,
        plan: &StepPlan,
        (psi, sums): (&[f64], &RowSums),
        bound: f64,
        positions: &[DVec2],
    ) -> CellStats {
        let (labels, geodesic) = self.labels(frame, positions);
        let runs = label_runs::runs_of(&labels, frame.grid.width as usize);
        let blocked = self.mask.as_ref().map(Mask::blocked_cells);
        // The neighbour pairs beside the integrals and the steering targets (which need the
        // integrals): the goals and targets are serial, and on two cores the other one
        // would otherwise idle through them.
        let ((agents, uncovered, targets), neighbours) = rayon::join(
            || {
                let (agents, uncovered) =
                    label_runs::integrate(frame, sums, psi, blocked, &runs, positions, bound);
                let targets = match (&self.mask, &geodesic) {
                    (Some(mask), Some(first)) => {
                        let w = runs.width as usize;
                        let spans = (0..runs.height()).flat_map(|j| {
                            runs.row(j)
                                .map(move |(a, e, k)| (j * w + a as usize..j * w + e as usize, k))
                        });
                        let motion = self.motion.as_ref();
                        let goals = goal_cells(frame, motion, &labels, spans, &agents);
                        Some(steer(
                            frame, mask, motion, &goals, first, &agents, positions,
                        ))
                    }
                    _ => None,
                };
                (agents, uncovered, targets)
            },
            || {
                if plan.neighbours {
                    let mut pairs = crate::neighbours::pairs_from_runs(&runs);
                    pairs.retain(|&(_, l)| l != NO_LABEL);
                    pairs
                } else {
                    Vec::new()
                }
            },
        );
        let labels = match geodesic {
            Some(_) if !plan.read_labels => {
                self.buffers.lock().recycle_labels(labels);
                None
            }
            _ => plan.read_labels.then_some(labels),
        };
        let mut stats = integrals::finish(agents, neighbours, labels);
        stats.uncovered_mass = uncovered;
        stats.targets = targets;
        stats
    }
}

/// Each agent's steering target with obstacles. The goal is the free point of its own cell
/// nearest its centroid: the centroid itself when its grid cell is the agent's, else the
/// centre of the agent's cell nearest it (a non-convex cell's centroid may lie in an
/// obstacle or in another agent's cell). The agent steers to the first bend of the geodesic
/// path to the goal's cell, or straight to the goal when it is in sight
/// ([`geodesic::Geodesic::first`]). When the path bends, the bend is taken from a
/// propagation of this agent alone over the motion mask (obstacles grown by the body
/// radius, [`GeoStep::new`]); when the agent or its goal lies in the grown margin, from
/// the step's own propagation, the obstacle corner pushed out along both axes away from
/// its blocked cell by [`AGENT_RADIUS`] plus half a cell. An agent with an empty cell keeps its position.
#[allow(clippy::too_many_arguments)]
pub(super) fn steering_targets(
    frame: &Frame,
    mask: &Mask,
    motion: Option<&Mask>,
    labels: &[u32],
    first: &(impl FirstBend + ?Sized),
    agents: &[AgentCell],
    positions: &[DVec2],
) -> Vec<DVec2> {
    let cells = labels.iter().enumerate().map(|(c, &l)| (c..c + 1, l));
    let goals = goal_cells(frame, motion, labels, cells, agents);
    steer(frame, mask, motion, &goals, first, agents, positions)
}

/// The goal cell of each agent (see [`steering_targets`]), keyed (in the margin, squared
/// distance to the centroid): the centroid's own cell (distance -1) when the agent owns it
/// outside the margin, else the nearest owned cell, ties to the lower index. `owned` lists
/// the label grid `labels` as ascending, disjoint spans of cells of one owner (single
/// cells or row runs): the spans of agents whose goal is their centroid's cell are skipped
/// whole.
fn goal_cells(
    frame: &Frame,
    motion: Option<&Mask>,
    labels: &[u32],
    owned: impl Iterator<Item = (std::ops::Range<usize>, u32)>,
    agents: &[AgentCell],
) -> Vec<Option<(bool, f64, usize)>> {
    let w = frame.grid.width;
    let n = agents.len();
    // Cells within the body's margin of an obstacle are goals only when the agent owns no
    // other cell.
    let margin = |c: usize| motion.is_some_and(|m| m.blocked_cells()[c]);
    let mut goal: Vec<Option<(bool, f64, usize)>> = agents
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let (i, j) = frame.clamped_cell(a.centroid);
            let c = (j * w + i) as usize;
            (labels[c] == k as u32 && !margin(c)).then_some((false, -1.0, c))
        })
        .collect();
    for (cells, l) in owned {
        let k = l as usize;
        if k >= n || goal[k].is_some_and(|g| g.1 < 0.0) {
            continue;
        }
        for c in cells {
            let d = (frame.cell_centre(c as u32 % w, c as u32 / w) - agents[k].centroid)
                .length_squared();
            let key = (margin(c), d);
            if goal[k].is_none_or(|g| key < (g.0, g.1)) {
                goal[k] = Some((key.0, d, c));
            }
        }
    }
    goal
}

/// Each agent's steering target from its goal cell ([`goal_cells`]) and the first bends of
/// the step's paths (see [`steering_targets`]).
fn steer(
    frame: &Frame,
    mask: &Mask,
    motion: Option<&Mask>,
    goal: &[Option<(bool, f64, usize)>],
    first: &(impl FirstBend + ?Sized),
    agents: &[AgentCell],
    positions: &[DVec2],
) -> Vec<DVec2> {
    let w = frame.grid.width;
    let n = agents.len();
    let cell = frame.cell_size();
    let to_world = |q: DVec2| DVec2::new(frame.world.x0, frame.world.y0) + (q + 0.5) * cell;
    (0..n)
        .map(|k| {
            let Some((_, d, c)) = goal[k] else {
                return nearest_free(frame, mask, motion, positions[k]);
            };
            let point = if d < 0.0 {
                agents[k].centroid
            } else {
                frame.cell_centre(c as u32 % w, c as u32 / w)
            };
            let Some(bend) = first.first_bend(c) else {
                return point;
            };
            // The path bends: route it through the grown obstacles' free space when both
            // ends lie in it (one single-source propagation for this agent).
            // The look-ahead is the first bend more than half a cell from the agent (an
            // agent standing on a bend steers to the next one).
            if let Some(motion) = motion {
                if let Some(bends) = geodesic::path_bends(frame, motion, positions[k], c) {
                    let near = 0.5 * cell.max_element();
                    return bends
                        .into_iter()
                        .map(to_world)
                        .find(|b| (*b - positions[k]).length() > near)
                        .unwrap_or(point);
                }
            }
            to_world(bend) + corner_push(mask, bend) * (DVec2::splat(AGENT_RADIUS) + 0.5 * cell)
        })
        .collect()
}

/// The unit direction (per axis: -1, 0 or 1) that moves a waypoint at a convex obstacle
/// corner away from the corner's one blocked cell; zero for a waypoint at a cell centre.
fn corner_push(mask: &Mask, q: DVec2) -> DVec2 {
    if q.x.fract() == 0.0 {
        return DVec2::ZERO;
    }
    let (u, v) = ((q.x + 0.5) as i64, (q.y + 0.5) as i64);
    let mut push = DVec2::ZERO;
    for (di, dj) in [(-1i64, -1i64), (0, -1), (-1, 0), (0, 0)] {
        if mask.blocked(u + di, v + dj) {
            // The blocked cell lies towards (2 di + 1, 2 dj + 1): push the other way.
            push -= DVec2::new((2 * di + 1) as f64, (2 * dj + 1) as f64);
        }
    }
    push.signum() * push.abs().min(DVec2::ONE)
}

/// For an agent that owns no cell (it stands in a blocked cell): the centre of the free cell
/// nearest to it, outside the motion margin when there is one, so it steps back out (ties
/// to the lower cell index). Searched in square rings around the agent's cell, stopping
/// once a ring lies farther than the best cell outside the margin: a few rings, where
/// scanning every cell cost a whole-grid pass per such agent.
fn nearest_free(frame: &Frame, mask: &Mask, motion: Option<&Mask>, p: DVec2) -> DVec2 {
    let (w, h) = (frame.grid.width as i64, frame.grid.height as i64);
    let margin = |i: i64, j: i64| motion.is_some_and(|m| m.blocked(i, j));
    let (ci, cj) = frame.clamped_cell(p);
    let (ci, cj) = (ci as i64, cj as i64);
    let side = frame.cell_size().min_element();
    // Best as (in the margin, squared distance, cell index, centre).
    let mut best: Option<(bool, f64, i64, DVec2)> = None;
    for r in 0..w.max(h) {
        // Every cell of ring r is at least (r - 1/2) cells from the agent along one axis
        // (the agent lies in its clamped cell or beyond the grid's edge): r - 1 is safe.
        let bound = ((r - 1).max(0) as f64 * side).powi(2);
        if best.is_some_and(|b| !b.0 && bound > b.1) {
            break;
        }
        let (j0, j1) = ((cj - r).max(0), (cj + r).min(h - 1));
        for j in j0..=j1 {
            let edge = j == cj - r || j == cj + r;
            let step = if edge { 1 } else { 2 * r.max(1) };
            let mut i = ci - r;
            while i <= ci + r {
                if (0..w).contains(&i) && !mask.blocked(i, j) {
                    let q = frame.cell_centre(i as u32, j as u32);
                    let key = (margin(i, j), (q - p).length_squared(), j * w + i);
                    if best.is_none_or(|b| key < (b.0, b.1, b.2)) {
                        best = Some((key.0, key.1, key.2, q));
                    }
                }
                i += step;
            }
        }
    }
    best.map_or(p, |b| b.3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};
    use rand::{Rng, SeedableRng};

    /// The ring search against a scan of every cell (the rule it replaces): the same centre
    /// on random masks with a motion margin, for agents inside, on the edge of and outside
    /// the grid, on rectangular cells.
    #[test]
    fn nearest_free_is_the_scan_of_every_cell() {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let world = World::new(0.0, 0.0, 6.0, 4.0).unwrap();
        let mut far = 0;
        for case in 0..60 {
            let (w, h) = (r.random_range(3..25u32), r.random_range(3..25u32));
            let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
            let fill = [0.2, 0.6, 0.95][case % 3];
            let mut blocked: Vec<bool> = (0..w * h).map(|_| r.random_bool(fill)).collect();
            blocked[r.random_range(0..(w * h) as usize)] = false;
            let mask = Mask::new(frame.grid, blocked).unwrap();
            let motion = mask.dilated(1);
            for _ in 0..20 {
                let p = DVec2::new(r.random_range(-2.0..8.0), r.random_range(-2.0..6.0));
                let scan = mask
                    .blocked_cells()
                    .iter()
                    .enumerate()
                    .filter(|(_, &b)| !b)
                    .map(|(c, _)| {
                        let q = frame.cell_centre(c as u32 % w, c as u32 / w);
                        let m = motion.as_ref().is_some_and(|m| m.blocked_cells()[c]);
                        ((m, (q - p).length_squared()), q)
                    })
                    .min_by(|a, b| a.0.partial_cmp(&b.0).unwrap())
                    .map(|(_, q)| q)
                    .unwrap();
                let ring = nearest_free(&frame, &mask, motion.as_ref(), p);
                assert_eq!(ring, scan, "case {case}: {w}x{h}, agent {p}");
                far += usize::from((ring - p).length() > 1.0);
            }
        }
        assert!(far > 100, "{far}");
    }
}
