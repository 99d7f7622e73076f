//! `[objectives.NAME]`: weighted terms over metrics, resolved to metric ids.

use crate::model::params::Num;
use std::collections::BTreeMap;
use std::path::Path;

use super::{check_finite, check_identifier, invalid};
use crate::error::Result;
use crate::metrics::MetricNames;
use crate::objective::{Objective, Term, TermKind};
use crate::scan::ObjectiveSpec;
use crate::scan::file::{ObjectiveSection, TermKindName};

pub(super) fn objectives(
    path: &Path,
    raw: &BTreeMap<String, ObjectiveSection>,
    metric_names: &MetricNames,
) -> Result<Vec<ObjectiveSpec>> {
    let inv = |m: String| invalid(path, m);
    let mut objectives = Vec::new();
    for (name, o) in raw {
        check_identifier(path, "objectives.<name>", name)?;
        if metric_names.find(name).is_some() || name == "vmax_limited_by" {
            return Err(inv(format!(
                "objectives.{name}: also a metric's name; objectives and metrics share grid.csv columns and image files, so give the objective another name"
            )));
        }
        if o.terms.is_empty() {
            return Err(inv(format!("objectives.{name}.terms: empty; an objective needs at least one term")));
        }
        let mut terms = Vec::new();
        for (k, t) in o.terms.iter().enumerate() {
            let key = format!("objectives.{name}.terms[{k}]");
            let metric = metric_names.find(&t.metric).ok_or_else(|| {
                inv(format!(
                    "{key}.metric = {:?}: unknown metric; one of {}",
                    t.metric,
                    metric_names.names().join(", ")
                ))
            })?;
            let weight = check_finite(path, &format!("{key}.weight"), t.weight)?;
            let constraint = matches!(t.kind, TermKindName::AtLeast | TermKindName::AtMost);
            match (constraint, t.value) {
                (true, None) => {
                    return Err(inv(format!("{key}.value: (missing): an at_least/at_most term needs a value")));
                }
                (false, Some(x)) => {
                    return Err(inv(format!("{key}.value = {}: only an at_least/at_most term takes a value", Num(x))));
                }
                _ => {}
            }
            let kind = match (t.kind, t.target) {
                (TermKindName::Squared, Some(x)) => {
                    TermKind::Squared { target: check_finite(path, &format!("{key}.target"), x)? }
                }
                (TermKindName::Squared, None) => {
                    return Err(inv(format!("{key}.target: (missing): a squared term needs a target")));
                }
                (_, Some(x)) => {
                    return Err(inv(format!("{key}.target = {}: only a squared term takes a target", Num(x))));
                }
                (TermKindName::Linear, None) => TermKind::Linear,
                (TermKindName::Maximize, None) => TermKind::Maximize,
                (TermKindName::AtLeast, None) => {
                    TermKind::AtLeast { value: check_finite(path, &format!("{key}.value"), t.value.unwrap_or(0.0))? }
                }
                (TermKindName::AtMost, None) => {
                    TermKind::AtMost { value: check_finite(path, &format!("{key}.value"), t.value.unwrap_or(0.0))? }
                }
            };
            terms.push(Term { metric, kind, weight });
        }
        let color_range = match o.color_range.as_deref() {
            None => None,
            Some([lo, hi]) if lo.is_finite() && hi.is_finite() && lo < hi && (!o.log_color || *lo > 0.0) => {
                Some((*lo, *hi))
            }
            Some(v) => {
                return Err(inv(format!(
                    "objectives.{name}.color_range = {v:?}: give [lo, hi] with lo < hi (both > 0 with log_color)"
                )));
            }
        };
        objectives.push(ObjectiveSpec {
            objective: Objective { name: name.clone(), description: o.description.clone(), terms },
            log_color: o.log_color,
            color_range,
        });
    }
    Ok(objectives)
}
