//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use drivespace::scan::Scan;

/// A path inside the repository.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// A scan file of the repository with `--set` overrides.
pub fn load(f: &str, sets: &[&str]) -> Scan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scan::load(&repo(f), &sets).unwrap()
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
