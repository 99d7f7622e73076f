//! `report.md`: the scan's settings, its refined optima and every image with its caption,
//! written from the typed [`ScanSummary`].

use std::fmt::Write as _;
use std::path::Path;

use super::{Image, Written};
use crate::error::Result;
use crate::io::write_atomic;
use crate::scan::Scan;
use crate::scan::inputs::{Resolved, fmt_clean, fmt_sig, resolved};
use crate::scan::summary::ScanSummary;

/// The nominal design's inputs as the reports tabulate them: titled sections of
/// `[quantity, value, unit, datasheet form]`, and the defaults the file relied on.
pub struct Inputs {
    pub sections: Vec<(String, Vec<[String; 4]>)>,
    pub defaults_applied: Vec<String>,
}

impl Inputs {
    pub fn of(scan: &Scan) -> Inputs {
        let Ok(cfg) = scan.nominal.resolve() else {
            return Inputs { sections: vec![], defaults_applied: vec![] };
        };
        let r: Resolved = resolved(scan, &cfg);
        let rows = |v: &[crate::scan::inputs::Quantity]| -> Vec<[String; 4]> {
            v.iter().map(|(n, x, u, alt)| [n.clone(), fmt_sig(*x, 6), u.to_string(), alt.clone()]).collect()
        };
        let mut sections: Vec<(String, Vec<[String; 4]>)> =
            r.sections().into_iter().map(|(title, v)| (title.to_string(), rows(v))).collect();
        let mut other = vec![[
            "speed cap v_cap".to_string(),
            fmt_sig(r.speed_cap_m_s, 6),
            "m/s".to_string(),
            format!("{} km/h, set by the {}", fmt_sig(r.speed_cap_m_s * 3.6, 4), r.speed_cap_set_by),
        ]];
        for c in &r.cycles {
            other.push(["drive cycle".to_string(), c.clone(), String::new(), String::new()]);
        }
        sections.push(("other".to_string(), other));
        Inputs { sections, defaults_applied: r.defaults_applied.iter().map(|(k, v)| format!("{k} = {v}")).collect() }
    }
}

/// "What the gearbox buys": per objective, a heading line and rows of
/// `[quantity, gearbox, single ratio, difference]` in engineering units.
pub fn gearbox_gain_rows(scan: &Scan, s: &ScanSummary) -> Vec<(String, Vec<[String; 4]>)> {
    s.gearbox_gain
        .iter()
        .map(|g| {
            let ratios: Vec<String> = g.gear_ratios.iter().map(|i| fmt_sig(*i, 4)).collect();
            let head = format!(
                "{}: gears {} (J = {}) against the best single ratio {} (J = {}, searched from {} to {})",
                g.objective,
                ratios.join(" / "),
                fmt_sig(g.objective_value, 5),
                fmt_sig(g.single_ratio, 4),
                fmt_sig(g.single_ratio_objective, 5),
                fmt_sig(g.single_ratio_range[0], 3),
                fmt_sig(g.single_ratio_range[1], 3)
            );
            let rows = g
                .compared
                .iter()
                .map(|(name, a, b)| {
                    let id = scan.metric_names.find(name);
                    let (label, scale) = id.map_or((name.clone(), 1.0), |id| scan.metric_names.display_of(id));
                    // Cycle metrics share a label: name the cycle.
                    let label = if matches!(id, Some(crate::metrics::MetricId::Cycle(..))) {
                        format!("{name} [Wh/km]")
                    } else {
                        label
                    };
                    let f = |v: Option<f64>| v.map_or("not reached".to_string(), |x| fmt_sig(x * scale, 4));
                    let d = match (a.0, b.0) {
                        (Some(x), Some(y)) => {
                            let d = (x - y) * scale;
                            format!("{}{}", if d > 0.0 { "+" } else { "" }, fmt_sig(d, 3))
                        }
                        _ => "-".to_string(),
                    };
                    [label, f(a.0), f(b.0), d]
                })
                .collect();
            (head, rows)
        })
        .collect()
}

/// User text (a description, a label) as plain Markdown text: one paragraph, every
/// character that could start markup or HTML escaped, so that nothing in a scan file becomes
/// a heading, a link, an image or a tag in the report.
pub fn md_text(s: &str) -> String {
    let one_line = s.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut out = String::with_capacity(one_line.len());
    for (j, c) in one_line.chars().enumerate() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '\\' | '`' | '*' | '_' | '[' | ']' | '#' | '|' | '!' | '~' => {
                out.push('\\');
                out.push(c);
            }
            '-' | '+' | '=' if j == 0 => {
                out.push('\\');
                out.push(c);
            }
            _ => out.push(c),
        }
    }
    out
}

/// Text as a Markdown code span that no backtick in it can end early (CommonMark: a fence
/// longer than any run of backticks inside, padded with spaces).
pub fn md_code(s: &str) -> String {
    let one_line = s.replace(['\n', '\r'], " ");
    let longest = one_line.split(|c| c != '`').map(str::len).max().unwrap_or(0);
    let fence = "`".repeat(longest + 1);
    if longest == 0 { format!("{fence}{one_line}{fence}") } else { format!("{fence} {one_line} {fence}") }
}

/// The report's Markdown text.
pub fn report_md(w: &Written<'_>) -> String {
    let (scan, s, refs, inputs) = (w.scan, w.summary, w.refs, w.inputs);
    let images: Vec<&Image> = w.images.iter().map(|(i, _)| i).collect();
    let mut m = String::new();
    let _ = writeln!(m, "# Scan report: {}\n", scan.name);
    if !scan.description.is_empty() {
        let _ = writeln!(m, "{}\n", md_text(&scan.description));
    }
    let _ = writeln!(m, "- scan file: {} (sha256 `{}`)", md_code(&scan.path.display().to_string()), scan.file_sha256);
    if s.overrides.is_empty() {
        let _ = writeln!(m, "- overrides: none");
    } else {
        let sets: Vec<String> = s.overrides.iter().map(|o| md_code(&format!("--set {o}"))).collect();
        let _ = writeln!(m, "- overrides: {}", sets.join(", "));
    }
    let _ = writeln!(m, "- backend: {}", s.backend_detail);
    let shape: Vec<String> = s.grid.shape.iter().map(|n| n.to_string()).collect();
    let _ = writeln!(m, "- grid: {} cells, shape [{}]", s.grid.cells, shape.join(","));
    let st = &scan.settings;
    let _ = writeln!(
        m,
        "- simulation: {:?}, dt {} s, t_end {} s, events {:?}",
        st.integrator,
        fmt_clean(st.dt_s),
        fmt_clean(st.t_end_s),
        st.events
    );
    let parts: Vec<String> = s.timings_s.entries().iter().map(|(k, v)| format!("{k} {v:.3} s")).collect();
    let _ = writeln!(m, "- timings: {}", parts.join(", "));
    if !s.constant_metrics.is_empty() {
        let _ = writeln!(m, "- constant over the grid (not drawn): {}", s.constant_metrics.join(", "));
    }
    if !inputs.defaults_applied.is_empty() {
        let _ = writeln!(m, "- defaults applied: {}", inputs.defaults_applied.join(", "));
    }
    let _ = writeln!(
        m,
        "\n## Inputs as resolved\n\nThe nominal design; scanned axes and design variables vary around it.\n"
    );
    for (title, rows) in &inputs.sections {
        let _ = writeln!(m, "| {title} | value | unit | datasheet form |\n|---|---|---|---|");
        for r in rows {
            // Every cell as text: a file name or a tyre size from the file is no markup.
            let cells: Vec<String> = r.iter().map(|c| md_text(c)).collect();
            let _ = writeln!(m, "| {} |", cells.join(" | "));
        }
        m.push('\n');
    }
    let _ = writeln!(m, "## Refined optima\n");
    let names: Vec<&str> =
        scan.grid.as_ref().map(|g| g.axes.iter().map(|a| a.path.name()).collect()).unwrap_or_default();
    let _ = writeln!(m, "| objective | {} | J | what it is | feasible | starts | termination |", names.join(" | "));
    let _ = writeln!(m, "|---|{}---|---|---|---|---|", "---|".repeat(names.len()));
    for r in refs {
        let o = r.best();
        let obj = &scan.objectives[r.objective].objective;
        let xs: Vec<String> = o.x.iter().map(|v| fmt_sig(*v, 6)).collect();
        let key = crate::scan::summary::key_metrics(scan, obj, |id| o.metrics.value(id));
        let feasible = if obj.feasible(&o.metrics, &scan.settings) { "yes" } else { "no" };
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {feasible} | {} | {} |",
            md_text(&obj.name),
            xs.join(" | "),
            fmt_sig(o.objective, 6),
            md_text(&key.join(", ")),
            r.optima.len(),
            o.termination.as_str()
        );
    }
    let gain = gearbox_gain_rows(scan, s);
    if !gain.is_empty() {
        let _ = writeln!(
            m,
            "\n## What the gearbox buys\n\nEach refined optimum against the best single ratio of the same car (one gear: no extra gear mass, no shift), found by Nelder–Mead from the best of a sweep over every ratio the scan allows. Differences are gearbox minus single ratio.\n"
        );
        for (head, rows) in &gain {
            let _ = writeln!(m, "{head}\n\n| quantity | gearbox | single ratio | difference |\n|---|---|---|---|");
            for r in rows {
                let _ = writeln!(m, "| {} |", r.join(" | "));
            }
            m.push('\n');
        }
    }
    if let Some(g) = &scan.grid
        && !g.reference_points.is_empty()
    {
        let _ = writeln!(
            m,
            "\nReference points drawn: {}.",
            g.reference_points
                .iter()
                .map(|p| {
                    let x: Vec<String> = p.x.iter().map(|v| fmt_clean(*v)).collect();
                    format!("{} at ({})", md_text(&p.label), x.join(", "))
                })
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    let _ = writeln!(m, "\n## Images\n");
    for Image { file, caption } in images {
        let _ = writeln!(m, "### {file}\n\n{caption}\n\n![{file}]({file})\n");
    }
    let _ = writeln!(
        m,
        "Data: `grid.csv` (one row per cell), `summary.json` (every start, optimum and timing). Every figure is also written as SVG beside its PNG; `report.html` is this report with interactive maps."
    );
    m
}

/// Write `report.md`.
pub fn write_report(w: &Written<'_>, out: &Path) -> Result<()> {
    write_atomic(&out.join("report.md"), report_md(w).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_text_cannot_become_markup() {
        let t = md_text("<script>x</script> [a](javascript:alert(1)) ![i](y)\n# heading `code` *b*");
        assert!(!t.contains('<') && !t.contains('\n'), "{t}");
        assert!(
            t.contains("\\[a\\](javascript:alert(1))") && t.contains("\\# heading") && t.contains("\\`code\\`"),
            "{t}"
        );
        assert_eq!(md_text("- item"), "\\- item");
        assert_eq!(md_code("a"), "`a`");
        assert_eq!(md_code("a`b``c"), "``` a`b``c ```");
    }
}
