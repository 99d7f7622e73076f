//! The `cpu-f32` backend: the f32 lockstep on the CPU's vectors with the GPU kernel's
//! compensated sums. Held to the GPU's parity with the f64 lockstep (the same checks, see
//! `common::parity` and `cycles::f32_parity_on_wltc`), at every SIMD level (the level test in
//! `cpu_lockstep` reruns these); the runs its kernels do not cover go to the f64 lockstep,
//! bit for bit.

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::params::ParamPath;
use drivespace::model::trace::Trace;
use drivespace::model::{Coeffs, Config};
use drivespace::scan::Scan;
use drivespace::sim::StopRule;
use drivespace::sim::select::Backend;

use crate::common::{FRONT_TRACTION, bin, grid, grid_of, load, parity, tmp};

/// The GPU's tolerances (`common::parity`), and closer: the compensated sums keep every
/// event time within 1e-4 s of the f64 lockstep's (measured: 5e-6 s; without the
/// compensation, 8e-4 s).
#[test]
fn acceleration_parity_with_the_f64_lockstep() {
    let b = Backend::CpuF32;
    // As the GPU's: i from 1.5 (all three induction zones) to 32 (v_cap below 100 km/h).
    let scan = load("scans/tesla-s-p85.toml", &["simulation.t_end_s=25"]);
    let mut worst =
        parity("tesla euler", &b, &scan, &grid(&scan, (1.5, 32.0, 61), (250.0, 900.0, 17)), StopRule::RunToEnd);
    let scan =
        load("scans/mini-cooper-se.toml", &["simulation.speed_targets=[{name=\"t_60mph_s\", speed_m_s=26.8224}]"]);
    let configs = grid(&scan, (3.0, 45.0, 57), (120.0, 900.0, 19));
    worst = worst.max(parity("mini euler early-exit", &b, &scan, &configs, StopRule::AllEvents));
    let targets = "simulation.speed_targets=[{name=\"t_40_s\", speed_m_s=11.1}, {name=\"t_60_s\", speed_m_s=16.7}, {name=\"t_140_s\", speed_m_s=38.9}]";
    let scan = load("scans/mini-cooper-se.toml", &["simulation.elasticity=true", targets]);
    let configs = grid(&scan, (3.0, 20.0, 31), (120.0, 900.0, 11));
    worst = worst.max(parity("mini six speed targets", &b, &scan, &configs, StopRule::AllEvents));
    assert!(worst < 1e-4, "worst event time {worst:.1e} s off: are the compensated sums intact?");
}

#[test]
fn cycle_parity_with_the_f64_lockstep() {
    crate::cycles::f32_parity_on_wltc(&Backend::CpuF32);
}

/// What the f32 kernels do not cover (RK4, wind, the tyre and battery limits, a table, a
/// gearbox; a graded trace) runs on the f64 lockstep: the same numbers as `cpu`, bit for bit.
#[test]
fn runs_outside_the_f32_kernels_are_the_f64_lockstep() {
    let run = |scan: &Scan, configs: &[Config]| {
        let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
        let s = &scan.settings;
        let a = Backend::Cpu.run(configs, &coeffs, s, StopRule::RunToEnd, &|_| {}).unwrap();
        let b = Backend::CpuF32.run(configs, &coeffs, s, StopRule::RunToEnd, &|_| {}).unwrap();
        assert_eq!(a, b);
    };
    let mut traction = vec!["vehicle.wind_speed_m_s=-4"];
    traction.extend(FRONT_TRACTION);
    for sets in [vec!["simulation.integrator=rk4"], traction, vec!["battery.max_discharge_power_kw=90"]] {
        let scan = load("scans/mini-cooper-se.toml", &sets);
        run(&scan, &grid(&scan, (3.0, 20.0, 9), (150.0, 700.0, 9)));
    }
    let scan = load("scans/two-speed.toml", &[]);
    run(&scan, &grid_of(&scan, (ParamPath::GearRatio0, 10.0, 25.2, 9), (ParamPath::GearRatio1, 3.0, 8.6, 9)));
    let scan = load("scans/mini-cooper-se.toml", &["vehicle.wind_speed_m_s=2"]);
    let configs = grid(&scan, (3.0, 20.0, 9), (150.0, 700.0, 9));
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    let a = Backend::Cpu.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
    let b = Backend::CpuF32.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
    assert_eq!(a, b, "wind: the f64 lockstep");
}

/// As on the GPU: coefficients f32 cannot hold are refused with an input error naming the
/// cell and the coefficient; `cpu` runs them.
#[test]
fn coefficients_outside_f32_are_refused() {
    // No input makes such a coefficient (inputs are at most 1e9 in their unit, refused
    // before this), but the kernels keep their own check: one beyond f32's range is refused.
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let configs = grid(&scan, (4.0, 16.0, 3), (150.0, 700.0, 3));
    let mut coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    coeffs[0].drag_kg_m = 1e39;
    let err = Backend::CpuF32.run(&configs, &coeffs, &scan.settings, StopRule::AllEvents, &|_| {}).unwrap_err();
    assert!(err.is_input(), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("grid cell 0: coefficient") && msg.contains("--backend cpu"), "{msg}");
}

/// `--backend cpu-f32` on the command line: a scan names it in its summary, and `bench`
/// reports its figures under `cpu-f32` and `cpu-f32-cycle` (saying that `--adapter` has no
/// effect there).
#[test]
fn the_command_line_takes_cpu_f32() {
    let out = tmp("cpu-f32-scan");
    let o = bin()
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "cpu-f32", "--out"])
        .arg(&out)
        .args(["--set", "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=24}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=16}]"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(v["backend"], "cpu-f32", "{summary}");
    assert!(v["backend_detail"].as_str().unwrap().contains("f32 with compensated sums"), "{summary}");
    let o = bin()
        .args(["bench", "--backend", "cpu-f32", "--points", "64", "--steps", "100", "--reps", "1", "--json"])
        .args(["--adapter", "nvidia"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("--adapter \"nvidia\" is ignored with --backend cpu-f32"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["cpu-f32", "cpu-f32-cycle"] {
        assert!(v[key]["config_steps_per_s"].as_f64().is_some_and(|x| x > 0.0), "{key}: {v}");
    }
    std::fs::remove_dir_all(&out).ok();
}

/// The f32 kernel checks each block as it copies it (not in a pass of its own): a batch whose
/// configurations are lean in the first blocks and not in a later one (here, wind from cell
/// 2048 on, in another task's blocks) runs on the f64 lockstep as a whole, as `cpu` does;
/// a coefficient f32 cannot hold in an early block does not turn that into a refusal; and
/// such a coefficient in a late block of a lean batch is refused, naming its cell.
#[test]
fn each_block_is_checked_as_it_runs() {
    let lean = load("scans/mini-cooper-se.toml", &[]);
    let windy = load("scans/mini-cooper-se.toml", &["vehicle.wind_speed_m_s=3"]);
    let cells = |scan: &Scan, n: usize| grid(scan, (3.0, 20.0, n), (150.0, 700.0, 32));
    let s = &lean.settings;
    // The cells `unfit` get a coefficient f32 cannot hold (no input makes one: the check
    // is the kernels' own).
    let run_with = |configs: &[Config], unfit: std::ops::Range<usize>| {
        let mut coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
        for c in unfit {
            coeffs[c].drag_kg_m = 1e39;
        }
        let f64 = Backend::Cpu.run(configs, &coeffs, s, StopRule::AllEvents, &|_| {}).unwrap();
        (f64, Backend::CpuF32.run(configs, &coeffs, s, StopRule::AllEvents, &|_| {}))
    };
    let late_wind = [cells(&lean, 64), cells(&windy, 2)].concat();
    let (want, got) = run_with(&late_wind, 0..0);
    assert_eq!(got.unwrap(), want, "wind in a late block: the f64 lockstep, bit for bit");
    let unfit_then_wind = [cells(&lean, 2), cells(&lean, 64), cells(&windy, 2)].concat();
    let (want, got) = run_with(&unfit_then_wind, 0..64);
    assert_eq!(got.unwrap(), want, "not lean anywhere: the f64 lockstep, whatever else");
    let late_unfit = [cells(&lean, 64), cells(&lean, 2)].concat();
    let err = run_with(&late_unfit, 2048..2112).1.unwrap_err();
    assert!(err.is_input() && err.to_string().contains("grid cell 2048: coefficient"), "{err}");
}
