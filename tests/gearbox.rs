//! Multi-speed gearboxes: a closed-form two-gear run (constant force per gear, no
//! resistance), the shift time as an exact delay, one ratio in a list against `gear_ratio`
//! (bit for bit, on every backend), the economy gear choice on drive cycles, the two-speed
//! scan and its comparison with a single ratio, and bad input.

use drivespace::model::energy::{CycleCoeffs, sync_power_w, with_sync};
use drivespace::model::trace::Trace;
use drivespace::model::{Config, V100_M_S};
use drivespace::scan::Scan;
use drivespace::scan::evaluate::evaluate;
use drivespace::sim::cycle::{choose_gear, gear_coeffs, simulate_cycle};
use drivespace::sim::select::Backend;
use drivespace::sim::{SimSettings, StopRule, simulate, simulate_trace};

use crate::common::{bin, gpu, grid_of, repo, tmp};

/// A car whose gears each give a constant force: constant-torque motor (base speed at
/// w_max), no drag, rolling resistance, friction or rotor inertia, so the acceleration in
/// gear g is `M k_g / m` and a shift coasts at constant speed.
fn constant_force_car(ratios: &str, shift_time_s: f64) -> Scan {
    let text = format!(
        r#"name = "constant-force"
[vehicle]
gear_ratios = {ratios}
shift_time_s = {shift_time_s}
body_mass_kg = 1500.0
rotating_mass_kg = 0.0
rotor_inertia_kg_m2 = 0.0
drag_coefficient = 0.0
frontal_area_m2 = 2.0
wheel_diameter_m = 0.6
rolling_coefficient = 0.0
drive_efficiency = 1.0
[motor]
kind = "pmsm"
max_torque_nm = 200.0
max_speed_rad_s = 790.0
zone_ratio = 1.0
[simulation]
dt_s = 0.01
t_end_s = 30.0
"#
    );
    Scan::from_text(&repo("constant-force.toml"), &text, &[]).unwrap()
}

#[test]
fn two_gears_with_constant_force_match_the_closed_form() {
    for shift in [0.0, 0.25] {
        let scan = constant_force_car("[10.0, 5.0]", shift);
        let cfg = scan.nominal.resolve().unwrap();
        let (dt, m, d_w, w_max, torque) = (0.01, 1500.0, 0.6, 790.0, 200.0);
        let (k1, k2) = (2.0 * 10.0 / d_w, 2.0 * 5.0 / d_w);
        let (a1, a2) = (torque * k1 / m, torque * k2 / m);
        let v_cap1 = w_max / k1;
        assert!(v_cap1 < V100_M_S, "the shift falls before 100 km/h");
        // Euler: v_k = min(k dt a1, v_cap1); the first k with v_k at the cap is the step
        // before which the car upshifts, at exactly v_cap1 (the rule: v >= v_cap of gear 1).
        let n1 = {
            let (mut v, mut k) = (0.0f64, 0u32);
            while v < v_cap1 {
                v += dt * a1;
                k += 1;
            }
            k
        };
        let ns = (shift / dt).round() as u32;
        let t_shift_end = (n1 + ns) as f64 * dt;
        let want_t100 = t_shift_end + (V100_M_S - v_cap1) / a2;
        let out = simulate(&cfg, &scan.settings, StopRule::RunToEnd);
        assert_eq!(out.shift_speed_m_s(), Some(v_cap1), "shift at the first gear's cap");
        let t100 = out.speed_event_s(0).unwrap();
        assert!((t100 - want_t100).abs() < 1e-9, "shift {shift}: t100 {t100} against {want_t100}");
        // The trace: gear 1, then the shift (no torque, constant speed), then gear 2.
        let (_, pts) = simulate_trace(&cfg, &scan.settings);
        let at = |t: f64| pts.iter().find(|p| (p.t_s - t).abs() < 1e-9).unwrap();
        assert_eq!(at(n1 as f64 * dt).gear, 1);
        if ns > 0 {
            let p = at((n1 + 1) as f64 * dt);
            assert!(p.shifting && p.gear == 2 && p.torque_nm == 0.0, "{p:?}");
            assert_eq!(p.v_m_s, v_cap1, "coasting without resistance keeps the speed");
        }
        let p = at(t_shift_end + 2.0 * dt);
        assert!(!p.shifting && p.gear == 2 && (p.torque_nm - torque).abs() < 1e-9, "{p:?}");
    }
}

#[test]
fn a_shift_time_delays_t100_by_exactly_the_coast() {
    let t100 = |shift: f64| {
        let scan = constant_force_car("[10.0, 5.0]", shift);
        let cfg = scan.nominal.resolve().unwrap();
        simulate(&cfg, &scan.settings, StopRule::RunToEnd).speed_event_s(0).unwrap()
    };
    let base = t100(0.0);
    for shift in [0.1, 0.3, 1.0] {
        let d = t100(shift) - base;
        assert!((d - shift).abs() < 1e-9, "shift {shift} s delays t100 by {d} s");
    }
}

#[test]
fn the_faster_gear_is_taken_when_it_accelerates_harder() {
    // Three gears with a constant force each: the force is larger in the lower gear, so the
    // car shifts only at each cap, one gear at a time, and never down.
    let scan = constant_force_car("[12.0, 8.0, 5.0]", 0.0);
    let cfg = scan.nominal.resolve().unwrap();
    let (_, pts) = simulate_trace(&cfg, &scan.settings);
    let gears: Vec<u8> = pts.iter().map(|p| p.gear).collect();
    assert!(gears.windows(2).all(|w| w[1] >= w[0]), "never down");
    assert_eq!(gears.last(), Some(&3));
    // A real motor (constant power above its corner): the rule shifts where the next gear
    // pulls at least as hard, before the first gear's cap.
    let scan = Scan::load(&repo("scans/two-speed.toml"), &[]).unwrap();
    let cfg = scan.nominal.resolve().unwrap();
    let out = simulate(&cfg, &scan.settings, StopRule::RunToEnd);
    let v_shift = out.shift_speed_m_s().unwrap();
    let cap1 = cfg.in_gear(0).speed_cap_m_s();
    assert!(v_shift > 0.0 && v_shift <= cap1 + 1e-9, "shift at {v_shift} m/s, cap {cap1}");
}

/// The Mini scan with its single ratio written as a one-element list.
fn mini_as_list() -> Scan {
    let text = std::fs::read_to_string(repo("scans/mini-cooper-se.toml")).unwrap();
    assert!(text.contains("gear_ratio = 13.0"), "the Mini file's ratio line changed");
    let text = text
        .replace("gear_ratio = 13.0", "gear_ratios = [13.0]")
        .replace("\"vehicle.gear_ratio\"", "\"vehicle.gear_ratios[0]\"");
    let text = text.replace("points = 512 }", "points = 24 }");
    Scan::from_text(&repo("scans/mini-list.toml"), &text, &[]).unwrap()
}

#[test]
fn one_ratio_in_a_list_is_bit_identical_to_gear_ratio() {
    let list = mini_as_list();
    let text =
        std::fs::read_to_string(repo("scans/mini-cooper-se.toml")).unwrap().replace("points = 512 }", "points = 24 }");
    let single = Scan::from_text(&repo("scans/mini-cooper-se.toml"), &text, &[]).unwrap();
    assert_eq!(single.grid.as_ref().unwrap().axes[1].points, 24);
    assert_eq!(list.grid.as_ref().unwrap().axes[0].path.name(), "vehicle.gear_ratios[0]");
    let mut backends = vec![Backend::Cpu];
    if let Some(g) = gpu() {
        backends.push(Backend::Gpu(g));
    }
    for b in &backends {
        let a = evaluate(&list, b, true, false).unwrap();
        let s = evaluate(&single, b, true, false).unwrap();
        assert_eq!(a.metrics, s.metrics, "{}: metrics", b.name());
        assert_eq!(a.objectives, s.objectives, "{}: objectives", b.name());
    }
    // The reference, on the nominal design, with the trace.
    let (ca, cs) = (list.nominal.resolve().unwrap(), single.nominal.resolve().unwrap());
    assert_eq!(simulate_trace(&ca, &list.settings), simulate_trace(&cs, &single.settings));
}

/// The same car locked in gear g.
fn locked(cfg: &Config, g: usize) -> Config {
    let mut c = cfg.in_gear(g);
    c.gear_ratios = vec![c.gear_ratio];
    c
}

#[test]
fn the_economy_choice_never_costs_more_than_either_gear() {
    let scan = Scan::load(&repo("scans/two-speed.toml"), &[]).unwrap();
    let cfg = scan.nominal.resolve().unwrap();
    for name in ["wltc3b", "udds", "hwfet", "us06"] {
        let t = Trace::built_in(name).unwrap();
        let ivs = t.intervals();
        let gears = gear_coeffs(&cfg);
        let env = drivespace::model::energy::envelope_of(&cfg);
        // Per interval: no gear that follows the trace needs less battery power (a change of
        // gear from the one before with its rotor's spin-up or down).
        let mut prev = 0;
        for iv in &ivs {
            let (k, o) = choose_gear(&gears, iv, None, &env, None, prev);
            for (j, c) in gears.iter().enumerate() {
                let alone = drivespace::model::energy::interval(c, iv, None, &env);
                let alone =
                    if j == prev { alone } else { with_sync(c, alone, sync_power_w(&gears[prev], c, iv), iv.dt_s) };
                if !alone.missed {
                    assert!(!o.missed, "{name}: a gear follows, so the choice does");
                    assert!(o.battery_w <= alone.battery_w, "{name}: gear {} chosen over {j}", k + 1);
                }
            }
            prev = k;
        }
        // Over the trace the choice is greedy (interval by interval, each shift's rotor energy
        // included), not the optimum of the whole cycle: it may cost a little more than a gear
        // held throughout. Shown, and bounded loosely (docs/model.md, section 7a).
        let both = simulate_cycle(&cfg, &CycleCoeffs::new(&cfg), &ivs, false);
        for g in 0..cfg.gears() {
            let c = locked(&cfg, g);
            let alone = simulate_cycle(&c, &CycleCoeffs::new(&c), &ivs, false);
            if alone.missed == 0 {
                let excess = both.energy_j / alone.energy_j - 1.0;
                eprintln!("{name}: the choice against gear {} held: {:+.2} %", g + 1, 100.0 * excess);
                assert!(excess < 0.02, "{name}: {} J against gear {} alone {} J", both.energy_j, g + 1, alone.energy_j);
            }
        }
        let share: f64 = both.gear_m.iter().sum();
        assert!((share - t.distance_m()).abs() < 1e-6 * t.distance_m(), "{name}: distance by gear adds up");
    }
}

#[test]
fn the_two_speed_scan_maps_both_ratios_and_compares_with_one() {
    let d = tmp("two-speed");
    let out = d.join("out");
    let o = bin().args(["scan", "scans/two-speed.toml", "--backend", "cpu", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in
        ["heatmap_t100_s.png", "heatmap_vmax_m_s.png", "heatmap_wltc3b_wh_per_km.png", "heatmap_shift_speed_m_s.png"]
    {
        assert!(out.join(f).exists(), "{f}");
    }
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let gains = s["gearbox_gain"].as_array().unwrap();
    assert_eq!(gains.len(), 2, "one comparison per refined objective");
    for g in gains {
        // The gearbox optimum is at least as good as the best single ratio: the single
        // ratio is one of the gearbox's designs (both gears equal) only in the limit, so it
        // must not win by more than the search tolerance.
        let (a, b) = (g["objective_value"].as_f64().unwrap(), g["single_ratio_objective"].as_f64().unwrap());
        assert!(a <= b * (1.0 + 1e-3), "{}: gearbox {a} against single ratio {b}", g["objective"]);
        let r = g["gear_ratios"].as_array().unwrap();
        assert!(r[0].as_f64().unwrap() > r[1].as_f64().unwrap());
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## What the gearbox buys") && md.contains("0-100 km/h time t100 [s]"));
    let q = &s["objectives"]["quickest_250"]["best"];
    assert!(q["metrics"]["vmax_m_s"].as_f64().unwrap() >= 69.4, "{q}");
}

#[test]
fn bad_gearbox_input_is_one_line_exit_2() {
    // (A single ratio set on the gearbox replaces it, `tests/first_hour.rs`; a file giving
    // both is refused, `tests/datasheet.rs`.)
    let cases: [(&[&str], &str); 4] = [
        (&["vehicle.gear_ratios=[8.0, 12.0]"], "must be below the ratio before it"),
        (&["vehicle.gear_ratios=[12.0, 0.0]"], "vehicle.gear_ratios[1] = 0"),
        (&["vehicle.gear_ratios=[20.0, 12.0, 8.0, 6.0, 4.0]"], "1 to 4 ratios"),
        (&["vehicle.gear_ratios[2]=5.0"], "no index 2"),
    ];
    for (sets, want) in cases {
        let mut c = bin();
        c.args(["validate", "scans/two-speed.toml"]);
        for s in sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains(want) && err.trim().lines().count() == 1, "{sets:?}: {err}");
        assert!(err.contains("scans/two-speed.toml"), "names the file: {err}");
    }
    // Axes on a ratio index the file does not have, and on the single-ratio key.
    let text = std::fs::read_to_string(repo("scans/two-speed.toml")).unwrap();
    let dir = tmp("gearbox-axes");
    for (from, to, want) in [
        (
            "{ path = \"vehicle.gear_ratios[1]\", min = 3.0",
            "{ path = \"vehicle.gear_ratios[2]\", min = 3.0",
            "no index 2",
        ),
        (
            "{ path = \"vehicle.gear_ratios[0]\", min = 10.0",
            "{ path = \"vehicle.gear_ratio\", min = 10.0",
            "vary vehicle.gear_ratios[0]",
        ),
    ] {
        assert!(text.contains(from));
        crate::common::refused_by_validate(&dir, "bad.toml", &text.replace(from, to), want);
    }
    let _ = SimSettings::paper(1.0);
}

#[test]
fn the_lockstep_reproduces_the_reference_with_gears() {
    use drivespace::model::params::ParamPath;
    use drivespace::sim::cpu::run_lockstep_gears;
    use drivespace::sim::gearbox::Gearbox;
    let variants: [&[&str]; 4] = [
        &[],
        &["simulation.integrator=\"rk4\""],
        &["vehicle.wind_speed_m_s=-3.0"],
        &["vehicle.shift_time_s=0.0", "vehicle.gear_ratios=[18.0, 6.0, 2.5]"],
    ];
    for sets in variants {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scan = Scan::load(&repo("scans/two-speed.toml"), &sets).unwrap();
        // 130 configurations (two blocks and a part) over the first and second ratio.
        let configs = grid_of(&scan, (ParamPath::GearRatio0, 12.0, 24.0, 13), (ParamPath::GearRatio1, 3.0, 6.6, 10));
        let gb: Vec<Gearbox> = configs.iter().map(|c| Gearbox::new(c, scan.settings.dt_s)).collect();
        for stop in [StopRule::RunToEnd, StopRule::AllEvents] {
            let lock = run_lockstep_gears(&gb, &scan.settings, stop, &|_| {});
            let mut shifted = 0;
            for (k, (c, o)) in configs.iter().zip(&lock).enumerate() {
                let want = simulate(c, &scan.settings, stop);
                // Bit for bit, with the stop step rounded to the lockstep's exit checks.
                assert_eq!(o.speed_events_s(), want.speed_events_s(), "{sets:?} cell {k}");
                assert_eq!(o.distance_events(), want.distance_events(), "{sets:?} cell {k}");
                assert_eq!(o.shift_speed_m_s(), want.shift_speed_m_s(), "{sets:?} cell {k}");
                if stop == StopRule::RunToEnd {
                    assert_eq!(*o, want, "{sets:?} cell {k}");
                }
                shifted += o.shift_speed_m_s().is_some() as usize;
            }
            assert!(shifted > 100, "{sets:?}: most cars shift ({shifted})");
        }
    }
}

#[test]
fn the_cycle_lockstep_reproduces_the_reference_with_gears() {
    use drivespace::model::params::ParamPath;
    use drivespace::sim::cycle::run_cycle_lockstep_gears;
    for sets in [&[][..], &["vehicle.wind_speed_m_s=2.0"][..]] {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scan = Scan::load(&repo("scans/two-speed.toml"), &sets).unwrap();
        let configs: Vec<Config> = (0..21)
            .map(|c| {
                let mut d = scan.nominal.clone();
                d.set(ParamPath::GearRatio0, 11.0 + 0.7 * c as f64);
                d.set(ParamPath::GearRatio1, 3.0 + 0.3 * c as f64);
                d.resolve().unwrap()
            })
            .collect();
        for name in ["wltc3b", "us06"] {
            let t = Trace::built_in(name).unwrap();
            let ivs = t.intervals();
            let lock = run_cycle_lockstep_gears(&configs, &ivs, false);
            for (c, got) in configs.iter().zip(&lock) {
                assert_eq!(*got, simulate_cycle(c, &CycleCoeffs::new(c), &ivs, false), "{sets:?} {name}");
            }
        }
    }
}

// The WGSL kernel with gearboxes against the f64 reference: events within the GPU
// parity tolerances; a shift is an event, so where the f32 speed sits within rounding of
// the rule's threshold the shift (and what follows) may come one step apart.
gpu_test!(gpu_gearboxes_match_the_reference, |g| {
    use drivespace::model::params::ParamPath;
    let b = Backend::Gpu(g);
    for sets in [&[][..], &["simulation.integrator=\"rk4\"", "vehicle.wind_speed_m_s=-2.0"][..]] {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let scan = Scan::load(&repo("scans/two-speed.toml"), &sets).unwrap();
        let configs = grid_of(&scan, (ParamPath::GearRatio0, 10.0, 25.2, 20), (ParamPath::GearRatio1, 3.0, 9.08, 20));
        let coeffs: Vec<_> = configs.iter().map(|c| c.coeffs()).collect();
        for stop in [StopRule::RunToEnd, StopRule::AllEvents] {
            let got = b.run(&configs, &coeffs, &scan.settings, stop, &|_| {}).unwrap();
            let dt = scan.settings.dt_s;
            let (mut worst_t, mut one_step) = (0.0f64, 0);
            for (k, (c, o)) in configs.iter().zip(&got).enumerate() {
                let want = simulate(c, &scan.settings, stop);
                let (a, w) = (o.shift_speed_m_s(), want.shift_speed_m_s());
                assert_eq!(a.is_some(), w.is_some(), "{sets:?} cell {k}: shifts");
                if let (Some(a), Some(w)) = (a, w) {
                    assert!((a - w).abs() <= 1e-4 * w + 0.1 * dt * 30.0, "{sets:?} cell {k}: shift speed {a} vs {w}");
                }
                for (x, y) in o.speed_events_s().iter().zip(&want.speed_events_s()) {
                    match (x, y) {
                        (Some(x), Some(y)) => {
                            let d = (x - y).abs();
                            if d > 1e-4 * y.max(1.0) {
                                // A shift one step apart: the event moves by at most a step.
                                assert!(d <= 1.01 * dt, "{sets:?} cell {k}: {x} vs {y}");
                                one_step += 1;
                            }
                            worst_t = worst_t.max(d / y.max(1.0));
                        }
                        (None, None) => {}
                        _ => panic!("{sets:?} cell {k}: event reached on one side only: {x:?} {y:?}"),
                    }
                }
            }
            assert!(one_step * 50 <= configs.len(), "{sets:?}: {one_step} cells a step apart");
            eprintln!("{sets:?} {stop:?}: worst relative event difference {worst_t:.2e}, {one_step} a step apart");
        }
    }
});

// The drive-cycle kernel with gearboxes against the f64 reference: energy within the
// cycle parity tolerance, the same gear choices (distance by gear) except where two gears
// need the same power within f32 rounding.
gpu_test!(gpu_cycle_gear_choice_matches_the_reference, |g| {
    use drivespace::model::params::ParamPath;
    let b = Backend::Gpu(g);
    let scan = Scan::load(&repo("scans/two-speed.toml"), &[]).unwrap();
    let configs = grid_of(&scan, (ParamPath::GearRatio0, 10.0, 25.2, 20), (ParamPath::GearRatio1, 3.0, 8.6, 15));
    let coeffs: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    for name in ["wltc3b", "us06"] {
        let t = Trace::built_in(name).unwrap();
        let ivs = t.intervals();
        let got = b.run_cycle(&configs, &coeffs, &ivs, false, &|_| {}).unwrap();
        let (mut worst_e, mut worst_share) = (0.0f64, 0.0f64);
        for (k, (c, o)) in configs.iter().zip(&got).enumerate() {
            let want = simulate_cycle(c, &CycleCoeffs::new(c), &ivs, false);
            let e = (o.energy_j - want.energy_j).abs() / want.energy_j.abs().max(1.0);
            assert!(e < 1e-4, "{name} cell {k}: energy {} vs {}", o.energy_j, want.energy_j);
            let d = t.distance_m();
            for (a, w) in o.gear_m.iter().zip(&want.gear_m) {
                worst_share = worst_share.max((a - w).abs() / d);
            }
            assert_eq!(o.missed, want.missed, "{name} cell {k}: missed intervals");
            worst_e = worst_e.max(e);
        }
        assert!(worst_share < 1e-3, "{name}: distance by gear differs by {worst_share}");
        eprintln!("{name}: worst energy {worst_e:.2e}, worst share {worst_share:.2e}");
    }
});

#[test]
fn compare_and_simulate_take_a_single_ratio_variant_of_a_gearbox_file() {
    // The file's design box varies two ratios; a one-ratio variant leaves it meaningless,
    // and the commands that run the nominal design only do not check it.
    let o =
        bin().args(["compare", "scans/two-speed.toml", "--variant", "vehicle.gear_ratios=[8.88]"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("variant 1") && out.contains("t100_s"), "{out}");
    let o = bin().args(["simulate", "scans/two-speed.toml", "--set", "vehicle.gear_ratios=[8.88]"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("gearbox"), "one ratio: no gearbox line");
    // A scan still checks the box.
    let o = bin()
        .args(["scan", "scans/two-speed.toml", "--set", "vehicle.gear_ratios=[8.88]", "--out"])
        .arg(tmp("two-speed-single").join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
