//! A bounded fuzz test of the parser and validator: proptest generates structured scan files
//! (the shipped files with keys replaced by hostile values, removed, or added) and `--set`
//! lists, and every one must give a scan or an error, never a panic. Files that validate
//! with a small grid also run the pipeline on the CPU. The case count bounds the run time
//! in CI (`PROPTEST_CASES` overrides it for a longer local run).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use drivespace::scan::Scan;
use drivespace::sim::select::Backend;
use proptest::prelude::*;
use toml::Value;

use crate::common;

const FILES: [&str; 3] = ["scans/mini-cooper-se.toml", "scans/tesla-s-p85.toml", "scans/mini-cooper-se-paper.toml"];

/// The number of cases a fuzz test runs: `default`, or `PROPTEST_CASES` where set (a longer
/// local run).
fn cases_or(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The cases of the CSV and evaluate fuzz tests.
fn cases() -> u32 {
    cases_or(400)
}

/// A runner of `cases` cases that persists no failures.
fn runner_of(cases: u32) -> proptest::test_runner::TestRunner {
    let config = ProptestConfig { cases, failure_persistence: None, ..ProptestConfig::default() };
    proptest::test_runner::TestRunner::new(config)
}

/// A runner of `default` cases, or `PROPTEST_CASES`.
fn runner(default: u32) -> proptest::test_runner::TestRunner {
    runner_of(cases_or(default))
}

/// Run `check` on every case of `strategy`: a panic in it (a failed assertion, or one of
/// the code under test) fails the test, naming the case.
fn never_panics<S: Strategy>(mut runner: proptest::test_runner::TestRunner, strategy: S, check: impl Fn(&S::Value))
where
    S::Value: std::fmt::Debug,
{
    let result = runner.run(&strategy, |v| {
        let r = catch_unwind(AssertUnwindSafe(|| check(&v)));
        assert!(r.is_ok(), "a case panicked: {v:?}");
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
}

/// Every dotted path of the tree's tables, leaves and tables alike.
fn paths(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        out.push(p.clone());
        if let Value::Table(sub) = v {
            paths(sub, &p, out);
        }
    }
}

fn hostile_value() -> impl Strategy<Value = Value> {
    let num = prop_oneof![
        Just(0.0),
        Just(-1.0),
        Just(1e308),
        Just(-1e308),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e-320),
        Just(4.000000000000001),
        -1e6..1e6f64,
        0.0..2.0f64,
    ];
    let text = prop_oneof![
        Just(String::new()),
        Just(".".to_string()),
        Just("../../x".to_string()),
        Just("a,b\nc".to_string()),
        Just("t100_s".to_string()),
        Just("pmsm".to_string()),
        Just("table".to_string()),
        Just("\u{0}".to_string()),
        "[a-z_]{1,12}",
    ];
    let leaf = prop_oneof![
        num.clone().prop_map(Value::Float),
        (-5i64..100_000).prop_map(Value::Integer),
        any::<bool>().prop_map(Value::Boolean),
        text.prop_map(Value::String),
    ];
    leaf.prop_recursive(2, 8, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            prop::collection::btree_map("[a-z_]{1,8}", inner, 0..3).prop_map(|m| Value::Table(m.into_iter().collect())),
        ]
    })
}

#[derive(Debug, Clone)]
enum Edit {
    /// Multiply a number by a factor (mostly plausible changes, so that files validate).
    Scale(usize, f64),
    Set(usize, Value),
    Remove(usize),
    Add(usize, String, Value),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        6 => (any::<usize>(), 0.5..2.0f64).prop_map(|(k, f)| Edit::Scale(k, f)),
        3 => (any::<usize>(), hostile_value()).prop_map(|(k, v)| Edit::Set(k, v)),
        1 => any::<usize>().prop_map(Edit::Remove),
        1 => (any::<usize>(), "[a-z_]{1,10}", hostile_value()).prop_map(|(k, n, v)| Edit::Add(k, n, v)),
    ]
}

fn set_arg() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("vehicle.gear_ratio=9.5".to_string()),
        Just("simulation.t_end_s=12".to_string()),
        "[a-z_.]{0,30}=[ -~]{0,20}",
        "(vehicle|motor|simulation|scan)\\.[a-z_]{1,20}=[0-9e.+-]{1,10}",
        Just("vehicle.gear_ratio=8\nvehicle.body_mass_kg=2".to_string()),
        Just("scan.axes=[]".to_string()),
    ]
}

fn apply(tree: &mut toml::Table, all: &[String], e: &Edit) {
    let get = |k: usize| all[k % all.len()].clone();
    let (path, op) = match e {
        Edit::Scale(k, f) => {
            let p = get(*k);
            let keys: Vec<&str> = p.split('.').collect();
            let mut t = &mut *tree;
            for k in &keys[..keys.len() - 1] {
                match t.get_mut(*k) {
                    Some(Value::Table(sub)) => t = sub,
                    _ => return,
                }
            }
            match t.get_mut(keys[keys.len() - 1]) {
                Some(Value::Float(x)) => *x *= f,
                Some(Value::Integer(n)) => *n = ((*n as f64) * f).round() as i64,
                _ => {}
            }
            return;
        }
        Edit::Set(k, v) => (get(*k), Some((None, v.clone()))),
        Edit::Remove(k) => (get(*k), None),
        Edit::Add(k, n, v) => (get(*k), Some((Some(n.clone()), v.clone()))),
    };
    let keys: Vec<&str> = path.split('.').collect();
    let mut t = &mut *tree;
    for k in &keys[..keys.len() - 1] {
        match t.get_mut(*k) {
            Some(Value::Table(sub)) => t = sub,
            _ => return,
        }
    }
    let last = keys[keys.len() - 1];
    match op {
        None => {
            t.remove(last);
        }
        Some((None, v)) => {
            t.insert(last.to_string(), v);
        }
        Some((Some(n), v)) => {
            if let Some(Value::Table(sub)) = t.get_mut(last) {
                sub.insert(n, v);
            }
        }
    }
}

static VALID: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static RAN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn check(file: &str, text: &str, sets: &[String]) {
    let path = common::repo(file);
    let r = catch_unwind(AssertUnwindSafe(|| Scan::from_text(&path, text, sets)));
    let scan = match r {
        Err(_) => panic!("validation panicked on:\n{text}\nsets {sets:?}"),
        Ok(Err(e)) => {
            let msg = e.to_string();
            assert!(!msg.is_empty());
            return;
        }
        Ok(Ok(s)) => s,
    };
    VALID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // Made small enough to run: the whole pipeline on the CPU on at most 6 x 6 cells, with
    // one refinement start.
    let mut scan = scan;
    let Some(g) = scan.grid.as_mut() else { return };
    if scan.settings.n_steps() > 20_000 {
        return;
    }
    for a in &mut g.axes {
        a.points = a.points.min(6);
    }
    g.starts = g.starts.min(1);
    RAN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let out = std::env::temp_dir().join(format!("drivespace-fuzz-{}", std::process::id())).join("out");
    let r = catch_unwind(AssertUnwindSafe(|| {
        drivespace::scan::pipeline::run_scan(&scan, &drivespace::scan::pipeline::RunOptions::new(&Backend::Cpu), &out)
    }));
    assert!(r.is_ok(), "the pipeline panicked on:\n{text}\nsets {sets:?}");
    let _ = std::fs::remove_dir_all(out.parent().unwrap_or(Path::new("/nonexistent")));
}

/// Proptest over generated scan files; then the generator must have reached the pipeline,
/// not only the validator's first check.
#[test]
fn scan_files_never_panic() {
    let cases = cases();
    let mut runner = runner_of(cases);
    let strategy = (0usize..3, prop::collection::vec(edit(), 1..5), prop::collection::vec(set_arg(), 0..3));
    let result = runner.run(&strategy, |(f, edits, sets)| {
        let file = FILES[f];
        let text = std::fs::read_to_string(common::repo(file)).unwrap();
        let mut tree: toml::Table = toml::from_str(&text).unwrap();
        let mut all = Vec::new();
        paths(&tree, "", &mut all);
        for e in &edits {
            apply(&mut tree, &all, e);
        }
        let text = toml::to_string(&tree).unwrap_or(text);
        check(file, &text, &sets);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let (v, r) = (VALID.load(std::sync::atomic::Ordering::Relaxed), RAN.load(std::sync::atomic::Ordering::Relaxed));
    eprintln!("fuzz: {cases} cases, {v} generated files validated, {r} ran the pipeline");
    assert!(v * 10 >= cases as usize && r * 20 >= cases as usize, "only {v} files validated and {r} ran");
}

/// A hostile number, string or nothing as CSV cell text.
fn hostile_cell() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-0".to_string()),
        Just("1e300".to_string()),
        Just("5e-324".to_string()),
        Just("1.7e308".to_string()),
        Just("\u{feff}".to_string()),
        (-1e4..1e4f64).prop_map(|x| x.to_string()),
        (0u32..2000).prop_map(|x| x.to_string()),
        "[a-z_]{1,10}",
    ]
}

/// Cycle traces and torque tables from hostile CSV text (a header from the known and unknown
/// column names, rows of hostile cells): parsed into a trace or a table, or refused with a
/// message, never a panic; a trace that parses has finite, bounded intervals.
#[test]
fn csv_inputs_never_panic() {
    let runner = runner(400);
    let names: &[&'static str] =
        &["time_s", "speed_m_s", "speed_kmh", "speed_mph", "grade_percent", "w_rad_s", "speed_rpm", "torque_nm", "x"];
    let strategy = csv_cells(names, 12);
    never_panics(runner, strategy, |(header, rows)| {
        let text = csv_text(header, rows);
        if let Ok(t) = drivespace::model::trace::Trace::parse("fuzz", &text) {
            for iv in t.intervals() {
                assert!(iv.dt_s >= 1e-3 && iv.v_mean_m_s.is_finite() && iv.accel_m_s2.abs() <= 30.0 + 1e-9, "{iv:?}");
            }
        }
        let _ = drivespace::model::params::parse_table_csv(&text);
    });
}

/// A header of up to 3 of `names` and up to `rows` rows of up to 3 hostile cells.
fn csv_cells(names: &[&'static str], rows: usize) -> impl Strategy<Value = (Vec<&'static str>, Vec<Vec<String>>)> {
    (
        prop::collection::vec(prop::sample::select(names.to_vec()), 0..4),
        prop::collection::vec(prop::collection::vec(hostile_cell(), 0..4), 0..rows),
    )
}

/// CSV text of a header and rows of cells.
fn csv_text(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut text = header.join(",");
    for r in rows {
        text.push('\n');
        text.push_str(&r.join(","));
    }
    text
}

/// Part manifests with one field replaced by a hostile JSON value (a real 2-shard set of the
/// Mini scan otherwise): `check_parts` and the scan rebuild accept or refuse, never panic.
#[test]
fn part_manifests_never_panic() {
    let d = common::tmp("fuzz-manifests");
    let out = d.join("out");
    let small = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=4}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=3}]";
    for i in 0..2 {
        let o = common::bin()
            .args([
                "scan",
                "scans/mini-cooper-se.toml",
                "--backend",
                "cpu",
                "--set",
                small,
                "--shard",
                &format!("{i}/2"),
                "--out",
            ])
            .arg(&out)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX")
            .env_remove("DRIVESPACE_SHARDS")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let manifest = out.join("parts/part-1-of-2.json");
    let original = std::fs::read_to_string(&manifest).unwrap();
    let fields = [
        "scan",
        "scan_hash",
        "scan_file",
        "scan_text",
        "overrides",
        "shape",
        "shard",
        "cells",
        "full_run",
        "tool",
        "part_file",
        "part_sha256",
    ];
    let value = prop_oneof![
        Just(serde_json::json!(null)),
        Just(serde_json::json!("")),
        Just(serde_json::json!("../../x.parquet")),
        Just(serde_json::json!("abc")),
        Just(serde_json::json!([0, 0])),
        Just(serde_json::json!([1, 0])),
        Just(serde_json::json!([2, 1])),
        Just(serde_json::json!([usize::MAX, 3])),
        Just(serde_json::json!([])),
        Just(serde_json::json!([4, 3, 0])),
        Just(serde_json::json!(-1)),
        Just(serde_json::json!(1e300)),
        Just(serde_json::json!(true)),
        Just(serde_json::json!({"a": 1})),
        "[a-z/._-]{0,20}".prop_map(serde_json::Value::String),
    ];
    let mut runner = runner_of(cases().min(200));
    let result = runner.run(&(0..fields.len(), value), |(f, v)| {
        let mut m: serde_json::Value = serde_json::from_str(&original).unwrap();
        m[fields[f]] = v.clone();
        std::fs::write(&manifest, serde_json::to_vec(&m).unwrap()).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            if let Ok(ms) = drivespace::scan::shard::check_parts(&out) {
                let _ = drivespace::scan::shard::scan_of(&ms[0], &out)
                    .and_then(|scan| drivespace::scan::shard::grid_from_parts(&scan, &out, &ms));
            }
        }));
        assert!(r.is_ok(), "merge's checks panicked with {} = {v}", fields[f]);
        Ok(())
    });
    std::fs::write(&manifest, original).unwrap();
    if let Err(e) = result {
        panic!("{e}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Efficiency maps and OCV tables from hostile CSV text (headers from their column names
/// and others, rows of hostile cells): parsed or refused with a message, never a panic. A
/// map that parses holds finite losses within the input scale, and its bound check (against
/// any reference motor) answers without a panic; an OCV table that parses holds voltages
/// of 1e-9 to 1e9 V, and its lookups are finite.
#[test]
fn map_and_ocv_csv_never_panic() {
    let runner = runner(400);
    let names: &[&'static str] = &[
        "speed_rpm",
        "speed_rad_s",
        "torque_nm",
        "efficiency",
        "efficiency_percent",
        "loss_w",
        "soc",
        "soc_percent",
        "voltage_v",
        "x",
    ];
    let strategy =
        (csv_cells(names, 16), prop_oneof![Just(0.0), Just(5e-324), Just(1.0), Just(1e5), Just(1e9), Just(f64::NAN)]);
    never_panics(runner, strategy, |((header, rows), ref_power_w)| {
        let text = csv_text(header, rows);
        if let Ok(mut m) = drivespace::model::lossmap::parse_map_csv(&text) {
            assert!(m.loss_w.iter().all(|l| l.is_finite() && *l >= 0.0 && *l <= 1e9 * 1e9), "{:?}", m.loss_w);
            m.ref_power_w = *ref_power_w;
            let _ = m.check_bounded();
            let _ = m.at(100.0, 300.0);
        }
        if let Ok(t) = drivespace::model::battery::OcvTable::parse_csv(&text) {
            assert!(t.voltage_v.iter().all(|u| (1e-9..=1e9).contains(u)), "{:?}", t.voltage_v);
            assert!(t.at(0.5).is_finite() && t.mean_v().is_finite());
        }
    });
}

/// `evaluate`'s inputs (the Python binding's batch evaluator, through the library): hostile
/// values on a few numeric keys give metrics or an error naming the point, never a panic,
/// and every metric a point is given is finite.
#[test]
fn evaluate_inputs_never_panic_or_give_non_finite_metrics() {
    use drivespace::model::params::ParamPath;
    // Each case evaluates up to three points: an eighth of the cases.
    let runner = runner_of((cases() / 8).max(8));
    let scan = common::load("scans/mini-cooper-se-range.toml", &[]);
    let keys = [
        ParamPath::BodyMass,
        ParamPath::ChargerEfficiency,
        ParamPath::BatteryUsable,
        ParamPath::BatteryAux,
        ParamPath::WindSpeed,
        ParamPath::MaxTorque,
    ];
    let value = prop_oneof![
        Just(0.0),
        Just(-1.0),
        Just(5e-324),
        Just(1e-320),
        Just(1e-10),
        Just(1e-9),
        Just(1e9),
        Just(1e10),
        Just(1e308),
        Just(f64::NAN),
        Just(f64::INFINITY),
        (1e-3..1e4f64),
    ];
    let strategy = (0..keys.len(), prop::collection::vec(value, 1..4));
    never_panics(runner, strategy, |(k, xs)| {
        let paths = [keys[*k]];
        let points: Vec<Vec<f64>> = xs.iter().map(|x| vec![*x]).collect();
        match drivespace::scan::evaluate::evaluate_points(&scan, &Backend::Cpu, &paths, &points, false) {
            Ok(e) => {
                for m in &e.metrics {
                    for (name, id, _) in &scan.metric_names.entries {
                        if let Some(v) = m.value(*id) {
                            assert!(v.is_finite(), "{name} = {v} at {:?} = {xs:?}", paths[0]);
                        }
                    }
                }
            }
            Err(e) => assert!(e.is_input(), "{e}"),
        }
    });
}
