//! `[motor]`: a table curve's points, inline or from a CSV file beside the scan file.

use crate::model::battery::OcvTable;
use std::path::Path;
use std::sync::Arc;

use super::invalid;
use crate::error::Result;
use crate::model::lossmap::{LossMap, parse_map_csv};
use crate::model::params::{MOTORS, MotorKeys, ParamPath, SINGLE_MOTOR, parse_table_csv};
use crate::model::registry::motor_section;
use crate::model::{Design, MotorKind, TorqueTable};

/// Load each table motor's points (a `[motor]` file's, or each `[[motors]]` entry's) into
/// `design.tables` and drop the points: the design, cloned per evaluation, needs no copy of
/// them. Points on other kinds are refused.
pub(super) fn load_table(path: &Path, design: &mut Design) -> Result<()> {
    for k in motor_keys_of(design) {
        design.tables[k.index] = load_table_of(path, design, &k)?;
    }
    Ok(())
}

/// The keys of every motor of the design: a `[motor]` file's one, or each `[[motors]]`
/// entry's.
fn motor_keys_of(design: &Design) -> Vec<MotorKeys> {
    if !design.inputs.has_section(motor_section(0)) {
        return vec![SINGLE_MOTOR];
    }
    MOTORS.iter().copied().filter(|k| design.inputs.has_section(motor_section(k.index))).collect()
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
/// entry's; a CSV beside the scan file) into `design.maps`,
/// for the file's own motor: its nominal peak torque, corner speed and rated power are the
/// map's reference, against which every configuration of a scan reads it scaled.
pub(super) fn load_map(path: &Path, design: &mut Design) -> Result<()> {
    let motors = motor_keys_of(design);
    let mut read = Vec::with_capacity(motors.len());
    for k in &motors {
        read.push(read_map(path, design, k)?);
    }
    if read.iter().all(Option::is_none) {
        return Ok(());
    }
    // The reference motors: the nominal design's (resolved with the maps unscaled, which
    // the resolution checks against the battery limit the same way).
    let mut probe = design.clone();
    for (k, m) in motors.iter().zip(&read) {
        probe.maps[k.index] = m.clone().map(Arc::new);
    }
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
    for (k, map) in motors.iter().zip(read) {
        // Motor 0's reference is the car's own motor; motor 1's the second motor's.
        let scaled = match (map, k.index) {
            (Some(map), 0) => {
                Some(reference(map, k, &nominal.curve, nominal.energy.corner_speed_rad_s, nominal.p_n_w)?)
            }
            (Some(map), _) => match nominal.second() {
                Some(m) => Some(reference(map, k, &m.curve, m.corner_speed_rad_s, m.p_n_w)?),
                None => None,
            },
            (None, _) => None,
        };
        if scaled.is_some() {
            design.maps[k.index] = scaled;
        }
    }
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
