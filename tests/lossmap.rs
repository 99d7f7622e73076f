//! Efficiency maps (`[motor.efficiency_map]`): a map tabulated from the loss model reproduces
//! it within interpolation error, closed forms (a constant-loss map is a constant loss, a
//! constant-efficiency map draws `P / eta`), the scaling rule, mirroring, GPU parity and bad
//! files.

use std::path::{Path, PathBuf};

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::trace::Trace;
use drivespace::model::{Config, lossmap::LossMap};
use drivespace::scan::Scan;
use drivespace::sim::cycle::simulate_cycle;
use drivespace::sim::select::Backend;

use crate::common::{bin, gpu, grid, load, repo, tmp};

const RANGE: &str = "scans/mini-cooper-se-range.toml";
const EXAMPLE: &str = "motor.efficiency_map.file=\"maps/mini-loss-model.csv\"";

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// The range scan copied into `dir` with a map file of this CSV text beside it.
fn with_map(dir: &Path, csv: &str, sets: &[&str]) -> Scan {
    let text = std::fs::read_to_string(repo(RANGE)).unwrap();
    std::fs::write(dir.join("map.csv"), csv).unwrap();
    let path: PathBuf = dir.join("scan.toml");
    std::fs::write(&path, text).unwrap();
    let mut all = vec!["motor.efficiency_map.file=\"map.csv\"".to_string()];
    all.extend(sets.iter().map(|s| s.to_string()));
    Scan::load(&path, &all).unwrap()
}

/// A grid CSV `speed_rad_s,torque_nm,<column>` with `value(w, m)`.
fn grid_csv(column: &str, speeds: &[f64], torques: &[f64], value: impl Fn(f64, f64) -> f64) -> String {
    let mut s = format!("speed_rad_s,torque_nm,{column}\n");
    for &w in speeds {
        for &m in torques {
            s.push_str(&format!("{w},{m},{}\n", value(w, m)));
        }
    }
    s
}

fn steps(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n).map(|j| lo + (hi - lo) * j as f64 / (n - 1) as f64).collect()
}

fn map_of(cfg: &Config) -> &LossMap {
    cfg.loss_map.as_deref().unwrap()
}

/// The shipped example map is the default loss model of the Mini's motor on a 50 rad/s ×
/// 15 Nm grid: at the nodes it is the model (to the rounding of the file's rpm column), in
/// between within bilinear interpolation's error, `h_M²/8 · 2 a_cu + h_w²/8 · 2 a_ed`
/// (the `|M|` kink lies on a grid line); and WLTC and US06 energies agree within 0.1 %.
#[test]
fn a_map_tabulated_from_the_loss_model_reproduces_it() {
    let model = load(RANGE, &[]).nominal.resolve().unwrap();
    let mapped = load(RANGE, &[EXAMPLE]).nominal.resolve().unwrap();
    let (cm, cc) = (CycleCoeffs::new(&model), CycleCoeffs::new(&mapped));
    let map = mapped.loss_map.as_deref();
    let bound = 15.0f64.powi(2) / 8.0 * 2.0 * cm.loss_cu + 50.0f64.powi(2) / 8.0 * 2.0 * cm.loss_ed;
    let mut worst = 0.0f64;
    for i in 1..24 {
        for j in 0..36 {
            let (w, m) = (50.0 * i as f64, -270.0 + 15.0 * j as f64);
            let node = cc.loss_with(map, m, w);
            assert!((node - cm.loss_w(m, w)).abs() < 1e-3, "node ({w}, {m}): {node} vs {}", cm.loss_w(m, w));
            let (wm, mm) = (w + 25.0, m + 7.5);
            let err = (cc.loss_with(map, mm, wm) - cm.loss_w(mm, wm)).abs();
            worst = worst.max(err);
            assert!(err <= bound + 1e-3, "mid-cell ({wm}, {mm}): error {err} W > {bound} W");
        }
    }
    assert!(worst > 0.1 * bound, "the interpolation error is seen ({worst} W of {bound} W)");
    for name in ["wltc3b", "us06"] {
        let t = Trace::built_in(name).unwrap();
        let iv = t.intervals();
        let a = simulate_cycle(&model, &cm, &iv, false);
        let b = simulate_cycle(&mapped, &cc, &iv, false);
        assert!(rel(b.energy_j, a.energy_j) < 1e-3, "{name}: {} vs {} J", b.energy_j, a.energy_j);
    }
}

/// A map of a constant loss `L` is the loss model with only its constant term `c_0 = L / P_N`
/// (spin losses on the rated power); a map of a constant efficiency `eta` draws exactly
/// `M w / eta` motoring and returns `|M w| eta` generating (bilinear interpolation of `M w`
/// is exact).
#[test]
fn constant_maps_are_their_closed_forms() {
    let d = tmp("lossmap-constant");
    let speeds = steps(0.0, 2000.0, 11);
    let torques = steps(-400.0, 400.0, 9);
    let scan = with_map(&d, &grid_csv("loss_w", &speeds, &torques, |_, _| 500.0), &[]);
    let cfg = scan.nominal.resolve().unwrap();
    let p_n = cfg.p_n_w;
    let c0 = format!("motor.losses.constant={:?}", 500.0 / p_n);
    let model = load(
        RANGE,
        &[
            "motor.losses.copper=0",
            "motor.losses.inverter=0",
            "motor.losses.iron=0",
            "motor.losses.eddy=0",
            "motor.losses.spin_scaling=\"rated_power\"",
            &c0,
        ],
    )
    .nominal
    .resolve()
    .unwrap();
    let t = Trace::built_in("wltc3b").unwrap();
    let iv = t.intervals();
    let a = simulate_cycle(&cfg, &CycleCoeffs::new(&cfg), &iv, false);
    let b = simulate_cycle(&model, &CycleCoeffs::new(&model), &iv, false);
    assert!(rel(a.energy_j, b.energy_j) < 1e-12 && rel(a.regen_j, b.regen_j) < 1e-12, "{a:?} vs {b:?}");

    let scan = with_map(&d, &grid_csv("efficiency", &speeds, &torques, |_, _| 0.9), &[]);
    let cfg = scan.nominal.resolve().unwrap();
    let c = CycleCoeffs::new(&cfg);
    let map = cfg.loss_map.as_deref();
    for (m, w) in [(120.0, 333.0), (7.0, 1500.0), (-90.0, 640.0)] {
        let p = m * w;
        let want = if p > 0.0 { p / 0.9 - p } else { -p * 0.1 };
        assert!(rel(c.loss_with(map, m, w), want) < 1e-12, "({m}, {w})");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// The scaling rule: a motor of another peak torque and corner speed reads the map at
/// `w · w_ref / w_N` and `M · M_ref / M_max`, and scales its loss by `P_N / P_ref`; a map of
/// motoring torques only is mirrored into generating.
#[test]
fn the_map_scales_with_the_motor_and_mirrors() {
    // The map belongs to the file's motor; a scan cell of another size reads it scaled.
    let scan = load(RANGE, &[EXAMPLE]);
    let nominal = scan.nominal.resolve().unwrap();
    let mut cell = scan.nominal.clone();
    cell.set(drivespace::model::params::ParamPath::MaxTorque, 405.0);
    cell.set(drivespace::model::params::ParamPath::ZoneRatio, 2.0);
    let big = cell.resolve().unwrap();
    let map = map_of(&big);
    assert_eq!((map.ref_torque_nm, map.ref_speed_rad_s), (270.0, 400.0));
    let c = CycleCoeffs::new(&big);
    let (m_max, w_n, p_n) = (405.0, 600.0, 405.0 * 600.0);
    for (m, w) in [(200.0, 700.0), (-300.0, 1100.0), (30.0, 90.0)] {
        let want = p_n / nominal.p_n_w * map.at(m * 270.0 / m_max, w * 400.0 / w_n);
        assert!(rel(c.loss_with(Some(map), m, w), want) < 1e-12, "({m}, {w})");
    }
    let d = tmp("lossmap-mirror");
    let speeds = steps(0.0, 1500.0, 7);
    let torques = steps(0.0, 300.0, 5);
    let scan = with_map(&d, &grid_csv("loss_w", &speeds, &torques, |w, m| 100.0 + w + 3.0 * m), &[]);
    let cfg = scan.nominal.resolve().unwrap();
    let c = CycleCoeffs::new(&cfg);
    let map = cfg.loss_map.as_deref();
    assert!(map.unwrap().mirrored);
    assert_eq!(c.loss_with(map, -123.0, 456.0), c.loss_with(map, 123.0, 456.0));
    std::fs::remove_dir_all(&d).ok();
}

// GPU (f32) against the CPU (f64, the reference per configuration) with a map, over a grid
// of sizes, so that the scaled reads cover the map: within 1e-5 relative.
gpu_test!(gpu_parity_with_a_map, |g| {
    let scan = load(RANGE, &[EXAMPLE]);
    let configs = grid(&scan, (4.0, 10.0, 24), (150.0, 500.0, 16));
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    for name in ["wltc3b", "us06"] {
        let t = Trace::built_in(name).unwrap();
        let iv = t.intervals();
        let cpu = Backend::Cpu.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
        let gpu = Backend::Gpu(g.clone()).run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
        let mut worst = 0.0f64;
        for (a, b) in cpu.iter().zip(&gpu) {
            if a.missed == b.missed {
                worst = worst.max((a.energy_j - b.energy_j).abs() / a.energy_j.abs().max(3600.0));
            }
        }
        eprintln!("map parity {name}: worst energy rel {worst:.1e} on {}", g.info.name);
        assert!(worst < 1e-5, "{name}: {worst:.1e}");
    }
});

#[test]
fn bad_maps_are_input_errors() {
    let d = tmp("lossmap-bad");
    let text = std::fs::read_to_string(repo(RANGE)).unwrap();
    let scan = d.join("scan.toml");
    std::fs::write(&scan, text).unwrap();
    let cases: [(&str, &str, &str); 9] = [
        ("ragged.csv", "speed_rad_s,torque_nm,loss_w\n0,0,1\n0,10,2\n100,0,3\n", "the grid is ragged"),
        (
            "order.csv",
            "speed_rad_s,torque_nm,loss_w\n100,0,1\n100,10,2\n0,0,3\n0,10,4\n",
            "line 4: the grid is not in order",
        ),
        ("torques.csv", "speed_rad_s,torque_nm,loss_w\n0,0,1\n0,10,2\n100,0,3\n100,20,4\n", "lists torque 20 Nm"),
        ("header.csv", "w,m,l\n0,0,1\n", "line 1: expected a header"),
        ("eta.csv", "speed_rpm,torque_nm,efficiency\n0,0,0.9\n0,10,1.2\n", "line 3: efficiency = 1.2"),
        ("negative.csv", "speed_rad_s,torque_nm,loss_w\n0,0,-1\n", "line 2: loss_w = -1"),
        ("small.csv", "speed_rad_s,torque_nm,loss_w\n0,0,1\n0,10,2\n", "at least 2 speeds and 2 torques, got 1 x 2"),
        ("quadrant.csv", "speed_rad_s,torque_nm,loss_w\n0,5,1\n0,10,2\n9,5,1\n9,10,2\n", "must span 0"),
        ("text.csv", "speed_rad_s,torque_nm,loss_w\n0,0,x\n", "line 2: expected 3 numbers"),
    ];
    for (name, csv, needle) in cases {
        std::fs::write(d.join(name), csv).unwrap();
        let set = format!("motor.efficiency_map.file=\"{name}\"");
        let o = bin().args(["validate", scan.to_str().unwrap(), "--set", &set]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {e}");
        assert!(e.contains(needle) && e.contains(name), "{needle:?} in {e}");
    }
    std::fs::write(d.join("ok.csv"), "speed_rad_s,torque_nm,loss_w\n0,0,1\n0,10,2\n9,0,1\n9,10,2\n").unwrap();
    // A map with a battery discharge limit is refused (not yet combined).
    let set = "battery.max_discharge_power_kw=100";
    let args = ["validate", scan.to_str().unwrap(), "--set", "motor.efficiency_map.file=\"ok.csv\"", "--set", set];
    let o = bin().args(args).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{set}: {e}");
    assert!(e.contains("not supported yet"), "{e}");
    let o = bin()
        .args(["validate", scan.to_str().unwrap(), "--set", "motor.efficiency_map.file=\"missing.csv\""])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.csv"));
    std::fs::remove_dir_all(&d).ok();
}

/// A map with a multi-speed gearbox: every gear drives the same motor and reads the same
/// map, so the map tabulated from the loss model gives the loss model's gear choice and
/// energy (within the interpolation error) on the reference and the CPU backend, and the
/// cycle kernel agrees with them.
#[test]
fn a_map_with_a_multi_speed_gearbox() {
    let d = tmp("lossmap-gears");
    let text = std::fs::read_to_string(repo(RANGE)).unwrap();
    assert!(text.contains("gear_ratio = 9.06"));
    let geared = d.join("geared.toml");
    // The range scan's car with two speeds (its design variables and grid left out: they vary
    // the single ratio).
    let car = &text[..text.find("[[design]]").unwrap()];
    std::fs::write(&geared, car.replace("gear_ratio = 9.06", "gear_ratios = [11.0, 6.5]")).unwrap();
    std::fs::create_dir_all(d.join("maps")).unwrap();
    std::fs::copy(repo("scans/maps/mini-loss-model.csv"), d.join("maps/mini-loss-model.csv")).unwrap();
    let model_scan = Scan::load(&geared, &[]).unwrap();
    let mapped_scan = Scan::load(&geared, &[EXAMPLE.to_string()]).unwrap();
    let (model, mapped) = (model_scan.nominal.resolve().unwrap(), mapped_scan.nominal.resolve().unwrap());
    assert_eq!(mapped.gears(), 2);
    let (cm, cc) = (CycleCoeffs::new(&model), CycleCoeffs::new(&mapped));
    for name in ["wltc3b", "us06"] {
        let iv = Trace::built_in(name).unwrap().intervals();
        let (a, b) = (simulate_cycle(&model, &cm, &iv, false), simulate_cycle(&mapped, &cc, &iv, false));
        assert!(rel(b.energy_j, a.energy_j) < 2e-3, "{name}: {} vs {} J", b.energy_j, a.energy_j);
        assert!(b.gear_m[1] > 0.0 && b.gear_m[0] > 0.0, "{name}: both gears used: {:?}", b.gear_m);
        assert!(
            (b.gear_m[1] - a.gear_m[1]).abs() < 0.05 * a.gear_m.iter().sum::<f64>(),
            "{name}: {:?} vs {:?}",
            b.gear_m,
            a.gear_m
        );
        let cpu = Backend::Cpu.run_cycle(std::slice::from_ref(&mapped), &[cc], &iv, false, &|_| {}).unwrap();
        assert_eq!(cpu[0], b, "{name}: the CPU backend runs the reference");
        if let Some(g) = gpu() {
            let got = Backend::Gpu(g).run_cycle(std::slice::from_ref(&mapped), &[cc], &iv, false, &|_| {}).unwrap();
            assert!(rel(got[0].energy_j, b.energy_j) < 1e-5, "{name}: GPU {} vs {} J", got[0].energy_j, b.energy_j);
        }
    }
    std::fs::remove_dir_all(&d).ok();
}
