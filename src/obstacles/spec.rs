//! The obstacle SPEC grammar used by `--obstacles` and `[world] obstacles`.
//!
//! ```text
//! SPEC  := TERM ( '+' TERM )*
//! TERM  := 'rect:'    'x0=' V ',y0=' V ',x1=' V ',y1=' V   (any key order)
//!        | 'disc:'    'cx=' V ',cy=' V ',r=' V
//!        | 'polygon:' 'x=' V (';' V)* ',y=' V (';' V)*     the vertices in order around it
//!        | 'image:'   PATH [',threshold=' T]               blocked where luminance < T (0.5)
//! ```
//! Lengths are metres in world coordinates. A polygon lists its vertices' x and y as two
//! `;`-separated lists of equal length (`polygon:x=1;4;4,y=1;1;3` is a triangle); it must be
//! simple (no two edges cross or touch) with at least 3 vertices. An image is stretched over
//! the world as a density image is ([`crate::density::ImageField`]: top row along `y1`,
//! bilinear luminance in [0, 1]). As in the density SPEC, a `+` splits terms only where a
//! term name follows it, so `1e+3` is a number.

use super::{Obstacle, Obstacles};
use crate::density::ImageField;
use crate::error::{Error, Result};
use crate::world::World;
use glam::DVec2;
use std::collections::BTreeMap;

const KINDS: [&str; 4] = ["rect", "disc", "polygon", "image"];

/// The threshold of an `image:` term without `threshold=`.
pub const DEFAULT_THRESHOLD: f64 = 0.5;

fn bad(msg: impl Into<String>) -> Error {
    Error::InvalidObstacles(msg.into())
}

/// Parses a whole SPEC (see the module docs).
pub fn parse(spec: &str, world: &World) -> Result<Obstacles> {
    if spec.trim().is_empty() {
        return Err(bad(
            "empty obstacle spec; try `rect:x0=4,y0=0,x1=5,y1=6` or `disc:cx=5,cy=5,r=1`",
        ));
    }
    let mut out = Obstacles::default();
    for term in crate::density::split_terms(spec, &KINDS) {
        let term = term.trim();
        out.push(parse_term(term, world)?, term.to_string())?;
    }
    Ok(out)
}

/// A term's `key=value` pairs, values kept as text (a polygon's are lists).
struct Pairs<'a> {
    kind: &'a str,
    map: BTreeMap<&'a str, &'a str>,
}

impl<'a> Pairs<'a> {
    fn parse(kind: &'a str, body: &'a str, allowed: &[&str]) -> Result<Pairs<'a>> {
        let pairs = crate::density::key_values(kind, body, allowed, Error::InvalidObstacles)?;
        Ok(Pairs {
            kind,
            map: pairs.into_iter().collect(),
        })
    }

    fn text(&self, key: &str) -> Result<&'a str> {
        self.map
            .get(key)
            .copied()
            .ok_or_else(|| bad(format!("{}: missing key `{key}`", self.kind)))
    }

    fn number_in(&self, key: &str, text: &str) -> Result<f64> {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| bad(format!("{}: `{key}` is not a number: `{text}`", self.kind)))?;
        if !v.is_finite() {
            return Err(bad(format!(
                "{}: `{key}` must be finite, got `{text}`",
                self.kind
            )));
        }
        Ok(v)
    }

    fn number(&self, key: &str) -> Result<f64> {
        self.number_in(key, self.text(key)?)
    }

    fn list(&self, key: &str) -> Result<Vec<f64>> {
        self.text(key)?
            .split(';')
            .map(|t| self.number_in(key, t))
            .collect()
    }
}

fn parse_term(term: &str, world: &World) -> Result<Obstacle> {
    let (kind, body) = term.split_once(':').unwrap_or((term, ""));
    match kind.trim() {
        "rect" => {
            let p = Pairs::parse("rect", body, &["x0", "y0", "x1", "y1"])?;
            Ok(Obstacle::Rect {
                x0: p.number("x0")?,
                y0: p.number("y0")?,
                x1: p.number("x1")?,
                y1: p.number("y1")?,
            })
        }
        "disc" => {
            let p = Pairs::parse("disc", body, &["cx", "cy", "r"])?;
            Ok(Obstacle::Disc {
                centre: DVec2::new(p.number("cx")?, p.number("cy")?),
                r: p.number("r")?,
            })
        }
        "polygon" => {
            let p = Pairs::parse("polygon", body, &["x", "y"])?;
            let (xs, ys) = (p.list("x")?, p.list("y")?);
            if xs.len() != ys.len() {
                return Err(bad(format!(
                    "polygon: `x` lists {} values but `y` lists {}; give one x and one y per vertex",
                    xs.len(),
                    ys.len()
                )));
            }
            Ok(Obstacle::Polygon(
                xs.into_iter()
                    .zip(ys)
                    .map(|(x, y)| DVec2::new(x, y))
                    .collect(),
            ))
        }
        "image" => {
            let (path, rest) = body.split_once(',').unwrap_or((body, ""));
            let path = path.trim();
            if path.is_empty() {
                return Err(bad(
                    "image: missing path, e.g. `image:floor.png,threshold=0.5`",
                ));
            }
            let p = Pairs::parse("image", rest, &["threshold"])?;
            let threshold = match p.map.contains_key("threshold") {
                true => p.number("threshold")?,
                false => DEFAULT_THRESHOLD,
            };
            let field = ImageField::open(path, 1.0, *world).map_err(|e| match e {
                Error::Image { path, reason } => {
                    bad(format!("image: cannot read {path}: {reason}"))
                }
                other => other,
            })?;
            Ok(Obstacle::Image { field, threshold })
        }
        other => Err(bad(format!(
            "unknown obstacle term `{other}` (expected one of: {})",
            KINDS.join(", ")
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> World {
        World::new(0.0, 0.0, 10.0, 10.0).unwrap()
    }

    #[test]
    fn terms_and_numbers_parse() {
        let o = parse(
            "rect:x0=1e+0,y0=0,x1=2,y1=6 + disc:cx=5,cy=5,r=1 + polygon:x=6;8;8,y=1;1;3",
            &world(),
        )
        .unwrap();
        let shapes: Vec<&Obstacle> = o.shapes().collect();
        assert_eq!(shapes.len(), 3);
        assert!(matches!(shapes[0], Obstacle::Rect { x0, .. } if *x0 == 1.0));
        assert!(o.contains(DVec2::new(1.5, 3.0)));
        assert!(o.contains(DVec2::new(5.5, 5.5)));
        assert!(o.contains(DVec2::new(7.9, 1.5)));
        assert!(!o.contains(DVec2::new(6.5, 2.5)));
    }

    #[test]
    fn errors_name_the_problem() {
        let msg = |s: &str| parse(s, &world()).unwrap_err().to_string();
        assert!(msg("").contains("empty obstacle spec"));
        assert!(msg("box:x=1").contains("unknown obstacle term `box`"));
        assert!(msg("rect:x0=1,y0=0,x1=2").contains("missing key `y1`"));
        assert!(msg("rect:x0=1,y0=0,x1=2,y1=3,z=1").contains("unknown key `z`"));
        assert!(msg("rect:x0=2,y0=0,x1=1,y1=3").contains("x0 < x1"));
        assert!(msg("disc:cx=1,cy=1,r=0").contains("radius r > 0"));
        assert!(msg("disc:cx=1,cy=nan,r=1").contains("`cy` must be finite"));
        assert!(msg("polygon:x=1;2,y=1;2").contains("at least 3 vertices"));
        assert!(msg("polygon:x=1;2;3,y=1;2").contains("lists 3 values but `y` lists 2"));
        assert!(msg("polygon:x=0;2;2;0,y=0;2;0;2").contains("must be simple"));
        assert!(msg("polygon:x=0;1;2,y=0;1;2").contains("must be simple"));
        assert!(msg("image:/nonexistent.png").contains("/nonexistent.png"));
        assert!(msg("rect:x0=1,y0=0,x1=2,y1=x").contains("not a number"));
    }
}
