//! The integration tests: one binary (as ripgrep's `tests/tests.rs`), one module per area,
//! so that the library and its dependencies are linked once rather than once per file.
//! Shared fixtures are in `common/`.

/// A test of the GPU backend, as ripgrep's `rgtest!`: `gpu_test!(name, |g| { body })` is a
/// `#[test] fn name` that runs `body` with `g`, an `Arc<GpuContext>` on the adapter
/// [`common::gpu`] opens, and skips with a notice where there is none (fails instead where
/// `DRIVESPACE_REQUIRE_GPU=1`, as CI sets it).
macro_rules! gpu_test {
    ($name:ident, |$g:ident| $body:block) => {
        #[test]
        fn $name() {
            let Some($g) = crate::common::gpu() else { return };
            $body
        }
    };
}

mod common;

mod architecture;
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
