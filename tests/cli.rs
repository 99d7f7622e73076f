//! CLI tests: run the built binary on the scan files and on bad input of every class.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common;
use crate::common::bin;

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run drivespace")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tmpdir(tag: &str) -> common::TmpDir {
    common::tmp(&format!("cli-{tag}"))
}

/// The Mini file with one textual replacement, written to a temp file: its folder (removed
/// on drop) and its path.
fn mini_with(tag: &str, from: &str, to: &str) -> (common::TmpDir, PathBuf) {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scans/mini-cooper-se.toml")).unwrap();
    assert!(text.contains(from), "fixture text {from:?} not in the Mini file");
    let d = tmpdir(tag);
    let p = d.join("scan.toml");
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    (d, p)
}

/// Exit 2, one line, naming what it should.
fn bad(args: &[&str], must_name: &[&str]) {
    let o = run(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "args {args:?}: expected exit 2, got {:?}; stderr: {e}", o.status.code());
    assert!(!e.contains("panicked"), "panic: {e}");
    assert_eq!(e.trim().lines().count(), 1, "error must be one line: {e}");
    for n in must_name {
        assert!(e.contains(n), "error {e:?} should name {n:?}");
    }
}

#[test]
fn simulate_json_has_spec_keys() {
    let o = run(&["simulate", "scans/tesla-s-p85.toml", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "t100_s",
        "t_quarter_s",
        "v_quarter_m_s",
        "vmax_m_s",
        "vmax_limited_by",
        "v_end_m_s",
        "p_n_w",
        "m1_kg",
        "m2_kg",
        "m_total_kg",
    ] {
        assert!(v.get(k).is_some(), "missing key {k}");
    }
    assert!((v["t100_s"].as_f64().unwrap() - 4.562).abs() < 0.005);
    assert_eq!(v["vmax_limited_by"], "speed");
}

#[test]
fn simulate_human_table_and_unreached_null() {
    let o = run(&["simulate", "scans/tesla-s-p85.toml"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("0-100 km/h") && s.contains("km/h") && s.contains("kW"), "{s}");
    // A 3 s run reaches neither 100 km/h nor the quarter mile: null, not a number.
    let o = run(&["simulate", "scans/tesla-s-p85.toml", "--set", "simulation.t_end_s=3", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["t100_s"].is_null() && v["t_quarter_s"].is_null() && v["v_quarter_m_s"].is_null());
    let o = run(&["simulate", "scans/tesla-s-p85.toml", "--set", "simulation.t_end_s=3"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("not reached"));
}

#[test]
fn optimize_j3_within_spec() {
    let o = run(&["optimize", "scans/mini-cooper-se.toml", "--objective", "j3", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = v["x"]["motor.max_torque_nm"].as_f64().unwrap();
    let i = v["x"]["vehicle.gear_ratio"].as_f64().unwrap();
    assert!((m - 383.6).abs() <= 1.0 && (i - 6.697).abs() <= 0.02, "J3 optimum {m}, {i}");
    assert!((v["metrics"]["t100_s"].as_f64().unwrap() - 6.165).abs() <= 0.005);
    assert_eq!(v["termination"], "converged");
    for k in ["objective", "iterations", "evaluations"] {
        assert!(v[k].is_number(), "{k}");
    }
    // Human output, and a start given on the command line.
    let o = run(&["optimize", "scans/mini-cooper-se.toml", "--objective", "j2", "--start", "400,12"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("optimum"));
}

#[test]
fn set_overrides_apply() {
    let o = run(&["simulate", "scans/tesla-s-p85.toml", "--set", "vehicle.gear_ratio=11.45", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((v["t_quarter_s"].as_f64().unwrap() - 12.8496).abs() < 1e-3);
    let o = run(&["simulate", "scans/tesla-s-p85.toml", "--set", "simulation.integrator=rk4", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn validate_ok() {
    for f in ["scans/tesla-s-p85.toml", "scans/mini-cooper-se.toml", "scans/mini-cooper-se-paper.toml"] {
        let o = run(&["validate", f]);
        assert!(o.status.success(), "{f}: {}", stderr(&o));
    }
}

#[test]
fn bad_unknown_key_names_file_line_key() {
    let (_d, p) = mini_with("unknown", "drag_coefficient = 0.3", "drag_coefficient = 0.3\ndrag_coeff = 0.3");
    let ps = p.to_str().unwrap();
    bad(&["validate", ps], &[ps, ":11", "drag_coeff"]);
}

#[test]
fn bad_missing_field() {
    let (_d, p) = mini_with("missing", "wheel_diameter_m = 0.616\n", "");
    bad(&["simulate", p.to_str().unwrap()], &["wheel_diameter_m"]);
}

#[test]
fn bad_wrong_type() {
    let (_d, p) = mini_with("type", "body_mass_kg = 1450.0", "body_mass_kg = \"heavy\"");
    bad(&["simulate", p.to_str().unwrap()], &["body_mass_kg", "heavy"]);
}

#[test]
fn bad_syntax() {
    let (_d, p) = mini_with("syntax", "[motor]", "[motor");
    bad(&["validate", p.to_str().unwrap()], &[p.to_str().unwrap()]);
}

#[test]
fn bad_non_positive_values() {
    for (from, to, key) in [
        ("body_mass_kg = 1450.0", "body_mass_kg = -5.0", "vehicle.body_mass_kg = -5"),
        ("wheel_diameter_m = 0.616", "wheel_diameter_m = 0.0", "vehicle.wheel_diameter_m = 0"),
        ("gear_ratio = 13.0", "gear_ratio = -1.0", "vehicle.gear_ratio = -1"),
        ("dt_s = 0.01", "dt_s = 0.0", "simulation.dt_s = 0"),
    ] {
        let (_d, p) = mini_with("nonpos", from, to);
        bad(&["simulate", p.to_str().unwrap()], &[key]);
    }
}

#[test]
fn bad_nan_and_inf() {
    let (_d, p) = mini_with("nan", "drag_coefficient = 0.3", "drag_coefficient = nan");
    bad(&["simulate", p.to_str().unwrap()], &["vehicle.drag_coefficient = NaN", "finite"]);
    let (_d, p) = mini_with("inf", "t_end_s = 30.0", "t_end_s = inf");
    bad(&["simulate", p.to_str().unwrap()], &["simulation.t_end_s = inf"]);
    bad(
        &["simulate", "scans/mini-cooper-se.toml", "--set", "vehicle.frontal_area_m2=nan"],
        &["vehicle.frontal_area_m2"],
    );
}

#[test]
fn bad_min_above_max_and_start_outside() {
    let (_d, p) = mini_with("minmax", "min = 100.0\nmax = 1000.0", "min = 1000.0\nmax = 100.0");
    bad(&["validate", p.to_str().unwrap()], &["motor.max_torque_nm", "min = 1000", "max = 100"]);
    bad(
        &["optimize", "scans/mini-cooper-se.toml", "--objective", "j3", "--start", "5000,13"],
        &["--start", "motor.max_torque_nm = 5000"],
    );
    bad(&["optimize", "scans/mini-cooper-se.toml", "--objective", "j3", "--start", "400"], &["--start", "2 design"]);
    let (_d, p) = mini_with("startfile", "min = 2.0\nmax = 20.0", "min = 2.0\nmax = 20.0\nstart = 25.0");
    bad(&["validate", p.to_str().unwrap()], &["design[1].start = 25"]);
}

#[test]
fn bad_objective_and_set_path() {
    bad(&["optimize", "scans/mini-cooper-se.toml", "--objective", "j9"], &["j9", "j1, j2, j2_3_35, j3"]);
    bad(
        &["simulate", "scans/mini-cooper-se.toml", "--set", "vehicle.gear_rati=3"],
        &["--set vehicle.gear_rati=3", "gear_rati"],
    );
    bad(&["simulate", "scans/mini-cooper-se.toml", "--set", "vehicle.gear_ratio"], &["PATH=VALUE"]);
    bad(&["simulate", "scans/mini-cooper-se.toml", "--set", "motor.kind=diesel"], &["diesel"]);
}

#[test]
fn bad_missing_file_and_unknown_metric() {
    bad(&["simulate", "scans/no-such-file.toml"], &["scans/no-such-file.toml"]);
    let (_d, p) = mini_with("metric", "metric = \"p_n_w\", kind = \"linear\"", "metric = \"power\", kind = \"linear\"");
    bad(&["validate", p.to_str().unwrap()], &["objectives.j2.terms[1].metric = \"power\""]);
}

#[test]
fn simulate_plot_and_trace_csv() {
    let d = tmpdir("trace");
    let (png, csv) = (d.join("trace.png"), d.join("trace.csv"));
    let o = run(&[
        "simulate",
        "scans/mini-cooper-se.toml",
        "--plot",
        png.to_str().unwrap(),
        "--trace-csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    assert!(img.width() >= 600 && img.height() >= 600);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t_s,v_m_s,s_m,torque_nm,power_w");
    assert_eq!(lines.len(), 3000 + 2, "one row per step plus t = 0 and the header");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bench_json_keys_and_devices() {
    let o = run(&["bench", "--points", "16", "--steps", "50", "--reps", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["cpu", "scalar"] {
        assert!(v[k]["config_steps_per_s"].as_f64().unwrap() > 0.0 && v[k]["wall_s"].as_f64().unwrap() > 0.0, "{k}");
    }
    let o = run(&["devices"]);
    assert!(o.status.success());
}

/// People read plain decimals with units, the same key order in `scan` and `optimize`, mph
/// only where the file asks for a US metric, and no graphics-stack noise on stderr.
#[test]
fn human_output_is_plain_and_quiet() {
    let out = tmpdir("plain");
    let o = bin()
        .args(["scan", "scans/mini-cooper-se-range.toml", "--backend", "cpu", "--starts", "1", "--out", out.to_str().unwrap()])
        .args(["--set", "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=14.0, points=16}, {path=\"motor.max_torque_nm\", min=150.0, max=500.0, points=12}]"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(text.contains(" s at motor.max_torque_nm = ") && text.contains(" Wh/km at "), "{text}");
    assert!(!text.contains("e0 ") && !text.contains("e1 ") && !text.contains("e2 "), "{text}");
    assert!(!stderr(&o).contains("XDG_RUNTIME_DIR"), "{}", stderr(&o));
    let o = run(&["optimize", "scans/mini-cooper-se.toml", "--objective", "j3"]);
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("optimum     motor.max_torque_nm = 383.5") && t.contains("J           3.955"), "{t}");
    assert!(!t.contains("mph"), "no US metric asked for: {t}");
    let t = String::from_utf8_lossy(&run(&["simulate", "scans/tesla-s-p85.toml"]).stdout).into_owned();
    assert!(t.contains("mph"), "the Tesla file names t_60mph_s: {t}");
    let o = run(&["devices"]);
    assert!(!stderr(&o).contains("XDG_RUNTIME_DIR"));
}

/// `compare`: the file and each variant side by side, and the overlay plot.
#[test]
fn compare_variants_side_by_side() {
    let out = tmpdir("compare");
    let png = out.join("cmp.png");
    let o = run(&[
        "compare",
        "scans/mini-cooper-se.toml",
        "--variant",
        "vehicle.gear_ratio=9",
        "--variant",
        "vehicle.gear_ratio=9; motor.max_torque_nm=300",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = String::from_utf8_lossy(&o.stdout);
    let row = t.lines().find(|l| l.trim_start().starts_with("max_torque_nm")).unwrap();
    assert!(row.contains("370.0 Nm") && row.contains("300.0 Nm"), "{row}");
    let vmax = t.lines().find(|l| l.trim_start().starts_with("vmax_m_s")).unwrap();
    assert!(vmax.contains("102.4 km/h") && vmax.contains("147.8 km/h"), "{vmax}");
    assert!(image::open(&png).unwrap().height() > 600);
    let o = run(&["compare", "scans/mini-cooper-se.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&["compare", "scans/mini-cooper-se.toml", "--variant", "vehicle.gear_ratio=-1"]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&out).ok();
}

/// docs/reference.md's tables of keys and metrics are the ones the registry and the metric
/// rows generate (`drivespace keys --markdown`): a key or metric added, removed or changed
/// without the reference fails here. (Regenerate: replace the marked section with the
/// command's output.)
#[test]
fn the_key_reference_is_generated_from_the_rows() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/reference.md")).unwrap();
    let start = "<!-- generated by `drivespace keys --markdown`: do not edit by hand -->\n";
    let end = "<!-- end of generated tables -->";
    let a = doc.find(start).expect("the generated section's start marker") + start.len();
    let b = doc[a..].find(end).expect("its end marker") + a;
    let generated = drivespace::keys::markdown();
    assert!(
        doc[a..b] == generated,
        "docs/reference.md's tables differ from `drivespace keys --markdown`; regenerate them"
    );
    // Every numeric key and every scalar metric is in it, once.
    for k in drivespace::model::registry::keys() {
        assert_eq!(generated.matches(&format!("| `{}` |", k.path)).count(), 1, "{}", k.path);
    }
    for r in drivespace::metrics::SCALAR_ROWS {
        assert_eq!(generated.matches(&format!("| `{}` |", r.name)).count(), 1, "{}", r.name);
    }
    // The command prints the same.
    let out = crate::common::bin().args(["keys", "--markdown"]).output().unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap(), generated);
}
