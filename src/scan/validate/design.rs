//! `[[design]]` (the variables `optimize` searches over) and `[optimizer]`.

use crate::model::params::Num;
use std::path::Path;

use super::{check_finite, check_paths_usable, invalid};
use crate::error::Result;
use crate::model::Design;
use crate::model::params::ParamPath;
use crate::optimize::NelderMead;
use crate::scan::DesignVar;
use crate::scan::file::{DesignVarSection, OptimizerSection};

pub(super) fn variables(path: &Path, design: &[DesignVarSection], nominal: &Design) -> Result<Vec<DesignVar>> {
    let inv = |m: String| invalid(path, m);
    let mut design_vars = Vec::new();
    for (j, d) in design.iter().enumerate() {
        let key = format!("design[{j}]");
        let p = ParamPath::parse(&d.path).ok_or_else(|| {
            inv(format!("{key}.path = {:?}: not a numeric key; one of {}", d.path, ParamPath::all_names().join(", ")))
        })?;
        let min = check_finite(path, &format!("{key}.min"), d.min)?;
        let max = check_finite(path, &format!("{key}.max"), d.max)?;
        if min >= max {
            return Err(inv(format!("{key} ({}): min = {} must be < max = {}", d.path, Num(min), Num(max))));
        }
        let start = match d.start.or_else(|| nominal.get(p)) {
            Some(x) => check_finite(path, &format!("{key}.start"), x)?,
            None => {
                return Err(inv(format!("{key}.start: (missing): {} has no nominal value to start from", d.path)));
            }
        };
        if start < min || start > max {
            return Err(inv(format!(
                "{key}.start = {}: outside [{}, {}] of {}",
                Num(start),
                Num(min),
                Num(max),
                d.path
            )));
        }
        if design_vars.iter().any(|v: &DesignVar| v.path == p) {
            return Err(inv(format!("{key}.path = {:?}: listed twice", d.path)));
        }
        design_vars.push(DesignVar { path: p, min, max, start });
    }
    check_paths_usable(path, nominal, design_vars.iter().map(|d| (d.path, d.min, d.max)))?;
    Ok(design_vars)
}

pub(super) fn optimizer(path: &Path, o: Option<&OptimizerSection>) -> Result<NelderMead> {
    let mut optimizer = NelderMead::new();
    if let Some(o) = o {
        let opt = |r: std::result::Result<NelderMead, crate::optimize::OptionError>| {
            r.map_err(|e| invalid(path, format!("optimizer: {e}")))
        };
        if let Some(x) = o.tol_x {
            optimizer = opt(optimizer.with_tol_x(x))?;
        }
        if let Some(x) = o.tol_fun {
            optimizer = opt(optimizer.with_tol_fun(x))?;
        }
        if let Some(x) = o.max_iter {
            optimizer = opt(optimizer.with_max_iter(x))?;
        }
        if let Some(x) = o.max_evals {
            optimizer = opt(optimizer.with_max_evals(x))?;
        }
    }
    Ok(optimizer)
}
