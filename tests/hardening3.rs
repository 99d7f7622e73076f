//! Regression tests of the third hardening round: the new inputs (maps, OCV tables, the
//! battery and charger), the sharded scan and its merge, `fronts`, and `--set`. Each test
//! names the findings it covers; each failed on the build before the fix.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::{repo, tmp};
use crate::hardening::{input_error, run, run_within, s, stderr};

const MINI: &str = "scans/mini-cooper-se.toml";
const BATTERY: &str = "scans/mini-cooper-se-battery.toml";
/// A small grid so that scans finish quickly.
const SMALL: &str = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=8}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=6}]";

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", stderr(o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The repository's `scans/` copied into `dir` (the files a scan reads beside it too).
fn scans_in(dir: &Path) -> PathBuf {
    let to = dir.join("scans");
    for sub in ["", "maps", "batteries", "cars"] {
        std::fs::create_dir_all(to.join(sub)).unwrap();
        for e in std::fs::read_dir(repo("scans").join(sub)).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_file() {
                std::fs::copy(e.path(), to.join(sub).join(e.file_name())).unwrap();
            }
        }
    }
    to
}

/// A shard of `file` into `out` (CPU backend), with `sets`.
fn shard(file: &Path, i: usize, n: usize, out: &Path, sets: &[&str]) -> Output {
    let spec = format!("{i}/{n}");
    let mut args = vec!["scan", s(file), "--backend", "cpu", "--shard", &spec, "--out", s(out)];
    for x in sets {
        args.extend(["--set", x]);
    }
    run(&args)
}

/// Findings 1 and 2: every file a scan reads is in its hash by one rule — the OCV table and
/// motor 1's efficiency map (which were not), as well as motor 0's map and the cycles. An
/// edited file between shards makes the parts two scans (merge refuses), and a shard rerun
/// after the edit is redone, not "kept".
#[test]
fn every_file_a_scan_reads_is_in_its_hash() {
    use drivespace::scan::Scan;
    let d = tmp("h3-hash");
    let scans = scans_in(&d);
    // The Mini with an OCV table, on a small grid.
    let battery = scans.join("mini-cooper-se-battery.toml");
    let small_battery = "scan.axes=[{path=\"battery.internal_resistance_ohm\", min=0.05, max=0.2, points=3}, {path=\"motor.max_torque_nm\", min=200.0, max=400.0, points=3}]";
    // The AWD car with a map on motor 1 only.
    let awd = scans.join("awd-map.toml");
    let text = std::fs::read_to_string(scans.join("awd-split.toml")).unwrap();
    let text = text.replacen(
        "max_speed_rpm = 18000.0\n\n[couplings]",
        "max_speed_rpm = 18000.0\nefficiency_map.file = \"maps/rear.csv\"\n\n[couplings]",
        1,
    );
    std::fs::copy(scans.join("maps/mini-loss-model.csv"), scans.join("maps/rear.csv")).unwrap();
    std::fs::write(&awd, text).unwrap();
    let small_awd = "scan.axes=[{path=\"motors[0].gear_ratio\", min=6.0, max=12.0, points=3}, {path=\"motors[1].gear_ratio\", min=6.0, max=12.0, points=3}, {path=\"motors[0].max_torque_nm\", min=200.0, max=300.0, points=2}, {path=\"motors[1].max_torque_nm\", min=300.0, max=500.0, points=2}]";
    // The library: the scan lists what it read, beside its own file.
    let sets = vec![small_awd.to_string()];
    let a = Scan::load(&awd, &sets).unwrap();
    assert_eq!(a.files_read.len(), 1, "{:?}", a.files_read);
    assert!(a.files_read[0].path.ends_with("maps/rear.csv"));
    let b = Scan::load(&battery, &[small_battery.to_string()]).unwrap();
    assert!(b.files_read.iter().any(|f| f.path.ends_with("batteries/nmc-96s.csv")), "{:?}", b.files_read);

    for (file, edited, sets) in [
        (&battery, scans.join("batteries/nmc-96s.csv"), vec![small_battery]),
        (&awd, scans.join("maps/rear.csv"), vec![small_awd]),
    ] {
        let out = d.join(format!("out-{}", file.file_stem().unwrap().to_string_lossy()));
        ok(&shard(file, 0, 2, &out, &sets));
        // One number of the file's last row, changed within its range.
        let text = std::fs::read_to_string(&edited).unwrap();
        let last = text.lines().last().unwrap().to_string();
        let (head, x) = last.rsplit_once(',').unwrap();
        let x: f64 = x.parse().unwrap();
        std::fs::write(&edited, text.replace(&last, &format!("{head},{}", x * 1.01))).unwrap();
        ok(&shard(file, 1, 2, &out, &sets));
        input_error(&run(&["merge", s(&out)]), "belongs to another scan");
        // Shard 0 again: its part is of the scan before the edit, so it is redone.
        let again = ok(&shard(file, 0, 2, &out, &sets));
        assert!(again.contains("written") && !again.contains("kept"), "{again}");
        ok(&run(&["merge", s(&out)]));
    }
}

/// Findings 3, 4 and 10: inputs inside their old ranges that gave non-finite or nonsense
/// metrics are refused, naming the file, the row or key and the value — on every backend,
/// since no accepted input reaches outside f32's range.
#[test]
fn values_that_would_make_a_metric_non_finite_are_refused() {
    let d = tmp("h3-bounds");
    let scans = scans_in(&d);
    let map_scan = |map: &str| {
        let text = std::fs::read_to_string(scans.join("mini-cooper-se-range.toml")).unwrap();
        let f = scans.join(format!("with-{map}.toml"));
        let text =
            text.replacen("[couplings]", &format!("[motor.efficiency_map]\nfile = \"maps/{map}\"\n\n[couplings]"), 1);
        assert!(text.contains("efficiency_map"), "the range scan has a [couplings] section");
        std::fs::write(&f, text).unwrap();
        f
    };
    let map = std::fs::read_to_string(scans.join("maps/mini-loss-model.csv")).unwrap();
    let rows: Vec<&str> = map.lines().filter(|l| !l.starts_with('#') && !l.is_empty()).collect();
    // The same map as efficiencies (a point where the motor turns with torque set to 5e-324).
    let mut eta = vec!["speed_rpm,torque_nm,efficiency".to_string()];
    for r in &rows[1..] {
        let v: Vec<f64> = r.split(',').map(|x| x.parse().unwrap()).collect();
        let p = (v[0] * std::f64::consts::PI / 30.0 * v[1]).abs();
        let e = if p == 0.0 {
            0.9
        } else if v[1] > 0.0 {
            p / (p + v[2])
        } else {
            (1.0 - v[2] / p).max(0.05)
        };
        eta.push(format!("{},{},{}", v[0], v[1], e.clamp(0.05, 1.0)));
    }
    // A point where the motor turns with torque (speed and torque above 0).
    let k = eta
        .iter()
        .skip(1)
        .position(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            v[0] > 0.0 && v[1] > 0.0
        })
        .unwrap()
        + 1;
    let (w, m) = {
        let v: Vec<&str> = eta[k].split(',').collect();
        (v[0].to_string(), v[1].to_string())
    };
    let mut tiny = eta.clone();
    tiny[k] = format!("{w},{m},5e-324");
    std::fs::write(scans.join("maps/tiny.csv"), tiny.join("\n")).unwrap();
    let mut huge: Vec<String> = map.lines().map(str::to_string).collect();
    let j = huge.iter().rposition(|l| !l.starts_with('#')).unwrap();
    let (head, _) = huge[j].rsplit_once(',').map(|(a, b)| (a.to_string(), b.to_string())).unwrap();
    for (name, loss) in [("huge.csv", "1e308"), ("f32.csv", "1e39"), ("mw.csv", "5e8")] {
        huge[j] = format!("{head},{loss}");
        std::fs::write(scans.join("maps").join(name), huge.join("\n")).unwrap();
    }
    input_error(&run(&["validate", s(&map_scan("tiny.csv"))]), "tiny.csv: motor.efficiency_map.file: line");
    input_error(&run(&["validate", s(&map_scan("huge.csv"))]), "loss_w = 1e308: is out of scale");
    // Beyond f32 (was negative consumption on the GPU): refused before any backend runs,
    // and before the output folder is made.
    let f32_map = map_scan("f32.csv");
    for backend in ["cpu", "cpu-f32", "gpu"] {
        let out = d.join(format!("out-{backend}"));
        input_error(
            &run(&["scan", s(&f32_map), "--backend", backend, "--set", SMALL, "--out", s(&out)]),
            "loss_w = 1e39",
        );
        assert!(!out.exists());
    }
    // Within the input scale but no motor's loss (500 MW at one point of a 108 kW motor).
    input_error(&run(&["validate", s(&map_scan("mw.csv"))]), "beyond 2 x the motor's rated power");

    // The OCV table, the charger and the battery.
    let ocv = std::fs::read_to_string(scans.join("batteries/nmc-96s.csv")).unwrap();
    let mut lines: Vec<String> = ocv.lines().map(str::to_string).collect();
    let j = lines.iter().rposition(|l| !l.starts_with('#')).unwrap();
    let soc = lines[j].split(',').next().unwrap().to_string();
    lines[j] = format!("{soc},1e308");
    std::fs::write(scans.join("batteries/nmc-96s.csv"), lines.join("\n")).unwrap();
    input_error(
        &run(&["validate", s(&scans.join("mini-cooper-se-battery.toml"))]),
        "voltage_v = 1e308: is out of scale",
    );
    for (set, needle) in [
        ("charger.efficiency=5e-324", "charger.efficiency = 5e-324: must be in (0, 1]"),
        ("battery.usable_kwh=1e-320", "battery.usable_kwh = 1e-320: must be at least 1e-9"),
        ("battery.aux_power_w=1e300", "battery.aux_power_w = 1e300: is out of scale"),
        // Errors print huge numbers in exponent form, not as 300 digits.
        ("vehicle.shift_time_s=1e300", "= 1e300"),
        ("simulation.dt_s=-1e300", "simulation.dt_s = -1e300: must be > 0"),
        (
            "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=1e300, points=3}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=3}]",
            "vehicle.gear_ratio = 1e300",
        ),
    ] {
        input_error(&run(&["validate", BATTERY, "--set", set]), needle);
    }
    // What is accepted gives finite metrics: the summary of a small scan has no inf or NaN.
    let out = d.join("out");
    ok(&run(&[
        "scan",
        "scans/mini-cooper-se-range.toml",
        "--backend",
        "cpu",
        "--set",
        SMALL,
        "--set",
        "charger.efficiency=1e-9",
        "--out",
        s(&out),
    ]));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(!summary.contains("\"inf\"") && !summary.contains("NaN"), "{summary}");
}

/// Finding 5: an efficiency map with an OCV table and an internal resistance, but no
/// nominal voltage, is valid (the map's reference motor was resolved before the OCV table
/// was loaded).
#[test]
fn a_map_beside_an_ocv_table_needs_no_nominal_voltage() {
    let d = tmp("h3-map-ocv");
    let scans = scans_in(&d);
    let text = std::fs::read_to_string(scans.join("mini-cooper-se-battery.toml")).unwrap();
    assert!(!text.contains("nominal_voltage_v") && text.contains("internal_resistance_ohm"));
    let f = scans.join("map-ocv.toml");
    std::fs::write(
        &f,
        text.replacen("[couplings]", "[motor.efficiency_map]\nfile = \"maps/mini-loss-model.csv\"\n\n[couplings]", 1),
    )
    .unwrap();
    ok(&run(&["validate", s(&f)]));
    let sim = ok(&run(&["simulate", s(&f), "--json"]));
    assert!(sim.contains("wltc3b_wh_per_km"), "{sim}");
}

/// A three-shard set of the Mini on a small grid in `out`.
fn three_shards(out: &Path, sets: &[&str]) {
    let mini = repo(MINI);
    for i in 0..3 {
        ok(&shard(&mini, i, 3, out, sets));
    }
}

/// A test's folder with a three-shard set of the small Mini grid in its `out/`.
fn shards_in(tag: &str) -> (crate::common::TmpDir, PathBuf) {
    let d = tmp(tag);
    let out = d.join("out");
    three_shards(&out, &[SMALL]);
    (d, out)
}

/// Edit a manifest's JSON in place.
fn edit_manifest(out: &Path, stem: &str, f: impl Fn(&mut serde_json::Value)) {
    let p = out.join("parts").join(format!("{stem}.json"));
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

/// The SHA-256 of a file, as a manifest records it.
fn sha256(p: &Path) -> String {
    drivespace::io::sha256_hex(&std::fs::read(p).unwrap())
}

/// Findings 6, 15 and 21: a part's rows are checked against its manifest's range (more
/// rows panicked, fewer published a short grid); the backend's precision and `full_run` are
/// part of a part's identity, carried by the part file itself under its hash.
#[test]
fn a_part_is_what_its_manifest_says() {
    let (d, out) = shards_in("h3-parts");
    // A part of the same scan on a larger grid, its hash re-recorded: more rows.
    let other = d.join("other");
    let bigger = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=10}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=6}]";
    let smaller = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=5}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=6}]";
    for (axes, what) in [(bigger, "holds 20 rows"), (smaller, "holds 10 rows")] {
        let _ = std::fs::remove_dir_all(&other);
        ok(&shard(&repo(MINI), 1, 3, &other, &[axes]));
        let saved = std::fs::read(out.join("parts/part-1-of-3.parquet")).unwrap();
        std::fs::copy(other.join("parts/part-1-of-3.parquet"), out.join("parts/part-1-of-3.parquet")).unwrap();
        let h = sha256(&out.join("parts/part-1-of-3.parquet"));
        let before = std::fs::read(out.join("parts/part-1-of-3.json")).unwrap();
        edit_manifest(&out, "part-1-of-3", |m| m["part_sha256"] = h.clone().into());
        input_error(&run(&["merge", s(&out)]), what);
        assert!(!out.join("grid.parquet").exists(), "no grid published");
        std::fs::write(out.join("parts/part-1-of-3.parquet"), saved).unwrap();
        std::fs::write(out.join("parts/part-1-of-3.json"), before).unwrap();
    }
    // Every manifest edited to `full_run = true`: the parts say otherwise.
    for i in 0..3 {
        edit_manifest(&out, &format!("part-{i}-of-3"), |m| m["full_run"] = true.into());
    }
    input_error(&run(&["merge", s(&out)]), "the manifest was edited");
    let _ = std::fs::remove_dir_all(&out);
    // A cpu-f32 part among cpu parts: refused, naming the precision.
    three_shards(&out, &[SMALL]);
    std::fs::remove_file(out.join("parts/part-2-of-3.json")).unwrap();
    ok(&run(&["scan", MINI, "--backend", "cpu-f32", "--shard", "2/3", "--out", s(&out), "--set", SMALL]));
    input_error(&run(&["merge", s(&out)]), "was computed in f32");
    // A resubmission on another precision redoes the part (it is not "kept").
    let again = ok(&run(&["scan", MINI, "--backend", "cpu", "--shard", "2/3", "--out", s(&out), "--set", SMALL]));
    assert!(again.contains("written"), "{again}");
    ok(&run(&["merge", s(&out)]));
}

/// Finding 11 (and the fuzz of the part footer): a part whose footer or pages are damaged,
/// with its hash re-recorded, is an input error naming the part — never a panic inside the
/// Parquet reader.
#[test]
fn damaged_part_footers_are_input_errors() {
    let (_d, out) = shards_in("h3-footer");
    let part = out.join("parts/part-0-of-3.parquet");
    let good = std::fs::read(&part).unwrap();
    let manifest = std::fs::read(out.join("parts/part-0-of-3.json")).unwrap();
    // Deterministic mutations of the footer (the last 2 KiB) and of a few page bytes.
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let cases = std::env::var("DRIVESPACE_FOOTER_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(60);
    let mut refused = 0;
    for _ in 0..cases {
        let mut bytes = good.clone();
        let n = bytes.len();
        for _ in 0..1 + next() % 4 {
            let at = if next() % 4 == 0 { (next() as usize) % n } else { n - 1 - (next() as usize) % 2048.min(n - 1) };
            bytes[at] = next() as u8;
        }
        std::fs::write(&part, &bytes).unwrap();
        std::fs::write(out.join("parts/part-0-of-3.json"), &manifest).unwrap();
        let h = drivespace::io::sha256_hex(&bytes);
        edit_manifest(&out, "part-0-of-3", |m| m["part_sha256"] = h.clone().into());
        let o = run_within(&["merge", s(&out)], 60);
        let e = stderr(&o);
        assert!(!e.contains("panicked") && !e.contains("RUST_BACKTRACE"), "a damaged footer panicked: {e}");
        match o.status.code() {
            Some(0) => {}
            Some(2) => {
                assert!(e.contains("part-0-of-3.parquet"), "names the part: {e}");
                refused += 1;
            }
            c => panic!("exit {c:?}: {e}"),
        }
    }
    assert!(refused > cases / 4, "most damaged footers are refused ({refused} of {cases})");
}

/// Findings 7, 16 and the `--subject-to` path: `fronts` reads only regular files (a FIFO or
/// a link to /dev/zero never hangs), refuses non-finite points, and names only files inside
/// the folders it is given.
#[test]
fn fronts_reads_regular_files_and_finite_points() {
    let d = tmp("h3-fronts");
    let out = d.join("out");
    ok(&run(&[
        "scan",
        MINI,
        "--backend",
        "cpu",
        "--set",
        SMALL,
        "--set",
        "scan.pareto=[[\"t100_s\", \"vmax_m_s\"]]",
        "--out",
        s(&out),
    ]));
    let csv = out.join("pareto_t100_s_vmax_m_s.csv");
    assert!(csv.is_file());
    let good = std::fs::read_to_string(&csv).unwrap();
    let plot = d.join("fronts.png");
    ok(&run(&["fronts", s(&out), "--pair", "t100_s,vmax_m_s", "--out", s(&plot)]));
    // Non-finite points.
    let header = good.lines().next().unwrap();
    let cols = header.split(',').count();
    let t = header.split(',').position(|c| c == "t100_s").unwrap();
    for bad in ["inf", "NaN"] {
        let mut row = vec!["1".to_string(); cols];
        row[t] = bad.to_string();
        std::fs::write(&csv, format!("{good}{}\n", row.join(","))).unwrap();
        input_error(&run(&["fronts", s(&out), "--pair", "t100_s,vmax_m_s", "--out", s(&plot)]), "not a finite number");
    }
    // A FIFO as the front, and summary.json linking to /dev/zero.
    std::fs::remove_file(&csv).unwrap();
    let fifo = std::process::Command::new("mkfifo").arg(&csv).status().unwrap();
    assert!(fifo.success());
    input_error(
        &run_within(&["fronts", s(&out), "--pair", "t100_s,vmax_m_s", "--out", s(&plot)], 20),
        "not a regular file",
    );
    std::fs::remove_file(&csv).unwrap();
    std::fs::write(&csv, &good).unwrap();
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", out.join("summary.json")).unwrap();
    let o = run_within(&["fronts", s(&out), "--pair", "t100_s,vmax_m_s", "--out", s(&plot)], 20);
    ok(&o);
    // --subject-to and --pair are names: no path leaves the folder.
    for (flag, v) in [("--subject-to", "/../../x"), ("--pair", "t100_s,../../vmax")] {
        let mut args = vec!["fronts", s(&out), "--out", s(&plot)];
        if flag == "--pair" {
            args.extend(["--pair", v]);
        } else {
            args.extend(["--pair", "t100_s,vmax_m_s", flag, v]);
        }
        input_error(&run(&args), "ASCII letters, digits and _");
    }
    assert!(!d.join("x").exists() && !Path::new("/x.csv").exists());
}

/// Finding 8: a scan and a merge replace only the names their set wrote, by exact name
/// and kind: a user's file or folder beside them, in the folder or in `parts/`, makes the
/// run refuse, and is never removed.
#[test]
fn user_files_beside_the_outputs_are_never_removed() {
    let d = tmp("h3-foreign");
    let out = d.join("out");
    ok(&run(&["scan", MINI, "--backend", "cpu", "--set", SMALL, "--out", s(&out)]));
    let marker = std::fs::read_to_string(out.join(".drivespace-output")).unwrap();
    assert!(marker.contains("file summary.json") && marker.contains("file heatmap_j3.png"), "{marker}");
    let again = || run(&["scan", MINI, "--backend", "cpu", "--set", SMALL, "--out", s(&out)]);
    // A folder named like an image, a file named like a front.
    std::fs::create_dir(out.join("heatmap_mine.png")).unwrap();
    std::fs::write(out.join("heatmap_mine.png/notes.txt"), "mine").unwrap();
    input_error(&again(), "heatmap_mine.png");
    std::fs::remove_dir_all(out.join("heatmap_mine.png")).unwrap();
    std::fs::write(out.join("pareto_notes.csv"), "mine").unwrap();
    input_error(&again(), "pareto_notes.csv");
    std::fs::remove_file(out.join("pareto_notes.csv")).unwrap();
    // A file the set wrote, replaced by a folder of the same name.
    std::fs::remove_file(out.join("report.md")).unwrap();
    std::fs::create_dir(out.join("report.md")).unwrap();
    input_error(&again(), "report.md");
    std::fs::remove_dir(out.join("report.md")).unwrap();
    ok(&again());

    // Inside parts/: a note and an old run's folder stop a merge (and a scan).
    let shards = d.join("shards");
    three_shards(&shards, &[SMALL]);
    std::fs::write(shards.join("parts/NOTES.txt"), "mine").unwrap();
    input_error(&run(&["merge", s(&shards)]), "parts/NOTES.txt");
    std::fs::remove_file(shards.join("parts/NOTES.txt")).unwrap();
    std::fs::create_dir(shards.join("parts/old-run")).unwrap();
    input_error(&run(&["merge", s(&shards)]), "parts/old-run");
    assert!(shards.join("parts/old-run").is_dir());
    std::fs::remove_dir(shards.join("parts/old-run")).unwrap();
    ok(&run(&["merge", s(&shards)]));
    // A shard of another scan into the merged folder is refused at the shard (it would
    // have replaced the published set's part of the same number).
    let o = shard(&repo(MINI), 1, 3, &shards, &[SMALL, "vehicle.rotating_mass_kg=70"]);
    input_error(&o, "is a part of another scan");
    ok(&run(&["merge", s(&shards)]));
}

/// Finding 12 and the symlinked `parts/`: a resubmitted shard whose manifest, or whose part
/// beside a matching manifest, is a FIFO does not hang; a `parts/` that links out of the
/// output folder is refused by the shard and by the merge.
#[test]
fn shards_read_regular_files_inside_the_folder() {
    let (d, out) = shards_in("h3-fifo");
    let mini = repo(MINI);
    let spec = ["--set", SMALL];
    let shard_args = |i: &str| -> Vec<String> {
        ["scan", s(&mini), "--backend", "cpu", "--shard", i, "--out", s(&out), spec[0], spec[1]]
            .map(str::to_string)
            .to_vec()
    };
    let within = |args: Vec<String>| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        run_within(&a, 60)
    };
    // The part beside its matching manifest is a FIFO, then the manifest is: refused at
    // once, naming it; once it is removed, the shard runs.
    for (name, spec) in [("part-0-of-3.parquet", "0/3"), ("part-1-of-3.json", "1/3")] {
        let p = out.join("parts").join(name);
        std::fs::remove_file(&p).unwrap();
        assert!(std::process::Command::new("mkfifo").arg(&p).status().unwrap().success());
        input_error(&within(shard_args(spec)), "is not a regular file");
        std::fs::remove_file(&p).unwrap();
        let text = ok(&within(shard_args(spec)));
        assert!(text.contains("written"), "{text}");
        assert!(std::fs::symlink_metadata(&p).unwrap().is_file());
    }
    ok(&run(&["merge", s(&out)]));
    // parts/ as a link to a folder outside.
    let elsewhere = d.join("elsewhere");
    let linked = d.join("linked");
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::create_dir_all(&linked).unwrap();
    std::os::unix::fs::symlink(&elsewhere, linked.join("parts")).unwrap();
    std::fs::write(
        linked.join(".drivespace-output"),
        "drivespace scan output: the next scan into this folder replaces it whole\n",
    )
    .unwrap();
    let spec = "0/3";
    input_error(
        &run(&["scan", s(&mini), "--backend", "cpu", "--shard", spec, "--out", s(&linked), "--set", SMALL]),
        "not a folder",
    );
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0, "nothing written through the link");
    input_error(&run(&["merge", s(&linked)]), "not a folder");
}

/// Finding 13: report.md passes neither the tyre text nor the OCV file's name through as
/// markup, and a tyre is a tyre size (a service description of at most three short words).
#[test]
fn report_md_escapes_tyre_and_file_names() {
    let d = tmp("h3-report");
    let scans = scans_in(&d);
    input_error(
        &run(&["validate", MINI, "--set", "vehicle.tyre=\"205/60R16 <img src=x onerror=alert(1)>\""]),
        "vehicle.tyre",
    );
    ok(&run(&["validate", MINI, "--set", "vehicle.tyre=\"205/60R16 92V XL\""]));
    std::fs::copy(scans.join("batteries/nmc-96s.csv"), scans.join("batteries/<em>x.csv")).unwrap();
    let f = scans.join("battery-named.toml");
    let text = std::fs::read_to_string(scans.join("mini-cooper-se-battery.toml")).unwrap();
    std::fs::write(&f, text.replace("batteries/nmc-96s.csv", "batteries/<em>x.csv")).unwrap();
    let out = d.join("out");
    ok(&run(&[
        "scan",
        s(&f),
        "--backend",
        "cpu",
        "--set",
        "scan.axes=[{path=\"motor.max_torque_nm\", min=200.0, max=400.0, points=3}, {path=\"battery.internal_resistance_ohm\", min=0.05, max=0.2, points=3}]",
        "--out",
        s(&out),
    ]));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!md.contains("<em>"), "raw HTML in report.md");
    assert!(md.contains("&lt;em&gt;x.csv"), "the file name is kept as text");
}

/// Findings 14 and 18 and the compare split: `--set motors=...` replaces the motors (or
/// one entry) and is checked as a file's `[[motors]]`; a value that is not TOML is an error,
/// not a string.
#[test]
fn set_takes_the_motors_and_only_toml_values() {
    let awd = "scans/awd-split.toml";
    input_error(&run(&["validate", awd, "--set", "motors=5"]), "expected an array of tables");
    input_error(&run(&["validate", awd, "--set", "motors=[]"]), "0 entries");
    let rear = "{axle=\"rear\", kind=\"pmsm\", gear_ratio=9.0, max_torque_nm=300.0, base_speed_rad_s=500.0, max_speed_rpm=16000.0}";
    let front = "{axle=\"front\", kind=\"pmsm\", gear_ratio=9.0, max_torque_nm=200.0, base_speed_rad_s=500.0, max_speed_rpm=16000.0}";
    // One entry whole: the rear motor's peak torque is the new one.
    let out = ok(&run(&["simulate", awd, "--json", "--set", &format!("motors[1]={rear}")]));
    let base = ok(&run(&["simulate", awd, "--json"]));
    assert_ne!(out, base, "motors[1] was replaced");
    // Both, as a list: the same as writing them in the file.
    let both = ok(&run(&["simulate", awd, "--json", "--set", &format!("motors=[{front}, {rear}]")]));
    assert_ne!(both, base);
    input_error(&run(&["validate", awd, "--set", "motors[3]={axle=\"rear\"}"]), "no entry 3");
    input_error(&run(&["validate", awd, "--set", "motors[0]=5"]), "expected a table");
    input_error(&run(&["compare", awd, "--variant", "motors=[]"]), "0 entries");
    // Not TOML: an unterminated string, a bracket, a space.
    for bad in [
        "description=\"unterminated",
        "description=[1,",
        "description=a b",
        "vehicle.body_mass_kg=99999999999999999999",
    ] {
        input_error(&run(&["validate", MINI, "--set", bad]), "is not a TOML value");
    }
    // A bare word is still a string, and a tyre size still works bare.
    ok(&run(&["validate", MINI, "--set", "vehicle.tyre=205/60R16"]));
    // compare: an escaped quote does not end the string.
    let o = ok(&run(&["compare", MINI, "--variant", "description=\"a\\\";b\""]));
    assert!(o.contains("2 variants") || o.contains("variants"), "{o}");
}

/// Finding 9: under an address-space limit (`prlimit --as`, as `ulimit -v` or a batch job's
/// limit) a scan, a shard, a merge and `validate` either run (smaller chunks where the
/// default ones do not fit) or refuse before any work with exit 2 — never an abort (134),
/// a failed thread (101) or a segfault (139). (Below about 20 MB the kernel or the dynamic
/// loader cannot map the program and its libraries at all — SIGSEGV at exec, or exit 127 —
/// before any of its code runs.)
#[test]
fn memory_limits_give_a_run_or_a_refusal_before_work() {
    let Some(exe) = crate::common::prlimit_exe() else { return };
    let limited = |mb: u64, args: &[&str]| {
        std::process::Command::new("prlimit")
            .arg(format!("--as={}", mb * 1_000_000))
            .arg(&exe)
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap()
    };
    let d = tmp("h3-rlimit");
    let axes = |n: usize| {
        format!(
            "scan.axes=[{{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points={n}}}, {{path=\"motor.max_torque_nm\", min=150.0, max=700.0, points={n}}}]"
        )
    };
    let (mid, big) = (axes(300), axes(1000));
    let mut ran = 0;
    for (mb, grid) in [(24, &mid), (60, &mid), (150, &mid), (250, &mid), (400, &mid), (250, &big), (400, &big)] {
        let out = d.join(format!("out-{mb}-{}", grid.len()));
        let o = limited(mb, &["scan", MINI, "--backend", "cpu", "--set", grid, "--out", s(&out)]);
        match o.status.code() {
            Some(0) => {
                assert!(out.join("summary.json").is_file());
                ran += 1;
            }
            Some(2) => {
                input_error(&o, "");
                assert!(!out.exists(), "{mb} MB: refused after the work began");
            }
            c => panic!("{mb} MB: exit {c:?}: {}", stderr(&o)),
        }
    }
    assert!(ran >= 2, "the 300 x 300 scan fits in 150 MB with smaller chunks");
    // validate, a shard and a merge.
    for mb in [24, 40, 120] {
        let o = limited(mb, &["validate", MINI]);
        assert!(matches!(o.status.code(), Some(0 | 2)), "{mb} MB: {:?} {}", o.status, stderr(&o));
    }
    let shards = d.join("shards");
    for i in 0..3 {
        let spec = format!("{i}/3");
        let o = limited(130, &["scan", MINI, "--backend", "cpu", "--set", &mid, "--shard", &spec, "--out", s(&shards)]);
        assert_eq!(o.status.code(), Some(0), "a shard fits in 130 MB: {}", stderr(&o));
    }
    for mb in [60, 130, 400] {
        let o = limited(mb, &["merge", s(&shards)]);
        match o.status.code() {
            Some(0) => assert!(shards.join("grid.parquet").is_file()),
            Some(2) => assert!(!shards.join("grid.parquet").exists(), "{mb} MB: refused after the work began"),
            c => panic!("merge at {mb} MB: exit {c:?}: {}", stderr(&o)),
        }
    }
    assert!(shards.join("grid.parquet").is_file(), "the merge runs in 400 MB");
}

/// One CSV reader and one header rule for every table file: a map, an OCV table and a
/// torque table written as a spreadsheet exports them (`Speed (rpm)`, semicolons with
/// decimal commas, tabs) read as their canonical forms do.
#[test]
fn every_table_file_takes_the_spreadsheet_forms() {
    use drivespace::model::battery::OcvTable;
    use drivespace::model::lossmap::parse_map_csv;
    use drivespace::model::params::parse_table_csv;
    let map = std::fs::read_to_string(repo("scans/maps/mini-loss-model.csv")).unwrap();
    let canonical = parse_map_csv(&map).unwrap();
    let rows: Vec<&str> = map.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()).skip(1).collect();
    let semicolons = std::iter::once("Speed (rpm);Torque [Nm];Loss (W)".to_string())
        .chain(rows.iter().map(|r| r.replace(',', ";").replace('.', ",")))
        .collect::<Vec<_>>()
        .join("\r\n");
    let tabs = std::iter::once("SPEED_RPM\tTORQUE_NM\tLOSS_W".to_string())
        .chain(rows.iter().map(|r| r.replace(',', "\t")))
        .collect::<Vec<_>>()
        .join("\n");
    for text in [&semicolons, &tabs] {
        let m = parse_map_csv(text).unwrap();
        assert_eq!(
            (m.speeds_rad_s.clone(), m.torques_nm.clone(), m.loss_w.clone()),
            (canonical.speeds_rad_s.clone(), canonical.torques_nm.clone(), canonical.loss_w.clone())
        );
    }
    let ocv = OcvTable::parse_csv("soc,voltage_v\n0,300\n0.5,350\n1,400\n").unwrap();
    for text in [
        "SOC (%);Voltage [V]\n0;300\n50;350\n100;400\n",
        "Soc\tVoltage (V)\n0\t300\n0,5\t350\n1\t400\n".replace("0,5", "0.5").as_str(),
    ] {
        assert_eq!(OcvTable::parse_csv(text).unwrap(), ocv, "{text}");
    }
    let table = parse_table_csv("w_rad_s,torque_nm\n0,300\n400,290\n1200,95\n").unwrap();
    assert_eq!(parse_table_csv("W (rad/s);Torque (Nm)\n0;300\n400;290\n1200;95\n").unwrap(), table);
    // A map's header still names what it expects, and its forms.
    let e = parse_map_csv("speed,torque,loss\n0,0,0\n").unwrap_err().to_string();
    assert!(e.contains("speed_rpm") && e.contains("Speed (rpm)"), "{e}");
}
