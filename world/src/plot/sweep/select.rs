//! What a sweep figure shows, taken out of the rates: which axis is x,
//! which lines there are and their points (x, rate), one figure per
//! combination of the other axes that vary. No drawing here: these are
//! the numbers the figures plot, and what the tests check against
//! `rates.csv`.

use super::table::{names, number, RateRow, RateTable};
use super::SweepPlotError;

/// A success criterion: its column in `rates.csv` and how a figure names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Criterion {
    pub column: &'static str,
    pub label: &'static str,
}

/// The criteria a figure can draw (the rate columns of `rates.csv`);
/// `all` is another name of `success`.
pub const CRITERIA: &[Criterion] = &[
    Criterion {
        column: "completed",
        label: "completed",
    },
    Criterion {
        column: "connectivity_kept",
        label: "connectivity kept (min C = 1)",
    },
    Criterion {
        column: "g0_kept",
        label: "G(0) kept",
    },
    Criterion {
        column: "no_collision",
        label: "no collision",
    },
    Criterion {
        column: "consensus",
        label: "consensus",
    },
    Criterion {
        column: "leader_consensus",
        label: "consensus with the leader",
    },
    Criterion {
        column: "success",
        label: "all criteria",
    },
    Criterion {
        column: "diverged",
        label: "diverged",
    },
];

/// The criterion named `name` (a column of [`CRITERIA`], or `all`).
pub fn criterion(name: &str) -> Result<Criterion, SweepPlotError> {
    let name = name.trim();
    let col = if name == "all" { "success" } else { name };
    CRITERIA
        .iter()
        .find(|c| c.column == col)
        .copied()
        .ok_or_else(|| {
            SweepPlotError::UnknownCriterion(
                name.to_string(),
                format!("all, {}", names(CRITERIA.iter().map(|c| c.column))),
            )
        })
}

/// How the x axis is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum XScale {
    /// Logarithmic when every x is positive and the largest is at least
    /// 10 times the smallest, else linear.
    #[default]
    Auto,
    Linear,
    Log,
}

/// What to plot from a sweep folder (`world plot`'s sweep options).
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// The axis along x (`None`: the first numeric axis with more than
    /// one value).
    pub x: Option<String>,
    /// An axis drawn as one line per value (then one figure per criterion).
    pub series: Option<String>,
    /// The criteria (`rates.csv` columns or `all`); empty: every criterion
    /// the folder has values for but `diverged` (one folder), `all`
    /// (comparisons).
    pub criteria: Vec<String>,
    /// Axes fixed to one value (`--where key=value`): only those rows.
    pub filters: Vec<(String, String)>,
    pub x_scale: XScale,
}

/// One line of a figure: its legend text and its points (x, rate), by x.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// One figure of rates: what it shows and the lines it draws.
#[derive(Debug, Clone, PartialEq)]
pub struct RateFigure {
    /// The file name without extension, saying what the figure shows.
    pub stem: String,
    pub title: String,
    /// The values held fixed and the runs per point.
    pub caption: String,
    /// The swept key along x (the axis label).
    pub x_key: String,
    pub log_x: bool,
    pub lines: Vec<Line>,
}

/// The figures of one sweep folder.
pub fn figures(t: &RateTable, sel: &Selection) -> Result<Vec<RateFigure>, SweepPlotError> {
    let rows = filtered(t, &sel.filters)?;
    let (xi, x_key) = x_axis(t, sel.x.as_deref(), &sel.filters)?;
    let si = match &sel.series {
        None => None,
        Some(k) => Some(series_axis(t, k, &x_key, &sel.filters)?),
    };
    if rows.is_empty() {
        return Err(SweepPlotError::Option(
            "--where: no combination has all of these values".into(),
        ));
    }
    let criteria = chosen_criteria(t, &rows, &sel.criteria)?;
    // the other axes that still vary: one figure per combination of them
    let group_axes: Vec<usize> = (0..t.axes.len())
        .filter(|&i| i != xi && Some(i) != si && distinct(&rows, i).len() > 1)
        .collect();
    let mut out = Vec::new();
    for group in distinct_by(&rows, &group_axes) {
        let g_rows: Vec<&RateRow> = rows
            .iter()
            .copied()
            .filter(|r| {
                group_axes
                    .iter()
                    .zip(&group)
                    .all(|(&i, v)| &r.labels[i] == v)
            })
            .collect();
        let fixed = fixed_text(t, &g_rows, &[Some(xi), si]);
        let suffix: String = group_axes
            .iter()
            .zip(&group)
            .map(|(&i, v)| format!("_{}={v}", t.axes[i].name))
            .collect();
        match si {
            None => {
                let lines = criteria
                    .iter()
                    .map(|c| line(c.label, &g_rows, xi, c.column))
                    .collect();
                out.push(figure(
                    format!("rates-vs-{x_key}{suffix}"),
                    format!("Success rates against {x_key} — {}", t.scenario),
                    &fixed,
                    &x_key,
                    lines,
                    sel.x_scale,
                ));
            }
            Some(si) => {
                let s_key = &t.axes[si].name;
                for c in &criteria {
                    let lines = distinct(&g_rows, si)
                        .into_iter()
                        .map(|v| {
                            let rs: Vec<&RateRow> = g_rows
                                .iter()
                                .copied()
                                .filter(|r| r.labels[si] == v)
                                .collect();
                            line(&format!("{s_key} = {v}"), &rs, xi, c.column)
                        })
                        .collect();
                    out.push(figure(
                        format!("{}-vs-{x_key}-by-{s_key}{suffix}", c.column),
                        format!("{} against {x_key} — {}", capitalised(c.label), t.scenario),
                        &fixed,
                        &x_key,
                        lines,
                        sel.x_scale,
                    ));
                }
            }
        }
    }
    Ok(out)
}

/// The figures comparing several sweep folders along one axis: one figure
/// per criterion, one line per folder. In each folder every other axis
/// must have one value (after `--where`).
pub fn compare(tables: &[RateTable], sel: &Selection) -> Result<Vec<RateFigure>, SweepPlotError> {
    let first = tables.first().ok_or(SweepPlotError::Option(
        "--compare: give at least one sweep folder".into(),
    ))?;
    let x_key = match &sel.x {
        Some(k) => k.clone(),
        None => x_axis(first, None, &sel.filters)?.1,
    };
    for (key, _) in &sel.filters {
        if !tables.iter().any(|t| t.axis(key).is_some()) {
            return Err(unknown_axis("--where", key, first));
        }
    }
    let mut picked = Vec::new();
    for t in tables {
        let filters: Vec<(String, String)> = sel
            .filters
            .iter()
            .filter(|(k, _)| t.axis(k).is_some())
            .cloned()
            .collect();
        let rows = filtered(t, &filters)?;
        let (xi, _) = x_axis(t, Some(&x_key), &filters)?;
        if let Some(i) = (0..t.axes.len()).find(|&i| i != xi && distinct(&rows, i).len() > 1) {
            return Err(SweepPlotError::Varies {
                dir: t.dir.clone(),
                key: t.axes[i].name.clone(),
                values: distinct(&rows, i).join(", "),
            });
        }
        picked.push((t, rows, xi));
    }
    let asked = if sel.criteria.is_empty() {
        vec!["all".to_string()]
    } else {
        sel.criteria.clone()
    };
    let labels = folder_labels(tables);
    let scenarios = names(labels.iter().map(String::as_str));
    let mut out = Vec::new();
    for c in asked
        .iter()
        .map(|c| criterion(c))
        .collect::<Result<Vec<_>, _>>()?
    {
        let mut lines = Vec::new();
        for ((t, rows, xi), label) in picked.iter().zip(&labels) {
            let l = line(label, rows, *xi, c.column);
            if l.points.is_empty() {
                return Err(no_values(c, t));
            }
            lines.push(l);
        }
        let caption = format!(
            "one line per sweep folder; {}",
            runs_text(picked.iter().flat_map(|p| p.1.iter().copied()))
        );
        out.push(figure(
            format!("compare-{}-vs-{x_key}", c.column),
            format!("{} against {x_key} — {scenarios}", capitalised(c.label)),
            &caption,
            &x_key,
            lines,
            sel.x_scale,
        ));
    }
    Ok(out)
}

/// The legend text of each folder: its scenario's name, with the folder's
/// name when two folders share a scenario.
fn folder_labels(tables: &[RateTable]) -> Vec<String> {
    tables
        .iter()
        .map(|t| {
            let shared = tables.iter().filter(|u| u.scenario == t.scenario).count() > 1;
            let folder = t
                .dir
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| t.dir.display().to_string());
            if shared {
                format!("{} ({folder})", t.scenario)
            } else {
                t.scenario.clone()
            }
        })
        .collect()
}

fn figure(
    stem: String,
    title: String,
    caption: &str,
    x_key: &str,
    lines: Vec<Line>,
    scale: XScale,
) -> RateFigure {
    let xs = || lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
    let (lo, hi) = xs().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let log_x = match scale {
        XScale::Linear => false,
        XScale::Log => lo > 0.0,
        XScale::Auto => lo > 0.0 && hi >= 10.0 * lo,
    };
    RateFigure {
        stem: file_stem(&stem),
        title,
        caption: caption.to_string(),
        x_key: x_key.to_string(),
        log_x,
        lines,
    }
}

/// The points (x, rate of `col`) of `rows`, by x; rows without a value
/// are left out.
fn line(label: &str, rows: &[&RateRow], xi: usize, col: &str) -> Line {
    let mut points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((number(&r.labels[xi])?, r.rate(col)?)))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    Line {
        label: label.to_string(),
        points,
    }
}

/// The rows left by `--where`; each key must be an axis and each value one
/// of its values.
fn filtered<'a>(
    t: &'a RateTable,
    filters: &[(String, String)],
) -> Result<Vec<&'a RateRow>, SweepPlotError> {
    let mut keep: Vec<&RateRow> = t.rows.iter().collect();
    for (key, value) in filters {
        let (i, a) = t.axis(key).ok_or_else(|| unknown_axis("--where", key, t))?;
        let matches = |l: &str| l == value || number(l).is_some() && number(l) == number(value);
        if !a.values.iter().any(|v| matches(v)) {
            return Err(SweepPlotError::UnknownValue {
                key: key.clone(),
                value: value.clone(),
                values: a.values.join(", "),
            });
        }
        keep.retain(|r| matches(&r.labels[i]));
    }
    Ok(keep)
}

/// The x axis: `key`, or else the first numeric axis with more than one
/// value; never one fixed by `--where`.
fn x_axis(
    t: &RateTable,
    key: Option<&str>,
    filters: &[(String, String)],
) -> Result<(usize, String), SweepPlotError> {
    let fixed = |name: &str| filters.iter().any(|(k, _)| k == name);
    let Some(key) = key else {
        return t
            .axes
            .iter()
            .position(|a| a.varies_numerically() && !fixed(&a.name))
            .map(|i| (i, t.axes[i].name.clone()))
            .ok_or_else(|| SweepPlotError::NoNumericAxis {
                dir: t.dir.clone(),
                axes: describe_axes(t),
            });
    };
    let (i, a) = t.axis(key).ok_or_else(|| unknown_axis("--x", key, t))?;
    if a.numbers().is_none() {
        return Err(SweepPlotError::NotNumeric {
            key: key.to_string(),
            values: a.values.join(", "),
        });
    }
    if fixed(key) {
        return Err(SweepPlotError::Option(format!(
            "--x {key} is also fixed by --where: drop one of the two"
        )));
    }
    Ok((i, key.to_string()))
}

/// `--series`: an axis other than x, not fixed by `--where`.
fn series_axis(
    t: &RateTable,
    key: &str,
    x_key: &str,
    filters: &[(String, String)],
) -> Result<usize, SweepPlotError> {
    let (i, _) = t
        .axis(key)
        .ok_or_else(|| unknown_axis("--series", key, t))?;
    if key == x_key {
        return Err(SweepPlotError::Option(format!(
            "--series {key} is the x axis: choose another axis for the lines"
        )));
    }
    if filters.iter().any(|(k, _)| k == key) {
        return Err(SweepPlotError::Option(format!(
            "--series {key} is also fixed by --where: drop one of the two"
        )));
    }
    Ok(i)
}

/// The criteria asked for, or by default every one with values but
/// `diverged`; a criterion asked for must have values.
fn chosen_criteria(
    t: &RateTable,
    rows: &[&RateRow],
    asked: &[String],
) -> Result<Vec<Criterion>, SweepPlotError> {
    let has = |c: &Criterion| rows.iter().any(|r| r.rate(c.column).is_some());
    if asked.is_empty() {
        let v: Vec<Criterion> = CRITERIA
            .iter()
            .filter(|c| c.column != "diverged" && has(c))
            .copied()
            .collect();
        if v.is_empty() {
            return Err(SweepPlotError::Empty(t.dir.join("rates.csv")));
        }
        return Ok(v);
    }
    let mut v = Vec::new();
    for name in asked {
        let c = criterion(name)?;
        if !has(&c) {
            return Err(no_values(c, t));
        }
        if !v.contains(&c) {
            v.push(c);
        }
    }
    Ok(v)
}

fn no_values(c: Criterion, t: &RateTable) -> SweepPlotError {
    SweepPlotError::NoValues {
        criterion: c.column,
        path: t.dir.join("rates.csv"),
    }
}

fn unknown_axis(option: &'static str, key: &str, t: &RateTable) -> SweepPlotError {
    SweepPlotError::UnknownAxis {
        option,
        key: key.to_string(),
        dir: t.dir.clone(),
        axes: t.axis_names(),
    }
}

/// `step (0.01, 0.005), reading.sampling (zoh, continuous)`.
fn describe_axes(t: &RateTable) -> String {
    names(
        t.axes
            .iter()
            .map(|a| format!("{} ({})", a.name, a.values.join(", ")))
            .collect::<Vec<_>>()
            .iter()
            .map(String::as_str),
    )
}

/// The distinct values of axis `i` among `rows`, in order of appearance.
fn distinct(rows: &[&RateRow], i: usize) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in rows {
        if !v.contains(&r.labels[i]) {
            v.push(r.labels[i].clone());
        }
    }
    v
}

/// The distinct combinations of the axes `idx` among `rows`, in order of
/// appearance (one empty combination when `idx` is empty).
fn distinct_by(rows: &[&RateRow], idx: &[usize]) -> Vec<Vec<String>> {
    let mut v: Vec<Vec<String>> = Vec::new();
    for r in rows {
        let k: Vec<String> = idx.iter().map(|&i| r.labels[i].clone()).collect();
        if !v.contains(&k) {
            v.push(k);
        }
    }
    v
}

/// The caption: every axis with one value among `rows` (but those in
/// `skip`), then the runs per point.
fn fixed_text(t: &RateTable, rows: &[&RateRow], skip: &[Option<usize>]) -> String {
    let mut parts: Vec<String> = (0..t.axes.len())
        .filter(|i| !skip.contains(&Some(*i)))
        .filter_map(|i| match distinct(rows, i).as_slice() {
            [one] => Some(format!("{} = {one}", t.axes[i].name)),
            _ => None,
        })
        .collect();
    parts.push(runs_text(rows.iter().copied()));
    parts.join(", ")
}

/// `500 runs per point` or `3 to 500 runs per point`.
fn runs_text<'a>(rows: impl Iterator<Item = &'a RateRow>) -> String {
    let (lo, hi) = rows.fold((usize::MAX, 0), |(a, b), r| (a.min(r.runs), b.max(r.runs)));
    match (lo, hi) {
        (usize::MAX, _) => "no runs".into(),
        (1, 1) => "1 run per point".into(),
        (a, b) if a == b => format!("{a} runs per point"),
        (a, b) => format!("{a} to {b} runs per point"),
    }
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// A file stem of letters, digits and `.-_=`; anything else becomes `_`.
fn file_stem(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".-_=".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}
