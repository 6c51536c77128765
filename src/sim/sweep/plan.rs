//! The sweep definition and its runs: the product of every list, one scenario and id each.
//!
//! Input: a [`SweepDef`] (base scenario, controllers, BGF gain sets, seeds, `--set` lists).
//! Output: a [`Plan`] whose runs are in product order (controllers outermost, then, for BGF
//! only, each gain set, then seeds, then each `--set` in the order given), each with a
//! readable id built from its parameters (`bgf-seed3-gains0.7_1.3`,
//! `bgf-tuned-seed3-b10.5-b21.5`) and its scenario, every one built and validated here,
//! before anything runs.
//!
//! BGF gain sets are their own dimension rather than a `--set` key because they mean
//! nothing to the other laws: `--controllers fl,bgf --bgf-gains printed,tuned` runs FL once
//! per seed and grid point and BGF twice, where a `--set` on `controller.bgf` would also
//! run FL twice, identically.
//!
//! Invariants: ids are unique (a clash is an error) and use only `[A-Za-z0-9._-]`; the same
//! definition always gives the same runs in the same order (so `--index K` is stable).

use super::set::{cell_text, id_text, SetList};
use crate::control::{BgfParams, ControllerKind};
use crate::error::{Error, Result};
use crate::scenario::Scenario;

/// What a sweep runs; stored as `DIR/sweep.toml` so that a rerun can tell it is the same.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SweepDef {
    /// Control laws; empty: the base scenario's.
    #[serde(default)]
    pub controllers: Vec<ControllerKind>,
    /// Gain sets for the BGF runs, each a run of its own; empty: the base scenario's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bgf_gains: Vec<BgfGains>,
    /// Seeds; empty: the base scenario's.
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// The swept keys.
    #[serde(default)]
    pub set: Vec<SetList>,
    /// The scenario every run starts from (overrides such as `--duration` applied).
    pub base: Scenario,
}

/// A named set of BGF gains ([`crate::control::BgfParams`]) for a sweep's BGF runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BgfGains {
    /// The gains printed in the paper (the `paper` preset, [`BgfParams::default`]).
    Printed,
    /// The set under which the estimates converge (`paper-tuned`, [`BgfParams::tuned`]).
    Tuned,
}

impl BgfGains {
    /// The name on the command line, in ids and in `results.csv`.
    pub fn name(self) -> &'static str {
        match self {
            BgfGains::Printed => "printed",
            BgfGains::Tuned => "tuned",
        }
    }

    /// The gains themselves.
    pub fn params(self) -> BgfParams {
        match self {
            BgfGains::Printed => BgfParams::default(),
            BgfGains::Tuned => BgfParams::tuned(),
        }
    }
}

/// One run of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedRun {
    /// Its id: its folder under `DIR/runs/`.
    pub id: String,
    /// Its parameter values, one per [`Plan::columns`] entry, as written in `results.csv`.
    pub params: Vec<String>,
    /// Its scenario, validated.
    pub scenario: Scenario,
}

/// Every run of a definition.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The definition.
    pub def: SweepDef,
    /// Parameter names: `controller`, `bgf_gains` (when the definition has gain sets; empty
    /// for the other laws), `seed`, then each `--set` key.
    pub columns: Vec<String>,
    /// The runs, in product order.
    pub runs: Vec<PlannedRun>,
}

/// Parses seeds: a comma list of numbers and inclusive ranges `A..B` (`0..15` is 16 seeds;
/// `A..=B` means the same).
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = |why: String| Error::Scenario {
        key: "seed".into(),
        reason: format!("--seeds {why}"),
    };
    let mut seeds = Vec::new();
    for part in text.split(',').map(str::trim) {
        let num = |s: &str| {
            s.trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("expects numbers and ranges A..B, got `{part}`")))
        };
        match part.split_once("..") {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b.strip_prefix('=').unwrap_or(b))?);
                if a > b {
                    return Err(bad(format!("range `{part}` is empty")));
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(num(part)?),
        }
    }
    Ok(seeds)
}

impl Plan {
    /// Builds and validates every run of `def`.
    pub fn new(def: SweepDef) -> Result<Plan> {
        let controllers = if def.controllers.is_empty() {
            vec![def.base.controller.kind]
        } else {
            def.controllers.clone()
        };
        let seeds = if def.seeds.is_empty() {
            vec![def.base.seed]
        } else {
            def.seeds.clone()
        };
        let with_gains = !def.bgf_gains.is_empty();
        if with_gains && !controllers.contains(&ControllerKind::Bgf) {
            return Err(Error::Input(
                "sweep: --bgf-gains is given but no run uses BGF; add bgf to --controllers".into(),
            ));
        }
        let labels = labels(&def.set);
        let mut columns = vec!["controller".to_string()];
        if with_gains {
            columns.push("bgf_gains".to_string());
        }
        columns.push("seed".to_string());
        columns.extend(def.set.iter().map(|s| s.key.clone()));
        let mut runs = Vec::new();
        for &c in &controllers {
            let gain_sets: Vec<Option<BgfGains>> = if c == ControllerKind::Bgf && with_gains {
                def.bgf_gains.iter().copied().map(Some).collect()
            } else {
                vec![None]
            };
            for gains in gain_sets {
                for &seed in &seeds {
                    let mut s = def.base.clone();
                    s.controller.kind = c;
                    s.seed = seed;
                    let mut name = c.name().to_string();
                    let mut params = vec![c.name().to_string()];
                    if let Some(g) = gains {
                        s.controller.bgf = g.params();
                        name = format!("{name}-{}", g.name());
                    }
                    if with_gains {
                        params.push(gains.map_or("", BgfGains::name).to_string());
                    }
                    params.push(seed.to_string());
                    runs.push(PlannedRun {
                        id: format!("{name}-seed{seed}"),
                        params,
                        scenario: s,
                    });
                }
            }
        }
        for (set, label) in def.set.iter().zip(&labels) {
            let mut next = Vec::with_capacity(runs.len() * set.values.len());
            for run in &runs {
                for v in &set.values {
                    let mut params = run.params.clone();
                    params.push(cell_text(v));
                    next.push(PlannedRun {
                        id: format!("{}-{label}{}", run.id, id_text(v)),
                        params,
                        scenario: set.apply(&run.scenario, v)?,
                    });
                }
            }
            runs = next;
        }
        let mut ids: Vec<&str> = runs.iter().map(|r| r.id.as_str()).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(Error::Input(format!(
                "sweep: two runs would share the id `{}`; give each --set value once",
                w[0]
            )));
        }
        Ok(Plan { def, columns, runs })
    }

    /// The run with id `id`.
    pub fn find(&self, id: &str) -> Result<&PlannedRun> {
        self.runs.iter().find(|r| r.id == id).ok_or_else(|| {
            Error::Input(format!(
                "sweep: no run `{id}` (`--list` prints the {} ids)",
                self.runs.len()
            ))
        })
    }

    /// The run at `index` (from 0).
    pub fn at(&self, index: usize) -> Result<&PlannedRun> {
        self.runs.get(index).ok_or_else(|| {
            Error::Input(format!(
                "sweep: --index {index} is out of range: the sweep has {} runs (0 to {})",
                self.runs.len(),
                self.runs.len().saturating_sub(1)
            ))
        })
    }
}

/// Id labels for the swept keys: the key's last part (`k0` for `controller.bgf.k0`), or the
/// whole path with `_` for `.` where two keys share a last part.
fn labels(sets: &[SetList]) -> Vec<String> {
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    sets.iter()
        .map(|s| {
            let l = last(&s.key);
            if sets.iter().filter(|o| last(&o.key) == l).count() > 1 {
                s.key.replace('.', "_")
            } else {
                l
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::presets::preset;

    #[test]
    fn seeds_are_lists_and_inclusive_ranges() {
        assert_eq!(parse_seeds("0..3").unwrap(), [0, 1, 2, 3]);
        assert_eq!(parse_seeds("5, 1..=2").unwrap(), [5, 1, 2]);
        assert_eq!(parse_seeds("0..15").unwrap().len(), 16);
        for bad in ["", "a", "3..1", "1..x", "-1"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_product_is_every_combination_with_readable_unique_ids() {
        let base = preset("paper").unwrap();
        let def = SweepDef {
            controllers: vec![ControllerKind::Fl, ControllerKind::Bgf],
            seeds: vec![1, 3],
            set: vec![
                SetList::parse("gains=[0.7,1.3],[1,1]", &base).unwrap(),
                SetList::parse("controller.bgf.k0=1,2,3", &base).unwrap(),
            ],
            bgf_gains: Vec::new(),
            base,
        };
        let plan = Plan::new(def).unwrap();
        assert_eq!(plan.runs.len(), 2 * 2 * 2 * 3);
        assert_eq!(plan.runs[0].id, "fl-seed1-gains0.7_1.3-k01");
        assert!(plan.runs.iter().any(|r| r.id == "bgf-seed3-gains1_1-k03"));
        let mut ids: Vec<_> = plan.runs.iter().map(|r| &r.id).collect();
        ids.dedup();
        assert_eq!(ids.len(), 24);
        let r = plan.find("bgf-seed3-gains0.7_1.3-k02").unwrap();
        assert_eq!(r.scenario.controller.kind, ControllerKind::Bgf);
        assert_eq!((r.scenario.seed, r.scenario.agents.gains), (3, [0.7, 1.3]));
        assert_eq!(r.params, ["bgf", "3", "[0.7, 1.3]", "2"]);
        assert!(plan.at(24).is_err() && plan.find("nope").is_err());
    }

    #[test]
    fn bgf_gain_sets_multiply_only_the_bgf_runs() {
        let base = preset("paper").unwrap();
        let def = SweepDef {
            controllers: vec![ControllerKind::Fl, ControllerKind::Bgf],
            bgf_gains: vec![BgfGains::Printed, BgfGains::Tuned],
            seeds: vec![0, 1],
            set: vec![
                SetList::parse("b1=0.5,1.5", &base).unwrap(),
                SetList::parse("b2=0.5,1,1.5", &base).unwrap(),
            ],
            base: base.clone(),
        };
        let plan = Plan::new(def.clone()).unwrap();
        // FL: 2 seeds x 2 x 3 gains; BGF: twice that.
        assert_eq!(plan.runs.len(), 12 + 2 * 12);
        assert_eq!(
            plan.columns,
            ["controller", "bgf_gains", "seed", "b1", "b2"]
        );
        assert_eq!(plan.runs[0].id, "fl-seed0-b10.5-b20.5");
        assert_eq!(plan.runs[0].params, ["fl", "", "0", "0.5", "0.5"]);
        let r = plan.find("bgf-tuned-seed1-b11.5-b21").unwrap();
        assert_eq!(r.params, ["bgf", "tuned", "1", "1.5", "1"]);
        assert_eq!(r.scenario.controller.bgf, BgfParams::tuned());
        assert_eq!(r.scenario.agents.gains, [1.5, 1.0]);
        let p = plan.find("bgf-printed-seed0-b10.5-b21.5").unwrap();
        assert_eq!(p.scenario.controller.bgf, BgfParams::default());
        // The definition round-trips through sweep.toml; one without gain sets keeps its
        // old form (no `bgf_gains` key).
        let text = toml::to_string(&def).unwrap();
        assert_eq!(toml::from_str::<SweepDef>(&text).unwrap(), def);
        let plain = SweepDef {
            bgf_gains: Vec::new(),
            ..def.clone()
        };
        assert!(!toml::to_string(&plain).unwrap().contains("bgf_gains"));
        let no_bgf = SweepDef {
            controllers: vec![ControllerKind::Fl],
            ..def
        };
        let e = Plan::new(no_bgf).unwrap_err().to_string();
        assert!(e.contains("--bgf-gains"), "{e}");
    }
}
