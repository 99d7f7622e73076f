//! Model tests: each force term, the couplings, the traction limit, and the motor frame
//! (eq. 13) against the body frame (eq. 5).

use std::path::Path;

use drivespace::model::dynamics::Coeffs;
use drivespace::model::params::ParamPath;
use drivespace::model::{Config, DriveAxle, steady_top_speed};
use drivespace::scan::Scan;

use crate::common;
use drivespace::sim::{SimSettings, StopRule, simulate, simulate_trace};

fn mini() -> Scan {
    Scan::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/mini-cooper-se.toml"), &[]).unwrap()
}

fn tesla() -> Scan {
    Scan::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/tesla-s-p85.toml"), &[]).unwrap()
}

fn cfg_with(scan: &Scan, sets: &[(ParamPath, f64)]) -> Config {
    let mut d = scan.nominal.clone();
    for (p, v) in sets {
        d.set(*p, *v);
    }
    d.resolve().unwrap()
}

#[test]
fn rolling_resistance_with_speed_term() {
    let scan = mini();
    let base = cfg_with(&scan, &[(ParamPath::DragCoefficient, 0.0)]);
    let c = Coeffs::new(&base);
    let m2g = base.m2_kg * 9.81;
    for v in [0.0, 10.0, 44.72] {
        let expect = 0.01 * (1.0 + 3.6 * v / 161.0) * m2g;
        assert!((c.resistance_n(v) - expect).abs() < 1e-9 * expect, "F_r({v})");
    }
}

#[test]
fn drag_with_wind_and_grade() {
    let scan = mini();
    let no_roll = cfg_with(&scan, &[(ParamPath::RollingCoefficient, 0.0)]);
    let c = Coeffs::new(&no_roll);
    let k = 0.5 * 1.225 * 0.3 * 2.1;
    assert!((c.resistance_n(20.0) - k * 400.0).abs() < 1e-9);
    // A 5 m/s tailwind: relative air speed 15 m/s; faster than the car: drag pushes.
    let tail = Coeffs::new(&cfg_with(&scan, &[(ParamPath::RollingCoefficient, 0.0), (ParamPath::WindSpeed, 5.0)]));
    assert!((tail.resistance_n(20.0) - k * 225.0).abs() < 1e-9);
    assert!((tail.resistance_n(2.0) + k * 9.0).abs() < 1e-9);
    // 10 % grade: m2 g sin(atan(0.1)).
    let hill = cfg_with(&scan, &[(ParamPath::RollingCoefficient, 0.0), (ParamPath::GradePercent, 10.0)]);
    let expect = hill.m2_kg * 9.81 * (0.1f64).atan().sin();
    assert!((Coeffs::new(&hill).resistance_n(0.0) - expect).abs() < 1e-9);
    // Uphill is slower.
    let st = SimSettings::paper(30.0);
    let flat = simulate(&no_roll, &st, StopRule::AllEvents).speed_event_s(0).unwrap();
    let up = simulate(&hill, &st, StopRule::AllEvents).speed_event_s(0).unwrap();
    assert!(up > flat + 0.3, "uphill t100 {up} vs flat {flat}");
}

#[test]
fn friction_torque_only_when_moving() {
    let scan = tesla();
    let cfg = scan.nominal.resolve().unwrap();
    let c = Coeffs::new(&cfg);
    let k = cfg.speed_factor();
    // Standstill: sign(0) = 0, no friction.
    assert!((c.traction_n(600.0, 0.0, 0.0) - 600.0 * k).abs() < 1e-9);
    assert!((c.traction_n(600.0, 1.0, 0.0) - (600.0 - 18.0) * k).abs() < 1e-9);
    // Efficiency form: M_mu = M_max (1 - eta) on the Mini.
    let m = mini().nominal.resolve().unwrap();
    assert!((m.friction_torque_nm - 370.0 * 0.03).abs() < 1e-9);
}

#[test]
fn couplings_follow_power() {
    let scan = mini();
    let cfg = cfg_with(&scan, &[(ParamPath::MaxTorque, 509.0), (ParamPath::GearRatio, 10.56)]);
    assert!((cfg.p_n_w - 203_600.0).abs() < 1e-6);
    assert!((cfg.m2_kg - 1484.3).abs() < 1e-9);
    assert!((cfg.rotor_inertia_kg_m2 - 0.1018).abs() < 1e-12);
    assert!((cfg.m1_kg - 0.1018 * 4.0 * 10.56f64.powi(2) / 0.616f64.powi(2)).abs() < 1e-9);
    assert!((cfg.m_total_kg - (cfg.m1_kg + cfg.m2_kg + 80.0)).abs() < 1e-12);
}

fn with_traction(scan: &Scan, drive: DriveAxle) -> Config {
    let mut d = scan.nominal.clone();
    d.set(ParamPath::MaxTorque, 500.0);
    d.set(ParamPath::GearRatio, 10.0);
    let drive = if drive == DriveAxle::Rear { "rear" } else { "front" };
    d.with_traction(1.0, 0.6, 0.55, 2.5, drive).resolve().unwrap()
}

/// At the clip, the force equals mu times the axle load implied by the resulting
/// acceleration (the closed form solves the load-transfer loop exactly).
#[test]
fn traction_limit_is_self_consistent_and_off_by_default() {
    let scan = mini();
    for drive in [DriveAxle::Front, DriveAxle::Rear] {
        let cfg = with_traction(&scan, drive);
        let c = Coeffs::new(&cfg);
        let v = 5.0;
        let res = c.resistance_n(v);
        let f = c.traction_n(500.0, v, res);
        let a = (f - res) / cfg.m_total_kg;
        let s = if drive == DriveAxle::Rear { 1.0 } else { -1.0 };
        let n = cfg.m2_kg * 9.81 * 0.6 + s * cfg.m2_kg * a * 0.55 / 2.5;
        assert!((f - n).abs() < 1e-6 * n, "{drive:?}: F {f} vs mu N {n}");
        assert!(f < 500.0 * c.speed_factor - c.friction_force_n, "the limit binds at 500 Nm");
    }
    let st = SimSettings::paper(30.0);
    let free = mini().nominal.resolve().unwrap();
    assert!(free.traction.is_none());
    let slow = simulate(&with_traction(&scan, DriveAxle::Front), &st, StopRule::AllEvents).speed_event_s(0).unwrap();
    let fast = simulate(&with_traction(&scan, DriveAxle::Rear), &st, StopRule::AllEvents).speed_event_s(0).unwrap();
    assert!(slow > fast, "front drive loses load when accelerating: {slow} vs {fast}");
}

/// Motor frame (eq. 13) vs body frame (eq. 5), Euler with the same clamp: identical
/// trajectories to rounding.
#[test]
fn motor_frame_matches_body_frame() {
    for scan in [tesla(), mini()] {
        let cfg = scan.nominal.resolve().unwrap();
        let st = SimSettings::paper(40.0);
        let (_, trace) = simulate_trace(&cfg, &st);
        let k = cfg.speed_factor();
        let w_max = cfg.curve.max_speed_rad_s();
        let mut w: f64 = 0.0;
        let mut worst: f64 = 0.0;
        for p in trace.iter().skip(1) {
            w = (w + st.dt_s * Coeffs::motor_frame_dw_dt(&cfg, w)).min(w_max).max(0.0);
            worst = worst.max((w / k - p.v_m_s).abs());
        }
        assert!(worst < 1e-9, "{}: body vs motor frame differ by {worst} m/s", scan.name);
    }
}

#[test]
fn top_speed_power_and_speed_limited() {
    let scan = tesla();
    let power = cfg_with(&scan, &[(ParamPath::GearRatio, 3.73)]);
    let (v, lim) = steady_top_speed(&power);
    assert_eq!(lim.as_str(), "power");
    let c = Coeffs::new(&power);
    assert!(c.net_force_n(&power, v).abs() < 1e-6, "net force at vmax");
    let speed = scan.nominal.resolve().unwrap();
    let (v, lim) = steady_top_speed(&speed);
    assert_eq!(lim.as_str(), "speed");
    assert!((v - speed.speed_cap_m_s()).abs() < 1e-12);
}

#[test]
fn table_curve_matches_equivalent_pmsm() {
    // A PMSM sampled finely as a table, scaled to the same M_max, gives nearly the same run.
    let scan = mini();
    let cfg = scan.nominal.resolve().unwrap();
    let pts: Vec<String> = (0..=240)
        .map(|j| {
            let w = 5.0 * j as f64;
            format!("[{w}, {}]", cfg.curve.torque_nm(w) * 2.0)
        })
        .collect();
    let dir = common::tmp("table");
    let path = common::mini_with_table(&dir, &format!("[{}]", pts.join(", ")));
    let t = Scan::load(&path, &[]).unwrap();
    let tcfg = t.nominal.resolve().unwrap();
    let st = SimSettings::paper(30.0);
    let a = simulate(&cfg, &st, StopRule::AllEvents);
    let b = simulate(&tcfg, &st, StopRule::AllEvents);
    let (ta, tb) = (a.speed_event_s(0).unwrap(), b.speed_event_s(0).unwrap());
    assert!((ta - tb).abs() < 0.01, "pmsm {ta} vs table {tb}");
    // Peak power of the sampled table is P_N of the curve, up to the chords of 1/w lying
    // above the hyperbola between points (1e-4 relative here).
    assert!((tcfg.p_n_w - cfg.p_n_w).abs() < 1e-4 * cfg.p_n_w, "{} vs {}", tcfg.p_n_w, cfg.p_n_w);
    std::fs::remove_dir_all(&dir).ok();
}
