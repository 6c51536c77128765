//! The scaling figure: time per step against grid cells plus agents, log-log, from the rows
//! of `swarmcover bench --json`, with the memory-traffic floor beside it.
//!
//! Input: the JSON text `bench --json` prints (its `results` rows; skipped rows are left
//! out) and, per row, the floor: the time of a plain copy of the bytes a step cannot avoid
//! moving ([`step_bytes`]), measured on the machine drawing the figure ([`copy_floor_ms`]).
//! Output: one PNG of [`super::PLOT_SIZE`], written atomically: a line per agent count
//! across the grids, the floor as a dashed line, and a dotted guide of slope one (time
//! proportional to cells + agents) through the largest configuration.

use super::{plot_error, register_font, save_png, text, COLOURS, FAMILY, FONT, PLOT_SIZE};
use crate::error::{Error, Result};
use plotters::prelude::*;
use rayon::prelude::*;
use std::path::Path;

/// One timed configuration of `bench --json`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalingPoint {
    /// `cpu (...)` or `gpu: ...`, as the row names its backend.
    pub backend_name: String,
    /// Grid cells.
    pub cells: u64,
    /// Agents.
    pub n: u64,
    /// Median time per step (ms).
    pub ms: f64,
}

impl ScalingPoint {
    /// The x coordinate of the figure: cells + agents.
    pub fn size(&self) -> f64 {
        (self.cells + self.n) as f64
    }
}

/// The timed rows of `bench --json` output (`source` names it in errors).
pub fn read_bench_json(text: &str, source: &str) -> Result<Vec<ScalingPoint>> {
    let bad = |why: &str| {
        Error::Input(format!(
            "{source}: not `swarmcover bench --json` output: {why}"
        ))
    };
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(&e.to_string()))?;
    let rows = v
        .get("results")
        .and_then(|r| r.as_array())
        .ok_or_else(|| bad("no `results` list"))?;
    let mut out = Vec::new();
    for r in rows {
        let Some(ms) = r.get("ms_per_step").and_then(|m| m.as_f64()) else {
            continue; // skipped configuration
        };
        let field = |k: &str| {
            r.get(k)
                .and_then(|x| x.as_u64())
                .ok_or_else(|| bad(&format!("a row without `{k}`")))
        };
        if !(ms.is_finite() && ms > 0.0) {
            return Err(bad(&format!("a row with ms_per_step {ms}")));
        }
        out.push(ScalingPoint {
            backend_name: r
                .get("backend_name")
                .and_then(|b| b.as_str())
                .unwrap_or("?")
                .to_string(),
            cells: field("width")? * field("height")?,
            n: field("n")?,
            ms,
        });
    }
    if out.is_empty() {
        return Err(bad("no timed rows"));
    }
    Ok(out)
}

/// Bytes a step must move at the least: the density grid read once (8 bytes a cell), the
/// agents' positions in (16 bytes each) and their sums out (40 bytes each).
pub fn step_bytes(cells: u64, n: u64) -> u64 {
    8 * cells + 56 * n
}

/// The fastest of `repeats` plain copies of `bytes` bytes between two buffers already
/// touched (ms), split into 1 MiB pieces over all threads as the step is.
pub fn copy_floor_ms(bytes: u64, repeats: usize) -> f64 {
    let words = (bytes as usize).div_ceil(8).max(1);
    let src: Vec<u64> = (0..words as u64).collect();
    let mut dst = vec![0u64; words];
    const PIECE: usize = 1 << 17;
    (0..repeats.max(1))
        .map(|_| {
            let t = std::time::Instant::now();
            dst.par_chunks_mut(PIECE)
                .zip(src.par_chunks(PIECE))
                .for_each(|(d, s)| d.copy_from_slice(s));
            std::hint::black_box(&dst);
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// Draws the figure of `points` (one backend's) and `floor` (ms per point, in the same
/// order) into `path`.
pub fn plot_scaling(
    points: &[ScalingPoint],
    floor: &[f64],
    title: &str,
    path: &Path,
) -> Result<()> {
    if points.is_empty() || floor.len() != points.len() {
        return Err(Error::Input(
            "the scaling plot needs timed rows and one floor per row".into(),
        ));
    }
    register_font()?;
    let err = |e: &dyn std::fmt::Display| plot_error(path, e);
    let (w, h) = PLOT_SIZE;
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let xs = points.iter().map(|p| p.size());
    let ys = points.iter().map(|p| p.ms).chain(floor.iter().copied());
    let (x0, x1) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let (y0, y1) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let (x0, x1, y0, y1) = (x0 / 1.5, x1 * 1.5, (y0 / 2.0).max(1e-6), y1 * 2.0);
    {
        let backend = text::TextBackend::new(BitMapBackend::with_buffer(&mut buf, (w, h)), FONT)
            .ok_or_else(|| Error::Render("the embedded plot font is invalid".into()))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut ctx = ChartBuilder::on(&root)
            .caption(title, (FAMILY, 24))
            .margin(18)
            .x_label_area_size(52)
            .y_label_area_size(78)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| err(&e))?;
        ctx.configure_mesh()
            .x_desc("grid cells + agents")
            .y_desc("time per step (ms)")
            .x_label_formatter(&|v: &f64| format!("{v:.0e}"))
            .y_label_formatter(&|v: &f64| format!("{v}"))
            .axis_desc_style((FAMILY, 18))
            .label_style((FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(|e| err(&e))?;
        let mut counts: Vec<u64> = points.iter().map(|p| p.n).collect();
        counts.sort_unstable();
        counts.dedup();
        for (c, &n) in counts.iter().enumerate() {
            // (size, time, floor) of this agent count's grids, by size.
            let mut line: Vec<(f64, f64, f64)> = points
                .iter()
                .zip(floor)
                .filter(|(p, _)| p.n == n)
                .map(|(p, &f)| (p.size(), p.ms, f))
                .collect();
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            let colour = COLOURS[c % COLOURS.len()];
            let style = colour.stroke_width(2);
            let timed: Vec<(f64, f64)> = line.iter().map(|&(x, t, _)| (x, t)).collect();
            ctx.draw_series(LineSeries::new(timed.clone(), style))
                .map_err(|e| err(&e))?
                .label(format!("N = {n}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            ctx.draw_series(timed.iter().map(|&p| Circle::new(p, 4, style.filled())))
                .map_err(|e| err(&e))?;
            let thin = colour.stroke_width(1);
            let low = line.iter().map(|&(x, _, f)| (x, f));
            let drawn = ctx
                .draw_series(DashedLineSeries::new(low, 6, 5, thin))
                .map_err(|e| err(&e))?;
            if c == 0 {
                let grey = RGBColor(60, 60, 60).stroke_width(1);
                drawn
                    .label("dashed: memory floor (a copy of the step's bytes)")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], grey));
            }
        }
        let top = points
            .iter()
            .max_by(|a, b| a.size().total_cmp(&b.size()))
            .expect("not empty");
        let guide = RGBColor(150, 150, 150).stroke_width(1);
        let slope = |x: f64| top.ms * x / top.size();
        ctx.draw_series(DashedLineSeries::new(
            [(x0, slope(x0)), (x1, slope(x1))],
            3,
            4,
            guide,
        ))
        .map_err(|e| err(&e))?
        .label("slope 1 (linear in cells + agents)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], guide));
        ctx.configure_series_labels()
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    let picture = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| err(&"buffer size"))?;
    save_png(path, &picture)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_json_rows_are_read_and_skipped_rows_left_out() {
        let text = r#"{"results": [
            {"backend_name": "cpu", "width": 256, "height": 128, "n": 5, "ms_per_step": 0.5},
            {"backend_name": "cpu", "width": 512, "height": 512, "n": 5, "ms_per_step": null,
             "skipped": "over budget"}]}"#;
        let rows = read_bench_json(text, "b.json").unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!((rows[0].cells, rows[0].n, rows[0].ms), (256 * 128, 5, 0.5));
        for bad in ["[]", "{\"results\": []}", "not json"] {
            let e = read_bench_json(bad, "b.json").unwrap_err().to_string();
            assert!(e.contains("b.json"), "{e}");
        }
    }

    #[test]
    fn the_figure_is_written_whole() {
        let dir = std::env::temp_dir().join(format!("sc-scaling-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scaling.png");
        let points: Vec<ScalingPoint> = [
            (65536u64, 5u64, 0.2),
            (1 << 20, 5, 1.5),
            (1 << 20, 100_000, 9.0),
        ]
        .iter()
        .map(|&(cells, n, ms)| ScalingPoint {
            backend_name: "cpu".into(),
            cells,
            n,
            ms,
        })
        .collect();
        let floor: Vec<f64> = points.iter().map(|p| p.ms / 10.0).collect();
        plot_scaling(&points, &floor, "test", &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), PLOT_SIZE);
        // Something besides the white background was drawn.
        assert!(img.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 1000);
        assert!(plot_scaling(&points, &floor[..1], "test", &path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_floor_counts_the_step_bytes() {
        assert_eq!(step_bytes(1 << 20, 1_000_000), 8 * (1 << 20) + 56_000_000);
        let ms = copy_floor_ms(1 << 20, 2);
        assert!(ms.is_finite() && ms > 0.0, "{ms}");
    }
}
