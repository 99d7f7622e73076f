//! The integration tests: one binary (as ripgrep's `tests/tests.rs`), one module per area,
//! so that the library and its dependencies are linked once rather than once per file.
//! Shared fixtures are in `common/`.

mod common;

mod battery;
mod circuit;
mod cli;
mod cpu_f32;
mod cpu_lockstep;
mod cycles;
mod datasheet;
mod figures;
mod first_hour;
mod fuzz;
mod gearbox;
mod gpu;
mod grade;
mod hardening;
mod hardening3;
mod launch;
mod lossmap;
mod model;
mod reference;
mod report;
mod scan;
mod shard;
mod slurm;
mod stream;
mod two_motor_parts;
mod two_motors;
