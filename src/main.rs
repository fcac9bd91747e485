//! The `cartlab` binary: parse the command line and dispatch (see `cli.rs`).

mod cli;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    cartlab::host::default_sigpipe();
    match cli::dispatch(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line with the whole chain ("rigs/x.toml: `dac.bits`: …"), never a backtrace:
            // the reader is an operator with a rig file to fix, whatever RUST_BACKTRACE says.
            // Written, not `eprintln!`ed: a closed stderr must not turn an error into a panic.
            let _ = writeln!(std::io::stderr(), "error: {}", one_line(&e));
            if e.downcast_ref::<cli::UsageError>().is_some() { ExitCode::from(2) } else { ExitCode::FAILURE }
        }
    }
}

/// The error and its causes on one line, each cause once: an error whose message already
/// quotes its source (`"{path}: {source}"`) is not followed by that source again.
fn one_line(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text = format!("{text}: {c}");
        }
    }
    text
}
