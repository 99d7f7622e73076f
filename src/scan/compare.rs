//! `compare`: the file's nominal design against variants of it (each a set of `--set`s),
//! simulated side by side: a table of every metric and a trace plot.

use std::fmt::Write as _;
use std::path::Path;

use super::Scan;
use super::inputs::fmt_si;
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::plot::canvas::Color;
use crate::plot::lines::{LinePlot, Panel, Series};
use crate::sim::{TracePoint, simulate_trace};

/// One simulated design: its label (`file`, `variant k`), the overrides that make it, the
/// scan it was loaded as, its metrics and its trace.
pub struct Run {
    pub label: String,
    pub variant: String,
    pub scan: Scan,
    pub metrics: Metrics,
    pub trace: Vec<TracePoint>,
}

/// Simulate the file (with `sets`) and each variant on top of it (overrides separated by
/// `;`), with `cycles` beyond those the file lists.
pub fn compare(file: &Path, sets: &[String], variants: &[String], cycles: &[String]) -> Result<Vec<Run>> {
    if variants.is_empty() {
        return Err(Error::Argument {
            arg: "--variant".into(),
            message: "give at least one variant to compare with the file (e.g. --variant 'vehicle.gear_ratio=9')"
                .into(),
        });
    }
    let mut runs = Vec::new();
    for (k, v) in std::iter::once("").chain(variants.iter().map(String::as_str)).enumerate() {
        let mut all = sets.to_vec();
        all.extend(split_variant(v));
        let scan = Scan::load_nominal(file, &all, cycles)?;
        let cfg =
            scan.nominal.resolve().map_err(|e| Error::Invalid { path: file.to_path_buf(), message: e.to_string() })?;
        let (out, trace) = simulate_trace(&cfg, &scan.settings);
        let metrics = Metrics::new(&cfg, &out).with_cycles(&super::evaluate::cycles_at(&scan, &cfg));
        let label = if k == 0 { "file".to_string() } else { format!("variant {k}") };
        runs.push(Run { label, variant: v.to_string(), scan, metrics, trace });
    }
    Ok(runs)
}

/// A variant's overrides: split at `;` outside quotes (`description="a;b"` is one), trimmed,
/// empty ones dropped.
pub fn split_variant(v: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote) = (Vec::new(), String::new(), None::<char>);
    let mut escaped = false;
    for c in v.chars() {
        // Inside a TOML basic string ("..."), a backslash escapes the next character (`\"`
        // does not end it); a literal string ('...') has no escapes.
        if escaped {
            escaped = false;
            cur.push(c);
            continue;
        }
        if c == '\\' && quote == Some('"') {
            escaped = true;
            cur.push(c);
            continue;
        }
        match (c, quote) {
            ('"' | '\'', None) => {
                quote = Some(c);
                cur.push(c);
            }
            (q, Some(open)) if q == open => {
                quote = None;
                cur.push(c);
            }
            (';', None) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out.into_iter().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

/// The table `compare` prints: the runs, then every metric per run.
pub fn table(runs: &[Run]) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "{} — {} variants", runs[0].scan.name, runs.len());
    for r in runs {
        let _ = writeln!(
            t,
            "  {:<10} {}",
            r.label,
            if r.variant.is_empty() { "(as the file gives it)" } else { &r.variant }
        );
    }
    let head: Vec<String> = runs.iter().map(|r| format!("{:>14}", r.label)).collect();
    // Every run's metrics, the file's first: a variant may add some (a gearbox: its shift
    // speed and gear shares; a battery limit), shown as `-` for the runs without them.
    let mut entries: Vec<(String, &'static str)> = Vec::new();
    for r in runs {
        for (n, _, label) in &r.scan.metric_names.entries {
            if !entries.iter().any(|e| &e.0 == n) {
                entries.push((n.clone(), label));
            }
        }
    }
    // The name column as wide as the longest name.
    let w = entries.iter().map(|e| e.0.len() + 2).chain([22]).max().unwrap_or(22);
    let _ = writeln!(t, "  {:<w$}{}", "metric", head.join(""));
    for (n, label) in &entries {
        let unit = label.rsplit_once('[').map_or("", |(_, u)| u.trim_end_matches(']'));
        let cells: Vec<String> = runs
            .iter()
            .map(|r| {
                let id = r.scan.metric_names.entries.iter().find(|e| &e.0 == n).map(|e| e.1);
                (id, id.and_then(|id| r.metrics.value(id)))
            })
            .map(|(id, v)| match v {
                None if id.is_some_and(|id| id.is_event()) => format!("{:>14}", "not reached"),
                None => format!("{:>14}", "-"),
                Some(x) if unit == "m/s" => format!("{:>14}", format!("{:.1} km/h", x * 3.6)),
                Some(x) if unit == "W" => format!("{:>14}", format!("{:.1} kW", x / 1000.0)),
                Some(x) => format!("{:>14}", format!("{} {unit}", fmt_si(x))),
            })
            .collect();
        let _ = writeln!(t, "  {n:<w$}{}", cells.join(""));
    }
    let by: Vec<String> = runs.iter().map(|r| format!("{:>14}", r.metrics.vmax_limited_by.as_str())).collect();
    let _ = writeln!(t, "  {:<w$}{}", "vmax_limited_by", by.join(""));
    t
}

/// The trace plot: speed, distance, torque and power over time, one colour per run.
pub fn plot(runs: &[Run]) -> LinePlot {
    let colors = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189]];
    let panel = |y_label: &str, f: &dyn Fn(&TracePoint) -> f64| Panel {
        y_label: y_label.into(),
        series: runs
            .iter()
            .enumerate()
            .map(|(k, r)| Series {
                points: r.trace.iter().map(|q| (q.t_s, Some(f(q)))).collect(),
                color: colors[k % colors.len()],
            })
            .collect(),
        vlines: vec![],
        markers: vec![],
    };
    let legend: Vec<(String, Color)> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let what = if r.variant.is_empty() { "the file" } else { r.variant.as_str() };
            (format!("{}: {what}", r.label), colors[k % colors.len()])
        })
        .collect();
    LinePlot {
        title: format!("Compare - {}", runs[0].scan.name),
        subtitle: String::new(),
        legend,
        x_label: "time t [s]".into(),
        panels: {
            let mut p = vec![
                panel("speed [km/h]", &|q| q.v_m_s * 3.6),
                panel("distance [m]", &|q| q.s_m),
                panel("motor torque [Nm]", &|q| q.torque_nm),
                panel("power [kW]", &|q| q.power_w / 1000.0),
            ];
            // Where a run has two motors: the second one's torque beside the first one's.
            if runs.iter().any(|r| r.trace.iter().any(|q| q.torque_b_nm != 0.0)) {
                p[2].y_label = "motor 0 torque [Nm]".into();
                p.insert(3, panel("motor 1 torque [Nm]", &|q| q.torque_b_nm));
            }
            // Where a run has a gearbox: the gear engaged (0 while shifting).
            if runs.iter().any(|r| r.trace.iter().any(|q| q.gear > 1)) {
                p.push(panel("gear (0: shifting)", &|q| if q.shifting { 0.0 } else { q.gear as f64 }));
            }
            p
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_change_what_they_set_and_nothing_else() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/mini-cooper-se.toml");
        let runs = compare(
            &file,
            &[],
            &["vehicle.gear_ratio=9".into(), "motor.max_torque_nm=450; vehicle.gear_ratio=8".into()],
            &[],
        )
        .unwrap();
        assert_eq!(runs.len(), 3);
        let t100 = |r: &Run| r.metrics.value(crate::metrics::MetricId::SpeedTime(0)).unwrap();
        // More torque and a shorter ratio: quicker; the file's own run equals simulate.
        assert!(t100(&runs[2]) < t100(&runs[0]));
        let cfg = runs[0].scan.nominal.resolve().unwrap();
        let direct = crate::sim::simulate(&cfg, &runs[0].scan.settings, crate::sim::StopRule::RunToEnd);
        assert_eq!(Some(t100(&runs[0])), direct.speed_event_s(0));
        let t = table(&runs);
        assert!(t.contains("variant 2") && t.contains("motor.max_torque_nm=450; vehicle.gear_ratio=8"), "{t}");
        assert_eq!(t.lines().filter(|l| l.trim_start().starts_with("t100_s")).count(), 1, "{t}");
        let p = plot(&runs);
        assert_eq!(p.panels.len(), 4);
        assert!(p.panels.iter().all(|q| q.series.len() == 3));
        assert!(compare(&file, &[], &[], &[]).is_err(), "no variant: an argument error");
        assert_eq!(
            split_variant("description=\"a;b\"; vehicle.gear_ratio=9;"),
            ["description=\"a;b\"", "vehicle.gear_ratio=9"]
        );
        assert_eq!(split_variant("x='p;q';y=1"), ["x='p;q'", "y=1"]);
        // An escaped quote does not end a basic string; a literal string has no escapes.
        assert_eq!(split_variant(r#"description="a\";b"; y=1"#), [r#"description="a\";b""#, "y=1"]);
        assert_eq!(split_variant(r"x='a\';y=1"), [r"x='a\'", "y=1"]);
    }
}
