//! `[simulation]`: integrator, step, horizon, event targets, and the metric names they give.

use crate::model::params::Num;
use std::path::Path;

use super::cycles::CycleSpec;
use super::{check_finite, check_identifier, invalid};
use crate::error::Result;
use crate::metrics::{Features, MetricNames};
use crate::model::{QUARTER_MILE_M, V100_M_S};
use crate::scan::file::SimulationSection;
use crate::sim::{MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, SimSettings};

pub(super) fn settings(
    path: &Path,
    s: &SimulationSection,
    cycles: &[CycleSpec],
    features: Features,
) -> Result<(SimSettings, MetricNames)> {
    let inv = |m: String| invalid(path, m);
    let dt = check_finite(path, "simulation.dt_s", s.dt_s)?;
    let t_end = check_finite(path, "simulation.t_end_s", s.t_end_s)?;
    if dt <= 0.0 {
        return Err(inv(format!("simulation.dt_s = {}: must be > 0", Num(dt))));
    }
    if t_end <= 0.0 {
        return Err(inv(format!("simulation.t_end_s = {}: must be > 0", Num(t_end))));
    }
    if t_end / dt > 1e8 {
        return Err(inv(format!(
            "simulation.t_end_s = {t_end}: {:.0} steps of dt {dt} s is more than 1e8",
            t_end / dt
        )));
    }
    if s.speed_targets.len() > MAX_SPEED_TARGETS - 3 {
        return Err(inv(format!(
            "simulation.speed_targets: {} given, at most {} besides t100",
            s.speed_targets.len(),
            MAX_SPEED_TARGETS - 3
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
            return Err(inv(format!("simulation.speed_targets.{}.speed_m_s = {}: must be > 0", t.name, Num(v))));
        }
        speed_targets.push(v);
    }
    let mut distance_targets = vec![QUARTER_MILE_M];
    for t in &s.distance_targets {
        let d = check_finite(path, &format!("simulation.distance_targets.{}.distance_m", t.name), t.distance_m)?;
        if d <= 0.0 {
            return Err(inv(format!("simulation.distance_targets.{}.distance_m = {}: must be > 0", t.name, Num(d))));
        }
        distance_targets.push(d);
    }
    // The elasticity's 80 and 120 km/h, after the file's targets, where the file asks for it.
    let elasticity = s.elasticity.then_some((speed_targets.len(), speed_targets.len() + 1));
    if s.elasticity {
        speed_targets.extend([80.0 / 3.6, 120.0 / 3.6]);
    }
    let settings = SimSettings {
        integrator: s.integrator,
        dt_s: dt,
        t_end_s: t_end,
        events: s.events,
        speed_targets_m_s: speed_targets,
        distance_targets_m: distance_targets,
    };
    if settings.n_steps() == 0 {
        return Err(inv(format!(
            "simulation.dt_s = {}: more than twice t_end_s = {}; not one step would run",
            Num(dt),
            Num(t_end)
        )));
    }
    let speed_names: Vec<String> = s.speed_targets.iter().map(|t| t.name.clone()).collect();
    let dist_names: Vec<(String, Option<String>)> =
        s.distance_targets.iter().map(|t| (t.name.clone(), t.speed_name.clone())).collect();
    let cycle_names: Vec<String> = cycles.iter().map(|c| c.name.clone()).collect();
    let metric_names = MetricNames::new(&speed_names, &dist_names, &cycle_names, &Features { elasticity, ..features });
    let mut seen = std::collections::HashSet::new();
    for n in metric_names.names() {
        check_identifier(path, "simulation: metric name", n)?;
        if !seen.insert(n) || n == "vmax_limited_by" {
            return Err(inv(format!("simulation: metric name {n:?} is used twice")));
        }
    }
    Ok((settings, metric_names))
}
