//! Objectives: named, weighted sums of terms over metrics (SPEC §6).
//!
//! A term is a squared deviation `w (x − target)²`, a linear penalty `w · x`, or a
//! maximisation `−w · x`. Unreached events enter with [`Metrics::penalised`].

use crate::metrics::{MetricId, MetricNames, Metrics};
use crate::sim::SimSettings;

/// The shape of one term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermKind {
    Squared { target: f64 },
    Linear,
    Maximize,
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
                }
            })
            .sum()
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
