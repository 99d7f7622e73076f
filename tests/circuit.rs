//! The battery's circuit and the range run: closed forms (a constant trace on a resistance,
//! range to empty on a loss-free battery), the two-pass range against driving every
//! repetition, the CPU lockstep against the reference bit for bit, GPU parity for the
//! cycle and range runs with and without an OCV table, the outputs (`--plot`, the trace
//! CSV) and bad input for every new key and file.

use drivespace::model::Config;
use drivespace::model::energy::CycleCoeffs;
use drivespace::model::params::ParamPath as P;
use drivespace::model::trace::{Interval, Trace};
use drivespace::scan::Scan;
use drivespace::sim::cycle::{
    MAX_RANGE_M, Stepper, range_repeated, range_to_reserve, range_two_pass, run_range, simulate_cycle,
};
use drivespace::sim::select::Backend;

use crate::common::{bin, gpu, grid_of, load, repo, tmp};

const BATTERY: &str = "scans/mini-cooper-se-battery.toml";
const RANGE: &str = "scans/mini-cooper-se-range.toml";

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// A trace at constant speed `v` for `n` seconds (every interval the same).
fn steady(v: f64, n: usize) -> Vec<Interval> {
    let mut csv = String::from("time_s,speed_m_s\n");
    for t in 0..=n {
        csv.push_str(&format!("{t},{v}\n"));
    }
    Trace::parse("steady", &csv).unwrap().intervals()
}

/// The Mini on a pack of constant voltage `u` and resistance `r`: every interval of a
/// constant trace draws `P_b` at the terminals, so the current is the root of
/// `U I − R I² = P_b`, the chemical energy `U I Δt`, the terminal voltage `U − R I`; and the
/// consumption is the circuit-free one times `U I / P_b`.
#[test]
fn a_constant_trace_on_a_resistance_gives_the_closed_form() {
    let (u, r) = (350.0, 0.12);
    let sets = [
        "battery.nominal_voltage_v=350".to_string(),
        format!("battery.internal_resistance_ohm={r}"),
        "battery.round_trip_efficiency=1".into(),
    ];
    let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
    let with = load(RANGE, &sets).nominal.resolve().unwrap();
    let without = load(RANGE, &["battery.round_trip_efficiency=1"]).nominal.resolve().unwrap();
    let iv = steady(25.0, 120);
    let (cw, co) = (CycleCoeffs::new(&with), CycleCoeffs::new(&without));
    let (sw, so) = (simulate_cycle(&with, &cw, &iv, false), simulate_cycle(&without, &co, &iv, false));
    let p_b = so.energy_j / 120.0;
    let i = 2.0 * p_b / (u + (u * u - 4.0 * r * p_b).sqrt());
    assert!(rel(u * i - r * i * i, p_b) < 1e-12);
    assert!(rel(sw.energy_j, u * i * 120.0) < 1e-12, "{} vs {}", sw.energy_j, u * i * 120.0);
    assert!(rel(sw.peak_current_a, i) < 1e-12, "{} vs {i}", sw.peak_current_a);
    assert!(rel(sw.min_voltage_v, u - r * i) < 1e-12, "{} vs {}", sw.min_voltage_v, u - r * i);
    // The I²R loss is on top of what the terminals deliver.
    assert!(rel(sw.energy_j - so.energy_j, r * i * i * 120.0) < 1e-9);
    // Without a resistance the round-trip efficiency defaults to 0.95; with one, to 1; a
    // given one applies either way.
    let eta = |f: &str, sets: &[&str]| load(f, sets).nominal.resolve().unwrap().energy.round_trip_efficiency;
    assert_eq!(eta(BATTERY, &[]), 1.0);
    assert_eq!(eta(BATTERY, &["battery.round_trip_efficiency=0.98"]), 0.98);
    let mut no_r = load(BATTERY, &["battery.nominal_voltage_v=350"]);
    no_r.nominal.inputs.clear(P::BatteryResistance);
    assert_eq!(no_r.nominal.resolve().unwrap().energy.round_trip_efficiency, 0.95);
}

/// On a loss-free battery (no resistance, no round-trip loss) the range run ends where the
/// energy drawn is the usable energy: on a constant trace exactly `E_usable / consumption`,
/// on every backend; with a 20 % reserve, 80 % of it. An OCV table changes the charge count
/// but not the energy at the crossing.
#[test]
fn range_to_empty_is_usable_energy_over_consumption_for_a_loss_free_battery() {
    let iv = steady(20.0, 300);
    for extra in [&[][..], &["battery.reserve_soc=0.2"][..], &["battery.ocv.file=batteries/nmc-96s.csv"][..]] {
        let mut sets = vec!["battery.round_trip_efficiency=1"];
        sets.extend_from_slice(extra);
        let scan = load(RANGE, &sets);
        let cfg = scan.nominal.resolve().unwrap();
        let c = CycleCoeffs::new(&cfg);
        let s = simulate_cycle(&cfg, &c, &iv, false);
        let distance_m = 20.0 * 300.0;
        let share = 1.0 - cfg.energy.reserve_soc;
        let want = share * cfg.energy.usable_j.unwrap() / s.energy_j * distance_m;
        let got = range_to_reserve(&cfg, &c, &iv, false).unwrap();
        // The table: charge counted at the varying voltage crosses where the energy does, up
        // to the step of the voltage over one interval.
        let tol = if cfg.ocv.is_some() { 1e-4 } else { 1e-9 };
        assert!(rel(got, want) < tol, "{extra:?}: {got} vs {want}");
        let cpu = Backend::Cpu.run_range(std::slice::from_ref(&cfg), &[c], &iv, false).unwrap()[0].unwrap();
        assert!(rel(cpu, want) < tol, "{extra:?}: CPU {cpu} vs {want}");
        if let Some(g) = gpu() {
            let r = Backend::Gpu(g).run_range(std::slice::from_ref(&cfg), &[c], &iv, false).unwrap()[0].unwrap();
            assert!(rel(r, want) < 1e-4, "{extra:?}: GPU {r} vs {want}");
        }
    }
}

/// The two passes find the crossing that driving every repetition finds (the same up to
/// rounding), on real cycles; a cycle that draws no net charge has no range.
#[test]
fn the_two_pass_range_is_the_repeated_run() {
    let scan = load(RANGE, &[]);
    let cfg = scan.nominal.resolve().unwrap();
    let c = CycleCoeffs::new(&cfg);
    for name in ["wltc3b", "udds", "us06"] {
        let iv = Trace::built_in(name).unwrap().intervals();
        let st = Stepper::new(&cfg, &c, false);
        let repeated = range_repeated(&st, c.range_charge_c, &iv).unwrap();
        let two = range_two_pass(|x| st.step(x, 0.0).2, c.range_charge_c, &iv).unwrap();
        assert!(rel(two, repeated) < 1e-9, "{name}: {two} vs {repeated}");
        assert_eq!(range_to_reserve(&cfg, &c, &iv, false), Some(two));
    }
    // Downhill all the way, regenerating more than the auxiliaries draw: no range.
    let down = "time_s,speed_m_s,grade_percent\n0,10,-8\n600,10,-8\n";
    let iv = Trace::parse("down", down).unwrap().intervals();
    assert_eq!(range_to_reserve(&cfg, &c, &iv, true), None);
    let st = Stepper::new(&cfg, &c, true);
    assert_eq!(range_repeated(&st, c.range_charge_c, &iv), None);
    // A tiny consumption whose range would exceed MAX_RANGE_M: no range.
    let long = load(RANGE, &["battery.usable_kwh=100000"]).nominal.resolve().unwrap();
    let lc = CycleCoeffs::new(&long);
    let iv = Trace::built_in("udds").unwrap().intervals();
    let cycles = long.energy.usable_j.unwrap() / simulate_cycle(&long, &lc, &iv, false).energy_j;
    assert!(cycles * drivespace::model::trace::distance_m(&iv) > MAX_RANGE_M);
    assert_eq!(range_to_reserve(&long, &lc, &iv, false), None);
    // Without a usable energy, none either.
    let mut no_usable = load(RANGE, &[]);
    no_usable.nominal.inputs.clear(P::BatteryUsable);
    let nu = no_usable.nominal.resolve().unwrap();
    assert_eq!(range_to_reserve(&nu, &CycleCoeffs::new(&nu), &iv, false), None);
}

/// The CPU lockstep's range run is the reference's bit for bit, over gear ratio × usable
/// energy (a scan axis) and with wind.
#[test]
fn the_range_lockstep_equals_the_reference() {
    let scan = load(RANGE, &["vehicle.wind_speed_m_s=3"]);
    let configs: Vec<Config> = grid_of(&scan, (P::GearRatio, 5.0, 13.0, 7), (P::BatteryUsable, 10.0, 60.0, 5));
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    for name in ["wltc3b", "us06"] {
        let iv = Trace::built_in(name).unwrap().intervals();
        let lock = run_range(&configs, &cc, &iv, false);
        for (k, (cfg, c)) in configs.iter().zip(&cc).enumerate() {
            assert_eq!(lock[k], range_to_reserve(cfg, c, &iv, false), "{name} cell {k}");
            assert!(lock[k].is_some());
        }
        // More usable energy, more range.
        assert!(lock[configs.len() - 1] > lock[0]);
    }
}

// GPU parity of the cycle and range runs: the battery scan's circuit with its OCV table,
// a constant voltage, and no circuit; ranges, currents and voltages within 1e-5, also for
// a run of 7 configurations (the kernel's lanes padded).
gpu_test!(gpu_parity_of_the_circuit_and_the_range, |g| {
    let variants: [(&str, &[&str]); 3] =
        [("OCV table", &[]), ("constant voltage", &["battery.nominal_voltage_v=360"]), ("no circuit", &[])];
    for (tag, sets) in variants {
        let mut scan = load(BATTERY, sets);
        if tag == "constant voltage" {
            scan.nominal.ocv = None;
        }
        if tag == "no circuit" {
            scan = load(RANGE, &[]);
        }
        let axes = if tag == "no circuit" {
            ((P::GearRatio, 5.0, 13.0, 6), (P::MaxTorque, 150.0, 450.0, 6))
        } else {
            ((P::BatteryResistance, 0.0, 0.3, 6), (P::MaxTorque, 150.0, 450.0, 6))
        };
        let configs: Vec<Config> = grid_of(&scan, axes.0, axes.1);
        let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
        for name in ["wltc3b", "us06"] {
            let iv = Trace::built_in(name).unwrap().intervals();
            let gb = Backend::Gpu(g.clone());
            let (a, b) = (
                Backend::Cpu.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap(),
                gb.run_cycle(&configs, &cc, &iv, false, &|_| {}).unwrap(),
            );
            let (ra, rb) = (
                Backend::Cpu.run_range(&configs, &cc, &iv, false).unwrap(),
                gb.run_range(&configs, &cc, &iv, false).unwrap(),
            );
            let mut worst = [0.0f64; 4];
            for k in 0..configs.len() {
                worst[0] = worst[0].max(rel(a[k].energy_j, b[k].energy_j));
                worst[1] = worst[1].max(rel(ra[k].unwrap(), rb[k].unwrap()));
                if configs[k].energy.circuit {
                    worst[2] = worst[2].max(rel(a[k].peak_current_a, b[k].peak_current_a));
                    worst[3] = worst[3].max(rel(a[k].min_voltage_v, b[k].min_voltage_v));
                }
            }
            eprintln!("{tag} {name}: worst rel energy, range, current, voltage {worst:?}");
            assert!(worst.iter().all(|&w| w < 1e-5), "{tag} {name}: {worst:?}");
            // A count that is not a multiple of the kernel's lanes (the last invocation holds
            // padding): the same results within the same tolerance.
            let n = 7;
            let (bp, rp) = (
                gb.run_cycle(&configs[..n], &cc[..n], &iv, false, &|_| {}).unwrap(),
                gb.run_range(&configs[..n], &cc[..n], &iv, false).unwrap(),
            );
            for k in 0..n {
                assert!(rel(a[k].energy_j, bp[k].energy_j) < 1e-5, "{tag} {name}: cell {k} of {n}");
                assert!(rel(ra[k].unwrap(), rp[k].unwrap()) < 1e-5, "{tag} {name}: range of cell {k} of {n}");
            }
        }
    }
});

/// The battery scan runs on every shipped path: its axis is the resistance, and more
/// resistance costs range and voltage and draws more current.
#[test]
fn the_battery_scan_shows_what_resistance_costs() {
    let scan: Scan = load(BATTERY, &[]);
    let configs: Vec<Config> = grid_of(&scan, (P::BatteryResistance, 0.0, 0.3, 4), (P::MaxTorque, 270.0, 300.0, 2));
    let configs = &configs[..4];
    let cc: Vec<CycleCoeffs> = configs.iter().map(CycleCoeffs::new).collect();
    let iv = Trace::built_in("us06").unwrap().intervals();
    let s = Backend::Cpu.run_cycle(configs, &cc, &iv, false, &|_| {}).unwrap();
    let r = Backend::Cpu.run_range(configs, &cc, &iv, false).unwrap();
    for k in 1..configs.len() {
        assert!(r[k] < r[k - 1], "range falls with resistance: {r:?}");
        assert!(s[k].min_voltage_v < s[k - 1].min_voltage_v);
        assert!(s[k].peak_current_a > s[k - 1].peak_current_a);
        assert!(s[k].energy_j > s[k - 1].energy_j);
    }
    // The reference's cycle and its own circuit: the lockstep path is not taken.
    assert_eq!(s[2], simulate_cycle(&configs[2], &cc[2], &iv, false));
}

/// `simulate --plot` with drive cycles draws them from full (state of charge included), and
/// `--trace-csv` gains the state of charge and, with a circuit, current and voltage.
#[test]
fn simulate_plots_and_writes_the_state_of_charge() {
    let dir = tmp("circuit-plot");
    let (png, csv) = (dir.join("cycles.png"), dir.join("cycles.csv"));
    let o = bin()
        .args(["simulate", BATTERY, "--plot"])
        .arg(&png)
        .arg("--trace-csv")
        .arg(&csv)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&png).unwrap();
    assert!(img.height() > 700, "four panels: {}", img.height());
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.ends_with(",soc,current_a,terminal_voltage_v"), "{header}");
    let last: Vec<f64> = text
        .lines()
        .rfind(|l| l.starts_with("wltc3b,"))
        .unwrap()
        .split(',')
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let soc = last[last.len() - 3];
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // After one WLTC from full, SOC = 1 − Q/Q_usable with Q = Σ ΔE/U and Q_usable =
    // E_usable/Ū: the energy's share of the window times Ū over the voltages passed (the
    // table's 382.1 V at SOC 0.9 to 398.4 V full; Ū = 360.4 V).
    let e_share = j["wltc3b_wh"].as_f64().unwrap() / 28_900.0;
    let (lo, hi) = (e_share * 360.4275 / 398.4, e_share * 360.4275 / 382.1);
    assert!(1.0 - soc > lo && 1.0 - soc < hi, "1 - soc {} not in {lo} .. {hi}", 1.0 - soc);
    assert!(j["wltc3b_range_km"].as_f64().unwrap() > 150.0, "{j}");
    assert!(j["us06_peak_current_a"].as_f64().unwrap() > 100.0, "{j}");
    assert!(j["us06_min_voltage_v"].as_f64().unwrap() < 398.4, "{j}");
}

#[test]
fn bad_circuit_inputs_are_errors_naming_the_key() {
    let dir = tmp("circuit-bad");
    let cases = [
        (vec!["battery.internal_resistance_ohm=-0.1"], "battery.internal_resistance_ohm = -0.1: must be >= 0"),
        (vec!["battery.internal_resistance_ohm=nan"], "battery.internal_resistance_ohm = NaN"),
        (vec!["battery.nominal_voltage_v=0"], "battery.nominal_voltage_v = 0: must be > 0"),
        (vec!["battery.reserve_soc=1"], "battery.reserve_soc = 1: must be in [0, 1)"),
        (vec!["battery.reserve_soc=-0.1"], "battery.reserve_soc = -0.1: must be in [0, 1)"),
    ];
    for (sets, needle) in cases {
        let mut c = bin();
        c.args(["simulate", BATTERY]);
        for s in &sets {
            c.args(["--set", s]);
        }
        let o = c.output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {e}");
        assert!(e.contains(needle), "{needle:?} in {e}");
    }
    // A resistance needs a voltage; a table needs a usable energy.
    let o = bin().args(["simulate", RANGE, "--set", "battery.internal_resistance_ohm=0.1"]).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("needs a voltage: give battery.nominal_voltage_v"), "{e}");
    // Bad OCV files, each named with its line.
    let text = std::fs::read_to_string(repo(BATTERY)).unwrap();
    for (csv, needle) in [
        ("soc,volts\n0,300\n1,400\n", "line 1: expected a header naming soc or soc_percent, and voltage_v"),
        ("soc,voltage_v\n0,300\n0.5,350\n0.5,360\n", "line 4: the states of charge must increase strictly"),
        ("soc,voltage_v\n0,300\n1.2,400\n", "line 3: soc = 1.2: must be within 0..1"),
        ("soc,voltage_v\n0,300\n1,-400\n", "line 3: voltage_v = -400: must be finite and > 0"),
        ("soc,voltage_v\n0,300\n1\n", "line 3: expected 2 numbers"),
        ("soc,voltage_v\n0.5,300\n", "at least 2 points, got 1"),
    ] {
        std::fs::write(dir.join("ocv.csv"), csv).unwrap();
        let file = dir.join("bad.toml");
        std::fs::write(&file, text.replace("batteries/nmc-96s.csv", "ocv.csv")).unwrap();
        let o = bin().arg("simulate").arg(&file).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{csv}: {e}");
        assert!(e.contains("ocv.csv") && e.contains("battery.ocv.file") && e.contains(needle), "{needle:?} in {e}");
    }
    // A table without a usable energy.
    let file = dir.join("no-usable.toml");
    let ocv = repo("scans/batteries/nmc-96s.csv").display().to_string();
    std::fs::write(&file, text.replace("usable_kwh = 28.9\n", "").replace("batteries/nmc-96s.csv", &ocv)).unwrap();
    let o = bin().arg("simulate").arg(&file).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("battery.ocv.file") && e.contains("needs battery.usable_kwh"), "{e}");
    // Every new number is a `--set` path; validate lists the new inputs.
    let o = bin().args(["validate", BATTERY]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in ["internal resistance R", "battery.ocv.file batteries/nmc-96s.csv: 12 points", "reserve state of charge"] {
        assert!(out.contains(k), "{k} in {out}");
    }
}
