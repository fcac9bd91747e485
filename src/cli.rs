//! The command line: clap definitions and one dispatch function per command. Library calls
//! only; errors become `anyhow` here, at the application edge.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::experiment::bench;

#[derive(Debug, Parser)]
#[command(name = "cartlab", version, about = "Lab console for robust safety-critical control of a spring-cart rig")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Time one control step for every controller × solver.
    Bench(BenchArgs),
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Profile file (default: the embedded robust-cbf-clf-qp profile).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Closed-loop states timed per controller × solver.
    #[arg(long, default_value_t = 12_000)]
    pub states: usize,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 2_000)]
    pub warmup: usize,
    /// Only these controllers (stable names, comma-separated; default: all seven).
    #[arg(long, value_delimiter = ',')]
    pub controller: Vec<ControllerKind>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn load_profile(path: Option<&PathBuf>) -> Result<Profile> {
    Ok(match path {
        Some(p) => Profile::load(p)?,
        None => Profile::embedded_default()?,
    })
}

pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Bench(args) => {
            let profile = load_profile(args.profile.as_ref())?;
            let kinds = if args.controller.is_empty() { ControllerKind::ALL.to_vec() } else { args.controller };
            let report = bench::run(&profile, &kinds, args.states, args.warmup).context("building a controller")?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
            }
        }
    }
    Ok(())
}
