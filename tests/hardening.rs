//! Regression tests for hostile and careless input: each reproducer of the hardening report,
//! run against the built binary (or the library where the binary cannot reach it).

use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common::{bin, repo, tmp};

const MINI: &str = "scans/mini-cooper-se.toml";
/// A small grid so that scans finish quickly.
const SMALL: &str = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=12}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=10}]";

pub(crate) fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run drivespace")
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit 2 with a one-line error that contains `needle`, and no panic.
pub(crate) fn input_error(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code; stderr: {e}");
    assert!(!e.contains("panicked"), "{e}");
    let errors: Vec<&str> = e.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "one error line: {e}");
    assert_eq!(e.lines().filter(|l| !l.contains("XDG_RUNTIME_DIR")).count(), 1, "one line: {e}");
    assert!(errors[0].contains(needle), "{needle:?} not in {e}");
}

/// The Mini file with `edit` applied to its text, written into `dir`.
fn mini_edited(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo(MINI)).unwrap();
    let p = dir.join("edited.toml");
    std::fs::write(&p, edit(text)).unwrap();
    p
}

pub(crate) fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn names_that_would_escape_or_break_outputs_are_refused() {
    let d = tmp("hard-names");
    let out = d.join("out");
    // Path traversal through an objective name: refused before anything is written.
    let victim = std::env::temp_dir().join(format!("drivespace-pwn-{}", std::process::id()));
    let name = format!("x/../../../../{}", victim.display());
    let f = mini_edited(&d, |t| t.replace("[objectives.j3]", &format!("[objectives.\"{name}\"]")));
    let o = run(&["scan", s(&f), "--backend", "cpu", "--out", s(&out), "--set", SMALL]);
    input_error(&o, "a name must be 1 to 64 ASCII letters, digits and _");
    assert!(!victim.with_extension("png").exists() && !out.exists());
    // A comma or a newline would break grid.csv's columns.
    for bad in ["j,3", "j\\n3"] {
        let f = mini_edited(&d, |t| t.replace("[objectives.j3]", &format!("[objectives.\"{bad}\"]")));
        input_error(&run(&["validate", s(&f)]), "a name must be");
    }
    // An objective named like a metric would share its column and image file.
    let f = mini_edited(&d, |t| t.replace("[objectives.j3]", "[objectives.t100_s]"));
    input_error(&run(&["validate", s(&f)]), "also a metric's name");
    // 300 characters, or a NUL: refused by validate, one line, escaped.
    let long = "a".repeat(300);
    let f = mini_edited(&d, |t| t.replace("[objectives.j3]", &format!("[objectives.{long}]")));
    input_error(&run(&["validate", s(&f)]), "(300 characters)");
    let f = mini_edited(&d, |t| t.replace("name = \"mini-cooper-se\"", "name = \"mini\\u0000se\""));
    input_error(&run(&["validate", s(&f)]), "name = \"mini\\0se\"");
    for bad in [".", "..", "-x", "a/b"] {
        input_error(&run(&["validate", MINI, "--set", &format!("name=\"{bad}\"")]), "it names the output folder");
    }
    // A metric (target) name with a path in it.
    input_error(
        &run(&["validate", MINI, "--set", "simulation.speed_targets=[{name=\"../x\", speed_m_s=20.0}]"]),
        "a name must be",
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn dropped_input_is_an_error_naming_the_value() {
    let d = tmp("hard-dropped");
    // A third element of a table point.
    let f = mini_edited(&d, |t| {
        t.replace(
            "kind = \"pmsm\"\nmax_torque_nm = 370.0\nmax_speed_rad_s = 1200.0\nzone_ratio = 3.0",
            "kind = \"table\"\nmax_torque_nm = 370.0\npoints = [[0, 300, 1], [1200, 95]]",
        )
    });
    input_error(&run(&["validate", s(&f)]), "motor.points[0] = [0.0, 300.0, 1.0]");
    // A pareto triple, and two pairs that differ only by `-` (same files).
    input_error(
        &run(&["validate", MINI, "--set", "scan.pareto=[[\"t100_s\", \"p_n_w\", \"vmax_m_s\"]]"]),
        "scan.pareto[0]",
    );
    input_error(
        &run(&["validate", MINI, "--set", "scan.pareto=[[\"t100_s\", \"vmax_m_s\"], [\"t100_s\", \"-vmax_m_s\"]]"]),
        "writes the same files",
    );
    // Trailing TOML after a --set value: the second key is not silently dropped.
    let o = run(&["validate", MINI, "--set", "vehicle.gear_ratio=8\nvehicle.body_mass_kg=2"]);
    input_error(&o, "more than one TOML value");
    assert!(stderr(&o).contains("\\n"), "the newline is shown escaped: {}", stderr(&o));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn degenerate_axes_and_steps_are_refused_quickly() {
    // An axis narrower than the float spacing: refused at validation, not a hang.
    let t = Instant::now();
    let axes = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=4.000000000000001, points=8}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=4}]";
    input_error(&run(&["scan", MINI, "--backend", "cpu", "--set", axes]), "not distinct increasing numbers");
    assert!(t.elapsed() < Duration::from_secs(30), "took {:?}", t.elapsed());
    // dt longer than t_end: no step would run.
    input_error(
        &run(&["simulate", MINI, "--set", "simulation.dt_s=5", "--set", "simulation.t_end_s=2"]),
        "not one step would run",
    );
    // The tick loop is bounded whatever the range.
    let ticks = drivespace::plot::canvas::ticks(4.0, 4.000000000000001, 5);
    assert!(!ticks.is_empty() && ticks.len() <= 36);
    let ticks = drivespace::plot::canvas::ticks(1e300, 1.0000000000000002e300, 5);
    assert!(ticks.len() <= 36);
}

#[test]
fn overflowing_physics_is_refused_not_reported() {
    // Refused as inputs out of scale (at most 1e9 in their unit), before anything derived
    // from them overflows (the mass gave "not a finite number", the speed "p_n_w = inf").
    for (command, set) in [("simulate", "vehicle.body_mass_kg=1e308"), ("validate", "motor.max_speed_rad_s=1e308")] {
        let key = set.split_once('=').unwrap().0.rsplit('.').next().unwrap();
        input_error(&run(&[command, MINI, "--set", set]), &format!("{key} = 1e308: is out of scale"));
    }
    // A non-finite metric is never written as `null` (which means "not reached").
    use drivespace::scan::summary::MetricValue;
    assert_eq!(serde_json::to_string(&MetricValue(None)).unwrap(), "null");
    assert_eq!(serde_json::to_string(&MetricValue(Some(f64::INFINITY))).unwrap(), "\"inf\"");
    assert_eq!(serde_json::to_string(&MetricValue(Some(f64::NAN))).unwrap(), "\"NaN\"");
    assert_eq!(serde_json::to_string(&MetricValue(Some(1.5))).unwrap(), "1.5");
}

#[test]
fn closed_pipes_end_output_quietly() {
    for args in [vec!["validate", MINI], vec!["scan", MINI, "--backend", "cpu", "--json", "--set", SMALL]] {
        let d = tmp("hard-pipe");
        let mut a = args.clone();
        let out = d.join("out");
        if a[0] == "scan" {
            a.extend(["--out", s(&out)]);
        }
        let mut child = bin().args(&a).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        // `| true`: the reader is gone before the command writes.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let e = stderr(&o);
        assert!(!e.contains("panicked") && !e.contains("Broken pipe"), "{a:?}: {e}");
        assert_eq!(o.status.code(), Some(0), "{a:?}: {e}");
        std::fs::remove_dir_all(&d).ok();
    }
}

#[test]
fn huge_requests_are_refused_before_allocating() {
    input_error(&run(&["bench", "--points", "100000", "--backend", "cpu"]), "a grid may have");
    input_error(&run(&["bench", "--reps", "0", "--backend", "cpu", "--points", "4", "--steps", "1"]), "--reps 0");
    let d = tmp("hard-trace");
    let o = run(&[
        "simulate",
        MINI,
        "--set",
        "simulation.dt_s=1e-7",
        "--set",
        "simulation.t_end_s=10",
        "--trace-csv",
        s(&d.join("t.csv")),
    ]);
    input_error(&o, "a trace of 100000000 steps");
    assert!(!d.join("t.csv").exists());
    // An endless input (a device) as a scan file or a table file is refused, not read whole.
    input_error(&run(&["validate", "/dev/zero"]), "not a regular file");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn table_file_errors_do_not_echo_the_file() {
    let d = tmp("hard-echo");
    std::fs::write(d.join("secret.csv"), "w_rad_s,torque_nm\n0,300\nthe-secret-line\n").unwrap();
    let f = mini_edited(&d, |t| {
        t.replace(
            "kind = \"pmsm\"\nmax_torque_nm = 370.0\nmax_speed_rad_s = 1200.0\nzone_ratio = 3.0",
            "kind = \"table\"\nmax_torque_nm = 370.0\nfile = \"secret.csv\"",
        )
    });
    let o = run(&["validate", s(&f)]);
    input_error(&o, "line 3: expected two numbers");
    assert!(!stderr(&o).contains("the-secret-line"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn trace_outputs_respect_links_devices_and_fifos() {
    let d = tmp("hard-links");
    // A symlink is refused, and its target left alone.
    let victim = d.join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    let link = d.join("trace.csv");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    input_error(&run(&["simulate", MINI, "--trace-csv", s(&link)]), "symbolic link");
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    // A device is written through, never replaced by a regular file.
    let o = run(&["simulate", MINI, "--trace-csv", "/dev/null"]);
    assert!(o.status.success(), "{}", stderr(&o));
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device());
    let o = run(&["simulate", MINI, "--trace-csv", "/dev/full"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(std::fs::metadata("/dev/full").unwrap().file_type().is_char_device());
    // A FIFO gets the data and stays a FIFO.
    let fifo = d.join("fifo");
    let c = std::ffi::CString::new(s(&fifo)).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    let o = run(&["simulate", MINI, "--trace-csv", s(&fifo)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(reader.join().unwrap().starts_with("t_s,v_m_s,s_m,torque_nm,power_w\n"));
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    std::fs::remove_dir_all(&d).ok();
}

fn spawn_scan(out: &Path, points: usize) -> Child {
    let axes = format!(
        "scan.axes=[{{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points={points}}}, {{path=\"motor.max_torque_nm\", min=150.0, max=700.0, points={points}}}]"
    );
    bin()
        .args(["scan", MINI, "--backend", "cpu", "--full", "--out", s(out), "--set", &axes])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn the_output_set_is_replaced_whole_and_locked() {
    let d = tmp("hard-set");
    let out = d.join("out");
    let o = run(&["scan", MINI, "--backend", "cpu", "--out", s(&out), "--set", SMALL]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = listing(&out);
    assert!(before.iter().any(|(n, _)| n == "summary.json") && before.iter().any(|(n, _)| n == ".drivespace-output"));
    // A planted symlink inside the old set is never written through: the set did not write
    // it (its marker lists what it wrote, by exact name and kind), so the folder is refused
    // until it is moved out.
    let victim = d.join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    std::os::unix::fs::symlink(&victim, out.join("heatmap_j9.png")).unwrap();
    input_error(&run(&["scan", MINI, "--backend", "cpu", "--out", s(&out), "--set", SMALL]), "heatmap_j9.png");
    std::fs::remove_file(out.join("heatmap_j9.png")).unwrap();

    // A second scan while one runs into the same folder fails at once (exit 2)...
    let mut first = spawn_scan(&out, 400);
    // Wait until it holds the folder (its staging folder appears), so the test does not
    // depend on how fast the machine is.
    let t = Instant::now();
    while !std::fs::read_dir(&d).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().contains(".staging-")) {
        assert!(
            t.elapsed() < Duration::from_secs(60) && first.try_wait().unwrap().is_none(),
            "the first scan never started"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let t = Instant::now();
    let o = run(&["scan", MINI, "--backend", "cpu", "--out", s(&out), "--set", SMALL]);
    input_error(&o, "another drivespace scan is writing into this folder");
    assert!(t.elapsed() < Duration::from_secs(20));
    // ... and a run killed mid-way leaves the old set exactly as it was.
    assert!(first.try_wait().unwrap().is_none(), "the first scan ended before it could be interrupted");
    // SAFETY: sending a signal to our own child.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    let _ = first.wait();
    let mut after = listing(&out);
    after.retain(|(n, _)| n != "heatmap_j9.png");
    let mut old = before.clone();
    old.retain(|(n, _)| n != "heatmap_j9.png");
    assert_eq!(after, old, "an interrupted scan changed the output folder");
    let stale = |d: &Path| {
        std::fs::read_dir(d)
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".staging-"))
            .count()
    };
    assert_eq!(stale(&d), 1, "the killed run's staging folder is there");
    // The next run replaces the set whole, and removes the stale staging folder.
    let o = run(&[
        "scan",
        MINI,
        "--backend",
        "cpu",
        "--out",
        s(&out),
        "--set",
        SMALL,
        "--set",
        "vehicle.drag_coefficient=0.31",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stale(&d), 0);
    assert!(!out.join("heatmap_j9.png").exists());
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    // The overrides are recorded (summary.json and report.md).
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["overrides"][1], "vehicle.drag_coefficient=0.31");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("`--set vehicle.drag_coefficient=0.31`"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn the_output_folder_is_checked_before_simulating() {
    let d = tmp("hard-outdir");
    // --out is a file.
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let t = Instant::now();
    input_error(&run(&["scan", MINI, "--backend", "cpu", "--out", s(&file)]), "--out exists and is not a folder");
    assert!(t.elapsed() < Duration::from_secs(20));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
    // --out is a folder with someone else's files: never replaced.
    let mine = d.join("home");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("thesis.tex"), "precious").unwrap();
    input_error(&run(&["scan", MINI, "--backend", "cpu", "--out", s(&mine)]), "holds other files");
    assert_eq!(std::fs::read_to_string(mine.join("thesis.tex")).unwrap(), "precious");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn adapter_with_cpu_backend_warns() {
    let o = run(&["bench", "--backend", "cpu", "--adapter", "nvidia", "--points", "4", "--steps", "2", "--reps", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("--adapter \"nvidia\" is ignored with --backend cpu"), "{}", stderr(&o));
}

/// A 20,000-point table: the interpolation is a binary search, so a 16 x 16 scan takes
/// seconds (a linear search took over two minutes). The bound is a watchdog against a
/// regression to linear search, not a speed goal.
#[test]
fn long_torque_tables_scan_in_bounded_time() {
    let d = tmp("hard-table");
    let mut csv = String::from("w_rad_s,torque_nm\n");
    for j in 0..20_000 {
        let w = 1200.0 * j as f64 / 19_999.0;
        csv.push_str(&format!("{w},{}\n", (300.0f64).min(300.0 * 400.0 / w.max(1e-9))));
    }
    std::fs::write(d.join("long.csv"), csv).unwrap();
    let f = mini_edited(&d, |t| {
        t.replace(
            "kind = \"pmsm\"\nmax_torque_nm = 370.0\nmax_speed_rad_s = 1200.0\nzone_ratio = 3.0",
            "kind = \"table\"\nmax_torque_nm = 370.0\nfile = \"long.csv\"",
        )
    });
    let axes = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=16}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=16}]";
    let mut child = bin()
        .args(["scan", s(&f), "--backend", "cpu", "--starts", "0", "--out", s(&d.join("out")), "--set", axes])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            assert!(st.success());
            break;
        }
        if t.elapsed() > Duration::from_secs(90) {
            let _ = child.kill();
            panic!("a 16 x 16 scan with a 20,000-point table ran for more than 90 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    std::fs::remove_dir_all(&d).ok();
}

/// Run with a deadline: an input that blocks (a FIFO nobody writes) must not hang the run.
pub(crate) fn run_within(args: &[&str], secs: u64) -> Output {
    let mut child: Child = bin().args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(secs) {
            child.kill().ok();
            panic!("{args:?} still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

/// The second hardening round's input findings, one regression each: overflowing wind,
/// non-physical cycle traces, two speed columns, a torque table read by its header, a FIFO as
/// an input, `--trace-csv /dev/stdout`, and a user's files in an earlier output folder.
#[test]
fn second_round_inputs_are_refused_or_read_as_named() {
    // A headwind that overflows the drag term (gave t100 = 0.0068 s).
    input_error(
        &run(&["simulate", MINI, "--set", "vehicle.wind_speed_m_s=-1e160"]),
        "vehicle.wind_speed_m_s = -1e160: must be within ±100 m/s",
    );
    // Non-physical traces (gave inf and -8e26 Wh), and two speed columns (the last was used).
    let d = tmp("harden-round2");
    for (name, text, needle) in [
        ("huge.csv", "time_s,speed_m_s\n0,0\n1,1e300\n", "above 540 km/h"),
        ("max.csv", "time_s,speed_m_s\n0,0\n1,1.7e308\n", "above 540 km/h"),
        ("tiny_step.csv", "time_s,speed_m_s\n0,0\n5e-324,1\n", "under 1 ms"),
        ("jump.csv", "time_s,speed_m_s\n0,0\n1,50\n", "faster than 30 m/s"),
        (
            "two_speeds.csv",
            "time_s,speed_m_s,speed_kmh\n0,0,0\n1,1,3.6\n",
            "speed_m_s and speed_kmh columns give the speed",
        ),
        ("two_times.csv", "time_s,time_s,speed_m_s\n0,0,0\n1,1,1\n", "columns give the time"),
    ] {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        input_error(&run(&["simulate", MINI, "--cycle", p.to_str().unwrap()]), needle);
    }
    // A torque table whose header puts the torque first is read by name (w_max 1200 rad/s,
    // not 300 from reading it by position).
    std::fs::write(d.join("t.csv"), "torque_nm,w_rad_s\n300,0\n290,400\n200,600\n95,1200\n").unwrap();
    let table = mini_edited(&d, |t| {
        t.replace(
            "kind = \"pmsm\"\nmax_torque_nm = 370.0\nmax_speed_rad_s = 1200.0\nzone_ratio = 3.0",
            "kind = \"table\"\nmax_torque_nm = 370.0\nfile = \"t.csv\"",
        )
    });
    let o = run(&["validate", table.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let w_max = v["motor"].as_array().unwrap().iter().find(|r| r[0] == "max speed w_max").unwrap()[1].as_f64();
    assert_eq!(w_max, Some(1200.0), "{}", v["motor"]);
    std::fs::write(d.join("t.csv"), "torque,w_rad_s\n300,0\n95,1200\n").unwrap();
    input_error(&run(&["validate", table.to_str().unwrap()]), "the header must name");
    // A FIFO as a cycle file: refused at once instead of blocking forever.
    let fifo = d.join("pipe.csv");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    input_error(&run_within(&["simulate", MINI, "--cycle", fifo.to_str().unwrap()], 20), "not a regular file");
    // --trace-csv /dev/stdout, the README's own example, writes to the standard output.
    let o = run(&["simulate", MINI, "--trace-csv", "/dev/stdout"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).lines().any(|l| l.starts_with("t_s,")), "no trace on stdout");
    // A user's files in an earlier output folder are never deleted with it.
    let own = d.join("own");
    let o = run(&["scan", MINI, "--set", SMALL, "--backend", "cpu", "--out", own.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::copy(repo(MINI), own.join("s.toml")).unwrap();
    std::fs::write(own.join("NOTES.txt"), "mine").unwrap();
    let s = own.join("s.toml");
    let o = run(&["scan", s.to_str().unwrap(), "--set", SMALL, "--backend", "cpu", "--out", own.to_str().unwrap()]);
    input_error(&o, "holds other files");
    assert!(own.join("s.toml").is_file() && own.join("NOTES.txt").is_file(), "the user's files were deleted");
    std::fs::remove_dir_all(&d).ok();
}

/// report.md passes nothing of the scan file through as markup: a description, a reference
/// label and a `--set` value with HTML, links, headings and backticks stay text.
#[test]
fn report_md_escapes_what_the_file_says() {
    let d = tmp("harden-report");
    let f = mini_edited(&d, |t| {
        t.replacen(
            "description = ",
            "description = \"<script>alert(1)</script> [click](javascript:alert(1)) <img src=x onerror=alert(1)>\"\nx_description = ",
            1,
        )
        .replace("x_description = ", "# ")
    });
    let out = d.join("out");
    let o = run(&[
        "scan",
        f.to_str().unwrap(),
        "--set",
        SMALL,
        "--set",
        "scan.reference_points=[{label=\"<b>ref</b> `x` # h\", x=[9.0, 300.0]}]",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    // Outside code spans (where CommonMark shows HTML as text) nothing is markup; the --set
    // with backticks is one code span with a longer fence.
    let (overrides, text): (Vec<&str>, Vec<&str>) = md.lines().partition(|l| l.starts_with("- overrides:"));
    let text = text.join("\n");
    for bad in ["<script>", "<img", "[click](", "<b>"] {
        assert!(!text.contains(bad), "{bad:?} passed into report.md");
    }
    assert!(overrides[0].contains("`` --set scan.reference_points=[{label=\"<b>ref</b> `x` # h\""), "{}", overrides[0]);
    assert!(md.contains("&lt;script&gt;") && md.contains("&lt;b&gt;ref&lt;/b&gt;"), "escaped text is kept");
    assert!(md.contains("\\[click\\](javascript:"), "the link is text");
    // Only the report's own headings start a line with '#'.
    for l in md.lines().filter(|l| l.starts_with('#')) {
        assert!(l.starts_with("# Scan report") || l.starts_with("## ") || l.starts_with("### "), "{l}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// The memory check honours the limits a scheduler sets, not only the machine's free memory:
/// under an address-space limit (`prlimit --as`, as `ulimit -v` or a job's limit would), a
/// scan whose evaluation chunk does not fit (250 MB) and a 4000-point bench (1.5 GB, which
/// holds every point) are refused with exit 2 instead of aborting. (A scan that fits its
/// chunk runs at any size: `stream::a_scan_and_a_merge_run_on_bounded_memory`.)
#[test]
fn memory_limits_of_the_process_are_honoured() {
    let Some(exe) = crate::common::prlimit_exe() else { return };
    let d = tmp("harden-rlimit");
    let big = "scan.axes=[{path=\"vehicle.gear_ratio\", min=4.0, max=16.0, points=2000}, {path=\"motor.max_torque_nm\", min=150.0, max=700.0, points=2000}]";
    let out = d.join("out");
    let scan: Vec<&str> = vec!["scan", MINI, "--backend", "cpu", "--set", big, "--out", out.to_str().unwrap()];
    let bench: Vec<&str> = vec!["bench", "--backend", "cpu", "--points", "4000"];
    for (limit, args) in [("250000000", scan), ("1500000000", bench)] {
        let o = std::process::Command::new("prlimit")
            .arg(format!("--as={limit}"))
            .arg(&exe)
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        input_error(&o, "GiB");
    }
    assert!(!out.exists(), "nothing written");
    std::fs::remove_dir_all(&d).ok();
}

/// `--out` forms that used to fail only at the commit, after all the work: a link to a folder
/// written with a trailing slash, `dir/.`, and a mount point (refused before any work; the
/// shipped Kubernetes Job writes into a folder inside its volume).
#[test]
fn out_paths_that_cannot_be_committed_are_handled_before_the_work() {
    let d = tmp("harden-outpaths");
    let real = d.join("real");
    let o = run(&["scan", MINI, "--set", SMALL, "--backend", "cpu", "--out", real.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::os::unix::fs::symlink(&real, d.join("lnk")).unwrap();
    let with_slash = format!("{}/", d.join("lnk").display());
    let o = run(&["scan", MINI, "--set", SMALL, "--backend", "cpu", "--out", &with_slash]);
    assert!(o.status.success(), "lnk/: {}", stderr(&o));
    assert!(real.join("grid.csv").is_file() && std::fs::symlink_metadata(d.join("lnk")).unwrap().is_symlink());
    let dot = format!("{}/.", d.join("o2").display());
    let o = run(&["scan", MINI, "--set", SMALL, "--backend", "cpu", "--out", &dot]);
    assert!(o.status.success(), "o2/.: {}", stderr(&o));
    assert!(d.join("o2/grid.csv").is_file());
    let leftovers: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("staging"))
        .collect();
    assert!(leftovers.is_empty(), "staging folders left: {leftovers:?}");
    let k8s = std::fs::read_to_string(repo("deploy/k8s/scan-indexed-job.yaml")).unwrap();
    assert!(
        !k8s.contains("\"--out\", \"/out\"]") && !k8s.contains("\"merge\", \"/out\"]"),
        "the Job writes to its mount point"
    );
    // A mount point (where the machine has one to try: /dev/shm is one in most containers).
    let shm = Path::new("/dev/shm");
    let is_mount = |p: &Path| {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(p), std::fs::metadata(p.parent().unwrap())) {
            (Ok(a), Ok(b)) => a.is_dir() && a.dev() != b.dev(),
            _ => false,
        }
    };
    if is_mount(shm) && std::fs::read_dir(shm).is_ok_and(|mut e| e.next().is_none()) {
        let t0 = Instant::now();
        input_error(&run(&["scan", MINI, "--backend", "cpu", "--out", "/dev/shm"]), "mount point");
        assert!(t0.elapsed() < Duration::from_secs(5), "refused only after the work");
    } else {
        eprintln!("SKIP: no empty mount point to try");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// A scan whose standard output cannot be written (`> /dev/full`) has already committed a
/// complete output set: it exits 1 (the command failed to report, not an input error) with
/// one line naming the standard output, and the set is whole.
#[test]
fn a_full_stdout_after_the_commit_exits_1_with_the_set_whole() {
    let d = tmp("harden-devfull");
    let out = d.join("out");
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = bin()
        .args(["scan", MINI, "--set", SMALL, "--backend", "cpu", "--out", out.to_str().unwrap()])
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("standard output") && e.trim().lines().count() == 1, "{e}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for f in s["images"].as_array().unwrap() {
        assert!(out.join(f.as_str().unwrap()).is_file(), "{f}");
    }
    assert!(out.join("report.html").is_file() && out.join("grid.parquet").is_file());
    std::fs::remove_dir_all(&d).ok();
}
