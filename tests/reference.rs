//! Reproduction tests: drivespace against the independent implementation of the same model
//! (`tests/data/paper-cases.json`, copied from `shared/reference/`), and every row of
//! SPEC §7 within its stated tolerance.

use std::path::Path;

use drivespace::metrics::Metrics;
use drivespace::model::params::ParamPath;
use drivespace::model::{Config, Curve, Design, ZoneCurve};
use drivespace::scan::Scan;
use drivespace::sim::{EventMode, Integrator, SimSettings, StopRule, simulate, simulate_trace};
use serde_json::Value;

fn cases() -> Value {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/paper-cases.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("missing {k}"))
}

/// Build a design from a reference case's parameter set.
fn design(p: &Value) -> Design {
    use ParamPath as P;
    let c = &p["curve"];
    let im = c["kind"].as_str().unwrap() == "im3";
    let mut keys = vec![
        (P::MaxTorque, f(c, "M_max")),
        (P::BaseSpeed, if im { f(c, "w1") } else { f(c, "w_N") }),
        (P::MaxSpeed, f(c, "w_max")),
        (P::GearRatio, f(p, "i")),
        (P::BodyMass, f(p, "m2")),
        (P::RotatingMass, f(p, "m3")),
        (P::RotorInertia, f(p, "J1")),
        (P::DragCoefficient, f(p, "Cd")),
        (P::FrontalArea, f(p, "A")),
        (P::WheelDiameter, f(p, "d_w")),
        (P::RollingCoefficient, f(p, "f0")),
    ];
    if im {
        keys.push((P::ConstantPowerEnd, f(c, "w2")));
    }
    if let Some(eta) = p["eta"].as_f64() {
        keys.push((P::DriveEfficiency, eta));
    }
    if let Some(m) = p["M_mu"].as_f64() {
        keys.push((P::FrictionTorque, m));
    }
    Design::of(if im { "induction" } else { "pmsm" }, &keys)
}

fn settings(integrator: Integrator, dt: f64, t_end: f64) -> SimSettings {
    let mut s = SimSettings::paper(t_end);
    s.integrator = integrator;
    s.dt_s = dt;
    s.speed_targets_m_s.push(26.8224);
    s
}

fn rel_close(a: f64, b: f64, tol: f64, what: &str) {
    let scale = b.abs().max(1.0);
    assert!((a - b).abs() <= tol * scale, "{what}: drivespace {a} vs reference {b} (rel tol {tol})");
}

/// Every case, both schemes: events, end state, top speed, derived masses, and the
/// trajectory samples agree with the independent implementation to 1e-9 relative (the same
/// scheme in f64; README of shared/reference).
#[test]
fn all_reference_cases_match_to_1e9() {
    let data = cases();
    let mut checked = 0;
    for case in data["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let cfg: Config = design(&case["params"]).resolve().unwrap();
        let t_end = f(case, "t_end");
        for (run, integ, dt) in [("euler_dt0.01", Integrator::Euler, 0.01), ("rk4_dt0.001", Integrator::Rk4, 0.001)] {
            let r = &case["runs"][run];
            let st = settings(integ, dt, t_end);
            let (out, trace) = simulate_trace(&cfg, &st);
            let m = Metrics::new(&cfg, &out);
            let w = format!("{name} {run}");
            rel_close(m.speed_time_s[0].unwrap(), f(r, "t100"), 1e-9, &format!("{w} t100"));
            rel_close(m.speed_time_s[1].unwrap(), f(r, "t60mph"), 1e-9, &format!("{w} t60mph"));
            rel_close(m.distance_time_s[0].unwrap(), f(r, "t_quarter"), 1e-9, &format!("{w} t_quarter"));
            rel_close(m.distance_speed_m_s[0].unwrap(), f(r, "v_quarter"), 1e-9, &format!("{w} v_quarter"));
            rel_close(m.v_end_m_s, f(r, "v_end"), 1e-9, &format!("{w} v_end"));
            rel_close(m.s_end_m, f(r, "s_end"), 1e-9, &format!("{w} s_end"));
            rel_close(m.v_peak_m_s, f(r, "v_peak"), 1e-9, &format!("{w} v_peak"));
            rel_close(m.vmax_m_s, f(r, "vmax_steady"), 1e-9, &format!("{w} vmax"));
            assert_eq!(m.vmax_limited_by.as_str(), r["vmax_limited"].as_str().unwrap(), "{w} vmax limit");
            rel_close(m.m1_kg, f(r, "m1"), 1e-12, &format!("{w} m1"));
            rel_close(m.m_total_kg, f(r, "m"), 1e-12, &format!("{w} m"));
            rel_close(m.p_n_w, f(r, "P_N"), 1e-12, &format!("{w} P_N"));
            rel_close(cfg.friction_torque_nm, f(r, "M_mu"), 1e-12, &format!("{w} M_mu"));
            rel_close(m.v_cap_m_s, f(r, "v_cap"), 1e-12, &format!("{w} v_cap"));
            assert_eq!(out.steps_run as f64, f(r, "n_steps"), "{w} steps");
            for (t, sample) in r["samples"].as_object().unwrap() {
                let t: f64 = t.parse().unwrap();
                let k = (t / dt).round() as usize;
                let p = trace[k];
                assert!((p.t_s - t).abs() < 1e-9);
                rel_close(p.v_m_s, f(sample, "v"), 1e-9, &format!("{w} v({t})"));
                rel_close(p.s_m, f(sample, "s"), 1e-9, &format!("{w} s({t})"));
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 18);
}

use crate::common::repo;

/// SPEC §7, Tesla at the catalog ratio: 0–60 mph, 0–100 km/h, quarter mile, top speed.
#[test]
fn tesla_nominal_rows() {
    let scan = Scan::load(&repo("scans/tesla-s-p85.toml"), &[]).unwrap();
    let cfg = scan.nominal.resolve().unwrap();
    let m = Metrics::new(&cfg, &simulate(&cfg, &scan.settings, StopRule::RunToEnd));
    let t60 = scan.metric_names.find("t_60mph_s").unwrap();
    assert!((m.value(t60).unwrap() - 4.339).abs() <= 0.005, "0-60 mph {:?}", m.value(t60));
    assert!((m.speed_time_s[0].unwrap() - 4.562).abs() <= 0.005);
    assert!((m.distance_time_s[0].unwrap() - 12.947).abs() <= 0.005);
    let v_q_mph = m.distance_speed_m_s[0].unwrap() / 0.44704;
    assert!((v_q_mph - 107.7).abs() <= 0.05, "v_quarter {v_q_mph} mph");
    assert!((m.vmax_m_s - 59.90).abs() <= 0.05);
    assert_eq!(m.vmax_limited_by.as_str(), "speed");
}

fn optimum(file: &str, objective: &str, sets: &[&str]) -> drivespace::scan::Optimum {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let scan = Scan::load(&repo(file), &sets).unwrap();
    let k = scan.objective_index(objective).unwrap();
    let start: Vec<f64> = scan.design_vars.iter().map(|d| d.start).collect();
    drivespace::scan::refine::optimize(&scan, k, &start)
}

/// SPEC §7, Tesla optima from i = 9.73.
#[test]
fn tesla_optima() {
    let o = optimum("scans/tesla-s-p85.toml", "t_quarter", &[]);
    assert!((o.x[0] - 11.458).abs() <= 0.02, "argmin t_quarter i = {}", o.x[0]);
    assert!((o.objective - 12.850).abs() <= 0.005);
    let o = optimum("scans/tesla-s-p85.toml", "t100", &[]);
    assert!((o.x[0] - 14.47).abs() <= 0.1, "argmin t100 i = {}", o.x[0]);
    assert!((o.objective - 3.970).abs() <= 0.01);
    let o = optimum("scans/tesla-s-p85.toml", "vmax_100s", &[]);
    assert!((o.x[0] - 3.30).abs() <= 0.1, "argmax v(100 s) i = {}", o.x[0]);
    assert!((o.metrics.v_end_m_s - 86.43).abs() <= 0.05);
}

/// SPEC §7, Mini Table 1 rows from (370, 13), and the oracle's optima (`mini_optima`).
#[test]
fn mini_optima() {
    let j1 = optimum("scans/mini-cooper-se.toml", "j1", &[]);
    assert!((j1.metrics.speed_time_s[0].unwrap() - 4.000).abs() <= 0.005);
    // Any point of the t100 = 4 curve is optimal; from this start the model column lands here.
    assert!((j1.x[0] - 543.5).abs() <= 1.0 && (j1.x[1] - 8.559).abs() <= 0.02, "J1 {:?}", j1.x);
    let rows: [(&str, f64, f64, f64, f64, f64); 3] = [
        ("j2", 447.5, 12.291, 4.543, 15.37, 179.0e3),
        ("j2_3_35", 507.9, 11.980, 4.055, 14.91, 203.2e3),
        ("j3", 383.6, 6.697, 6.165, 14.51, 153.4e3),
    ];
    for (name, m_max, i, t100, tq, p_n) in rows {
        let o = optimum("scans/mini-cooper-se.toml", name, &[]);
        assert!((o.x[0] - m_max).abs() <= 1.0, "{name} M_max {}", o.x[0]);
        assert!((o.x[1] - i).abs() <= 0.02, "{name} i {}", o.x[1]);
        assert!((o.metrics.speed_time_s[0].unwrap() - t100).abs() <= 0.005, "{name} t100");
        assert!((o.metrics.distance_time_s[0].unwrap() - tq).abs() <= 0.01, "{name} t_quarter");
        // P_N = M_max w_N: ±1 Nm at w_N = 400 rad/s is ±400 W, plus the table's rounding.
        assert!((o.metrics.p_n_w - p_n).abs() <= 500.0, "{name} P_N {}", o.metrics.p_n_w);
    }
    // The oracle's own optima: same start, same fminsearch -> the same point to 1e-4 relative.
    let data = cases();
    for opt in data["mini_optima"].as_array().unwrap() {
        let name = match (opt["kind"].as_str().unwrap(), f(opt, "t_opt")) {
            ("J1", _) => "j1",
            ("J2", 4.0) => "j2",
            ("J2", _) => "j2_3_35",
            _ => "j3",
        };
        let o = optimum("scans/mini-cooper-se.toml", name, &[]);
        let x = opt["x_opt"].as_array().unwrap();
        for (j, (got, want)) in o.x.iter().zip(x).enumerate() {
            rel_close(*got, want.as_f64().unwrap(), 1e-4, &format!("{name} x[{j}]"));
        }
        let nfev = f(opt, "nfev") as i64;
        assert!((o.evaluations as i64 - nfev).abs() <= 2, "{name}: {} evaluations vs oracle {nfev}", o.evaluations);
    }
}

/// The paper-fidelity variant (f0 = 0, sampled events) reproduces Table 1's J1 row.
#[test]
fn mini_paper_variant_reproduces_j1_row() {
    let o = optimum("scans/mini-cooper-se-paper.toml", "j1", &[]);
    assert!((o.x[0] - 509.0).abs() <= 1.0 && (o.x[1] - 10.53).abs() <= 0.02, "paper J1 {:?}", o.x);
    // The same through --set on the main file.
    let o2 = optimum("scans/mini-cooper-se.toml", "j1", &["vehicle.rolling_coefficient=0", "simulation.events=sample"]);
    assert_eq!(o.x, o2.x);
}

/// Closed form: constant tractive force, no drag, rolling, friction or rotor: a = F/m.
#[test]
fn analytic_constant_force() {
    use ParamPath as P;
    let cfg = Design::of(
        "pmsm",
        &[
            (P::MaxTorque, 400.0),
            (P::BaseSpeed, 1e6),
            (P::MaxSpeed, 1e6),
            (P::GearRatio, 8.0),
            (P::BodyMass, 1500.0),
            (P::RotatingMass, 0.0),
            (P::RotorInertia, 0.0),
            (P::DragCoefficient, 0.0),
            (P::FrontalArea, 2.0),
            (P::WheelDiameter, 0.64),
            (P::RollingCoefficient, 0.0),
            (P::DriveEfficiency, 1.0),
        ],
    )
    .resolve()
    .unwrap();
    assert!(matches!(cfg.curve, Curve::Zones(ZoneCurve { .. })));
    let a = 400.0 * cfg.speed_factor() / cfg.m_total_kg;
    let t100 = (100.0 / 3.6) / a;
    let tq = (2.0 * 402.336 / a).sqrt();
    let run = |integ, dt| {
        let mut s = SimSettings::paper(30.0);
        s.integrator = integ;
        s.dt_s = dt;
        let out = simulate(&cfg, &s, StopRule::AllEvents);
        (out.speed_event_s(0).unwrap(), out.distance_event(0).unwrap().0)
    };
    // RK4 is exact for this polynomial trajectory; linear event interpolation inside a step
    // of 1e-4 s errs by at most a dt²/(8 v) ≈ 1e-10 s.
    let (t1, t2) = run(Integrator::Rk4, 1e-4);
    assert!((t1 - t100).abs() < 1e-9, "RK4 t100 {t1} vs {t100}");
    assert!((t2 - tq).abs() < 1e-9, "RK4 t_quarter {t2} vs {tq}");
    // Euler: v is exact (linear); s lags by a·t·dt/2, a first-order error in t_quarter.
    let errs: Vec<f64> = [0.01, 0.005, 0.0025].iter().map(|&dt| run(Integrator::Euler, dt).1 - tq).collect();
    assert!((run(Integrator::Euler, 0.01).0 - t100).abs() < 1e-9);
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!((ratio - 2.0).abs() < 0.05, "Euler error ratio {ratio} (errors {errs:?})");
    }
    assert!(errs[0] > 0.0 && errs[0] < 0.01);
}

/// Sampled events: the time is t_{k+1}, a multiple of dt at or after the interpolated time.
#[test]
fn sample_event_mode() {
    let scan = Scan::load(&repo("scans/tesla-s-p85.toml"), &[]).unwrap();
    let cfg = scan.nominal.resolve().unwrap();
    let mut st = scan.settings.clone();
    let interp = simulate(&cfg, &st, StopRule::AllEvents);
    st.events = EventMode::Sample;
    let sampled = simulate(&cfg, &st, StopRule::AllEvents);
    let (ti, ts) = (interp.speed_event_s(0).unwrap(), sampled.speed_event_s(0).unwrap());
    assert!(ts >= ti && ts - ti < 0.01 + 1e-12);
    assert!(((ts / 0.01).round() - ts / 0.01).abs() < 1e-9, "sampled time {ts} is not a step time");
}

/// The compact outcome: what is set reads back, an event not reached reads as `None` and
/// equals another not reached, and the record stays at 120 bytes (a 512 x 512 grid's result
/// under glibc's 32 MB mapping threshold).
#[test]
fn outcome_reads_back_what_was_set() {
    use drivespace::sim::{MAX_DISTANCE_TARGETS, MAX_SPEED_TARGETS, Outcome};
    let mut a = Outcome::new(30.0, 400.0, 31.0, 2000);
    assert_eq!(a.speed_events_s(), [None; MAX_SPEED_TARGETS]);
    assert_eq!(a.distance_events(), [None; MAX_DISTANCE_TARGETS]);
    assert_eq!(a.shift_speed_m_s(), None);
    let b = a;
    a.set_speed_event_s(1, Some(7.25));
    a.set_distance_event(0, Some((15.5, 41.0)));
    a.set_shift_speed_m_s(Some(12.0));
    assert_eq!((a.speed_event_s(0), a.speed_event_s(1)), (None, Some(7.25)));
    assert_eq!((a.distance_event(0), a.distance_event(1)), (Some((15.5, 41.0)), None));
    assert_eq!(a.shift_speed_m_s(), Some(12.0));
    assert_ne!(a, b);
    a.set_speed_event_s(1, None);
    a.set_distance_event(0, None);
    a.set_shift_speed_m_s(None);
    assert_eq!(a, b, "not reached equals not reached");
    assert_eq!(std::mem::size_of::<Outcome>(), 120);
}
