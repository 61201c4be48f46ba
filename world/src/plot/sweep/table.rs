//! A sweep folder read back: the axes and the success rates of every
//! combination (`rates.csv`), the axes' order and the scenario's name
//! (`sweep.json`, `scenario.toml`).

use super::SweepPlotError;
use std::path::{Path, PathBuf};

/// One swept axis: its key and its values (labels as in `rates.csv`), in
/// the order of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisColumn {
    pub name: String,
    pub values: Vec<String>,
}

impl AxisColumn {
    /// The values as numbers, when every one is a finite number.
    pub fn numbers(&self) -> Option<Vec<f64>> {
        self.values.iter().map(|v| number(v)).collect()
    }

    /// A numeric axis with more than one value.
    pub fn varies_numerically(&self) -> bool {
        self.values.len() > 1 && self.numbers().is_some()
    }
}

/// A label read as a finite number (`0.01`, `1e3`, `300`).
pub fn number(label: &str) -> Option<f64> {
    label.trim().parse::<f64>().ok().filter(|v| v.is_finite())
}

/// One row of `rates.csv`: a combination's axis values and rates.
#[derive(Debug, Clone, PartialEq)]
pub struct RateRow {
    /// The value of every axis, in the order of [`RateTable::axes`].
    pub labels: Vec<String>,
    /// The runs of the combination.
    pub runs: usize,
    /// Every rate column by name; `None` when the cell is empty (a column
    /// the scenario has no data for, e.g. `leader_consensus` without leader).
    pub rates: Vec<(String, Option<f64>)>,
}

impl RateRow {
    /// The rate of column `col` (`None`: empty cell or no such column).
    pub fn rate(&self, col: &str) -> Option<f64> {
        self.rates
            .iter()
            .find(|(c, _)| c == col)
            .and_then(|(_, v)| *v)
    }
}

/// A sweep folder's rates.
#[derive(Debug, Clone)]
pub struct RateTable {
    /// The folder.
    pub dir: PathBuf,
    /// The scenario's name (`scenario.toml`'s `name`, else the stem of the
    /// scenario file in `sweep.json`, else the folder's name).
    pub scenario: String,
    pub axes: Vec<AxisColumn>,
    pub rows: Vec<RateRow>,
}

impl RateTable {
    /// The axis named `key`.
    pub fn axis(&self, key: &str) -> Option<(usize, &AxisColumn)> {
        self.axes.iter().enumerate().find(|(_, a)| a.name == key)
    }

    /// The axes' names, for error messages.
    pub fn axis_names(&self) -> String {
        names(self.axes.iter().map(|a| a.name.as_str()))
    }
}

/// `a, b, c` (or `none`).
pub(super) fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = it.collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

/// A sweep folder has a `rates.csv` or a `sweep.json`.
pub fn is_sweep_folder(dir: &Path) -> bool {
    dir.join("rates.csv").is_file() || dir.join("sweep.json").is_file()
}

/// Reads the rates of the sweep folder `dir`.
pub fn read(dir: &Path) -> Result<RateTable, SweepPlotError> {
    if !dir.is_dir() {
        return Err(SweepPlotError::NotAFolder(dir.to_owned()));
    }
    let path = dir.join("rates.csv");
    if !path.is_file() {
        return Err(SweepPlotError::Missing(path));
    }
    let damaged = |message: String| SweepPlotError::Damaged {
        path: path.clone(),
        message,
    };
    let mut r = csv::Reader::from_path(&path).map_err(|e| damaged(e.to_string()))?;
    let head: Vec<String> = r
        .headers()
        .map_err(|e| damaged(e.to_string()))?
        .iter()
        .map(String::from)
        .collect();
    let runs_col = head.iter().position(|h| h == "runs");
    let (Some("combination"), Some(runs_col)) = (head.first().map(String::as_str), runs_col) else {
        return Err(damaged(
            "the header does not start with `combination` and name `runs` \
             (is this a folder written by `world sweep`?)"
                .into(),
        ));
    };
    let axis_names = &head[1..runs_col];
    let mut rows = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| damaged(e.to_string()))?;
        rows.push(row(&head, runs_col, &rec).map_err(|m| damaged(format!("row {}: {m}", i + 1)))?);
    }
    if rows.is_empty() {
        return Err(SweepPlotError::Empty(path));
    }
    let def = read_definition(dir)?;
    let axes = axes(axis_names, &rows, def.as_ref());
    Ok(RateTable {
        dir: dir.to_owned(),
        scenario: scenario_name(dir, def.as_ref()),
        axes,
        rows,
    })
}

/// One record of `rates.csv`.
fn row(head: &[String], runs_col: usize, rec: &csv::StringRecord) -> Result<RateRow, String> {
    if rec.len() != head.len() {
        return Err(format!(
            "{} fields, the header has {}",
            rec.len(),
            head.len()
        ));
    }
    let runs = rec[runs_col]
        .trim()
        .parse::<usize>()
        .map_err(|_| format!("runs `{}` is not a count", &rec[runs_col]))?;
    let mut rates = Vec::new();
    for (col, cell) in head.iter().zip(rec.iter()).skip(runs_col + 1) {
        let v = if cell.trim().is_empty() {
            None
        } else {
            Some(
                cell.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("{col} `{cell}` is not a number"))?,
            )
        };
        rates.push((col.clone(), v));
    }
    Ok(RateRow {
        labels: rec
            .iter()
            .skip(1)
            .take(runs_col - 1)
            .map(String::from)
            .collect(),
        runs,
        rates,
    })
}

/// `sweep.json`, when the folder has one.
fn read_definition(dir: &Path) -> Result<Option<serde_json::Value>, SweepPlotError> {
    let path = dir.join("sweep.json");
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|source| SweepPlotError::Io {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| SweepPlotError::Damaged {
            path,
            message: e.to_string(),
        })
}

/// The axes: their values in the order of `sweep.json` when it lists them,
/// else in the order they first appear in `rates.csv`.
fn axes(names: &[String], rows: &[RateRow], def: Option<&serde_json::Value>) -> Vec<AxisColumn> {
    names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let mut values: Vec<String> = def
                .and_then(|d| d["axes"].as_array())
                .and_then(|a| a.iter().find(|x| x["name"].as_str() == Some(name)))
                .and_then(|x| x["values"].as_array())
                .map(|v| {
                    v.iter()
                        .filter_map(|s| s.as_str().map(String::from))
                        .collect()
                })
                .unwrap_or_default();
            for r in rows {
                if !values.contains(&r.labels[i]) {
                    values.push(r.labels[i].clone());
                }
            }
            values.retain(|v| rows.iter().any(|r| &r.labels[i] == v));
            AxisColumn {
                name: name.clone(),
                values,
            }
        })
        .collect()
}

/// The scenario's name: `scenario.toml`'s `name`, else the stem of
/// `sweep.json`'s scenario file, else the folder's name.
fn scenario_name(dir: &Path, def: Option<&serde_json::Value>) -> String {
    let from_toml = std::fs::read_to_string(dir.join("scenario.toml"))
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("name").and_then(|n| n.as_str()).map(String::from));
    let from_def = || {
        def.and_then(|d| d["scenario"].as_str())
            .and_then(|s| Path::new(s).file_stem())
            .map(|s| s.to_string_lossy().into_owned())
    };
    let folder = || {
        dir.canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "sweep".into())
    };
    from_toml.or_else(from_def).unwrap_or_else(folder)
}
