//! The `drivespace` binary: parse, run, map errors to exit codes (0 ok, 2 bad input, 1 other).

use std::process::ExitCode;

use clap::Parser;
use drivespace::cli::{Cli, run};

/// Large blocks on huge pages where the kernel offers them ([`drivespace::alloc`]).
#[global_allocator]
static ALLOCATOR: drivespace::alloc::LargePages = drivespace::alloc::LargePages;

/// An error is one line: control characters that a user's string may carry (a newline in a
/// `--set`, a NUL in a name) are shown escaped.
fn one_line(s: &str) -> String {
    s.chars().flat_map(|c| if c.is_control() { c.escape_default().collect::<Vec<_>>() } else { vec![c] }).collect()
}

fn main() -> ExitCode {
    // Too little address space to run at all (below the threads' stacks and the first
    // buffers): one clear refusal, before anything allocates (a failed allocation aborts)
    // or a thread fails to start.
    if let Some(left) = drivespace::scan::evaluate::address_space_headroom()
        && left < drivespace::scan::evaluate::STARTUP_MEMORY_BYTES
    {
        eprintln!(
            "error: the address-space limit (ulimit -v, prlimit --as) leaves {} MiB beyond the program itself; drivespace needs at least {} MiB more to run (raise the limit)",
            left >> 20,
            drivespace::scan::evaluate::STARTUP_MEMORY_BYTES >> 20
        );
        return ExitCode::from(2);
    }
    // Mesa's Vulkan loader prints "error: XDG_RUNTIME_DIR is invalid or not set" on every
    // adapter query where the variable is unset (headless machines, CI): give it an existing
    // folder. Nothing is written there (no window system is used); real errors stay visible.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: at the start of main, before any other thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    // A scan allocates and frees chunk-sized buffers (tens of MB each) for every chunk, and
    // glibc by default hands such blocks back to the kernel on free, so that every chunk
    // pays its page faults again (about 0.07 s of the Mini scan's 1.4 s). Blocks up to
    // 32 MB (glibc's ceiling for this setting) come from the heap instead, and freed memory
    // is kept up to 1 GB. Peak memory is unchanged: the blocks are reused, not added.
    //
    // Under an address-space limit (`ulimit -v`, `prlimit --as`, a batch job's), every
    // thread's own malloc arena reserves 64 MB of address space it may never use: one arena
    // serves every thread instead, so that the address space is what the run uses, and the
    // memory check's figure holds ([`drivespace::scan::evaluate::available_memory_bytes`]).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any allocation-heavy work.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
        if drivespace::scan::evaluate::address_space_limited() {
            libc::mallopt(libc::M_ARENA_MAX, 1);
        }
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&format!("{e:#}")));
            if e.is_input() { ExitCode::from(2) } else { ExitCode::from(1) }
        }
    }
}
