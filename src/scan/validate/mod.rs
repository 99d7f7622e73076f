//! Stage 2, validate: a raw [`ScanFile`] into a [`Scan`]. One function per section, each in
//! its own module, called in the order below; every error names the file, the key and the
//! value. Names (design variables, metrics, objectives) are resolved to typed ids here,
//! once.

pub mod cycles;
mod design;
pub(crate) mod grid;
mod motor;
mod objectives;
mod simulation;

use crate::model::params::Num;
use std::path::Path;

use super::{Scan, ScanFile};
use crate::error::{Error, Result};
use crate::metrics::{CycleQuantity, MetricId};
use crate::model::Design;
use crate::model::params::ParamPath;

pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Error {
    Error::Invalid { path: path.to_path_buf(), message: message.into() }
}

pub(crate) fn check_finite(path: &Path, key: &str, v: f64) -> Result<f64> {
    if v.is_finite() { Ok(v) } else { Err(invalid(path, format!("{key} = {}: must be a finite number", Num(v)))) }
}

/// Validate every section of `raw` (`text` is the file's text, hashed for provenance;
/// `sets` the overrides applied to it, recorded).
pub fn scan(path: &Path, raw: ScanFile, text: &str, sets: &[String]) -> Result<Scan> {
    let (scan, files_read) = crate::io::recording_reads(|| scan_inner(path, raw, text, sets));
    let mut scan = scan?;
    scan.files_read = files_read;
    Ok(scan)
}

fn scan_inner(path: &Path, mut raw: ScanFile, text: &str, sets: &[String]) -> Result<Scan> {
    name(path, &raw.name)?;
    motor::load_table(path, &mut raw.physical)?;
    // The OCV table before the maps: a map's reference motor is resolved with the battery
    // it runs on (a circuit may take its voltage from the table).
    motor::load_ocv(path, &mut raw.physical)?;
    motor::load_map(path, &mut raw.physical)?;
    let nominal = raw.physical.clone();
    let warnings = crate::model::plausible::warnings(&nominal.resolve().map_err(|e| e.in_file(path))?);
    let cycles = cycles::cycles(path, &raw.cycles)?;
    // The battery-limit metric exists where the file, an axis or a design variable gives the
    // limit (files without one keep their columns).
    let given = |p: ParamPath| {
        nominal.get(p).is_some()
            || raw.design.iter().any(|d| d.path == p.name())
            || raw.scan.as_ref().is_some_and(|g| g.axes.iter().any(|a| a.path == p.name()))
    };
    let battery_limit = given(ParamPath::BatteryDischargeMax);
    let (settings, metric_names) = simulation::settings(
        path,
        &raw.simulation,
        &cycles,
        crate::metrics::Features {
            gears: nominal.gear_ratios().map_or(1, |r| r.len()),
            battery_limit,
            continuous_rating: given(ParamPath::ContinuousPowerKw),
            circuit: given(ParamPath::BatteryNominalVoltage) || nominal.ocv.is_some(),
            motors: (0..crate::model::params::MAX_MOTORS)
                .filter(|&k| nominal.inputs.has_section(crate::model::registry::motor_section(k)))
                .count()
                .max(1),
            two_motor_gears: nominal.resolve().is_ok_and(|c| c.has_two_motor_gearbox()),
            elasticity: None,
        },
    )?;
    let design_vars = design::variables(path, &raw.design, &nominal)?;
    let objectives = objectives::objectives(path, &raw.objectives, &metric_names)?;
    if nominal.get(ParamPath::BatteryUsable).is_none() {
        for o in &objectives {
            if let Some(t) = o.objective.terms.iter().find(|t| {
                matches!(
                    t.metric,
                    MetricId::Cycle(_, CycleQuantity::Range | CycleQuantity::RangeEstimate)
                        | MetricId::EpaLabelRange { .. }
                )
            }) {
                return Err(invalid(
                    path,
                    format!(
                        "objectives.{}: uses {}, but the file gives no battery.usable_kwh to compute a range from",
                        o.objective.name,
                        metric_names.name_of(t.metric)
                    ),
                ));
            }
        }
    }
    let optimizer = design::optimizer(path, raw.optimizer.as_ref())?;
    let grid = match &raw.scan {
        None => None,
        Some(g) => Some(grid::validate(path, g, &nominal, &metric_names, &objectives)?),
    };
    let file_sha256 = crate::io::sha256_hex(text.as_bytes());
    Ok(Scan {
        path: path.to_path_buf(),
        name: raw.name.clone(),
        description: raw.description.clone(),
        file_sha256,
        overrides: sets.to_vec(),
        nominal,
        settings,
        metric_names,
        cycles,
        design_vars,
        objectives,
        optimizer,
        grid,
        defaults_applied: raw.defaults_applied,
        warnings,
        files_read: Vec::new(),
    })
}

/// Longest name of a scan, an objective or a metric.
pub const MAX_NAME_LEN: usize = 64;

/// A name for messages: quoted and escaped, long ones cut.
pub(crate) fn show(name: &str) -> String {
    if name.chars().count() > 40 {
        format!("{:?}… ({} characters)", name.chars().take(40).collect::<String>(), name.chars().count())
    } else {
        format!("{name:?}")
    }
}

/// Objective and metric names become grid.csv columns, JSON keys and file names
/// (`heatmap_<name>.png`): 1 to 64 ASCII letters, digits and `_`.
pub(crate) fn check_identifier(path: &Path, key: &str, name: &str) -> Result<()> {
    let ok =
        !name.is_empty() && name.len() <= MAX_NAME_LEN && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(invalid(
            path,
            format!("{key} = {}: a name must be 1 to {MAX_NAME_LEN} ASCII letters, digits and _", show(name)),
        ))
    }
}

/// `name`: it names the default output folder `out/<name>/`: 1 to 64 ASCII letters,
/// digits, `_`, `-` and `.`, not starting with `.` or `-`.
fn name(path: &Path, name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        && !name.starts_with(['.', '-']);
    if !ok {
        return Err(invalid(
            path,
            format!(
                "name = {}: must be 1 to {MAX_NAME_LEN} ASCII letters, digits, _, - and . (not starting with . or -); it names the output folder",
                show(name)
            ),
        ));
    }
    Ok(())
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
        if name.starts_with("traction.") && !nominal.has_traction() {
            return Err(invalid(path, format!("{name}: varied, but the file has no [traction] section")));
        }
        // A gear's element needs its gearbox's list, and a single ratio no list beside it
        // (`vehicle.*` for a `[motor]` file, `motors[k].*` for an entry).
        if let Some((list, k)) = p.list_element() {
            let ratios = nominal.inputs.list(list);
            if ratios.is_none_or(|r| k >= r.len()) {
                let has = ratios.map_or(format!("no {}", list.name()), |r| format!("{} gear ratios", r.len()));
                return Err(invalid(
                    path,
                    format!("{name}: varied, but the file gives {has}, so there is no index {k}"),
                ));
            }
        }
        use crate::model::params::MotorKey;
        let lists = std::iter::once((ParamPath::GearRatio, ParamPath::GearRatios)).chain(
            (0..crate::model::params::MAX_MOTORS)
                .map(|k| (ParamPath::motor(k, MotorKey::GearRatio), ParamPath::motor(k, MotorKey::GearRatios))),
        );
        if let Some((_, list)) = lists.clone().find(|(one, list)| one == p && nominal.inputs.list(*list).is_some()) {
            return Err(invalid(
                path,
                format!("{name}: varied, but the file gives {}; vary {}[0] and so on", list.name(), list.name()),
            ));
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
                .map(|(j, (p, lo, hi))| format!("{} = {}", p.name(), Num(if corner >> j & 1 == 1 { *hi } else { *lo })))
                .collect();
            return Err(invalid(path, format!("at the corner {} of the design box: {e}", at.join(", ")))
                .keyed(e.key.to_string(), Some(e.value.clone())));
        }
    }
    Ok(())
}
