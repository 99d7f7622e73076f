//! Sharded scans through the binary: the merged outputs equal the unsharded ones (grid.csv,
//! grid.parquet, images, optima), for several shard counts and from the Slurm and
//! Kubernetes environment variables; a resubmitted shard is kept when it verifies and
//! redone when it does not; merge refuses an incomplete or mixed set, naming the part.

use std::path::{Path, PathBuf};

use crate::common::{bin, repo, tmp};

/// The 4-axis Mini at a size a test runs in a second (8 x 6 x 3 x 2 = 288 cells).
fn small_4d(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo("scans/mini-cooper-se-4d.toml")).unwrap();
    let text = text
        .replace("max = 16.0, points = 48 }", "max = 16.0, points = 8 }")
        .replace("max = 700.0, points = 48 }", "max = 700.0, points = 6 }")
        .replace("max = 1650.0, points = 8 }", "max = 1650.0, points = 3 }")
        .replace("max = 0.35, points = 6 }", "max = 0.35, points = 2 }");
    assert!(text.contains("points = 2 }"), "the 4-axis file's axes changed");
    std::fs::create_dir_all(dir).unwrap();
    let f = dir.join("small-4d.toml");
    std::fs::write(&f, text).unwrap();
    f
}

/// The binary without any scheduler variable of the test's own environment.
fn bin_clean() -> std::process::Command {
    let mut c = bin();
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "JOB_COMPLETION_INDEX",
        "DRIVESPACE_SHARDS",
    ] {
        c.env_remove(k);
    }
    c
}

fn run(args: &[&str], envs: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = bin_clean();
    c.args(args);
    for (k, v) in envs {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn summary_optima(dir: &Path) -> serde_json::Value {
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let mut out = serde_json::Map::new();
    for (k, v) in s["objectives"].as_object().unwrap() {
        out.insert(k.clone(), serde_json::json!([v["best_cell"], v["best"]["x"], v["best"]["objective"]]));
    }
    serde_json::Value::Object(out)
}

fn assert_same_outputs(a: &Path, b: &Path) {
    for f in [
        "grid.csv",
        "grid.parquet",
        "heatmap_j1_gear_ratio-max_torque_nm.png",
        "heatmap_j3_body_mass_kg-drag_coefficient.png",
    ] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f} differs");
    }
    assert_eq!(summary_optima(a), summary_optima(b), "optima differ");
}

#[test]
fn merged_shards_equal_the_unsharded_scan() {
    let d = tmp("shard-equal");
    let f = small_4d(&d);
    let f = f.to_str().unwrap();
    let whole = d.join("whole");
    let (rc, _, err) = run(&["scan", f, "--backend", "cpu", "--out", whole.to_str().unwrap()], &[]);
    assert_eq!(rc, 0, "{err}");
    // Parquet: the magic bytes, and the columns read back.
    let pq = std::fs::read(whole.join("grid.parquet")).unwrap();
    assert!(pq.starts_with(b"PAR1") && pq.ends_with(b"PAR1"));
    let (cols, _) = drivespace::columnar::read(&whole.join("grid.parquet")).unwrap();
    assert_eq!(cols[0].name, "cell");
    assert_eq!(cols[0].data.len(), 288);
    for n in [1usize, 3, 7] {
        let out = d.join(format!("sharded-{n}"));
        for i in 0..n {
            let (rc, _, err) = run(
                &["scan", f, "--backend", "cpu", "--shard", &format!("{i}/{n}"), "--out", out.to_str().unwrap()],
                &[],
            );
            assert_eq!(rc, 0, "{err}");
        }
        let (rc, _, err) = run(&["merge", out.to_str().unwrap()], &[]);
        assert_eq!(rc, 0, "{err}");
        assert_same_outputs(&out, &whole);
        // The parts stay (merge can run again), and merging again gives the same.
        assert!(out.join(format!("parts/part-0-of-{n}.parquet")).exists());
        let (rc, _, err) = run(&["merge", out.to_str().unwrap()], &[]);
        assert_eq!(rc, 0, "{err}");
        assert_same_outputs(&out, &whole);
    }
    // The shard from the environment: Slurm job arrays and Kubernetes Indexed Jobs.
    for (tag, envs) in [("slurm", vec![("SLURM_ARRAY_TASK_COUNT", "2")]), ("k8s", vec![("DRIVESPACE_SHARDS", "2")])] {
        let out = d.join(tag);
        for i in ["0", "1"] {
            let mut e = envs.clone();
            e.push(if tag == "slurm" { ("SLURM_ARRAY_TASK_ID", i) } else { ("JOB_COMPLETION_INDEX", i) });
            let (rc, stdout, err) = run(&["scan", f, "--backend", "cpu", "--out", out.to_str().unwrap()], &e);
            assert_eq!(rc, 0, "{err}");
            assert!(stdout.contains(&format!("shard {i} of 2")), "{stdout}");
        }
        let (rc, _, err) = run(&["merge", out.to_str().unwrap()], &[]);
        assert_eq!(rc, 0, "{err}");
        assert_same_outputs(&out, &whole);
    }
}

#[test]
fn a_resubmitted_shard_is_kept_or_redone() {
    let d = tmp("shard-resubmit");
    let f = small_4d(&d);
    let f = f.to_str().unwrap();
    let out = d.join("out");
    let o = out.to_str().unwrap();
    let (rc, first, err) = run(&["scan", f, "--backend", "cpu", "--shard", "1/3", "--out", o], &[]);
    assert_eq!(rc, 0, "{err}");
    assert!(first.contains("written"), "{first}");
    let part = out.join("parts/part-1-of-3.parquet");
    let before = std::fs::metadata(&part).unwrap().modified().unwrap();
    let (rc, again, _) = run(&["scan", f, "--backend", "cpu", "--shard", "1/3", "--out", o], &[]);
    assert_eq!(rc, 0);
    assert!(again.contains("already there and verifies"), "{again}");
    assert_eq!(std::fs::metadata(&part).unwrap().modified().unwrap(), before, "kept, not rewritten");
    // A damaged part is redone.
    let mut bytes = std::fs::read(&part).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0xff;
    std::fs::write(&part, &bytes).unwrap();
    let (rc, redo, _) = run(&["scan", f, "--backend", "cpu", "--shard", "1/3", "--out", o], &[]);
    assert_eq!(rc, 0);
    assert!(redo.contains("written"), "{redo}");
    // The same shard of a changed scan (another --set) is redone too.
    let (rc, changed, _) = run(
        &["scan", f, "--backend", "cpu", "--shard", "1/3", "--out", o, "--set", "vehicle.rotating_mass_kg=70"],
        &[],
    );
    assert_eq!(rc, 0);
    assert!(changed.contains("written"), "{changed}");
}

#[test]
fn merge_refuses_an_incomplete_or_mixed_set() {
    let d = tmp("shard-refuse");
    let f = small_4d(&d);
    let f = f.to_str().unwrap();
    let out = d.join("out");
    let o = out.to_str().unwrap();
    for i in 0..3 {
        let (rc, _, err) = run(&["scan", f, "--backend", "cpu", "--shard", &format!("{i}/3"), "--out", o], &[]);
        assert_eq!(rc, 0, "{err}");
    }
    let one_line = |err: &str, want: &str| {
        assert!(err.contains(want), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    };
    // Missing: a part and its manifest.
    std::fs::rename(out.join("parts/part-2-of-3.json"), d.join("saved.json")).unwrap();
    std::fs::rename(out.join("parts/part-2-of-3.parquet"), d.join("saved.parquet")).unwrap();
    let (rc, _, err) = run(&["merge", o], &[]);
    assert_eq!(rc, 2);
    one_line(&err, "part-2-of-3.parquet is missing");
    // A part of another scan.
    let (rc, _, _) = run(
        &["scan", f, "--backend", "cpu", "--shard", "2/3", "--out", o, "--set", "vehicle.rotating_mass_kg=70"],
        &[],
    );
    assert_eq!(rc, 0);
    let (rc, _, err) = run(&["merge", o], &[]);
    assert_eq!(rc, 2);
    one_line(&err, "part-2-of-3.parquet: belongs to another scan");
    // A part of another shard count.
    std::fs::rename(d.join("saved.json"), out.join("parts/part-2-of-3.json")).unwrap();
    std::fs::rename(d.join("saved.parquet"), out.join("parts/part-2-of-3.parquet")).unwrap();
    let (rc, _, _) = run(&["scan", f, "--backend", "cpu", "--shard", "0/2", "--out", o], &[]);
    assert_eq!(rc, 0);
    let (rc, _, err) = run(&["merge", o], &[]);
    assert_eq!(rc, 2);
    one_line(&err, "shards");
    std::fs::remove_file(out.join("parts/part-0-of-2.json")).unwrap();
    std::fs::remove_file(out.join("parts/part-0-of-2.parquet")).unwrap();
    // A damaged part.
    let p = out.join("parts/part-1-of-3.parquet");
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[10] ^= 1;
    std::fs::write(&p, &bytes).unwrap();
    let (rc, _, err) = run(&["merge", o], &[]);
    assert_eq!(rc, 2);
    one_line(&err, "part-1-of-3.parquet: does not match its manifest");
    // No parts at all; a bad --shard.
    let (rc, _, err) = run(&["merge", d.to_str().unwrap()], &[]);
    assert_eq!(rc, 2, "{err}");
    let (rc, _, err) = run(&["scan", f, "--shard", "3/3", "--out", o], &[]);
    assert_eq!(rc, 2);
    one_line(&err, "--shard 3/3");
}

#[test]
fn the_shipped_four_axis_scan_runs_sharded_and_unsharded_to_identical_results() {
    let d = tmp("shard-4d");
    let (whole, parts) = (d.join("whole"), d.join("parts"));
    let f = "scans/mini-cooper-se-4d.toml";
    let (rc, _, err) = run(&["scan", f, "--backend", "cpu", "--out", whole.to_str().unwrap()], &[]);
    assert_eq!(rc, 0, "{err}");
    for i in 0..2 {
        let (rc, _, err) =
            run(&["scan", f, "--backend", "cpu", "--shard", &format!("{i}/2"), "--out", parts.to_str().unwrap()], &[]);
        assert_eq!(rc, 0, "{err}");
    }
    let (rc, _, err) = run(&["merge", parts.to_str().unwrap()], &[]);
    assert_eq!(rc, 0, "{err}");
    assert_same_outputs(&parts, &whole);
    // Refinement over all four axes.
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(whole.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["objectives"]["j3"]["best"]["x"].as_object().unwrap().len(), 4, "{}", s["objectives"]["j3"]["best"]);
}

/// A complete 3-shard set of the small 4-axis scan in a fresh folder: (scan file, output).
fn three_parts(tag: &str, full: &[bool; 3]) -> (crate::common::TmpDir, PathBuf, PathBuf) {
    let d = tmp(tag);
    let f = small_4d(&d);
    let out = d.join("out");
    for (i, full) in full.iter().enumerate() {
        let sh = format!("{i}/3");
        let mut args = vec!["scan", f.to_str().unwrap(), "--backend", "cpu", "--shard", &sh, "--out"];
        args.push(out.to_str().unwrap());
        if *full {
            args.push("--full");
        }
        let (rc, _, err) = run(&args, &[]);
        assert_eq!(rc, 0, "{err}");
    }
    (d, f, out)
}

fn edit_manifest(out: &Path, stem: &str, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = out.join(format!("parts/{stem}.json"));
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    edit(&mut m);
    std::fs::write(&p, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
}

/// Exit 2 with one line naming `want`, never a panic, and no merged outputs.
fn merge_refused(out: &Path, want: &str) {
    let (rc, _, err) = run(&["merge", out.to_str().unwrap()], &[]);
    assert_eq!(rc, 2, "{want}: {err}");
    assert!(err.contains(want), "{want:?} in {err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.join("grid.csv").exists(), "{want}: outputs written");
}

/// Hardening of the shard and merge path, one regression per finding: a manifest cannot make
/// merge touch files outside `parts/`, overlapping or mislabelled parts and manifests that
/// disagree with the scan they carry are refused (exit 2, no panic), `--full` is part of a
/// part's identity, parts of another build do not merge, shards respect the output lock, the
/// lock file is never followed through a link, and the scan hash is unambiguous.
#[test]
fn merge_and_shards_refuse_what_would_corrupt_the_grid() {
    // A manifest pointing outside parts/ (a valid part placed there): refused, the files
    // there untouched.
    let (d, _, out) = three_parts("shard-harden-escape", &[false; 3]);
    let victim = d.join("victim");
    std::fs::create_dir_all(&victim).unwrap();
    std::fs::copy(out.join("parts/part-1-of-3.parquet"), victim.join("v.parquet")).unwrap();
    std::fs::copy(out.join("parts/part-1-of-3.json"), victim.join("v.json")).unwrap();
    let sizes = || {
        (
            std::fs::metadata(victim.join("v.parquet")).unwrap().len(),
            std::fs::metadata(victim.join("v.json")).unwrap().len(),
        )
    };
    let before = sizes();
    edit_manifest(&out, "part-1-of-3", |m| m["part_file"] = "../../victim/v.parquet".into());
    merge_refused(&out, "names the part");
    assert_eq!(sizes(), before, "files outside the folder changed");

    // A copy of a manifest under another name: an overlapping part.
    let (_d, _, out) = three_parts("shard-harden-overlap", &[false; 3]);
    std::fs::copy(out.join("parts/part-0-of-3.json"), out.join("parts/part-0-of-3.bak.json")).unwrap();
    merge_refused(&out, "part-0-of-3.bak.json: is not a part manifest name");

    // Manifests that would have panicked: a short hash, shard [0, 0], a shape that is not
    // the scan's, a scan text that is not the one hashed.
    let (_d, _, out) = three_parts("shard-harden-panics", &[false; 3]);
    edit_manifest(&out, "part-2-of-3", |m| m["scan_hash"] = "abc".into());
    merge_refused(&out, "has no SHA-256 scan_hash");
    let (_d, _, out) = three_parts("shard-harden-zero", &[false; 3]);
    edit_manifest(&out, "part-0-of-3", |m| m["shard"] = serde_json::json!([0, 0]));
    merge_refused(&out, "says it is shard [0, 0]");
    let (_d, _, out) = three_parts("shard-harden-shape", &[false; 3]);
    for i in 0..3 {
        edit_manifest(&out, &format!("part-{i}-of-3"), |m| m["shape"] = serde_json::json!([16, 6, 3]));
    }
    merge_refused(&out, "has grid shape [16, 6, 3]");
    let (_d, _, out) = three_parts("shard-harden-text", &[false; 3]);
    edit_manifest(&out, "part-1-of-3", |m| {
        let t = m["scan_text"].as_str().unwrap().replace("points = 8 }", "points = 9 }");
        m["scan_text"] = t.into();
    });
    merge_refused(&out, "does not hash to its scan_hash");

    // Parts run with and without --full do not merge; a --full resubmission redoes a part.
    let (_d, f, out) = three_parts("shard-harden-full", &[true, false, false]);
    merge_refused(&out, "was run without --full and part-0-of-3.parquet with --full");
    let (rc, redo, err) = run(
        &["scan", f.to_str().unwrap(), "--backend", "cpu", "--shard", "1/3", "--full", "--out", out.to_str().unwrap()],
        &[],
    );
    assert_eq!(rc, 0, "{err}");
    assert!(redo.contains("written"), "a --full resubmission kept a part run without it: {redo}");

    // A folder with parts but without the output marker: refused before any part is read.
    let (_d, _, out) = three_parts("shard-harden-marker", &[false; 3]);
    std::fs::remove_file(out.join(".drivespace-output")).unwrap();
    merge_refused(&out, "is not a drivespace output folder");

    // Parts of another build.
    let (_d, _, out) = three_parts("shard-harden-tool", &[false; 3]);
    edit_manifest(&out, "part-2-of-3", |m| m["tool"] = "drivespace 0.0.1".into());
    merge_refused(&out, "was written by drivespace 0.0.1");

    // A shard while a scan holds the folder: refused, and the scan's commit keeps its parts.
    let d = tmp("shard-harden-lock");
    let f = small_4d(&d);
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let lock = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(d.join(".out.lock")).unwrap();
    lock.try_lock().unwrap();
    let (rc, _, err) =
        run(&["scan", f.to_str().unwrap(), "--backend", "cpu", "--shard", "0/1", "--out", out.to_str().unwrap()], &[]);
    assert_eq!(rc, 2, "a shard ran while a scan held the folder: {err}");
    assert!(err.contains("another drivespace scan is writing"), "{err}");
    drop(lock);

    // A planted lock symlink is not followed (its target is not created).
    let d = tmp("shard-harden-link");
    let f = small_4d(&d);
    std::os::unix::fs::symlink(d.join("created-through-link"), d.join(".out.lock")).unwrap();
    let (rc, _, err) =
        run(&["scan", f.to_str().unwrap(), "--backend", "cpu", "--out", d.join("out").to_str().unwrap()], &[]);
    assert_eq!(rc, 2, "{err}");
    assert!(err.contains("symbolic link"), "{err}");
    assert!(!d.join("created-through-link").exists(), "the lock link was followed");

    // Two different scans whose text and --sets ran together would have hashed alike.
    use drivespace::scan::ScanSource;
    use drivespace::scan::shard::scan_hash;
    let a = ScanSource { path: "a".into(), text: "x\0--set\0y".into(), sets: vec![] };
    let b = ScanSource { path: "a".into(), text: "x".into(), sets: vec!["y".into()] };
    let scan = drivespace::scan::Scan::load(&repo("scans/mini-cooper-se.toml"), &[]).unwrap();
    assert_ne!(scan_hash(&a, &scan), scan_hash(&b, &scan));
}

/// A scan hashes what it reads from other files too: a cycle file changed between shards
/// makes parts of two scans (refused), and the manifests name the scan file absolutely, so
/// merge finds its cycle file from any working folder.
#[test]
fn parts_carry_the_files_their_scan_reads() {
    let d = tmp("shard-files");
    let f = small_4d(&d);
    let text = std::fs::read_to_string(&f).unwrap() + "\n[[cycles]]\nname = \"commute\"\nfile = \"commute.csv\"\n";
    std::fs::write(&f, text).unwrap();
    let trace = |v: f64| format!("time_s,speed_kmh\n0,0\n10,{v}\n20,{v}\n30,0\n");
    std::fs::write(d.join("commute.csv"), trace(50.0)).unwrap();
    let shard = |i: usize| {
        // Run from the scan's folder with relative paths, as a job script would.
        let mut c = bin_clean();
        c.current_dir(&d).args([
            "scan",
            "small-4d.toml",
            "--backend",
            "cpu",
            "--shard",
            &format!("{i}/3"),
            "--out",
            "out",
        ]);
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    shard(0);
    std::fs::write(d.join("commute.csv"), trace(60.0)).unwrap();
    shard(1);
    shard(2);
    let out = d.join("out");
    merge_refused(&out, "belongs to another scan");
    // Redo shard 0 with the trace as it is now: the set merges, from the repository folder.
    std::fs::remove_file(out.join("parts/part-0-of-3.json")).unwrap();
    shard(0);
    let (rc, _, err) = run(&["merge", out.to_str().unwrap()], &[]);
    assert_eq!(rc, 0, "{err}");
    assert!(out.join("grid.csv").is_file());
}
