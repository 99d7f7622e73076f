//! The battery's power limits: closed forms (a power-limited launch, a cycle interval held at
//! the discharge limit, braking held at the charge limit), the CPU lockstep against the f64
//! reference bit for bit, GPU parity for both kernels, and bad values.

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::trace::{Interval, Trace};
use drivespace::model::{Coeffs, Config, TopSpeedLimit, V100_M_S, steady_top_speed};
use drivespace::sim::cycle::{run_cycle_lockstep, simulate_cycle};
use drivespace::sim::select::Backend;
use drivespace::sim::{StopRule, cpu, simulate};

use drivespace::model::params::ParamPath as P;

use crate::common::{bin, gpu, grid, grid_of, load};

const MINI: &str = "scans/mini-cooper-se.toml";

/// The Mini with every loss, resistance and auxiliary load removed, on a 60 kW battery.
const LOSSLESS: [&str; 13] = [
    "vehicle.gear_ratio=9",
    "vehicle.drag_coefficient=0",
    "vehicle.rolling_coefficient=0",
    "vehicle.drive_efficiency=1",
    "motor.losses.copper=0",
    "motor.losses.iron=0",
    "motor.losses.eddy=0",
    "motor.losses.constant=0",
    "motor.losses.inverter=0",
    "battery.aux_power_w=0",
    "battery.max_discharge_power_kw=60",
    "simulation.integrator=rk4",
    "simulation.t_end_s=40",
];

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

fn trace(points: &[(f64, f64)]) -> Trace {
    let mut csv = String::from("time_s,speed_m_s\n");
    for (t, v) in points {
        csv.push_str(&format!("{t},{v}\n"));
    }
    Trace::parse("test", &csv).unwrap()
}

/// With no losses and no resistance, the car accelerates at `M_max k / m` until the battery's
/// power `P` binds at `v_b = P / (M_max k)`, then at constant power: `m v dv/dt = P`, so
/// `t(v) = v_b m / (M_max k) + m (v² − v_b²) / (2P)`. The reference, the CPU lockstep and the
/// GPU kernel all give t100 within 1 ms of it (RK4, dt 0.01 s; the kink at `v_b` costs the
/// most), and the top speed is the cap, reached under the battery's limit.
#[test]
fn a_battery_limit_gives_the_power_limited_launch() {
    let scan = load(MINI, &LOSSLESS);
    let cfg = scan.nominal.resolve().unwrap();
    let (m, k, p) = (cfg.m_total_kg, cfg.speed_factor(), 60e3);
    let m_max = cfg.curve.peak_torque_nm();
    let v_b = p / (m_max * k);
    assert!(v_b < V100_M_S && p < cfg.p_n_w, "the battery binds below 100 km/h and below the motor's power");
    let want = v_b * m / (m_max * k) + m * (V100_M_S * V100_M_S - v_b * v_b) / (2.0 * p);
    let reference = simulate(&cfg, &scan.settings, StopRule::AllEvents).speed_event_s(0).unwrap();
    assert!((reference - want).abs() < 1e-3, "reference t100 {reference} vs closed form {want}");
    // Without the limit the same car is much quicker.
    let free = load(MINI, &LOSSLESS[..10]).nominal.resolve().unwrap();
    let t_free = simulate(&free, &scan.settings, StopRule::AllEvents).speed_event_s(0).unwrap();
    assert!(t_free < 0.7 * want, "{t_free} vs {want}");

    let coeffs = [Coeffs::new(&cfg)];
    let lock = cpu::run_lockstep(&coeffs, &scan.settings, StopRule::AllEvents, &|_| {});
    assert_eq!(lock[0].speed_event_s(0), Some(reference), "the lockstep is the reference bit for bit");
    if let Some(g) = gpu() {
        let got = Backend::Gpu(g)
            .run(std::slice::from_ref(&cfg), &coeffs, &scan.settings, StopRule::AllEvents, &|_| {})
            .unwrap();
        let t = got[0].speed_event_s(0).unwrap();
        assert!((t - want).abs() < 1e-3, "GPU t100 {t} vs closed form {want}");
    }
    // The battery limits the torque from v_b up.
    let from = drivespace::model::battery_limited_from(&cfg).unwrap();
    assert!((from - v_b).abs() < 1e-6, "{from} vs {v_b}");
}

/// Top speed: a battery too weak for the drag at the motor's own top speed sets it, and says
/// so; where it is strong enough, the motor's limits do.
#[test]
fn the_battery_can_set_the_top_speed() {
    let weak = load(MINI, &["vehicle.gear_ratio=6", "battery.max_discharge_power_kw=25"]).nominal.resolve().unwrap();
    let free = load(MINI, &["vehicle.gear_ratio=6"]).nominal.resolve().unwrap();
    let (v_weak, lim_weak) = steady_top_speed(&weak);
    let (v_free, lim_free) = steady_top_speed(&free);
    assert_eq!(lim_weak, TopSpeedLimit::Battery);
    assert_ne!(lim_free, TopSpeedLimit::Battery);
    assert!(v_weak < v_free);
    // At that speed the battery's power goes to the road load plus the motor's losses and the
    // auxiliaries: P_max = F v / eta_d + P_loss + P_aux, within the bisection's tolerance.
    let c = CycleCoeffs::new(&weak);
    let w = c.speed_factor * v_weak;
    let res = Coeffs::new(&weak).resistance_n(v_weak);
    let m_motor = res / c.speed_factor + weak.friction_torque_nm;
    let p_b = m_motor * w + c.loss_w(m_motor, w) + c.aux_power_w;
    assert!(rel(p_b, 25e3) < 1e-6, "{p_b} W at the battery-limited top speed");
}

/// Cycles: an interval asking for more than the battery's power is missed and draws exactly
/// the limit; braking returns at most the charge limit (less what the auxiliaries take).
#[test]
fn cycle_intervals_at_the_battery_limits() {
    let scan =
        load(MINI, &["vehicle.gear_ratio=9", "battery.max_discharge_power_kw=40", "battery.max_charge_power_kw=15"]);
    let cfg = scan.nominal.resolve().unwrap();
    let c = CycleCoeffs::new(&cfg);
    let run = |t: &Trace| simulate_cycle(&cfg, &c, &t.intervals(), false);
    // 0 to 25 m/s in 5 s: about 180 kW, far beyond 40 kW.
    let s = run(&trace(&[(0.0, 20.0), (1.0, 25.0)]));
    assert_eq!(s.missed, 1);
    assert!(rel(s.energy_j, 40e3 / 0.95f64.sqrt()) < 1e-9, "{} J", s.energy_j);
    // A gentle cruise is within it.
    assert_eq!(run(&trace(&[(0.0, 15.0), (10.0, 15.0)])).missed, 0);
    // A hard stop: the battery takes 15 kW.
    let s = run(&trace(&[(0.0, 20.0), (2.0, 10.0)]));
    assert!(rel(s.energy_j, -15e3 * 2.0 * 0.95f64.sqrt()) < 1e-9, "{} J", s.energy_j);
}

/// The lockstep is the reference bit for bit with the limits on, for acceleration (a grid
/// where the battery binds in some cells and not in others) and for cycles.
#[test]
fn lockstep_equals_reference_with_battery_limits() {
    let scan =
        load(MINI, &["battery.max_discharge_power_kw=120", "battery.max_charge_power_kw=30", "simulation.t_end_s=20"]);
    let configs = grid(&scan, (3.0, 20.0, 19), (150.0, 700.0, 11));
    let bound = configs.iter().filter(|c| drivespace::model::battery_limited_from(c).is_some()).count();
    assert!(bound > 0 && bound < configs.len(), "{bound} of {} cells battery-limited", configs.len());
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let lock = cpu::run_lockstep(&coeffs, &scan.settings, StopRule::RunToEnd, &|_| {});
    for (c, (cfg, got)) in configs.iter().zip(&lock).enumerate() {
        let want = simulate(cfg, &scan.settings, StopRule::RunToEnd);
        assert_eq!(got.speed_events_s(), want.speed_events_s(), "cell {c}");
        assert_eq!((got.v_end_m_s, got.s_end_m), (want.v_end_m_s, want.s_end_m), "cell {c}");
    }
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    for name in ["wltc3b", "us06"] {
        let t = Trace::built_in(name).unwrap();
        let iv: Vec<Interval> = t.intervals();
        let lock = run_cycle_lockstep(&cc, &iv, false, &|_| {});
        let mut missed = 0;
        for (c, (cfg, got)) in configs.iter().zip(&lock).enumerate() {
            assert_eq!(*got, simulate_cycle(cfg, &cc[c], &iv, false), "{name} cell {c}");
            missed += (got.missed > 0) as usize;
        }
        if name == "us06" {
            assert!(missed > 0, "us06 asks for more than 120 kW of some cells");
        }
    }
}

// GPU parity of the cycle kernel with the limits on (the acceleration kernel's is in
// `gpu::parity_battery_limit`).
gpu_test!(gpu_cycle_parity_with_battery_limits, |g| {
    let scan = load(MINI, &["battery.max_discharge_power_kw=150", "battery.max_charge_power_kw=30"]);
    // Gear ratio x discharge limit (a scan axis like any other key).
    let axes = ((P::GearRatio, 3.0, 20.0, 48), (P::BatteryDischargeMax, 60.0, 200.0, 48));
    let configs: Vec<Config> = grid_of(&scan, axes.0, axes.1);
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    let t = Trace::built_in("us06").unwrap();
    let iv = t.intervals();
    let cpu = Backend::Cpu.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
    let gpu = Backend::Gpu(g).run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
    let (mut same, mut worst) = (0, 0.0f64);
    for (a, b) in cpu.iter().zip(&gpu) {
        if a.missed != b.missed {
            continue;
        }
        same += 1;
        worst = worst.max((a.energy_j - b.energy_j).abs() / a.energy_j.abs().max(3600.0));
    }
    eprintln!("battery cycle parity: {same} of {} cells with the same misses, worst energy rel {worst:.1e}", cpu.len());
    assert!(same * 100 >= cpu.len() * 99, "{same} of {}", cpu.len());
    assert!(worst < 1e-5, "worst energy rel {worst:.1e}");
    // The limit decides some cells: they follow US06 without it and miss it with it.
    let unlimited_energy = load(MINI, &[]).nominal.resolve().unwrap().energy;
    let mut free: Vec<Config> = configs.clone();
    for c in &mut free {
        c.energy = unlimited_energy;
    }
    let fc: Vec<CycleCoeffs> = free.iter().map(CycleCoeffs::new).collect();
    let unlimited = Backend::Cpu.run_cycle(&free, &fc, &iv, false, &|_| {}).unwrap();
    let decided = cpu.iter().zip(&unlimited).filter(|(a, b)| a.missed > 0 && b.missed == 0).count();
    assert!(decided > 0 && cpu.iter().any(|s| s.missed == 0), "{decided} cells decided by the battery");
});

#[test]
fn bad_battery_limits_are_input_errors() {
    for (set, needle) in [
        ("battery.max_discharge_power_kw=-1", "battery.max_discharge_power_kw = -1: must be > 0"),
        ("battery.max_discharge_power_kw=nan", "battery.max_discharge_power_kw = NaN"),
        ("battery.max_discharge_power_kw=0.2", "must exceed the auxiliary power 300 W"),
        ("battery.max_charge_power_kw=-5", "battery.max_charge_power_kw = -5: must be >= 0"),
        ("battery.max_charge_power_kw=inf", "battery.max_charge_power_kw = inf"),
    ] {
        let o = bin().args(["simulate", MINI, "--set", set]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    // Both are scan axes and `--set` paths: the battery-limit metric appears with them.
    let o = bin().args(["simulate", MINI, "--set", "battery.max_discharge_power_kw=80", "--json"]).output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["battery_limited_from_m_s"].as_f64().is_some(), "{j}");
    let o = bin().args(["simulate", MINI, "--json"]).output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j.get("battery_limited_from_m_s").is_none(), "no limit, no column: {j}");
}

/// Wall energy: the cycle's net battery energy put back through the battery's charging
/// efficiency `√eta_b` and the charger, `wall = wh_per_km / (√eta_b eta_c)`; with UDDS and
/// HWFET both run, the EPA label figures `(0.55 udds + 0.45 hwfet) / 0.7` and
/// `0.7 (0.55 R_udds + 0.45 R_hwfet)`.
#[test]
fn wall_energy_and_the_epa_label_figures() {
    let o = bin()
        .args(["simulate", MINI, "--cycle", "udds", "--cycle", "hwfet", "--json"])
        .args(["--set", "charger.efficiency=0.9", "--set", "battery.usable_kwh=28.9"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| j[k].as_f64().unwrap_or_else(|| panic!("{k} in {j}"));
    for c in ["udds", "hwfet"] {
        let want = f(&format!("{c}_wh_per_km")) / (0.95f64.sqrt() * 0.9);
        assert!(rel(f(&format!("{c}_wall_wh_per_km")), want) < 1e-12, "{c}");
    }
    let combined = (0.55 * f("udds_wall_wh_per_km") + 0.45 * f("hwfet_wall_wh_per_km")) / 0.7;
    assert!(rel(f("epa_combined_wall_wh_per_km"), combined) < 1e-12);
    let range = 0.7 * (0.55 * f("udds_range_km") + 0.45 * f("hwfet_range_km"));
    assert!(rel(f("epa_label_range_km"), range) < 1e-12);
    // Only with both cycles.
    let o = bin().args(["simulate", MINI, "--cycle", "udds", "--json"]).output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j.get("epa_combined_wall_wh_per_km").is_none() && j["udds_wall_wh_per_km"].as_f64().is_some());
    for (set, needle) in [
        ("charger.efficiency=0", "charger.efficiency = 0: must be in (0, 1]"),
        ("charger.efficiency=1.5", "charger.efficiency = 1.5: must be in (0, 1]"),
        ("charger.efficiency=nan", "charger.efficiency = NaN"),
        ("charger.typo=1", "typo"),
    ] {
        let o = bin().args(["simulate", MINI, "--cycle", "udds", "--set", set]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
}
