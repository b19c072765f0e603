//! `gauges.csv`: the samples of a run's gauges ([`crate::gauge`]), one row per sampled step
//! (`step,time`, then `<gauge>.<field>` columns), rewritten whole and atomically, so that a
//! failure leaves the last complete file.

use crate::error::{Error, Result};
use std::path::Path;

/// Writes `path` with the `header` line and the `rows`, atomically.
pub fn write_gauges_csv(path: &Path, header: &str, rows: &[String]) -> Result<()> {
    super::write_atomic(path, |w| {
        writeln!(w, "{header}")?;
        for r in rows {
            writeln!(w, "{r}")?;
        }
        Ok(())
    })
    .map_err(|e| Error::Output(e.to_string()))
}

/// `gauges.csv` read back: its column names (after `step,time`), the steps, the times and
/// the values, one row per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct GaugesCsv {
    /// The `<gauge>.<field>` column names.
    pub columns: Vec<String>,
    /// The step of each row.
    pub steps: Vec<u64>,
    /// The time of each row (s).
    pub times: Vec<f64>,
    /// The values of each row, one per column.
    pub values: Vec<Vec<f64>>,
}

impl GaugesCsv {
    /// The values of column `name` (`<gauge>.<field>`), `None` when it is not in the file.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.columns.iter().position(|c| c == name)?;
        Some(self.values.iter().map(|r| r[k]).collect())
    }
}

/// Reads a `gauges.csv` written by [`write_gauges_csv`].
pub fn read_gauges_csv(path: &Path) -> Result<GaugesCsv> {
    let bad = |m: String| Error::Output(format!("cannot read {}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| bad("the file is empty".into()))?;
    let mut cols = header.split(',');
    if cols.next() != Some("step") || cols.next() != Some("time") {
        return Err(bad("the header does not start with step,time".into()));
    }
    let columns: Vec<String> = cols.map(String::from).collect();
    let mut out = GaugesCsv {
        columns,
        steps: Vec::new(),
        times: Vec::new(),
        values: Vec::new(),
    };
    for (n, line) in lines.enumerate() {
        let row = n + 2;
        let mut f = line.split(',');
        let step = f.next().and_then(|s| s.parse().ok());
        let time = f.next().and_then(|s| s.parse().ok());
        let vals: std::result::Result<Vec<f64>, _> = f.map(|s| s.parse::<f64>()).collect();
        match (step, time, vals) {
            (Some(s), Some(t), Ok(v)) if v.len() == out.columns.len() => {
                out.steps.push(s);
                out.times.push(t);
                out.values.push(v);
            }
            _ => {
                return Err(bad(format!(
                    "line {row} is not a row of {} values",
                    out.columns.len() + 2
                )))
            }
        }
    }
    Ok(out)
}
