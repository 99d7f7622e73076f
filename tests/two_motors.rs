//! Two motors, one per axle (`[[motors]]`): two half motors are the one motor of the file,
//! closed forms (one axle's motor at zero torque, a launch limited by one and by both
//! axles), the lockstep against the reference bit for bit (acceleration, cycles, range),
//! GPU parity of both kernels, the economy split never worse than either motor alone, the
//! shipped scans, and bad input.

use drivespace::model::energy::{CycleCoeffs, interval_two_with, interval_with};
use drivespace::model::params::{MotorKey, ParamPath};
use drivespace::model::trace::Trace;
use drivespace::model::{Coeffs, Config, Curve, ZoneCurve};
use drivespace::scan::Scan;
use drivespace::sim::cycle::{range_to_reserve, run_cycle_lockstep, run_range, simulate_cycle};
use drivespace::sim::select::Backend;
use drivespace::sim::{SimSettings, StopRule, simulate, simulate_trace};

use crate::common::{bin, repo, tmp};

const BODY: &str = r#"
[vehicle]
body_mass_kg = 1800.0
rotating_mass_kg = 70.0
drag_coefficient = 0.25
frontal_area_m2 = 2.3
wheel_diameter_m = 0.68
rolling_coefficient = 0.01
"#;

/// The one-motor car: a 400 Nm PMSM with its rotor inertia and the body mass from the
/// couplings, `extra` appended (sections or keys of the last section).
fn one_motor(extra: &str) -> String {
    format!(
        r#"name = "one"
{BODY}gear_ratio = 9.0
[motor]
kind = "pmsm"
max_torque_nm = 400.0
base_speed_rad_s = 500.0
max_speed_rad_s = 1600.0
[couplings]
reference_power_w = 200000.0
body_mass_kg_per_kw = 0.5
rotor_inertia_kg_m2_per_kw = 0.0005
{extra}"#
    )
}

/// The same car with the motor split into two halves (half the torque at the same corner
/// speed: half the power), one per axle, on the same ratio.
fn two_halves(extra: &str) -> String {
    let motor = |axle: &str| {
        format!(
            "[[motors]]\naxle = \"{axle}\"\nkind = \"pmsm\"\ngear_ratio = 9.0\nmax_torque_nm = 200.0\nbase_speed_rad_s = 500.0\nmax_speed_rad_s = 1600.0\n"
        )
    };
    format!(
        r#"name = "two"
{BODY}{}{}[couplings]
reference_power_w = 200000.0
body_mass_kg_per_kw = 0.5
rotor_inertia_kg_m2_per_kw = 0.0005
{extra}"#,
        motor("front"),
        motor("rear")
    )
}

fn scan(text: &str, sets: &[&str]) -> Scan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scan::from_text(&repo("two-motors.toml"), text, &sets).unwrap_or_else(|e| panic!("{e}"))
}

fn settings() -> SimSettings {
    let mut s = SimSettings::paper(100.0);
    s.speed_targets_m_s = vec![100.0 / 3.6];
    s
}

#[test]
fn two_half_motors_are_the_one_motor() {
    // The losses scale with the rated power (spin_scaling) so that the battery limit's two
    // halves add up to the one motor's exactly; the default sqrt scaling gives two half
    // motors more spin loss than one (sqrt(1/2) each), as it should.
    let limit = "[battery]\nmax_discharge_power_kw = 150.0\n";
    let variants: [(&str, &str, &[&str]); 4] = [
        ("plain", "", &[]),
        ("ramp and wind", "", &["vehicle.launch_ramp_s=0.4", "vehicle.wind_speed_m_s=-3.0"]),
        ("battery limit", limit, &[]),
        ("rk4 with limit", limit, &["simulation.integrator=\"rk4\""]),
    ];
    for (tag, extra, sets) in variants {
        let one = scan(&one_motor(extra), sets);
        let two = scan(&two_halves(extra), sets);
        let spin = |s: &Scan, keys: &[&str]| {
            let mut d = s.nominal.clone();
            for k in keys {
                d.inputs.set_value(
                    ParamPath::find(k).unwrap(),
                    drivespace::model::registry::Value::Text("rated_power".into()),
                );
            }
            d.resolve().unwrap()
        };
        let a = spin(&one, &["motor.losses.spin_scaling"]);
        let b = spin(&two, &["motors[0].losses.spin_scaling", "motors[1].losses.spin_scaling"]);
        assert!(b.second().is_some() && a.second().is_none());
        assert!((a.m_total_kg - b.m_total_kg).abs() < 1e-9, "{tag}: masses {} vs {}", a.m_total_kg, b.m_total_kg);
        assert!((a.total_power_w() - b.total_power_w()).abs() < 1e-6);
        let mut s = settings();
        s.integrator = one.settings.integrator;
        let (x, y) = (simulate(&a, &s, StopRule::RunToEnd), simulate(&b, &s, StopRule::RunToEnd));
        let t100 = (x.speed_event_s(0).unwrap(), y.speed_event_s(0).unwrap());
        let tq = (x.distance_event(0).unwrap().0, y.distance_event(0).unwrap().0);
        assert!((t100.0 - t100.1).abs() < 1e-6, "{tag}: t100 {t100:?}");
        assert!((tq.0 - tq.1).abs() < 1e-6, "{tag}: quarter mile {tq:?}");
        assert!((x.v_end_m_s - y.v_end_m_s).abs() < 1e-6, "{tag}: v(100 s) {} vs {}", x.v_end_m_s, y.v_end_m_s);
        // The battery limit binds somewhere in the limited variants (the test would not
        // test it otherwise), and the steady top speed agrees.
        if !extra.is_empty() {
            assert!(drivespace::model::battery_limited_from(&b).is_some(), "{tag}: the limit binds");
        }
        let (va, vb) = (drivespace::model::steady_top_speed(&a), drivespace::model::steady_top_speed(&b));
        assert!((va.0 - vb.0).abs() < 1e-6 && va.1 == vb.1, "{tag}: vmax {va:?} vs {vb:?}");
    }
}

/// The two-motor car with motor 1's torque, inertia and friction set to zero in the resolved
/// configuration, and the one-motor car of motor 0 alone with the same masses.
fn zero_second() -> (Config, Config) {
    let two = scan(&two_halves(""), &[]);
    let mut cfg = two.nominal.resolve().unwrap();
    let mut motors = (*cfg.motors.clone().unwrap()).clone();
    let b = motors.second.as_mut().unwrap();
    b.curve = Curve::Zones(ZoneCurve {
        max_torque_nm: 0.0,
        base_speed_rad_s: 500.0,
        constant_power_end_rad_s: 1600.0,
        max_speed_rad_s: 1600.0,
    });
    b.friction_torque_nm = 0.0;
    cfg.m1_kg -= b.m1_kg;
    cfg.m_total_kg -= b.m1_kg;
    b.m1_kg = 0.0;
    b.rotor_inertia_kg_m2 = 0.0;
    cfg.motors = Some(std::sync::Arc::new(motors));
    let alone = cfg.motor_alone(0);
    (cfg, alone)
}

#[test]
fn one_axle_at_zero_torque_is_the_other_motor_alone() {
    let (two, alone) = zero_second();
    assert!(Coeffs::new(&two).two_motors() && !Coeffs::new(&alone).two_motors());
    let s = settings();
    let (x, y) = (simulate(&two, &s, StopRule::RunToEnd), simulate(&alone, &s, StopRule::RunToEnd));
    for (a, b) in [
        (x.speed_event_s(0).unwrap(), y.speed_event_s(0).unwrap()),
        (x.distance_event(0).unwrap().0, y.distance_event(0).unwrap().0),
        (x.v_end_m_s, y.v_end_m_s),
    ] {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    // On a cycle the idle motor turns without torque and costs nothing (no losses given).
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    // The loss model and the drive efficiency have no meaning for a motor of no torque (both
    // are per unit of peak torque): no losses, efficiency 1.
    let mut c2 = CycleCoeffs::new(&two);
    (c2.b_loss_cu, c2.b_loss_inv, c2.b_loss_fe, c2.b_loss_ed, c2.b_loss_0) = (0.0, 0.0, 0.0, 0.0, 0.0);
    (c2.b_drive_eff, c2.b_inv_drive_eff) = (1.0, 1.0);
    let c1 = CycleCoeffs::new(&alone);
    let (a, b) = (simulate_cycle(&two, &c2, &iv, false), simulate_cycle(&alone, &c1, &iv, false));
    assert_eq!(a.missed, b.missed);
    assert!((a.energy_j - b.energy_j).abs() < 1e-6 * b.energy_j.abs(), "{} vs {}", a.energy_j, b.energy_j);
    assert!((a.front_traction_j - a.traction_j).abs() < 1e-9 * a.traction_j, "the front motor does all of it");
}

#[test]
fn a_traction_limited_launch_matches_the_closed_form() {
    // Tyre limit on both axles, friction 0.8, 45 % of the weight in front, h/L = 0.55/2.8.
    let traction = "[traction]\nenabled = true\nfriction_coefficient = 0.8\nfront_axle_load_fraction = 0.45\ncg_height_m = 0.55\nwheelbase_m = 2.8\n";
    // Both motors far stronger than their axles' grip: both slip, a = (mu m2 g - R)/m.
    let strong = scan(&two_halves(traction), &["motors[0].max_torque_nm=2000", "motors[1].max_torque_nm=2000"]);
    let cfg = strong.nominal.resolve().unwrap();
    let g = 9.81;
    let (mu, m2, m) = (0.8, cfg.m2_kg, cfg.m_total_kg);
    let r0 = cfg.road_a_n;
    let (_, pts) = simulate_trace(&cfg, &strong.settings);
    let want = 0.01 * (mu * m2 * g - r0) / m;
    assert!((pts[1].v_m_s - want).abs() < 1e-12, "both axles slip: {} vs {want}", pts[1].v_m_s);
    // A weak front motor and a strong rear one: only the rear axle slips, with the load it
    // gains from the acceleration: m a = mu (m2 g x_r + m2 h a / L) + D_f - R.
    let weak = scan(&two_halves(traction), &["motors[0].max_torque_nm=50", "motors[1].max_torque_nm=2000"]);
    let cfg = weak.nominal.resolve().unwrap();
    let c = Coeffs::new(&cfg);
    let (m2, m, r0) = (cfg.m2_kg, cfg.m_total_kg, cfg.road_a_n);
    let beta = mu * m2 * 0.55 / 2.8;
    let d_f = 50.0 * c.speed_factor; // at standstill no friction acts
    let a = (mu * m2 * g * 0.55 + d_f - r0) / (m - beta);
    assert!(d_f < mu * m2 * g * 0.45 - beta * a, "the front axle does not slip");
    let (_, pts) = simulate_trace(&cfg, &weak.settings);
    assert!((pts[1].v_m_s - 0.01 * a).abs() < 1e-12, "rear slips: {} vs {}", pts[1].v_m_s, 0.01 * a);
    // Both axles' grip exceeds either axle's alone: the launch of the same car driven by its
    // rear motor only (the front one too weak to add) is slower by the front axle's share.
    assert!(pts[1].v_m_s < 0.01 * (mu * m2 * g - r0) / m);
}

/// A grid of two-motor configurations over both ratios (and variants of the file).
fn configs(s: &Scan, n: usize) -> Vec<Config> {
    // Motor 1's ratio fastest.
    crate::common::grid_of(
        s,
        (ParamPath::motor(1, MotorKey::GearRatio), 5.0, 15.0, n),
        (ParamPath::motor(0, MotorKey::GearRatio), 4.0, 16.0, n),
    )
}

const VARIANTS: [(&str, &str, &[&str]); 4] = [
    ("plain", "", &[]),
    (
        "traction and ramp",
        "[traction]\nenabled = true\nfriction_coefficient = 0.9\nfront_axle_load_fraction = 0.5\ncg_height_m = 0.5\nwheelbase_m = 2.8\n",
        &["vehicle.launch_ramp_s=0.3"],
    ),
    (
        "battery limit and wind",
        "[battery]\nmax_discharge_power_kw = 120.0\nusable_kwh = 60.0\nregen_max_power_w = 50000.0\n",
        &["vehicle.wind_speed_m_s=2.0", "motors[1].disconnect=true"],
    ),
    ("rk4", "[battery]\nusable_kwh = 60.0\n", &["simulation.integrator=\"rk4\"", "motors[0].disconnect=true"]),
];

#[test]
fn the_lockstep_reproduces_the_reference_with_two_motors() {
    use drivespace::sim::cpu::run_lockstep;
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    for (tag, extra, sets) in VARIANTS {
        let s = scan(&two_halves(extra), sets);
        // 81 configurations: a block and a part.
        let cfgs = configs(&s, 9);
        let coeffs: Vec<Coeffs> = cfgs.iter().map(Coeffs::new).collect();
        for stop in [StopRule::RunToEnd, StopRule::AllEvents] {
            let lock = run_lockstep(&coeffs, &s.settings, stop, &|_| {});
            for (k, (c, o)) in cfgs.iter().zip(&lock).enumerate() {
                let want = simulate(c, &s.settings, stop);
                assert_eq!(o.speed_events_s(), want.speed_events_s(), "{tag} cell {k}");
                assert_eq!(o.distance_events(), want.distance_events(), "{tag} cell {k}");
                if stop == StopRule::RunToEnd {
                    assert_eq!(*o, want, "{tag} cell {k}");
                }
            }
        }
        let cc: Vec<CycleCoeffs> = cfgs.iter().map(CycleCoeffs::new).collect();
        let lock = run_cycle_lockstep(&cc, &iv, false, &|_| {});
        let ranges = run_range(&cfgs, &cc, &iv, false);
        for (k, c) in cfgs.iter().enumerate() {
            assert_eq!(lock[k], simulate_cycle(c, &cc[k], &iv, false), "{tag} cell {k}");
            assert_eq!(ranges[k], range_to_reserve(c, &cc[k], &iv, false), "{tag} cell {k}: range");
        }
        assert!(lock.iter().all(|x| x.traction_j > 0.0 && x.front_traction_j >= 0.0));
    }
}

gpu_test!(gpu_parity_of_both_kernels_with_two_motors, |g| {
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    for (tag, extra, sets) in VARIANTS {
        let s = scan(&two_halves(extra), sets);
        let cfgs = configs(&s, 16);
        let coeffs: Vec<Coeffs> = cfgs.iter().map(Coeffs::new).collect();
        let cpu = Backend::Cpu.run(&cfgs, &coeffs, &s.settings, StopRule::RunToEnd, &|_| {}).unwrap();
        let gpu = Backend::Gpu(g.clone()).run(&cfgs, &coeffs, &s.settings, StopRule::RunToEnd, &|_| {}).unwrap();
        let mut worst: f64 = 0.0;
        for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
            // The acceleration kernel's stated parity: event times within 2 ms.
            let (x, y) = (a.speed_event_s(0).unwrap(), b.speed_event_s(0).unwrap());
            worst = worst.max((x - y).abs());
            assert!((x - y).abs() <= 0.002, "{tag} cell {k}: t100 cpu {x} gpu {y}");
            let (x, y) = (a.distance_event(0).unwrap().0, b.distance_event(0).unwrap().0);
            assert!((x - y).abs() <= 0.002, "{tag} cell {k}: quarter mile cpu {x} gpu {y}");
            assert!((a.v_end_m_s - b.v_end_m_s).abs() <= 1e-3 * a.v_end_m_s, "{tag} cell {k}: v_end");
        }
        let cc: Vec<CycleCoeffs> = cfgs.iter().map(CycleCoeffs::new).collect();
        let cpu = Backend::Cpu.run_cycle(&cfgs, &cc, &iv, false, &|_| {}).unwrap();
        let gpu = Backend::Gpu(g.clone()).run_cycle(&cfgs, &cc, &iv, false, &|_| {}).unwrap();
        let mut worst_e: f64 = 0.0;
        for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
            assert_eq!(a.missed, b.missed, "{tag} cell {k}: missed intervals");
            let rel = (a.energy_j - b.energy_j).abs() / a.energy_j.abs();
            worst_e = worst_e.max(rel);
            assert!(rel < 1e-4, "{tag} cell {k}: energy cpu {} gpu {}", a.energy_j, b.energy_j);
            // The front share: plain f32 sums of the traction energy.
            let share = |x: &drivespace::model::energy::CycleSums| x.front_traction_j / x.traction_j;
            assert!((share(a) - share(b)).abs() < 1e-3, "{tag} cell {k}: front share {} vs {}", share(a), share(b));
        }
        eprintln!(
            "two motors {tag} on {}: worst t100 {worst:.1e} s, worst cycle energy rel {worst_e:.1e}",
            g.info.name
        );
    }
});

#[test]
fn the_economy_split_is_never_worse_than_either_motor_alone() {
    // The shipped car's two different motors, both with a clutch; different ratios.
    let s = Scan::load(
        &repo("scans/cars/tesla-model3-lr-awd.toml"),
        &["motors[0].disconnect=true".into(), "motors[1].disconnect=true".into(), "motors[0].gear_ratio=7.0".into()],
    )
    .unwrap();
    let cfg = s.nominal.resolve().unwrap();
    let c2 = CycleCoeffs::new(&cfg);
    let (a, b) = (cfg.motor_alone(0), cfg.motor_alone(1));
    let (ca, cb) = (CycleCoeffs::new(&a), CycleCoeffs::new(&b));
    use drivespace::model::energy::envelope_of;
    let (ea, eb) = (envelope_of(&a), envelope_of(&b));
    let mut split = 0;
    for name in ["wltc3b", "udds", "hwfet", "us06"] {
        let ivs = Trace::built_in(name).unwrap().intervals();
        for (n, iv) in ivs.iter().enumerate() {
            let o = interval_two_with::<true, true>(&c2, iv, None, &ea, &eb);
            for (x, who) in [
                (interval_with::<true, true>(&ca, iv, None, &ea, None), 0),
                (interval_with::<true, true>(&cb, iv, None, &eb, None), 1),
            ] {
                if !x.missed {
                    assert!(!o.missed, "{name} interval {n}: motor {who} alone follows, so the split does");
                    assert!(
                        o.battery_w <= x.battery_w + 1e-9 * x.battery_w.abs().max(1.0),
                        "{name} interval {n}: split {} W against motor {who} alone {} W",
                        o.battery_w,
                        x.battery_w
                    );
                }
            }
            split += (o.torque_nm != 0.0 && o.torque_b_nm != 0.0) as usize;
        }
        // Over the cycle too.
        let two = simulate_cycle(&cfg, &c2, &ivs, false);
        for (x, k) in [(&a, 0), (&b, 1)] {
            let one = simulate_cycle(x, &CycleCoeffs::new(x), &ivs, false);
            if one.missed == 0 {
                assert!(
                    two.energy_j <= one.energy_j,
                    "{name}: {} J against motor {k} alone {} J",
                    two.energy_j,
                    one.energy_j
                );
            }
        }
    }
    assert!(split > 100, "both motors share the load in some intervals ({split})");
}

#[test]
fn the_shipped_awd_scan_runs_and_the_split_pays() {
    let text = std::fs::read_to_string(repo("scans/awd-split.toml")).unwrap();
    let text = text.replace("points = 32 }", "points = 8 }").replace("points = 8 }", "points = 3 }");
    let dir = tmp("awd-split");
    let f = dir.join("awd-split.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    let o = bin().arg("scan").arg(&f).args(["--backend", "cpu", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("grid.csv")).unwrap();
    let head = csv.lines().next().unwrap();
    for col in ["motors[0].gear_ratio", "motors[1].max_torque_nm", "wltc3b_front_share", "us06_front_share"] {
        assert!(head.split(',').any(|c| c == col), "{col} in {head}");
    }
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let best = &s["objectives"]["frugal_4s"]["best"];
    let share = best["metrics"]["wltc3b_front_share"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&share), "{best}");
    // `simulate` names both motors; a --set on motor 1's ratio reaches it.
    let o = bin()
        .args(["simulate", "scans/cars/tesla-model3-lr-awd.toml", "--set", "motors[1].gear_ratio=12"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("motor 1") && text.contains("12.0000"), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_two_motor_input_is_one_line_exit_2() {
    let car = "scans/cars/tesla-model3-lr-awd.toml";
    let cases: [(&[&str], &str); 8] = [
        (&["motors[1].axle=\"front\""], "two motors on one axle are not modelled"),
        (&["vehicle.gear_ratio=9.0"], "vehicle.gear_ratio = 9: in a [[motors]] file this is given per motor"),
        (
            &["motors[0].gear_ratios=[12.0, 8.0]"],
            "motors[0].gear_ratio = 9.03 and motors[0].gear_ratios = [12.0, 8.0]: both given; give one",
        ),
        (&["motors[1].max_torque_nm=-5"], "motors[1].max_torque_nm = -5: must be > 0"),
        (&["traction.drive=\"rear\""], "traction.drive = \"rear\": not in a [[motors]] file"),
        (&["traction.front_axle_load_fraction=1.5"], "traction.front_axle_load_fraction = 1.5: must be in (0, 1)"),
        (&["motor.kind=\"pmsm\""], "a [[motors]] file gives each motor in its own entry"),
        (&["motors[1].gear_ratio=nan"], "motors[1].gear_ratio = NaN: must be a finite number"),
    ];
    for (sets, want) in cases {
        let mut c = bin();
        c.args(["validate", car]);
        for s in sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains(want) && err.trim().lines().count() == 1, "{sets:?}: {err}");
        assert!(err.contains(car), "names the file: {err}");
    }
    // Three motors, a missing axle, and the two-axle key in a one-motor file.
    let text = std::fs::read_to_string(repo(car)).unwrap();
    let dir = tmp("two-motors-bad");
    let third = text.clone() + "\n[[motors]]\naxle = \"rear\"\nkind = \"pmsm\"\ngear_ratio = 9.0\n";
    let no_axle = text.replacen("axle = \"front\"\n", "", 1);
    let one = std::fs::read_to_string(repo("scans/cars/tesla-model3-rwd.toml"))
        .unwrap()
        .replace("drive = \"rear\"", "drive = \"rear\"\nfront_axle_load_fraction = 0.5");
    for (name, t, want) in [
        ("third.toml", third, "3 entries: give one or two [[motors]]"),
        ("no-axle.toml", no_axle, "motors[0].axle"),
        ("one.toml", one, "traction.front_axle_load_fraction = 0.5: is for [[motors]] files"),
    ] {
        crate::common::refused_by_validate(&dir, name, &t, want);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_compare_and_motor_map_show_both_motors() {
    let car = "scans/cars/tesla-model3-lr-awd.toml";
    let dir = tmp("two-motor-views");
    // motor-map: one map per motor, each with its own operating points.
    let map = dir.join("map.png");
    let o = bin().args(["motor-map", car, "--cycle", "wltc3b", "--out"]).arg(&map).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(map.exists() && dir.join("map-motor1.png").exists(), "{text}");
    assert!(text.contains("motor 0 map") && text.contains("motor 1 map"), "{text}");
    let s = Scan::load_with_cycles(&repo(car), &[], &["wltc3b".into()]).unwrap();
    for k in 0..2 {
        let m = drivespace::scan::motor_map::motor_map_of(&s, k).unwrap();
        assert!(!m.spec.dots.is_empty(), "motor {k} drives part of WLTC");
        assert!(m.spec.title.starts_with(&format!("Motor {k} (")), "{}", m.spec.title);
    }
    // compare: motor 1's ratio, torque and power as rows; the plot has a panel per motor.
    let plot = dir.join("compare.png");
    let o = bin().args(["compare", car, "--variant", "motors[1].gear_ratio=11", "--plot"]).arg(&plot).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let row = text.lines().find(|l| l.trim_start().starts_with("motor1_gear_ratio")).unwrap_or_default();
    assert!(row.contains("9.030") && row.contains("11.000"), "{text}");
    assert!(plot.exists());
    let run = drivespace::scan::compare::compare(&repo(car), &[], &["motors[1].gear_ratio=11".into()], &[]).unwrap();
    let p = drivespace::scan::compare::plot(&run);
    assert!(p.panels.iter().any(|q| q.y_label == "motor 1 torque [Nm]"));
    // The trace: both torques within their envelopes, and together the power.
    let cfg = s.nominal.resolve().unwrap();
    let (_, pts) = simulate_trace(&cfg, &s.settings);
    let c = Coeffs::new(&cfg);
    for q in &pts[1..] {
        assert!(q.torque_nm <= 250.0 + 1e-9 && q.torque_b_nm <= 420.0 + 1e-9, "{q:?}");
        let p = (q.torque_nm * c.speed_factor + q.torque_b_nm * c.b_speed_factor) * q.v_m_s;
        assert!((p - q.power_w).abs() <= 1e-6 * p.abs().max(1.0));
    }
    // Plausibility warnings check each motor under its own path.
    let o = bin().args(["simulate", car, "--set", "motors[1].max_torque_nm=4000"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning") && err.contains("motors[1].max_torque_nm (at the motor shaft) = 4000"), "{err}");
    assert!(!err.contains("motors[0]."), "motor 0 is in range: {err}");
    // validate: motor 1's rows, and only the defaults that apply (no [motor] file's keys in a
    // [[motors]] file, no [[motors]] keys in a [motor] file).
    let o = bin().args(["validate", car]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("motor 1 peak torque M_max") && text.contains("rear axle grip at rest"), "{text}");
    let defaults = text.lines().find(|l| l.contains("defaults applied")).unwrap();
    assert!(
        defaults.contains("motors[1].drive_efficiency") && !defaults.contains("vehicle.drive_efficiency"),
        "{defaults}"
    );
    let o = bin().args(["validate", "scans/mini-cooper-se.toml"]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(!text.contains("motors[") && !text.contains("motor 1"), "{text}");
    // simulate with cycles: the front share and the trace CSV's motor-1 columns.
    let csv = dir.join("trace.csv");
    let o = bin().args(["simulate", car, "--cycle", "wltc3b", "--trace-csv"]).arg(&csv).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("front axle") && text.contains("% of the traction energy"), "{text}");
    let head = std::fs::read_to_string(&csv).unwrap();
    assert!(head.lines().next().unwrap().ends_with("motor1_torque_nm,motor1_speed_rad_s,front_traction_j"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn one_motors_entry_is_the_motor_file_bit_for_bit() {
    // The Model 3 RWD file rewritten with its motor as the one [[motors]] entry.
    let s = std::fs::read_to_string(repo("scans/cars/tesla-model3-rwd.toml")).unwrap();
    for k in
        ["gear_ratio = 9.0                 # [R]\n", "rotor_inertia_kg_m2 = 0.104      # [E] 0.05 kg m^2 per 100 kW\n"]
    {
        assert!(s.contains(k), "the RWD file changed: {k}");
    }
    let t = s
        .replace("gear_ratio = 9.0                 # [R]\n", "")
        .replace("rotor_inertia_kg_m2 = 0.104      # [E] 0.05 kg m^2 per 100 kW\n", "")
        .replace("[motor]\nkind", "[[motors]]\naxle = \"rear\"\ngear_ratio = 9.0\nrotor_inertia_kg_m2 = 0.104\nkind")
        .replace("static_drive_axle_fraction = 0.52", "front_axle_load_fraction = 0.48")
        .replace("drive = \"rear\"\n", "");
    let one = Scan::from_text(&repo("one.toml"), &t, &[]).unwrap();
    let file = Scan::load(&repo("scans/cars/tesla-model3-rwd.toml"), &[]).unwrap();
    let (a, b) = (one.nominal.resolve().unwrap(), file.nominal.resolve().unwrap());
    assert!(a.motors.is_some() && a.second().is_none());
    assert_eq!(Coeffs::new(&a), Coeffs::new(&b));
    assert_eq!(simulate_trace(&a, &one.settings), simulate_trace(&b, &file.settings));
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    let (ca, cb) = (CycleCoeffs::new(&a), CycleCoeffs::new(&b));
    assert_eq!(simulate_cycle(&a, &ca, &iv, false), simulate_cycle(&b, &cb, &iv, false));
}

#[test]
fn motor_alone_drives_its_own_axle() {
    let s = Scan::load(&repo("scans/cars/tesla-model3-lr-awd.toml"), &[]).unwrap();
    let cfg = s.nominal.resolve().unwrap();
    let (a, b) = (cfg.motor_alone(0), cfg.motor_alone(1));
    let (ta, tb) = (a.traction.unwrap(), b.traction.unwrap());
    assert_eq!((ta.drive, tb.drive), (drivespace::model::DriveAxle::Front, drivespace::model::DriveAxle::Rear));
    assert!(
        (ta.static_drive_axle_fraction - 0.48).abs() < 1e-12 && (tb.static_drive_axle_fraction - 0.52).abs() < 1e-12
    );
    assert_eq!((a.gear_ratio, b.curve.peak_torque_nm()), (9.03, 420.0));
    assert_eq!(a.m_total_kg, cfg.m_total_kg);
    assert!(a.motors.is_none() && b.motors.is_none());
}
