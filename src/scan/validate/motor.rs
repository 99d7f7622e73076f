//! `[motor]`: a table curve's points, inline or from a CSV file beside the scan file.

use crate::model::battery::OcvTable;
use std::path::Path;
use std::sync::Arc;

use super::invalid;
use crate::error::Result;
use crate::model::lossmap::{LossMap, parse_map_csv};
use crate::model::params::{MOTORS, MotorKeys, ParamPath, SINGLE_MOTOR, parse_table_csv};
use crate::model::{Design, MotorKind, TorqueTable};

/// Load each table motor's points (a `[motor]` file's, or each `[[motors]]` entry's) into
/// `design.table` (motor 1's into `design.table_b`) and drop the points: the design, cloned
/// per evaluation, needs no copy of them. Points on other kinds are refused.
pub(super) fn load_table(path: &Path, design: &mut Design) -> Result<()> {
    if !design.inputs.has_section("motors[0]") {
        design.table = load_table_of(path, design, &SINGLE_MOTOR)?;
        return Ok(());
    }
    design.table = load_table_of(path, design, &MOTORS[0])?;
    if design.inputs.has_section("motors[1]") {
        design.table_b = load_table_of(path, design, &MOTORS[1])?;
    }
    Ok(())
}

/// The table of the motor of keys `k`, where it is a table motor (its points then cleared).
fn load_table_of(path: &Path, design: &mut Design, k: &MotorKeys) -> Result<Option<Arc<TorqueTable>>> {
    let inv = |m: String| invalid(path, m);
    let i = &design.inputs;
    let (points, file) = (i.points(k.points), i.text(k.table_file));
    let (pk, fk) = (k.points.name(), k.table_file.name());
    let kind = design.motor_kind_of(k);
    if kind != MotorKind::Table {
        if points.is_some() || file.is_some() {
            let kind_key = k.kind.name();
            return Err(inv(format!("{pk}/{fk}: only for {kind_key} = \"table\", not {kind:?}").to_lowercase()));
        }
        return Ok(None);
    }
    let table = match (points, file) {
        (Some(_), Some(f)) => {
            return Err(inv(format!("{fk} = {f:?}: give {pk} or {fk}, not both")));
        }
        (Some(p), None) => {
            if let Some((j, q)) = p.iter().enumerate().find(|(_, q)| q.len() != 2) {
                return Err(inv(format!("{pk}[{j}] = {q:?}: a point is [w_rad_s, torque_nm], two numbers")));
            }
            let pts: Vec<(f64, f64)> = p.iter().map(|q| (q[0], q[1])).collect();
            TorqueTable::new(&pts).map_err(|e| inv(format!("{pk}: {e}")))?
        }
        (None, Some(f)) => {
            let csv = path.parent().unwrap_or(Path::new(".")).join(f);
            let t = crate::io::read_text_limited(&csv, crate::io::MAX_TABLE_FILE_BYTES)?;
            parse_table_csv(&t).map_err(|e| invalid(&csv, format!("{fk}: {e}")))?
        }
        (None, None) => {
            return Err(inv(format!("{pk}: (missing): a table motor needs {pk} or {fk}")));
        }
    };
    design.inputs.clear(k.points);
    Ok(Some(Arc::new(table)))
}

/// Load each motor's efficiency map (`motor.efficiency_map.file`, or each `[[motors]]`
/// entry's; a CSV beside the scan file) into `design.map` (motor 1's into `design.map_b`),
/// for the file's own motor: its nominal peak torque, corner speed and rated power are the
/// map's reference, against which every configuration of a scan reads it scaled.
pub(super) fn load_map(path: &Path, design: &mut Design) -> Result<()> {
    let two = design.inputs.has_section("motors[0]");
    let keys = if two { MOTORS[0] } else { SINGLE_MOTOR };
    let a = read_map(path, design, &keys)?;
    let b = if design.inputs.has_section("motors[1]") { read_map(path, design, &MOTORS[1])? } else { None };
    if a.is_none() && b.is_none() {
        return Ok(());
    }
    // The reference motors: the nominal design's (resolved without the maps, which the
    // resolution checks against the battery limit the same way).
    let mut probe = design.clone();
    probe.map = a.clone().map(Arc::new);
    probe.map_b = b.clone().map(Arc::new);
    let nominal = probe.resolve().map_err(|e| e.in_file(path))?;
    let reference = |mut map: LossMap, k: &MotorKeys, curve: &crate::model::Curve, w_n: f64, p_n: f64| {
        map.ref_torque_nm = curve.peak_torque_nm();
        map.ref_speed_rad_s = w_n;
        map.ref_power_w = p_n;
        match map.check_bounded() {
            Ok(()) => Ok(Arc::new(map)),
            Err(e) => {
                let file = design.inputs.text(k.map_file).unwrap_or_default();
                Err(invalid(&path.parent().unwrap_or(Path::new(".")).join(file), format!("{}: {e}", k.map_file.name())))
            }
        }
    };
    let a = match a {
        Some(map) => Some(reference(map, &keys, &nominal.curve, nominal.energy.corner_speed_rad_s, nominal.p_n_w)?),
        None => None,
    };
    let b = match (b, nominal.second()) {
        (Some(map), Some(m)) => Some(reference(map, &MOTORS[1], &m.curve, m.corner_speed_rad_s, m.p_n_w)?),
        _ => None,
    };
    design.map = a.or(design.map.take());
    design.map_b = b.or(design.map_b.take());
    Ok(())
}

/// The map file of the motor of keys `k`, parsed (its reference motor not set yet).
fn read_map(path: &Path, design: &Design, k: &MotorKeys) -> Result<Option<LossMap>> {
    let Some(file) = design.inputs.text(k.map_file) else {
        return Ok(None);
    };
    let csv = path.parent().unwrap_or(Path::new(".")).join(file);
    let text = crate::io::read_text_limited(&csv, crate::io::MAX_TABLE_FILE_BYTES)?;
    let map = parse_map_csv(&text).map_err(|e| invalid(&csv, format!("{}: {e}", k.map_file.name())))?;
    Ok(Some(map))
}

/// Load the battery's open-circuit voltage table (`battery.ocv.file`, relative to the scan
/// file), where the file names one.
pub(super) fn load_ocv(path: &Path, design: &mut Design) -> Result<()> {
    let Some(file) = design.inputs.text(ParamPath::OcvFile).map(str::to_string) else {
        return Ok(());
    };
    let csv = path.parent().unwrap_or(Path::new(".")).join(&file);
    let text = crate::io::read_text_limited(&csv, crate::io::MAX_TABLE_FILE_BYTES)?;
    let table = OcvTable::parse_csv(&text).map_err(|e| invalid(&csv, format!("battery.ocv.file: {e}")))?;
    design.ocv = Some(Arc::new(table));
    Ok(())
}
