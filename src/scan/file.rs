//! Stage 1, parse: the scan file as written (serde, TOML). [`load`] reads it, applies
//! `--set PATH=VALUE` overrides on the TOML tree, and deserialises with unknown keys
//! rejected. Stage 2 ([`super::validate`]) checks it into a [`super::Scan`].

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::Design;
use crate::model::registry;
use crate::sim::{EventMode, Integrator};

fn default_dt() -> f64 {
    registry::ParamPath::SimDt.default_value().unwrap_or(0.01)
}
fn default_t_end() -> f64 {
    registry::ParamPath::SimTEnd.default_value().unwrap_or(30.0)
}
fn default_weight() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanFile {
    /// Short name; outputs go to `out/<name>/`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The physical sections (`[vehicle]`, `[motor]`, `[couplings]`, `[traction]`,
    /// `[battery]`, `[charger]`), read through the parameter registry by [`parse`].
    #[serde(skip)]
    pub physical: Design,
    // The same sections as written: accepted here, read by the registry.
    #[serde(default)]
    vehicle: Option<toml::Value>,
    #[serde(default)]
    motor: Option<toml::Value>,
    #[serde(default)]
    couplings: Option<toml::Value>,
    #[serde(default)]
    traction: Option<toml::Value>,
    #[serde(default)]
    battery: Option<toml::Value>,
    #[serde(default)]
    charger: Option<toml::Value>,
    /// `[[motors]]` (all-wheel drive), as written or split into its entries.
    #[serde(default)]
    motors: Option<toml::Value>,
    #[serde(default, rename = "motors[0]")]
    motors0: Option<toml::Value>,
    #[serde(default, rename = "motors[1]")]
    motors1: Option<toml::Value>,
    /// Drive cycles to evaluate every configuration on.
    #[serde(default)]
    pub cycles: Vec<CycleSection>,
    #[serde(default)]
    pub simulation: SimulationSection,
    /// Design variables (what `optimize` varies), in order.
    #[serde(default)]
    pub design: Vec<DesignVarSection>,
    #[serde(default)]
    pub objectives: BTreeMap<String, ObjectiveSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer: Option<OptimizerSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan: Option<ScanSection>,
    /// The optional keys the file (with its `--set`s) leaves out, with the value used
    /// ([`defaults_applied`]); filled by [`parse`].
    #[serde(skip)]
    pub defaults_applied: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    #[serde(default = "default_integrator")]
    pub integrator: Integrator,
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    #[serde(default = "default_t_end")]
    pub t_end_s: f64,
    #[serde(default = "default_events")]
    pub events: EventMode,
    /// Extra speed targets, e.g. `{ name = "t_60mph_s", speed_m_s = 26.8224 }`.
    #[serde(default)]
    pub speed_targets: Vec<SpeedTarget>,
    /// Extra distance targets, e.g. `{ name = "t_1km_s", distance_m = 1000, speed_name = "v_1km_m_s" }`.
    #[serde(default)]
    pub distance_targets: Vec<DistanceTarget>,
    /// Also time 80 and 120 km/h for the elasticity `t80_120_s` (two more events per
    /// configuration, and runs that reach 100 km/h but not 120 go on to `t_end`: off by
    /// default).
    #[serde(default)]
    pub elasticity: bool,
}

fn default_integrator() -> Integrator {
    Integrator::Euler
}
fn default_events() -> EventMode {
    EventMode::Interpolate
}

impl Default for SimulationSection {
    fn default() -> Self {
        SimulationSection {
            integrator: Integrator::Euler,
            dt_s: default_dt(),
            t_end_s: default_t_end(),
            events: EventMode::Interpolate,
            speed_targets: vec![],
            distance_targets: vec![],
            elasticity: false,
        }
    }
}

/// `[[cycles]]`: a built-in cycle by `name`, or a CSV `file` (relative to the scan file)
/// named `name`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleSection {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedTarget {
    pub name: String,
    pub speed_m_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistanceTarget {
    pub name: String,
    pub distance_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_name: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignVarSection {
    /// A numeric key, e.g. `vehicle.gear_ratio`.
    pub path: String,
    pub min: f64,
    pub max: f64,
    /// Start of the search; the file's nominal value when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TermKindName {
    Squared,
    Linear,
    Maximize,
    #[serde(rename = "at_least")]
    AtLeast,
    #[serde(rename = "at_most")]
    AtMost,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermSection {
    pub metric: String,
    pub kind: TermKindName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// Bound of an `at_least` / `at_most` constraint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    #[serde(default = "default_weight")]
    pub weight: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectiveSection {
    #[serde(default)]
    pub description: String,
    pub terms: Vec<TermSection>,
    /// Draw this objective's heatmap on a log colour scale.
    #[serde(default)]
    pub log_color: bool,
    /// The heatmap's colour scale `[lo, hi]` (default: from the lowest value to the 95th
    /// percentile, so that a few penalised cells do not wash out the region that matters).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color_range: Option<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerSection {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tol_x: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tol_fun: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_iter: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_evals: Option<usize>,
}

pub use crate::grid::Spacing;

fn default_spacing() -> Spacing {
    Spacing::Linear
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSection {
    pub path: String,
    pub min: f64,
    pub max: f64,
    pub points: usize,
    #[serde(default = "default_spacing")]
    pub spacing: Spacing,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContourSection {
    pub metric: String,
    pub values: Vec<f64>,
    /// Label format, `{}` replaced by the value in display units (default: metric = value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Multiplier from SI to the label's unit (e.g. 0.001 for kW, 3.6 for km/h).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_scale: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferencePoint {
    pub label: String,
    /// Values of the scan axes, in axis order.
    pub x: Vec<f64>,
    /// Draw only on this objective's heatmap (all heatmaps when left out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanSection {
    /// One to six axes over numeric keys.
    pub axes: Vec<AxisSection>,
    /// Scans of more than two axes: the axis pairs (by path) whose 2-D slices through each
    /// objective's best cell are drawn (default: the first two axes).
    #[serde(default)]
    pub views: Vec<Vec<String>>,
    /// Nelder–Mead starts per objective from the best distinct cells (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<usize>,
    /// Which objectives to refine (default: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refine: Option<Vec<String>>,
    #[serde(default)]
    pub contours: Vec<ContourSection>,
    /// Metric pairs that compete (both minimised unless prefixed with `-`, maximised): a
    /// pair `[a, b]`, or `{ pair = [a, b], subject_to = "objective" }` for the front of the
    /// cells that meet that objective's constraints.
    #[serde(default)]
    pub pareto: Vec<ParetoEntry>,
    #[serde(default)]
    pub reference_points: Vec<ReferencePoint>,
    /// Which metrics get a map (heatmap, slice or line plot): a list of metric names, or
    /// "all" for every metric that varies; left out, a default set (see
    /// `MetricId::drawn_by_default`). Objectives always get theirs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub maps: Option<MapsEntry>,
}

/// `scan.maps`: `"all"` or a list of metric names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MapsEntry {
    Word(String),
    List(Vec<String>),
}

/// One `scan.pareto` entry: a pair of metric names, or a pair subject to an objective's
/// constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParetoEntry {
    Pair(Vec<String>),
    Subject(ParetoSubject),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParetoSubject {
    pub pair: Vec<String>,
    pub subject_to: String,
}

impl ParetoEntry {
    pub fn pair(&self) -> &[String] {
        match self {
            ParetoEntry::Pair(p) => p,
            ParetoEntry::Subject(s) => &s.pair,
        }
    }

    pub fn subject_to(&self) -> Option<&str> {
        match self {
            ParetoEntry::Pair(_) => None,
            ParetoEntry::Subject(s) => Some(&s.subject_to),
        }
    }
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

fn parse_error(path: &Path, text: &str, e: &toml::de::Error) -> Error {
    let line = e.span().map(|s| line_of(text, s.start));
    let snippet = e
        .span()
        .and_then(|s| text.lines().nth(line_of(text, s.start) - 1).map(|l| l.trim().to_string()))
        .filter(|l| !l.is_empty())
        .map(|l| format!(" (at `{l}`)"))
        .unwrap_or_default();
    Error::Parse { path: path.to_path_buf(), line, message: format!("{}{snippet}", e.message().trim()) }
}

/// Parse the value of a `--set`: one TOML value (number, bool, quoted string, array, inline
/// table), or a bare word taken as a string (`--set motor.kind=pmsm`). Anything after the
/// value (a second `key = value` on a new line) is an error, never dropped.
fn parse_set_value(raw: &str) -> std::result::Result<toml::Value, String> {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(t) if t.len() == 1 && t.contains_key("v") => Ok(t.into_iter().next().map(|(_, v)| v).expect("one entry")),
        Ok(_) => Err(format!("the value {raw:?} is more than one TOML value")),
        // A bare word is a string (`pmsm`, `235/45R18`); anything else that is not TOML (an
        // unterminated quote, a bracket, a space) is an error, never taken as text.
        Err(_) if is_bare_word(raw) => Ok(toml::Value::String(raw.to_string())),
        Err(_) => Err(format!("the value {raw:?} is not a TOML value (quote a string: --set key='\"text\"')")),
    }
}

/// An error of the `--set` `set` on the file `path`: the file named before the argument, and
/// the set's key and value carried as data.
fn set_error(path: &Path, set: &str, e: Error) -> Error {
    let (key, value) = set.split_once('=').map_or((set, None), |(k, v)| (k, Some(v.trim().to_string())));
    let e = match e {
        Error::Argument { arg, message } => Error::Argument { arg: format!("{}: {arg}", path.display()), message },
        other => other,
    };
    e.keyed(key.trim(), value)
}

/// Whether a `--set` value is a bare word: letters, digits and `_ - . / + :` only.
fn is_bare_word(raw: &str) -> bool {
    // What looks like a number but is not TOML's (99999999999999999999 overflows i64) is
    // a malformed number, not a word.
    let numeric = raw.chars().all(|c| c.is_ascii_digit() || "+-._eE".contains(c));
    !raw.is_empty() && !numeric && raw.chars().all(|c| c.is_alphanumeric() || "_-./+:".contains(c))
}

/// Apply one `PATH=VALUE` to the tree; the path's tables must exist or be creatable.
pub fn apply_set(root: &mut toml::Table, arg: &str) -> Result<()> {
    let bad = |m: &str| Error::Argument { arg: format!("--set {arg}"), message: m.to_string() };
    let (path, raw) = arg.split_once('=').ok_or_else(|| bad("expected PATH=VALUE"))?;
    let path = path.trim();
    let keys: Vec<&str> = path.split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(bad("empty key in PATH"));
    }
    let mut table = &mut *root;
    for k in &keys[..keys.len() - 1] {
        let entry = table.entry(k.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry.as_table_mut().ok_or_else(|| bad(&format!("`{k}` is not a table")))?;
    }
    let value = parse_set_value(raw.trim()).map_err(|m| bad(&m))?;
    let last = keys[keys.len() - 1];
    // The motors of a `[[motors]]` file, whole (`motors=[{...}, {...}]`) or one entry whole
    // (`motors[1]={...}`): the file's entries were split into the sections `motors[k]`, so
    // these replace sections, and the result is checked as a file's `[[motors]]` would be.
    if keys.len() == 1 && (last == "motors" || last.starts_with("motors[")) {
        return set_motors(root, last, value).map_err(|m| bad(&m));
    }
    // `name[k]`: one element of an array the file gives (`vehicle.gear_ratios[1]=9.0`).
    if let Some((name, idx)) = last.strip_suffix(']').and_then(|l| l.split_once('[')) {
        let k: usize = idx.parse().map_err(|_| bad(&format!("`{idx}` is not an index")))?;
        let arr = table
            .get_mut(name)
            .and_then(|v| v.as_array_mut())
            .ok_or_else(|| bad(&format!("`{name}` is not a list in the file, so it has no element {k}")))?;
        let n = arr.len();
        let slot = arr.get_mut(k).ok_or_else(|| bad(&format!("`{name}` has {n} elements, so no index {k}")))?;
        *slot = value;
        return Ok(());
    }
    table.insert(last.to_string(), value);
    // A set of one form of a quantity replaces the file's other forms of it (a tyre size for
    // a wheel diameter, a gearbox for a single ratio): what the set asks for, not a conflict.
    if let Some(p) = registry::ParamPath::find(path) {
        for alt in p.alternatives() {
            remove_path(root, alt.name());
        }
    }
    Ok(())
}

/// `--set motors=[...]` or `--set motors[k]={...}` on a tree whose `[[motors]]` are split
/// into `motors[k]` sections ([`registry::split_motors`]).
fn set_motors(root: &mut toml::Table, key: &str, value: toml::Value) -> std::result::Result<(), String> {
    let entries: Vec<String> = root.keys().filter(|k| k.starts_with("motors[")).cloned().collect();
    let mut list: Vec<toml::Value> =
        (0..entries.len()).filter_map(|k| root.get(&format!("motors[{k}]")).cloned()).collect();
    if key == "motors" {
        list = match value {
            toml::Value::Array(a) => a,
            other => {
                return Err(format!(
                    "invalid type: {}, expected an array of tables (the [[motors]] entries)",
                    other.type_str()
                ));
            }
        };
    } else {
        let idx = key.strip_prefix("motors[").and_then(|r| r.strip_suffix(']')).unwrap_or("");
        let k: usize = idx.parse().map_err(|_| format!("`{idx}` is not an index"))?;
        if !value.is_table() {
            return Err(format!("invalid type: {}, expected a table (one [[motors]] entry)", value.type_str()));
        }
        match k.cmp(&list.len()) {
            std::cmp::Ordering::Less => list[k] = value,
            std::cmp::Ordering::Equal => list.push(value),
            std::cmp::Ordering::Greater => {
                return Err(format!("the file has {} [[motors]] entries, so no entry {k} to set", list.len()));
            }
        }
    }
    for e in entries {
        root.remove(&e);
    }
    root.insert("motors".into(), toml::Value::Array(list));
    registry::split_motors(root).map_err(|e| e.message)
}

/// Remove the key at a dotted path, where the tree has it.
fn remove_path(root: &mut toml::Table, path: &str) {
    let keys: Vec<&str> = path.split('.').collect();
    let mut t = root;
    for k in &keys[..keys.len() - 1] {
        match t.get_mut(*k).and_then(|v| v.as_table_mut()) {
            Some(x) => t = x,
            None => return,
        }
    }
    t.remove(keys[keys.len() - 1]);
}

/// Read and parse a scan file, with `--set` overrides applied.
pub fn load(path: &Path, sets: &[String]) -> Result<(ScanFile, String)> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_SCAN_FILE_BYTES)?;
    parse(path, text, sets)
}

pub use registry::{defaults_applied, missing_keys};

fn check_missing(path: &Path, tree: &toml::Table) -> Result<()> {
    let missing = missing_keys(tree);
    if missing.is_empty() {
        return Ok(());
    }
    Err(Error::Invalid { path: path.to_path_buf(), message: format!("missing required keys: {}", missing.join(", ")) })
}

/// The line of `key = ...` inside `section` (`[section]` or a dotted key), where the text
/// has it: physical sections are read from the tree, which keeps no positions.
fn locate(text: &str, key_path: &str) -> Option<(usize, String)> {
    let (section, key) = key_path.rsplit_once('.')?;
    let mut current = String::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(h) = t.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            current = h.trim().to_string();
            continue;
        }
        let Some((k, _)) = t.split_once('=') else { continue };
        let k = k.trim();
        let full = if current.is_empty() { k.to_string() } else { format!("{current}.{k}") };
        if full == key_path || (current == section && k == key) {
            return Some((n + 1, t.to_string()));
        }
    }
    None
}

/// Split the physical sections off the tree and read them through the registry; the rest
/// is left for serde.
fn read_design(path: &Path, text: &str, tree: &toml::Table, sets: &[String]) -> Result<Design> {
    let design = Design::from_tree(tree).map_err(|e| {
        // A key a --set wrote names that --set; one of the file, its line.
        let from_set = sets.iter().find(|s| {
            let k = s.split_once('=').map_or(s.as_str(), |x| x.0).trim();
            k == e.path || e.path.starts_with(&format!("{k}.")) || k.starts_with(&format!("{}.", e.path))
        });
        match from_set {
            Some(s) => Error::Argument { arg: format!("{}: --set {s}", path.display()), message: e.message }
                .keyed(e.path.clone(), s.split_once('=').map(|(_, v)| v.trim().to_string())),
            None => match locate(text, &e.path) {
                Some((line, at)) => Error::Parse {
                    path: path.to_path_buf(),
                    line: Some(line),
                    message: format!("{} (at `{at}`)", e.message),
                },
                None => {
                    Error::Parse { path: path.to_path_buf(), line: None, message: format!("{}: {}", e.path, e.message) }
                }
            },
        }
    })?;
    Ok(design)
}

/// Parse scan-file text (`path` names it in errors and anchors relative table files).
pub fn parse(path: &Path, text: String, sets: &[String]) -> Result<(ScanFile, String)> {
    let mut tree: toml::Table = toml::from_str(&text).map_err(|e| parse_error(path, &text, &e))?;
    // `[[motors]]` entries become the sections `motors[0]`, `motors[1]` (the paths `--set` names).
    registry::split_motors(&mut tree).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        line: None,
        message: format!("{}: {}", e.path, e.message),
    })?;
    for s in sets {
        apply_set(&mut tree, s).map_err(|e| set_error(path, s, e))?;
    }
    // Unknown keys first: a misspelt required key is named as the typo it is (with a
    // did-you-mean), not only as the key it leaves missing.
    let design = read_design(path, &text, &tree, sets)?;
    check_missing(path, &tree)?;
    let defaults = defaults_applied(&tree);
    if sets.is_empty() {
        // From the text, so that serde's errors in the settings sections carry their line.
        let mut file: ScanFile = toml::from_str(&text).map_err(|e| parse_error(path, &text, &e))?;
        file.physical = design;
        file.defaults_applied = defaults;
        return Ok((file, text));
    }
    // All overrides together (one may need another, as a new [traction] section needs all
    // its keys); an error names the override it mentions, else all of them.
    let file = ScanFile::deserialize(toml::Value::Table(tree)).map_err(|e| {
        let message = e.message().trim().to_string();
        // The override serde complains about: an unknown key it names first, or the value it
        // quotes (a wrong type or variant).
        let mentions = |s: &&String| {
            let (k, v) = s.split_once('=').unwrap_or((s.as_str(), ""));
            let key = k.rsplit('.').next().unwrap_or(k).trim();
            let v = v.trim().trim_matches('"');
            message.starts_with(&format!("unknown field `{key}`"))
                || (!v.is_empty() && (message.contains(&format!("`{v}`")) || message.contains(&format!("\"{v}\""))))
        };
        match sets.iter().find(mentions) {
            Some(s) => set_error(path, s, Error::Argument { arg: format!("--set {s}"), message }),
            None => Error::Argument { arg: format!("{}: --set {}", path.display(), sets.join(" --set ")), message },
        }
    })?;
    let file = ScanFile { physical: design, defaults_applied: defaults, ..file };
    Ok((file, text))
}
