//! A heat map of one value over a grid of two parameters, drawn with plotters into a PNG.
//!
//! Input: a [`HeatMap`]: the x and y parameter values (columns and rows, in the order
//! given, the first row at the bottom), one value per cell (`values[ix * ys.len() + iy]`;
//! NaN for a cell with no data) and a [`Scale`]. Output: a PNG of [`HEATMAP_SIZE`] with a
//! title, both axis titles, a tick label per column and row, every cell's value printed in
//! it, and a colour bar with its own title and ticks.
//!
//! Everything is placed in pixels rather than through a plotters chart: the cells are
//! categories, one tick each, which plotters' numeric axes would place at "nice" values
//! instead. Colours are logarithmic in the value, since both maps drawn so far (ratios and
//! input peaks) span orders of magnitude or are read as factors. A cell with no data is
//! grey and reads "n/a". The file is written atomically like every plot.

use super::{plot_error, register_font, save_png, text::TextBackend, FAMILY, FONT};
use crate::error::{Error, Result};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Size of a heat map in pixels.
pub const HEATMAP_SIZE: (u32, u32) = (900, 720);

/// How values map to colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    /// Ratios: blue below 1, white at 1, red above, symmetric in `log(value)` (so 0.5 and
    /// 2 are equally strong).
    Ratio,
    /// Positive values from pale yellow (smallest) to dark red (largest), in `log(value)`.
    Log,
}

/// What to draw.
pub struct HeatMap<'a> {
    /// Figure title.
    pub title: &'a str,
    /// Title of the x axis (the columns).
    pub x_desc: &'a str,
    /// Title of the y axis (the rows).
    pub y_desc: &'a str,
    /// Title of the colour bar.
    pub bar_desc: &'a str,
    /// Column values, left to right.
    pub xs: &'a [f64],
    /// Row values, bottom to top.
    pub ys: &'a [f64],
    /// One value per cell, `values[ix * ys.len() + iy]`; NaN: no data.
    pub values: &'a [f64],
    /// The colour scale.
    pub scale: Scale,
    /// How a cell's value is printed.
    pub format: &'a dyn Fn(f64) -> String,
}

const BLUE: (f64, f64, f64) = (59.0, 76.0, 192.0);
const PALE: (f64, f64, f64) = (247.0, 247.0, 247.0);
const RED: (f64, f64, f64) = (180.0, 4.0, 38.0);
/// Yellow-orange-red, light to dark (ColorBrewer YlOrRd).
const YL_OR_RD: [(f64, f64, f64); 5] = [
    (255.0, 255.0, 204.0),
    (254.0, 217.0, 118.0),
    (253.0, 141.0, 60.0),
    (227.0, 26.0, 28.0),
    (128.0, 0.0, 38.0),
];
const MISSING: RGBColor = RGBColor(200, 200, 200);

fn lerp(a: (f64, f64, f64), b: (f64, f64, f64), t: f64) -> RGBColor {
    let c = |x: f64, y: f64| (x + (y - x) * t).round().clamp(0.0, 255.0) as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

/// The colour at `t` in `[0, 1]` along `stops`, evenly spaced.
fn along(stops: &[(f64, f64, f64)], t: f64) -> RGBColor {
    let x = t.clamp(0.0, 1.0) * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    lerp(stops[i], stops[i + 1], x - i as f64)
}

/// The value range a scale spans, in `log(value)`: `(lo, hi)` with `lo < hi`.
fn log_range(scale: Scale, values: &[f64]) -> Option<(f64, f64)> {
    let logs = values
        .iter()
        .filter(|v| v.is_finite() && **v > 0.0)
        .map(|v| v.ln());
    let (lo, hi) = logs.fold(None, |acc: Option<(f64, f64)>, l| match acc {
        None => Some((l, l)),
        Some((a, b)) => Some((a.min(l), b.max(l))),
    })?;
    Some(match scale {
        // At least +-5 % so that a map of ratios all near 1 stays pale.
        Scale::Ratio => {
            let m = lo.abs().max(hi.abs()).max(1.05f64.ln());
            (-m, m)
        }
        Scale::Log if hi - lo < 1e-9 => (lo - 0.5, hi + 0.5),
        Scale::Log => (lo, hi),
    })
}

/// The colour of `value` on `scale` over `range` (from [`log_range`]).
fn colour(scale: Scale, range: (f64, f64), value: f64) -> RGBColor {
    if !(value.is_finite() && value > 0.0) {
        return MISSING;
    }
    let t = ((value.ln() - range.0) / (range.1 - range.0)).clamp(0.0, 1.0);
    match scale {
        Scale::Ratio if t < 0.5 => lerp(BLUE, PALE, t * 2.0),
        Scale::Ratio => lerp(PALE, RED, t * 2.0 - 1.0),
        Scale::Log => along(&YL_OR_RD, t),
    }
}

/// Black text on light cells, white on dark ones.
fn ink(c: RGBColor) -> RGBColor {
    let luma = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
    if luma < 128.0 {
        WHITE
    } else {
        BLACK
    }
}

/// Tick value as printed on the colour bar: three significant digits.
fn bar_label(v: f64) -> String {
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{v:.digits$}")
}

/// Draws `map` into the PNG `path`. Errors ([`Error::Input`]) when the value count does not
/// match the grid or no cell holds a positive finite value.
pub fn draw_heatmap(map: &HeatMap, path: &Path) -> Result<()> {
    let (nx, ny) = (map.xs.len(), map.ys.len());
    if nx == 0 || ny == 0 || map.values.len() != nx * ny {
        return Err(Error::Input(format!(
            "{}: a heat map needs one value per cell ({nx} x {ny}), got {}",
            path.display(),
            map.values.len()
        )));
    }
    let range = log_range(map.scale, map.values).ok_or_else(|| {
        Error::Input(format!(
            "{}: no cell holds a positive finite value",
            path.display()
        ))
    })?;
    register_font()?;
    let (w, h) = HEATMAP_SIZE;
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let err = |e: &dyn std::fmt::Display| plot_error(path, e);
    {
        let backend = TextBackend::new(BitMapBackend::with_buffer(&mut buf, (w, h)), FONT)
            .ok_or_else(|| Error::Render("the embedded plot font is invalid".into()))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let style = |size: i32, h: HPos, v: VPos| {
            TextStyle::from((FAMILY, size).into_font()).pos(Pos::new(h, v))
        };
        let text = |s: String, at: (i32, i32), st: TextStyle| -> Result<()> {
            root.draw(&Text::new(s, at, st)).map_err(|e| err(&e))
        };

        // Layout in pixels: the cells, square, in the space left of the colour bar.
        let (left, top, right_room, bottom_room) = (120, 70, 230, 100);
        let cell = ((w as i32 - left - right_room) / nx as i32)
            .min((h as i32 - top - bottom_room) / ny as i32)
            .max(8);
        let (pw, ph) = (cell * nx as i32, cell * ny as i32);
        text(
            map.title.to_string(),
            (w as i32 / 2, 24),
            style(24, HPos::Center, VPos::Center),
        )?;
        let fmt = map.format;
        for ix in 0..nx {
            for iy in 0..ny {
                let v = map.values[ix * ny + iy];
                let c = colour(map.scale, range, v);
                let x0 = left + ix as i32 * cell;
                let y0 = top + (ny - 1 - iy) as i32 * cell;
                root.draw(&Rectangle::new(
                    [(x0, y0), (x0 + cell, y0 + cell)],
                    c.filled(),
                ))
                .map_err(|e| err(&e))?;
                let label = if v.is_finite() { fmt(v) } else { "n/a".into() };
                let size = (cell / 5).clamp(10, 22);
                text(
                    label,
                    (x0 + cell / 2, y0 + cell / 2),
                    style(size, HPos::Center, VPos::Center).color(&ink(c)),
                )?;
            }
        }
        root.draw(&Rectangle::new(
            [(left, top), (left + pw, top + ph)],
            RGBColor(90, 90, 90).stroke_width(1),
        ))
        .map_err(|e| err(&e))?;
        for (ix, x) in map.xs.iter().enumerate() {
            let cx = left + ix as i32 * cell + cell / 2;
            text(
                format!("{x}"),
                (cx, top + ph + 8),
                style(16, HPos::Center, VPos::Top),
            )?;
        }
        for (iy, y) in map.ys.iter().enumerate() {
            let cy = top + (ny - 1 - iy) as i32 * cell + cell / 2;
            text(
                format!("{y}"),
                (left - 10, cy),
                style(16, HPos::Right, VPos::Center),
            )?;
        }
        text(
            map.x_desc.to_string(),
            (left + pw / 2, top + ph + 44),
            style(18, HPos::Center, VPos::Top),
        )?;
        text(
            map.y_desc.to_string(),
            (left - 70, top + ph / 2),
            style(18, HPos::Center, VPos::Center).transform(FontTransform::Rotate270),
        )?;

        // The colour bar: thin slices from the bottom (lo) to the top (hi), five ticks.
        let (bx, bw) = (left + pw + 40, 26);
        let slices = ph.max(1);
        for k in 0..slices {
            let t = (k as f64 + 0.5) / slices as f64;
            let v = (range.0 + t * (range.1 - range.0)).exp();
            let y = top + ph - 1 - k;
            root.draw(&Rectangle::new(
                [(bx, y), (bx + bw, y + 1)],
                colour(map.scale, range, v).filled(),
            ))
            .map_err(|e| err(&e))?;
        }
        root.draw(&Rectangle::new(
            [(bx, top), (bx + bw, top + ph)],
            RGBColor(90, 90, 90).stroke_width(1),
        ))
        .map_err(|e| err(&e))?;
        for k in 0..=4 {
            let t = k as f64 / 4.0;
            let v = (range.0 + t * (range.1 - range.0)).exp();
            let y = top + ph - (t * ph as f64).round() as i32;
            root.draw(&PathElement::new(
                vec![(bx + bw, y), (bx + bw + 6, y)],
                RGBColor(90, 90, 90).stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
            text(
                bar_label(v),
                (bx + bw + 10, y),
                style(15, HPos::Left, VPos::Center),
            )?;
        }
        text(
            map.bar_desc.to_string(),
            (bx + bw + 90, top + ph / 2),
            style(18, HPos::Center, VPos::Center).transform(FontTransform::Rotate270),
        )?;
        root.present().map_err(|e| err(&e))?;
    }
    let picture = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| err(&"buffer size"))?;
    save_png(path, &picture)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratios_are_white_at_one_and_symmetric_in_log() {
        let range = log_range(Scale::Ratio, &[0.5, 1.0, 1.2]).unwrap();
        assert!((range.0 + 2f64.ln()).abs() < 1e-12 && (range.1 - 2f64.ln()).abs() < 1e-12);
        assert_eq!(colour(Scale::Ratio, range, 1.0), RGBColor(247, 247, 247));
        assert_eq!(colour(Scale::Ratio, range, 0.5), RGBColor(59, 76, 192));
        assert_eq!(colour(Scale::Ratio, range, 2.0), RGBColor(180, 4, 38));
        assert_eq!(colour(Scale::Ratio, range, f64::NAN), MISSING);
    }

    #[test]
    fn log_scale_runs_light_to_dark_and_survives_one_value() {
        let range = log_range(Scale::Log, &[5.0, 50.0, 5000.0, f64::NAN]).unwrap();
        assert_eq!(colour(Scale::Log, range, 5.0), RGBColor(255, 255, 204));
        assert_eq!(colour(Scale::Log, range, 5000.0), RGBColor(128, 0, 38));
        let one = log_range(Scale::Log, &[7.0]).unwrap();
        assert!(one.0 < one.1);
        assert!(log_range(Scale::Log, &[f64::NAN, 0.0]).is_none());
        assert_eq!(bar_label(1.0), "1.00");
        assert_eq!(bar_label(4002.3), "4002");
    }
}
