//! Nelder–Mead simplex search as MATLAB's `fminsearch` implements it (Lagarias, Reeds,
//! Wright & Wright, "Convergence properties of the Nelder–Mead simplex method in low
//! dimensions", SIAM J. Optim. 9(1), 1998), which the paper used.
//!
//! Coefficients: reflection `rho` = 1, expansion `chi` = 2, contraction `psi` = ½, shrink
//! `sigma` = ½. Initial simplex: the start and, per coordinate, the start with that
//! coordinate scaled by 1.05 (0.00025 where it is zero). Each iteration sorts the vertices
//! (stable), then tries reflection, expansion, outside or inside contraction, else shrinks.
//! Stops when the simplex diameter (max-norm distance of every vertex to the best) is
//! ≤ `tol_x` and the value spread ≤ `tol_fun`, or after `max_iter` iterations or `max_evals`
//! evaluations (both 200·n by default).

use nalgebra::DVector;

/// What one iteration did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Reflect,
    Expand,
    ContractOutside,
    ContractInside,
    Shrink,
}

/// Why the search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// `tol_x` and `tol_fun` both met.
    Converged,
    MaxIterations,
    MaxEvaluations,
}

impl Termination {
    pub fn as_str(self) -> &'static str {
        match self {
            Termination::Converged => "converged",
            Termination::MaxIterations => "max_iterations",
            Termination::MaxEvaluations => "max_evaluations",
        }
    }
}

/// Solver settings (fminsearch defaults from [`NelderMead::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct NelderMead {
    tol_x: f64,
    tol_fun: f64,
    max_iter: Option<usize>,
    max_evals: Option<usize>,
}

impl Default for NelderMead {
    fn default() -> Self {
        Self::new()
    }
}

/// A simplex: n+1 vertices with their values, kept sorted best first.
#[derive(Debug, Clone, PartialEq)]
pub struct Simplex {
    pub vertices: Vec<DVector<f64>>,
    pub values: Vec<f64>,
}

/// Result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct NmResult {
    pub x: Vec<f64>,
    pub value: f64,
    pub iterations: usize,
    pub evaluations: usize,
    pub termination: Termination,
    /// Best vertex after the initial simplex and after every iteration.
    pub path: Vec<Vec<f64>>,
    pub actions: Vec<Action>,
}

/// An optimiser option out of its range (the caller adds the file it came from).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{option} must be {expected}, got {value}")]
pub struct OptionError {
    pub option: &'static str,
    pub expected: &'static str,
    pub value: String,
}

fn positive_tolerance(option: &'static str, tol: f64) -> Result<f64, OptionError> {
    if tol.is_finite() && tol > 0.0 {
        Ok(tol)
    } else {
        Err(OptionError { option, expected: "a finite number > 0", value: tol.to_string() })
    }
}

fn at_least_one(option: &'static str, n: usize) -> Result<usize, OptionError> {
    if n >= 1 { Ok(n) } else { Err(OptionError { option, expected: ">= 1", value: n.to_string() }) }
}

impl NelderMead {
    pub fn new() -> Self {
        NelderMead { tol_x: 1e-4, tol_fun: 1e-4, max_iter: None, max_evals: None }
    }

    pub fn with_tol_x(mut self, tol: f64) -> Result<Self, OptionError> {
        self.tol_x = positive_tolerance("tol_x", tol)?;
        Ok(self)
    }

    pub fn with_tol_fun(mut self, tol: f64) -> Result<Self, OptionError> {
        self.tol_fun = positive_tolerance("tol_fun", tol)?;
        Ok(self)
    }

    pub fn with_max_iter(mut self, n: usize) -> Result<Self, OptionError> {
        self.max_iter = Some(at_least_one("max_iter", n)?);
        Ok(self)
    }

    pub fn with_max_evals(mut self, n: usize) -> Result<Self, OptionError> {
        self.max_evals = Some(at_least_one("max_evals", n)?);
        Ok(self)
    }

    /// fminsearch's initial simplex around `x0`; evaluates its n+1 vertices.
    pub fn initial_simplex(x0: &[f64], f: &mut impl FnMut(&[f64]) -> f64) -> Simplex {
        let n = x0.len();
        let mut vertices = vec![DVector::from_column_slice(x0)];
        for j in 0..n {
            let mut y = DVector::from_column_slice(x0);
            y[j] = if y[j] != 0.0 { 1.05 * y[j] } else { 0.00025 };
            vertices.push(y);
        }
        let values = vertices.iter().map(|v| f(v.as_slice())).collect();
        let mut s = Simplex { vertices, values };
        s.sort();
        s
    }

    /// Minimise `f` from `x0`.
    pub fn minimize(&self, mut f: impl FnMut(&[f64]) -> f64, x0: &[f64]) -> NmResult {
        let n = x0.len();
        let max_iter = self.max_iter.unwrap_or(200 * n);
        let max_evals = self.max_evals.unwrap_or(200 * n);
        let mut s = Self::initial_simplex(x0, &mut f);
        let mut evals = n + 1;
        let mut iters = 1;
        let mut path = vec![s.vertices[0].as_slice().to_vec()];
        let mut actions = Vec::new();
        while evals < max_evals && iters < max_iter {
            if self.converged(&s) {
                break;
            }
            let (action, used) = s.iterate(&mut f);
            evals += used;
            iters += 1;
            actions.push(action);
            path.push(s.vertices[0].as_slice().to_vec());
        }
        let termination = if evals >= max_evals && !self.converged(&s) {
            Termination::MaxEvaluations
        } else if iters >= max_iter && !self.converged(&s) {
            Termination::MaxIterations
        } else {
            Termination::Converged
        };
        NmResult {
            x: s.vertices[0].as_slice().to_vec(),
            value: s.values[0],
            iterations: iters,
            evaluations: evals,
            termination,
            path,
            actions,
        }
    }

    fn converged(&self, s: &Simplex) -> bool {
        let f0 = s.values[0];
        let best = &s.vertices[0];
        let fspread = s.values[1..].iter().map(|f| (f0 - f).abs()).fold(0.0, f64::max);
        let xspread = s.vertices[1..].iter().map(|v| (v - best).amax()).fold(0.0, f64::max);
        let eps = |x: f64| 10.0 * f64::EPSILON * x.abs().max(f64::MIN_POSITIVE);
        fspread <= self.tol_fun.max(eps(f0)) && xspread <= self.tol_x.max(eps(best.max()))
    }
}

impl Simplex {
    /// Stable sort by value, best first (as MATLAB's `sort`).
    pub fn sort(&mut self) {
        let mut idx: Vec<usize> = (0..self.values.len()).collect();
        idx.sort_by(|&a, &b| self.values[a].total_cmp(&self.values[b]));
        self.vertices = idx.iter().map(|&i| self.vertices[i].clone()).collect();
        self.values = idx.iter().map(|&i| self.values[i]).collect();
    }

    /// Centroid of all vertices but the worst.
    fn centroid(&self) -> DVector<f64> {
        let n = self.vertices.len() - 1;
        let mut c = DVector::zeros(self.vertices[0].len());
        for v in &self.vertices[..n] {
            c += v;
        }
        c / n as f64
    }

    /// The point `xbar + t (xbar − worst)`: t = 1 reflects, 2 expands, ½ contracts outside,
    /// −½ contracts inside.
    fn along(&self, xbar: &DVector<f64>, t: f64) -> DVector<f64> {
        xbar * (1.0 + t) - self.vertices.last().expect("simplex has vertices") * t
    }

    fn replace_worst(&mut self, x: DVector<f64>, fx: f64) {
        let n = self.vertices.len() - 1;
        self.vertices[n] = x;
        self.values[n] = fx;
    }

    /// Shrink every vertex halfway towards the best; returns evaluations used.
    fn shrink(&mut self, f: &mut impl FnMut(&[f64]) -> f64) -> usize {
        let best = self.vertices[0].clone();
        for j in 1..self.vertices.len() {
            self.vertices[j] = &best + (&self.vertices[j] - &best) * 0.5;
            self.values[j] = f(self.vertices[j].as_slice());
        }
        self.vertices.len() - 1
    }

    /// One fminsearch iteration on a sorted simplex; returns the action and the number of
    /// evaluations it used. The simplex is sorted again afterwards.
    pub fn iterate(&mut self, f: &mut impl FnMut(&[f64]) -> f64) -> (Action, usize) {
        let n = self.vertices.len() - 1;
        let xbar = self.centroid();
        let xr = self.along(&xbar, 1.0);
        let fxr = f(xr.as_slice());
        let mut used = 1;
        let action = if fxr < self.values[0] {
            let xe = self.along(&xbar, 2.0);
            let fxe = f(xe.as_slice());
            used += 1;
            if fxe < fxr {
                self.replace_worst(xe, fxe);
                Action::Expand
            } else {
                self.replace_worst(xr, fxr);
                Action::Reflect
            }
        } else if fxr < self.values[n - 1] {
            self.replace_worst(xr, fxr);
            Action::Reflect
        } else if fxr < self.values[n] {
            let xc = self.along(&xbar, 0.5);
            let fxc = f(xc.as_slice());
            used += 1;
            if fxc <= fxr {
                self.replace_worst(xc, fxc);
                Action::ContractOutside
            } else {
                used += self.shrink(f);
                Action::Shrink
            }
        } else {
            let xcc = self.along(&xbar, -0.5);
            let fxcc = f(xcc.as_slice());
            used += 1;
            if fxcc < self.values[n] {
                self.replace_worst(xcc, fxcc);
                Action::ContractInside
            } else {
                used += self.shrink(f);
                Action::Shrink
            }
        };
        self.sort();
        (action, used)
    }
}

/// Bounds by clamping with an exact penalty: outside `[lo, hi]` the objective is evaluated
/// at the clamped point plus `1e6 ·` the sum of the excesses relative to each range. The
/// penalty is linear (exact), so a minimiser never sits outside the box, and the objective
/// is never asked for a meaningless design (a negative ratio).
pub fn bounded<'a>(
    lo: &'a [f64],
    hi: &'a [f64],
    mut f: impl FnMut(&[f64]) -> f64 + 'a,
) -> impl FnMut(&[f64]) -> f64 + 'a {
    let mut buf = vec![0.0; lo.len()];
    move |x: &[f64]| {
        let mut excess = 0.0;
        for j in 0..x.len() {
            buf[j] = x[j].clamp(lo[j], hi[j]);
            excess += (x[j] - buf[j]).abs() / (hi[j] - lo[j]);
        }
        f(&buf) + 1e6 * excess
    }
}

/// Clamp a point into the box (the reported optimum of a bounded search).
pub fn clamp_into(x: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    x.iter().zip(lo.iter().zip(hi)).map(|(x, (l, h))| x.clamp(*l, *h)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rosenbrock(x: &[f64]) -> f64 {
        100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2)
    }

    #[test]
    fn rosenbrock_from_matlab_start() {
        // MATLAB's documented example: fminsearch(banana, [-1.2, 1]) -> [1.0000, 1.0000].
        let r = NelderMead::new().minimize(rosenbrock, &[-1.2, 1.0]);
        assert_eq!(r.termination, Termination::Converged);
        assert!((r.x[0] - 1.0).abs() < 1e-3 && (r.x[1] - 1.0).abs() < 1e-3, "{:?}", r.x);
        assert!(r.value < 1e-7);
        // MATLAB reports 85 iterations and 159 function evaluations for this example.
        assert_eq!((r.iterations, r.evaluations), (85, 159));
    }

    #[test]
    fn quadratic_known_minimum() {
        let f = |x: &[f64]| (x[0] - 3.0).powi(2) + 2.0 * (x[1] + 1.0).powi(2) + 0.5 * (x[2] - 0.5).powi(2);
        let r = NelderMead::new()
            .with_tol_x(1e-8)
            .unwrap()
            .with_tol_fun(1e-12)
            .unwrap()
            .with_max_evals(5000)
            .unwrap()
            .with_max_iter(5000)
            .unwrap()
            .minimize(f, &[0.0, 0.0, 0.0]);
        assert_eq!(r.termination, Termination::Converged);
        for (x, e) in r.x.iter().zip([3.0, -1.0, 0.5]) {
            assert!((x - e).abs() < 1e-6, "{:?}", r.x);
        }
    }

    #[test]
    fn one_step_reflects_and_expands() {
        // f = x² + y²; simplex (1,1), (2,1), (1,2): centroid (1.5,1) of the two best... the
        // worst is (1,2) with value 5 (tie (2,1)=5; stable sort keeps (2,1) first).
        let mut f = |x: &[f64]| x[0] * x[0] + x[1] * x[1];
        let mut s = Simplex {
            vertices: vec![
                DVector::from_vec(vec![1.0, 1.0]),
                DVector::from_vec(vec![2.0, 1.0]),
                DVector::from_vec(vec![1.0, 2.0]),
            ],
            values: vec![2.0, 5.0, 5.0],
        };
        // xbar = (1.5, 1); xr = 2·xbar − (1,2) = (2, 0), f = 4: not < 2, < 5 → reflect.
        let (a, used) = s.iterate(&mut f);
        assert_eq!((a, used), (Action::Reflect, 1));
        assert_eq!(s.vertices[0].as_slice(), &[1.0, 1.0]);
        assert_eq!(s.vertices[1].as_slice(), &[2.0, 0.0]);
        assert_eq!(s.vertices[2].as_slice(), &[2.0, 1.0]);
        // From (0,0)... a simplex far from the minimum expands.
        let mut s = Simplex {
            vertices: vec![
                DVector::from_vec(vec![3.0, 3.0]),
                DVector::from_vec(vec![4.0, 3.0]),
                DVector::from_vec(vec![3.0, 4.0]),
            ],
            values: vec![18.0, 25.0, 25.0],
        };
        // xbar (3.5,3); xr (4,2) f=20 ≥ 18 → reflect (20 < 25).
        let (a, _) = s.iterate(&mut f);
        assert_eq!(a, Action::Reflect);
        let mut g = |x: &[f64]| x[0] + x[1];
        let mut s = Simplex {
            vertices: vec![
                DVector::from_vec(vec![0.0, 0.0]),
                DVector::from_vec(vec![1.0, 0.0]),
                DVector::from_vec(vec![0.0, 1.0]),
            ],
            values: vec![0.0, 1.0, 1.0],
        };
        // xbar (0.5, 0); xr (1,-1) f=0 not < 0 → reflect; then linear g keeps improving.
        let (a, _) = s.iterate(&mut g);
        assert_eq!(a, Action::Reflect);
        let (a, used) = s.iterate(&mut g);
        // sorted: (0,0)=0,(1,-1)=0,(1,0)=1; xbar (0.5,-0.5); xr (0,-1)=-1 < 0 → expand to
        // (-0.5,-1.5) = -2 < -1 → expand.
        assert_eq!((a, used), (Action::Expand, 2));
        assert_eq!(s.vertices[0].as_slice(), &[-0.5, -1.5]);
    }

    #[test]
    fn contraction_and_shrink() {
        let mut f = |x: &[f64]| (x[0] * x[0] + x[1] * x[1]).sqrt();
        // Minimum inside the simplex near the best vertex: reflection overshoots.
        let mut s = Simplex {
            vertices: vec![
                DVector::from_vec(vec![0.1, 0.0]),
                DVector::from_vec(vec![-0.2, 0.1]),
                DVector::from_vec(vec![0.0, -0.5]),
            ],
            values: vec![0.1, 0.223_606_797_749_979, 0.5],
        };
        let (a, _) = s.iterate(&mut f);
        // xbar (-0.05, 0.05); xr (-0.1, 0.6) f≈0.608 ≥ 0.5 → inside contraction at (-0.025, -0.225).
        assert_eq!(a, Action::ContractInside);
        assert!(s.vertices.iter().any(|v| (v[0] + 0.025).abs() < 1e-15 && (v[1] + 0.225).abs() < 1e-15));
        // A function that punishes everything but the best vertex forces a shrink.
        let mut spike = |x: &[f64]| match (x[0], x[1]) {
            (0.0, 0.0) => 0.0,
            (1.0, 0.0) | (0.0, 1.0) => 11.0,
            _ => 100.0,
        };
        let mut s = Simplex {
            vertices: vec![
                DVector::from_vec(vec![0.0, 0.0]),
                DVector::from_vec(vec![1.0, 0.0]),
                DVector::from_vec(vec![0.0, 1.0]),
            ],
            values: vec![0.0, 11.0, 11.0],
        };
        let (a, used) = s.iterate(&mut spike);
        assert_eq!((a, used), (Action::Shrink, 4));
        assert_eq!(s.vertices[0].as_slice(), &[0.0, 0.0]);
        assert!(s.vertices[1..].iter().all(|v| v.amax() <= 0.5));
    }

    #[test]
    fn bounds_hold_the_search_in_the_box() {
        // Unconstrained minimum at (−2, 5); box [0, 10] × [0, 3] → optimum at (0, 3).
        let lo = [0.0, 0.0];
        let hi = [10.0, 3.0];
        let mut calls_outside = 0;
        let f = |x: &[f64]| {
            if x[0] < 0.0 || x[1] > 3.0 {
                calls_outside += 1;
            }
            (x[0] + 2.0).powi(2) + (x[1] - 5.0).powi(2)
        };
        let r = NelderMead::new().minimize(bounded(&lo, &hi, f), &[5.0, 1.0]);
        let x = clamp_into(&r.x, &lo, &hi);
        assert!(x[0].abs() < 1e-3 && (x[1] - 3.0).abs() < 1e-3, "{x:?}");
        assert_eq!(calls_outside, 0, "the objective saw a point outside the box");
    }

    #[test]
    fn deterministic_and_rejects_bad_settings() {
        let a = NelderMead::new().minimize(rosenbrock, &[-1.2, 1.0]);
        let b = NelderMead::new().minimize(rosenbrock, &[-1.2, 1.0]);
        assert_eq!(a, b);
        assert!(NelderMead::new().with_tol_x(0.0).is_err());
        assert!(NelderMead::new().with_tol_fun(f64::NAN).is_err());
        assert!(NelderMead::new().with_max_evals(0).is_err());
    }
}
