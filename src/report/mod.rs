//! A whole scan as engineers run it: evaluate the grid, refine from the best cells, write
//! the CSV, the summary, the images and the report.

use std::path::Path;
use std::time::Instant;

use serde_json::{Map, Value, json};

use crate::error::Result;
use crate::scan::Scan;
use crate::scan::output::write_atomic;
use crate::scan::run::{evaluate, summary, write_grid_csv};
use crate::sim::select::Backend;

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
    let t_write = Instant::now();
    write_grid_csv(scan, &grid, &out.join("grid.csv"))?;
    let mut s = summary(scan, &grid, backend, notice);
    if let Some(Value::Object(t)) = s.get_mut("timings_s") {
        t.insert("write_csv".into(), json!(t_write.elapsed().as_secs_f64()));
        t.insert("total".into(), json!(t0.elapsed().as_secs_f64()));
    }
    let text = serde_json::to_string_pretty(&Value::Object(s.clone())).expect("json");
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    Ok(s)
}
