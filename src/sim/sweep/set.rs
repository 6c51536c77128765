//! `--set KEY=V1,V2,...`: one scenario key and the values a sweep gives it.
//!
//! A key is a dotted path into the scenario's TOML (`controller.bgf.k0`, `agents.gains`,
//! `density.ring.sigma2`) or one of the shorthands [`ALIASES`] (`agents`, `gains`, `b1`,
//! `b2`, `grid`), which behave like the `run` flags of the same name (`agents` drops listed
//! poses of another count, `grid` sets both sides, `gains` drops per-agent gains). `b1` and
//! `b2` set one of the team's two actuator gains each, so `--set b1=... --set b2=...` sweeps
//! the whole b1 x b2 grid (a product of two lists, not a list of pairs).
//!
//! Values are split at top-level commas (commas inside `[...]`, `{...}` or quotes do not
//! split); each is read as a TOML value (`0.7`, `5`, `[0.7, 1.3]`, `true`, `"fl"`), and a
//! word that is not TOML counts as a string (`fl`). For a key whose value is an array
//! (`agents.gains`), a list with no `[` in it is one value: `gains=0.7,1.3` is the single
//! value `[0.7, 1.3]`; `gains=[0.7,1.3],[1,1]` is two.
//!
//! Invariant: [`SetList::apply`] either returns a validated scenario with the key set, or
//! an [`Error::Scenario`] naming the key (unknown key, wrong type, out of range).

use crate::error::{Error, Result};
use crate::scenario::{Overrides, Scenario};

/// The shorthand keys and what they stand for.
pub const ALIASES: [(&str, &str); 5] = [
    (
        "agents",
        "agents.count (listed poses of another count are dropped)",
    ),
    ("gains", "agents.gains (per-agent gains are dropped)"),
    ("b1", "agents.gains[0] (per-agent gains are dropped)"),
    ("b2", "agents.gains[1] (per-agent gains are dropped)"),
    ("grid", "grid.width and grid.height"),
];

/// One swept key and its values, in the order given.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SetList {
    /// The key as given (a dotted path or an alias).
    pub key: String,
    /// Its values.
    pub values: Vec<toml::Value>,
}

fn bad(key: &str, reason: impl Into<String>) -> Error {
    Error::Scenario {
        key: key.to_string(),
        reason: format!("(--set) {}", reason.into()),
    }
}

impl SetList {
    /// Parses `KEY=V1,V2,...` against `base` (which tells whether the key holds an array).
    /// Each value is checked later, by [`SetList::apply`] on every run's scenario.
    pub fn parse(text: &str, base: &Scenario) -> Result<SetList> {
        let (key, list) = text
            .split_once('=')
            .ok_or_else(|| bad(text, "expects KEY=V1,V2,... (e.g. gains=0.7,1.3)"))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(bad(
                key,
                format!("is not a dotted scenario key in `{text}`"),
            ));
        }
        let items = split_top_level(list);
        if items.iter().all(|i| i.trim().is_empty()) {
            return Err(bad(key, "has no values"));
        }
        let array_key = matches!(current(base, key), Some(toml::Value::Array(_)));
        let values = if array_key && !list.contains('[') {
            vec![parse_value(&format!("[{list}]"))]
        } else {
            items.iter().map(|i| parse_value(i.trim())).collect()
        };
        let values: Vec<toml::Value> = values.into_iter().collect();
        Ok(SetList {
            key: key.to_string(),
            values,
        })
    }

    /// `scenario` with this key set to `value`, validated.
    pub fn apply(&self, scenario: &Scenario, value: &toml::Value) -> Result<Scenario> {
        match self.key.as_str() {
            "agents" | "gains" | "b1" | "b2" | "grid" => apply_alias(&self.key, scenario, value),
            path => apply_path(path, scenario, value),
        }
    }
}

/// The scenario's current value at a dotted path (aliases: the path they stand for).
fn current(s: &Scenario, key: &str) -> Option<toml::Value> {
    let path = match key {
        "agents" => "agents.count",
        "gains" => "agents.gains",
        "grid" => "grid.width",
        p => p,
    };
    let mut v = toml::Value::try_from(s).ok()?;
    for part in path.split('.') {
        v = v.as_table()?.get(part)?.clone();
    }
    Some(v)
}

fn apply_alias(key: &str, s: &Scenario, value: &toml::Value) -> Result<Scenario> {
    let int = |v: &toml::Value| {
        v.as_integer()
            .filter(|&n| n >= 0)
            .ok_or_else(|| bad(key, format!("expects a whole number >= 0, got {v}")))
    };
    let mut o = Overrides::default();
    match key {
        "agents" => o.agents = Some(int(value)? as usize),
        "grid" => {
            let n = int(value)?;
            o.grid = Some(u32::try_from(n).map_err(|_| bad(key, format!("{n} is too large")))?)
        }
        "b1" | "b2" => {
            let b = number(value)
                .ok_or_else(|| bad(key, format!("expects a number (a gain), got {value}")))?;
            let mut gains = s.agents.gains;
            gains[usize::from(key == "b2")] = b;
            o.gains = Some(gains);
        }
        _ => {
            let pair: Option<Vec<f64>> = value
                .as_array()
                .and_then(|a| a.iter().map(number).collect());
            match pair.as_deref() {
                Some(&[b1, b2]) => o.gains = Some([b1, b2]),
                _ => {
                    return Err(bad(
                        key,
                        format!("expects b1,b2 (e.g. 0.7,1.3), got {value}"),
                    ))
                }
            }
        }
    }
    let mut out = s.clone();
    out.apply(&o)?;
    Ok(out)
}

/// A TOML float, or an integer read as one.
fn number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

fn apply_path(path: &str, s: &Scenario, value: &toml::Value) -> Result<Scenario> {
    let mut root = toml::Value::try_from(s).expect("a scenario always serialises");
    let parts: Vec<&str> = path.split('.').collect();
    let (last, parents) = parts.split_last().expect("a key has at least one part");
    let mut table = root.as_table_mut().expect("a scenario is a table");
    for (i, part) in parents.iter().enumerate() {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(path, format!("`{}` is not a table", parts[..=i].join("."))))?;
    }
    let value = match (table.get(*last), value) {
        // A float key given a whole number (`duration=3`) takes it as a float.
        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
        _ => value.clone(),
    };
    table.insert(last.to_string(), value.clone());
    let out: Scenario = root
        .try_into()
        .map_err(|e: toml::de::Error| bad(path, format!("= {value}: {}", e.message())))?;
    out.validate()?;
    Ok(out)
}

/// A value as TOML, or the bare text as a string.
fn parse_value(text: &str) -> toml::Value {
    toml::from_str::<toml::Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// Splits at commas outside brackets, braces and quotes.
fn split_top_level(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in s.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out
}

/// A value as it appears in run ids: arrays joined by `_`, anything outside
/// `[A-Za-z0-9.-]` replaced by `_`.
pub fn id_text(v: &toml::Value) -> String {
    let raw = match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(a) => a.iter().map(id_text).collect::<Vec<_>>().join("_"),
        other => other.to_string(),
    };
    raw.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A value as it appears in `results.csv`: strings bare, the rest as TOML.
pub fn cell_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::presets::preset;

    #[test]
    fn values_split_at_top_level_commas_and_arrays_stay_whole() {
        let s = preset("paper").unwrap();
        let g = SetList::parse("gains=0.7,1.3", &s).unwrap();
        assert_eq!(g.values.len(), 1);
        assert_eq!(id_text(&g.values[0]), "0.7_1.3");
        let g = SetList::parse("agents.gains=[0.7,1.3],[1,1]", &s).unwrap();
        assert_eq!(g.values.len(), 2);
        let a = SetList::parse("agents=5,20", &s).unwrap();
        assert_eq!(
            a.values,
            [toml::Value::Integer(5), toml::Value::Integer(20)]
        );
        let d = SetList::parse("density.spec='uniform:value=1,x=2',fl", &s).unwrap();
        assert_eq!(d.values.len(), 2);
        assert_eq!(cell_text(&d.values[1]), "fl");
        let applied = a.apply(&s, &a.values[1]).unwrap();
        assert_eq!(applied.agents.count, 20);
        let dur = SetList::parse("duration=3", &s).unwrap();
        assert_eq!(dur.apply(&s, &dur.values[0]).unwrap().duration, 3.0);
    }

    #[test]
    fn b1_and_b2_each_set_one_gain_and_lists_split() {
        let mut s = preset("paper").unwrap();
        s.agents.gains = [0.9, 1.1];
        let b1 = SetList::parse("b1=0.5,1.5", &s).unwrap();
        let b2 = SetList::parse("b2=0.75,1", &s).unwrap();
        assert_eq!(b1.values.len(), 2);
        assert_eq!(
            b2.values,
            [toml::Value::Float(0.75), toml::Value::Integer(1)]
        );
        let one = b1.apply(&s, &b1.values[1]).unwrap();
        assert_eq!(one.agents.gains, [1.5, 1.1]);
        let both = b2.apply(&one, &b2.values[1]).unwrap();
        assert_eq!(both.agents.gains, [1.5, 1.0]);
        for bad in ["b1=fast", "b2=[1,2]", "b1=-1", "b2=0"] {
            let set = SetList::parse(bad, &s).unwrap();
            let e = set.apply(&s, &set.values[0]).unwrap_err().to_string();
            assert!(e.contains("gain"), "{bad}: {e}");
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key() {
        let s = preset("paper").unwrap();
        for (text, key) in [
            ("agents.colour=1", "agents.colour"),
            ("nosuch=1", "nosuch"),
            ("duration=-1", "duration"),
            ("dt.x=1", "dt.x"),
            ("agents.count=many", "agents.count"),
            ("gains=1,2,3", "gains"),
        ] {
            let set = SetList::parse(text, &s).unwrap();
            let e = set.apply(&s, &set.values[0]).unwrap_err().to_string();
            let k = key.split('.').next_back().unwrap();
            assert!(e.contains(k), "{text}: {e}");
        }
        assert!(SetList::parse("noequals", &s).is_err());
        assert!(SetList::parse("a..b=1", &s).is_err());
        assert!(SetList::parse("duration=", &s).is_err());
    }
}
