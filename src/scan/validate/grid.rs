//! `[scan]`: grid axes, refinement, overlays — validated against the design.

use crate::model::params::Num;
use std::path::Path;

use super::{check_paths_usable, invalid};
use crate::error::Result;
use crate::metrics::MetricNames;
use crate::model::Design;
use crate::model::params::ParamPath;
use crate::scan::file;
use crate::scan::file::{ScanSection, Spacing};
use crate::scan::{Axis, Contour, GridSpec, MapChoice, ObjectiveSpec, ParetoPair};

/// Most points an axis may have, and most cells one run evaluates (memory is bounded by the
/// chunk, not the grid; beyond this a run takes hours on two cores, and shards spread it).
pub const MAX_CELLS: usize = 1 << 26;
/// Most cells a grid may have in all: a grid beyond [`MAX_CELLS`] runs as shards, so the
/// whole only has to keep the cell arithmetic exact.
pub const MAX_GRID_CELLS: usize = 1 << 40;

pub(crate) fn validate(
    path: &Path,
    g: &ScanSection,
    nominal: &Design,
    names: &MetricNames,
    objectives: &[ObjectiveSpec],
) -> Result<GridSpec> {
    let inv = |m: String| invalid(path, m);
    if g.axes.is_empty() || g.axes.len() > crate::scan::MAX_AXES {
        return Err(inv(format!("scan.axes: {} given; a scan has 1 to {} axes", g.axes.len(), crate::scan::MAX_AXES)));
    }
    let mut axes = Vec::new();
    for (j, a) in g.axes.iter().enumerate() {
        let key = format!("scan.axes[{j}]");
        let p = ParamPath::parse(&a.path).ok_or_else(|| {
            inv(format!("{key}.path = {:?}: not a numeric key; one of {}", a.path, ParamPath::all_names().join(", ")))
        })?;
        if !a.min.is_finite() || !a.max.is_finite() {
            return Err(inv(format!("{key} ({}): min = {}, max = {}: must be finite", a.path, Num(a.min), Num(a.max))));
        }
        if a.min >= a.max {
            return Err(inv(format!("{key} ({}): min = {} must be < max = {}", a.path, Num(a.min), Num(a.max))));
        }
        if a.points < 2 {
            return Err(inv(format!("{key}.points = {}: must be >= 2", a.points)));
        }
        if a.spacing == Spacing::Log && a.min <= 0.0 {
            return Err(inv(format!("{key}.min = {}: log spacing needs min > 0", Num(a.min))));
        }
        if axes.iter().any(|x: &Axis| x.path == p) {
            return Err(inv(format!("{key}.path = {:?}: used by two axes", a.path)));
        }
        if a.points > MAX_CELLS {
            return Err(inv(format!("{key}.points = {}: more than the {MAX_CELLS} cells a scan may have", a.points)));
        }
        let axis = Axis { path: p, min: a.min, max: a.max, points: a.points, spacing: a.spacing };
        // Every point must be a distinct, increasing f64: a range narrower than the float
        // spacing allows would give equal points (and degenerate plots).
        let v = axis.values();
        if let Some(k) = (1..v.len())
            .find(|&k| v[k].partial_cmp(&v[k - 1]) != Some(std::cmp::Ordering::Greater) || !v[k].is_finite())
        {
            return Err(inv(format!(
                "{key} ({}): min = {}, max = {}: {} points are not distinct increasing numbers (point {} = {}, point {} = {}); widen the range or use fewer points",
                a.path,
                a.min,
                a.max,
                a.points,
                k - 1,
                v[k - 1],
                k,
                v[k]
            )));
        }
        axes.push(axis);
    }
    let cells = axes.iter().try_fold(1usize, |acc, a| acc.checked_mul(a.points));
    match cells {
        Some(c) if c <= MAX_GRID_CELLS => {}
        _ => {
            return Err(inv(format!(
                "scan.axes: {} cells is more than the {MAX_GRID_CELLS} a scan may have",
                axes.iter().map(|a| a.points.to_string()).collect::<Vec<_>>().join(" x ")
            )));
        }
    }
    check_paths_usable(path, nominal, axes.iter().map(|a| (a.path, a.min, a.max)))?;
    let starts = g.starts.unwrap_or(5);
    if starts > 100 {
        return Err(inv(format!("scan.starts = {starts}: at most 100")));
    }
    let refine = match &g.refine {
        None => (0..objectives.len()).collect(),
        Some(list) => list
            .iter()
            .map(|n| {
                objectives
                    .iter()
                    .position(|o| &o.objective.name == n)
                    .ok_or_else(|| inv(format!("scan.refine: unknown objective {n:?}")))
            })
            .collect::<Result<Vec<_>>>()?,
    };
    let metric = |key: &str, n: &str| {
        names.find(n).ok_or_else(|| inv(format!("{key} = {n:?}: unknown metric; one of {}", names.names().join(", "))))
    };
    let mut contours = Vec::new();
    for (j, c) in g.contours.iter().enumerate() {
        let id = metric(&format!("scan.contours[{j}].metric"), &c.metric)?;
        if let Some(v) = c.values.iter().find(|v| !v.is_finite()) {
            return Err(inv(format!("scan.contours[{j}].values: {v} is not finite")));
        }
        let scale = c.label_scale.unwrap_or(1.0);
        contours.push(Contour {
            metric: id,
            values: c.values.clone(),
            label: c.label.clone().unwrap_or_else(|| format!("{} = {{}}", c.metric)),
            label_scale: scale,
        });
    }
    let mut pareto = Vec::new();
    let mut bases = std::collections::HashMap::new();
    for (j, entry) in g.pareto.iter().enumerate() {
        let pair = entry.pair();
        let [a, b] = pair else {
            return Err(inv(format!("scan.pareto[{j}] = {pair:?}: a pair is two metric names, [a, b]")));
        };
        let side = |s: &str| -> Result<_> {
            let (max, n) = match s.strip_prefix('-') {
                Some(n) => (true, n),
                None => (false, s),
            };
            Ok((metric(&format!("scan.pareto[{j}]"), n)?, max))
        };
        let subject_to = match entry.subject_to() {
            None => None,
            Some(o) => Some(objectives.iter().position(|x| x.objective.name == o).ok_or_else(|| {
                let all: Vec<&str> = objectives.iter().map(|x| x.objective.name.as_str()).collect();
                inv(format!(
                    "scan.pareto[{j}].subject_to = {o:?}: no such objective (the file has: {})",
                    all.join(", ")
                ))
            })?),
        };
        let p = ParetoPair { a: side(a)?, b: side(b)?, subject_to };
        // Files are named pareto_<a>_<b>[_subject_to_<objective>]: two pairs must not share a name.
        let mut base = format!("{}_{}", names.name_of(p.a.0), names.name_of(p.b.0));
        if let Some(o) = entry.subject_to() {
            base = format!("{base}_subject_to_{o}");
        }
        if let Some(k) = bases.insert(base.clone(), j) {
            return Err(inv(format!(
                "scan.pareto[{j}] = {pair:?}: writes the same files (pareto_{base}.*) as scan.pareto[{k}]"
            )));
        }
        pareto.push(p);
    }
    for (j, r) in g.reference_points.iter().enumerate() {
        if r.x.len() != axes.len() {
            return Err(inv(format!("scan.reference_points[{j}].x: {} values for {} axes", r.x.len(), axes.len())));
        }
        if let Some(o) = &r.objective
            && !objectives.iter().any(|s| &s.objective.name == o)
        {
            return Err(inv(format!("scan.reference_points[{j}].objective = {o:?}: unknown objective")));
        }
    }
    let mut views = Vec::new();
    for (j, v) in g.views.iter().enumerate() {
        let find = |n: &String| {
            axes.iter().position(|a| a.path.name() == n).ok_or_else(|| {
                let names: Vec<&str> = axes.iter().map(|a| a.path.name()).collect();
                inv(format!("scan.views[{j}]: {n:?} is not an axis of the scan; one of {}", names.join(", ")))
            })
        };
        let [a, b] = v.as_slice() else {
            return Err(inv(format!("scan.views[{j}] = {v:?}: a view is two axis paths, [x, y]")));
        };
        let (a, b) = (find(a)?, find(b)?);
        if a == b {
            return Err(inv(format!("scan.views[{j}] = {v:?}: two different axes")));
        }
        views.push((a, b));
    }
    if !g.views.is_empty() && axes.len() <= 2 {
        return Err(inv(format!("scan.views: only for scans of more than two axes (this one has {})", axes.len())));
    }
    if views.is_empty() && axes.len() > 2 {
        views.push((0, 1));
    }
    let maps = match &g.maps {
        None => MapChoice::Default,
        Some(file::MapsEntry::Word(w)) if w == "all" => MapChoice::All,
        Some(file::MapsEntry::Word(w)) if w == "default" => MapChoice::Default,
        Some(file::MapsEntry::Word(w)) => {
            return Err(inv(format!("scan.maps = {w:?}: \"all\", \"default\" or a list of metric names")));
        }
        Some(file::MapsEntry::List(list)) => {
            let mut ids = Vec::new();
            for (j, n) in list.iter().enumerate() {
                let id = names.find(n).ok_or_else(|| {
                    let hint = crate::text::did_you_mean(n, names.names())
                        .map_or(String::new(), |m| format!(" (did you mean {m}?)"));
                    inv(format!("scan.maps[{j}] = {n:?}: unknown metric{hint}; one of {}", names.names().join(", ")))
                })?;
                ids.push(id);
            }
            MapChoice::Only(ids)
        }
    };
    Ok(GridSpec { axes, starts, refine, contours, pareto, reference_points: g.reference_points.clone(), views, maps })
}
