//! How many agents one invocation of the uncertified jump flood may walk, and a refusal
//! where a software adapter would cut the walk short.
//!
//! `shaders/jfa.wgsl` keeps the agents of each grid cell ("bin") in a linked list and walks
//! whole lists: the `init` pass the bins within its reach (one cell for `OnePlusJfa` and warm
//! starts, its own bin otherwise), the `EXPAND_BINS` flood passes the bins of up to nine
//! labels. Lavapipe (and other software adapters) end every invocation's loops after
//! [`SOFTWARE_LOOP_LIMIT`] iterations in total, so a walk longer than that silently drops
//! the agents at the end of a list: 70 000 agents in one cell used to leave every agent
//! below index N - 65 535 without cells. Hardware drivers have no such limit.
//!
//! The exact (certified) labels are not affected: their tree query has its own budget and a
//! brute-force fallback ([`super::gpu_certify`]). For the flood alone, the engine bounds the
//! longest walk from the bin counts before it dispatches ([`longest_walk`], O(N log N) on
//! the host) and refuses on a software adapter ([`check`]) instead of returning wrong
//! labels.

use super::{JfaVariant, LabelPlan};
use crate::error::{Error, Result};
use crate::world::Frame;

/// Loop iterations a software adapter allows one shader invocation (lavapipe's limit).
pub const SOFTWARE_LOOP_LIMIT: u64 = 65_535;

/// Iterations kept free for the walk's surrounding loops (the 3 x 3 neighbour loops).
const LOOP_OVERHEAD: u64 = 64;

/// An upper bound on the agents one invocation of the flood with `variant` walks, given
/// each agent's bin (`bin_of`, row-major cell indices of `frame`'s grid) and whether the
/// flood starts warm.
pub fn longest_walk(frame: &Frame, bin_of: &[u32], variant: JfaVariant, warm_start: bool) -> u64 {
    let mut bins = bin_of.to_vec();
    bins.sort_unstable();
    // (bin, agents in it), ascending by bin.
    let mut counts: Vec<(u32, u64)> = Vec::new();
    for &b in &bins {
        match counts.last_mut() {
            Some((last, c)) if *last == b => *c += 1,
            _ => counts.push((b, 1)),
        }
    }
    let largest = counts.iter().map(|&(_, c)| c).max().unwrap_or(0);
    let init = if warm_start || variant.seeds_neighbourhood() {
        largest_3x3_sum(frame, &counts)
    } else {
        largest
    };
    // An EXPAND_BINS pass walks the bin of its own label and of up to eight neighbours'
    // labels, which may all lie in the same bin.
    let flood = if !warm_start && variant.expands_bins() {
        9 * largest
    } else {
        0
    };
    init.max(flood)
}

/// The largest number of agents binned within one cell (L-infinity) of any grid cell.
fn largest_3x3_sum(frame: &Frame, counts: &[(u32, u64)]) -> u64 {
    let (w, h) = (frame.grid.width as i64, frame.grid.height as i64);
    let mut around: std::collections::HashMap<i64, u64> = std::collections::HashMap::new();
    for &(b, c) in counts {
        let (i, j) = (b as i64 % w, b as i64 / w);
        for dj in -1..=1 {
            for di in -1..=1 {
                let (x, y) = (i + di, j + dj);
                if (0..w).contains(&x) && (0..h).contains(&y) {
                    *around.entry(y * w + x).or_default() += c;
                }
            }
        }
    }
    around.values().copied().max().unwrap_or(0)
}

/// Refuses a flood-only `plan` whose walk could exceed [`SOFTWARE_LOOP_LIMIT`] on a
/// software adapter (`software`, named `adapter`), whether the flood starts cold or, where
/// `warm_start` is asked for, warm; every other case passes.
pub fn check(
    frame: &Frame,
    bin_of: &[u32],
    plan: LabelPlan,
    warm_start: bool,
    software: bool,
    adapter: &str,
) -> Result<()> {
    let Some(variant) = plan.flood() else {
        return Ok(());
    };
    if plan.is_exact() || !software {
        return Ok(());
    }
    // A requested warm start may still flood cold (after a large move, a regrown buffer, or
    // every WARM_MAX_RUN steps): bound both.
    let mut walk = longest_walk(frame, bin_of, variant, false);
    if warm_start {
        walk = walk.max(longest_walk(frame, bin_of, variant, true));
    }
    if walk + LOOP_OVERHEAD > SOFTWARE_LOOP_LIMIT {
        return Err(Error::BeyondGpuRange(format!(
            "the uncertified jump flood ({variant:?}) would walk up to {walk} agents binned \
             near one grid cell in one shader invocation, and the software adapter {adapter} \
             stops every invocation after {SOFTWARE_LOOP_LIMIT} loop iterations; use the \
             exact labels (the default), a finer grid, or the CPU backend"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labels::LabelMethod;
    use crate::world::{Grid, World};

    fn frame() -> Frame {
        Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(8, 8).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn walks_are_bounded_by_the_bins_a_pass_reads() {
        let f = frame();
        // 5 agents in bin (2, 2), 3 in (3, 2), 1 far away in (7, 7).
        let mut bins = vec![2 * 8 + 2; 5];
        bins.extend([2 * 8 + 3; 3]);
        bins.push(63);
        // Reach one: a cell beside both bins sees 5 + 3.
        assert_eq!(longest_walk(&f, &bins, JfaVariant::OnePlusJfa, false), 8);
        // A warm start seeds from one cell around and floods single agents.
        assert_eq!(longest_walk(&f, &bins, JfaVariant::Plain, true), 8);
        // Own bins first, then expanded bins: up to nine walks of the largest bin.
        assert_eq!(longest_walk(&f, &bins, JfaVariant::Plain, false), 45);
        assert_eq!(longest_walk(&f, &[], JfaVariant::Plain, false), 0);
    }

    #[test]
    fn only_software_flood_only_plans_are_refused() {
        let f = frame();
        let crowded = vec![9u32; 70_000];
        let flood = LabelMethod::Jfa(JfaVariant::OnePlusJfa).resolve(1);
        let err = check(&f, &crowded, flood, false, true, "llvmpipe").unwrap_err();
        assert!(err.to_string().contains("70000 agents"), "{err}");
        assert!(err.to_string().contains("llvmpipe"), "{err}");
        assert!(check(&f, &crowded, flood, false, false, "a GPU").is_ok());
        let few = vec![9u32; 60_000];
        // 60 000 in one bin: 60 000 per init walk for 1+JFA, under the limit.
        assert!(check(&f, &few, flood, false, true, "llvmpipe").is_ok());
        for method in [
            LabelMethod::Auto,
            LabelMethod::Certified,
            LabelMethod::JfaCertified(JfaVariant::Plain),
        ] {
            let plan = method.resolve(70_000);
            assert!(check(&f, &crowded, plan, false, true, "llvmpipe").is_ok());
        }
        // Plain floods walk nine bins per pass: refused already at 10 000 in one bin.
        let plain = LabelMethod::Jfa(JfaVariant::Plain).resolve(1);
        assert!(check(&f, &vec![9u32; 10_000], plain, false, true, "llvmpipe").is_err());
    }
}
