//! A scan, stage by stage. Each stage has one module:
//!
//! 1. parse ([`file`]): TOML text and `--set` overrides into a raw [`ScanFile`];
//! 2. validate ([`validate`], one function per section): every value checked, names resolved
//!    to typed ids once, giving a [`Scan`] — plain validated data, defined here;
//! 3. evaluate ([`evaluate`]): the grid on a backend, giving a [`Grid`];
//! 4. refine ([`refine`]): Nelder–Mead from the best distinct cells (and `optimize`'s single
//!    search over the design variables);
//! 5. outputs ([`outputs`]): files, figures and the report, with the typed
//!    [`summary::ScanSummary`] that `summary.json`, the report and the CLI all read.
//!
//! [`pipeline::run_scan`] runs 3 → 5 for the `scan` command.

pub mod api;
pub mod compare;
pub mod drawn;
pub mod evaluate;
pub mod file;
pub mod fronts;
pub mod gridfile;
pub mod inputs;
pub mod motor_map;
pub mod outputs;
pub mod pareto;
pub mod pipeline;
pub mod progress;
pub mod reduce;
pub mod refine;
pub mod shard;
pub mod stream;
pub mod summary;
pub mod tables;
pub mod traces;
pub mod validate;

use crate::model::params::Num;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::grid::{GridShape, axis_value};
use crate::metrics::{MetricId, MetricNames};
use crate::model::Design;
use crate::model::params::ParamPath;
use crate::objective::Objective;
use crate::optimize::NelderMead;
use crate::sim::SimSettings;
pub use evaluate::Grid;
pub use file::{ScanFile, Spacing};
pub use refine::{Optimum, Refinement};

/// A design variable: a numeric key with bounds and a start.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignVar {
    pub path: ParamPath,
    pub min: f64,
    pub max: f64,
    pub start: f64,
}

/// An objective with its plotting options.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectiveSpec {
    pub objective: Objective,
    pub log_color: bool,
    /// The heatmap's colour scale, where the file sets one.
    pub color_range: Option<(f64, f64)>,
}

/// One grid axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub path: ParamPath,
    pub min: f64,
    pub max: f64,
    pub points: usize,
    pub spacing: Spacing,
}

impl Axis {
    /// The axis's points, in order.
    pub fn values(&self) -> Vec<f64> {
        (0..self.points).map(|j| axis_value(self.min, self.max, self.points, j, self.spacing)).collect()
    }
}

/// Iso-lines to draw on heatmaps.
#[derive(Debug, Clone, PartialEq)]
pub struct Contour {
    pub metric: MetricId,
    pub values: Vec<f64>,
    pub label: String,
    pub label_scale: f64,
}

/// A pair of competing metrics; `true` marks one to maximise.
#[derive(Debug, Clone, PartialEq)]
pub struct ParetoPair {
    pub a: (MetricId, bool),
    pub b: (MetricId, bool),
    /// Only the cells that meet this objective's constraints (its index), where given.
    pub subject_to: Option<usize>,
}

/// The grid part of a scan file.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    pub axes: Vec<Axis>,
    pub starts: usize,
    /// Indices into `Scan::objectives` to refine with Nelder–Mead.
    pub refine: Vec<usize>,
    pub contours: Vec<Contour>,
    pub pareto: Vec<ParetoPair>,
    pub reference_points: Vec<file::ReferencePoint>,
    /// Axis pairs drawn as 2-D slices (scans of more than two axes).
    pub views: Vec<(usize, usize)>,
    /// Which metrics get a map.
    pub maps: MapChoice,
}

/// `scan.maps` resolved.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum MapChoice {
    /// The metrics [`MetricId::drawn_by_default`] names.
    #[default]
    Default,
    /// Every metric.
    All,
    /// These, in this order.
    Only(Vec<MetricId>),
}

impl MapChoice {
    /// Whether metric `id` gets a map (where it varies).
    pub fn draws(&self, id: MetricId) -> bool {
        match self {
            MapChoice::Default => id.drawn_by_default(),
            MapChoice::All => true,
            MapChoice::Only(ids) => ids.contains(&id),
        }
    }
}

/// Most axes a scan has.
pub const MAX_AXES: usize = 6;

impl GridSpec {
    pub fn shape(&self) -> GridShape {
        GridShape::new(&self.axes.iter().map(|a| a.points).collect::<Vec<_>>())
    }

    pub fn paths(&self) -> Vec<ParamPath> {
        self.axes.iter().map(|a| a.path).collect()
    }
}

/// A validated, resolved scan: plain data. Evaluation, refinement and outputs are stages
/// of their own ([`evaluate`], [`refine`], [`outputs`]).
#[derive(Debug, Clone)]
pub struct Scan {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    /// SHA-256 of the file's text.
    pub file_sha256: String,
    /// The `--set PATH=VALUE` overrides applied on top of the file, in order.
    pub overrides: Vec<String>,
    pub nominal: Design,
    pub settings: SimSettings,
    pub metric_names: MetricNames,
    /// Drive cycles every configuration is evaluated on (energy metrics).
    pub cycles: Vec<validate::cycles::CycleSpec>,
    pub design_vars: Vec<DesignVar>,
    pub objectives: Vec<ObjectiveSpec>,
    pub optimizer: NelderMead,
    pub grid: Option<GridSpec>,
    /// The optional keys the file (with its `--set`s) leaves out, with the value used.
    pub defaults_applied: Vec<(String, String)>,
    /// Inputs of the nominal design far outside production cars, each with its likely unit
    /// mistake ([`crate::model::plausible`]): printed by every command, not refused.
    pub warnings: Vec<String>,
    /// Every input file the validation read beside the scan file (tables, maps, the OCV
    /// table, cycle traces), with the SHA-256 of its bytes: all of them are in a shard's
    /// scan hash ([`crate::io::recording_reads`]).
    pub files_read: Vec<crate::io::FileRead>,
}

/// A scan file as read: its path, text and the `--set` overrides on top (what the parts of a
/// sharded scan carry, and hash, so that `merge` rebuilds the same scan).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanSource {
    pub path: PathBuf,
    pub text: String,
    pub sets: Vec<String>,
}

impl ScanSource {
    /// Read a scan file (size-capped).
    pub fn read(path: &Path, sets: &[String]) -> Result<ScanSource> {
        let text = crate::io::read_text_limited(path, crate::io::MAX_SCAN_FILE_BYTES)?;
        Ok(ScanSource { path: path.to_path_buf(), text, sets: sets.to_vec() })
    }
}

impl Scan {
    /// Load, override and validate a scan file (stages 1 and 2).
    pub fn load(path: &Path, sets: &[String]) -> Result<Scan> {
        Self::load_with_cycles(path, sets, &[])
    }

    /// As [`Scan::load`], with more drive cycles than the file lists (`simulate --cycle`):
    /// each a built-in name, or a CSV path (relative to the working folder) whose cycle is
    /// named by its file stem.
    pub fn load_with_cycles(path: &Path, sets: &[String], cycles: &[String]) -> Result<Scan> {
        Self::load_inner(path, sets, cycles, false)
    }

    /// As [`Scan::load_with_cycles`] for commands that run the nominal design only
    /// (`simulate`, `compare`): the file's design box and grid are left out, so an override
    /// that changes what they vary (a single ratio for a gearbox's two, a start outside the
    /// box) is not refused for a search that will not run.
    pub fn load_nominal(path: &Path, sets: &[String], cycles: &[String]) -> Result<Scan> {
        Self::load_inner(path, sets, cycles, true)
    }

    fn load_inner(path: &Path, sets: &[String], cycles: &[String], nominal_only: bool) -> Result<Scan> {
        let (mut raw, text) = file::load(path, sets)?;
        if nominal_only {
            raw.design.clear();
            raw.scan = None;
        }
        for c in cycles {
            let section = cycle_arg(c)?;
            // A cycle the file runs already is run once.
            if !raw.cycles.iter().any(|r| r.name == section.name) {
                raw.cycles.push(section);
            }
        }
        validate::scan(path, raw, &text, sets)
    }

    /// As [`Scan::load`], from text already in memory (`path` names it in errors).
    pub fn from_text(path: &Path, text: &str, sets: &[String]) -> Result<Scan> {
        let (raw, text) = file::parse(path, text.to_string(), sets)?;
        validate::scan(path, raw, &text, sets)
    }

    /// As [`Scan::load`], from a source already read.
    pub fn from_source(src: &ScanSource) -> Result<Scan> {
        Self::from_text(&src.path, &src.text, &src.sets)
    }

    /// The `[scan]` section, or the one error for a file that has none.
    pub fn grid_spec(&self) -> Result<&GridSpec> {
        self.grid.as_ref().ok_or_else(|| no_scan_section(&self.path))
    }

    /// As [`Scan::grid_spec`], mutable (the CLI's `--starts` overrides it).
    pub fn grid_spec_mut(&mut self) -> Result<&mut GridSpec> {
        let path = self.path.clone();
        self.grid.as_mut().ok_or_else(|| no_scan_section(&path))
    }

    pub fn objective_index(&self, name: &str) -> Result<usize> {
        self.objectives.iter().position(|o| o.objective.name == name).ok_or_else(|| Error::Argument {
            arg: format!("--objective {name}"),
            message: format!(
                "no such objective in {}; it has: {}",
                self.path.display(),
                self.objectives.iter().map(|o| o.objective.name.as_str()).collect::<Vec<_>>().join(", ")
            ),
        })
    }

    /// The nominal design with `paths[j] = x[j]`.
    pub fn design_at(&self, paths: &[ParamPath], x: &[f64]) -> Design {
        let mut d = self.nominal.clone();
        set_point(&mut d, paths, x);
        d
    }

    /// Check a start point given on the command line.
    pub fn check_start(&self, x: &[f64]) -> Result<()> {
        let arg = |m: String| Error::Argument { arg: "--start".into(), message: m };
        if x.len() != self.design_vars.len() {
            return Err(arg(format!(
                "{} values given, the file has {} design variables",
                x.len(),
                self.design_vars.len()
            )));
        }
        for (v, d) in x.iter().zip(&self.design_vars) {
            if !v.is_finite() || *v < d.min || *v > d.max {
                return Err(arg(format!("{} = {}: outside [{}, {}]", d.path.name(), Num(*v), Num(d.min), Num(d.max))));
            }
        }
        Ok(())
    }
}

/// Set `paths[j] = x[j]` in `d`. Over a copy of the nominal design, setting the same paths
/// again for each point gives [`Scan::design_at`] of that point without a copy per point.
pub fn set_point(d: &mut Design, paths: &[ParamPath], x: &[f64]) {
    for (p, v) in paths.iter().zip(x) {
        d.set(*p, *v);
    }
}

/// The error for a scan file without a `[scan]` section, where one is needed.
pub fn no_scan_section(path: &Path) -> Error {
    Error::Invalid {
        path: path.to_path_buf(),
        message: "scan: (missing): the file has no [scan] section with axes".into(),
    }
}

/// A `--cycle` argument: a built-in name (any case), else a CSV file, named by its stem. A
/// name that is neither says which built-ins there are, and the one it most likely means.
fn cycle_arg(c: &str) -> Result<file::CycleSection> {
    let names = crate::model::trace::built_in_names();
    if let Some(n) = names.iter().find(|n| n.eq_ignore_ascii_case(c)) {
        return Ok(file::CycleSection { name: n.to_string(), file: None });
    }
    let p = Path::new(c);
    if !p.exists() {
        // The procedures' names for the cycles they drive, besides near spellings.
        let alias = match c.to_ascii_lowercase().as_str() {
            "wltp" | "wltc" | "wltc3" => Some("wltc3b"),
            "ftp" | "ftp75" | "ftp-75" | "city" => Some("udds"),
            "hwy" | "highway" | "hfet" => Some("hwfet"),
            _ => None,
        };
        let hint = alias
            .or_else(|| crate::text::did_you_mean(c, names.iter().copied()))
            .map_or(String::new(), |m| format!(" (did you mean {m}?)"));
        return Err(crate::Error::Argument {
            arg: format!("--cycle {c}"),
            message: format!(
                "neither a built-in cycle ({}){hint} nor a file: no such file {}",
                names.join(", "),
                p.display()
            ),
        });
    }
    let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let abs = std::env::current_dir().map(|d| d.join(p)).unwrap_or_else(|_| p.to_path_buf());
    Ok(file::CycleSection { name, file: Some(abs.to_string_lossy().into_owned()) })
}
