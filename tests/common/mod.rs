//! Fixtures shared by the integration tests: repository paths, scan loading, the built
//! binary, grids of configurations, a table-curve scan file, the GPU adapter (or the skip
//! notice), and the parity check of the f32 backends with the f64 lockstep.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use drivespace::model::params::ParamPath;
use drivespace::model::{Coeffs, Config};
use drivespace::scan::Scan;
use drivespace::sim::gpu::{GpuContext, device_descriptor, find_adapter};
use drivespace::sim::select::Backend;
use drivespace::sim::{EventMode, StopRule};

/// A path inside the repository.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A scan file of the repository with `--set` overrides.
pub fn load(f: &str, sets: &[&str]) -> Scan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scan::load(&repo(f), &sets).unwrap()
}

/// The built binary, run from the repository root. `DRIVESPACE_TEST_BIN` points the CLI
/// tests at another build (to check that a regression test fails on the build before a fix).
pub fn bin() -> Command {
    let exe = std::env::var_os("DRIVESPACE_TEST_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_drivespace").into());
    let mut c = Command::new(exe);
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Write `text` as `dir/name` and check that `validate` refuses it with exit 2 and a one-line
/// error that contains `want`.
pub fn refused_by_validate(dir: &Path, name: &str, text: &str, want: &str) {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    let o = bin().arg("validate").arg(&f).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(err.contains(want) && err.trim().lines().count() == 1, "{name}: {err}");
}

/// The binary for a run under `prlimit` (as [`bin`] finds it), or `None` with a skip
/// notice where `prlimit` is not installed.
pub fn prlimit_exe() -> Option<std::ffi::OsString> {
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("SKIP: no prlimit");
        return None;
    }
    Some(std::env::var_os("DRIVESPACE_TEST_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_drivespace").into()))
}

/// A fresh, empty temporary folder for one test, removed with everything in it when the
/// test that made it ends. A failing test keeps its folder (the drop runs while the thread
/// panics) and prints where it is, so that what it wrote can be read. A whole run of the
/// suite writes several hundred megabytes of scan outputs; left behind, they fill a small
/// disk within a few runs.
pub fn tmp(tag: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("drivespace-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TmpDir(d)
}

/// A test's temporary folder; see [`tmp`].
#[derive(Debug)]
pub struct TmpDir(PathBuf);

impl std::ops::Deref for TmpDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TmpDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for TmpDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The nominal design of `scan` over gear ratio `i = (lo, hi, n)` × peak torque
/// `m = (lo, hi, n)`, gear ratio fastest.
pub fn grid(scan: &Scan, i: (f64, f64, usize), m: (f64, f64, usize)) -> Vec<Config> {
    grid_of(scan, (ParamPath::GearRatio, i.0, i.1, i.2), (ParamPath::MaxTorque, m.0, m.1, m.2))
}

/// The nominal design of `scan` over two keys, each `(path, lo, hi, n)`, the first fastest.
pub fn grid_of(scan: &Scan, x: (ParamPath, f64, f64, usize), y: (ParamPath, f64, f64, usize)) -> Vec<Config> {
    let at = |(_, lo, hi, n): (ParamPath, f64, f64, usize), j: usize| lo + (hi - lo) * j as f64 / (n - 1) as f64;
    let mut out = Vec::new();
    for a in 0..y.3 {
        for b in 0..x.3 {
            let mut d = scan.nominal.clone();
            d.set(x.0, at(x, b));
            d.set(y.0, at(y, a));
            out.push(d.resolve().unwrap());
        }
    }
    out
}

/// The Mini's motor section, as `scans/mini-cooper-se.toml` writes it.
const MINI_PMSM: &str = "kind = \"pmsm\"\nmax_torque_nm = 370.0\nmax_speed_rad_s = 1200.0\nzone_ratio = 3.0";

/// The Mini scan file with its PMSM replaced by a table motor of these points (TOML array
/// text, e.g. `[[0, 300], [1200, 95]]`), scaled to 370 Nm, written into `dir`; its path.
pub fn mini_with_table(dir: &Path, points: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo("scans/mini-cooper-se.toml")).unwrap();
    assert!(text.contains(MINI_PMSM), "the Mini file's motor section changed");
    let text = text.replace(MINI_PMSM, &format!("kind = \"table\"\nmax_torque_nm = 370.0\npoints = {points}"));
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("table.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `--set`s that turn on a front-drive tyre limit (mu 0.9, 60 % on the driven axle).
pub const FRONT_TRACTION: [&str; 6] = [
    "traction.enabled=true",
    "traction.friction_coefficient=0.9",
    "traction.static_drive_axle_fraction=0.6",
    "traction.cg_height_m=0.55",
    "traction.wheelbase_m=2.5",
    "traction.drive=\"front\"",
];

fn skip(msg: &str) {
    // Written to the stderr handle itself, past the test harness's capture, so the skip
    // shows in a normal `cargo test` run.
    let _ = std::io::Write::write_all(&mut std::io::stderr(), format!("{msg}\n").as_bytes());
}

/// The GPU adapter, opened the way wgpu's examples do (the test asks for the adapter and
/// device, then hands them in), or `None` after printing the skip notice. Panics instead of
/// skipping when `DRIVESPACE_REQUIRE_GPU=1`.
pub fn gpu() -> Option<Arc<GpuContext>> {
    let required = std::env::var("DRIVESPACE_REQUIRE_GPU").is_ok_and(|v| v == "1");
    let Some(adapter) = find_adapter(None) else {
        if required {
            panic!("DRIVESPACE_REQUIRE_GPU=1 but no GPU adapter was found");
        }
        skip("SKIP: no GPU adapter");
        return None;
    };
    let info = adapter.get_info();
    let opened = pollster::block_on(adapter.request_device(&device_descriptor(&adapter)))
        .map_err(|e| drivespace::Error::Gpu(e.to_string()))
        .and_then(|(device, queue)| GpuContext::on_device(&info, device, queue));
    match opened {
        Ok(g) => Some(Arc::new(g)),
        Err(e) if required => panic!("DRIVESPACE_REQUIRE_GPU=1 but the GPU adapter failed: {e}"),
        Err(e) => {
            skip(&format!("SKIP: no GPU adapter ({e})"));
            None
        }
    }
}

/// Parity of an f32 backend (the GPU kernel, or `cpu-f32`) with the f64 lockstep over
/// `configs`; returns the worst event-time difference [s].
///
/// Tolerances: event times within 2 ms, speeds within 0.01 m/s, reached flags identical.
/// Where a crossing is ill-conditioned — the car creeps up on the target with little
/// acceleration left, so an f32 rounding of the speed moves the time a lot — the time is
/// bounded instead by 0.01 m/s / a(target) (+ 2 ms), and a flag may differ only where the
/// target lies within 0.01 m/s of the top speed reached (or 0.5 m of the end distance).
pub fn parity(tag: &str, backend: &Backend, scan: &Scan, configs: &[Config], stop: StopRule) -> f64 {
    let coeffs: Vec<Coeffs> = configs.iter().map(Coeffs::new).collect();
    let s = &scan.settings;
    let want = Backend::Cpu.run(configs, &coeffs, s, stop, &|_| {}).expect("CPU run");
    let got = backend.run(configs, &coeffs, s, stop, &|_| {}).expect("GPU run");
    let (mut plain, mut conditioned, mut quantised, mut flag_edge, mut unreached) = (0, 0, 0, 0, 0);
    let (mut worst_t, mut worst_v): (f64, f64) = (0.0, 0.0);
    for c in 0..configs.len() {
        let (w, o) = (&want[c], &got[c]);
        for j in 0..s.speed_targets_m_s.len() {
            let target = s.speed_targets_m_s[j];
            match (w.speed_event_s(j), o.speed_event_s(j)) {
                (Some(a), Some(b)) => {
                    let acc = coeffs[c].accel(target.min(coeffs[c].v_cap_m_s)).max(1e-9);
                    let err = (a - b).abs();
                    worst_t = worst_t.max(err);
                    if err <= 0.002 {
                        plain += 1;
                    } else if s.events == EventMode::Sample && (err - s.dt_s).abs() < 1e-9 {
                        // Sampled times are step times: a crossing within rounding of a
                        // step boundary moves by exactly one step.
                        quantised += 1;
                    } else {
                        assert!(err <= 0.01 / acc + 0.002, "{tag} cell {c} speed target {j}: {a} vs {b} (a = {acc})");
                        conditioned += 1;
                    }
                }
                (None, None) => unreached += 1,
                (a, b) => {
                    assert!(
                        (w.v_peak_m_s - target).abs() < 0.01,
                        "{tag} cell {c}: reached flag differs ({a:?} vs {b:?})"
                    );
                    flag_edge += 1;
                }
            }
        }
        for j in 0..s.distance_targets_m.len() {
            match (w.distance_event(j), o.distance_event(j)) {
                (Some(a), Some(b)) => {
                    worst_t = worst_t.max((a.0 - b.0).abs());
                    worst_v = worst_v.max((a.1 - b.1).abs());
                    let dt_err = (a.0 - b.0).abs();
                    if s.events == EventMode::Sample && (dt_err - s.dt_s).abs() < 1e-9 {
                        quantised += 1;
                    } else {
                        assert!(dt_err <= 0.002, "{tag} cell {c} distance {j}: t {} vs {}", a.0, b.0);
                        assert!((a.1 - b.1).abs() <= 0.01, "{tag} cell {c} distance {j}: v {} vs {}", a.1, b.1);
                        plain += 1;
                    }
                }
                (None, None) => unreached += 1,
                (a, b) => {
                    assert!(
                        (w.s_end_m - s.distance_targets_m[j]).abs() < 0.5,
                        "{tag} cell {c}: distance flag differs ({a:?} vs {b:?})"
                    );
                    flag_edge += 1;
                }
            }
        }
        if stop == StopRule::RunToEnd {
            worst_v = worst_v.max((w.v_end_m_s - o.v_end_m_s).abs()).max((w.v_peak_m_s - o.v_peak_m_s).abs());
            assert!(
                (w.v_end_m_s - o.v_end_m_s).abs() <= 0.01,
                "{tag} cell {c}: v_end {} vs {}",
                w.v_end_m_s,
                o.v_end_m_s
            );
            assert!((w.v_peak_m_s - o.v_peak_m_s).abs() <= 0.01, "{tag} cell {c}: v_peak");
        }
    }
    eprintln!(
        "{tag}: {} cells on {}: {plain} events within 2 ms, {conditioned} by the conditioning bound, {quantised} one sample step apart, {flag_edge} flag differences at the edge, {unreached} unreached in both; worst |dt| {:.2e} s, worst |dv| {:.2e} m/s",
        configs.len(),
        backend.describe(),
        worst_t,
        worst_v
    );
    assert!(unreached > 0 || tag.contains("table"), "{tag}: the grid should include unreached cells");
    assert!(flag_edge * 100 <= configs.len(), "{tag}: too many flag differences ({flag_edge})");
    assert!(quantised * 100 <= configs.len(), "{tag}: too many one-step sample differences ({quantised})");
    worst_t
}
