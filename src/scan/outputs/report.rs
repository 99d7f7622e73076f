//! `report.md`: the scan's settings, its refined optima and every image with its caption,
//! written from the typed [`ScanSummary`].

use std::fmt::Write as _;
use std::path::Path;

use super::Image;
use crate::error::Result;
use crate::io::write_atomic;
use crate::scan::Scan;
use crate::scan::refine::Refinement;
use crate::scan::summary::ScanSummary;

/// The report's Markdown text.
pub fn report_md(scan: &Scan, s: &ScanSummary, refs: &[Refinement], images: &[Image]) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Scan report: {}\n", scan.name);
    if !scan.description.is_empty() {
        let _ = writeln!(m, "{}\n", scan.description);
    }
    let _ = writeln!(m, "- scan file: `{}` (sha256 `{}`)", scan.path.display(), scan.file_sha256);
    if s.overrides.is_empty() {
        let _ = writeln!(m, "- overrides: none");
    } else {
        let sets: Vec<String> = s.overrides.iter().map(|o| format!("`--set {}`", o.escape_default())).collect();
        let _ = writeln!(m, "- overrides: {}", sets.join(", "));
    }
    let _ = writeln!(m, "- backend: {}", s.backend_detail);
    let shape: Vec<String> = s.grid.shape.iter().map(|n| n.to_string()).collect();
    let _ = writeln!(m, "- grid: {} cells, shape [{}]", s.grid.cells, shape.join(","));
    let st = &scan.settings;
    let _ = writeln!(
        m,
        "- simulation: {:?}, dt {} s, t_end {} s, events {:?}",
        st.integrator, st.dt_s, st.t_end_s, st.events
    );
    let parts: Vec<String> = s.timings_s.entries().iter().map(|(k, v)| format!("{k} {v:.3} s")).collect();
    let _ = writeln!(m, "- timings: {}", parts.join(", "));
    if !s.constant_metrics.is_empty() {
        let _ = writeln!(m, "- constant over the grid (not drawn): {}", s.constant_metrics.join(", "));
    }
    let _ = writeln!(m, "\n## Refined optima\n");
    let names: Vec<&str> =
        scan.grid.as_ref().map(|g| g.axes.iter().map(|a| a.path.name()).collect()).unwrap_or_default();
    let _ = writeln!(
        m,
        "| objective | {} | J | t100 [s] | t 1/4 [s] | P_N [kW] | vmax [km/h] | starts | termination |",
        names.join(" | ")
    );
    let _ = writeln!(m, "|---|{}---|---|---|---|---|---|---|", "---|".repeat(names.len()));
    let f = |x: Option<f64>, d: usize| x.map_or("not reached".to_string(), |v| format!("{v:.d$}"));
    for r in refs {
        let o = r.best();
        let xs: Vec<String> = o.x.iter().map(|v| format!("{v:.4}")).collect();
        let _ = writeln!(
            m,
            "| {} | {} | {:.6} | {} | {} | {:.1} | {:.1} | {} | {} |",
            scan.objectives[r.objective].objective.name,
            xs.join(" | "),
            o.objective,
            f(o.metrics.speed_time_s[0], 3),
            f(o.metrics.distance_time_s[0], 3),
            o.metrics.p_n_w / 1000.0,
            o.metrics.vmax_m_s * 3.6,
            r.optima.len(),
            o.termination.as_str()
        );
    }
    if let Some(g) = &scan.grid
        && !g.reference_points.is_empty()
    {
        let _ = writeln!(
            m,
            "\nReference points drawn: {}.",
            g.reference_points.iter().map(|p| format!("{} at {:?}", p.label, p.x)).collect::<Vec<_>>().join("; ")
        );
    }
    let _ = writeln!(m, "\n## Images\n");
    for Image { file, caption } in images {
        let _ = writeln!(m, "### {file}\n\n{caption}\n\n![{file}]({file})\n");
    }
    let _ = writeln!(m, "Data: `grid.csv` (one row per cell), `summary.json` (every start, optimum and timing).");
    m
}

/// Write `report.md`.
pub fn write_report(scan: &Scan, s: &ScanSummary, refs: &[Refinement], images: &[Image], out: &Path) -> Result<()> {
    write_atomic(&out.join("report.md"), report_md(scan, s, refs, images).as_bytes())
}
