//! `drivespace scan`: evaluate a grid on a backend, then write `grid.csv` and
//! `summary.json` (atomically) in the output folder.
//!
//! Per-cell derived quantities (couplings, masses, `P_N`, the steady top speed) are computed
//! once on the CPU by the same [`Design::resolve`](crate::model::Design::resolve) the
//! optimiser uses; only the time integration runs on the backend.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{Map, Value, json};

use super::output::{metrics_json, write_atomic_with};
use super::{Axis, Scan};
use crate::error::{Error, Result};
use crate::metrics::{MetricId, Metrics};
use crate::model::params::ParamPath;
use crate::model::{Coeffs, Config, steady_top_speed};
use crate::sim::select::Backend;
use crate::sim::{StopRule, params::GpuState};

/// Bytes of host memory a cell needs while a scan runs (configuration, coefficients,
/// outcome, metrics, objective values, and its share of a GPU chunk's staging).
pub fn bytes_per_cell(n_objectives: usize) -> usize {
    std::mem::size_of::<Config>()
        + std::mem::size_of::<Coeffs>()
        + std::mem::size_of::<crate::sim::Outcome>()
        + std::mem::size_of::<Metrics>()
        + 8 * n_objectives
        + 2 * std::mem::size_of::<GpuState>()
}

/// Memory this machine can give, from /proc/meminfo (`None` where unknown).
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuse a grid that would not fit in memory (80 % of what is available).
pub fn check_memory(scan: &Scan, cells: usize) -> Result<()> {
    let need = cells as u64 * bytes_per_cell(scan.objectives.len()) as u64;
    if let Some(avail) = available_memory_bytes()
        && need > avail / 10 * 8
    {
        return Err(Error::TooLarge(format!(
            "{}: scan.axes: {cells} cells need about {:.1} GiB of memory, more than the {:.1} GiB this machine has available; use fewer points",
            scan.path.display(),
            need as f64 / (1u64 << 30) as f64,
            avail as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

/// The evaluated grid.
pub struct Grid {
    pub axes: Vec<Axis>,
    /// Axis values, per axis.
    pub values: Vec<Vec<f64>>,
    /// Cell `c` has axis indices `(c % n0, c / n0)`; metrics per cell.
    pub metrics: Vec<Metrics>,
    /// `objectives[o][c]`: objective `o` at cell `c` (penalised, finite).
    pub objectives: Vec<Vec<f64>>,
    /// Whether every cell ran to `t_end` (so `v_end`, `s_end`, `v_peak` are meaningful).
    pub full_run: bool,
    /// With the traction limit on: launch force of the motor over the tyre limit, per cell
    /// (> 1 where the tyres, not the motor, limit the launch).
    pub traction_ratio: Option<Vec<f64>>,
    pub timings: Vec<(&'static str, f64)>,
}

impl Grid {
    pub fn shape(&self) -> Vec<usize> {
        self.axes.iter().map(|a| a.points).collect()
    }

    /// Axis values of cell `c`.
    pub fn point(&self, c: usize) -> Vec<f64> {
        let n0 = self.axes[0].points;
        match self.axes.len() {
            1 => vec![self.values[0][c]],
            _ => vec![self.values[0][c % n0], self.values[1][c / n0]],
        }
    }

    /// A metric value where it is meaningful (`None`: not reached, or not simulated).
    pub fn metric(&self, c: usize, id: MetricId) -> Option<f64> {
        if !self.full_run && id.needs_full_run() {
            return None;
        }
        self.metrics[c].value(id)
    }
}

/// Evaluate the scan's grid on `backend`. `full` forces every cell to run to `t_end`.
pub fn evaluate(scan: &Scan, backend: &Backend, full: bool, show_progress: bool) -> Result<Grid> {
    let g = scan.grid.as_ref().ok_or_else(|| Error::Invalid {
        path: scan.path.clone(),
        message: "scan: (missing): the file has no [scan] section with axes".into(),
    })?;
    let t0 = Instant::now();
    let values: Vec<Vec<f64>> = g.axes.iter().map(|a| a.values()).collect();
    let cells: usize = g.axes.iter().map(|a| a.points).product();
    check_memory(scan, cells)?;
    let paths: Vec<ParamPath> = g.axes.iter().map(|a| a.path).collect();
    let n0 = g.axes[0].points;
    let point = |c: usize| -> Vec<f64> {
        if paths.len() == 1 { vec![values[0][c]] } else { vec![values[0][c % n0], values[1][c / n0]] }
    };
    let configs: Vec<Config> = (0..cells)
        .into_par_iter()
        .map(|c| {
            scan.design_at(&paths, &point(c)).resolve().map_err(|e| Error::Invalid {
                path: scan.path.clone(),
                message: format!("grid cell {c} at {:?}: {e}", point(c)),
            })
        })
        .collect::<Result<_>>()?;
    let coeffs: Vec<Coeffs> = configs.par_iter().map(Coeffs::new).collect();
    let tops: Vec<_> = configs.par_iter().map(steady_top_speed).collect();
    let t_setup = t0.elapsed().as_secs_f64();

    let full_run = full || scan.objectives.iter().any(|o| o.objective.needs_full_run());
    let stop = if full_run { StopRule::RunToEnd } else { StopRule::AllEvents };
    let total = cells as u64 * scan.settings.n_steps() as u64;
    let bar = if show_progress && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} simulating [{bar:40}] {percent}% {per_sec} config-steps, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let t1 = Instant::now();
    let progress = |n: u64| bar.inc(n);
    let outcomes = backend.run(&configs, &coeffs, &scan.settings, stop, &progress)?;
    bar.finish_and_clear();
    let t_sim = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let metrics: Vec<Metrics> = (0..cells)
        .into_par_iter()
        .map(|c| Metrics::with_top_speed(&configs[c], &outcomes[c], tops[c].0, tops[c].1))
        .collect();
    let objectives: Vec<Vec<f64>> = scan
        .objectives
        .iter()
        .map(|o| metrics.par_iter().map(|m| o.objective.value(m, &scan.settings)).collect())
        .collect();
    let t_obj = t2.elapsed().as_secs_f64();
    let traction_ratio = configs.first().and_then(|c| c.traction).map(|_| {
        configs
            .par_iter()
            .zip(&coeffs)
            .map(|(cfg, k)| cfg.curve.torque_nm(0.0) * k.speed_factor / (k.traction_a_n - k.traction_b * k.resist0_n))
            .collect()
    });
    Ok(Grid {
        traction_ratio,
        axes: g.axes.clone(),
        values,
        metrics,
        objectives,
        full_run,
        timings: vec![("setup", t_setup), ("simulate", t_sim), ("metrics_objectives", t_obj)],
    })
}

/// Write `grid.csv`: axis columns (named by path), every metric (SPEC §9 keys), every
/// objective; unreached (or not simulated) values are empty fields.
pub fn write_grid_csv(scan: &Scan, grid: &Grid, path: &Path) -> Result<()> {
    let mut header: Vec<String> = grid.axes.iter().map(|a| a.path.name().to_string()).collect();
    for (n, _, _) in &scan.metric_names.entries {
        header.push(n.clone());
    }
    header.push("vmax_limited_by".into());
    for o in &scan.objectives {
        header.push(o.objective.name.clone());
    }
    // Rows are formatted in parallel, a batch at a time, and streamed in order.
    let row = |c: usize, buf: &mut Vec<u8>| -> std::io::Result<()> {
        use std::io::Write;
        for (j, v) in grid.point(c).iter().enumerate() {
            if j == 0 { write!(buf, "{v}")? } else { write!(buf, ",{v}")? }
        }
        for (_, id, _) in &scan.metric_names.entries {
            match grid.metric(c, *id) {
                Some(v) => write!(buf, ",{v}")?,
                None => buf.push(b','),
            }
        }
        write!(buf, ",{}", grid.metrics[c].vmax_limited_by.as_str())?;
        for o in &grid.objectives {
            write!(buf, ",{}", o[c])?;
        }
        buf.push(b'\n');
        Ok(())
    };
    const BATCH: usize = 1 << 16;
    write_atomic_with(path, |out| {
        writeln!(out, "{}", header.join(","))?;
        let n = grid.metrics.len();
        for start in (0..n).step_by(BATCH) {
            let end = (start + BATCH).min(n);
            let parts: Vec<Vec<u8>> = (start..end)
                .into_par_iter()
                .chunks(4096)
                .map(|cells| {
                    let mut buf = Vec::with_capacity(cells.len() * 400);
                    for c in cells {
                        row(c, &mut buf)?;
                    }
                    Ok(buf)
                })
                .collect::<std::io::Result<_>>()?;
            for p in parts {
                out.write_all(&p)?;
            }
        }
        Ok(())
    })
}

/// The best cell of objective `o`.
pub fn best_cell(grid: &Grid, o: usize) -> usize {
    let v = &grid.objectives[o];
    (0..v.len()).min_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap_or(0)
}

/// Axis values as `{path: value}`.
pub fn point_json(grid: &Grid, x: &[f64]) -> Map<String, Value> {
    grid.axes.iter().zip(x).map(|(a, v)| (a.path.name().to_string(), json!(v))).collect()
}

/// `summary.json` without the refinement (added by the caller).
pub fn summary(scan: &Scan, grid: &Grid, backend: &Backend, notice: Option<&str>) -> Map<String, Value> {
    let mut objectives = Map::new();
    for (o, spec) in scan.objectives.iter().enumerate() {
        let c = best_cell(grid, o);
        let mut m = metrics_json(&grid.metrics[c], &scan.metric_names);
        if !grid.full_run {
            for (n, id, _) in &scan.metric_names.entries {
                if id.needs_full_run() {
                    m.insert(n.clone(), Value::Null);
                }
            }
        }
        objectives.insert(
            spec.objective.name.clone(),
            json!({
                "formula": spec.objective.formula(&scan.metric_names),
                "description": spec.objective.description,
                "best_cell": {
                    "index": c,
                    "x": point_json(grid, &grid.point(c)),
                    "objective": grid.objectives[o][c],
                    "metrics": m,
                },
            }),
        );
    }
    let axes: Vec<Value> = grid
        .axes
        .iter()
        .map(|a| json!({"path": a.path.name(), "min": a.min, "max": a.max, "points": a.points, "spacing": format!("{:?}", a.spacing).to_lowercase()}))
        .collect();
    let timings: Map<String, Value> = grid.timings.iter().map(|(k, v)| (k.to_string(), json!(v))).collect();
    let adapter = backend
        .adapter()
        .map(|a| json!({"name": a.name, "device_type": a.device_type, "backend": a.backend, "driver": a.driver}));
    let mut s = Map::new();
    s.insert("scan".into(), json!(scan.name));
    s.insert("file".into(), json!(scan.path.display().to_string()));
    s.insert("file_sha256".into(), json!(scan.file_sha256));
    s.insert("backend".into(), json!(backend.name()));
    s.insert("backend_detail".into(), json!(backend.describe()));
    s.insert("adapter".into(), adapter.unwrap_or(Value::Null));
    s.insert("notice".into(), notice.map_or(Value::Null, |n| json!(n)));
    s.insert("grid".into(), json!({"shape": grid.shape(), "cells": grid.metrics.len(), "axes": axes}));
    s.insert(
        "simulation".into(),
        json!({
            "integrator": format!("{:?}", scan.settings.integrator).to_lowercase(),
            "dt_s": scan.settings.dt_s,
            "t_end_s": scan.settings.t_end_s,
            "steps": scan.settings.n_steps(),
            "events": format!("{:?}", scan.settings.events).to_lowercase(),
            "early_exit": !grid.full_run,
        }),
    );
    s.insert("timings_s".into(), Value::Object(timings));
    s.insert("objectives".into(), Value::Object(objectives));
    s
}

/// Default output folder `out/<scan name>/`.
pub fn default_out_dir(scan: &Scan) -> PathBuf {
    PathBuf::from("out").join(&scan.name)
}
