//! Reading `metrics.csv`, the per-step record `swarmcover run` writes.
//!
//! Layout: one header row, then one row per recorded step, comma-separated numbers. Columns:
//! `t` (s), `J`, `mass_total`, `consensus_error`, and for every agent `k` the columns
//! `e_k`, `psi_k`, `u_k`, `w_k`, `ahat1_k`, `ahat2_k`, `aerr_k`, `x_k`, `y_k`, `phi_k`.
//! Only `t` is required; the parser keeps whatever columns are there, so plots can be drawn
//! from partial files. Empty fields, `nan` and `null` read as NaN. Agent ids are the `k`
//! suffixes found on `e_` columns (or any per-agent column), in numeric order.

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::Path;

/// The per-agent quantities in a metrics file, in column order.
pub const AGENT_QUANTITIES: [&str; 10] = [
    "e", "psi", "u", "w", "ahat1", "ahat2", "aerr", "x", "y", "phi",
];

/// A parsed metrics file, stored by column.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    names: Vec<String>,
    columns: Vec<Vec<f64>>,
    index: HashMap<String, usize>,
}

impl Metrics {
    /// Parses CSV text; `source` names it in errors (`source:line: ...`).
    pub fn parse(text: &str, source: &str) -> Result<Metrics> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let Some((_, header)) = lines.next() else {
            return Err(Error::Input(format!("{source}: empty metrics file")));
        };
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let mut index = HashMap::new();
        for (i, n) in names.iter().enumerate() {
            if index.insert(n.clone(), i).is_some() {
                return Err(Error::Input(format!(
                    "{source}:1: column `{n}` appears twice"
                )));
            }
        }
        if !index.contains_key("t") {
            return Err(Error::Input(format!(
                "{source}:1: no `t` column in the header `{}`",
                header.trim()
            )));
        }
        let mut columns = vec![Vec::new(); names.len()];
        for (n, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(Error::Input(format!(
                    "{source}:{}: {} fields, but the header has {}",
                    n + 1,
                    fields.len(),
                    names.len()
                )));
            }
            for (col, f) in columns.iter_mut().zip(&fields) {
                let v = match *f {
                    "" | "null" | "NULL" => f64::NAN,
                    _ => f.parse::<f64>().map_err(|_| {
                        Error::Input(format!("{source}:{}: `{f}` is not a number", n + 1))
                    })?,
                };
                col.push(v);
            }
        }
        Ok(Metrics {
            names,
            columns,
            index,
        })
    }

    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Metrics> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Metrics::parse(&text, &path.display().to_string())
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Column names in file order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// A column by name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.index.get(name).map(|&i| self.columns[i].as_slice())
    }

    /// The time column `t` (s).
    pub fn time(&self) -> &[f64] {
        self.column("t").expect("checked by parse")
    }

    /// Agent ids (the `k` of `e_k`, ...), numerically sorted where they are numbers.
    pub fn agents(&self) -> Vec<String> {
        let mut ids: Vec<String> = Vec::new();
        for n in &self.names {
            if let Some((q, id)) = n.rsplit_once('_') {
                if AGENT_QUANTITIES.contains(&q) && !id.is_empty() && !ids.iter().any(|i| i == id) {
                    ids.push(id.to_string());
                }
            }
        }
        ids.sort_by(|a, b| match (a.parse::<u64>(), b.parse::<u64>()) {
            (Ok(x), Ok(y)) => x.cmp(&y),
            _ => a.cmp(b),
        });
        ids
    }

    /// Per-agent column `quantity_id`, e.g. `agent("e", "0")`.
    pub fn agent(&self, quantity: &str, id: &str) -> Option<&[f64]> {
        self.column(&format!("{quantity}_{id}"))
    }

    /// `max_k quantity_k` per row over the agents that have the column (NaN where none is
    /// finite); e.g. the largest distance error.
    pub fn max_over_agents(&self, quantity: &str) -> Vec<f64> {
        let cols: Vec<&[f64]> = self
            .agents()
            .iter()
            .filter_map(|id| self.agent(quantity, id))
            .collect();
        (0..self.rows())
            .map(|r| {
                cols.iter()
                    .map(|c| c[r])
                    .filter(|v| v.is_finite())
                    .fold(f64::NAN, f64::max)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CSV: &str = "t,J,mass_total,consensus_error,e_0,psi_0,e_1,psi_1,e_10,psi_10\n\
                       0,5,1,0.1,1,0.5,2,-0.5,3,0\n\
                       0.1,4,1,,0.5,nan,1.5,-0.4,NaN,0\n";

    #[test]
    fn parses_columns_agents_and_missing_values() {
        let m = Metrics::parse(CSV, "m.csv").unwrap();
        assert_eq!(m.rows(), 2);
        assert_eq!(m.time(), &[0.0, 0.1]);
        assert_eq!(m.agents(), vec!["0", "1", "10"]);
        assert_eq!(m.agent("e", "1"), Some(&[2.0, 1.5][..]));
        assert!(m.column("consensus_error").unwrap()[1].is_nan());
        assert!(m.agent("psi", "0").unwrap()[1].is_nan());
        assert_eq!(m.max_over_agents("e"), vec![3.0, 1.5]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = Metrics::parse("t,J\n0,1\n1\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:3"), "{e}");
        let e = Metrics::parse("t,J\n0,x\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:2") && e.contains("`x`"), "{e}");
        let e = Metrics::parse("J\n1\n", "m.csv").unwrap_err().to_string();
        assert!(e.contains("no `t` column"), "{e}");
    }
}
