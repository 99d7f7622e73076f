//! Objectives: named, weighted sums of terms over metrics (docs/model.md, section 5).
//!
//! A term is a squared deviation `w (x − target)²`, a linear penalty `w · x`, or a
//! maximisation `−w · x`. Unreached events enter with [`Metrics::penalised`].

use crate::metrics::{MetricId, MetricNames, Metrics};
use crate::sim::SimSettings;

/// How far past its bound a constraint may be and still count as met: 0.1 % of the bound
/// (of 1, for a bound of 0).
pub const FEASIBILITY_TOLERANCE: f64 = 1e-3;

/// The shape of one term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermKind {
    Squared {
        target: f64,
    },
    Linear,
    Maximize,
    /// Inequality constraint `x ≥ value`: a quadratic penalty `w (value − x)²` on the
    /// violation only.
    AtLeast {
        value: f64,
    },
    /// Inequality constraint `x ≤ value`: `w (x − value)²` where violated.
    AtMost {
        value: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    pub metric: MetricId,
    pub kind: TermKind,
    pub weight: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub name: String,
    pub description: String,
    pub terms: Vec<Term>,
}

impl Objective {
    /// Objective value; finite for every design that resolves.
    pub fn value(&self, m: &Metrics, settings: &SimSettings) -> f64 {
        self.terms
            .iter()
            .map(|t| {
                let x = m.penalised(t.metric, settings);
                match t.kind {
                    TermKind::Squared { target } => t.weight * (x - target) * (x - target),
                    TermKind::Linear => t.weight * x,
                    TermKind::Maximize => -t.weight * x,
                    TermKind::AtLeast { value } => {
                        let d = (value - x).max(0.0);
                        t.weight * d * d
                    }
                    TermKind::AtMost { value } => {
                        let d = (x - value).max(0.0);
                        t.weight * d * d
                    }
                }
            })
            .sum()
    }

    /// The objective's unit, where it has one: that of its leading term when that is a
    /// plain linear term of weight 1 (`t100_s + penalties` is in seconds).
    pub fn unit(&self, names: &MetricNames) -> Option<&'static str> {
        let t = self.terms.first()?;
        if !matches!(t.kind, TermKind::Linear) || t.weight != 1.0 {
            return None;
        }
        let n = names.name_of(t.metric);
        const UNITS: [(&str, &str); 9] = [
            ("_wh_per_km", "Wh/km"),
            ("_m_s", "m/s"),
            ("_km", "km"),
            ("_wh", "Wh"),
            ("_kg", "kg"),
            ("_nm", "Nm"),
            ("_w", "W"),
            ("_m", "m"),
            ("_s", "s"),
        ];
        UNITS.iter().find(|(suffix, _)| n.ends_with(suffix)).map(|(_, u)| *u)
    }

    /// Whether every constraint term holds, within [`FEASIBILITY_TOLERANCE`] of its bound
    /// (a quadratic penalty's optimum lies just outside the bound; true without constraints).
    pub fn feasible(&self, m: &Metrics, settings: &SimSettings) -> bool {
        self.terms.iter().all(|t| {
            let x = m.penalised(t.metric, settings);
            match t.kind {
                TermKind::AtLeast { value } => x >= value - FEASIBILITY_TOLERANCE * value.abs().max(1.0),
                TermKind::AtMost { value } => x <= value + FEASIBILITY_TOLERANCE * value.abs().max(1.0),
                _ => true,
            }
        })
    }

    /// The constraint terms: metric, bound, and whether it is a lower bound.
    pub fn constraints(&self) -> Vec<(MetricId, f64, bool)> {
        self.terms
            .iter()
            .filter_map(|t| match t.kind {
                TermKind::AtLeast { value } => Some((t.metric, value, true)),
                TermKind::AtMost { value } => Some((t.metric, value, false)),
                _ => None,
            })
            .collect()
    }

    /// Whether evaluating it needs the simulation to run to `t_end`.
    pub fn needs_full_run(&self) -> bool {
        self.terms.iter().any(|t| t.metric.needs_full_run())
    }

    /// Human-readable formula, e.g. `(t100_s - 6)^2 + 2.5e-5*p_n_w`.
    pub fn formula(&self, names: &MetricNames) -> String {
        let mut s = String::new();
        for (k, t) in self.terms.iter().enumerate() {
            let n = names.name_of(t.metric);
            let w = if t.weight == 1.0 { String::new() } else { format!("{}*", fmt_num(t.weight)) };
            let body = match t.kind {
                TermKind::Squared { target } => format!("{w}({n} - {})^2", fmt_num(target)),
                TermKind::Linear => format!("{w}{n}"),
                TermKind::Maximize => format!("-{w}{n}"),
                TermKind::AtLeast { value } => format!("{w}max(0, {} - {n})^2", fmt_num(value)),
                TermKind::AtMost { value } => format!("{w}max(0, {n} - {})^2", fmt_num(value)),
            };
            if k > 0 && !body.starts_with('-') {
                s.push_str(" + ");
            } else if k > 0 {
                s.push(' ');
            }
            s.push_str(&body);
        }
        s
    }
}

/// A coefficient for display: exact where short, else 6 significant digits.
fn fmt_num(x: f64) -> String {
    if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e5) {
        return format!("{x:e}");
    }
    let s = format!("{x}");
    if s.len() <= 8 {
        return s;
    }
    let digits = (5 - x.abs().log10().floor() as i32).max(0) as usize;
    let r = format!("{x:.digits$}");
    if r.contains('.') { r.trim_end_matches('0').trim_end_matches('.').to_string() } else { r }
}
