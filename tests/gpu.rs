//! The WGSL kernel: validated with naga (no GPU needed), its structs checked against the
//! Rust `#[repr(C)]` twins, and — on a real adapter — parity with the CPU f64 lockstep.
//!
//! GPU tests print `SKIP: no GPU adapter` where none exists and fail instead when
//! `DRIVESPACE_REQUIRE_GPU=1` (CI sets it and installs Mesa's lavapipe).

use std::mem::{offset_of, size_of};
use std::sync::Arc;

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::{Coeffs, Config, V100_M_S};
use drivespace::scan::Scan;
use drivespace::sim::gpu::{CYCLE_SHADER, GpuContext, SHADER};
use drivespace::sim::params::{
    GpuCycleParams, GpuCycleSettings, GpuCycleState, GpuGearParams, GpuParams, GpuSettings, GpuState,
};
use drivespace::sim::select::Backend;
use drivespace::sim::{EventMode, StopRule};
use wgpu::naga;

mod common;
use common::{FRONT_TRACTION, gpu, grid, load, mini_with_table, repo, tmp};

fn module() -> naga::Module {
    naga::front::wgsl::parse_str(SHADER).unwrap_or_else(|e| panic!("scan.wgsl: {}", e.emit_to_string(SHADER)))
}

fn cycle_module() -> naga::Module {
    naga::front::wgsl::parse_str(CYCLE_SHADER)
        .unwrap_or_else(|e| panic!("cycle.wgsl: {}", e.emit_to_string(CYCLE_SHADER)))
}

#[test]
fn shader_validates_with_naga() {
    for (name, m) in [("scan.wgsl", module()), ("cycle.wgsl", cycle_module())] {
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&m)
            .unwrap_or_else(|e| panic!("{name} does not validate: {e:?}"));
    }
}

/// (name, offset) of every member of the WGSL struct `name`, and its size.
fn wgsl_layout(m: &naga::Module, name: &str) -> (Vec<(String, u32)>, u32) {
    for (_, t) in m.types.iter() {
        if t.name.as_deref() == Some(name)
            && let naga::TypeInner::Struct { members, span } = &t.inner
        {
            return (members.iter().map(|x| (x.name.clone().unwrap_or_default(), x.offset)).collect(), *span);
        }
    }
    panic!("struct {name} not in scan.wgsl");
}

macro_rules! check_layout {
    ($m:expr, $wgsl:literal, $ty:ty, [$($field:ident),* $(,)?]) => {{
        let (members, span) = wgsl_layout(&$m, $wgsl);
        assert_eq!(span as usize, size_of::<$ty>(), "size of {} vs {}", $wgsl, stringify!($ty));
        let rust: Vec<(&str, usize)> = vec![$((stringify!($field), offset_of!($ty, $field))),*];
        // Every named (non-padding) WGSL member has a Rust field at the same offset.
        let named: Vec<&(String, u32)> = members.iter().filter(|(n, _)| !n.starts_with('_')).collect();
        assert_eq!(named.len(), rust.len(), "{}: member count", $wgsl);
        for ((wn, wo), (rn, ro)) in named.iter().zip(&rust) {
            assert_eq!(wn, rn, "{}: member order", $wgsl);
            assert_eq!(*wo as usize, *ro, "{}.{}: offset", $wgsl, wn);
        }
    }};
}

#[test]
fn struct_layouts_match_wgsl() {
    let m = module();
    check_layout!(
        m,
        "Settings",
        GpuSettings,
        [
            dt_s,
            step_begin,
            step_count,
            n_cells,
            integrator,
            stop_early,
            n_table,
            n_speed,
            n_dist,
            one,
            speed_targets_m_s,
            dist_targets_m
        ]
    );
    // Params is generated from the one coefficient list: compare every generated field
    // with the WGSL struct, so a coefficient added to the list fails here until the shader
    // declares it.
    let (members, span) = wgsl_layout(&m, "Params");
    assert_eq!(span as usize, size_of::<GpuParams>(), "size of Params vs GpuParams");
    let wgsl: Vec<(String, usize)> =
        members.iter().filter(|(n, _)| !n.starts_with('_')).map(|(n, o)| (n.clone(), *o as usize)).collect();
    let rust: Vec<(String, usize)> = GpuParams::layout().into_iter().map(|(n, o)| (n.to_string(), o)).collect();
    assert_eq!(wgsl, rust, "Params members (name, offset) vs GpuParams");
    assert_eq!(&rust[..Coeffs::NAMES.len()].iter().map(|r| r.0.as_str()).collect::<Vec<_>>()[..], Coeffs::NAMES);
    check_layout!(
        m,
        "State",
        GpuState,
        [
            v_m_s,
            s_m,
            s_comp_m,
            v_peak_m_s,
            steps,
            pending,
            v_comp_m_s,
            ev_k,
            ev_x0,
            ev_x1,
            dv0,
            dv1,
            gear,
            shift_left,
            shift_k,
            shift_v_m_s
        ]
    );
    check_layout!(
        m,
        "GearParams",
        GpuGearParams,
        [
            n,
            shift_steps,
            inv_mass_neutral,
            speed_factor,
            friction_force_n,
            inv_mass_1_kg,
            v_cap_m_s,
            traction_a_n,
            traction_b
        ]
    );
}

/// The drive-cycle kernel's structs: `CycleParams` is generated from the cycle coefficient
/// list, the others are checked field by field.
#[test]
fn cycle_struct_layouts_match_wgsl() {
    let m = cycle_module();
    let (members, span) = wgsl_layout(&m, "CycleParams");
    assert_eq!(span as usize, size_of::<GpuCycleParams>());
    let wgsl: Vec<(String, usize)> =
        members.iter().filter(|(n, _)| !n.starts_with('_')).map(|(n, o)| (n.clone(), *o as usize)).collect();
    let rust: Vec<(String, usize)> = GpuCycleParams::layout().into_iter().map(|(n, o)| (n.to_string(), o)).collect();
    assert_eq!(wgsl, rust, "CycleParams (name, offset) vs GpuCycleParams");
    assert_eq!(
        &rust[..CycleCoeffs::NAMES.len()].iter().map(|r| r.0.as_str()).collect::<Vec<_>>()[..],
        CycleCoeffs::NAMES
    );
    check_layout!(
        m,
        "CycleSettings",
        GpuCycleSettings,
        [n_cells, n_table, interval_begin, interval_count, has_grade, one]
    );
    check_layout!(
        m,
        "CycleState",
        GpuCycleState,
        [energy_j, energy_comp, regen_j, regen_comp, missed_s, missed_comp, missed, gear_m]
    );
}

/// Parity of the f32 kernel with the f64 lockstep over `configs`.
///
/// Tolerances: event times within 2 ms, speeds within 0.01 m/s, reached flags identical.
/// Where a crossing is ill-conditioned — the car creeps up on the target with little
/// acceleration left, so an f32 rounding of the speed moves the time a lot — the time is
/// bounded instead by 0.01 m/s / a(target) (+ 2 ms), and a flag may differ only where the
/// target lies within 0.01 m/s of the top speed reached (or 0.5 m of the end distance).
fn parity(tag: &str, g: &Arc<GpuContext>, scan: &Scan, configs: &[Config], stop: StopRule) {
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let s = &scan.settings;
    let want = Backend::Cpu.run(configs, &coeffs, s, stop, &|_| {}).expect("CPU run");
    let backend = Backend::Gpu(g.clone());
    let got = backend.run(configs, &coeffs, s, stop, &|_| {}).expect("GPU run");
    let (mut plain, mut conditioned, mut quantised, mut flag_edge, mut unreached) = (0, 0, 0, 0, 0);
    let (mut worst_t, mut worst_v): (f64, f64) = (0.0, 0.0);
    for c in 0..configs.len() {
        let (w, o) = (&want[c], &got[c]);
        for j in 0..s.speed_targets_m_s.len() {
            let target = s.speed_targets_m_s[j];
            match (w.speed_event_s[j], o.speed_event_s[j]) {
                (Some(a), Some(b)) => {
                    let acc = coeffs[c].accel(target.min(coeffs[c].v_cap_m_s)).max(1e-9);
                    let err = (a - b).abs();
                    worst_t = worst_t.max(err);
                    if err <= 0.002 {
                        plain += 1;
                    } else if s.events == EventMode::Sample && (err - s.dt_s).abs() < 1e-9 {
                        // Sampled times are step times: a crossing within rounding of a
                        // step boundary moves by exactly one step.
                        quantised += 1;
                    } else {
                        assert!(err <= 0.01 / acc + 0.002, "{tag} cell {c} speed target {j}: {a} vs {b} (a = {acc})");
                        conditioned += 1;
                    }
                }
                (None, None) => unreached += 1,
                (a, b) => {
                    assert!(
                        (w.v_peak_m_s - target).abs() < 0.01,
                        "{tag} cell {c}: reached flag differs ({a:?} vs {b:?})"
                    );
                    flag_edge += 1;
                }
            }
        }
        for j in 0..s.distance_targets_m.len() {
            match (w.distance_event[j], o.distance_event[j]) {
                (Some(a), Some(b)) => {
                    worst_t = worst_t.max((a.0 - b.0).abs());
                    worst_v = worst_v.max((a.1 - b.1).abs());
                    let dt_err = (a.0 - b.0).abs();
                    if s.events == EventMode::Sample && (dt_err - s.dt_s).abs() < 1e-9 {
                        quantised += 1;
                    } else {
                        assert!(dt_err <= 0.002, "{tag} cell {c} distance {j}: t {} vs {}", a.0, b.0);
                        assert!((a.1 - b.1).abs() <= 0.01, "{tag} cell {c} distance {j}: v {} vs {}", a.1, b.1);
                        plain += 1;
                    }
                }
                (None, None) => unreached += 1,
                (a, b) => {
                    assert!(
                        (w.s_end_m - s.distance_targets_m[j]).abs() < 0.5,
                        "{tag} cell {c}: distance flag differs ({a:?} vs {b:?})"
                    );
                    flag_edge += 1;
                }
            }
        }
        if stop == StopRule::RunToEnd {
            worst_v = worst_v.max((w.v_end_m_s - o.v_end_m_s).abs()).max((w.v_peak_m_s - o.v_peak_m_s).abs());
            assert!(
                (w.v_end_m_s - o.v_end_m_s).abs() <= 0.01,
                "{tag} cell {c}: v_end {} vs {}",
                w.v_end_m_s,
                o.v_end_m_s
            );
            assert!((w.v_peak_m_s - o.v_peak_m_s).abs() <= 0.01, "{tag} cell {c}: v_peak");
        }
    }
    eprintln!(
        "{tag}: {} cells on {}: {plain} events within 2 ms, {conditioned} by the conditioning bound, {quantised} one sample step apart, {flag_edge} flag differences at the edge, {unreached} unreached in both; worst |dt| {:.2e} s, worst |dv| {:.2e} m/s",
        configs.len(),
        g.info.name,
        worst_t,
        worst_v
    );
    assert!(unreached > 0 || tag.contains("table"), "{tag}: the grid should include unreached cells");
    assert!(flag_edge * 100 <= configs.len(), "{tag}: too many flag differences ({flag_edge})");
    assert!(quantised * 100 <= configs.len(), "{tag}: too many one-step sample differences ({quantised})");
}

#[test]
fn parity_tesla_every_zone_and_speed_limit() {
    let Some(g) = gpu() else { return };
    // i from 1.5 (power-limited, all three induction zones) to 32 (v_cap below 100 km/h:
    // t100 never reached); 25 s is too short for the quarter mile at the lowest ratios.
    let scan = load("scans/tesla-s-p85.toml", &["simulation.t_end_s=25"]);
    let configs = grid(&scan, (1.5, 32.0, 61), (250.0, 900.0, 17));
    assert!(configs.iter().any(|c| c.speed_cap_m_s() < V100_M_S));
    parity("tesla euler", &g, &scan, &configs, StopRule::RunToEnd);
}

#[test]
fn parity_mini_early_exit_and_rk4_sampled() {
    let Some(g) = gpu() else { return };
    let scan =
        load("scans/mini-cooper-se.toml", &["simulation.speed_targets=[{name=\"t_60mph_s\", speed_m_s=26.8224}]"]);
    let configs = grid(&scan, (3.0, 45.0, 57), (120.0, 900.0, 19));
    parity("mini euler early-exit", &g, &scan, &configs, StopRule::AllEvents);
    let scan = load("scans/mini-cooper-se.toml", &["simulation.integrator=rk4", "simulation.events=sample"]);
    parity("mini rk4 sample", &g, &scan, &configs, StopRule::RunToEnd);
}

#[test]
fn parity_options_traction_wind_grade() {
    let Some(g) = gpu() else { return };
    let mut sets = vec!["vehicle.wind_speed_m_s=-4", "vehicle.grade_percent=3"];
    sets.extend(FRONT_TRACTION);
    let scan = load("scans/mini-cooper-se.toml", &sets);
    let configs = grid(&scan, (3.0, 45.0, 41), (120.0, 900.0, 13));
    parity("mini traction+wind+grade", &g, &scan, &configs, StopRule::RunToEnd);
}

#[test]
fn parity_table_curve() {
    let Some(g) = gpu() else { return };
    let dir = tmp("gpu-table");
    // A measured-looking curve: torque sags a little before the corner, falls after it.
    let path = mini_with_table(&dir, "[[0, 300], [200, 298], [400, 290], [600, 200], [900, 130], [1200, 95]]");
    let scan = Scan::load(&path, &[]).unwrap();
    let configs = grid(&scan, (3.0, 20.0, 35), (150.0, 800.0, 11));
    parity("mini table", &g, &scan, &configs, StopRule::RunToEnd);
    std::fs::remove_dir_all(&dir).ok();
}

/// `scan` on the GPU adapter and on the CPU fallback: same cells, same columns, matching
/// values, and the same refined optima.
#[test]
fn scan_matches_on_both_backends() {
    let Some(g) = gpu() else { return };
    let sets = vec![
        "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=40}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=36}]".to_string(),
    ];
    let scan = Scan::load(&repo("scans/mini-cooper-se.toml"), &sets).unwrap();
    let dir = tmp("gpu-scan");
    let run = |b: &Backend, tag: &str| {
        let out = dir.join(tag);
        let s = drivespace::scan::pipeline::run_scan(&scan, b, None, &out, false, std::time::Instant::now()).unwrap();
        (serde_json::to_value(&s).unwrap(), std::fs::read_to_string(out.join("grid.csv")).unwrap())
    };
    let (sg, cg) = run(&Backend::Gpu(g), "gpu");
    let (sc, cc) = run(&Backend::Cpu, "cpu");
    assert_eq!(sg["backend"], "gpu");
    let (lg, lc): (Vec<&str>, Vec<&str>) = (cg.lines().collect(), cc.lines().collect());
    assert_eq!(lg.len(), lc.len());
    assert_eq!(lg[0], lc[0], "same columns");
    let header: Vec<&str> = lg[0].split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (t100, tq) = (col("t100_s"), col("t_quarter_s"));
    for (a, b) in lg.iter().zip(&lc).skip(1) {
        let (a, b): (Vec<&str>, Vec<&str>) = (a.split(',').collect(), b.split(',').collect());
        for c in [t100, tq] {
            assert_eq!(a[c].is_empty(), b[c].is_empty(), "reached flags");
            if !a[c].is_empty() {
                let (x, y): (f64, f64) = (a[c].parse().unwrap(), b[c].parse().unwrap());
                assert!((x - y).abs() <= 0.002, "{} {x} vs {y}", header[c]);
            }
        }
    }
    for o in ["j2", "j3"] {
        let (a, b) = (&sg["objectives"][o]["best"]["x"], &sc["objectives"][o]["best"]["x"]);
        for k in ["motor.max_torque_nm", "vehicle.gear_ratio"] {
            let (x, y) = (a[k].as_f64().unwrap(), b[k].as_f64().unwrap());
            assert!((x - y).abs() <= 1e-3 * y.abs(), "{o} {k}: gpu {x} vs cpu {y}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A device lost in the middle of a scan (destroyed for real after the first segment, by a
/// context built with the test-only constructor): an error that is not an input error (the
/// CLI's exit 1), names the adapter and the loss, and no outputs written.
#[test]
fn device_lost_mid_scan_is_an_error_and_writes_nothing() {
    let Some(_) = gpu() else { return };
    let ctx = GpuContext::open(None).unwrap().expect("adapter").losing_device_after_first_segment();
    let name = ctx.info.name.clone();
    let backend = Backend::Gpu(Arc::new(ctx));
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let out = tmp("gpu-lost");
    let err = drivespace::scan::pipeline::run_scan(&scan, &backend, None, &out, false, std::time::Instant::now())
        .expect_err("a lost device is an error");
    let msg = err.to_string();
    assert!(!err.is_input(), "{msg}");
    assert!(msg.contains("device lost") && msg.contains(&name), "{msg}");
    for f in ["grid.csv", "summary.json", "report.md"] {
        assert!(!out.join(f).exists(), "{f} written after a lost device");
    }
}

/// A configuration whose coefficients f32 cannot hold (a mass of 1e40 kg: 1/m flushes
/// towards zero) is refused on the GPU backend with an input error naming the cell and the
/// coefficient, instead of giving nonsense times; the f64 CPU backend runs it.
#[test]
fn coefficients_outside_f32_are_refused_on_the_gpu() {
    let Some(g) = gpu() else { return };
    let scan = load("scans/mini-cooper-se.toml", &["vehicle.body_mass_kg=1e40", "couplings.body_mass_kg_per_kw=0"]);
    let configs = grid(&scan, (4.0, 16.0, 3), (150.0, 700.0, 3));
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let err = Backend::Gpu(g).run(&configs, &coeffs, &scan.settings, StopRule::AllEvents, &|_| {}).unwrap_err();
    assert!(err.is_input(), "{err}");
    assert!(err.to_string().contains("grid cell 0: coefficient") && err.to_string().contains("--backend cpu"), "{err}");
    let cpu = Backend::Cpu.run(&configs, &coeffs, &scan.settings, StopRule::AllEvents, &|_| {}).unwrap();
    assert!(cpu.iter().all(|o| o.speed_event_s[0].is_none()), "a 1e40 kg car does not reach 100 km/h");
}
