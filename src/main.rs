//! The `cartlab` binary: parse the command line and dispatch (see `cli.rs`).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match cli::dispatch(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line with the whole chain ("rigs/x.toml: `dac.bits`: …"), never a backtrace:
            // the reader is an operator with a rig file to fix, whatever RUST_BACKTRACE says.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
