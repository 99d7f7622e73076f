//! Output formats: metrics as JSON (SPEC §9 keys) and atomic file writes.

use std::io::Write;
use std::path::Path;

use serde_json::{Map, Value, json};

use crate::error::{Error, Result};
use crate::metrics::{MetricNames, Metrics};
use crate::model::params::ParamPath;
use crate::scan::{Optimum, Scan};

/// Metrics keyed by their names (SI); unreached events are `null`.
pub fn metrics_json(m: &Metrics, names: &MetricNames) -> Map<String, Value> {
    let mut o = Map::new();
    for (n, id, _) in &names.entries {
        o.insert(n.clone(), m.value(*id).map_or(Value::Null, |x| json!(x)));
    }
    o.insert("vmax_limited_by".into(), json!(m.vmax_limited_by.as_str()));
    o
}

/// Write a file atomically: into a temporary file beside it, flushed and synced, then
/// renamed over the target. An interrupted run leaves the old file (or none), never half.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// [`write_atomic`], streaming: `fill` writes into a buffered temporary file.
pub fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let werr = |e| Error::Write { path: path.to_path_buf(), source: e };
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(werr)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let res = (|| {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        fill(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(werr(e));
    }
    Ok(())
}

/// An optimum as `optimize --json` shapes it (SPEC §9): its metrics at top level and under
/// `metrics`, `x` and `start` keyed by the searched paths, and the search's record.
pub fn optimum_json(scan: &Scan, paths: &[ParamPath], o: &Optimum) -> Map<String, Value> {
    let key = |v: &[f64]| -> Map<String, Value> {
        paths.iter().zip(v).map(|(p, x)| (p.name().to_string(), json!(x))).collect()
    };
    let mut r = metrics_json(&o.metrics, &scan.metric_names);
    r.insert("x".into(), Value::Object(key(&o.x)));
    r.insert("start".into(), Value::Object(key(&o.start)));
    r.insert("objective".into(), json!(o.objective));
    r.insert("iterations".into(), json!(o.iterations));
    r.insert("evaluations".into(), json!(o.evaluations));
    r.insert("termination".into(), json!(o.termination.as_str()));
    r.insert("metrics".into(), Value::Object(metrics_json(&o.metrics, &scan.metric_names)));
    r
}
