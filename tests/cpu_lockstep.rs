//! The CPU lockstep against the scalar reference: the same scheme in f64, so the same
//! numbers, bit for bit, for every integrator, event mode and option.

use drivespace::model::{Coeffs, Config};
use drivespace::scan::Scan;
use drivespace::sim::{EventMode, Integrator, StopRule, cpu, simulate};

use crate::common;
use crate::common::{FRONT_TRACTION, load};

fn grid(scan: &Scan, n: usize) -> Vec<Config> {
    common::grid(scan, (2.0, 30.0, n), (150.0, 900.0, n))
}

fn compare(scan: &Scan, stop: StopRule) {
    // 37 x 37 = 1369 cells: not a multiple of the block size, so the padded tail is tested.
    let configs = grid(scan, 37);
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let lock = cpu::run_lockstep(&coeffs, &scan.settings, stop, &|_| {});
    let mut reached = 0;
    for (c, (cfg, got)) in configs.iter().zip(&lock).enumerate() {
        let want = simulate(cfg, &scan.settings, stop);
        assert_eq!(got.speed_events_s(), want.speed_events_s(), "cell {c}");
        assert_eq!(got.distance_events(), want.distance_events(), "cell {c}");
        if stop == StopRule::RunToEnd {
            assert_eq!(
                (got.v_end_m_s, got.s_end_m, got.v_peak_m_s),
                (want.v_end_m_s, want.s_end_m, want.v_peak_m_s),
                "cell {c}"
            );
        }
        reached += want.speed_event_s(0).is_some() as usize;
    }
    assert!(reached > 0 && reached < configs.len(), "the grid must hold reached and unreached cells ({reached})");
}

#[test]
fn lockstep_equals_reference_euler_interpolated() {
    compare(&load("scans/tesla-s-p85.toml", &["simulation.t_end_s=20"]), StopRule::RunToEnd);
    compare(&load("scans/mini-cooper-se.toml", &[]), StopRule::AllEvents);
}

#[test]
fn lockstep_equals_reference_rk4_sampled_with_options() {
    let mut sets = vec![
        "simulation.integrator=rk4",
        "simulation.events=sample",
        "vehicle.wind_speed_m_s=-3",
        "vehicle.grade_percent=2",
        "simulation.speed_targets=[{name=\"t_60mph_s\", speed_m_s=26.8224}, {name=\"t_50kmh_s\", speed_m_s=13.89}]",
        "simulation.distance_targets=[{name=\"t_100m_s\", distance_m=100.0, speed_name=\"v_100m_m_s\"}]",
        // And the elasticity's 80 and 120 km/h: five speed targets.
        "simulation.elasticity=true",
    ];
    sets.extend(FRONT_TRACTION);
    let s = load("scans/mini-cooper-se.toml", &sets);
    assert_eq!(s.settings.integrator, Integrator::Rk4);
    assert_eq!(s.settings.events, EventMode::Sample);
    assert!(s.nominal.resolve().unwrap().traction.is_some());
    compare(&s, StopRule::RunToEnd);
    compare(&s, StopRule::AllEvents);
}

/// Every SIMD level this CPU supports (`DRIVESPACE_SIMD`) gives the same grid, byte for
/// byte, for the acceleration lockstep, the drive-cycle lockstep and the gearbox blocks;
/// the tests above show the detected level equals the reference. `bench` names the level
/// it ran, so the override is seen to take effect.
#[test]
fn every_simd_level_gives_the_same_grid() {
    use drivespace::sim::simd::{SimdLevel, detected};
    let levels: Vec<SimdLevel> =
        [SimdLevel::Baseline, SimdLevel::Avx2, SimdLevel::Avx512].into_iter().filter(|l| *l <= detected()).collect();
    let d = common::tmp("simd-levels");
    for file in ["scans/mini-cooper-se-range.toml", "scans/two-speed.toml"] {
        let mut first: Option<(SimdLevel, Vec<u8>)> = None;
        for &l in &levels {
            let out = d.join(format!("{}-{}", l.name(), file.replace('/', "_")));
            let o = common::bin()
                .env("DRIVESPACE_SIMD", l.name())
                .args(["scan", file, "--backend", "cpu", "--out"])
                .arg(&out)
                .output()
                .unwrap();
            assert!(o.status.success(), "{file} at {}: {}", l.name(), String::from_utf8_lossy(&o.stderr));
            let csv = std::fs::read(out.join("grid.csv")).unwrap();
            match &first {
                None => first = Some((l, csv)),
                Some((l0, c0)) => assert!(*c0 == csv, "{file}: grid.csv at {} differs from {}", l.name(), l0.name()),
            }
        }
    }
    for &l in &levels {
        let o = common::bin()
            .env("DRIVESPACE_SIMD", l.name())
            .args(["bench", "--backend", "cpu", "--points", "64", "--steps", "100", "--reps", "1", "--json"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success() && text.contains(&format!(", {}, ", l.name())), "bench at {}: {text}", l.name());
    }
    std::fs::remove_dir_all(&d).ok();
}

/// The parity tests against the reference (acceleration and cycles, bit for bit) run again at
/// every SIMD level this CPU supports: this test binary started once per level with
/// `DRIVESPACE_SIMD` set, each run filtered to exactly those tests.
#[test]
fn reference_parity_holds_at_every_simd_level() {
    use drivespace::sim::simd::{SimdLevel, detected};
    const PARITY: [&str; 6] = [
        "cpu_lockstep::lockstep_equals_reference_euler_interpolated",
        "cpu_lockstep::lockstep_equals_reference_rk4_sampled_with_options",
        "cycles::lockstep_matches_the_reference_bit_for_bit",
        // The f32 kernels: the GPU's parity with the f64 lockstep, at every level too.
        "cpu_f32::acceleration_parity_with_the_f64_lockstep",
        "cpu_f32::cycle_parity_with_the_f64_lockstep",
        "cpu_f32::runs_outside_the_f32_kernels_are_the_f64_lockstep",
    ];
    let me = std::env::current_exe().unwrap();
    for l in [SimdLevel::Baseline, SimdLevel::Avx2, SimdLevel::Avx512].into_iter().filter(|l| *l <= detected()) {
        let o = std::process::Command::new(&me)
            .env("DRIVESPACE_SIMD", l.name())
            .args(PARITY)
            .args(["--exact", "--test-threads", "2"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "parity at {}: {text}{}", l.name(), String::from_utf8_lossy(&o.stderr));
        assert!(
            text.contains(&format!("{} passed", PARITY.len())),
            "parity at {}: not every test ran: {text}",
            l.name()
        );
    }
}
