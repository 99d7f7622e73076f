//! Two motors with measured parts: a table curve per motor (either motor, or both), checked
//! against the analytic curve it samples on the reference, the lockstep path and both GPU
//! kernels; an efficiency map per motor, against the loss model it tabulates (the split
//! grid against the exact split) and on the GPU; and their bad input.

use drivespace::model::energy::CycleCoeffs;
use drivespace::model::params::{MotorKey, ParamPath};
use drivespace::model::trace::Trace;
use drivespace::model::{Coeffs, Config, Curve, ZoneCurve};
use drivespace::scan::Scan;
use drivespace::sim::cycle::simulate_cycle;
use drivespace::sim::gpu::GpuContext;
use drivespace::sim::select::Backend;
use drivespace::sim::{SimSettings, StopRule, simulate};
use std::sync::Arc;

use crate::common::{bin, gpu, repo, tmp};

/// The front induction motor and the rear PMSM of the test car.
const FRONT: ZoneCurve = ZoneCurve {
    max_torque_nm: 250.0,
    base_speed_rad_s: 600.0,
    constant_power_end_rad_s: 1300.0,
    max_speed_rad_s: 1885.0,
};
const REAR: ZoneCurve = ZoneCurve {
    max_torque_nm: 420.0,
    base_speed_rad_s: 502.0,
    constant_power_end_rad_s: 1885.0,
    max_speed_rad_s: 1885.0,
};

/// A `[[motors]]` entry on `axle` with the curve `z`: analytic, or (`table`) a table of its
/// points sampled on every zone (the corners included, 120 points per zone) and no
/// `max_torque_nm` (scale 1). Rotor inertia and losses are given, so that neither depends on
/// the curve's form (a table's corner speed is its peak-power speed).
fn entry(axle: &str, z: ZoneCurve, table: bool) -> String {
    entry_with(axle, z, table, "[motors.losses]\niron = 0.0\neddy = 0.0\n")
}

/// [`entry`] with its own `[motors.losses]` and `[motors.efficiency_map]` text.
fn entry_with(axle: &str, z: ZoneCurve, table: bool, losses: &str) -> String {
    let head = format!(
        "[[motors]]\naxle = \"{axle}\"\ngear_ratio = 9.0\nrotor_inertia_kg_m2 = 0.1\nfriction_torque_nm = 5.0\n"
    );
    if !table {
        let kind = if z.constant_power_end_rad_s < z.max_speed_rad_s { "induction" } else { "pmsm" };
        let w2 = if kind == "induction" {
            format!("constant_power_end_rad_s = {:?}\n", z.constant_power_end_rad_s)
        } else {
            String::new()
        };
        return format!(
            "{head}kind = \"{kind}\"\nmax_torque_nm = {:?}\nbase_speed_rad_s = {:?}\nmax_speed_rad_s = {:?}\n{w2}{losses}",
            z.max_torque_nm, z.base_speed_rad_s, z.max_speed_rad_s
        );
    }
    let corners = [0.0, z.base_speed_rad_s, z.constant_power_end_rad_s, z.max_speed_rad_s];
    let mut pts = Vec::new();
    for w in corners.windows(2).filter(|w| w[1] > w[0]) {
        for j in 0..120 {
            pts.push(w[0] + (w[1] - w[0]) * j as f64 / 120.0);
        }
    }
    pts.push(z.max_speed_rad_s);
    let points: Vec<String> = pts.iter().map(|w| format!("[{w:?}, {:?}]", z.torque_nm(*w))).collect();
    format!("{head}kind = \"table\"\npoints = [{}]\n{losses}", points.join(", "))
}

/// The car with its front and rear motor, each analytic or a table.
fn car(front_table: bool, rear_table: bool, extra: &str) -> String {
    car_of(&entry("front", FRONT, front_table), &entry("rear", REAR, rear_table), extra)
}

/// The car of these two `[[motors]]` entries.
fn car_of(front: &str, rear: &str, extra: &str) -> String {
    format!(
        r#"name = "awd-parts"
[vehicle]
body_mass_kg = 1900.0
rotating_mass_kg = 75.0
drag_coefficient = 0.23
frontal_area_m2 = 2.22
wheel_diameter_m = 0.7
rolling_coefficient = 0.01
launch_ramp_s = 0.3
{front}{rear}[battery]
usable_kwh = 75.0
{extra}"#
    )
}

fn scan(text: &str) -> Scan {
    Scan::from_text(&repo("awd-parts.toml"), text, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// A grid over both ratios.
fn configs(s: &Scan, n: usize) -> Vec<Config> {
    // Motor 1's ratio fastest.
    crate::common::grid_of(
        s,
        (ParamPath::motor(1, MotorKey::GearRatio), 6.0, 13.0, n),
        (ParamPath::motor(0, MotorKey::GearRatio), 5.0, 13.0, n),
    )
}

const TRACTION: &str = "[traction]\nenabled = true\nfriction_coefficient = 1.0\nfront_axle_load_fraction = 0.48\ncg_height_m = 0.55\nwheelbase_m = 2.875\n";

#[test]
fn a_table_motor_is_the_curve_it_samples() {
    let cycles = ["wltc3b", "us06"].map(|c| Trace::built_in(c).unwrap().intervals());
    for extra in ["", TRACTION] {
        let zones = scan(&car(false, false, extra));
        let want = zones.nominal.resolve().unwrap();
        for (front, rear) in [(true, false), (false, true), (true, true)] {
            let s = scan(&car(front, rear, extra));
            let cfg = s.nominal.resolve().unwrap();
            assert_eq!(matches!(cfg.curve, Curve::Table { .. }), front);
            assert_eq!(matches!(cfg.second().unwrap().curve, Curve::Table { .. }), rear);
            let (a, b) =
                (simulate(&cfg, &s.settings, StopRule::RunToEnd), simulate(&want, &s.settings, StopRule::RunToEnd));
            let tag = format!("front table {front}, rear table {rear}, traction {}", !extra.is_empty());
            // 120 points per zone: the interpolation of P/w is within ~1e-5 of the curve.
            let (x, y) = (a.speed_event_s(0).unwrap(), b.speed_event_s(0).unwrap());
            assert!((x - y).abs() <= 1e-3, "{tag}: t100 {x} against the analytic {y}");
            let (x, y) = (a.distance_event(0).unwrap().0, b.distance_event(0).unwrap().0);
            assert!((x - y).abs() <= 1e-3, "{tag}: quarter mile {x} against {y}");
            assert!((a.v_end_m_s - b.v_end_m_s).abs() <= 1e-4 * b.v_end_m_s, "{tag}: v_end");
            for iv in &cycles {
                let (x, y) = (
                    simulate_cycle(&cfg, &CycleCoeffs::new(&cfg), iv, false),
                    simulate_cycle(&want, &CycleCoeffs::new(&want), iv, false),
                );
                assert_eq!(x.missed_s, y.missed_s, "{tag}: missed time");
                let rel = (x.energy_j - y.energy_j).abs() / y.energy_j;
                assert!(rel < 1e-5, "{tag}: cycle energy {} against {}", x.energy_j, y.energy_j);
                let share = |c: &drivespace::model::energy::CycleSums| c.front_traction_j / c.traction_j;
                assert!((share(&x) - share(&y)).abs() < 1e-4, "{tag}: front share");
            }
            // The CPU backend takes the reference for tables: the same numbers.
            let cfgs = configs(&s, 3);
            let coeffs: Vec<Coeffs> = cfgs.iter().map(Coeffs::new).collect();
            let cpu = Backend::Cpu.run(&cfgs, &coeffs, &s.settings, StopRule::AllEvents, &|_| {}).unwrap();
            for (c, o) in cfgs.iter().zip(&cpu) {
                let r = simulate(c, &s.settings, StopRule::AllEvents);
                assert_eq!(o.speed_events_s(), r.speed_events_s(), "{tag}");
            }
        }
    }
}

/// Both kernels against the CPU backend (the reference) on `cfgs`: full-throttle event times
/// within 2 ms (the first upshift within 0.05 m/s where there is one) and cycle energy within
/// 1e-4, the missed intervals alike. Prints the worst differences.
fn assert_gpu_parity(g: &Arc<GpuContext>, tag: &str, cfgs: &[Config], s: &SimSettings) {
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    let coeffs: Vec<Coeffs> = cfgs.iter().map(Coeffs::new).collect();
    let cpu = Backend::Cpu.run(cfgs, &coeffs, s, StopRule::RunToEnd, &|_| {}).unwrap();
    let gpu = Backend::Gpu(g.clone()).run(cfgs, &coeffs, s, StopRule::RunToEnd, &|_| {}).unwrap();
    let mut worst: f64 = 0.0;
    for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
        let (x, y) = (a.speed_event_s(0).unwrap(), b.speed_event_s(0).unwrap());
        worst = worst.max((x - y).abs());
        assert!((x - y).abs() <= 0.002, "{tag} cell {k}: t100 cpu {x} gpu {y}");
        let (x, y) = (a.distance_event(0).unwrap().0, b.distance_event(0).unwrap().0);
        assert!((x - y).abs() <= 0.002, "{tag} cell {k}: quarter mile cpu {x} gpu {y}");
        assert!((a.v_end_m_s - b.v_end_m_s).abs() <= 1e-3 * a.v_end_m_s, "{tag} cell {k}: v_end");
        assert_eq!(
            a.shift_speed_m_s().is_some(),
            b.shift_speed_m_s().is_some(),
            "{tag} cell {k}: an upshift on one only"
        );
        if let (Some(x), Some(y)) = (a.shift_speed_m_s(), b.shift_speed_m_s()) {
            assert!((x - y).abs() <= 0.05, "{tag} cell {k}: shift speed cpu {x} gpu {y}");
        }
    }
    let cc: Vec<CycleCoeffs> = cfgs.iter().map(CycleCoeffs::new).collect();
    let cpu = Backend::Cpu.run_cycle(cfgs, &cc, &iv, false, &|_| {}).unwrap();
    let gpu = Backend::Gpu(g.clone()).run_cycle(cfgs, &cc, &iv, false, &|_| {}).unwrap();
    let mut worst_e: f64 = 0.0;
    for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
        assert_eq!(a.missed, b.missed, "{tag} cell {k}: missed intervals");
        let rel = (a.energy_j - b.energy_j).abs() / a.energy_j.abs();
        worst_e = worst_e.max(rel);
        assert!(rel < 1e-4, "{tag} cell {k}: energy cpu {} gpu {}", a.energy_j, b.energy_j);
    }
    eprintln!("{tag} on {}: worst t100 {worst:.1e} s, cycle energy rel {worst_e:.1e}", g.info.name);
}

gpu_test!(gpu_parity_with_table_motors, |g| {
    for (front, rear, extra) in [(false, true, ""), (true, true, TRACTION), (true, false, TRACTION)] {
        let tag = format!("front table {front}, rear table {rear}, traction {}", !extra.is_empty());
        let s = scan(&car(front, rear, extra));
        let mut cfgs = configs(&s, 8);
        // A torque scale per configuration on each table.
        for (k, c) in cfgs.iter_mut().enumerate() {
            let mut d = s.nominal.clone();
            d.set(ParamPath::motor(0, MotorKey::GearRatio), c.gear_ratio);
            d.set(ParamPath::motor(1, MotorKey::GearRatio), c.second().unwrap().gear_ratio);
            d.set(ParamPath::motor(0, MotorKey::MaxTorque), 200.0 + (k % 5) as f64 * 20.0);
            d.set(ParamPath::motor(1, MotorKey::MaxTorque), 380.0 + (k % 7) as f64 * 15.0);
            *c = d.resolve().unwrap();
        }
        assert_gpu_parity(&g, &format!("table motors, {tag}"), &cfgs, &s.settings);
    }
});

#[test]
fn bad_table_motor_input_is_one_line_exit_2() {
    let dir = tmp("two-motor-parts-bad");
    let good = car(false, true, "");
    let start = good.find("points = [").unwrap();
    let end = start + good[start..].find('\n').unwrap();
    let no_points = format!("{}{}", &good[..start], &good[end + 1..]);
    let points_on_pmsm =
        car(false, false, "").replace("kind = \"pmsm\"", "kind = \"pmsm\"\npoints = [[0.0, 400.0], [1000.0, 100.0]]");
    let both = good.replace("kind = \"table\"", "kind = \"table\"\nfile = \"rear.csv\"");
    let descending = car(false, false, "").replace(
        "kind = \"pmsm\"\nmax_torque_nm = 420.0",
        "kind = \"table\"\npoints = [[0.0, 400.0], [500.0, 300.0], [400.0, 100.0]]\nmax_torque_nm = 420.0",
    );
    for (name, t, want) in [
        ("no-points.toml", no_points, "missing required keys: motors[1].points (or motors[1].file)"),
        ("points-on-pmsm.toml", points_on_pmsm, "motors[1].points/motors[1].file: only for motors[1].kind = \"table\""),
        ("both.toml", both, "motors[1].file = \"rear.csv\": give motors[1].points or motors[1].file, not both"),
        ("descending.toml", descending, "motors[1].points: point 2: speeds must increase strictly"),
    ] {
        crate::common::refused_by_validate(&dir, name, &t, want);
    }
    // A table from a CSV file beside the scan file, equal to the same points inline.
    let inline = scan(&good).nominal.resolve().unwrap();
    let csv: String = match &inline.second().unwrap().curve {
        Curve::Table { table, .. } => {
            table.speeds_rad_s.iter().zip(&table.torques_nm).map(|(w, m)| format!("{w:?},{m:?}\n")).collect()
        }
        Curve::Zones(_) => unreachable!("motor 1 is a table"),
    };
    std::fs::write(dir.join("rear.csv"), format!("w_rad_s,torque_nm\n{csv}")).unwrap();
    let from_file = format!("{}file = \"rear.csv\"{}", &good[..start], &good[end..]);
    let f = dir.join("from-file.toml");
    std::fs::write(&f, from_file).unwrap();
    let loaded = Scan::load(&f, &[]).unwrap_or_else(|e| panic!("{e}")).nominal.resolve().unwrap();
    assert_eq!(loaded, inline);
    let o = bin().arg("validate").arg(&f).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).ok();
}

/// Each motor's default loss model tabulated as a map (speed × torque, 0 on the grid), as CSV.
fn model_maps(cfg: &Config) -> [String; 2] {
    let c = CycleCoeffs::new(cfg);
    let b = cfg.second().unwrap();
    let grid = |w_max: f64, m_max: f64, loss: &dyn Fn(f64, f64) -> f64| {
        let mut s = String::from("speed_rad_s,torque_nm,loss_w\n");
        for i in 0..=64 {
            let w = w_max * i as f64 / 64.0;
            for j in -24..=24 {
                let m = m_max * j as f64 / 24.0;
                s.push_str(&format!("{w:?},{m:?},{:?}\n", loss(m, w).max(0.0)));
            }
        }
        s
    };
    [
        grid(cfg.curve.max_speed_rad_s(), cfg.curve.peak_torque_nm(), &|m, w| c.loss_w(m, w.max(1e-9))),
        grid(b.curve.max_speed_rad_s(), b.curve.peak_torque_nm(), &|m, w| c.b_loss_with(None, m, w.max(1e-9))),
    ]
}

/// The car with default losses (spin losses on: idling costs), motor `k`'s map where
/// `maps[k]`, written with its map files into `dir`.
fn mapped_car(dir: &std::path::Path, maps: [bool; 2], sets: &[&str]) -> Scan {
    let extra = "";
    let plain = car_of(&entry_with("front", FRONT, false, ""), &entry_with("rear", REAR, false, ""), extra);
    let csv = model_maps(&scan(&plain).nominal.resolve().unwrap());
    let map = |k: usize| {
        if maps[k] {
            std::fs::write(dir.join(format!("m{k}.csv")), &csv[k]).unwrap();
            format!("[motors.efficiency_map]\nfile = \"m{k}.csv\"\n")
        } else {
            String::new()
        }
    };
    let text = car_of(&entry_with("front", FRONT, false, &map(0)), &entry_with("rear", REAR, false, &map(1)), extra);
    let path = dir.join("mapped.toml");
    std::fs::write(&path, text).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scan::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_map_per_motor_reproduces_the_loss_model_it_tabulates() {
    let dir = tmp("two-motor-maps");
    let model = mapped_car(&dir, [false, false], &[]).nominal.resolve().unwrap();
    let cm = CycleCoeffs::new(&model);
    for maps in [[true, false], [false, true], [true, true]] {
        let cfg = mapped_car(&dir, maps, &[]).nominal.resolve().unwrap();
        assert_eq!([cfg.loss_map.is_some(), cfg.second().unwrap().loss_map.is_some()], maps);
        let cc = CycleCoeffs::new(&cfg);
        for name in ["wltc3b", "us06", "hwfet"] {
            let iv = Trace::built_in(name).unwrap().intervals();
            let (x, y) = (simulate_cycle(&cfg, &cc, &iv, false), simulate_cycle(&model, &cm, &iv, false));
            // The map's bilinear error (a_cu M² on 1/24 of the peak torque) and the split grid
            // (1/256 of its range): within 0.2 % of the exact split on the loss model.
            let rel = (x.energy_j - y.energy_j).abs() / y.energy_j;
            eprintln!(
                "maps {maps:?} {name}: energy {:.6e} against the loss model {:.6e} ({rel:.1e})",
                x.energy_j, y.energy_j
            );
            assert!(rel < 2e-3, "maps {maps:?} {name}: {} against {}", x.energy_j, y.energy_j);
            assert_eq!(x.missed_s, y.missed_s);
            let share = |c: &drivespace::model::energy::CycleSums| c.front_traction_j / c.traction_j;
            assert!(
                (share(&x) - share(&y)).abs() < 0.02,
                "maps {maps:?} {name}: front share {} vs {}",
                share(&x),
                share(&y)
            );
        }
        // The split is never worse than either motor alone on its own map (both with a
        // clutch, as the motor alone carries the other without drag).
        let clutches = ["motors[0].disconnect=true", "motors[1].disconnect=true"];
        let cfg = mapped_car(&dir, maps, &clutches).nominal.resolve().unwrap();
        let cc = CycleCoeffs::new(&cfg);
        let b = cfg.motor_alone(1);
        let a = cfg.motor_alone(0);
        let (ca, cb) = (CycleCoeffs::new(&a), CycleCoeffs::new(&b));
        use drivespace::model::energy::{envelope_of, interval_two_mapped, interval_with};
        let (ea, eb) = (envelope_of(&a), envelope_of(&b));
        let mp = [cfg.loss_map.as_deref(), cfg.second().unwrap().loss_map.as_deref()];
        for iv in Trace::built_in("wltc3b").unwrap().intervals() {
            let o = interval_two_mapped(&cc, &iv, None, &ea, &eb, mp);
            for x in [
                interval_with::<true, true>(&ca, &iv, None, &ea, a.loss_map.as_deref()),
                interval_with::<true, true>(&cb, &iv, None, &eb, b.loss_map.as_deref()),
            ] {
                if !x.missed {
                    assert!(!o.missed && o.battery_w <= x.battery_w + 1e-9 * x.battery_w.abs().max(1.0));
                }
            }
        }
    }
    // A map with a battery discharge limit is refused, naming the map's key.
    let path = dir.join("mapped.toml");
    let o = bin()
        .args(["validate", path.to_str().unwrap(), "--set", "battery.max_discharge_power_kw=150"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("motors[0].efficiency_map.file") && err.contains("battery.max_discharge_power_kw"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

gpu_test!(gpu_parity_with_a_map_per_motor, |g| {
    let dir = tmp("two-motor-maps-gpu");
    let iv = Trace::built_in("wltc3b").unwrap().intervals();
    for maps in [[true, false], [false, true], [true, true]] {
        let s = mapped_car(&dir, maps, &[]);
        let cfgs = configs(&s, 6);
        let cc: Vec<CycleCoeffs> = cfgs.iter().map(CycleCoeffs::new).collect();
        let cpu = Backend::Cpu.run_cycle(&cfgs, &cc, &iv, false, &|_| {}).unwrap();
        let gpu = Backend::Gpu(g.clone()).run_cycle(&cfgs, &cc, &iv, false, &|_| {}).unwrap();
        let mut worst: f64 = 0.0;
        for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
            assert_eq!(a.missed, b.missed, "maps {maps:?} cell {k}: missed intervals");
            let rel = (a.energy_j - b.energy_j).abs() / a.energy_j.abs();
            worst = worst.max(rel);
            assert!(rel < 1e-4, "maps {maps:?} cell {k}: energy cpu {} gpu {}", a.energy_j, b.energy_j);
        }
        eprintln!("maps {maps:?} on {}: worst cycle energy rel {worst:.1e}", g.info.name);
    }
    std::fs::remove_dir_all(&dir).ok();
});

/// A one-motor car with a two-speed gearbox, and the same car as two motors: the geared one on
/// `geared` (0 or 1: its entry's place) and a negligible second motor (1e-6 Nm, no rotor,
/// no friction, no loss, disconnected) on the other axle.
fn gearbox_pair(geared: usize) -> (String, String) {
    let body = "[vehicle]\nbody_mass_kg = 1800.0\nrotating_mass_kg = 70.0\ndrag_coefficient = 0.25\nfrontal_area_m2 = 2.3\nwheel_diameter_m = 0.68\nrolling_coefficient = 0.01\n";
    let one = format!(
        "name = \"one\"\n{body}gear_ratios = [12.0, 7.0]\nshift_time_s = 0.3\nrotor_inertia_kg_m2 = 0.1\nfriction_torque_nm = 6.0\n\
         [motor]\nkind = \"pmsm\"\nmax_torque_nm = 400.0\nbase_speed_rad_s = 500.0\nmax_speed_rad_s = 1600.0\n\
         [battery]\nusable_kwh = 60.0\n[simulation]\nt_end_s = 40.0\n"
    );
    let real = |axle: &str| {
        format!(
            "[[motors]]\naxle = \"{axle}\"\nkind = \"pmsm\"\ngear_ratios = [12.0, 7.0]\nshift_time_s = 0.3\nrotor_inertia_kg_m2 = 0.1\nfriction_torque_nm = 6.0\nmax_torque_nm = 400.0\nbase_speed_rad_s = 500.0\nmax_speed_rad_s = 1600.0\n"
        )
    };
    let tiny = |axle: &str| {
        format!(
            "[[motors]]\naxle = \"{axle}\"\nkind = \"pmsm\"\ngear_ratio = 9.0\nrotor_inertia_kg_m2 = 0.0\nfriction_torque_nm = 0.0\nmax_torque_nm = 1e-6\nbase_speed_rad_s = 500.0\nmax_speed_rad_s = 1e6\ndisconnect = true\n\
             [motors.losses]\ncopper = 0.0\ninverter = 0.0\niron = 0.0\neddy = 0.0\n"
        )
    };
    let entries = if geared == 0 { real("rear") + &tiny("front") } else { tiny("front") + &real("rear") };
    let two = format!("name = \"two\"\n{body}{entries}[battery]\nusable_kwh = 60.0\n[simulation]\nt_end_s = 40.0\n");
    (one, two)
}

#[test]
fn a_gearbox_on_either_motor_is_the_one_motor_gearbox() {
    let cycles = ["wltc3b", "us06"].map(|c| Trace::built_in(c).unwrap().intervals());
    for geared in [0, 1] {
        let (one, two) = gearbox_pair(geared);
        let (s1, s2) = (scan(&one), scan(&two));
        let (c1, c2) = (s1.nominal.resolve().unwrap(), s2.nominal.resolve().unwrap());
        assert!(c2.has_two_motor_gearbox() && c2.motor_gears()[geared] == 2);
        let (a, b) = (simulate(&c1, &s1.settings, StopRule::RunToEnd), simulate(&c2, &s2.settings, StopRule::RunToEnd));
        let close = |x: Option<f64>, y: Option<f64>, what: &str| {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!((x - y).abs() < 1e-5, "geared motor {geared}: {what} one motor {x}, two {y}");
        };
        close(a.speed_event_s(0), b.speed_event_s(0), "t100");
        close(a.distance_event(0).map(|d| d.0), b.distance_event(0).map(|d| d.0), "quarter mile");
        close(a.shift_speed_m_s(), b.shift_speed_m_s(), "shift speed");
        close(Some(a.v_end_m_s), Some(b.v_end_m_s), "v_end");
        assert!(b.shift_speed_m_s().unwrap() > 5.0, "it shifts on the way");
        for iv in &cycles {
            let (x, y) = (
                simulate_cycle(&c1, &CycleCoeffs::new(&c1), iv, false),
                simulate_cycle(&c2, &CycleCoeffs::new(&c2), iv, false),
            );
            let rel = (x.energy_j - y.energy_j).abs() / x.energy_j;
            assert!(rel < 1e-6, "geared motor {geared}: cycle energy one motor {} two {}", x.energy_j, y.energy_j);
            assert_eq!(x.missed_s, y.missed_s);
        }
        // The CPU backend runs the reference for a two-motor gearbox: the same outcome.
        let coeffs = [c2.coeffs()];
        let cpu =
            Backend::Cpu.run(std::slice::from_ref(&c2), &coeffs, &s2.settings, StopRule::RunToEnd, &|_| {}).unwrap();
        assert_eq!(cpu[0], b);
    }
}

/// A car like the Porsche Taycan's layout: a single-speed front motor and a two-speed rear.
fn taycan_like(extra: &str) -> String {
    format!(
        r#"name = "awd-gearbox"
[vehicle]
body_mass_kg = 2300.0
rotating_mass_kg = 90.0
drag_coefficient = 0.22
frontal_area_m2 = 2.33
wheel_diameter_m = 0.71
rolling_coefficient = 0.01
launch_ramp_s = 0.2
[[motors]]
axle = "front"
kind = "pmsm"
gear_ratio = 8.05
max_torque_nm = 300.0
max_power_kw = 175.0
max_speed_rpm = 16000.0
[[motors]]
axle = "rear"
kind = "pmsm"
gear_ratios = [15.5, 8.05]
shift_time_s = 0.25
max_torque_nm = 550.0
max_power_kw = 335.0
max_speed_rpm = 16000.0
[battery]
usable_kwh = 83.7
[simulation]
t_end_s = 40.0
{extra}"#
    )
}

gpu_test!(gpu_parity_with_a_gearbox_per_motor, |g| {
    let both = taycan_like(TRACTION).replace("gear_ratio = 8.05\n", "gear_ratios = [12.0, 8.05]\nshift_time_s = 0.2\n");
    for (tag, text) in [("rear two-speed", taycan_like("")), ("both geared, traction", both)] {
        let s = Scan::from_text(&repo("awd-gearbox.toml"), &text, &[]).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.nominal.resolve().unwrap().has_two_motor_gearbox());
        let mut cfgs = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                let mut d = s.nominal.clone();
                d.set(ParamPath::motor(0, MotorKey::MaxTorque), 200.0 + 40.0 * i as f64);
                d.set(ParamPath::motor(1, MotorKey::MaxTorque), 400.0 + 60.0 * j as f64);
                cfgs.push(d.resolve().unwrap());
            }
        }
        assert_gpu_parity(&g, &format!("gearbox per motor, {tag}"), &cfgs, &s.settings);
    }
});

#[test]
fn bad_gearbox_per_motor_input_is_one_line_exit_2() {
    let dir = tmp("two-motor-gearbox-bad");
    let f = dir.join("awd-gearbox.toml");
    std::fs::write(&f, taycan_like("")).unwrap();
    for (set, want) in [
        ("motors[1].gear_ratios=[8.0, 12.0]", "motors[1].gear_ratios = 12: must be below the ratio before it (8)"),
        ("motors[1].shift_time_s=20", "motors[1].shift_time_s = 20: must be at most 10 s"),
        ("motors[1].gear_ratios=[12.0, 8.0, 6.0, 5.0, 4.0]", "must list 1 to 4 ratios, first gear first"),
        (
            "motors[0].gear_ratios=[12.0, 8.0]",
            "motors[0].gear_ratio = 8.05 and motors[0].gear_ratios = [12.0, 8.0]: both given",
        ),
        ("motors[1].gearbox_mass_kg_per_extra_gear=-3", "motors[1].gearbox_mass_kg_per_extra_gear = -3: must be >= 0"),
    ] {
        let o = bin().arg("validate").arg(&f).args(["--set", set]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(want) && err.trim().lines().count() == 1, "{set}: {err}");
    }
    // The views name each motor's gearbox, the first upshift and, in the cycle trace, each
    // motor's gear.
    let cyc = f.with_extension("cyc.toml");
    std::fs::write(&cyc, taycan_like("[[cycles]]\nname = \"wltc3b\"\n")).unwrap();
    let csv = dir.join("trace.csv");
    let o = bin().arg("simulate").arg(&cyc).arg("--trace-csv").arg(&csv).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("rear axle, pmsm: gears 15.5 / 8.05") && out.contains("first upshift at"), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().next().unwrap().contains(",gear,motor1_gear,"), "{text:.200}");
    let o = bin().arg("validate").arg(&f).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("gears 15.5 / 8.05, shift 0.25 s"));
    std::fs::remove_dir_all(&dir).ok();
}

/// A lossless car (no motor or inverter loss, no friction, a perfect battery, no auxiliaries)
/// with heavy rotors on short first gears: one motor with a two-speed gearbox, or two motors
/// with a gearbox each.
fn lossless_geared(two: bool) -> String {
    let body = "[vehicle]\nbody_mass_kg = 1800.0\nrotating_mass_kg = 70.0\ndrag_coefficient = 0.25\nfrontal_area_m2 = 2.3\nwheel_diameter_m = 0.68\nrolling_coefficient = 0.01\n";
    let motor = "kind = \"pmsm\"\nmax_torque_nm = 500.0\nbase_speed_rad_s = 500.0\nmax_speed_rad_s = 2000.0\n";
    let losses = "copper = 0.0\ninverter = 0.0\niron = 0.0\neddy = 0.0\n";
    let battery = "[battery]\nusable_kwh = 60.0\nround_trip_efficiency = 1.0\naux_power_w = 0.0\n";
    if two {
        let entry = |axle: &str, ratios: &str| {
            format!(
                "[[motors]]\naxle = \"{axle}\"\n{motor}gear_ratios = {ratios}\nrotor_inertia_kg_m2 = 0.12\nfriction_torque_nm = 0.0\n[motors.losses]\n{losses}"
            )
        };
        format!(
            "name = \"lossless-two\"\n{body}{}{}{battery}",
            entry("front", "[14.0, 7.0]"),
            entry("rear", "[18.0, 9.0]")
        )
    } else {
        format!(
            "name = \"lossless-one\"\n{body}gear_ratios = [18.0, 8.0]\nrotor_inertia_kg_m2 = 0.12\nfriction_torque_nm = 0.0\n[motor]\n{motor}[motor.losses]\n{losses}{battery}"
        )
    }
}

#[test]
fn a_change_of_gear_pays_for_the_rotors_energy() {
    // Without losses the battery gives exactly the road load's work over a cycle from rest
    // to rest, whatever the gears chosen: the kinetic energy of body and rotors returns, a
    // shift's spin-up is paid and its spin-down recovered. (Without that accounting the
    // economy choice braked in the heavy first gear and drove in the light top gear, and
    // the battery came out ahead of the road load.)
    for two in [false, true] {
        let s = scan(&lossless_geared(two));
        let cfg = s.nominal.resolve().unwrap();
        assert!(cfg.gear_states() > 1);
        let cc = CycleCoeffs::new(&cfg);
        for name in ["wltc3b", "us06", "udds"] {
            let iv = Trace::built_in(name).unwrap().intervals();
            let road: f64 = iv
                .iter()
                .map(|i| {
                    let v = i.v_mean_m_s;
                    (cc.resist0_n + cc.rolling1_n_s_m * v + cc.drag_kg_m * v * v.abs()) * v * i.dt_s
                })
                .sum();
            let sums = simulate_cycle(&cfg, &cc, &iv, false);
            assert_eq!(sums.missed, 0, "{name}: the drive follows the trace");
            let rel = (sums.energy_j - road).abs() / road;
            assert!(
                rel < 1e-9,
                "two motors {two}, {name}: battery {} J against the road load's {road} J",
                sums.energy_j
            );
            // The choice does change gear on the way (else the test would not test it).
            let t = drivespace::sim::cycle::cycle_trace(&cfg, &cc, &iv, false);
            let changes = t.windows(2).filter(|w| w[0].gear != w[1].gear).count();
            assert!(changes > 4, "two motors {two}, {name}: {changes} changes of gear");
            // The lockstep and the GPU agree (the lockstep takes one motor's gearbox).
            if !two {
                let lock = drivespace::sim::cycle::run_cycle(std::slice::from_ref(&cfg), &[cc], &iv, false, &|_| {});
                assert_eq!(lock[0], sums, "{name}: lockstep against the reference");
            }
            if let Some(g) = gpu() {
                let got = Backend::Gpu(g).run_cycle(std::slice::from_ref(&cfg), &[cc], &iv, false, &|_| {}).unwrap();
                let rel = (got[0].energy_j - sums.energy_j).abs() / sums.energy_j;
                assert!(rel < 1e-4, "two motors {two}, {name}: gpu {} against {}", got[0].energy_j, sums.energy_j);
            }
        }
    }
}

#[test]
fn a_motors_gear_is_a_path_like_any_other() {
    // motors[1].gear_ratios[j] as a design path: the design at (14, 7.5) is the file with
    // those ratios.
    let s = Scan::from_text(&repo("awd-gearbox.toml"), &taycan_like(""), &[]).unwrap();
    let paths = [ParamPath::motor(1, MotorKey::GearRatio0), ParamPath::motor(1, MotorKey::GearRatio1)];
    assert_eq!(ParamPath::parse("motors[1].gear_ratios[1]"), Some(ParamPath::motor(1, MotorKey::GearRatio1)));
    let at = s.design_at(&paths, &[14.0, 7.5]).resolve().unwrap();
    let sets = vec!["motors[1].gear_ratios=[14.0, 7.5]".to_string()];
    let want = Scan::from_text(&repo("awd-gearbox.toml"), &taycan_like(""), &sets).unwrap().nominal.resolve().unwrap();
    assert_eq!(at, want);
    assert_eq!(at.second().unwrap().gear_ratios, vec![14.0, 7.5]);
    // Bad axes: an index the gearbox lacks, a gear of a motor without a gearbox, the single
    // ratio of a motor with one.
    let dir = tmp("two-motor-gear-paths");
    let f = dir.join("awd-gearbox.toml");
    std::fs::write(&f, taycan_like("")).unwrap();
    for (path, want) in [
        (
            "motors[1].gear_ratios[2]",
            "motors[1].gear_ratios[2]: varied, but the file gives 2 gear ratios, so there is no index 2",
        ),
        ("motors[0].gear_ratios[0]", "motors[0].gear_ratios[0]: varied, but the file gives no motors[0].gear_ratios"),
        (
            "motors[1].gear_ratio",
            "motors[1].gear_ratio: varied, but the file gives motors[1].gear_ratios; vary motors[1].gear_ratios[0]",
        ),
    ] {
        let axes = format!("scan.axes=[{{ path = \"{path}\", min = 5.0, max = 9.0, points = 2 }}]");
        let o = bin().arg("validate").arg(&f).args(["--set", &axes]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{path}: {err}");
        assert!(err.contains(want) && err.trim().lines().count() == 1, "{path}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
