//! The command line: clap definitions and one dispatch function per command. Library calls
//! only; errors become `anyhow` here, at the application edge.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::experiment::{bench, fig7, sweep};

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
    /// Headless experiments on the simulated rig.
    #[command(subcommand)]
    Experiment(ExperimentCommand),
    /// Monte-Carlo over true plants: success rate of the nominal and the robust controller.
    Sweep(SweepArgs),
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Number of drawn plants (each runs both controllers).
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
    /// Seed of the draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of each run [s].
    #[arg(long, default_value_t = 5.0)]
    pub duration: f64,
    /// Print one JSON object (with every draw) instead of the summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// The paper's Fig. 7: nominal vs robust CBF-CLF-QP on the six simulated cases.
    Fig7(Fig7Args),
}

#[derive(Debug, Args)]
pub struct Fig7Args {
    /// Control rate [Hz] (default: the profile's, 1000).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Length of each run [s].
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Write one recording per run into this directory (CSV until MCAP recording lands).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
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
        Command::Experiment(ExperimentCommand::Fig7(args)) => experiment_fig7(args)?,
        Command::Sweep(args) => {
            let report = sweep::run_sweep(args.runs, args.seed, args.duration, !args.json)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.summary());
            }
        }
    }
    Ok(())
}

fn experiment_fig7(args: Fig7Args) -> Result<()> {
    if let Some(dir) = &args.record {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let failures = std::sync::Mutex::new(Vec::new());
    let write = |case: usize, profile: &Profile, ticks: &[cartlab::experiment::closed_loop::TickRow]| {
        if let Some(dir) = &args.record {
            let path = dir.join(format!("fig7-case{case}-{}.csv", profile.settings.kind.name()));
            if let Err(e) = cartlab::experiment::csv::write_ticks(&path, ticks) {
                failures.lock().unwrap_or_else(|p| p.into_inner()).push(format!("{}: {e}", path.display()));
            }
        }
    };
    let report = fig7::run_fig7(args.rate, args.duration, Some(&write))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    let failures = failures.into_inner().unwrap_or_else(|p| p.into_inner());
    anyhow::ensure!(failures.is_empty(), "could not write recordings: {}", failures.join("; "));
    Ok(())
}
