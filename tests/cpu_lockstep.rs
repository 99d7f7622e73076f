//! The CPU lockstep against the scalar reference: the same scheme in f64, so the same
//! numbers, bit for bit, for every integrator, event mode and option.

use drivespace::model::{Coeffs, Config};
use drivespace::scan::Scan;
use drivespace::sim::{EventMode, Integrator, StopRule, cpu, simulate};

mod common;
use common::{FRONT_TRACTION, load};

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
        assert_eq!(got.speed_event_s, want.speed_event_s, "cell {c}");
        assert_eq!(got.distance_event, want.distance_event, "cell {c}");
        if stop == StopRule::RunToEnd {
            assert_eq!(
                (got.v_end_m_s, got.s_end_m, got.v_peak_m_s),
                (want.v_end_m_s, want.s_end_m, want.v_peak_m_s),
                "cell {c}"
            );
        }
        reached += want.speed_event_s[0].is_some() as usize;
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
    ];
    sets.extend(FRONT_TRACTION);
    let s = load("scans/mini-cooper-se.toml", &sets);
    assert_eq!(s.settings.integrator, Integrator::Rk4);
    assert_eq!(s.settings.events, EventMode::Sample);
    assert!(s.nominal.resolve().unwrap().traction.is_some());
    compare(&s, StopRule::RunToEnd);
    compare(&s, StopRule::AllEvents);
}
