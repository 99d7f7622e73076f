//! `fronts`: the Pareto fronts of several scans in one plot, read from their output folders
//! (each folder's `pareto_<a>_<b>[_subject_to_<objective>].csv`, which its scan wrote for a
//! `scan.pareto` entry): a single-speed against a two-speed car, one car against another.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::plot::scatter::Scatter;

/// One folder's front: its label and the front's points (a, b) in SI, in file order.
pub struct Front {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// The file stem a scan gives the front of `a` and `b` (names without the `-` of a
/// maximised metric), subject to `objective`'s constraints where given.
pub fn base(a: &str, b: &str, subject_to: Option<&str>) -> String {
    match subject_to {
        Some(o) => format!("pareto_{a}_{b}_subject_to_{o}"),
        None => format!("pareto_{a}_{b}"),
    }
}

/// `--pair a,b` as two metric names (a leading `-` is dropped: the file is named without it).
pub fn parse_pair(pair: &str) -> Result<(String, String)> {
    let bad = |m: &str| Error::Argument { arg: format!("--pair {pair}"), message: m.into() };
    let names: Vec<&str> = pair.split(',').map(|s| s.trim().trim_start_matches('-')).collect();
    match names.as_slice() {
        [a, b] if is_name(a) && is_name(b) => Ok((a.to_string(), b.to_string())),
        [a, b] if !a.is_empty() && !b.is_empty() => Err(bad("a metric name is 1 to 64 ASCII letters, digits and _")),
        _ => Err(bad("two metric names, a,b (as in scan.pareto)")),
    }
}

/// `--subject-to OBJECTIVE`, checked as a name (it becomes part of a file name: no path).
pub fn check_subject_to(objective: &str) -> Result<()> {
    if is_name(objective) {
        Ok(())
    } else {
        Err(Error::Argument {
            arg: format!("--subject-to {objective}"),
            message: "an objective's name is 1 to 64 ASCII letters, digits and _".into(),
        })
    }
}

/// A metric's or objective's name as a scan writes it into file names (the rule of
/// `scan/validate`): 1 to 64 ASCII letters, digits and `_`.
fn is_name(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= super::validate::MAX_NAME_LEN
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The front that the scan in `dir` wrote for this pair, labelled with the scan's name
/// (from its summary.json; the folder's name where there is none).
pub fn read_front(dir: &Path, a: &str, b: &str, subject_to: Option<&str>) -> Result<Front> {
    if let Some(o) = subject_to {
        check_subject_to(o)?;
    }
    let name = format!("{}.csv", base(a, b, subject_to));
    let path = dir.join(&name);
    // A missing file gets the list of the fronts that are there; anything else that is not a
    // regular file of sane size (a FIFO, a link to a device) is refused by the one reader.
    if std::fs::metadata(&path).is_ok() {
        return parse_front(dir, &path, &crate::io::read_text_limited(&path, crate::io::MAX_TABLE_FILE_BYTES)?, a, b);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| {
        let mut there: Vec<String> = std::fs::read_dir(dir)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with("pareto_") && n.ends_with(".csv"))
                    .collect()
            })
            .unwrap_or_default();
        there.sort();
        let has = if there.is_empty() { "none".to_string() } else { there.join(", ") };
        Error::Argument {
            arg: dir.display().to_string(),
            message: format!(
                "no {name} ({e}); its Pareto fronts: {has}. A scan writes the fronts its file's scan.pareto names (add the pair with --set 'scan.pareto=[...]' and scan again)"
            ),
        }
    })?;
    parse_front(dir, &path, &text, a, b)
}

/// A front's points from its CSV text, labelled with its scan's name.
fn parse_front(dir: &Path, path: &Path, text: &str, a: &str, b: &str) -> Result<Front> {
    let path = path.to_path_buf();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .rposition(|h| *h == n)
            .ok_or_else(|| Error::Invalid { path: path.clone(), message: format!("header {header:?}: no column {n}") })
    };
    let (ka, kb) = (col(a)?, col(b)?);
    let mut points = Vec::new();
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let num = |j: usize| -> Result<f64> {
            f.get(j).and_then(|v| v.trim().parse::<f64>().ok()).filter(|x| x.is_finite()).ok_or_else(|| {
                Error::Invalid {
                    path: path.clone(),
                    message: format!(
                        "line {}: column {j} is not a finite number: a front holds only finite points",
                        k + 2
                    ),
                }
            })
        };
        points.push((num(ka)?, num(kb)?));
    }
    let label = crate::io::read_text_limited(&dir.join("summary.json"), crate::io::MAX_TABLE_FILE_BYTES)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["scan"].as_str().map(str::to_string))
        .unwrap_or_else(|| dir.file_name().map_or(dir.display().to_string(), |n| n.to_string_lossy().into_owned()));
    Ok(Front { label, points })
}

/// The overlay plot of the fronts of `dirs` (labels made unique with the folder's path).
pub fn overlay(dirs: &[PathBuf], a: &str, b: &str, subject_to: Option<&str>) -> Result<(Scatter, Vec<Front>)> {
    let mut fronts: Vec<Front> = dirs.iter().map(|d| read_front(d, a, b, subject_to)).collect::<Result<_>>()?;
    let labels: Vec<String> = fronts.iter().map(|f| f.label.clone()).collect();
    for (k, f) in fronts.iter_mut().enumerate() {
        if labels.iter().filter(|l| **l == f.label).count() > 1 {
            f.label = format!("{} ({})", f.label, dirs[k].display());
        }
    }
    let unit =
        |n: &str| crate::metrics::unit_of_name(n).map_or((1.0, String::new()), |(s, _, u)| (s, format!(" [{u}]")));
    let ((sa, ua), (sb, ub)) = (unit(a), unit(b));
    let sc = Scatter {
        title: format!("Pareto fronts {a} vs {b}"),
        subtitle: format!(
            "{} scans{}; each front as its scan wrote it",
            fronts.len(),
            subject_to.map_or(String::new(), |o| format!(", each among the cells meeting {o}'s constraints"))
        ),
        x_label: format!("{a}{ua}"),
        y_label: format!("{b}{ub}"),
        cloud: vec![],
        front: vec![],
        markers: vec![],
        overlay: fronts
            .iter()
            .map(|f| {
                let label = format!("{} ({} points)", f.label, f.points.len());
                (label, f.points.iter().map(|p| (p.0 * sa, p.1 * sb)).collect())
            })
            .collect(),
    };
    Ok((sc, fronts))
}
