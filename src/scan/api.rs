//! What `simulate --json` and `optimize --json` print, as values: one home for the CLI and
//! the Python binding, so that both give the same numbers under the same keys.

use serde::Serialize;

use super::Scan;
use super::refine::Optimum;
use super::summary::{MetricsRecord, OptimumRecord};
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::model::params::ParamPath;
use crate::sim::{StopRule, simulate};

/// The nominal design's metrics: the full-throttle run to `t_end` and each drive cycle.
pub fn nominal_metrics(scan: &Scan) -> Result<Metrics> {
    let cfg = scan.nominal.resolve().map_err(|e| Error::Invalid { path: scan.path.clone(), message: e.to_string() })?;
    let out = simulate(&cfg, &scan.settings, StopRule::RunToEnd);
    Ok(Metrics::new(&cfg, &out).with_cycles(&super::evaluate::cycles_at(scan, &cfg)))
}

/// `simulate --json`: every metric under its SI key, and the scan's name.
pub fn simulate_json(scan: &Scan, m: &Metrics) -> serde_json::Value {
    #[derive(Serialize)]
    struct SimulateJson {
        #[serde(flatten)]
        metrics: MetricsRecord,
        scan: String,
    }
    serde_json::to_value(SimulateJson { metrics: MetricsRecord::new(m, &scan.metric_names), scan: scan.name.clone() })
        .expect("a metrics record serialises")
}

/// Nelder–Mead on objective `objective` from `start` (the file's start where `None`);
/// returns the objective's index and the optimum.
pub fn optimize(scan: &Scan, objective: &str, start: Option<Vec<f64>>) -> Result<(usize, Optimum)> {
    let k = scan.objective_index(objective)?;
    if scan.design_vars.is_empty() {
        return Err(Error::Invalid {
            path: scan.path.clone(),
            message: "design: no design variables to optimise ([[design]])".into(),
        });
    }
    let start = match start {
        Some(s) => {
            scan.check_start(&s)?;
            s
        }
        None => scan.design_vars.iter().map(|d| d.start).collect(),
    };
    Ok((k, super::refine::optimize(scan, k, &start)))
}

/// `optimize --json`: the optimum, its metrics and whether it is feasible.
pub fn optimum_json(scan: &Scan, k: usize, o: &Optimum) -> serde_json::Value {
    let paths: Vec<ParamPath> = scan.design_vars.iter().map(|d| d.path).collect();
    let name = scan.objectives[k].objective.name.clone();
    let rec = OptimumRecord { objective_name: Some(name), ..OptimumRecord::new(scan, &paths, o) }
        .with_feasibility(scan, k, o);
    serde_json::to_value(rec).expect("an optimum record serialises")
}
