//! The command line: clap definitions and one dispatch function per command. Library calls
//! only; errors become `anyhow` here, at the application edge.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{LoopMode, Script};
use cartlab::experiment::{bench, fig7, sweep};
use cartlab::rig::Rig;
use cartlab::session::{self, SessionConfig};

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
    /// Run a session: the simulator (--sim, the default) or a rig file's backend.
    Run(RunArgs),
    /// Review a recording in the console (complete or truncated).
    Review(ReviewArgs),
    /// Summarise a recording (complete or truncated).
    Info(InfoArgs),
    /// Export a recording to CSV.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub struct ReviewArgs {
    pub file: PathBuf,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    pub file: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    pub file: PathBuf,
    /// Output: a directory (one CSV per topic) or, with --merged, one CSV file.
    #[arg(long)]
    pub csv: PathBuf,
    /// Only these topics (comma-separated, e.g. /control/tick,/events).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// One table at tick rate joining /control/tick, /cart/state and /sim/truth.
    #[arg(long)]
    pub merged: bool,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Use the built-in simulator (the default when no --rig is given).
    #[arg(long)]
    pub sim: bool,
    /// Simulated case 1–6 of the paper's Fig. 7 (default 1).
    #[arg(long, conflicts_with = "rig")]
    pub case: Option<usize>,
    /// Rig file (simulated, serial or UDP).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Profile file (default: the embedded robust-cbf-clf-qp profile).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Control rate [Hz] (default: the profile's).
    #[arg(long)]
    pub rate: Option<f64>,
    /// No console UI: run for --duration and print a summary.
    #[arg(long)]
    pub headless: bool,
    /// Session length [s] (headless: required).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Record the session to this MCAP file (never overwritten).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// TOML list of timed intents (see the README).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Headless: run as fast as possible instead of in real time.
    #[arg(long)]
    pub lock_step: bool,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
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
    /// Write one MCAP recording per run into this directory.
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
        Command::Run(args) => run(args)?,
        Command::Review(args) => cartlab::tui::run_review(&args.file)?,
        Command::Info(args) => {
            let report = cartlab::record::info::info(&args.file)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.text());
            }
        }
        Command::Export(args) => {
            let summary = cartlab::record::export::export_csv(&args.file, &args.csv, &args.topics, args.merged)?;
            println!("{}", serde_json::to_string(&summary)?);
        }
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
    let report = fig7::run_fig7(args.rate, args.duration, args.record.as_deref())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(())
}

fn run(args: RunArgs) -> Result<()> {
    let rig = match &args.rig {
        Some(path) => Rig::load(path)?,
        None => Rig::sim_case(args.case.unwrap_or(1))?,
    };
    let profile = load_profile(args.profile.as_ref())?;
    let script = match &args.script {
        Some(p) => Script::load(p)?,
        None => Script::default(),
    };
    // The console records every session; headless runs record when asked.
    let record = match (&args.record, args.headless) {
        (Some(p), _) => Some(p.clone()),
        (None, false) => Some(default_recording_path()?),
        (None, true) => None,
    };
    let cfg = SessionConfig {
        rate_hz: args.rate.unwrap_or(profile.loop_rate_hz),
        rig,
        profile,
        mode: if args.lock_step { LoopMode::LockStep } else { LoopMode::RealTime },
        duration_s: args.duration,
        script,
        record: record.clone(),
    };
    let stop = shutdown_flag()?;
    if !args.headless {
        let (summary, recording) = cartlab::tui::run_live(&cfg, stop)?;
        println!("session ended after {:.1} s ({} ticks)", summary.duration_s, summary.ticks);
        if let (Some(r), Some(p)) = (recording, &record) {
            println!(
                "recorded {} ({} messages); review with: cartlab review {}",
                p.display(),
                r.messages_total,
                p.display()
            );
        }
        return Ok(());
    }
    anyhow::ensure!(args.duration.is_some(), "--headless needs --duration S");
    let (summary, recording) = session::run_headless(&cfg, stop)?;
    if args.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(r) = &recording {
            v["recording"] = serde_json::to_value(r)?;
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", summary_text(&summary));
        if let (Some(r), Some(path)) = (&recording, &args.record) {
            println!("recording      {} ({} messages, {} dropped)", path.display(), r.messages_total, r.dropped);
        }
    }
    Ok(())
}

/// `recordings/cartlab-<unix time>.mcap` in the current directory.
fn default_recording_path() -> Result<PathBuf> {
    let dir = PathBuf::from("recordings");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    Ok(dir.join(format!("cartlab-{secs}.mcap")))
}

/// Ctrl-C, SIGTERM and a panic in any thread all raise one flag the engine polls each tick.
fn shutdown_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handler")?;
    }
    let flag = stop.clone();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        flag.store(true, Ordering::SeqCst);
        previous(info);
    }));
    Ok(stop)
}

fn summary_text(s: &cartlab::engine::RunSummary) -> String {
    let mut out = format!(
        "backend        {} ({}, {:.0} Hz, real-time scheduling: {})\n\
         ticks          {} in {:.2} s\n\
         period error   p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs  missed deadlines {}\n\
         control step   p50 {:.1} µs  p99 {:.1} µs  (solve p99 {:.1} µs)\n\
         controller     {}\n\
         max x1         {:.4} cm ({}) vs x_max {:.4} cm  violations {} ticks\n\
         infeasible     {} ticks   intents applied {} refused {}   cpu {:.1} %\n",
        s.backend,
        s.mode,
        s.rate_hz,
        s.realtime_scheduling,
        s.ticks,
        s.duration_s,
        s.period_error_p50_us,
        s.period_error_p99_us,
        s.period_error_max_us,
        s.missed_deadlines,
        s.step_p50_us,
        s.step_p99_us,
        s.solve_p99_us,
        s.controller,
        s.max_x1_m * 100.0,
        s.x1_source,
        s.x_max_m * 100.0,
        s.violations,
        s.infeasible_ticks,
        s.intents_applied,
        s.intents_refused,
        s.cpu_percent
    );
    for e in &s.events {
        out += &format!("event          {:>8.3} s  {:?}: {}\n", e.t_s, e.kind, e.message);
    }
    out
}
