//! The robustness study of a sweep: BGF's ISE over FL's on the b1 x b2 grid of actuator
//! gains, and where FL's heading loop chatters.
//!
//! Input: a sweep directory's `results.csv` ([`crate::sim::sweep::table`]). It needs the
//! columns `controller`, `seed`, `integral_e2`, `max_abs_w` and `reversals`; the actuator
//! gains as `b1` and `b2` columns (`--set b1=... --set b2=...`) or as one `gains` /
//! `agents.gains` column of pairs; and, optionally, `bgf_gains` (`--bgf-gains`), one ratio
//! map per BGF gain set. Any other swept column must hold a single value.
//!
//! Output ([`plot_sweep`](crate::plots::robustness::plot_sweep)), in `DIR`:
//! - `robustness.csv`: per gain set and grid point, over the seeds that have both runs, the
//!   median, smallest and largest of the per-seed ratio `ISE_BGF / ISE_FL` (ISE: the
//!   integral of `sum_k e_k^2 dt`, `integral_e2`). The ratio is taken per seed because a
//!   seed fixes the initial poses, so both laws start alike; the median, because a seed on
//!   which one law is unlucky should not move the cell;
//! - `fl_chatter.csv`: per grid point, FL's median largest `|w|` and median number of
//!   forward/backward reversals over the seeds, and how many seeds chattered: FL
//!   *chatters* on a run when its largest applied `|w|` exceeds [`CHATTER_MAX_W`](crate::plots::robustness::CHATTER_MAX_W);
//! - `plots/robustness-<set>.png` (one per gain set) and `plots/robustness-fl-chatter.png`, heat maps
//!   ([`heatmap`](crate::plots::heatmap)) of those figures, every cell's value printed.
//!
//! Invariants: every number comes from the table as written (shortest round-trip text, so
//! a cell of `robustness.csv` parses back to the value computed); a grid point with no
//! pair of runs is NaN (`n/a`), never 0.

use super::heatmap::{draw_heatmap, HeatMap, Scale};
use super::PLOTS_DIR;
use crate::atomic_file::write_atomic;
use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The ratio table a sweep's heat maps are drawn from.
pub const RATIO_FILE: &str = "robustness.csv";
/// FL's chatter table.
pub const CHATTER_FILE: &str = "fl_chatter.csv";
/// FL chatters on a run whose largest applied `|w|` exceeds this (rad/s). A run that keeps
/// its heading loop peaks at about 4-15 rad/s on the paper's scene; one that loses it
/// (b1 > 1.25 b2, docs/paper.md) spikes to hundreds or thousands, where `tan(psi)` and
/// `1/cos(psi)` meet their floor, so any threshold in between splits them alike.
pub const CHATTER_MAX_W: f64 = 100.0;

/// One run of the table.
struct Row {
    controller: String,
    gain_set: String,
    seed: String,
    b: (f64, f64),
    ise: f64,
    max_w: f64,
    reversals: f64,
}

/// Median, smallest and largest of some values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    /// How many values.
    pub n: usize,
    /// Their median (the mean of the middle two for an even count); NaN for none.
    pub median: f64,
    /// The smallest; NaN for none.
    pub min: f64,
    /// The largest; NaN for none.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (non-finite ones left out).
    pub fn of(values: &[f64]) -> Spread {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = match n {
            0 => f64::NAN,
            _ if n % 2 == 1 => v[n / 2],
            _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        };
        Spread {
            n,
            median,
            min: v.first().copied().unwrap_or(f64::NAN),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// FL's heading figures at one grid point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chatter {
    /// Largest applied `|w|` (rad/s) over the seeds.
    pub max_abs_w: Spread,
    /// Forward/backward reversals over the seeds.
    pub reversals: Spread,
    /// Seeds on which FL chattered (largest `|w|` above [`CHATTER_MAX_W`]).
    pub chattering: usize,
}

/// The study: a grid of actuator gains, a ratio map per BGF gain set, FL's chatter.
#[derive(Clone, Debug, PartialEq)]
pub struct Study {
    /// b1 values, ascending.
    pub b1: Vec<f64>,
    /// b2 values, ascending.
    pub b2: Vec<f64>,
    /// Per BGF gain set (in the table's order): its name and one [`Spread`] of the ratio
    /// per grid point, `[i1 * b2.len() + i2]`.
    pub ratios: Vec<(String, Vec<Spread>)>,
    /// FL's figures per grid point, indexed like the ratios.
    pub chatter: Vec<Chatter>,
}

fn distinct(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// Reads `"[0.7, 1.3]"` (a `gains` cell) as a pair.
fn pair(cell: &str) -> Option<(f64, f64)> {
    let inner = cell.trim().strip_prefix('[')?.strip_suffix(']')?;
    let (a, b) = inner.split_once(',')?;
    Some((a.trim().parse().ok()?, b.trim().parse().ok()?))
}

impl Study {
    /// Reads the study from the text of a `results.csv`; `source` names it in errors.
    pub fn from_csv(text: &str, source: &str) -> Result<Study> {
        let bad = |why: String| Error::Input(format!("{source}: {why}"));
        let mut reader = csv::ReaderBuilder::new().from_reader(text.as_bytes());
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| bad(format!("not a results table ({e})")))?
            .iter()
            .map(str::to_string)
            .collect();
        let col = |name: &str| header.iter().position(|h| h == name);
        let need = |name: &str| {
            col(name).ok_or_else(|| {
                bad(format!(
                    "no `{name}` column; is this a sweep's results.csv? (`swarmcover sweep \
                     --collect DIR` rebuilds it)"
                ))
            })
        };
        let (c_ctrl, c_seed, c_ise, c_w, c_rev) = (
            need("controller")?,
            need("seed")?,
            need("integral_e2")?,
            need("max_abs_w")?,
            need("reversals")?,
        );
        let gains = match (col("b1"), col("b2"), col("gains").or(col("agents.gains"))) {
            (Some(a), Some(b), _) => (a, Some(b)),
            (_, _, Some(g)) => (g, None),
            _ => {
                return Err(bad(
                    "no actuator gains were swept: the heat map needs b1 and b2 columns \
                     (`sweep --set b1=0.5,1,1.5 --set b2=0.5,1,1.5`) or a gains column"
                        .into(),
                ))
            }
        };
        let c_set = col("bgf_gains");
        // Swept parameters sit between `id` and `integral_e2`; any not read here must be fixed.
        let mut known = vec![c_ctrl, c_seed, gains.0];
        known.extend(gains.1);
        known.extend(c_set);
        let others: Vec<usize> = (1..c_ise).filter(|i| !known.contains(i)).collect();
        let mut other_values: Vec<Vec<String>> = vec![Vec::new(); others.len()];

        let mut rows = Vec::new();
        for (n, record) in reader.records().enumerate() {
            let line = n + 2;
            let r = record.map_err(|e| bad(format!("line {line}: {e}")))?;
            let field = |i: usize| r.get(i).unwrap_or("");
            let num = |i: usize| {
                field(i).parse::<f64>().map_err(|_| {
                    bad(format!(
                        "line {line}: `{}` in column `{}` is not a number",
                        field(i),
                        header[i]
                    ))
                })
            };
            let b = match gains {
                (a, Some(b)) => (num(a)?, num(b)?),
                (g, None) => pair(field(g)).ok_or_else(|| {
                    bad(format!(
                        "line {line}: `{}` in column `{}` is not a gain pair b1,b2",
                        field(g),
                        header[g]
                    ))
                })?,
            };
            for (k, &i) in others.iter().enumerate() {
                if !other_values[k].iter().any(|v| v == field(i)) {
                    other_values[k].push(field(i).to_string());
                }
            }
            rows.push(Row {
                controller: field(c_ctrl).to_string(),
                gain_set: c_set.map_or("", field).to_string(),
                seed: field(c_seed).to_string(),
                b,
                ise: num(c_ise)?,
                max_w: num(c_w)?,
                reversals: num(c_rev)?,
            });
        }
        if let Some((k, _)) = other_values.iter().enumerate().find(|(_, v)| v.len() > 1) {
            return Err(bad(format!(
                "the sweep also varies `{}` ({}); the heat map compares runs that differ \
                 only in gains and seed: sweep one value of it per directory",
                header[others[k]],
                other_values[k].join(", ")
            )));
        }
        Study::from_rows(&rows).map_err(bad)
    }

    fn from_rows(rows: &[Row]) -> std::result::Result<Study, String> {
        let b1 = distinct(rows.iter().map(|r| r.b.0).collect());
        let b2 = distinct(rows.iter().map(|r| r.b.1).collect());
        if b1.len() < 2 || b2.len() < 2 {
            return Err(format!(
                "the actuator gains vary along one axis only (b1: {} values, b2: {}); a heat \
                 map needs at least two of each (`sweep --set b1=... --set b2=...`)",
                b1.len(),
                b2.len()
            ));
        }
        let cell = |b: (f64, f64)| {
            let i1 = b1
                .iter()
                .position(|&x| x == b.0)
                .expect("b1 is from the rows");
            let i2 = b2
                .iter()
                .position(|&x| x == b.1)
                .expect("b2 is from the rows");
            i1 * b2.len() + i2
        };
        let cells = b1.len() * b2.len();
        let key = |r: &Row| (r.seed.clone(), r.b.0.to_bits(), r.b.1.to_bits());
        let mut fl = HashMap::new();
        let mut fl_cells = vec![(Vec::new(), Vec::new()); cells];
        for r in rows.iter().filter(|r| r.controller == "fl") {
            if fl.insert(key(r), r.ise).is_some() {
                return Err(format!(
                    "two FL runs with seed {} and b = ({}, {}); the heat map needs one per \
                     seed and grid point",
                    r.seed, r.b.0, r.b.1
                ));
            }
            let c = &mut fl_cells[cell(r.b)];
            c.0.push(r.max_w);
            c.1.push(r.reversals);
        }
        if fl.is_empty() {
            return Err(
                "no FL runs (controller fl): the ratio is BGF's ISE over FL's; \
                 sweep with --controllers fl,bgf"
                    .into(),
            );
        }
        let mut sets: Vec<(String, Vec<Vec<f64>>)> = Vec::new();
        let mut seen = HashMap::new();
        for r in rows.iter().filter(|r| r.controller == "bgf") {
            let name = if r.gain_set.is_empty() {
                "bgf".to_string()
            } else {
                r.gain_set.clone()
            };
            let k = *seen.entry(name.clone()).or_insert_with(|| {
                sets.push((name.clone(), vec![Vec::new(); cells]));
                sets.len() - 1
            });
            if let Some(&f) = fl.get(&key(r)) {
                if f > 0.0 {
                    sets[k].1[cell(r.b)].push(r.ise / f);
                }
            }
        }
        if sets.is_empty() {
            return Err(
                "no BGF runs (controller bgf): the ratio is BGF's ISE over FL's; \
                 sweep with --controllers fl,bgf"
                    .into(),
            );
        }
        let chatter = fl_cells
            .iter()
            .map(|(w, rev)| Chatter {
                max_abs_w: Spread::of(w),
                reversals: Spread::of(rev),
                chattering: w.iter().filter(|&&x| x > CHATTER_MAX_W).count(),
            })
            .collect();
        Ok(Study {
            ratios: sets
                .into_iter()
                .map(|(name, per)| (name, per.iter().map(|v| Spread::of(v)).collect()))
                .collect(),
            b1,
            b2,
            chatter,
        })
    }

    /// The grid points in table order: `(index, b1, b2)`.
    fn points(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        self.b1.iter().enumerate().flat_map(move |(i1, &x)| {
            self.b2
                .iter()
                .enumerate()
                .map(move |(i2, &y)| (i1 * self.b2.len() + i2, x, y))
        })
    }

    /// `robustness.csv`: `gain_set,b1,b2,seeds,ratio_median,ratio_min,ratio_max`.
    pub fn ratio_csv(&self) -> String {
        let mut s = String::from("gain_set,b1,b2,seeds,ratio_median,ratio_min,ratio_max\n");
        for (name, cells) in &self.ratios {
            for (i, x, y) in self.points() {
                let c = cells[i];
                s.push_str(&format!(
                    "{name},{x},{y},{},{},{},{}\n",
                    c.n, c.median, c.min, c.max
                ));
            }
        }
        s
    }

    /// `fl_chatter.csv`: `b1,b2,seeds,median_max_abs_w,median_reversals,chattering_seeds`.
    pub fn chatter_csv(&self) -> String {
        let mut s =
            String::from("b1,b2,seeds,median_max_abs_w,median_reversals,chattering_seeds\n");
        for (i, x, y) in self.points() {
            let c = self.chatter[i];
            s.push_str(&format!(
                "{x},{y},{},{},{},{}\n",
                c.max_abs_w.n, c.max_abs_w.median, c.reversals.median, c.chattering
            ));
        }
        s
    }

    /// A Markdown table with a row per b1 and a column per b2.
    fn grid_table(&self, cell: impl Fn(usize) -> String) -> String {
        let mut s = String::from("| b1 \\ b2 |");
        for y in &self.b2 {
            s.push_str(&format!(" {y} |"));
        }
        s.push_str("\n|---|");
        s.push_str(&"---|".repeat(self.b2.len()));
        s.push('\n');
        for (i1, x) in self.b1.iter().enumerate() {
            s.push_str(&format!("| **{x}** |"));
            for i2 in 0..self.b2.len() {
                s.push_str(&format!(" {} |", cell(i1 * self.b2.len() + i2)));
            }
            s.push('\n');
        }
        s
    }

    /// The tables as Markdown: a ratio table per gain set, then FL's chatter.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        for (name, cells) in &self.ratios {
            let seeds = cells.iter().map(|c| c.n).max().unwrap_or(0);
            s.push_str(&format!(
                "ISE ratio BGF ({name}) / FL, median over {seeds} seeds of the per-seed ratio; \
                 below 1: BGF tracks better.\n\n"
            ));
            s.push_str(&self.grid_table(|i| ratio_text(cells[i].median)));
            s.push('\n');
        }
        s.push_str(&format!(
            "FL's largest |w| (rad/s), median over seeds, and in brackets the seeds on which \
             it chattered (largest |w| above {CHATTER_MAX_W} rad/s).\n\n"
        ));
        s.push_str(&self.grid_table(|i| {
            let c = self.chatter[i];
            format!(
                "{} ({}/{})",
                w_text(c.max_abs_w.median),
                c.chattering,
                c.max_abs_w.n
            )
        }));
        s.push_str("\nFL's forward/backward reversals, median over seeds.\n\n");
        s.push_str(&self.grid_table(|i| {
            let m = self.chatter[i].reversals.median;
            if m.is_finite() {
                format!("{m:.0}")
            } else {
                "n/a".into()
            }
        }));
        s
    }
}

fn ratio_text(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "n/a".into()
    }
}

fn w_text(v: f64) -> String {
    match v {
        v if !v.is_finite() => "n/a".into(),
        v if v >= 100.0 => format!("{v:.0}"),
        v => format!("{v:.1}"),
    }
}

/// Whether `dir` is a sweep directory (it holds `results.csv` or `sweep.toml`).
pub fn is_sweep_dir(dir: &Path) -> bool {
    dir.join(crate::sim::sweep::RESULTS_FILE).is_file()
        || dir.join(crate::sim::sweep::DEFINITION_FILE).is_file()
}

/// What [`plot_sweep`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPlots {
    /// Files written: the two tables, then the heat maps.
    pub written: Vec<PathBuf>,
    /// The study, as read.
    pub study: Study,
}

/// Reads `dir/results.csv`, writes the tables and draws the heat maps; see the module docs.
pub fn plot_sweep(dir: &Path) -> Result<SweepPlots> {
    let path = dir.join(crate::sim::sweep::RESULTS_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Error::Input(format!(
                "{}: no results.csv here; `swarmcover sweep --collect {}` builds it from the \
                 finished runs",
                dir.display(),
                dir.display()
            )))
        }
        Err(e) => return Err(crate::atomic_file::io_error(&path)(e)),
    };
    let study = Study::from_csv(&text, &path.display().to_string())?;
    let mut written = Vec::new();
    for (name, text) in [
        (RATIO_FILE, study.ratio_csv()),
        (CHATTER_FILE, study.chatter_csv()),
    ] {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes())?;
        written.push(p);
    }
    let plots = dir.join(PLOTS_DIR);
    for (name, cells) in &study.ratios {
        let seeds = cells.iter().map(|c| c.n).max().unwrap_or(0);
        let title = format!("ISE of BGF ({name}) / ISE of FL, median over {seeds} seeds");
        let values: Vec<f64> = cells.iter().map(|c| c.median).collect();
        let file = format!(
            "robustness-{}.png",
            crate::sim::sweep::set::id_text(&toml::Value::String(name.clone()))
        );
        let p = plots.join(file);
        draw_heatmap(
            &HeatMap {
                title: &title,
                x_desc: "actuator gain b1 (forward)",
                y_desc: "actuator gain b2 (turning)",
                bar_desc: "ISE ratio BGF / FL (below 1: BGF better)",
                xs: &study.b1,
                ys: &study.b2,
                values: &values,
                scale: Scale::Ratio,
                format: &ratio_text,
            },
            &p,
        )?;
        written.push(p);
    }
    let values: Vec<f64> = study.chatter.iter().map(|c| c.max_abs_w.median).collect();
    let p = plots.join("robustness-fl-chatter.png");
    draw_heatmap(
        &HeatMap {
            title: "FL: largest applied |w|, median over seeds",
            x_desc: "actuator gain b1 (forward)",
            y_desc: "actuator gain b2 (turning)",
            bar_desc: "largest |w| (rad/s)",
            xs: &study.b1,
            ys: &study.b2,
            values: &values,
            scale: Scale::Log,
            format: &w_text,
        },
        &p,
    )?;
    written.push(p);
    Ok(SweepPlots { written, study })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_takes_the_middle_and_skips_non_finite() {
        let s = Spread::of(&[3.0, 1.0, f64::NAN, 2.0, 10.0]);
        assert_eq!((s.n, s.median, s.min, s.max), (4, 2.5, 1.0, 10.0));
        assert_eq!(Spread::of(&[5.0, 1.0, 2.0]).median, 2.0);
        assert!(Spread::of(&[]).median.is_nan());
    }

    #[test]
    fn gain_pairs_parse_from_their_cell_text() {
        assert_eq!(pair("[0.7, 1.3]"), Some((0.7, 1.3)));
        assert_eq!(pair("[1,2]"), Some((1.0, 2.0)));
        assert_eq!(pair("0.7"), None);
        assert_eq!(pair("[a, 1]"), None);
    }
}
