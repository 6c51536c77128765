//! Plots of a run from its `metrics.csv`, drawn with plotters into PNG files.
//!
//! Input: a parsed [`Metrics`] (see [`metrics`] for the column layout) and the density's
//! trigger times (s). Output, in `DIR/plots/`:
//! - `distance_errors.png`: `e_k(t)` per agent (the paper's Fig. 3);
//! - `angular_errors.png`: `psi_k(t)` per agent (Fig. 4);
//! - `estimation_errors.png`: `|a_hat_k - a|` per agent and the consensus error (Fig. 5);
//! - `coverage_cost.png`: the locational cost `J(t)`;
//!
//! and, from several runs, [`plot_overlay`]'s comparison of the controllers' largest
//! distance error `max_k e_k(t)` on one figure; from a sweep directory, [`robustness`]'s
//! heat maps over the actuator gains ([`heatmap`] draws them). Every figure has a title, axis titles with
//! units, a legend, and the trigger times as dashed vertical lines.
//!
//! Text is drawn with an embedded font (DejaVu Sans, subset; `assets/fonts/`), so no system
//! fonts are needed. Non-finite samples break a line instead of distorting the axes. Files
//! are written under a temporary name and renamed, like frames.

pub mod heatmap;
pub mod metrics;
/// Reads sweep tables, so it needs the sweep (which needs `render` as well).
#[cfg(feature = "render")]
pub mod robustness;
mod text;

pub use metrics::Metrics;

use crate::atomic_file::{io_error, AtomicFile};
use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Folder of the plots inside a run's output directory.
pub const PLOTS_DIR: &str = "plots";
/// Size of every plot in pixels.
pub const PLOT_SIZE: (u32, u32) = (1000, 600);

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");
const FAMILY: &str = "sans-serif";

/// Agent and run colours on a white background (Tableau 10).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn register_font() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(Error::Render("the embedded plot font is invalid".into()))
    }
}

/// One line of a chart.
struct Line<'a> {
    label: String,
    t: &'a [f64],
    v: &'a [f64],
    colour: RGBColor,
    dashed: bool,
}

/// Titles of a chart.
struct Chart<'a> {
    title: &'a str,
    y_desc: &'a str,
    /// Whether the y axis starts at zero (for non-negative quantities).
    from_zero: bool,
}

/// Finite runs of `(t, v)` points.
fn finite_runs(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![Vec::new()];
    for (&x, &y) in t.iter().zip(v) {
        if x.is_finite() && y.is_finite() {
            runs.last_mut().expect("never empty").push((x, y));
        } else if !runs.last().expect("never empty").is_empty() {
            runs.push(Vec::new());
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Tick labels with as many decimals as ten ticks over `range` need, and no `-0`.
fn tick_formatter(range: f64) -> impl Fn(&f64) -> String {
    let step = range / 10.0;
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10()).ceil().clamp(0.0, 8.0) as usize
    } else {
        2
    };
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Render(format!("{}: drawing the plot: {e}", path.display()))
}

/// Draws `lines` into an RGB picture of [`PLOT_SIZE`].
fn draw_chart(
    chart: &Chart,
    lines: &[Line],
    triggers: &[f64],
    path: &Path,
) -> Result<image::RgbImage> {
    register_font()?;
    let (w, h) = PLOT_SIZE;
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let err = |e: &dyn std::fmt::Display| plot_error(path, e);
    {
        let backend = text::TextBackend::new(BitMapBackend::with_buffer(&mut buf, (w, h)), FONT)
            .ok_or_else(|| Error::Render("the embedded plot font is invalid".into()))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;

        let (t0, t1) = span(lines.iter().flat_map(|l| l.t.iter().copied())).unwrap_or((0.0, 1.0));
        let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
        let (mut y0, mut y1) = span(lines.iter().flat_map(|l| {
            l.t.iter()
                .zip(l.v)
                .filter(|(t, _)| t.is_finite())
                .map(|(_, v)| *v)
        }))
        .unwrap_or((0.0, 1.0));
        if chart.from_zero {
            y0 = y0.min(0.0);
        }
        if y1 <= y0 {
            y1 = y0 + y0.abs().max(1.0);
        }
        let pad = 0.05 * (y1 - y0);
        let (y0, y1) = (
            if chart.from_zero && y0 >= 0.0 {
                y0
            } else {
                y0 - pad
            },
            y1 + pad,
        );

        let mut ctx = ChartBuilder::on(&root)
            .caption(chart.title, (FAMILY, 26))
            .margin(18)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(|e| err(&e))?;
        let x_fmt = tick_formatter(t1 - t0);
        let y_fmt = tick_formatter(y1 - y0);
        ctx.configure_mesh()
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_desc("time t (s)")
            .y_desc(chart.y_desc)
            .axis_desc_style((FAMILY, 18))
            .label_style((FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(|e| err(&e))?;

        let grey = RGBColor(90, 90, 90);
        for (i, &tr) in triggers
            .iter()
            .filter(|t| t.is_finite() && **t >= t0 && **t <= t1)
            .enumerate()
        {
            let s = DashedLineSeries::new([(tr, y0), (tr, y1)], 8, 6, grey.stroke_width(1));
            let drawn = ctx.draw_series(s).map_err(|e| err(&e))?;
            if i == 0 {
                drawn.label("trigger").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(1))
                });
            }
        }
        for line in lines {
            let style = line.colour.stroke_width(2);
            for (i, run) in finite_runs(line.t, line.v).into_iter().enumerate() {
                let drawn = if line.dashed {
                    ctx.draw_series(DashedLineSeries::new(run, 10, 5, style))
                } else {
                    ctx.draw_series(LineSeries::new(run, style))
                }
                .map_err(|e| err(&e))?;
                if i == 0 {
                    drawn
                        .label(line.label.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
                }
            }
        }
        ctx.configure_series_labels()
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    image::RgbImage::from_raw(w, h, buf).ok_or_else(|| err(&"buffer size"))
}

/// Writes a PNG atomically ([`AtomicFile`]: a temporary name in the same folder, then a
/// rename), creating the folder if needed.
fn save_png(path: &Path, picture: &image::RgbImage) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io_error(parent))?;
    }
    let mut file = AtomicFile::create(path)?;
    picture
        .write_to(&mut file, image::ImageFormat::Png)
        .map_err(|e| Error::Render(format!("{}: {e}", path.display())))?;
    file.commit()
}

fn agent_lines<'a>(m: &'a Metrics, quantity: &str, symbol: &str) -> Vec<Line<'a>> {
    m.agents()
        .iter()
        .enumerate()
        .filter_map(|(n, id)| {
            m.agent(quantity, id).map(|v| Line {
                label: format!("{symbol}, agent {id}"),
                t: m.time(),
                v,
                colour: COLOURS[n % COLOURS.len()],
                dashed: false,
            })
        })
        .collect()
}

/// Which figure to draw from one run's metrics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// `e_k(t)`: `distance_errors.png`.
    DistanceErrors,
    /// `psi_k(t)`: `angular_errors.png`.
    AngularErrors,
    /// `|a_hat_k - a|` and the consensus error: `estimation_errors.png`.
    EstimationErrors,
    /// `J(t)`: `coverage_cost.png`.
    CoverageCost,
}

impl Figure {
    /// All figures, in the order [`plot_dir`] draws them.
    pub const ALL: [Figure; 4] = [
        Figure::DistanceErrors,
        Figure::AngularErrors,
        Figure::EstimationErrors,
        Figure::CoverageCost,
    ];

    /// The file name inside `plots/`.
    pub fn file_name(self) -> &'static str {
        match self {
            Figure::DistanceErrors => "distance_errors.png",
            Figure::AngularErrors => "angular_errors.png",
            Figure::EstimationErrors => "estimation_errors.png",
            Figure::CoverageCost => "coverage_cost.png",
        }
    }
}

/// Draws `figure` from `m` into the PNG `path`. Errors ([`Error::Input`]) if `m` has none
/// of the figure's columns or they hold no finite value.
pub fn plot_figure(m: &Metrics, figure: Figure, triggers: &[f64], path: &Path) -> Result<()> {
    let (chart, lines) = match figure {
        Figure::DistanceErrors => (
            Chart {
                title: "Distance errors eₖ(t) = |pₖ − Cₖ|",
                y_desc: "distance error eₖ (m)",
                from_zero: true,
            },
            agent_lines(m, "e", "eₖ"),
        ),
        Figure::AngularErrors => (
            Chart {
                title: "Angular errors ψₖ(t)",
                y_desc: "angular error ψₖ (rad)",
                from_zero: false,
            },
            agent_lines(m, "psi", "ψₖ"),
        ),
        Figure::EstimationErrors => {
            let mut lines = agent_lines(m, "aerr", "|âₖ − a|");
            if let Some(v) = m.column("consensus_error") {
                lines.push(Line {
                    label: "consensus error Σ|âₖ − âₗ|".into(),
                    t: m.time(),
                    v,
                    colour: BLACK,
                    dashed: true,
                });
            }
            (
                Chart {
                    title: "Estimation errors |âₖ − a| and consensus error",
                    y_desc: "estimation error (dimensionless)",
                    from_zero: true,
                },
                lines,
            )
        }
        Figure::CoverageCost => (
            Chart {
                title: "Coverage cost J(t)",
                y_desc: "coverage cost J (density × m⁴)",
                from_zero: true,
            },
            m.column("J")
                .map(|v| Line {
                    label: "J".into(),
                    t: m.time(),
                    v,
                    colour: COLOURS[0],
                    dashed: false,
                })
                .into_iter()
                .collect(),
        ),
    };
    if lines.is_empty() {
        return Err(Error::Input(format!(
            "{}: the metrics have none of its columns",
            figure.file_name()
        )));
    }
    if lines.iter().all(|l| finite_runs(l.t, l.v).is_empty()) {
        return Err(Error::Input(format!(
            "{}: its columns hold no finite values",
            figure.file_name()
        )));
    }
    save_png(path, &draw_chart(&chart, &lines, triggers, path)?)
}

/// Draws the controllers' largest distance error `max_k e_k(t)` on one figure, one line per
/// `(label, metrics)` run, into the PNG `path`.
pub fn plot_overlay(runs: &[(&str, &Metrics)], triggers: &[f64], path: &Path) -> Result<()> {
    let maxima: Vec<Vec<f64>> = runs.iter().map(|(_, m)| m.max_over_agents("e")).collect();
    let lines: Vec<Line> = runs
        .iter()
        .zip(&maxima)
        .enumerate()
        .map(|(n, ((label, m), v))| Line {
            label: format!("{label}: maxₖ eₖ"),
            t: m.time(),
            v,
            colour: COLOURS[n % COLOURS.len()],
            dashed: false,
        })
        .collect();
    let chart = Chart {
        title: "Largest distance error maxₖ eₖ(t), controllers compared",
        y_desc: "distance error maxₖ eₖ (m)",
        from_zero: true,
    };
    save_png(path, &draw_chart(&chart, &lines, triggers, path)?)
}

/// What [`plot_dir`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlotReport {
    /// Plots written.
    pub written: Vec<PathBuf>,
    /// Figures left out, with the reason (their columns are missing).
    pub skipped: Vec<String>,
}

fn check_dir(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        return Err(Error::Input(format!(
            "{}: no such directory",
            dir.display()
        )));
    }
    let csv = dir.join("metrics.csv");
    if !csv.is_file() {
        return Err(Error::Input(format!(
            "{}: no metrics.csv here; `swarmcover run --out {}` writes one",
            dir.display(),
            dir.display()
        )));
    }
    Ok(csv)
}

/// Redraws every figure from `dir/metrics.csv` into `dir/plots/`, with `triggers` (s) marked.
/// Figures whose columns are missing are skipped and reported.
pub fn plot_dir(dir: &Path, triggers: &[f64]) -> Result<PlotReport> {
    let m = Metrics::read(&check_dir(dir)?)?;
    let out = dir.join(PLOTS_DIR);
    std::fs::create_dir_all(&out).map_err(|e| Error::Io {
        path: out.display().to_string(),
        source: e,
    })?;
    let mut report = PlotReport::default();
    for figure in Figure::ALL {
        let path = out.join(figure.file_name());
        match plot_figure(&m, figure, triggers, &path) {
            Ok(()) => report.written.push(path),
            Err(Error::Input(why)) => report.skipped.push(why),
            Err(e) => return Err(e),
        }
    }
    Ok(report)
}

/// Reads `dir/metrics.csv` of each `(label, dir)` run and draws [`plot_overlay`] into `path`.
pub fn plot_compare(runs: &[(&str, &Path)], triggers: &[f64], path: &Path) -> Result<()> {
    let metrics: Vec<Metrics> = runs
        .iter()
        .map(|(_, d)| check_dir(d).and_then(|csv| Metrics::read(&csv)))
        .collect::<Result<_>>()?;
    let pairs: Vec<(&str, &Metrics)> = runs.iter().map(|r| r.0).zip(&metrics).collect();
    plot_overlay(&pairs, triggers, path)
}

/// Trigger times recorded in `dir/summary.json`: a top-level (or `scenario.`) `triggers`
/// array of numbers or of objects with a numeric `t`, `time` or `at`. No summary.json gives
/// none; one that cannot be read, is not JSON or has no such array is an [`Error::Input`]
/// naming the file, for the caller to warn about (the plots can still be drawn without).
pub fn read_triggers(dir: &Path) -> Result<Vec<f64>> {
    let path = dir.join("summary.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(Error::Io {
                path: path.display().to_string(),
                source: e,
            })
        }
    };
    let bad = |why: &str| Error::Input(format!("{}: {why}", path.display()));
    let json = serde_json::from_str::<serde_json::Value>(&text)
        .map_err(|e| bad(&format!("not valid JSON ({e})")))?;
    let list = json
        .get("triggers")
        .or_else(|| json.get("scenario").and_then(|s| s.get("triggers")))
        .and_then(|v| v.as_array())
        .ok_or_else(|| bad("has no `triggers` array"))?;
    list.iter()
        .map(|v| {
            v.as_f64().or_else(|| {
                ["t", "time", "at"]
                    .iter()
                    .find_map(|k| v.get(k).and_then(|x| x.as_f64()))
            })
        })
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| bad("a `triggers` entry holds no time"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_fit_the_range() {
        let f = tick_formatter(60.0);
        assert_eq!(f(&10.0), "10");
        let f = tick_formatter(1.4);
        assert_eq!(f(&-0.000001), "0.0");
        assert_eq!(f(&0.4), "0.4");
        let f = tick_formatter(0.05);
        assert_eq!(f(&0.025), "0.025");
    }

    #[test]
    fn finite_runs_split_at_gaps() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let v = [1.0, f64::NAN, 2.0, 3.0, f64::INFINITY];
        assert_eq!(
            finite_runs(&t, &v),
            vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]
        );
    }
}
