//! A validated scan: the resolved stage of the two-stage configuration. [`Scan::load`]
//! reads a scan file ([`file`]), applies `--set`s, checks every value, resolves names
//! (design variables, metrics, objectives) to typed ids once, and offers the evaluations
//! the optimiser and the grid scans need.

pub mod file;
pub mod grid;
pub mod output;
pub mod pareto;
pub mod run;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::metrics::{MetricId, MetricNames, Metrics};
use crate::model::params::{ParamPath, parse_table_csv};
use crate::model::{Design, MotorKind, QUARTER_MILE_M, TorqueTable, V100_M_S};
use crate::objective::{Objective, Term, TermKind};
use crate::optimize::{NelderMead, Termination, bounded, clamp_into};
use crate::sim::{MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, SimSettings, StopRule, simulate};
pub use file::{ScanFile, Spacing};

/// A design variable: a numeric key with bounds and a start.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignVar {
    pub path: ParamPath,
    pub min: f64,
    pub max: f64,
    pub start: f64,
}

/// An objective with its plotting options.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectiveSpec {
    pub objective: Objective,
    pub log_color: bool,
}

/// One grid axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub path: ParamPath,
    pub min: f64,
    pub max: f64,
    pub points: usize,
    pub spacing: Spacing,
}

impl Axis {
    pub fn values(&self) -> Vec<f64> {
        let n = self.points;
        (0..n)
            .map(|j| {
                let f = if n == 1 { 0.0 } else { j as f64 / (n - 1) as f64 };
                match self.spacing {
                    Spacing::Linear => self.min + f * (self.max - self.min),
                    Spacing::Log => (self.min.ln() + f * (self.max.ln() - self.min.ln())).exp(),
                }
            })
            .collect()
    }
}

/// Iso-lines to draw on heatmaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    pub metric: MetricId,
    pub values: Vec<f64>,
    pub label: String,
    pub label_scale: f64,
}

/// A pair of competing metrics; `true` marks one to maximise.
#[derive(Debug, Clone, PartialEq)]
pub struct ParetoPair {
    pub a: (MetricId, bool),
    pub b: (MetricId, bool),
}

/// The grid part of a scan file.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    pub axes: Vec<Axis>,
    pub starts: usize,
    /// Indices into `Scan::objectives` to refine with Nelder–Mead.
    pub refine: Vec<usize>,
    pub contours: Vec<Contour>,
    pub pareto: Vec<ParetoPair>,
    pub reference_points: Vec<file::ReferencePoint>,
}

/// Result of one Nelder–Mead search over the design variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimum {
    pub start: Vec<f64>,
    pub x: Vec<f64>,
    pub objective: f64,
    pub metrics: Metrics,
    pub iterations: usize,
    pub evaluations: usize,
    pub termination: Termination,
    pub path: Vec<Vec<f64>>,
}

/// A validated, resolved scan.
#[derive(Debug, Clone)]
pub struct Scan {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    /// SHA-256 of the file's text.
    pub file_sha256: String,
    pub nominal: Design,
    pub settings: SimSettings,
    pub metric_names: MetricNames,
    pub design_vars: Vec<DesignVar>,
    pub objectives: Vec<ObjectiveSpec>,
    pub optimizer: NelderMead,
    pub grid: Option<GridSpec>,
    pub raw: ScanFile,
}

fn invalid(path: &Path, message: impl Into<String>) -> Error {
    Error::Invalid { path: path.to_path_buf(), message: message.into() }
}

fn check_finite(path: &Path, key: &str, v: f64) -> Result<f64> {
    if v.is_finite() { Ok(v) } else { Err(invalid(path, format!("{key} = {v}: must be a finite number"))) }
}

impl Scan {
    /// Load, override and validate a scan file.
    pub fn load(path: &Path, sets: &[String]) -> Result<Scan> {
        let (raw, text) = file::load(path, sets)?;
        Self::from_file(path, raw, &text)
    }

    /// As [`Scan::load`], from text already in memory (`path` names it in errors).
    pub fn from_text(path: &Path, text: &str, sets: &[String]) -> Result<Scan> {
        let (raw, text) = file::parse(path, text.to_string(), sets)?;
        Self::from_file(path, raw, &text)
    }

    fn from_file(path: &Path, mut raw: ScanFile, text: &str) -> Result<Scan> {
        let inv = |m: String| invalid(path, m);
        if raw.name.trim().is_empty() || raw.name.contains(['/', '\\']) || raw.name.contains("..") {
            return Err(inv(format!("name = {:?}: must be a non-empty file-name-safe string", raw.name)));
        }
        // Torque table: inline points or a CSV file next to the scan file.
        if raw.motor.kind == MotorKind::Table {
            let table = match (&raw.motor.points, &raw.motor.file) {
                (Some(_), Some(f)) => {
                    return Err(inv(format!("motor.file = {f:?}: give motor.points or motor.file, not both")));
                }
                (Some(p), None) => {
                    let pts: Vec<(f64, f64)> = p.iter().map(|q| (q[0], q[1])).collect();
                    TorqueTable::new(&pts).map_err(|e| inv(format!("motor.points: {e}")))?
                }
                (None, Some(f)) => {
                    let csv = path.parent().unwrap_or(Path::new(".")).join(f);
                    let t = std::fs::read_to_string(&csv).map_err(|e| Error::Read { path: csv.clone(), source: e })?;
                    parse_table_csv(&t).map_err(|e| invalid(&csv, format!("motor.file: {e}")))?
                }
                (None, None) => {
                    return Err(inv("motor.points: (missing): a table motor needs motor.points or motor.file".into()));
                }
            };
            raw.motor.table = Some(Arc::new(table));
        } else if raw.motor.points.is_some() || raw.motor.file.is_some() {
            return Err(inv(format!(
                "motor.points/motor.file: only for motor.kind = \"table\", not {:?}",
                raw.motor.kind
            )
            .to_lowercase()));
        }
        // The loaded table carries the points; the design needs no copy of them (designs are
        // cloned per evaluation).
        let mut motor = raw.motor.clone();
        motor.points = None;
        let nominal = Design {
            vehicle: raw.vehicle.clone(),
            motor,
            couplings: raw.couplings.clone(),
            traction: raw.traction.clone(),
        };
        nominal.resolve().map_err(|e| inv(e.to_string()))?;

        // Simulation settings.
        let s = &raw.simulation;
        let dt = check_finite(path, "simulation.dt_s", s.dt_s)?;
        let t_end = check_finite(path, "simulation.t_end_s", s.t_end_s)?;
        if dt <= 0.0 {
            return Err(inv(format!("simulation.dt_s = {dt}: must be > 0")));
        }
        if t_end <= 0.0 {
            return Err(inv(format!("simulation.t_end_s = {t_end}: must be > 0")));
        }
        if t_end / dt > 1e8 {
            return Err(inv(format!(
                "simulation.t_end_s = {t_end}: {:.0} steps of dt {dt} s is more than 1e8",
                t_end / dt
            )));
        }
        if s.speed_targets.len() > MAX_SPEED_TARGETS - 1 {
            return Err(inv(format!(
                "simulation.speed_targets: {} given, at most {} besides t100",
                s.speed_targets.len(),
                MAX_SPEED_TARGETS - 1
            )));
        }
        if s.distance_targets.len() > MAX_DISTANCE_TARGETS - 1 {
            return Err(inv(format!(
                "simulation.distance_targets: {} given, at most {} besides the quarter mile",
                s.distance_targets.len(),
                MAX_DISTANCE_TARGETS - 1
            )));
        }
        let mut speed_targets = vec![V100_M_S];
        for t in &s.speed_targets {
            let v = check_finite(path, &format!("simulation.speed_targets.{}.speed_m_s", t.name), t.speed_m_s)?;
            if v <= 0.0 {
                return Err(inv(format!("simulation.speed_targets.{}.speed_m_s = {v}: must be > 0", t.name)));
            }
            speed_targets.push(v);
        }
        let mut distance_targets = vec![QUARTER_MILE_M];
        for t in &s.distance_targets {
            let d = check_finite(path, &format!("simulation.distance_targets.{}.distance_m", t.name), t.distance_m)?;
            if d <= 0.0 {
                return Err(inv(format!("simulation.distance_targets.{}.distance_m = {d}: must be > 0", t.name)));
            }
            distance_targets.push(d);
        }
        let settings = SimSettings {
            integrator: s.integrator,
            dt_s: dt,
            t_end_s: t_end,
            events: s.events,
            speed_targets_m_s: speed_targets,
            distance_targets_m: distance_targets,
        };
        let speed_names: Vec<String> = s.speed_targets.iter().map(|t| t.name.clone()).collect();
        let dist_names: Vec<(String, Option<String>)> =
            s.distance_targets.iter().map(|t| (t.name.clone(), t.speed_name.clone())).collect();
        let metric_names = MetricNames::new(&speed_names, &dist_names);
        {
            let mut seen = std::collections::HashSet::new();
            for n in metric_names.names() {
                if !seen.insert(n) {
                    return Err(inv(format!("simulation: metric name {n:?} is used twice")));
                }
                if n.is_empty() || !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                    return Err(inv(format!("simulation: metric name {n:?} must be letters, digits and _")));
                }
            }
        }

        // Design variables.
        let mut design_vars = Vec::new();
        for (j, d) in raw.design.iter().enumerate() {
            let key = format!("design[{j}]");
            let p = ParamPath::parse(&d.path).ok_or_else(|| {
                inv(format!(
                    "{key}.path = {:?}: not a numeric key; one of {}",
                    d.path,
                    ParamPath::all_names().join(", ")
                ))
            })?;
            let min = check_finite(path, &format!("{key}.min"), d.min)?;
            let max = check_finite(path, &format!("{key}.max"), d.max)?;
            if min >= max {
                return Err(inv(format!("{key} ({}): min = {min} must be < max = {max}", d.path)));
            }
            let start = match d.start.or_else(|| nominal.get(p)) {
                Some(x) => check_finite(path, &format!("{key}.start"), x)?,
                None => {
                    return Err(inv(format!("{key}.start: (missing): {} has no nominal value to start from", d.path)));
                }
            };
            if start < min || start > max {
                return Err(inv(format!("{key}.start = {start}: outside [{min}, {max}] of {}", d.path)));
            }
            if design_vars.iter().any(|v: &DesignVar| v.path == p) {
                return Err(inv(format!("{key}.path = {:?}: listed twice", d.path)));
            }
            design_vars.push(DesignVar { path: p, min, max, start });
        }
        check_paths_usable(path, &nominal, design_vars.iter().map(|d| (d.path, d.min, d.max)))?;

        // Objectives.
        let mut objectives = Vec::new();
        for (name, o) in &raw.objectives {
            if o.terms.is_empty() {
                return Err(inv(format!("objectives.{name}.terms: empty; an objective needs at least one term")));
            }
            let mut terms = Vec::new();
            for (k, t) in o.terms.iter().enumerate() {
                let key = format!("objectives.{name}.terms[{k}]");
                let metric = metric_names.find(&t.metric).ok_or_else(|| {
                    inv(format!(
                        "{key}.metric = {:?}: unknown metric; one of {}",
                        t.metric,
                        metric_names.names().join(", ")
                    ))
                })?;
                let weight = check_finite(path, &format!("{key}.weight"), t.weight)?;
                let kind = match (t.kind, t.target) {
                    (file::TermKindName::Squared, Some(x)) => {
                        TermKind::Squared { target: check_finite(path, &format!("{key}.target"), x)? }
                    }
                    (file::TermKindName::Squared, None) => {
                        return Err(inv(format!("{key}.target: (missing): a squared term needs a target")));
                    }
                    (_, Some(x)) => return Err(inv(format!("{key}.target = {x}: only a squared term takes a target"))),
                    (file::TermKindName::Linear, None) => TermKind::Linear,
                    (file::TermKindName::Maximize, None) => TermKind::Maximize,
                };
                terms.push(Term { metric, kind, weight });
            }
            objectives.push(ObjectiveSpec {
                objective: Objective { name: name.clone(), description: o.description.clone(), terms },
                log_color: o.log_color,
            });
        }

        let mut optimizer = NelderMead::new();
        if let Some(o) = &raw.optimizer {
            let opt = |r: std::result::Result<NelderMead, String>| r.map_err(|e| inv(format!("optimizer: {e}")));
            if let Some(x) = o.tol_x {
                optimizer = opt(optimizer.with_tol_x(x))?;
            }
            if let Some(x) = o.tol_fun {
                optimizer = opt(optimizer.with_tol_fun(x))?;
            }
            if let Some(x) = o.max_iter {
                optimizer = opt(optimizer.with_max_iter(x))?;
            }
            if let Some(x) = o.max_evals {
                optimizer = opt(optimizer.with_max_evals(x))?;
            }
        }

        let grid = match &raw.scan {
            None => None,
            Some(g) => Some(grid::validate(path, g, &nominal, &metric_names, &objectives)?),
        };

        let file_sha256 = Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
        Ok(Scan {
            path: path.to_path_buf(),
            name: raw.name.clone(),
            description: raw.description.clone(),
            file_sha256,
            nominal,
            settings,
            metric_names,
            design_vars,
            objectives,
            optimizer,
            grid,
            raw,
        })
    }

    pub fn objective_index(&self, name: &str) -> Result<usize> {
        self.objectives.iter().position(|o| o.objective.name == name).ok_or_else(|| Error::Argument {
            arg: format!("--objective {name}"),
            message: format!(
                "no such objective in {}; it has: {}",
                self.path.display(),
                self.objectives.iter().map(|o| o.objective.name.as_str()).collect::<Vec<_>>().join(", ")
            ),
        })
    }

    /// The nominal design with `paths[j] = x[j]`.
    pub fn design_at(&self, paths: &[ParamPath], x: &[f64]) -> Design {
        let mut d = self.nominal.clone();
        for (p, v) in paths.iter().zip(x) {
            d.set(*p, *v);
        }
        d
    }

    /// Metrics of the design with `paths = x`; `None` if the design does not resolve.
    pub fn metrics_at(&self, paths: &[ParamPath], x: &[f64], stop: StopRule) -> Option<Metrics> {
        let cfg = self.design_at(paths, x).resolve().ok()?;
        let out = simulate(&cfg, &self.settings, stop);
        Some(Metrics::new(&cfg, &out))
    }

    /// Check a start point given on the command line.
    pub fn check_start(&self, x: &[f64]) -> Result<()> {
        let arg = |m: String| Error::Argument { arg: "--start".into(), message: m };
        if x.len() != self.design_vars.len() {
            return Err(arg(format!(
                "{} values given, the file has {} design variables",
                x.len(),
                self.design_vars.len()
            )));
        }
        for (v, d) in x.iter().zip(&self.design_vars) {
            if !v.is_finite() || *v < d.min || *v > d.max {
                return Err(arg(format!("{} = {v}: outside [{}, {}]", d.path.name(), d.min, d.max)));
            }
        }
        Ok(())
    }

    /// Nelder–Mead over the design variables from `start` (bounded: see
    /// [`crate::optimize::bounded`]).
    pub fn optimize(&self, objective: usize, start: &[f64]) -> Optimum {
        let paths: Vec<ParamPath> = self.design_vars.iter().map(|d| d.path).collect();
        let lo: Vec<f64> = self.design_vars.iter().map(|d| d.min).collect();
        let hi: Vec<f64> = self.design_vars.iter().map(|d| d.max).collect();
        self.optimize_over(objective, &paths, &lo, &hi, start)
    }

    /// Nelder–Mead over any numeric keys within `[lo, hi]` (the grid refinement searches
    /// over the scan's axes, inside the scanned box).
    pub fn optimize_over(
        &self,
        objective: usize,
        paths: &[ParamPath],
        lo: &[f64],
        hi: &[f64],
        start: &[f64],
    ) -> Optimum {
        let obj = &self.objectives[objective].objective;
        let stop = if obj.needs_full_run() { StopRule::RunToEnd } else { StopRule::AllEvents };
        let f = |x: &[f64]| match self.metrics_at(paths, x, stop) {
            Some(m) => obj.value(&m, &self.settings),
            None => 1e12,
        };
        let r = self.optimizer.minimize(bounded(lo, hi, f), start);
        let x = clamp_into(&r.x, lo, hi);
        let metrics = self.metrics_at(paths, &x, StopRule::RunToEnd).expect("a point inside validated bounds resolves");
        Optimum {
            start: start.to_vec(),
            objective: obj.value(&metrics, &self.settings),
            x,
            metrics,
            iterations: r.iterations,
            evaluations: r.evaluations,
            termination: r.termination,
            path: r.path.iter().map(|p| clamp_into(p, lo, hi)).collect(),
        }
    }
}

/// Every numeric key that varies must be one the design uses, and the design must resolve
/// at every corner of the box (all rules are monotone in each key, so corners suffice).
pub(crate) fn check_paths_usable(
    path: &Path,
    nominal: &Design,
    vars: impl Iterator<Item = (ParamPath, f64, f64)>,
) -> Result<()> {
    let vars: Vec<(ParamPath, f64, f64)> = vars.collect();
    for (p, _, _) in &vars {
        let name = p.name();
        if name.starts_with("traction.") && nominal.traction.is_none() {
            return Err(invalid(path, format!("{name}: varied, but the file has no [traction] section")));
        }
    }
    let n = vars.len();
    for corner in 0..(1usize << n) {
        let mut d = nominal.clone();
        for (j, (p, lo, hi)) in vars.iter().enumerate() {
            d.set(*p, if corner >> j & 1 == 1 { *hi } else { *lo });
        }
        if let Err(e) = d.resolve() {
            let at: Vec<String> = vars
                .iter()
                .enumerate()
                .map(|(j, (p, lo, hi))| format!("{} = {}", p.name(), if corner >> j & 1 == 1 { hi } else { lo }))
                .collect();
            return Err(invalid(path, format!("at the corner {} of the design box: {e}", at.join(", "))));
        }
    }
    Ok(())
}
