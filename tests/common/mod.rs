//! Fixtures shared by the integration tests: repository paths, scan loading, the built
//! binary, grids of configurations, a table-curve scan file, and the GPU adapter (or the
//! skip notice).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use drivespace::model::Config;
use drivespace::model::params::ParamPath;
use drivespace::scan::Scan;
use drivespace::sim::gpu::{GpuContext, device_descriptor, find_adapter};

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

/// A fresh, empty temporary folder for one test.
pub fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("drivespace-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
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
