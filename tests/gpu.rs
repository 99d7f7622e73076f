//! The WGSL kernel: validated with naga (no GPU needed), its structs checked against the
//! Rust `#[repr(C)]` twins, and — on a real adapter — parity with the CPU f64 lockstep.
//!
//! GPU tests print `SKIP: no GPU adapter` where none exists and fail instead when
//! `DRIVESPACE_REQUIRE_GPU=1` (CI sets it and installs Mesa's lavapipe).

use std::sync::Arc;

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::{Coeffs, V100_M_S};
use drivespace::scan::Scan;
use drivespace::sim::StopRule;
use drivespace::sim::gpu::{GpuContext, shader};
use drivespace::sim::params::{GpuCycleParams, GpuParams};
use drivespace::sim::select::Backend;
use wgpu::naga;

use crate::common::{FRONT_TRACTION, grid, load, mini_with_table, parity, repo, tmp};

fn parse(name: &str, src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)))
}

fn module() -> naga::Module {
    parse("scan kernel", shader::scan_source())
}

fn cycle_module() -> naga::Module {
    parse("cycle kernel", shader::cycle_source())
}

#[test]
fn shader_validates_with_naga() {
    for (name, m) in [("scan kernel", module()), ("cycle kernel", cycle_module())] {
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&m)
            .unwrap_or_else(|e| panic!("{name} does not validate: {e:?}"));
    }
}

/// (name, offset) of every member of the WGSL struct `name`, and its size.
fn wgsl_layout(m: &naga::Module, name: &str) -> (Vec<(String, usize)>, usize) {
    for (_, t) in m.types.iter() {
        if t.name.as_deref() == Some(name)
            && let naga::TypeInner::Struct { members, span } = &t.inner
        {
            return (
                members.iter().map(|x| (x.name.clone().unwrap_or_default(), x.offset as usize)).collect(),
                *span as usize,
            );
        }
    }
    panic!("struct {name} not in the kernel");
}

/// Every struct the kernel shares with Rust, as naga lays it out from the composed source,
/// against the `#[repr(C)]` twin: same members in the same order at the same offsets, same
/// size (WGSL's alignment rules differ from C's: a vec4 member aligns to 16 bytes).
fn check_layouts(m: &naga::Module, layouts: Vec<shader::StructLayout>) {
    for (name, rust, size) in layouts {
        let (members, span) = wgsl_layout(m, name);
        assert_eq!(span, size, "size of WGSL {name} vs its Rust twin");
        let rust: Vec<(String, usize)> = rust.into_iter().map(|(n, o)| (n.to_string(), o)).collect();
        assert_eq!(members, rust, "WGSL {name} members (name, offset) vs its Rust twin");
    }
}

#[test]
fn struct_layouts_match_wgsl() {
    check_layouts(&module(), shader::scan_layouts());
    // Params is generated from the one coefficient list, in its order.
    let names: Vec<&str> = GpuParams::layout().iter().map(|r| r.0).collect();
    assert_eq!(&names[..Coeffs::NAMES.len()], Coeffs::NAMES);
}

#[test]
fn cycle_struct_layouts_match_wgsl() {
    check_layouts(&cycle_module(), shader::cycle_layouts());
    let names: Vec<&str> = GpuCycleParams::layout().iter().map(|r| r.0).collect();
    assert_eq!(&names[..CycleCoeffs::NAMES.len()], CycleCoeffs::NAMES);
}

/// A struct whose WGSL declaration disagrees with its Rust twin fails the check: the test
/// above can fail (a `vec4` after three `f32`s moves to offset 16 in WGSL, 12 in C).
#[test]
#[should_panic(expected = "size of WGSL Bad")]
fn a_misaligned_struct_fails_the_layout_check() {
    let m = parse(
        "bad",
        "struct Bad { a: f32, b: f32, c: f32, d: vec4<f32> }\n@group(0) @binding(0) var<uniform> u: Bad;\n",
    );
    check_layouts(&m, vec![("Bad", vec![("a", 0), ("b", 4), ("c", 8), ("d", 12)], 28)]);
}

gpu_test!(parity_tesla_every_zone_and_speed_limit, |g| {
    // i from 1.5 (power-limited, all three induction zones) to 32 (v_cap below 100 km/h:
    // t100 never reached); 25 s is too short for the quarter mile at the lowest ratios.
    let scan = load("scans/tesla-s-p85.toml", &["simulation.t_end_s=25"]);
    let configs = grid(&scan, (1.5, 32.0, 61), (250.0, 900.0, 17));
    assert!(configs.iter().any(|c| c.speed_cap_m_s() < V100_M_S));
    parity("tesla euler", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::RunToEnd);
});

gpu_test!(parity_mini_early_exit_and_rk4_sampled, |g| {
    let scan =
        load("scans/mini-cooper-se.toml", &["simulation.speed_targets=[{name=\"t_60mph_s\", speed_m_s=26.8224}]"]);
    let configs = grid(&scan, (3.0, 45.0, 57), (120.0, 900.0, 19));
    parity("mini euler early-exit", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::AllEvents);
    let scan = load("scans/mini-cooper-se.toml", &["simulation.integrator=rk4", "simulation.events=sample"]);
    parity("mini rk4 sample", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::RunToEnd);
});

gpu_test!(parity_options_traction_wind_grade, |g| {
    let mut sets = vec!["vehicle.wind_speed_m_s=-4", "vehicle.grade_percent=3"];
    sets.extend(FRONT_TRACTION);
    let scan = load("scans/mini-cooper-se.toml", &sets);
    let configs = grid(&scan, (3.0, 45.0, 41), (120.0, 900.0, 13));
    parity("mini traction+wind+grade", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::RunToEnd);
});

gpu_test!(parity_six_speed_targets, |g| {
    // Three targets of the file's own and the elasticity's two: every speed slot in use.
    let targets = "simulation.speed_targets=[{name=\"t_40_s\", speed_m_s=11.1}, {name=\"t_60_s\", speed_m_s=16.7}, {name=\"t_140_s\", speed_m_s=38.9}]";
    let scan = load("scans/mini-cooper-se.toml", &["simulation.elasticity=true", targets]);
    assert_eq!(scan.settings.speed_targets_m_s.len(), drivespace::sim::MAX_SPEED_TARGETS);
    let configs = grid(&scan, (3.0, 20.0, 31), (120.0, 900.0, 11));
    parity("mini six speed targets", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::AllEvents);
});

gpu_test!(parity_battery_limit, |g| {
    // 90 kW binds on most of the grid (the Mini's motor gives up to 290 kW here), not all.
    let scan = load("scans/mini-cooper-se.toml", &["battery.max_discharge_power_kw=90"]);
    let configs = grid(&scan, (3.0, 45.0, 41), (120.0, 900.0, 13));
    let bound = configs.iter().filter(|c| drivespace::model::battery_limited_from(c).is_some()).count();
    assert!(bound > 0 && bound < configs.len(), "{bound} battery-limited cells");
    parity("mini battery limit", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::RunToEnd);
});

gpu_test!(parity_table_curve, |g| {
    let dir = tmp("gpu-table");
    // A measured-looking curve: torque sags a little before the corner, falls after it.
    let path = mini_with_table(&dir, "[[0, 300], [200, 298], [400, 290], [600, 200], [900, 130], [1200, 95]]");
    let scan = Scan::load(&path, &[]).unwrap();
    let configs = grid(&scan, (3.0, 20.0, 35), (150.0, 800.0, 11));
    parity("mini table", &Backend::Gpu(g.clone()), &scan, &configs, StopRule::RunToEnd);
    std::fs::remove_dir_all(&dir).ok();
});

// `scan` on the GPU adapter and on the CPU fallback: same cells, same columns, matching
// values, and the same refined optima.
gpu_test!(scan_matches_on_both_backends, |g| {
    let sets = vec![
            "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=40}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=36}]".to_string(),
        ];
    let scan = Scan::load(&repo("scans/mini-cooper-se.toml"), &sets).unwrap();
    let dir = tmp("gpu-scan");
    let run = |b: &Backend, tag: &str| {
        let out = dir.join(tag);
        let s =
            drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(b), &out).unwrap();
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
});

// A device lost in the middle of a scan (destroyed for real after the first segment, by a
// context built with the test-only constructor): an error that is not an input error (the
// CLI's exit 1), names the adapter and the loss, and no outputs written.
gpu_test!(device_lost_mid_scan_is_an_error_and_writes_nothing, |_g| {
    let ctx = GpuContext::open(None).unwrap().expect("adapter").losing_device_after_first_segment();
    let name = ctx.info.name.clone();
    let backend = Backend::Gpu(Arc::new(ctx));
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let out = tmp("gpu-lost");
    let err = drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(&backend), &out)
        .expect_err("a lost device is an error");
    let msg = err.to_string();
    assert!(!err.is_input(), "{msg}");
    assert!(msg.contains("device lost") && msg.contains(&name), "{msg}");
    for f in ["grid.csv", "summary.json", "report.md"] {
        assert!(!out.join(f).exists(), "{f} written after a lost device");
    }
});

// A configuration whose coefficients f32 cannot hold (a drag coefficient of 1e39 kg/m,
// set on the coefficients: no input makes one, inputs are at most 1e9 in their unit) is
// refused on the GPU backend with an input error naming the cell and the coefficient,
// instead of giving nonsense times; the f64 CPU backend runs it.
gpu_test!(coefficients_outside_f32_are_refused_on_the_gpu, |g| {
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let configs = grid(&scan, (4.0, 16.0, 3), (150.0, 700.0, 3));
    let mut coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    for c in &mut coeffs {
        c.drag_kg_m = 1e39;
    }
    let err = Backend::Gpu(g).run(&configs, &coeffs, &scan.settings, StopRule::AllEvents, &|_| {}).unwrap_err();
    assert!(err.is_input(), "{err}");
    assert!(err.to_string().contains("grid cell 0: coefficient") && err.to_string().contains("--backend cpu"), "{err}");
    let cpu = Backend::Cpu.run(&configs, &coeffs, &scan.settings, StopRule::AllEvents, &|_| {}).unwrap();
    assert!(cpu.iter().all(|o| o.speed_event_s(0).is_none()), "a car of 1e39 kg/m drag does not reach 100 km/h");
});

// Both kernels keep their buffers, bind groups and pipelines between calls (as wgpu's
// repeated-compute example does): a second run of the same batch makes no device buffer,
// gives the same results bit for bit, and a smaller batch reuses the larger one's buffers.
gpu_test!(kernels_reuse_their_buffers_across_calls, |g| {
    use drivespace::model::trace::Trace;
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let configs = grid(&scan, (4.0, 16.0, 40), (150.0, 700.0, 30));
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    let b = Backend::Gpu(g.clone());
    let run = |n: usize| {
        let a = b.run(&configs[..n], &coeffs[..n], &scan.settings, StopRule::AllEvents, &|_| {}).unwrap();
        let c = b.run_cycle(&configs[..n], &cc[..n], &iv, false, &|_| {}).unwrap();
        (a, c)
    };
    let first = run(configs.len());
    let made = g.buffers_made();
    assert!(made > 0);
    let again = run(configs.len());
    assert_eq!(g.buffers_made(), made, "a repeated run made new buffers");
    assert_eq!(first.0, again.0, "acceleration results differ between calls");
    assert_eq!(first.1, again.1, "cycle results differ between calls");
    // 496: a multiple of the kernel's 8 configurations per invocation, so that every lane
    // shares its invocation (and its early stop) with the same neighbours as before.
    let smaller = run(496);
    assert_eq!(g.buffers_made(), made, "a smaller run made new buffers");
    assert_eq!(&first.0[..496], &smaller.0[..], "a smaller run's results differ");
    assert_eq!(&first.1[..496], &smaller.1[..], "a smaller cycle run's results differ");
});

// A coefficient f32 cannot hold is refused before the kernel runs, naming the first such
// cell and the coefficient (the check runs over the cells in parallel).
gpu_test!(coefficients_outside_f32_are_named, |g| {
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let configs = grid(&scan, (4.0, 16.0, 8), (150.0, 700.0, 8));
    let mut coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    coeffs[37].drag_kg_m = 1e39;
    coeffs[50].drag_kg_m = 1e39;
    let s = drivespace::sim::SimSettings::paper(1.0);
    let e = Backend::Gpu(g).run(&configs, &coeffs, &s, StopRule::RunToEnd, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("grid cell 37: coefficient drag_kg_m = 1e39"), "{e}");
    assert!(e.contains("--backend cpu"), "{e}");
});

// `bench` reports a GPU backend's own rate beside the wall's: the time in dispatch
// segments, which is part of the run's wall time, and none on the CPU.
gpu_test!(bench_reports_the_kernels_dispatch_time, |g| {
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let gpu = Backend::Gpu(g);
    for f in [
        drivespace::bench::bench_backend(&gpu, &scan, 32, 200, 1).unwrap(),
        drivespace::bench::bench_cycle(&gpu, &scan, 16, 1).unwrap(),
    ] {
        let (k, r) = (f.kernel_s.expect("dispatch time"), f.kernel_config_steps_per_s.expect("kernel rate"));
        assert!(k > 0.0 && k <= f.wall_s, "{}: {k} s of dispatches in {} s", f.backend, f.wall_s);
        assert!(r >= f.config_steps_per_s, "{}: kernel {r:e} below the wall's {:e}", f.backend, f.config_steps_per_s);
        assert!((r * k / (f.configs as f64 * f.steps as f64) - 1.0).abs() < 1e-9, "{}", f.backend);
    }
    let cpu = drivespace::bench::bench_backend(&Backend::Cpu, &scan, 8, 20, 1).unwrap();
    assert_eq!((cpu.kernel_s, cpu.kernel_config_steps_per_s), (None, None));
});

// A device whose storage bindings are small (1 MiB) cuts both kernels' runs into chunks that
// fit each per-configuration buffer — the drive-cycle parameters are larger than the
// acceleration state the chunk size was once taken from — and gives the same results as a
// device with the adapter's own limits.
gpu_test!(chunks_fit_every_binding_of_a_small_device, |g| {
    let adapter = drivespace::sim::gpu::find_adapter(None).expect("the adapter gpu() found");
    let info = adapter.get_info();
    let mut desc = drivespace::sim::gpu::device_descriptor(&adapter);
    desc.required_limits.max_storage_buffer_binding_size = 1 << 20;
    let (device, queue) = pollster::block_on(adapter.request_device(&desc)).expect("a device with lower limits");
    let small = Backend::Gpu(Arc::new(GpuContext::on_device(&info, device, queue).unwrap()));
    let full = Backend::Gpu(g);
    let scan = load("scans/mini-cooper-se.toml", &[]);
    let configs = grid(&scan, (4.0, 16.0, 120), (150.0, 700.0, 100));
    let n = configs.len();
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    let iv = drivespace::model::trace::Trace::built_in("wltc3b").unwrap().intervals();
    let cycle_params = n * std::mem::size_of::<GpuCycleParams>();
    assert!(cycle_params > 2 << 20, "{n} configurations' cycle parameters ({cycle_params} B) span several bindings");
    let a = full.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap();
    let b = small.run_cycle(&configs, &cc, &iv, false, &|_| {}).expect("the cycle kernel in chunks of 1 MiB bindings");
    assert_eq!(a, b, "cycle sums in chunks");
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let s = &scan.settings;
    let a = full.run(&configs, &coeffs, s, StopRule::AllEvents, &|_| {}).unwrap();
    let b = small.run(&configs, &coeffs, s, StopRule::AllEvents, &|_| {}).expect("the scan kernel in chunks");
    for (c, (x, y)) in a.iter().zip(&b).enumerate() {
        let same = |p: f64, q: f64| p.to_bits() == q.to_bits();
        assert!(
            x.speed_events_s() == y.speed_events_s()
                && x.distance_events() == y.distance_events()
                && same(x.v_end_m_s, y.v_end_m_s)
                && same(x.s_end_m, y.s_end_m)
                && x.steps_run == y.steps_run,
            "cell {c} differs in chunks"
        );
    }
});
