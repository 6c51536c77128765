//! [`Mask::visible`] from one point to every cell centre of a row run at once: the seeds of
//! the geodesic labels (`labels/geodesic_seed.rs`) ask it for thousands of runs a step.
//!
//! Inputs: the mask's merged rectangles, the viewpoint, the row and its columns. Output: the
//! run as consecutive spans, each with one answer, equal cell by cell to [`Mask::visible`]
//! (tested against it in `mask.rs`). Where the rectangles' shadows on the row decide, whole
//! spans are answered at once; cells within [`SHADOW_BAND`] of a shadow's end, and runs the
//! shadows cannot decide, take the exact per-cell test.

use super::Mask;
use crate::obstacles::rects::SHADOW_BAND;
use glam::DVec2;

impl Mask {
    /// [`Mask::visible`] from `a` to the centres of cells `(i, j)`, `i` in `cols`, as
    /// `see(span, visible)` for consecutive spans of columns covering `cols` in order (a
    /// span's cells all alike; neighbouring spans may be alike too): the rectangles near
    /// the run are picked once for all its cells, and where the boxes' shadows decide, whole
    /// spans are decided at once (the seeds then fill them without a per-cell test).
    pub fn visible_along_row(
        &self,
        a: DVec2,
        j: i64,
        cols: std::ops::Range<i64>,
        see: impl FnMut(std::ops::Range<i64>, bool),
    ) {
        self.visible_along_row_in(&mut RowScratch::default(), a, j, cols, see);
    }

    /// [`Mask::visible_along_row`] in the memory of `scratch` (the same answers): a caller
    /// deciding many runs keeps one, so that a run allocates nothing.
    pub fn visible_along_row_in(
        &self,
        scratch: &mut RowScratch,
        a: DVec2,
        j: i64,
        cols: std::ops::Range<i64>,
        mut see: impl FnMut(std::ops::Range<i64>, bool),
    ) {
        if cols.is_empty() {
            return;
        }
        // The boxes' shadows on the row, once for the run: a cell well inside one is hidden,
        // well outside all is seen; only cells near a shadow's end take the exact test.
        let (x0, x1) = (cols.start as f64, (cols.end - 1) as f64);
        let by_shadows = self.rects.tests() <= ROW_RECTS_MAX
            && self
                .rects
                .row_shadows_into(a, j as f64, x0, x1, &mut scratch.shadows);
        if by_shadows {
            let centre = |i: i64| DVec2::new(i as f64, j as f64);
            let RowScratch {
                shadows,
                hidden,
                unsure,
                spans,
            } = scratch;
            shadow_spans(shadows, cols, (hidden, unsure), spans);
            for (span, decided) in spans.drain(..) {
                match decided {
                    Some(v) => see(span, v),
                    None => span.for_each(|i| see(i..i + 1, self.visible(a, centre(i)))),
                }
            }
            return;
        }
        // Short pieces, so that the rectangles near a piece's triangle are few (mostly none).
        let (mut start, end) = (cols.start, cols.end);
        while start < end {
            let stop = (start + ROW_PIECE).min(end);
            let (first, last) = (
                DVec2::new(start as f64, j as f64),
                DVec2::new((stop - 1) as f64, j as f64),
            );
            let near = (self.rects.tests() <= ROW_RECTS_MAX)
                .then(|| self.rects.near(a.min(first), a.max(last)));
            for i in start..stop {
                let centre = DVec2::new(i as f64, j as f64);
                let v = near.as_ref().and_then(|r| r.visible(a, centre));
                see(i..i + 1, v.unwrap_or_else(|| self.visible(a, centre)));
            }
            start = stop;
        }
    }
}

/// The columns of `cols` by the per-cell rule of [`Mask::visible_along_row`] against the
/// shadow intervals `(l, r)` on a row: column `x` is hidden when some shadow has `l + band
/// < x < r - band`, else unsure (`None`: the exact test decides) when some shadow end is
/// within `band` of it, else seen; returned as ascending spans covering `cols`. The same
/// float comparisons as the per-cell rule decide each span's ends: `x > v` for integer `x`
/// is `x >= floor(v) + 1`, and the unsure columns (one or two per end) are found among
/// the integers next to each end and kept only when the rule's own test holds.
/// The spans go to `out` (emptied first); `hidden` and `unsure` are scratch.
fn shadow_spans(
    shadows: &[(f64, f64)],
    cols: std::ops::Range<i64>,
    (hidden, unsure): (&mut Vec<(i64, i64)>, &mut Vec<i64>),
    out: &mut Vec<(std::ops::Range<i64>, Option<bool>)>,
) {
    let band = SHADOW_BAND;
    let (lo, hi) = (cols.start as f64, cols.end as f64);
    // Hidden column ranges, clamped to `cols` (ends may be infinite).
    hidden.clear();
    hidden.extend(
        shadows
            .iter()
            .map(|&(l, r)| {
                let first = ((l + band).floor() + 1.0).clamp(lo, hi) as i64;
                let last = ((r - band).ceil() - 1.0).clamp(lo - 1.0, hi - 1.0) as i64;
                (first, last + 1)
            })
            .filter(|(a, b)| a < b),
    );
    hidden.sort_unstable();
    // Overlapping ranges merged, in place.
    let mut kept = 0usize;
    for t in 0..hidden.len() {
        let (a, b) = hidden[t];
        match kept.checked_sub(1).map(|m| &mut hidden[m]) {
            Some(m) if a <= m.1 => m.1 = m.1.max(b),
            _ => {
                hidden[kept] = (a, b);
                kept += 1;
            }
        }
    }
    hidden.truncate(kept);
    let merged = &hidden[..];
    let is_hidden = |x: i64| merged.iter().any(|&(a, b)| a <= x && x < b);
    unsure.clear();
    unsure.extend(
        shadows
            .iter()
            .flat_map(|&(l, r)| [l, r])
            .filter(|e| e.is_finite())
            .flat_map(|e| {
                let x = e.round() as i64;
                x - 1..=x + 1
            })
            .filter(|&x| cols.contains(&x) && !is_hidden(x))
            .filter(|&x| {
                let x = x as f64;
                shadows
                    .iter()
                    .any(|&(l, r)| (x - l).abs() <= band || (x - r).abs() <= band)
            }),
    );
    unsure.sort_unstable();
    unsure.dedup();
    // Walk the columns: seen up to the next hidden range or unsure column.
    out.clear();
    let (mut h, mut u) = (merged.iter().peekable(), unsure.iter().peekable());
    let mut i = cols.start;
    while i < cols.end {
        let next_hidden = h.peek().map_or(cols.end, |r| r.0);
        let next_unsure = u.peek().map_or(cols.end, |&&x| x);
        if i == next_hidden {
            let (_, b) = h.next().expect("a hidden range");
            out.push((i..*b, Some(false)));
            i = *b;
            // Unsure columns inside the hidden range were dropped; none lie before `i`.
            continue;
        }
        if i == next_unsure {
            u.next();
            out.push((i..i + 1, None));
            i += 1;
            continue;
        }
        let stop = next_hidden.min(next_unsure);
        out.push((i..stop, Some(true)));
        i = stop;
    }
}

/// The memory [`Mask::visible_along_row_in`] works in: a row run's shadows, hidden column
/// ranges, unsure columns and spans. Five small vectors allocated and freed per run cost
/// the seeds (`labels/geodesic_seed.rs`, thousands of runs a step) about as much as their
/// arithmetic.
#[derive(Debug, Default)]
pub struct RowScratch {
    shadows: Vec<(f64, f64)>,
    hidden: Vec<(i64, i64)>,
    unsure: Vec<i64>,
    spans: Vec<(std::ops::Range<i64>, Option<bool>)>,
}

/// Above this many rectangle tests a row of cells is not narrowed to the rectangles near
/// it (the picking would cost more than it saves); each cell then decides alone.
const ROW_RECTS_MAX: usize = 4096;

/// Cells of a row narrowed to their nearby rectangles together.
const ROW_PIECE: i64 = 32;
