//! The density SPEC grammar used by the CLI and scenario files.
//!
//! ```text
//! SPEC  := TERM ( '+' TERM )*
//! TERM  := 'uniform' [':value=V']
//!        | 'ring:'  KEY=V (',' KEY=V)*      keys cx cy (r | r0 r1 t0 T) sigma2 peak floor
//!        | 'gauss:' KEY=V (',' KEY=V)*      keys cx cy (sigma2 | sxx sxy syy) w
//!        | 'image:' PATH [',scale=V']
//! ```
//! Any term also takes `from=` and `until=` (s). A `+` splits terms only where a term name
//! follows it, so exponents such as `1e+3` parse as numbers.

use super::{Gaussian, ImageField, Radius, Ring, Shape, Term, Window};
use crate::error::{Error, Result};
use crate::world::World;
use glam::DVec2;
use std::collections::BTreeMap;

const KINDS: [&str; 4] = ["uniform", "ring", "gauss", "image"];

fn bad(msg: impl Into<String>) -> Error {
    Error::InvalidDensity(msg.into())
}

/// Splits on the `+` signs that start a new term, one named in `kinds` (the obstacle SPEC
/// shares this rule).
pub(crate) fn split_terms<'a>(spec: &'a str, kinds: &[&str]) -> Vec<&'a str> {
    let mut parts = Vec::new();
    let mut start = 0;
    for (pos, _) in spec.match_indices('+') {
        let rest = spec[pos + 1..].trim_start();
        if kinds.iter().any(|k| {
            rest.strip_prefix(k).is_some_and(|after| {
                after.is_empty()
                    || after.starts_with(':')
                    || after.starts_with(' ')
                    || after.starts_with('+')
            })
        }) {
            parts.push(&spec[start..pos]);
            start = pos + 1;
        }
    }
    parts.push(&spec[start..]);
    parts
}

/// Parses a whole SPEC into terms.
pub(super) fn parse_terms(spec: &str, world: &World) -> Result<Vec<Term>> {
    if spec.trim().is_empty() {
        return Err(bad(
            "empty density spec; try `uniform` or `ring:cx=5,cy=5,r=3.5,sigma2=0.05`",
        ));
    }
    split_terms(spec, &KINDS)
        .into_iter()
        .map(|t| parse_term(t.trim(), world))
        .collect()
}

/// A term's `key=value` pairs in order, values as trimmed text: each pair has an `=`, each
/// key is in `allowed`, none is given twice; errors name `kind` and go through `bad` (the
/// density and the obstacle SPECs share this rule and their messages).
pub(crate) fn key_values<'a>(
    kind: &str,
    body: &'a str,
    allowed: &[&str],
    bad: fn(String) -> Error,
) -> Result<Vec<(&'a str, &'a str)>> {
    let mut out: Vec<(&str, &str)> = Vec::new();
    for pair in body.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (k, v) = pair
            .split_once('=')
            .ok_or_else(|| bad(format!("{kind}: expected key=value, got `{pair}`")))?;
        let (k, v) = (k.trim(), v.trim());
        if !allowed.contains(&k) {
            return Err(bad(format!(
                "{kind}: unknown key `{k}` (allowed: {})",
                allowed.join(", ")
            )));
        }
        if out.iter().any(|&(seen, _)| seen == k) {
            return Err(bad(format!("{kind}: key `{k}` given twice")));
        }
        out.push((k, v));
    }
    Ok(out)
}

struct Keys<'a> {
    term: &'a str,
    map: BTreeMap<&'a str, f64>,
}

impl<'a> Keys<'a> {
    fn parse(term: &'a str, body: &'a str, allowed: &[&str]) -> Result<Keys<'a>> {
        let allowed = [allowed, &["from", "until"]].concat();
        let mut map = BTreeMap::new();
        for (k, v) in key_values(term, body, &allowed, Error::InvalidDensity)? {
            let value: f64 = v
                .parse()
                .map_err(|_| bad(format!("{term}: `{k}` is not a number: `{v}`")))?;
            if !(value.is_finite() || k == "until" && value == f64::INFINITY) {
                return Err(bad(format!("{term}: `{k}` must be finite, got `{v}`")));
            }
            map.insert(k, value);
        }
        Ok(Keys { term, map })
    }

    fn get(&self, key: &str, default: Option<f64>) -> Result<f64> {
        self.map
            .get(key)
            .copied()
            .or(default)
            .ok_or_else(|| bad(format!("{}: missing key `{key}`", self.term)))
    }

    fn has(&self, key: &str) -> bool {
        self.map.contains_key(key)
    }

    fn window(&self) -> Option<Window> {
        (self.has("from") || self.has("until")).then(|| Window {
            from: self.map.get("from").copied().unwrap_or(f64::NEG_INFINITY),
            until: self.map.get("until").copied().unwrap_or(f64::INFINITY),
        })
    }
}

fn parse_term(term: &str, world: &World) -> Result<Term> {
    let (kind, body) = term.split_once(':').unwrap_or((term, ""));
    let kind = kind.trim();
    match kind {
        "uniform" => {
            let keys = Keys::parse(kind, body, &["value"])?;
            Ok(Term {
                shape: Shape::Uniform(keys.get("value", Some(1.0))?),
                window: keys.window(),
            })
        }
        "ring" => {
            let keys = Keys::parse(
                kind,
                body,
                &[
                    "cx", "cy", "r", "r0", "r1", "t0", "T", "sigma2", "peak", "floor",
                ],
            )?;
            let radius = if keys.has("r") {
                if ["r0", "r1", "t0", "T"].iter().any(|k| keys.has(k)) {
                    return Err(bad("ring: give either `r` or `r0,r1,t0,T`, not both"));
                }
                Radius::Fixed(keys.get("r", None)?)
            } else {
                Radius::Growing {
                    r0: keys.get("r0", None)?,
                    r1: keys.get("r1", None)?,
                    t0: keys.get("t0", Some(0.0))?,
                    duration: keys.get("T", None)?,
                }
            };
            Ok(Term {
                shape: Shape::Ring(Ring {
                    centre: DVec2::new(keys.get("cx", None)?, keys.get("cy", None)?),
                    radius,
                    sigma2: keys.get("sigma2", None)?,
                    peak: keys.get("peak", Some(1.0))?,
                    floor: keys.get("floor", Some(0.0))?,
                }),
                window: keys.window(),
            })
        }
        "gauss" => {
            let keys = Keys::parse(
                kind,
                body,
                &["cx", "cy", "sigma2", "sxx", "sxy", "syy", "w"],
            )?;
            let mean = DVec2::new(keys.get("cx", None)?, keys.get("cy", None)?);
            let weight = keys.get("w", Some(1.0))?;
            let cov = if keys.has("sigma2") {
                if ["sxx", "sxy", "syy"].iter().any(|k| keys.has(k)) {
                    return Err(bad(
                        "gauss: give either `sigma2` or `sxx,sxy,syy`, not both",
                    ));
                }
                let s = keys.get("sigma2", None)?;
                [s, 0.0, s]
            } else {
                [
                    keys.get("sxx", None)?,
                    keys.get("sxy", Some(0.0))?,
                    keys.get("syy", None)?,
                ]
            };
            Ok(Term {
                shape: Shape::Gaussian(Gaussian { mean, cov, weight }),
                window: keys.window(),
            })
        }
        "image" => {
            let mut parts = body.splitn(2, ',');
            let path = parts.next().unwrap_or("").trim();
            if path.is_empty() {
                return Err(bad("image: missing path, e.g. `image:map.png,scale=2`"));
            }
            let keys = Keys::parse(kind, parts.next().unwrap_or(""), &["scale"])?;
            Ok(Term {
                shape: Shape::Image(ImageField::open(
                    path,
                    keys.get("scale", Some(1.0))?,
                    *world,
                )?),
                window: keys.window(),
            })
        }
        other => Err(bad(format!(
            "unknown density term `{other}` (expected one of: {})",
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
    fn exponent_plus_is_not_a_term_separator() {
        let terms = parse_terms(
            "gauss:cx=1,cy=2,sigma2=1e+0,w=2e+1 + uniform:value=1e-3",
            &world(),
        )
        .unwrap();
        assert_eq!(terms.len(), 2);
        match &terms[0].shape {
            Shape::Gaussian(g) => {
                assert_eq!(g.weight, 20.0);
                assert_eq!(g.cov, [1.0, 0.0, 1.0]);
            }
            s => panic!("expected a Gaussian, got {s:?}"),
        }
    }

    #[test]
    fn ring_growth_and_window_keys() {
        let terms = parse_terms(
            "ring:cx=5,cy=5,r0=0.2,r1=3.5,t0=30,T=10,sigma2=0.05,from=30,until=60",
            &world(),
        )
        .unwrap();
        let Shape::Ring(r) = &terms[0].shape else {
            panic!()
        };
        assert_eq!(r.radius.at(35.0), 0.2 + 3.3 * 0.5);
        assert_eq!(
            terms[0].window,
            Some(Window {
                from: 30.0,
                until: 60.0
            })
        );
    }

    #[test]
    fn errors_name_the_problem() {
        let msg = |s: &str| parse_terms(s, &world()).unwrap_err().to_string();
        assert!(msg("ring:cx=5,cy=5,r=1").contains("missing key `sigma2`"));
        assert!(msg("ring:cx=5,cy=5,r=1,sigma2=0.1,colour=3").contains("unknown key `colour`"));
        assert!(msg("blob:x=1").contains("unknown density term `blob`"));
        assert!(msg("gauss:cx=1,cy=nan,sigma2=1").contains("`cy` must be finite"));
        assert!(msg("gauss:cx=1,cy=x,sigma2=1").contains("not a number"));
        assert!(msg("image:/nonexistent.png").contains("/nonexistent.png"));
        assert!(msg("").contains("empty density spec"));
    }
}
