//! The geodesic propagation's loop (`labels/geodesic.rs`, rules 1-3 of its module docs):
//! one part's queue popped until empty, each popped cell relaxing its changeable
//! 8-neighbours.
//!
//! Inputs: a [`View`] of the state (the dense grids of the settled cells, read only, and the
//! paths of one part's slots), the part's queue, the mask. Output: the part's paths, final.
//! Invariant: it writes only the paths of changeable cells next to popped cells, and reads
//! other cells' state only at the popped cell and its neighbours (what lets parts run in
//! parallel, `labels/geodesic_parts.rs`).

use super::geodesic::{Metric, Parents, State, NEIGHBOURS};
use super::geodesic_queue::BucketQueue;
use super::geodesic_reach::{Held, Key, Path, Settled, FIXED, NO_PATH};
use crate::obstacles::Mask;
use glam::DVec2;

/// What one part of the propagation reads and writes: the owner grid (read only: only
/// settled cells are read there, their distances computed from their owners), and the
/// keys and paths of its slots `base..base + paths.len()`.
pub(super) struct View<'a> {
    pub labels: &'a [u32],
    pub settled: Settled,
    pub slot: &'a [u32],
    pub origin: &'a [DVec2],
    pub base: usize,
    pub keys: &'a mut [Held],
    pub paths: &'a mut [Path],
    /// The next fresh path name ([`View::fresh_path`]); the number of agents at first.
    pub next_path: u32,
}

impl View<'_> {
    #[inline]
    pub fn fixed(&self, c: usize) -> bool {
        self.slot[c] == FIXED
    }

    /// A settled cell's distance, infinite for a blocked one (no owner).
    #[inline]
    fn settled_dist(&self, c: usize, owner: u32) -> f64 {
        match self.origin.get(owner as usize) {
            Some(&o) => self.settled.dist(c, o),
            None => f64::INFINITY,
        }
    }

    /// A path name given to no state before in this part, [`NO_PATH`] once they run out
    /// (names below the number of agents are the agents' straight lines, [`Held`]).
    #[inline]
    pub fn fresh_path(&mut self) -> u32 {
        let name = self.next_path;
        self.next_path = self.next_path.saturating_add(1);
        name
    }

    #[inline]
    pub fn key(&self, c: usize) -> Key {
        match self.slot[c] {
            FIXED => {
                let owner = self.labels[c];
                (self.settled_dist(c, owner), owner)
            }
            k => self.keys[k as usize - self.base].key(),
        }
    }

    #[inline(always)]
    pub fn state(&self, c: usize) -> State {
        match self.slot[c] {
            FIXED => {
                let owner = self.labels[c];
                State {
                    dist: self.settled_dist(c, owner),
                    owner,
                    anchor: self.origin[owner as usize],
                    g: 0.0,
                    first: DVec2::NAN,
                    path: owner,
                }
            }
            k => {
                let k = k as usize - self.base;
                let (h, p) = (self.keys[k], self.paths[k]);
                State {
                    dist: h.dist,
                    owner: h.owner,
                    anchor: p.anchor,
                    g: p.g,
                    first: p.first,
                    path: h.path,
                }
            }
        }
    }

    /// The state of cell `c` popped with key `(f64::from_bits(bits), owner)`, `None` when
    /// the entry is stale (the cell's key has changed since). A settled cell is pushed only
    /// with its own key, which never changes, so its distance is the popped bits (no square
    /// root); a changeable cell's state's `(dist, owner)` is its key (one lookup).
    #[inline]
    pub fn popped(&self, c: usize, bits: u64, owner: u32) -> Option<State> {
        let s = match self.slot[c] {
            FIXED => {
                debug_assert_eq!(self.key(c), (f64::from_bits(bits), owner));
                return Some(State {
                    dist: f64::from_bits(bits),
                    owner,
                    anchor: self.origin[owner as usize],
                    g: 0.0,
                    first: DVec2::NAN,
                    path: owner,
                });
            }
            _ => self.state(c),
        };
        (s.dist.to_bits() == bits && s.owner == owner).then_some(s)
    }

    /// Sets a changeable cell's state.
    #[inline]
    pub fn set(&mut self, c: usize, s: State) {
        let k = self.slot[c] as usize - self.base;
        debug_assert!(
            s.path == NO_PATH || s.path >= self.origin.len() as u32 || {
                (s.anchor, s.g) == (self.origin[s.owner as usize], 0.0) && s.path == s.owner
            }
        );
        self.keys[k] = Held {
            dist: s.dist,
            owner: s.owner,
            path: s.path,
        };
        self.paths[k] = Path {
            anchor: s.anchor,
            g: s.g,
            first: s.first,
        };
    }
}

/// `(distance, owner)`, the order cells take candidates in.
pub(super) fn key(s: &State) -> Key {
    (s.dist, s.owner)
}

/// Whether `a` is lexicographically below `b` (ties in distance to the lower owner).
pub(super) fn better(a: Key, b: Key) -> bool {
    a.0 < b.0 || a.0 == b.0 && a.1 < b.1
}

/// The propagation's loop: what it needs beyond the state.
#[derive(Clone, Copy)]
pub(super) struct Relax<'a> {
    pub mask: &'a Mask,
    pub metric: Metric,
    pub w: i64,
}

impl Relax<'_> {
    /// Pops `heap` until empty (or `goal` leaves it), relaxing the popped cells' changeable
    /// neighbours in `view`; with `parents`, records every new anchor's parent.
    pub fn run(
        self,
        view: &mut View,
        heap: &mut BucketQueue,
        goal: Option<usize>,
        mut parents: Option<&mut Parents>,
    ) {
        let Relax { mask, metric, w } = self;
        // The neighbours' offsets in the grid, in the order of NEIGHBOURS.
        let step = NEIGHBOURS.map(|(di, dj)| dj * w + di);
        // Cells are below 2^32 (the queue holds them as `u32`): a 32-bit division.
        let w32 = w as u32;
        while let Some((bits, owner, c)) = heap.pop() {
            let Some(s) = view.popped(c, bits, owner) else {
                continue;
            };
            if goal == Some(c) {
                break;
            }
            let (ci, cj) = ((c as u32 % w32) as i64, (c as u32 / w32) as i64);
            // Popped cells are free (settled, changeable or an agent's free cell), so their
            // open steps are their free neighbours (less the diagonals through a pinch).
            debug_assert!(!mask.blocked_cells()[c]);
            let open = mask.open_steps()[c];
            // The open neighbours' slots first, all at once (independent loads, where one
            // after the other each waited on the last one's branch), and which of them are
            // changeable: only those can change.
            // (Without a branch: a step off the grid's rows reads FIXED, one off its sides
            // another row's cell, and the open steps leave both out.)
            let mut slots = [FIXED; 8];
            let mut changeable = 0u8;
            for (t, k) in slots.iter_mut().enumerate() {
                let n = (c as i64 + step[t]) as usize;
                *k = view.slot.get(n).copied().unwrap_or(FIXED);
                changeable |= u8::from(*k != FIXED) << t;
            }
            changeable &= open;
            // Then, of those, the ones not on the popped cell's path: only they are
            // visited. A reached changeable cell's distance is always its path's
            // `g + len(centre - anchor)` (every state set below and every start is made so),
            // so a neighbour already on the popped cell's path (same owner, anchor and `g`:
            // most of them, inside a shadow) would get its own distance's bits back, not
            // better. The path's name says so without reading the neighbour's path (equal
            // names, equal paths: [`Held`]). Decided here for all of them at once (their
            // keys' loads then overlap, and the loop below runs for the one or two left):
            // setting a neighbour below changes only its own key, so these decisions are
            // the ones the loop would make.
            let mut todo = 0u8;
            let named = s.path != NO_PATH;
            while changeable != 0 {
                let t = changeable.trailing_zeros() as usize;
                changeable &= changeable - 1;
                let h = view.keys[slots[t] as usize - view.base];
                let on_path = named && h.path == s.path && h.owner == owner;
                debug_assert!(
                    !on_path || {
                        let p = &view.paths[slots[t] as usize - view.base];
                        let (di, dj) = NEIGHBOURS[t];
                        let target = DVec2::new((ci + di) as f64, (cj + dj) as f64);
                        p.g == s.g
                            && p.anchor == s.anchor
                            && h.dist.to_bits() == (s.g + metric.len(target - s.anchor)).to_bits()
                    }
                );
                todo |= u8::from(!on_path) << t;
            }
            while todo != 0 {
                // Ascending `t`: the order of NEIGHBOURS.
                let t = todo.trailing_zeros() as usize;
                todo &= todo - 1;
                let (di, dj) = NEIGHBOURS[t];
                let (ni, nj) = (ci + di, cj + dj);
                let n = (c as i64 + step[t]) as usize;
                debug_assert_eq!(n as i64, nj * w + ni);
                let k = slots[t] as usize - view.base;
                let held = view.keys[k].key();
                let target = DVec2::new(ni as f64, nj as f64);
                let direct = s.g + metric.len(target - s.anchor);
                if !better((direct, owner), held) {
                    continue;
                }
                let mut cand = if mask.visible(s.anchor, target) {
                    State { dist: direct, ..s }
                } else {
                    bent_candidate(mask, metric, &s, (ci, cj), target)
                };
                if better(key(&cand), held) {
                    // A new anchor (rules 2 and 3): a new path.
                    if cand.path != s.path || cand.anchor != s.anchor || cand.g != s.g {
                        cand.path = view.fresh_path();
                    }
                    if let Some(parents) = parents.as_deref_mut() {
                        if cand.anchor != s.anchor {
                            let e = parents
                                .entry(super::geodesic::point_key(cand.anchor))
                                .or_insert((f64::INFINITY, s.anchor));
                            if cand.g < e.0 {
                                *e = (cand.g, s.anchor);
                            }
                        }
                    }
                    view.set(n, cand);
                    heap.push(cand.dist, owner, n);
                }
            }
        }
    }
}

/// The candidate of rules 2 and 3 for `target`, seen from popped cell `(ci, cj)` in state
/// `s` when `s`'s anchor does not see it: the best corner, else the cell's centre. Rare
/// (about 2% of the candidates in rooms), so kept out of the loop: inlined, its four
/// corner distances were computed at every pop, ahead of the test that needs them.
#[cold]
#[inline(never)]
fn bent_candidate(
    mask: &Mask,
    metric: Metric,
    s: &State,
    (ci, cj): (i64, i64),
    target: DVec2,
) -> State {
    let centre = DVec2::new(ci as f64, cj as f64);
    corner_candidate(mask, metric, s, ci, cj, target).unwrap_or(State {
        dist: s.dist + metric.len(target - centre),
        owner: s.owner,
        anchor: centre,
        g: s.dist,
        first: s.first_with(centre),
        path: NO_PATH,
    })
}

/// The best anchor among cell `(ci, cj)`'s convex corners visible from `s`'s anchor and from
/// `target` (rule 2 of the module docs).
fn corner_candidate(
    mask: &Mask,
    metric: Metric,
    s: &State,
    ci: i64,
    cj: i64,
    target: DVec2,
) -> Option<State> {
    let mut best: Option<State> = None;
    for (u, v) in [(ci, cj), (ci + 1, cj), (ci, cj + 1), (ci + 1, cj + 1)] {
        if !mask.convex_corner(u, v) {
            continue;
        }
        let q = DVec2::new(u as f64 - 0.5, v as f64 - 0.5);
        let g = s.g + metric.len(q - s.anchor);
        let dist = g + metric.len(target - q);
        if best.is_some_and(|b| b.dist <= dist) {
            continue;
        }
        if mask.visible(q, target) && mask.visible(s.anchor, q) {
            best = Some(State {
                dist,
                owner: s.owner,
                anchor: q,
                g,
                first: s.first_with(q),
                path: NO_PATH,
            });
        }
    }
    best
}
