//! Drive cycles: closed forms of the backward-facing model, the CPU lockstep against the f64
//! reference (bit for bit), GPU parity on WLTC 3b, and bad traces and battery values.

use std::path::Path;

use drivespace::model::energy::{CycleCoeffs, CycleSums};
use drivespace::model::trace::{Interval, Trace};
use drivespace::model::{Config, Curve};
use drivespace::sim::cycle::{run_cycle_lockstep, simulate_cycle};
use drivespace::sim::select::Backend;

use crate::common;
use crate::common::{bin, grid, load, tmp};

const MINI: &str = "scans/mini-cooper-se.toml";

fn trace(points: &[(f64, f64)]) -> Trace {
    let mut csv = String::from("time_s,speed_m_s\n");
    for (t, v) in points {
        csv.push_str(&format!("{t},{v}\n"));
    }
    Trace::parse("test", &csv).unwrap()
}

fn run(cfg: &Config, t: &Trace) -> CycleSums {
    simulate_cycle(cfg, &CycleCoeffs::new(cfg), &t.intervals(), t.has_grade())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// Constant-speed cruise on the flat: energy = (F v/eta_d + P_loss + P_aux) T / √eta_b, with
/// every term written out here from the vehicle's inputs and the default loss coefficients.
#[test]
fn cruise_matches_the_closed_form() {
    let scan = load(MINI, &["vehicle.gear_ratio=9"]);
    let cfg = scan.nominal.resolve().unwrap();
    let (v, t_s) = (25.0, 600.0);
    let s = run(&cfg, &trace(&[(0.0, v), (t_s, v)]));
    let g = 9.81;
    let f = 0.5 * 1.225 * 0.3 * 2.1 * v * v + 0.01 * (1.0 + 3.6 * v / 161.0) * cfg.m2_kg * g;
    let k = 2.0 * 9.0 / 0.616;
    let m_max = 370.0;
    let eta_d = 1.0 - cfg.friction_torque_nm / m_max;
    let torque = f / k / eta_d;
    let (w, w_n) = (k * v, 1200.0 / 3.0);
    let p_n = m_max * w_n;
    // Load losses on the rated power, spin losses on the spin size sqrt(P_N 100 kW).
    let p_s = (p_n * 100e3).sqrt();
    let m = torque / m_max;
    let loss = p_n * (0.035 * m * m + 0.01 * m) + p_s * (0.003 * w / w_n + 0.0003 * (w / w_n).powi(2));
    let want = (torque * w + loss + 300.0) * t_s / 0.95f64.sqrt();
    assert!(rel(s.energy_j, want) < 1e-12, "{} vs {want}", s.energy_j);
    assert_eq!((s.regen_j, s.missed_s, s.missed), (0.0, 0.0, 0));
    // And the same as F v / eta_d, the closed form's first term.
    assert!(rel(torque * w, f * v / eta_d) < 1e-12);
}

/// A hard stop: the motor brakes at the regeneration limit, the friction brakes take the
/// rest; the battery gets (P_regen − P_aux) √eta_b.
#[test]
fn braking_is_limited_by_the_regeneration_power() {
    let scan = load(MINI, &["vehicle.gear_ratio=9", "battery.regen_max_power_w=20000"]);
    let cfg = scan.nominal.resolve().unwrap();
    let s = run(&cfg, &trace(&[(0.0, 20.0), (2.0, 10.0)]));
    let want = (-20000.0 + 300.0) * 2.0 * 0.95f64.sqrt();
    assert!(rel(s.energy_j, want) < 1e-12, "{} vs {want}", s.energy_j);
    assert!(rel(s.regen_j, -want) < 1e-12);
    // Without the limit the motor returns more.
    let free =
        run(&load(MINI, &["vehicle.gear_ratio=9"]).nominal.resolve().unwrap(), &trace(&[(0.0, 20.0), (2.0, 10.0)]));
    assert!(free.energy_j < want);
}

/// Above the speed cap the car cannot follow: every such interval is missed, and costs only
/// the auxiliaries and the losses of the spinning motor.
#[test]
fn a_trace_above_the_speed_cap_is_missed() {
    let scan = load(MINI, &[]); // i = 13: v_cap = 28.4 m/s
    let cfg = scan.nominal.resolve().unwrap();
    assert!(cfg.speed_cap_m_s() < 40.0);
    let s = run(&cfg, &trace(&[(0.0, 40.0), (5.0, 40.0), (10.0, 40.0)]));
    assert_eq!((s.missed_s, s.missed), (10.0, 2));
    // Below the cap, the same demand is followed.
    let s = run(&cfg, &trace(&[(0.0, 20.0), (10.0, 20.0)]));
    assert_eq!(s.missed, 0);
}

/// Standing still costs the auxiliaries and nothing else.
#[test]
fn standstill_costs_only_the_auxiliaries() {
    let cfg = load(MINI, &["battery.aux_power_w=450"]).nominal.resolve().unwrap();
    let s = run(&cfg, &trace(&[(0.0, 0.0), (100.0, 0.0), (300.0, 0.0)]));
    let want = 450.0 * 300.0 / 0.95f64.sqrt();
    assert!(rel(s.energy_j, want) < 1e-12, "{} vs {want}", s.energy_j);
}

fn intervals_with_grade() -> Trace {
    let mut csv = String::from("time_s,speed_kmh,grade_percent\n");
    for j in 0..=300 {
        let t = j as f64;
        let v = 60.0 * (1.0 - (t / 47.0).cos()).max(0.0);
        csv.push_str(&format!("{t},{v},{}\n", 4.0 * (t / 31.0).sin()));
    }
    Trace::parse("hilly", &csv).unwrap()
}

/// The lockstep is the reference, bit for bit: built-in cycles, a graded trace, and a grid
/// whose size is not a multiple of the block.
#[test]
fn lockstep_matches_the_reference_bit_for_bit() {
    // With wind (the general block) and without (the lean block of explicit vectors, which
    // a trace without grade takes).
    for sets in
        [&["vehicle.wind_speed_m_s=-3", "battery.regen_max_power_w=40000"][..], &["battery.regen_max_power_w=40000"]]
    {
        lockstep_matches_the_reference_with(&load(MINI, sets));
    }
}

fn lockstep_matches_the_reference_with(scan: &drivespace::scan::Scan) {
    let configs = grid(scan, (3.0, 20.0, 23), (150.0, 700.0, 9));
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    for t in [Trace::built_in("wltc3b").unwrap(), Trace::built_in("us06").unwrap(), intervals_with_grade()] {
        let iv: Vec<Interval> = t.intervals();
        let lock = run_cycle_lockstep(&cc, &iv, t.has_grade(), &|_| {});
        let mut missed_cells = 0;
        for (c, (cfg, got)) in configs.iter().zip(&lock).enumerate() {
            let want = simulate_cycle(cfg, &cc[c], &iv, t.has_grade());
            assert_eq!(*got, want, "{} cell {c}", t.name);
            missed_cells += (want.missed > 0) as usize;
        }
        assert!(missed_cells > 0 && missed_cells < configs.len(), "{}: the grid spans missed and followed", t.name);
    }
}

// GPU (f32, compensated sums) against the f64 CPU on a 256 x 256 grid over WLTC 3b (see
// [`f32_parity_on_wltc`]).
gpu_test!(gpu_parity_on_wltc, |g| {
    f32_parity_on_wltc(&Backend::Gpu(g));
});

/// An f32 backend (the GPU kernel, or `cpu-f32`) against the f64 CPU on a 256 x 256 grid over
/// WLTC 3b: every energy metric within 1e-4 relative, and the same number of missed
/// intervals except where an interval's demand lies within f32 rounding of the envelope or
/// the speed cap.
pub fn f32_parity_on_wltc(f32_backend: &Backend) {
    let table_dir = tmp("cycles-gpu-table");
    let table =
        common::mini_with_table(&table_dir, "[[0, 300], [200, 298], [400, 290], [600, 200], [900, 130], [1200, 95]]");
    let table = table.to_str().unwrap().to_string();
    for (tag, file, sets, n) in [
        ("pmsm", MINI, vec![], 256usize),
        ("graded wind", MINI, vec!["vehicle.wind_speed_m_s=2"], 64),
        ("induction", "scans/tesla-s-p85.toml", vec!["battery.regen_max_power_w=60000"], 64),
        ("table", table.as_str(), vec![], 64),
    ] {
        let scan =
            if file == table { drivespace::scan::Scan::load(Path::new(file), &[]).unwrap() } else { load(file, &sets) };
        let configs = grid(&scan, (3.0, 20.0, n), (150.0, 700.0, n));
        let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
        let t = if tag == "graded wind" { intervals_with_grade() } else { Trace::built_in("wltc3b").unwrap() };
        let iv = t.intervals();
        let cpu = Backend::Cpu.run_cycle(&configs, &cc, &iv, t.has_grade(), &|_| {}).unwrap();
        let gpu = f32_backend.run_cycle(&configs, &cc, &iv, t.has_grade(), &|_| {}).unwrap();
        let (mut worst, mut edge) = (0.0f64, 0);
        for (c, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
            let close = |x: f64, y: f64, scale: f64| (x - y).abs() <= 1e-4 * x.abs().max(scale);
            if a.missed != b.missed {
                // A different verdict on one interval (at the cap, the torque drops to 0): only
                // where f32 and f64 can decide differently.
                edge += 1;
                assert!(near_edge(&configs[c], &cc[c], &iv), "{tag} cell {c}: missed {} vs {}", a.missed, b.missed);
                continue;
            }
            worst = worst.max((a.energy_j - b.energy_j).abs() / a.energy_j.abs());
            assert!(close(a.energy_j, b.energy_j, 3600.0), "{tag} cell {c}: energy {} vs {}", a.energy_j, b.energy_j);
            assert!(close(a.regen_j, b.regen_j, 3600.0), "{tag} cell {c}: regen {} vs {}", a.regen_j, b.regen_j);
            assert!(close(a.missed_s, b.missed_s, 1.0), "{tag} cell {c}: missed_s");
        }
        eprintln!(
            "cycle parity {tag}: {} cells on {}, worst energy rel {worst:.1e}, {edge} cells at the edge",
            configs.len(),
            f32_backend.describe()
        );
        assert!(edge * 100 <= configs.len(), "{tag}: {edge} cells differ in missed intervals");
        // The compensated sums work: without them (or with a compensation the shader compiler
        // simplified away, as the kernel's earlier `((t - s) * one) - y` form allowed on
        // lavapipe) the worst cell is 3.9e-6 off; with them, 2.1e-7.
        assert!(worst < 1e-6, "{tag}: worst energy rel {worst:.1e}: are the compensated sums intact?");
    }
    std::fs::remove_dir_all(&table_dir).ok();
}

/// Whether some interval's demand is within 1e-5 relative of the envelope, or its speed of
/// the cap (where f32 and f64 may decide differently).
pub fn near_edge(cfg: &Config, c: &CycleCoeffs, iv: &[Interval]) -> bool {
    iv.iter().any(|i| {
        let v = i.v_mean_m_s;
        if (v - c.v_cap_m_s).abs() <= 1e-5 * c.v_cap_m_s {
            return true;
        }
        let rel = v - c.wind_speed_m_s;
        let f = c.mass_kg * i.accel_m_s2 + c.drag_kg_m * rel * rel.abs() + c.rolling0_n + c.rolling1_n_s_m * v;
        let m = f * c.inv_speed_factor * c.inv_drive_eff;
        let w = (c.speed_factor * v).min(c.max_speed_rad_s);
        let e = match &cfg.curve {
            Curve::Zones(z) => z.torque_nm(w),
            Curve::Table { .. } => cfg.curve.torque_nm(w),
        }
        .min(c.battery_torque_nm(w));
        (m - e).abs() <= 1e-5 * e.abs().max(1.0)
    })
}

#[test]
fn bad_traces_and_battery_values_are_input_errors() {
    let d = tmp("cycles-bad");
    let write = |name: &str, bytes: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let cases: Vec<(std::path::PathBuf, &str)> = vec![
        (
            write("unsorted.csv", b"time_s,speed_m_s\n0,0\n2,1\n1,2\n"),
            "line 4: time_s = 1: time must increase strictly",
        ),
        (write("negative.csv", b"time_s,speed_m_s\n0,0\n1,-2\n"), "line 3: speed = -2"),
        (write("nan.csv", b"time_s,speed_m_s\n0,0\n1,nan\n"), "line 3: speed = NaN"),
        (write("unit.csv", b"time_s,speed_furlongs\n0,0\n1,2\n"), "\"speed_furlongs\""),
        (write("one.csv", b"time_s,speed_m_s\n0,0\n"), "at least 2 points, got 1"),
        (write("latin1.csv", b"time_s,speed_m_s\n0,0\n1,\xe9\n"), "not UTF-8"),
        (d.join("missing.csv"), "nor a file: no such file"),
    ];
    for (p, needle) in cases {
        let o = bin().args(["simulate", MINI, "--cycle", p.to_str().unwrap()]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {e}", p.display());
        assert!(e.contains(needle) && e.contains(p.file_name().unwrap().to_str().unwrap()), "{needle:?} in {e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    for (set, needle) in [
        ("battery.usable_kwh=-1", "battery.usable_kwh = -1"),
        ("battery.round_trip_efficiency=1.2", "battery.round_trip_efficiency = 1.2"),
        ("battery.aux_power_w=nan", "battery.aux_power_w = NaN"),
        ("battery.regen_max_power_w=-5", "battery.regen_max_power_w = -5"),
        ("motor.losses.copper=-0.1", "motor.losses.copper = -0.1"),
        ("motor.losses.iron=inf", "motor.losses.iron = inf"),
        ("battery.typo=1", "unknown field `typo`"),
    ] {
        let o = bin().args(["simulate", MINI, "--cycle", "wltc3b", "--set", set]).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    let o = bin().args(["simulate", MINI, "--cycle", "nedc"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn simulate_prints_the_cycle_keys() {
    let o = bin()
        .args(["simulate", MINI, "--cycle", "wltc3b", "--set", "battery.usable_kwh=28.9", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "wltc3b_wh",
        "wltc3b_wh_per_km",
        "wltc3b_miss_s",
        "wltc3b_regen_wh",
        "wltc3b_range_km",
        "wltc3b_range_estimate_km",
    ] {
        assert!(v[k].is_number(), "{k}: {}", v[k]);
    }
    let wh = v["wltc3b_wh"].as_f64().unwrap();
    assert!((v["wltc3b_wh_per_km"].as_f64().unwrap() - wh / 23.2663).abs() < 0.01);
    let estimate = 28900.0 / (wh / 23.2663);
    assert!((v["wltc3b_range_estimate_km"].as_f64().unwrap() - estimate).abs() < 0.1);
    // The range run ends within the last cycle: within one cycle's share of the estimate.
    let range = v["wltc3b_range_km"].as_f64().unwrap();
    assert!((range - estimate).abs() < 23.2663 * 0.5 && range != estimate, "{range} vs {estimate}");
}

/// The shipped range scan: the constrained optimum meets its constraints (within the stated
/// tolerance), the cycle metrics are grid.csv columns, the infeasible region is hatched, and
/// a consumption Pareto front is written.
#[test]
fn range_scan_finds_a_feasible_constrained_optimum() {
    let scan = load("scans/mini-cooper-se-range.toml", &[]);
    let out = tmp("cycles-range");
    let s =
        drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(&Backend::Cpu), &out)
            .unwrap();
    let q = s.objectives["quickest_200km"].best.as_ref().unwrap();
    assert!(q.feasible, "quickest_200km infeasible");
    let get = |k: &str| q.top.values[k].0.unwrap();
    assert!(get("wltc3b_range_km") >= 199.8, "range {}", get("wltc3b_range_km"));
    assert_eq!((get("wltc3b_miss_s"), get("us06_miss_s")), (0.0, 0.0));
    // No feasible grid cell is quicker than the refined optimum (by more than a grid step).
    let csv = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (t, r, mw, mu) = (col("t100_s"), col("wltc3b_range_km"), col("wltc3b_miss_s"), col("us06_miss_s"));
    let best_feasible = lines
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect::<Vec<_>>())
        .filter(|v| v[r] >= 200.0 && v[mw] == 0.0 && v[mu] == 0.0)
        .map(|v| v[t])
        .fold(f64::INFINITY, f64::min);
    assert!(
        best_feasible.is_finite() && get("t100_s") <= best_feasible + 0.05,
        "{} vs grid {best_feasible}",
        get("t100_s")
    );
    let img = image::open(out.join("heatmap_quickest_200km.png")).unwrap().to_rgb8();
    assert!(img.pixels().filter(|p| p.0 == [255, 255, 255]).count() > 10_000, "hatching drawn");
    assert!(out.join("pareto_t100_s_wltc3b_wh_per_km.csv").exists());
    std::fs::remove_dir_all(&out).ok();
}

/// `optimize` says when the optimum lies on a bound of the design box.
#[test]
fn optimize_reports_an_optimum_on_a_bound() {
    let o = bin()
        .args([
            "optimize",
            "scans/mini-cooper-se-range.toml",
            "--objective",
            "quickest_200km",
            "--json",
            "--set",
            "battery.usable_kwh=60",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // With a 60 kWh battery the range no longer binds: the quickest car takes the most torque.
    assert_eq!(v["on_bound"]["motor.max_torque_nm"], "max", "{v}");
    assert_eq!(v["feasible"], true);
    let o = bin()
        .args([
            "optimize",
            "scans/mini-cooper-se-range.toml",
            "--objective",
            "quickest_200km",
            "--set",
            "battery.usable_kwh=60",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("on bound    motor.max_torque_nm at its max 500"));
}

/// The acceleration trace at the speed cap shows the torque that holds the speed
/// (resistance and friction), not the envelope; and `motor-map` draws a map.
#[test]
fn trace_at_the_cap_and_motor_map() {
    let d = tmp("cycles-trace");
    let csv = d.join("acc.csv");
    let o = bin().args(["simulate", MINI, "--trace-csv", csv.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success());
    let cfg = load(MINI, &[]).nominal.resolve().unwrap();
    let c = cfg.coeffs();
    let last: Vec<f64> =
        std::fs::read_to_string(&csv).unwrap().lines().last().unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[1] - c.v_cap_m_s).abs() < 1e-9, "held at the cap");
    let hold = c.resistance_n(last[1]) / c.speed_factor + cfg.friction_torque_nm;
    assert!((last[3] - hold).abs() < 1e-9 && last[4] < 40e3, "torque {} (hold {hold}), power {}", last[3], last[4]);
    let png = d.join("map.png");
    let o = bin().args(["motor-map", MINI, "--cycle", "wltc3b", "--out", png.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("wltc3b (red; losses"));
    assert!(image::open(&png).unwrap().width() > 0);
    std::fs::remove_dir_all(&d).ok();
}

/// The loss model before the defaults changed stays reachable: with the old coefficients
/// written out, no inverter term and `spin_scaling = "rated_power"`, the loss is the old
/// formula's, `P_N (c_cu (M/M_max)² + c_fe w/w_N + c_ed (w/w_N)² + c_0)` folded as before, bit
/// for bit; and with `[vehicle.road_load]` the spin terms default to 0.
#[test]
fn the_old_loss_form_is_reachable_and_coast_down_has_no_spin_loss() {
    let old = [
        "motor.losses.copper=0.035",
        "motor.losses.inverter=0",
        "motor.losses.iron=0.004",
        "motor.losses.eddy=0.001",
        "motor.losses.constant=0.002",
        "motor.losses.spin_scaling=\"rated_power\"",
    ];
    let cfg = load(MINI, &old).nominal.resolve().unwrap();
    let c = CycleCoeffs::new(&cfg);
    let (p_n, m_max, w_n) = (cfg.p_n_w, cfg.curve.peak_torque_nm(), cfg.energy.corner_speed_rad_s);
    let (a_cu, a_fe, a_ed, a_0) =
        (p_n * 0.035 / (m_max * m_max), p_n * 0.004 / w_n, p_n * 0.001 / (w_n * w_n), p_n * 0.002);
    for (m, w) in [(10.0, 100.0), (-50.0, 700.0), (370.0, 400.0), (0.0, 1000.0)] {
        assert_eq!(c.loss_w(m, w), a_cu * m * m + a_fe * w + a_ed * w * w + a_0, "M = {m}, w = {w}");
    }
    // Coast-down coefficients: the spin terms are inside A/B/C; the load terms stay.
    let dir = tmp("cycles-coast-down");
    let text = std::fs::read_to_string(common::repo(MINI)).unwrap();
    let path = dir.join("coast.toml");
    std::fs::write(
        &path,
        text.replace("drag_coefficient = 0.3\n", "")
            .replace("frontal_area_m2 = 2.1\n", "")
            .replace("rolling_coefficient = 0.01\n", ""),
    )
    .unwrap();
    let road = "vehicle.road_load={a_n = 150.0, b_n_per_m_s = 2.0, c_n_per_m2_s2 = 0.4}".to_string();
    let coast = |extra: &[&str]| {
        let mut sets = vec![road.clone()];
        sets.extend(extra.iter().map(|s| s.to_string()));
        let cfg = drivespace::scan::Scan::load(&path, &sets).unwrap().nominal.resolve().unwrap();
        CycleCoeffs::new(&cfg)
    };
    let c = coast(&[]);
    assert_eq!((c.loss_fe, c.loss_ed, c.loss_0), (0.0, 0.0, 0.0));
    assert!(c.loss_cu > 0.0 && c.loss_inv > 0.0);
    // A value the file gives is used.
    assert!(coast(&["motor.losses.iron=0.002"]).loss_fe > 0.0);
    std::fs::remove_dir_all(&dir).ok();
}
