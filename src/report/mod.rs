//! A whole scan as engineers run it: evaluate the grid, refine with Nelder–Mead from the
//! best distinct cells of each objective, and write `grid.csv`, `summary.json`, heatmaps
//! (2-D) or line plots (1-D) of every objective and metric, Pareto fronts and `report.md`.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{Map, Value, json};

use crate::error::Result;
use crate::metrics::MetricId;
use crate::model::params::ParamPath;
use crate::optimize::multistart::select_starts;
use crate::plot::canvas::{CYAN, Color, MAGENTA, ORANGE, RED, WHITE};
use crate::plot::heatmap::{self, AxisMap, ContourOverlay, HeatmapSpec, SearchPath, contour_segments};
use crate::plot::lines::{self, LinePlot, Panel, Series};
use crate::plot::scatter::{self, Scatter};
use crate::scan::output::{optimum_json, write_atomic};
use crate::scan::run::{Grid, evaluate, summary, write_grid_csv};
use crate::scan::{Optimum, Scan, Spacing, pareto};
use crate::sim::select::Backend;

/// Refinement of one objective: every start's optimum and the best of them.
pub struct Refinement {
    pub objective: usize,
    pub starts: Vec<usize>,
    pub optima: Vec<Optimum>,
    pub best: usize,
}

/// Whether every event metric objective `o` uses was reached in cell `c`.
pub fn objective_valid(scan: &Scan, grid: &Grid, o: usize, c: usize) -> bool {
    scan.objectives[o].objective.terms.iter().all(|t| grid.metric(c, t.metric).is_some())
}

/// Nelder–Mead from the `k` best distinct cells of each refined objective, over the scan's
/// axes within the scanned box; starts run in parallel.
pub fn refine(scan: &Scan, grid: &Grid, k: usize) -> Vec<Refinement> {
    let Some(g) = &scan.grid else { return vec![] };
    let paths: Vec<ParamPath> = g.axes.iter().map(|a| a.path).collect();
    let lo: Vec<f64> = g.axes.iter().map(|a| a.min).collect();
    let hi: Vec<f64> = g.axes.iter().map(|a| a.max).collect();
    g.refine
        .iter()
        .filter_map(|&o| {
            let valid: Vec<bool> = (0..grid.metrics.len()).map(|c| objective_valid(scan, grid, o, c)).collect();
            let starts = select_starts(&grid.objectives[o], &valid, &grid.shape(), k);
            if starts.is_empty() {
                // No cell reaches what the objective needs: nothing to refine from.
                return None;
            }
            let optima: Vec<Optimum> =
                starts.par_iter().map(|&c| scan.optimize_over(o, &paths, &lo, &hi, &grid.point(c))).collect();
            let best =
                (0..optima.len()).min_by(|&a, &b| optima[a].objective.total_cmp(&optima[b].objective)).unwrap_or(0);
            Some(Refinement { objective: o, starts, optima, best })
        })
        .collect()
}

fn axis_map(grid: &Grid, j: usize) -> AxisMap {
    let a = &grid.axes[j];
    AxisMap { first: a.min, last: a.max, n: a.points, log: a.spacing == Spacing::Log }
}

/// Metrics worth an image: not an axis duplicate, not constant over the grid.
fn plotted_metrics(scan: &Scan, grid: &Grid) -> (Vec<(String, MetricId)>, Vec<String>) {
    let mut out = Vec::new();
    let mut constant = Vec::new();
    for (name, id, _) in &scan.metric_names.entries {
        let dup = matches!(id, MetricId::GearRatio) && grid.axes.iter().any(|a| a.path == ParamPath::GearRatio)
            || matches!(id, MetricId::MaxTorque) && grid.axes.iter().any(|a| a.path == ParamPath::MaxTorque);
        if dup {
            continue;
        }
        let vals: Vec<f64> = (0..grid.metrics.len()).filter_map(|c| grid.metric(c, *id)).collect();
        if vals.is_empty() && id.needs_full_run() {
            continue; // not simulated (early exit)
        }
        let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        if !vals.is_empty() && hi - lo <= 1e-12 * lo.abs().max(1.0) && vals.len() == grid.metrics.len() {
            constant.push(format!("{name} = {}", lo));
            continue;
        }
        out.push((name.clone(), *id));
    }
    (out, constant)
}

fn contours(scan: &Scan, grid: &Grid) -> Vec<ContourOverlay> {
    let Some(g) = &scan.grid else { return vec![] };
    if grid.axes.len() != 2 {
        return vec![];
    }
    let (nx, ny) = (grid.axes[0].points, grid.axes[1].points);
    let colors: [Color; 4] = [WHITE, CYAN, ORANGE, MAGENTA];
    let mut out = Vec::new();
    for (k, c) in g.contours.iter().enumerate() {
        let values: Vec<Option<f64>> = (0..grid.metrics.len()).map(|i| grid.metric(i, c.metric)).collect();
        for &level in &c.values {
            let shown = level * c.label_scale;
            let s = if shown.fract() == 0.0 { format!("{shown:.0}") } else { format!("{shown:.1}") };
            out.push(ContourOverlay {
                segments: contour_segments(&values, nx, ny, level),
                label: c.label.replace("{}", &s),
                color: colors[k % colors.len()],
            });
        }
    }
    if let Some(r) = &grid.traction_ratio {
        let values: Vec<Option<f64>> = r.iter().map(|v| Some(*v)).collect();
        out.push(ContourOverlay {
            segments: contour_segments(&values, nx, ny, 1.0),
            label: "traction limit at launch".into(),
            color: RED,
        });
    }
    out
}

fn draw_2d(
    scan: &Scan,
    grid: &Grid,
    refs: &[Refinement],
    out: &Path,
    images: &mut Vec<(String, String)>,
) -> Result<()> {
    let g = scan.grid.as_ref().expect("grid");
    let (xm, ym) = (axis_map(grid, 0), axis_map(grid, 1));
    let (xl, yl) = (grid.axes[0].path.label().to_string(), grid.axes[1].path.label().to_string());
    let overlays = contours(scan, grid);
    let mut specs: Vec<(String, HeatmapSpec, String)> = Vec::new();
    for (o, spec) in scan.objectives.iter().enumerate() {
        let name = &spec.objective.name;
        let values: Vec<Option<f64>> = (0..grid.metrics.len())
            .map(|c| objective_valid(scan, grid, o, c).then_some(grid.objectives[o][c]))
            .collect();
        let r = refs.iter().find(|r| r.objective == o);
        let paths = r
            .map(|r| {
                r.optima.iter().map(|p| SearchPath { points: p.path.iter().map(|q| (q[0], q[1])).collect() }).collect()
            })
            .unwrap_or_default();
        let best = r.map(|r| (r.optima[r.best].x[0], r.optima[r.best].x[1]));
        let references = g
            .reference_points
            .iter()
            .filter(|p| p.objective.as_ref().is_none_or(|n| n == name))
            .map(|p| (p.label.clone(), p.x[0], p.x[1]))
            .collect();
        let formula = spec.objective.formula(&scan.metric_names);
        specs.push((
            format!("heatmap_{name}.png"),
            HeatmapSpec {
                title: format!("{name} - {}", scan.name),
                subtitle: format!("J = {formula}"),
                x_label: xl.clone(),
                y_label: yl.clone(),
                bar_label: format!("{name} [-]"),
                x: xm,
                y: ym,
                values,
                log_color: spec.log_color,
                contours: overlays.clone(),
                paths,
                best,
                references,
            },
            format!("Objective {name}: J = {formula}; Nelder-Mead paths from the best distinct cells, the overall best (star) and reference points"),
        ));
    }
    let (metrics, _) = plotted_metrics(scan, grid);
    for (name, id) in metrics {
        let values: Vec<Option<f64>> = (0..grid.metrics.len()).map(|c| grid.metric(c, id)).collect();
        let label = scan.metric_names.label_of(id);
        specs.push((
            format!("heatmap_{name}.png"),
            HeatmapSpec {
                title: format!("{name} - {}", scan.name),
                subtitle: label.to_string(),
                x_label: xl.clone(),
                y_label: yl.clone(),
                bar_label: label.to_string(),
                x: xm,
                y: ym,
                values,
                log_color: false,
                contours: overlays.clone(),
                paths: vec![],
                best: None,
                references: vec![],
            },
            format!("Metric {name}: {label}"),
        ));
    }
    let done: Vec<Result<()>> =
        specs.par_iter().map(|(file, spec, _)| heatmap::render(spec).0.save_png(&out.join(file))).collect();
    for r in done {
        r?;
    }
    images.extend(specs.into_iter().map(|(f, _, c)| (f, c)));
    Ok(())
}

fn draw_1d(
    scan: &Scan,
    grid: &Grid,
    refs: &[Refinement],
    out: &Path,
    images: &mut Vec<(String, String)>,
) -> Result<()> {
    let g = scan.grid.as_ref().expect("grid");
    let x = &grid.values[0];
    let xl = grid.axes[0].path.label().to_string();
    let refv: Vec<(f64, String, Color)> =
        g.reference_points.iter().map(|p| (p.x[0], p.label.clone(), MAGENTA)).collect();
    let mut plots: Vec<(String, LinePlot, String)> = Vec::new();
    for (o, spec) in scan.objectives.iter().enumerate() {
        let name = &spec.objective.name;
        let pts =
            (0..x.len()).map(|c| (x[c], objective_valid(scan, grid, o, c).then_some(grid.objectives[o][c]))).collect();
        let r = refs.iter().find(|r| r.objective == o);
        let markers = r
            .map(|r| {
                r.optima
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        (p.x[0], p.objective, if k == r.best { format!("best {:.3}", p.x[0]) } else { String::new() })
                    })
                    .collect()
            })
            .unwrap_or_default();
        let mut vlines: Vec<(f64, String, Color)> = refv
            .iter()
            .filter(|v| {
                g.reference_points.iter().any(|p| p.label == v.1 && p.objective.as_ref().is_none_or(|n| n == name))
            })
            .cloned()
            .collect();
        if let Some(r) = r {
            vlines.push((r.optima[r.best].x[0], "optimum".into(), RED));
        }
        let formula = spec.objective.formula(&scan.metric_names);
        plots.push((
            format!("line_{name}.png"),
            LinePlot {
                title: format!("{name} - {}", scan.name),
                subtitle: format!("J = {formula}"),
                x_label: xl.clone(),
                panels: vec![Panel {
                    y_label: format!("{name} [-]"),
                    series: vec![Series { points: pts, color: [31, 119, 180] }],
                    vlines,
                    markers,
                }],
            },
            format!("Objective {name} along {}: J = {formula}", grid.axes[0].path.name()),
        ));
    }
    let (metrics, _) = plotted_metrics(scan, grid);
    for (name, id) in metrics {
        let label = scan.metric_names.label_of(id);
        let pts = (0..x.len()).map(|c| (x[c], grid.metric(c, id))).collect();
        plots.push((
            format!("line_{name}.png"),
            LinePlot {
                title: format!("{name} - {}", scan.name),
                subtitle: label.to_string(),
                x_label: xl.clone(),
                panels: vec![Panel {
                    y_label: label.to_string(),
                    series: vec![Series { points: pts, color: [31, 119, 180] }],
                    vlines: refv.clone(),
                    markers: vec![],
                }],
            },
            format!("Metric {name}: {label}"),
        ));
    }
    for (f, p, _) in &plots {
        lines::render(p).0.save_png(&out.join(f))?;
    }
    images.extend(plots.into_iter().map(|(f, _, c)| (f, c)));
    Ok(())
}

/// Pareto fronts of the metric pairs the file names: CSV and plot per pair.
fn draw_pareto(
    scan: &Scan,
    grid: &Grid,
    refs: &[Refinement],
    out: &Path,
    images: &mut Vec<(String, String)>,
) -> Result<Vec<String>> {
    let g = scan.grid.as_ref().expect("grid");
    let mut files = Vec::new();
    for pair in &g.pareto {
        let (na, nb) =
            (scan.metric_names.name_of(pair.a.0).to_string(), scan.metric_names.name_of(pair.b.0).to_string());
        let sign = |max: bool| if max { -1.0 } else { 1.0 };
        let raw: Vec<(Option<f64>, Option<f64>)> =
            (0..grid.metrics.len()).map(|c| (grid.metric(c, pair.a.0), grid.metric(c, pair.b.0))).collect();
        let pts: Vec<(f64, f64)> = raw
            .iter()
            .map(|(a, b)| (a.map_or(f64::NAN, |v| sign(pair.a.1) * v), b.map_or(f64::NAN, |v| sign(pair.b.1) * v)))
            .collect();
        let mut front = pareto::front(&pts);
        front.sort_by(|&i, &j| pts[i].0.total_cmp(&pts[j].0));
        let base = format!("pareto_{na}_{nb}");
        let mut csv = String::new();
        let axes: Vec<&str> = grid.axes.iter().map(|a| a.path.name()).collect();
        let _ = writeln!(csv, "{},{na},{nb}", axes.join(","));
        for &c in &front {
            let x: Vec<String> = grid.point(c).iter().map(|v| format!("{v}")).collect();
            let _ = writeln!(csv, "{},{},{}", x.join(","), raw[c].0.unwrap_or(f64::NAN), raw[c].1.unwrap_or(f64::NAN));
        }
        write_atomic(&out.join(format!("{base}.csv")), csv.as_bytes())?;
        let markers = refs
            .iter()
            .map(|r| {
                let o = &r.optima[r.best];
                (
                    o.metrics.value(pair.a.0).unwrap_or(f64::NAN),
                    o.metrics.value(pair.b.0).unwrap_or(f64::NAN),
                    scan.objectives[r.objective].objective.name.clone(),
                )
            })
            .collect();
        let cv = scatter::render(&Scatter {
            title: format!("Pareto front {na} vs {nb} - {}", scan.name),
            subtitle: format!(
                "{} {na}, {} {nb}; {} non-dominated of {} cells",
                if pair.a.1 { "max" } else { "min" },
                if pair.b.1 { "max" } else { "min" },
                front.len(),
                grid.metrics.len()
            ),
            x_label: scan.metric_names.label_of(pair.a.0).to_string(),
            y_label: scan.metric_names.label_of(pair.b.0).to_string(),
            cloud: raw.iter().map(|(a, b)| (a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN))).collect(),
            front: front.iter().map(|&c| (raw[c].0.unwrap_or(f64::NAN), raw[c].1.unwrap_or(f64::NAN))).collect(),
            markers,
        });
        cv.save_png(&out.join(format!("{base}.png")))?;
        images.push((
            format!("{base}.png"),
            format!("Pareto front of {na} vs {nb} ({} cells, data in {base}.csv)", front.len()),
        ));
        files.push(format!("{base}.csv"));
    }
    Ok(files)
}

/// Run the scan and write every output into `out`; returns summary.json's object.
pub fn run_scan(
    scan: &Scan,
    backend: &Backend,
    notice: Option<&str>,
    out: &Path,
    full: bool,
    t0: Instant,
) -> Result<Map<String, Value>> {
    let grid = evaluate(scan, backend, full, true)?;
    let g = scan.grid.as_ref().expect("validated scan has a grid");
    let t = Instant::now();
    write_grid_csv(scan, &grid, &out.join("grid.csv"))?;
    let t_csv = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let refs = refine(scan, &grid, g.starts);
    let t_refine = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut images = Vec::new();
    if grid.axes.len() == 2 {
        draw_2d(scan, &grid, &refs, out, &mut images)?;
    } else {
        draw_1d(scan, &grid, &refs, out, &mut images)?;
    }
    let pareto_files = draw_pareto(scan, &grid, &refs, out, &mut images)?;
    let t_images = t.elapsed().as_secs_f64();

    let mut s = summary(scan, &grid, backend, notice);
    let paths: Vec<ParamPath> = grid.axes.iter().map(|a| a.path).collect();
    if let Some(Value::Object(objs)) = s.get_mut("objectives") {
        for r in &refs {
            let name = &scan.objectives[r.objective].objective.name;
            if let Some(Value::Object(o)) = objs.get_mut(name) {
                let starts: Vec<Value> = r
                    .optima
                    .iter()
                    .zip(&r.starts)
                    .map(|(p, c)| {
                        let mut j = optimum_json(scan, &paths, p);
                        j.insert("start_cell".into(), json!(c));
                        Value::Object(j)
                    })
                    .collect();
                o.insert("starts".into(), Value::Array(starts));
                o.insert("best".into(), Value::Object(optimum_json(scan, &paths, &r.optima[r.best])));
            }
        }
    }
    if let Some(Value::Object(objs)) = s.get_mut("objectives") {
        for (o, spec) in scan.objectives.iter().enumerate() {
            if let Some(Value::Object(j)) = objs.get_mut(&spec.objective.name) {
                let reached = (0..grid.metrics.len()).filter(|&c| objective_valid(scan, &grid, o, c)).count();
                j.insert("cells_reaching_all_events".into(), json!(reached));
            }
        }
    }
    let (_, constant) = plotted_metrics(scan, &grid);
    s.insert("images".into(), json!(images.iter().map(|i| &i.0).collect::<Vec<_>>()));
    s.insert("pareto".into(), json!(pareto_files));
    s.insert("constant_metrics".into(), json!(constant));
    if let Some(Value::Object(t)) = s.get_mut("timings_s") {
        t.insert("write_csv".into(), json!(t_csv));
        t.insert("refine".into(), json!(t_refine));
        t.insert("images".into(), json!(t_images));
        t.insert("total".into(), json!(t0.elapsed().as_secs_f64()));
    }
    write_atomic(&out.join("report.md"), report_md(scan, &s, &refs, &images, &constant).as_bytes())?;
    let text = serde_json::to_string_pretty(&Value::Object(s.clone())).expect("json");
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    Ok(s)
}

fn report_md(
    scan: &Scan,
    s: &Map<String, Value>,
    refs: &[Refinement],
    images: &[(String, String)],
    constant: &[String],
) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Scan report: {}\n", scan.name);
    if !scan.description.is_empty() {
        let _ = writeln!(m, "{}\n", scan.description);
    }
    let _ = writeln!(m, "- scan file: `{}` (sha256 `{}`)", scan.path.display(), scan.file_sha256);
    let _ = writeln!(m, "- backend: {}", s["backend_detail"].as_str().unwrap_or("?"));
    let _ = writeln!(m, "- grid: {} cells, shape {}", s["grid"]["cells"], s["grid"]["shape"]);
    let st = &scan.settings;
    let _ = writeln!(
        m,
        "- simulation: {:?}, dt {} s, t_end {} s, events {:?}",
        st.integrator, st.dt_s, st.t_end_s, st.events
    );
    if let Some(Value::Object(t)) = s.get("timings_s") {
        let parts: Vec<String> = t.iter().map(|(k, v)| format!("{k} {:.3} s", v.as_f64().unwrap_or(0.0))).collect();
        let _ = writeln!(m, "- timings: {}", parts.join(", "));
    }
    if !constant.is_empty() {
        let _ = writeln!(m, "- constant over the grid (not drawn): {}", constant.join(", "));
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
        let o = &r.optima[r.best];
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
    for (file, caption) in images {
        let _ = writeln!(m, "### {file}\n\n{caption}\n\n![{file}]({file})\n");
    }
    let _ = writeln!(m, "Data: `grid.csv` (one row per cell), `summary.json` (every start, optimum and timing).");
    m
}
