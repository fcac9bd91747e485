//! The `cartlab` binary: parse the command line and dispatch (see `cli.rs`).

mod cli;

use clap::Parser;

fn main() -> anyhow::Result<()> {
    cli::dispatch(cli::Cli::parse())
}
