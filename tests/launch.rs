//! The launch torque ramp (`vehicle.launch_ramp_s`): its closed form on every simulator, the
//! lockstep against the reference bit for bit (with a gearbox and the other options), GPU
//! parity, and bad values.

use drivespace::model::{Coeffs, V100_M_S};
use drivespace::sim::select::Backend;
use drivespace::sim::{StopRule, cpu, simulate};

use crate::common::{bin, gpu, grid, load};

const MINI: &str = "scans/mini-cooper-se.toml";

/// No resistance, no friction, a constant torque to beyond 100 km/h (i = 4 keeps the motor
/// below its corner speed) and a ramp of `r`: `a = a0 t / r` for `t < r`, then `a0`, so
/// `t100 = V / a0 + r / 2`. The per-step factor is the ramp's mean over the step, so the
/// scheme gives this to rounding (RK4 is exact for a piecewise-constant acceleration, and
/// Euler too for the speed). The GPU agrees within 1 ms.
#[test]
fn a_launch_ramp_costs_half_its_time() {
    for (r, integrator) in [(0.5, "euler"), (0.37, "rk4"), (2.0, "rk4")] {
        let sets = [
            "vehicle.gear_ratio=4".to_string(),
            "vehicle.drag_coefficient=0".into(),
            "vehicle.rolling_coefficient=0".into(),
            "vehicle.drive_efficiency=1".into(),
            format!("vehicle.launch_ramp_s={r}"),
            format!("simulation.integrator={integrator:?}"),
        ];
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        let scan = load(MINI, &sets);
        let cfg = scan.nominal.resolve().unwrap();
        let k = cfg.speed_factor();
        assert!(k * V100_M_S < 400.0, "constant torque to 100 km/h");
        let a0 = cfg.curve.peak_torque_nm() * k / cfg.m_total_kg;
        let want = V100_M_S / a0 + r / 2.0;
        let t = simulate(&cfg, &scan.settings, StopRule::AllEvents).speed_event_s(0).unwrap();
        // 0.37 s is not a whole number of steps: the step where the ramp ends averages it
        // only approximately (at most a ramp step's worth, dt² a0 / r, of speed).
        let tol = if (r / 0.01f64).fract().abs() < 1e-9 || (r / 0.01f64).fract() > 1.0 - 1e-9 { 1e-9 } else { 1e-4 };
        assert!((t - want).abs() < tol, "ramp {r} s ({integrator}): t100 {t} vs {want}");
        let coeffs = [Coeffs::new(&cfg)];
        let lock = cpu::run_lockstep(&coeffs, &scan.settings, StopRule::AllEvents, &|_| {});
        assert_eq!(lock[0].speed_event_s(0), Some(t), "the lockstep is the reference bit for bit");
        if let Some(g) = gpu() {
            let got = Backend::Gpu(g)
                .run(std::slice::from_ref(&cfg), &coeffs, &scan.settings, StopRule::AllEvents, &|_| {})
                .unwrap();
            let tg = got[0].speed_event_s(0).unwrap();
            assert!((tg - want).abs() < 1e-3, "GPU t100 {tg} vs {want}");
        }
    }
}

/// Ramp, battery limit, wind and a tyre limit together, on a single ratio and on a two-speed
/// gearbox: the lockstep equals the reference bit for bit; the GPU is within its parity
/// tolerances (tests/gpu.rs), and without the ramp nothing changes.
#[test]
fn lockstep_and_gpu_with_a_launch_ramp() {
    let mut sets = vec!["vehicle.launch_ramp_s=0.6", "battery.max_discharge_power_kw=150", "vehicle.wind_speed_m_s=-2"];
    sets.extend(crate::common::FRONT_TRACTION);
    for (file, extra) in
        [(MINI, vec!["simulation.t_end_s=20"]), ("scans/two-speed.toml", vec!["simulation.integrator=\"rk4\""])]
    {
        let mut all = sets.clone();
        all.extend(extra);
        let scan = load(file, &all);
        let configs = if file == MINI {
            grid(&scan, (3.0, 20.0, 13), (150.0, 700.0, 9))
        } else {
            crate::common::grid_of(
                &scan,
                (drivespace::model::params::ParamPath::GearRatio0, 10.0, 20.0, 9),
                (drivespace::model::params::ParamPath::GearRatio1, 5.0, 9.0, 7),
            )
        };
        let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
        // The CPU backend: the lockstep (with its gearbox blocks for the two-speed car).
        let lock = Backend::Cpu.run(&configs, &coeffs, &scan.settings, StopRule::RunToEnd, &|_| {}).unwrap();
        for (c, (cfg, got)) in configs.iter().zip(&lock).enumerate() {
            let want = simulate(cfg, &scan.settings, StopRule::RunToEnd);
            assert_eq!(got.speed_events_s(), want.speed_events_s(), "{file} cell {c}");
            assert_eq!((got.v_end_m_s, got.s_end_m), (want.v_end_m_s, want.s_end_m), "{file} cell {c}");
            assert_eq!(got.shift_speed_m_s(), want.shift_speed_m_s(), "{file} cell {c}");
        }
        if let Some(g) = gpu() {
            let want = &lock;
            let got = Backend::Gpu(g).run(&configs, &coeffs, &scan.settings, StopRule::RunToEnd, &|_| {}).unwrap();
            for (c, (a, b)) in want.iter().zip(&got).enumerate() {
                for (x, y) in a.speed_events_s().iter().zip(&b.speed_events_s()) {
                    if let (Some(x), Some(y)) = (x, y) {
                        assert!((x - y).abs() < 2e-3, "{file} cell {c}: {x} vs {y}");
                    }
                }
                assert!((a.v_end_m_s - b.v_end_m_s).abs() < 0.01, "{file} cell {c}");
            }
        }
    }
}

#[test]
fn bad_launch_ramps_are_input_errors() {
    for (set, needle) in [
        ("vehicle.launch_ramp_s=-0.1", "vehicle.launch_ramp_s = -0.1: must be >= 0"),
        ("vehicle.launch_ramp_s=nan", "vehicle.launch_ramp_s = NaN"),
        ("vehicle.launch_ramp_s=30", "vehicle.launch_ramp_s = 30: must be at most 10 s"),
    ] {
        let o = bin().args(["simulate", MINI, "--set", set]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
}

/// The 80–120 km/h elasticity (`simulation.elasticity = true`): with no resistance or
/// friction and constant torque to beyond 120 km/h, `t80_120 = (120 − 80)/3.6 / a0`; the
/// lockstep gives the reference's bit for bit, the GPU within 1 ms, and a file's own speed
/// targets keep their places beside it.
#[test]
fn the_elasticity_closed_form_on_every_simulator() {
    let sets = [
        "vehicle.gear_ratio=3.5",
        "vehicle.drag_coefficient=0",
        "vehicle.rolling_coefficient=0",
        "vehicle.drive_efficiency=1",
        "simulation.elasticity=true",
        "simulation.speed_targets=[{name=\"t_50kmh_s\", speed_m_s=13.8889}]",
    ];
    let scan = load(MINI, &sets);
    let cfg = scan.nominal.resolve().unwrap();
    let k = cfg.speed_factor();
    assert!(k * 120.0 / 3.6 < 400.0, "constant torque to 120 km/h");
    let a0 = cfg.curve.peak_torque_nm() * k / cfg.m_total_kg;
    let want = 40.0 / 3.6 / a0;
    let id = scan.metric_names.find("t80_120_s").unwrap();
    let user = scan.metric_names.find("t_50kmh_s").unwrap();
    let out = simulate(&cfg, &scan.settings, StopRule::AllEvents);
    let m = drivespace::metrics::Metrics::new(&cfg, &out);
    let t = m.value(id).unwrap();
    assert!((t - want).abs() < 1e-9, "t80_120 {t} vs {want}");
    assert!((m.value(user).unwrap() - 13.8889 / a0).abs() < 1e-9, "the file's target keeps its place");
    let coeffs = [Coeffs::new(&cfg)];
    let lock = cpu::run_lockstep(&coeffs, &scan.settings, StopRule::AllEvents, &|_| {});
    assert_eq!(lock[0].speed_events_s(), out.speed_events_s(), "the lockstep is the reference bit for bit");
    if let Some(g) = gpu() {
        let got = Backend::Gpu(g)
            .run(std::slice::from_ref(&cfg), &coeffs, &scan.settings, StopRule::AllEvents, &|_| {})
            .unwrap();
        let mg = drivespace::metrics::Metrics::new(&cfg, &got[0]);
        assert!((mg.value(id).unwrap() - want).abs() < 1e-3, "GPU t80_120 {:?} vs {want}", mg.value(id));
    }
    // Off by default: no column, no extra events.
    let plain = load(MINI, &[]);
    assert!(plain.metric_names.find("t80_120_s").is_none() && plain.settings.speed_targets_m_s.len() == 1);
    // Three targets of the file's own still fit beside it.
    let four = "simulation.speed_targets=[{name=\"a\", speed_m_s=5.0}, {name=\"b\", speed_m_s=6.0}, {name=\"c\", speed_m_s=7.0}, {name=\"d\", speed_m_s=8.0}]";
    let o = bin().args(["validate", MINI, "--set", "simulation.elasticity=true", "--set", four]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at most 3 besides t100"));
}
