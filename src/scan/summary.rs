//! The typed result of a scan: what `summary.json` holds, what `report.md` and the CLI's
//! human summary are written from. The evaluate and refine stages fill it
//! ([`ScanSummary::new`]); the outputs stage adds its files and timings through fields.
//!
//! JSON objects are written with their keys sorted (the document goes through
//! `serde_json::Value`, whose maps are ordered), so field order in these structs does not
//! matter to readers, and the bytes do not depend on it.

use std::collections::BTreeMap;

use serde::Serialize;

use super::refine::{Optimum, Refinement};
use super::stream::Results;
use super::{Axis, Scan};
use crate::metrics::{MetricId, MetricNames, Metrics};
use crate::model::params::ParamPath;
use crate::sim::select::Backend;

/// A metric's value in JSON: a number, `null` for "not reached" (or not simulated), and —
/// never confused with that — a non-finite number as the string `"NaN"`, `"inf"` or
/// `"-inf"` (JSON has no such numbers; validation is meant to make them impossible).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricValue(pub Option<f64>);

impl Serialize for MetricValue {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self.0 {
            None => s.serialize_none(),
            Some(x) if x.is_finite() => s.serialize_f64(x),
            Some(x) => s.serialize_str(&x.to_string()),
        }
    }
}

/// Every metric of one configuration, by name (SI); unreached events are `null`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricsRecord {
    #[serde(flatten)]
    pub values: BTreeMap<String, MetricValue>,
    pub vmax_limited_by: &'static str,
}

impl MetricsRecord {
    pub fn new(m: &Metrics, names: &MetricNames) -> Self {
        MetricsRecord {
            values: names.entries.iter().map(|(n, id, _)| (n.clone(), MetricValue(m.value(*id)))).collect(),
            vmax_limited_by: m.vmax_limited_by.as_str(),
        }
    }
}

/// Axis values keyed by their paths.
pub type Point = BTreeMap<String, f64>;

fn point(paths: &[ParamPath], x: &[f64]) -> Point {
    paths.iter().zip(x).map(|(p, v)| (p.name().to_string(), *v)).collect()
}

/// One Nelder–Mead search: its metrics at top level and under `metrics`, `x` and `start`
/// keyed by the searched paths, and the search's record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptimumRecord {
    #[serde(flatten)]
    pub top: MetricsRecord,
    pub x: Point,
    pub start: Point,
    pub objective: f64,
    pub iterations: usize,
    pub evaluations: usize,
    pub termination: &'static str,
    pub metrics: MetricsRecord,
    /// The grid cell a refinement search started from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_cell: Option<usize>,
    /// Variables at a bound of the search box, `"min"` or `"max"` (absent when none): the
    /// optimum may lie beyond the box.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub on_bound: BTreeMap<String, &'static str>,
    /// Whether every constraint term of the objective holds at the optimum.
    pub feasible: bool,
    /// The objective's name (`optimize --json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objective_name: Option<String>,
}

impl OptimumRecord {
    pub fn new(scan: &Scan, paths: &[ParamPath], o: &Optimum) -> Self {
        let m = MetricsRecord::new(&o.metrics, &scan.metric_names);
        OptimumRecord {
            top: m.clone(),
            x: point(paths, &o.x),
            start: point(paths, &o.start),
            objective: o.objective,
            iterations: o.iterations,
            evaluations: o.evaluations,
            termination: o.termination.as_str(),
            metrics: m,
            start_cell: None,
            on_bound: o.on_bound.iter().map(|(j, b)| (paths[*j].name().to_string(), *b)).collect(),
            feasible: true,
            objective_name: None,
        }
    }

    /// With the feasibility of objective `o` at the optimum.
    pub fn with_feasibility(mut self, scan: &Scan, objective: usize, opt: &Optimum) -> Self {
        self.feasible = scan.objectives[objective].objective.feasible(&opt.metrics, &scan.settings);
        self
    }
}

/// The best grid cell of an objective.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BestCell {
    pub index: usize,
    pub x: Point,
    pub objective: f64,
    /// Metrics of the cell; `null` for those not simulated (early exit).
    pub metrics: MetricsRecord,
}

/// One objective's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectiveRecord {
    pub formula: String,
    pub description: String,
    pub best_cell: BestCell,
    pub cells_reaching_all_events: usize,
    /// Every refinement search (absent when not refined).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub starts: Option<Vec<OptimumRecord>>,
    /// The best refined optimum (absent when not refined).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best: Option<OptimumRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisRecord {
    pub path: &'static str,
    pub min: f64,
    pub max: f64,
    pub points: usize,
    pub spacing: &'static str,
}

impl AxisRecord {
    fn new(a: &Axis) -> Self {
        AxisRecord {
            path: a.path.name(),
            min: a.min,
            max: a.max,
            points: a.points,
            spacing: match a.spacing {
                super::Spacing::Linear => "linear",
                super::Spacing::Log => "log",
            },
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GridRecord {
    pub shape: Vec<usize>,
    pub cells: usize,
    pub axes: Vec<AxisRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationRecord {
    pub integrator: &'static str,
    pub dt_s: f64,
    pub t_end_s: f64,
    pub steps: u32,
    pub events: &'static str,
    /// Whether cells stopped once every event was reached.
    pub early_exit: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdapterRecord {
    pub name: String,
    pub device_type: String,
    pub backend: String,
    pub driver: String,
}

/// Wall times of the stages [s].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Timings {
    pub setup: f64,
    pub simulate: f64,
    pub cycles: f64,
    pub metrics_objectives: f64,
    pub write_csv: f64,
    pub refine: f64,
    pub images: f64,
    pub total: f64,
}

impl Timings {
    /// `(name, seconds)` in name order, as summary.json lists them.
    pub fn entries(&self) -> Vec<(&'static str, f64)> {
        let mut e = vec![
            ("setup", self.setup),
            ("simulate", self.simulate),
            ("cycles", self.cycles),
            ("metrics_objectives", self.metrics_objectives),
            ("write_csv", self.write_csv),
            ("refine", self.refine),
            ("images", self.images),
            ("total", self.total),
        ];
        e.sort_by(|a, b| a.0.cmp(b.0));
        e
    }
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanSummary {
    pub scan: String,
    pub file: String,
    pub file_sha256: String,
    /// The `--set` overrides applied on top of the file, in order.
    pub overrides: Vec<String>,
    pub backend: &'static str,
    pub backend_detail: String,
    pub adapter: Option<AdapterRecord>,
    pub notice: Option<String>,
    /// The nominal design's plausibility warnings (inputs far outside production cars).
    pub warnings: Vec<String>,
    pub grid: GridRecord,
    pub simulation: SimulationRecord,
    pub timings_s: Timings,
    pub objectives: BTreeMap<String, ObjectiveRecord>,
    /// Image files written (outputs stage).
    pub images: Vec<String>,
    /// Pareto CSV files written (outputs stage).
    pub pareto: Vec<String>,
    /// Metrics constant over the grid, as `name = value` (not drawn).
    pub constant_metrics: Vec<String>,
    /// Multi-speed cars: what the gearbox buys against the best single ratio, per refined
    /// objective (absent for a single-speed car).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub gearbox_gain: Vec<GearboxGain>,
}

/// One objective's refined gearbox optimum against the best single ratio of the same car
/// (one gear, no extra gear mass, no shift). Deltas are gearbox minus single ratio, SI.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GearboxGain {
    pub objective: String,
    pub gear_ratios: Vec<f64>,
    pub objective_value: f64,
    pub single_ratio: f64,
    /// The single ratio was searched over this range (every ratio bound of the scan).
    pub single_ratio_range: [f64; 2],
    pub single_ratio_objective: f64,
    /// `(metric, gearbox value, single-ratio value)` for t100, top speed and each cycle's
    /// consumption.
    pub compared: Vec<(String, MetricValue, MetricValue)>,
}

impl GearboxGain {
    pub fn new(scan: &Scan, refs: &[Refinement], single: &[crate::scan::refine::SingleRatio]) -> Vec<GearboxGain> {
        single
            .iter()
            .filter_map(|sr| {
                let r = refs.iter().find(|r| r.objective == sr.objective)?;
                let best = r.best();
                let mut compared = Vec::new();
                for (name, id, _) in &scan.metric_names.entries {
                    let keep = matches!(id, MetricId::SpeedTime(0) | MetricId::Vmax | MetricId::DistanceTime(0))
                        || matches!(id, MetricId::Cycle(_, crate::metrics::CycleQuantity::Consumption));
                    if keep {
                        compared.push((
                            name.clone(),
                            MetricValue(best.metrics.value(*id)),
                            MetricValue(sr.optimum.metrics.value(*id)),
                        ));
                    }
                }
                let paths: Vec<ParamPath> = scan.grid.as_ref().map(|g| g.paths()).unwrap_or_default();
                let mut ratios = scan.nominal.gear_ratios().map(<[f64]>::to_vec).unwrap_or_default();
                for (p, x) in paths.iter().zip(&best.x) {
                    if let Some(k) = p.gear_index()
                        && let Some(slot) = ratios.get_mut(k)
                    {
                        *slot = *x;
                    }
                }
                Some(GearboxGain {
                    objective: scan.objectives[sr.objective].objective.name.clone(),
                    gear_ratios: ratios,
                    objective_value: best.objective,
                    single_ratio: sr.optimum.x[0],
                    single_ratio_range: [sr.range.0, sr.range.1],
                    single_ratio_objective: sr.optimum.objective,
                    compared,
                })
            })
            .collect()
    }
}

/// Everything a [`ScanSummary`] is made of: the evaluated grid and its refinement, the run,
/// and what the outputs stage wrote.
pub struct SummaryParts<'a> {
    pub scan: &'a Scan,
    pub grid: &'a Results,
    pub refs: &'a [Refinement],
    pub backend: &'a Backend,
    pub notice: Option<&'a str>,
    /// Image files written.
    pub images: Vec<String>,
    /// Pareto CSV files written.
    pub pareto: Vec<String>,
    /// Metrics constant over the grid, as `name = value`.
    pub constant_metrics: Vec<String>,
    pub gearbox_gain: Vec<GearboxGain>,
    /// The outputs stage's wall times [s]: writing the grid, refining, the images, and the
    /// whole command up to the summary.
    pub write_csv_s: f64,
    pub refine_s: f64,
    pub images_s: f64,
    pub total_s: f64,
}

impl ScanSummary {
    /// The complete summary, in one step.
    pub fn new(p: SummaryParts<'_>) -> Self {
        let SummaryParts { scan, grid, refs, backend, notice, .. } = p;
        let paths: Vec<ParamPath> = grid.axes.iter().map(|a| a.path).collect();
        let mut objectives = BTreeMap::new();
        for (o, spec) in scan.objectives.iter().enumerate() {
            let stats = &grid.stats.objectives[o];
            let (c, value, best_metrics) = match &stats.best {
                Some(b) => (b.cell, b.value, b.metrics.clone()),
                None => (0, f64::NAN, crate::metrics::Metrics::blank()),
            };
            let mut metrics = MetricsRecord::new(&best_metrics, &scan.metric_names);
            if !grid.full_run {
                for (n, id, _) in &scan.metric_names.entries {
                    if id.needs_full_run() {
                        metrics.values.insert(n.clone(), MetricValue(None));
                    }
                }
            }
            let r = refs.iter().find(|r| r.objective == o);
            let starts = r.map(|r| {
                r.optima
                    .iter()
                    .zip(&r.starts)
                    .map(|(p, c)| {
                        OptimumRecord { start_cell: Some(*c), ..OptimumRecord::new(scan, &paths, p) }
                            .with_feasibility(scan, o, p)
                    })
                    .collect()
            });
            objectives.insert(
                spec.objective.name.clone(),
                ObjectiveRecord {
                    formula: spec.objective.formula(&scan.metric_names),
                    description: spec.objective.description.clone(),
                    best_cell: BestCell { index: c, x: point(&paths, &grid.point(c)), objective: value, metrics },
                    cells_reaching_all_events: stats.reaching,
                    starts,
                    best: r.map(|r| OptimumRecord::new(scan, &paths, r.best()).with_feasibility(scan, o, r.best())),
                },
            );
        }
        let s = &scan.settings;
        ScanSummary {
            scan: scan.name.clone(),
            file: scan.path.display().to_string(),
            file_sha256: scan.file_sha256.clone(),
            overrides: scan.overrides.clone(),
            backend: backend.name(),
            backend_detail: backend.describe(),
            adapter: backend.adapter().map(|a| AdapterRecord {
                name: a.name.clone(),
                device_type: a.device_type.clone(),
                backend: a.backend.clone(),
                driver: a.driver.clone(),
            }),
            notice: notice.map(str::to_string),
            warnings: scan.warnings.clone(),
            gearbox_gain: p.gearbox_gain,
            grid: GridRecord {
                shape: grid.shape(),
                cells: grid.cells(),
                axes: grid.axes.iter().map(AxisRecord::new).collect(),
            },
            simulation: SimulationRecord {
                integrator: match s.integrator {
                    crate::sim::Integrator::Euler => "euler",
                    crate::sim::Integrator::Rk4 => "rk4",
                },
                dt_s: s.dt_s,
                t_end_s: s.t_end_s,
                steps: s.n_steps(),
                events: match s.events {
                    crate::sim::EventMode::Interpolate => "interpolate",
                    crate::sim::EventMode::Sample => "sample",
                },
                early_exit: !grid.full_run,
            },
            timings_s: Timings {
                setup: grid.timings.setup,
                simulate: grid.timings.simulate,
                cycles: grid.timings.cycles,
                metrics_objectives: grid.timings.metrics_objectives,
                write_csv: p.write_csv_s,
                refine: p.refine_s,
                images: p.images_s,
                total: p.total_s,
            },
            objectives,
            images: p.images,
            pareto: p.pareto,
            constant_metrics: p.constant_metrics,
        }
    }

    /// The JSON text of `summary.json` (pretty, keys sorted).
    pub fn to_json(&self) -> String {
        let v = serde_json::to_value(self).expect("a summary serialises");
        serde_json::to_string_pretty(&v).expect("a JSON value prints")
    }
}

/// The metrics an optimum is read by: those its objective's terms name, then t100 and each
/// cycle's consumption and range where the scan has them, each as `name value unit`
/// (speeds in km/h, powers in kW; `not reached` where there is none).
pub fn key_metrics(
    scan: &Scan,
    obj: &crate::objective::Objective,
    value: impl Fn(MetricId) -> Option<f64>,
) -> Vec<String> {
    let names = &scan.metric_names;
    let mut ids: Vec<MetricId> = obj.terms.iter().map(|t| t.metric).collect();
    ids.push(MetricId::SpeedTime(0));
    for (n, id, _) in &names.entries {
        if let MetricId::Cycle(_, crate::metrics::CycleQuantity::Consumption | crate::metrics::CycleQuantity::Range) =
            id
            && !n.is_empty()
        {
            ids.push(*id);
        }
    }
    let mut seen = Vec::new();
    ids.retain(|id| {
        let new = !seen.contains(id);
        seen.push(*id);
        new
    });
    ids.iter()
        .map(|&id| {
            let n = names.name_of(id);
            match value(id) {
                None => format!("{n} not reached"),
                Some(x) => format!("{n} {}", with_unit(n, x)),
            }
        })
        .collect()
}

/// A metric's value with the unit its name ends in.
fn with_unit(name: &str, x: f64) -> String {
    match crate::metrics::unit_of_name(name) {
        Some((f, d, u)) => format!("{:.d$} {u}", x * f),
        None => format!("{x:.4}"),
    }
}
