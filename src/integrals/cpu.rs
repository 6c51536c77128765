//! The exact f64 reference for the integral stage, and the banded summation it shares with
//! the row-run path ([`super::rows`]).
//!
//! Rows are split into a fixed number of bands that depends only on the grid and the agent
//! count, each band is summed in row-major order on its own thread and the bands are added
//! in order, so the result does not depend on the thread count or scheduling.
//!
//! Psi is summed scaled by a power of two (`integrals::sum_scale`) so no sum overflows, and
//! the emptiness rule counts a zero mass as empty (a density that is zero everywhere, where
//! the threshold is zero too, gives every agent its own position, not 0/0).

use super::{empty_threshold, AgentCell};
use crate::labels::bucket_search::{is_permutation, split_by, SpatialOrder};
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;
use std::ops::Range;

mod tile_sums;

use tile_sums::{sum_tile, RunList};

/// One agent's running sums, in scaled Psi units (`Psi * s`, [`super::sum_scale`]) and
/// cell-index coordinates (cell (i, j)'s centre
/// at (i, j)): `sum Psi`, `sum Psi i`, `sum Psi j`, `sum Psi |c - p|^2` (m^2), cells.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Acc {
    pub mass: f64,
    pub mi: f64,
    pub mj: f64,
    pub cost: f64,
    pub cells: u32,
}

impl Acc {
    fn merge(&mut self, o: &Acc) {
        self.mass += o.mass;
        self.mi += o.mi;
        self.mj += o.mj;
        self.cost += o.cost;
        self.cells += o.cells;
    }
}

/// Sums `n` agents' [`Acc`]s over `rows` rows: `add_row(j, accs)` adds row `j`. `work` (the
/// number of items per step, cells or runs) sizes the bands: enough to keep both cores busy,
/// few enough that the per-band accumulators (40 B per agent each, freshly allocated) stay
/// within about a quarter of the items' count: at 10^5 agents on 1024^2 cells, 2 bands
/// rather than 10 (whose 40 MB of first-touch page faults cost more than the sums).
pub(crate) fn banded(
    rows: usize,
    n: usize,
    work: usize,
    add_row: impl Fn(usize, &mut [Acc]) + Sync + Send,
) -> Vec<Acc> {
    banded_with(rows, n, work, || (), |j, acc, _| add_row(j, acc))
}

/// [`banded`] with per-band scratch space `S` made by `scratch()` and handed to every row of
/// the band.
pub(crate) fn banded_with<S>(
    rows: usize,
    n: usize,
    work: usize,
    scratch: impl Fn() -> S + Sync + Send,
    add_row: impl Fn(usize, &mut [Acc], &mut S) + Sync + Send,
) -> Vec<Acc> {
    let bands = (work / (4 * n.max(1))).clamp(1, 16).min(rows.max(1));
    let per = rows.div_ceil(bands);
    let partial: Vec<Vec<Acc>> = crate::parallel::map_indexed(bands, work, |b| {
        let mut acc = vec![Acc::default(); n];
        let mut s = scratch();
        for j in b * per..((b + 1) * per).min(rows) {
            add_row(j, &mut acc, &mut s);
        }
        acc
    });
    let mut total = vec![Acc::default(); n];
    for band in &partial {
        for (t, a) in total.iter_mut().zip(band) {
            t.merge(a);
        }
    }
    total
}

/// The physical integrals from sums of `Psi * scale`, with the emptiness rule both backends
/// share. The rule is applied to the scaled mass against the scaled threshold, which is exact
/// (powers of two), so it does not depend on the scale.
pub(crate) fn finish(
    frame: &Frame,
    sums: Vec<Acc>,
    positions: &[DVec2],
    bound: f64,
    scale: f64,
) -> Vec<AgentCell> {
    let rule = Finish::new(frame, bound, scale);
    let cell = |(a, &p): (Acc, &DVec2)| rule.cell(&a, p);
    // Each agent on its own, so in parallel for many (the order of the output is kept).
    if sums.len() < crate::parallel::SMALL_WORK {
        sums.into_iter().zip(positions).map(cell).collect()
    } else {
        sums.into_par_iter().zip(positions).map(cell).collect()
    }
}

/// [`finish`]'s rule for one agent, its constants computed once.
struct Finish {
    d: DVec2,
    origin: DVec2,
    area: f64,
    threshold: f64,
    unscale: f64,
}

impl Finish {
    /// A placeholder result (an empty cell at the origin), for memory about to be overwritten.
    const EMPTY: AgentCell = AgentCell {
        mass: 0.0,
        centroid: DVec2::ZERO,
        cost: 0.0,
        cells: 0,
        empty: true,
    };

    fn new(frame: &Frame, bound: f64, scale: f64) -> Finish {
        let d = frame.cell_size();
        let area = d.x * d.y;
        Finish {
            d,
            origin: DVec2::new(frame.world.x0, frame.world.y0),
            area,
            threshold: empty_threshold(bound * scale, area),
            unscale: 1.0 / scale,
        }
    }

    /// The integrals of the agent at `p` with sums `a`.
    #[inline]
    fn cell(&self, a: &Acc, p: DVec2) -> AgentCell {
        let mass = a.mass * self.area;
        if a.cells == 0 || mass <= 0.0 || mass < self.threshold {
            AgentCell {
                mass: 0.0,
                centroid: p,
                cost: 0.0,
                cells: a.cells,
                empty: true,
            }
        } else {
            AgentCell {
                mass: mass * self.unscale,
                centroid: DVec2::new(
                    self.origin.x + (a.mi / a.mass + 0.5) * self.d.x,
                    self.origin.y + (a.mj / a.mass + 0.5) * self.d.y,
                ),
                cost: (a.cost * self.area).max(0.0) * self.unscale,
                cells: a.cells,
                empty: false,
            }
        }
    }
}

/// Integrals of every agent from f64 Psi samples and labels. `bound` is the density's upper
/// bound, which sets the emptiness threshold shared with the GPU.
pub fn integrate(
    frame: &Frame,
    psi: &[f64],
    labels: &[u32],
    positions: &[DVec2],
    bound: f64,
) -> Vec<AgentCell> {
    let w = frame.grid.width as usize;
    let scale = super::sum_scale(bound);
    let sums = banded(
        frame.grid.height as usize,
        positions.len(),
        frame.grid.cells(),
        |j, acc| {
            for i in 0..w {
                let idx = j * w + i;
                let k = labels[idx] as usize;
                let Some(a) = acc.get_mut(k) else { continue };
                let m = psi[idx] * scale;
                a.mass += m;
                a.mi += m * i as f64;
                a.mj += m * j as f64;
                a.cost +=
                    m * (frame.cell_centre(i as u32, j as u32) - positions[k]).length_squared();
                a.cells += 1;
            }
        },
    );
    finish(frame, sums, positions, bound, scale)
}

/// One agent's sums in a spread step ([`Acc`] without the cell count, which
/// [`SpreadSums::cells`] keeps apart when costs are summed; without costs the `cost` lane
/// counts the cells instead, so that a run is added to its agent in one vector addition):
/// 32 bytes aligned to 32, so that the write-back's read of an agent's sums, which jumps
/// through the array, fetches one cache line (a 40-byte [`Acc`] straddles two in 5 of every
/// 8 places).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub(crate) struct Moments {
    mass: f64,
    mi: f64,
    mj: f64,
    cost: f64,
}

impl Moments {
    /// These sums with the cell count `cells`, as [`Finish::cell`] takes them; `None` when
    /// the last lane holds the count instead of a cost (a step without costs, whose cost is
    /// then 0).
    #[inline(always)]
    fn with_cells(&self, cells: Option<u32>) -> Acc {
        let (cost, cells) = match cells {
            Some(cells) => (self.cost, cells),
            // The count is an integer below 2^32, exact in f64.
            None => (0.0, self.cost as u32),
        };
        Acc {
            mass: self.mass,
            mi: self.mi,
            mj: self.mj,
            cost,
            cells,
        }
    }

    #[inline(always)]
    fn add(&mut self, o: &Moments) {
        self.mass += o.mass;
        self.mi += o.mi;
        self.mj += o.mj;
        self.cost += o.cost;
    }
}

/// The sums of a spread step ([`integrate_spatial`]), kept between steps: one accumulator per
/// agent in sorted order and its cell count (when costs are summed), and the label grid in
/// sorted indices.
#[derive(Debug, Default)]
pub(crate) struct SpreadSums {
    acc: Vec<Moments>,
    cells: Vec<u32>,
    /// Sorted index of every cell's nearest agent, row-major, when the step asked for labels.
    pub labels: Vec<u32>,
    /// Each band's kept-aside runs, kept (cleared, not freed) between steps: a band's list
    /// grown afresh every step had the allocator trim and fault in its pages again (with
    /// the sort's row scratch, about 170 page faults a step at 1024^2 x 10^6, session 16).
    asides: Vec<Vec<Aside>>,
}

/// How many agents ahead of its store [`integrate_spatial`] asks for the cache lines of an
/// agent's result: the stores land at random input indices, each a cache miss, and the
/// finishing arithmetic between them keeps few of those misses in flight without the hint
/// (measured at 1024^2 x 10^6, session 8: a fifth to a third fewer samples in the stores).
/// 64 rather than session 8's 16: since the bands finish their agents as their sums end
/// (session 14) a store's miss takes longer than 16 agents' arithmetic, and the bands of a
/// 1024^2 x 10^6 step took 10.4 to 10.8 ms against 11.7 to 11.8 ms at 16 (two threads,
/// session 17, alternated; 128 and 256 no better).
const STORE_AHEAD: usize = 64;

/// Where the bands of [`integrate_spatial`] write their agents' results, in input order:
/// shared between threads only as a base pointer.
struct Results(*mut AgentCell);
// SAFETY: the bands write through the pointer to disjoint elements only (the agents of a
// band, at their input indices: see `integrate_spatial`).
unsafe impl Sync for Results {}

/// Labels and integrates a spread swarm in one pass over the grid, in the spatial order of
/// [`SpatialOrder`]: each band of bucket rows zeroes and sums into the accumulators of its
/// own agents (a contiguous range of sorted indices, so the sums touch memory in order and
/// the bands write disjoint memory), with the rare cell owned from another band kept aside
/// and added after all bands, in band order, so the result does not depend on the thread
/// count. Returns the integrals in input order, in `out`'s memory (its old contents are
/// overwritten; a caller that hands back the last step's vector spares a step the page
/// faults of a fresh one, 40 MB at a million agents), and, when `want_labels`, leaves the
/// label grid in sorted indices in `sums.labels` ([`SpatialOrder::input_index`] maps them
/// back). `sums` is reused: with `out` handed back a step allocates nothing per agent.
///
/// Error budget: the same f64 terms as [`integrate`] (`Psi s`, its moments, `Psi s |c - p|^2`
/// with the labelling's own distance), summed per agent in a different order: within a few
/// ulps per cell of the agent's sums, i.e. relative 1e-13 for any cell of fewer than a
/// million grid cells. With `costs` off every cost is 0 (not summed: the accumulators' last
/// lane counts the cells instead, and `sums.cells` is left alone).
///
/// Each band finishes its own agents as soon as its sums are done, while their accumulators
/// are still in cache, and stores the results at their input indices (the agents whose sums
/// took a kept-aside cell are finished again after those are added). The totals come back
/// beside the results ([`SpreadTotals`]), summed by the bands as they finish, so that no
/// serial pass reads the 40 MB of results again (4 ms of a 44 ms step at 1024^2 x 10^6 on
/// two threads, session 14). Until session 7 a
/// separate pass gathered the results in input order, reading each agent's accumulator from
/// memory at a random place, after a scatter of every agent's sorted index: together a
/// quarter of a step at 1024^2 x 10^6.
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate_spatial(
    frame: &Frame,
    psi: &[f64],
    order: &SpatialOrder<'_>,
    bound: f64,
    want_labels: bool,
    costs: bool,
    sums: &mut SpreadSums,
    mut out: Vec<AgentCell>,
) -> (Vec<AgentCell>, SpreadTotals) {
    let w = frame.grid.width as usize;
    let n = order.input_indices().len();
    let scale = super::sum_scale(bound);
    let rows = order.bucket_rows();
    // A fixed band count (grid and agents only), several per core for balance.
    let per_band = rows.div_ceil(32).max(1);
    let bands: Vec<Range<usize>> = (0..rows.div_ceil(per_band))
        .map(|b| b * per_band..((b + 1) * per_band).min(rows))
        .collect();
    let SpreadSums {
        acc,
        cells: counts,
        labels,
        asides,
    } = sums;
    asides.resize_with(bands.len(), Vec::new);
    // Only the lengths are set here (kept from the last step at the same N); every band
    // zeroes its own accumulators, in parallel and just before it sums into them.
    let owned: Vec<Range<usize>> = bands
        .iter()
        .map(|b| order.sorted_range(b.clone()))
        .collect();
    crate::huge_pages::reserve(acc, n);
    acc.resize(n, Moments::default());
    if costs {
        crate::huge_pages::reserve(counts, n);
        counts.resize(n, 0);
    }
    // Without costs the counts are the accumulators' last lane: `counts` is not split.
    let counted: &[Range<usize>] = if costs { &owned } else { &[] };
    labels.resize(if want_labels { frame.grid.cells() } else { 0 }, 0);
    debug_assert!(owned.first().is_none_or(|r| r.start == 0));
    debug_assert!(owned.last().is_none_or(|r| r.end == n));
    let cells: Vec<Range<usize>> = bands
        .iter()
        .map(|b| {
            let r = order.cell_rows(b.clone());
            if want_labels {
                r.start * w..r.end * w
            } else {
                0..0
            }
        })
        .collect();
    // The results' memory: the last step's (every element is overwritten below), else a
    // fresh one of the right length, a placeholder written once (in parallel for many, so
    // that the first step's page faults of 40 MB at a million agents are spread too).
    if out.len() != n {
        out.clear();
        crate::huge_pages::reserve(&mut out, n);
        if n < crate::parallel::SMALL_WORK {
            out.resize(n, Finish::EMPTY);
        } else {
            out.par_extend(rayon::iter::repeat_n(Finish::EMPTY, n));
        }
    }
    let index = order.input_indices();
    debug_assert!(is_permutation(index, n));
    let results = Results(out.as_mut_ptr());
    let rule = Finish::new(frame, bound, scale);
    let accs = split_by(acc, &owned);
    let mut band_counts = split_by(counts, counted);
    band_counts.resize_with(owned.len(), Default::default);
    let grids = split_by(labels, &cells);
    type Band<'b> = (&'b mut [Moments], &'b mut [u32]);
    type BandJob<'b> = (
        ((&'b Range<usize>, Band<'b>), &'b mut [u32]),
        &'b mut Vec<Aside>,
    );
    let shared = BandInputs {
        order,
        psi,
        w,
        scale,
        results: &results,
        rule: &rule,
    };
    let band = |(((mine, (acc, counts)), labels), aside): BandJob<'_>| {
        aside.clear();
        if costs {
            sum_band::<true>(&shared, mine.clone(), (acc, counts), labels, aside)
        } else {
            sum_band::<false>(&shared, mine.clone(), (acc, counts), labels, aside)
        }
    };
    let pieces: Vec<Band<'_>> = accs.into_iter().zip(band_counts).collect();
    let parts: Vec<SpreadTotals> = bands
        .par_iter()
        .zip(pieces)
        .zip(grids)
        .zip(&mut asides[..])
        .map(band)
        .collect();
    // The bands' totals in band order (fixed by the grid and N, not the thread count).
    let mut totals = parts.iter().fold(SpreadTotals::default(), |t, b| t.plus(b));
    let parts = &asides[..];
    for (s, a, cells) in parts.iter().flatten() {
        acc[*s as usize].add(a);
        if costs {
            counts[*s as usize] += cells;
        }
    }
    // The agents that took a kept-aside cell, finished again from their full sums; the
    // totals trade each one's band result for the full one (an agent met again trades its
    // full result for itself: no change).
    for &(s, _, _) in parts.iter().flatten() {
        let s = s as usize;
        let cells = costs.then(|| counts[s]);
        let cell = rule.cell(&acc[s].with_cells(cells), order.sorted_position(s));
        let old = &mut out[index[s] as usize];
        totals.mass += cell.mass - old.mass;
        totals.cost += cell.cost - old.cost;
        *old = cell;
    }
    (out, totals)
}

/// The sums of all masses and of all costs of a spread step, as [`integrate_spatial`] adds
/// them: each band's agents in sorted order, the bands in order, then each agent finished
/// again after its kept-aside cells as the difference of its two results. So they are not
/// the bits of a sum in input order, but as near the exact sums (a rounding a term), and
/// the same for any thread count.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct SpreadTotals {
    /// Sum of the agents' masses.
    pub mass: f64,
    /// Sum of the agents' costs.
    pub cost: f64,
}

impl SpreadTotals {
    fn plus(self, o: &SpreadTotals) -> SpreadTotals {
        SpreadTotals {
            mass: self.mass + o.mass,
            cost: self.cost + o.cost,
        }
    }
}

/// A run a band summed for an agent of another band: its sorted index, sums and cells.
type Aside = (u32, Moments, u32);

/// What every band of [`integrate_spatial`] reads.
struct BandInputs<'a, 'o> {
    order: &'a SpatialOrder<'o>,
    psi: &'a [f64],
    w: usize,
    scale: f64,
    results: &'a Results,
    rule: &'a Finish,
}

/// One band of [`integrate_spatial`]: labels and sums bucket rows `mine` into its agents'
/// accumulators `acc` (and, with `COSTS`, cell counts `counts`; without, the accumulators'
/// last lane counts the cells), finishes its agents into their results at their input
/// indices, pushes to `aside` (empty) the runs it found owned by agents of other bands, and
/// returns the totals of the results it stored (in sorted order). Generic over
/// `COSTS` so that each run's flush stays inlined in the tile sums.
fn sum_band<const COSTS: bool>(
    inputs: &BandInputs<'_, '_>,
    mine: Range<usize>,
    (acc, counts): (&mut [Moments], &mut [u32]),
    labels: &mut [u32],
    aside: &mut Vec<Aside>,
) -> SpreadTotals {
    let BandInputs {
        order,
        psi,
        w,
        scale,
        results,
        rule,
    } = *inputs;
    let index = order.input_indices();
    let n = index.len();
    acc.fill(Moments::default());
    counts.fill(0);
    let from = order.sorted_range(mine.clone()).start;
    let mut runs = RunList::default();
    // Without costs `sum`'s last lane is the run's count (`cells` is 0, `counts` empty).
    let mut flush = |s: u32, sum: Moments, cells: u32| {
        let at = (s as usize).wrapping_sub(from);
        match acc.get_mut(at) {
            Some(a) => {
                a.add(&sum);
                if COSTS {
                    counts[at] += cells;
                }
            }
            None => aside.push((s, sum, cells)),
        }
    };
    order.label_rows(mine, labels, COSTS, |t| {
        sum_tile::<COSTS>(t, psi, w, scale, &mut runs, &mut flush)
    });
    let mut totals = SpreadTotals::default();
    for (at, (s, a)) in (from..).zip(acc.iter()).enumerate() {
        if let Some(&ahead) = index.get(s + STORE_AHEAD) {
            crate::simd::prefetch_write(results.0.wrapping_add(ahead as usize));
        }
        let cells = if COSTS { Some(counts[at]) } else { None };
        let cell = rule.cell(&a.with_cells(cells), order.sorted_position(s));
        totals.mass += cell.mass;
        totals.cost += cell.cost;
        let k = index[s] as usize;
        assert!(k < n);
        // SAFETY: `k < n = out.len()`, and `index` is a permutation of `0..n` (the order's
        // input indices, a stable sort's), so each element of `out` is written by the
        // one band that owns its agent, once, while no one reads `out`; `AgentCell` is
        // `Copy`, so overwriting the old value drops nothing.
        unsafe { *results.0.add(k) = cell };
    }
    totals
}
