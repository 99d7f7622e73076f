//! `[motor]`: a table curve's points, inline or from a CSV file beside the scan file.

use std::path::Path;
use std::sync::Arc;

use super::invalid;
use crate::error::Result;
use crate::model::params::parse_table_csv;
use crate::model::{MotorKind, MotorParams, TorqueTable};

/// Load a table motor's points into `motor.table`; refuse points on other kinds.
pub(super) fn load_table(path: &Path, motor: &mut MotorParams) -> Result<()> {
    let inv = |m: String| invalid(path, m);
    if motor.kind == MotorKind::Table {
        let table = match (&motor.points, &motor.file) {
            (Some(_), Some(f)) => {
                return Err(inv(format!("motor.file = {f:?}: give motor.points or motor.file, not both")));
            }
            (Some(p), None) => {
                if let Some((k, q)) = p.iter().enumerate().find(|(_, q)| q.len() != 2) {
                    return Err(inv(format!(
                        "motor.points[{k}] = {q:?}: a point is [w_rad_s, torque_nm], two numbers"
                    )));
                }
                let pts: Vec<(f64, f64)> = p.iter().map(|q| (q[0], q[1])).collect();
                TorqueTable::new(&pts).map_err(|e| inv(format!("motor.points: {e}")))?
            }
            (None, Some(f)) => {
                let csv = path.parent().unwrap_or(Path::new(".")).join(f);
                let t = crate::io::read_text_limited(&csv, crate::io::MAX_TABLE_FILE_BYTES)?;
                parse_table_csv(&t).map_err(|e| invalid(&csv, format!("motor.file: {e}")))?
            }
            (None, None) => {
                return Err(inv("motor.points: (missing): a table motor needs motor.points or motor.file".into()));
            }
        };
        motor.table = Some(Arc::new(table));
    } else if motor.points.is_some() || motor.file.is_some() {
        return Err(inv(
            format!("motor.points/motor.file: only for motor.kind = \"table\", not {:?}", motor.kind).to_lowercase()
        ));
    }
    Ok(())
}
