//! The `drivespace` binary: parse, run, map errors to exit codes (0 ok, 2 bad input, 1 other).

use std::process::ExitCode;

use clap::Parser;
use drivespace::cli::{Cli, run};

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.is_input() { ExitCode::from(2) } else { ExitCode::from(1) }
        }
    }
}
