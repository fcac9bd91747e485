//! The command line: clap definitions and one dispatch function per command. Library calls
//! only; errors become `anyhow` here, at the application edge.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use cartlab::bridge::emulator::{Emulator, EmulatorOptions, EmulatorPort, Faults, PtyPort, UdpPort};
use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{LoopMode, Script};
use cartlab::experiment::{bench, fig7, identify as identify_experiment, rates, sweep};
use cartlab::figure;
use cartlab::host::shutdown_flag;
use cartlab::rig::Rig;
use cartlab::session::{self, LinkOverrides, SessionConfig};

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
    /// Draw a recording as a figure (SVG or PNG): x1 and x_max, δ, u, h, V, w on one time axis.
    Plot(PlotArgs),
    /// Play a bridge: the simulated plant behind the wire protocol, on a pty or UDP.
    Emulate(EmulateArgs),
    /// Identify the nominal model and the Δ bounds from an excitation recording (spec §10).
    Identify(IdentifyArgs),
}

/// The model by least squares, the Δ bounds by split conformal over held-out segments, the
/// Pareto front of (Δ2max, Δ1max); refuses a recording that lacks excitation, with the reason.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// A recording made by cartlab (.mcap) of an excitation session (README, "Identifying Δ
    /// bounds").
    pub file: PathBuf,
    /// One JSON object: model, bounds, pareto, samples, warnings.
    #[arg(long)]
    pub json: bool,
    /// Coverage of the bounds on a new segment, in (0, 1).
    #[arg(long, default_value_t = cartlab::identify::DEFAULT_COVERAGE)]
    pub coverage: f64,
    /// Write the recorded profile with the identified model and bounds to this file (never
    /// overwritten).
    #[arg(long)]
    pub write_profile: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// Serve on a new pseudo-terminal (prints the device to connect to).
    #[arg(long, conflicts_with = "udp", required_unless_present = "udp")]
    pub pty: bool,
    /// With --pty: keep a symlink at this path pointing at the current pty (stable across
    /// --reconnect-after).
    #[arg(long, requires = "pty")]
    pub link: Option<PathBuf>,
    /// Serve on UDP: the emulator's address (host:port).
    #[arg(long, requires = "peer")]
    pub udp: Option<std::net::SocketAddr>,
    /// With --udp: the console's address, where Samples go.
    #[arg(long)]
    pub peer: Option<std::net::SocketAddr>,
    /// Simulated case 1–6 (default 2).
    #[arg(long, conflicts_with = "rig")]
    pub case: Option<usize>,
    /// A simulated rig file (backend = "sim") whose plant the bridge fronts.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Sampling rate [Hz].
    #[arg(long, default_value_t = 1000)]
    pub rate: u32,
    /// Bridge-side watchdog [µs] (≥ (N + 2) periods for a console that rides through N
    /// missing samples: 5000 at 1 kHz with the shipped N = 3).
    #[arg(long, default_value_t = 5000)]
    pub watchdog_us: u32,
    /// Stop after this much time [s] (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Probability of dropping a frame.
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Probability of corrupting one byte of a frame.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt: f64,
    /// Probability of garbage after a frame.
    #[arg(long, default_value_t = 0.0)]
    pub garbage: f64,
    /// Delay every frame to the console by this much [ms].
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// … plus up to this much at random [ms].
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Cut the link after this many seconds.
    #[arg(long)]
    pub disconnect_after: Option<f64>,
    /// Restore it at this time [s] (after --disconnect-after).
    #[arg(long, requires = "disconnect_after")]
    pub reconnect_after: Option<f64>,
    /// Seed of the fault injection.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the final report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Keys in review: ←/→ move the cursor (Shift ×10), `[`/`]` the previous/next applied edit or
/// x_max crossing, `+`/`-` the window, `?` help, `q` quit. The parameters shown at the cursor
/// are those the recording says were in force there.
#[derive(Debug, Args)]
#[command(
    after_help = "A truncated or damaged recording is reviewed as far as it reads; the header says what was lost."
)]
pub struct ReviewArgs {
    /// A recording made by cartlab (.mcap), complete, truncated or damaged.
    pub file: PathBuf,
}

/// What a recording holds: the session (rig, profile, rate, link), each topic's messages and
/// rate, the controllers in force, the travel against x_max (violations), events, and what was
/// recovered or lost.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// A recording made by cartlab (.mcap), complete, truncated or damaged.
    pub file: PathBuf,
    /// One JSON object instead of the text (the same facts, for scripts).
    #[arg(long)]
    pub json: bool,
}

/// Every message of a recording as CSV: one file per topic in a directory, or one table at
/// tick rate (--merged). Parameters come from the recording, never from today's profiles.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// A recording made by cartlab (.mcap), complete, truncated or damaged.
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
pub struct PlotArgs {
    pub file: PathBuf,
    /// Output figure: .svg or .png.
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
    /// Start of the window [s] (default: the first tick).
    #[arg(long, value_parser = session_time, allow_negative_numbers = true)]
    pub from: Option<f64>,
    /// End of the window [s] (default: the last tick).
    #[arg(long, value_parser = session_time, allow_negative_numbers = true)]
    pub to: Option<f64>,
    /// Panels, top to bottom, from x, delta, u, h, V, w (default: x,delta,u,V).
    #[arg(long, value_delimiter = ',')]
    pub panels: Vec<String>,
    /// Decode every tick, even for a window long enough to draw from the recording's
    /// 100 ms min/max preview (which is what makes an hour plot in a second).
    #[arg(long)]
    pub exact: bool,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Use the built-in simulator (the default when no --rig is given).
    #[arg(long, conflicts_with = "rig")]
    pub sim: bool,
    /// Simulated case 1–6 of the paper's Fig. 7 (default 1).
    #[arg(long, conflicts_with = "rig")]
    pub case: Option<usize>,
    /// Rig file (simulated, serial or UDP).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Serial rig: the port (overrides serial.port).
    #[arg(long, requires = "rig")]
    pub port: Option<PathBuf>,
    /// UDP rig: the console's address (overrides udp.bind).
    #[arg(long, requires = "rig")]
    pub bind: Option<std::net::SocketAddr>,
    /// UDP rig: the bridge's address (overrides udp.peer).
    #[arg(long, requires = "rig")]
    pub peer: Option<std::net::SocketAddr>,
    /// Profile file (default: the embedded robust-cbf-clf-qp profile).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Control rate [Hz] (default: the profile's). A bridge rig runs at its bridge's
    /// sample_rate_hz and refuses any other --rate.
    #[arg(long, value_parser = loop_rate, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Consecutive missing samples the console rides through before its watchdog trips
    /// (overrides the rig's safety.watchdog_periods; rigs/README.md, "Arming and the watchdogs").
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub watchdog_periods: Option<u32>,
    /// No console UI: run for --duration and print a summary.
    #[arg(long)]
    pub headless: bool,
    /// Session length [s] (headless: required).
    #[arg(long, value_parser = seconds, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Record the session to this MCAP file (never overwritten).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// TOML list of timed intents (see the README).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Headless: run as fast as possible instead of in real time.
    #[arg(long, requires = "headless")]
    pub lock_step: bool,
    /// Print the summary as one JSON object (headless).
    #[arg(long, requires = "headless")]
    pub json: bool,
    /// Serve the session live, read-only, to Foxglove over its WebSocket protocol, on ADDR
    /// (default: the rig's live.foxglove, else 127.0.0.1:8765; README, "Watching a session live").
    #[arg(long, value_name = "ADDR", num_args = 0..=1)]
    pub foxglove: Option<Option<std::net::SocketAddr>>,
    /// No live view for this run, whatever the rig file's live.foxglove says.
    #[arg(long, conflicts_with = "foxglove")]
    pub no_foxglove: bool,
}

/// A duration on the command line: finite and > 0 (a NaN or infinite one would never end).
fn seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => Ok(s),
        Ok(s) => Err(format!("must be a finite number of seconds > 0, got {s}")),
        Err(e) => Err(e.to_string()),
    }
}

/// A session time on the command line: finite (a NaN would select nothing, silently).
fn session_time(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() => Ok(s),
        Ok(s) => Err(format!("must be a finite time in seconds, got {s}")),
        Err(e) => Err(e.to_string()),
    }
}

/// A loop rate on the command line: 1 Hz to 20 kHz (a rate of 1e-9 Hz would sit in one tick
/// for ever; above 20 kHz the host cannot keep the period).
fn loop_rate(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(hz) if (1.0..=20_000.0).contains(&hz) => Ok(hz),
        Ok(hz) => Err(format!("must be 1 to 20000 Hz, got {hz}")),
        Err(e) => Err(e.to_string()),
    }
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
    #[arg(long, default_value_t = 5.0, value_parser = seconds, allow_negative_numbers = true)]
    pub duration: f64,
    /// Print one JSON object (with every draw) instead of the summary.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// The paper's Fig. 7: nominal vs robust CBF-CLF-QP on the six simulated cases.
    Fig7(Fig7Args),
    /// The six cases × {nominal, robust} × {1000, 500, 200, 100} Hz × command delay {0, 1} ticks.
    Rates(RatesArgs),
    /// Excite a simulated case, identify, and validate the identified profile against the
    /// shipped one and the simulator's true Δ.
    Identify(IdentifyExperimentArgs),
}

#[derive(Debug, Args)]
pub struct IdentifyExperimentArgs {
    /// Simulated case 1–6 (default: all six).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=6))]
    pub case: Option<u8>,
    /// Control rate of both sessions [Hz] (default: the shipped profile's, 1000).
    #[arg(long, value_parser = loop_rate, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct RatesArgs {
    /// Length of each run [s].
    #[arg(long, default_value_t = 10.0, value_parser = seconds, allow_negative_numbers = true)]
    pub duration: f64,
    /// Also draw the study (peak x1 against the rate, per case) to this .svg or .png.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct Fig7Args {
    /// Control rate [Hz] (default: the profile's, 1000).
    #[arg(long, value_parser = loop_rate, allow_negative_numbers = true)]
    pub rate: Option<f64>,
    /// Ticks between a sample and the instant its command acts (default: the case files', 0).
    #[arg(long)]
    pub delay_ticks: Option<u32>,
    /// Length of each run [s].
    #[arg(long, default_value_t = 10.0, value_parser = seconds, allow_negative_numbers = true)]
    pub duration: f64,
    /// Write one MCAP recording per run into this directory.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Also draw the figure (one panel per case, x1 of both controllers against x_max) to
    /// this .svg or .png.
    #[arg(long)]
    pub plot: Option<PathBuf>,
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

/// A command line that cannot run as given (exit code 2, as for clap's own usage errors).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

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
        Command::Experiment(ExperimentCommand::Identify(args)) => {
            let cases: Vec<usize> = args.case.map_or((1..=6).collect(), |c| vec![usize::from(c)]);
            let report = identify_experiment::run_cases(&cases, args.rate)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
            }
        }
        Command::Identify(args) => {
            let opts = cartlab::identify::IdentifyOptions { coverage: args.coverage, ..Default::default() };
            let id = cartlab::identify::identify(&args.file, &opts)?;
            // The profile first: a refusal to write it (the file exists) comes before a report
            // that would otherwise look like success.
            if let Some(out) = &args.write_profile {
                cartlab::identify::profile_out::write_profile(&id, out)?;
            }
            if args.json {
                println!("{}", serde_json::to_string_pretty(&id)?);
            } else {
                print!("{}", id.text());
            }
            if let Some(out) = &args.write_profile {
                eprintln!("profile written to {}", out.display());
            }
        }
        Command::Experiment(ExperimentCommand::Rates(args)) => {
            if let Some(out) = &args.plot {
                figure::Format::of(out)?;
            }
            let report = rates::run_rates(args.duration)?;
            if let Some(out) = &args.plot {
                figure::plot_rates(&report, out)?;
                eprintln!("figure written to {}", out.display());
            }
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.table());
            }
        }
        Command::Run(args) => run(args)?,
        Command::Review(args) => cartlab::tui::run_review(&args.file)?,
        Command::Info(args) => {
            let report = cartlab::record::info::info(&args.file)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
                // The text says it in its first lines; a script reading JSON gets it on stderr.
                if let Some(d) = report.recovery.damage_summary() {
                    let _ = writeln!(std::io::stderr(), "warning: {}: {d}", args.file.display());
                }
            } else {
                print!("{}", report.text());
            }
        }
        Command::Emulate(args) => emulate(args)?,
        Command::Plot(args) => {
            let panels = args.panels.iter().map(|p| p.parse()).collect::<Result<Vec<figure::PanelKind>, _>>()?;
            let opts = figure::PlotOptions { from_s: args.from, to_s: args.to, panels, exact: args.exact };
            figure::plot_recording(&args.file, &args.out, &opts)?;
            println!("{}", args.out.display());
        }
        Command::Export(args) => {
            let summary = cartlab::record::export::export_csv(&args.file, &args.csv, &args.topics, args.merged)?;
            // Everything readable is exported; what was lost is said on stderr (exit 0).
            if let Some(w) = summary.warning() {
                let _ = writeln!(std::io::stderr(), "warning: {}: {w}", args.file.display());
            }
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
    if let Some(out) = &args.plot {
        // A bad extension fails before twelve runs, not after.
        figure::Format::of(out)?;
    }
    let (report, traces) =
        fig7::run_fig7_traced(args.rate, args.delay_ticks, args.duration, args.record.as_deref(), args.plot.is_some())?;
    if let Some(out) = &args.plot {
        figure::plot_fig7(&report, &traces, out)?;
        eprintln!("figure written to {}", out.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(())
}

fn run(args: RunArgs) -> Result<()> {
    let mut rig = match &args.rig {
        Some(path) => Rig::load(path)?,
        None => Rig::sim_case(args.case.unwrap_or(1))?,
    };
    LinkOverrides { port: args.port.clone(), bind: args.bind, peer: args.peer }.apply(&mut rig)?;
    if let Some(n) = args.watchdog_periods {
        rig.watchdog_periods = n;
    }
    let profile = load_profile(args.profile.as_ref())?;
    let script = match &args.script {
        Some(p) => Script::load(p)?,
        None => Script::default(),
    };
    if !args.headless && !cartlab::host::on_a_terminal() {
        // Before anything is created: no recording of a console that never drew.
        return Err(UsageError(
            "the console needs a terminal on stdin and stdout: run it in one, or add --headless --duration S".into(),
        )
        .into());
    }
    // The console records every session; headless runs record when asked.
    let record = match (&args.record, args.headless) {
        (Some(p), _) => Some(p.clone()),
        (None, false) => Some(session::default_recording_path()?),
        (None, true) => None,
    };
    let rate_hz = session::loop_rate_hz(&rig, &profile, args.rate)?;
    // The rig file's live view is on for every run of the rig; `--foxglove ADDR` moves it.
    let live_addr = match args.foxglove {
        Some(addr) => Some(addr.or(rig.foxglove).unwrap_or(cartlab::live::DEFAULT_ADDR)),
        None if args.no_foxglove => None,
        None => rig.foxglove,
    };
    let cfg = SessionConfig {
        live_view: live_addr.map(cartlab::live::LiveOptions::at),
        mode: if args.lock_step { LoopMode::LockStep } else { LoopMode::RealTime },
        duration_s: args.duration,
        script,
        record: record.clone(),
        ..SessionConfig::new(rig, profile, rate_hz)
    };
    let stop = shutdown_flag().context("installing the signal handler")?;
    if !args.headless {
        let (summary, recording) = cartlab::tui::run_live(&cfg, stop)?;
        // The terminal may be gone (the session ended because it went away): the closing
        // lines are a courtesy, and a failure to print them is not the session's.
        let mut out = std::io::stdout();
        let _ = writeln!(out, "session ended after {:.1} s ({} ticks)", summary.duration_s, summary.ticks);
        // What the operator checks before leaving the rig: the worst x1 against x_max.
        let _ = writeln!(
            out,
            "max x1 {:.3} cm ({}) against x_max {:.3} cm: {} violation ticks, {} infeasible",
            summary.max_x1_m * 100.0,
            summary.x1_source,
            summary.x_max_m * 100.0,
            summary.violations,
            summary.infeasible_ticks
        );
        if let (Some(r), Some(p)) = (&recording, &record) {
            let _ = writeln!(
                out,
                "recorded {} ({} messages, {:.1} MB); review with: cartlab review {}",
                p.display(),
                r.messages_total,
                r.bytes as f64 / 1e6,
                p.display()
            );
        }
        return recording_outcome(recording.as_ref());
    }
    anyhow::ensure!(args.duration.is_some(), "--headless needs --duration S");
    let session = cfg.build(Some(stop))?;
    if let Some(live) = &session.live {
        eprintln!("live view: ws://{} (Foxglove, read-only)", live.local_addr());
    }
    let (summary, recording, live) = session.run_to_end()?;
    if args.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(r) = &recording {
            v["recording"] = serde_json::to_value(r)?;
        }
        if let Some(l) = &live {
            v["live_view"] = serde_json::to_value(l)?;
        }
        writeln!(std::io::stdout(), "{}", serde_json::to_string_pretty(&v)?).context("writing the summary")?;
    } else {
        let mut text = summary_text(&summary);
        if let (Some(r), Some(path)) = (&recording, &args.record) {
            text +=
                &format!("recording      {} ({} messages, {} dropped)\n", path.display(), r.messages_total, r.dropped);
        }
        if let Some(l) = &live {
            text += &format!(
                "live view      ws://{}: clients {} (stalled and disconnected {}), records dropped {}\n",
                l.addr, l.clients, l.clients_stalled, summary.live_dropped
            );
        }
        write!(std::io::stdout(), "{text}").context("writing the summary")?;
    }
    recording_outcome(recording.as_ref())
}

/// A recording that stopped early fails the command (exit 1) after the summary has printed:
/// the session ran, but its record is not whole.
fn recording_outcome(recording: Option<&cartlab::record::RecordingSummary>) -> Result<()> {
    match recording.and_then(|r| r.error.as_ref().map(|e| (r, e))) {
        Some((r, e)) => Err(anyhow::anyhow!(
            "the recording {} stopped early: {e}; {} messages ({} bytes) kept, readable with cartlab info",
            r.path.display(),
            r.messages_total,
            r.bytes
        )),
        None => Ok(()),
    }
}

fn emulate(args: EmulateArgs) -> Result<()> {
    let rig = match &args.rig {
        Some(path) => Rig::load(path)?,
        None => Rig::sim_case(args.case.unwrap_or(2))?,
    };
    let opts = EmulatorOptions {
        sample_rate_hz: args.rate,
        watchdog_us: args.watchdog_us,
        duration_s: args.duration,
        seed: args.seed,
        faults: Faults {
            drop: args.drop,
            corrupt: args.corrupt,
            garbage: args.garbage,
            delay_ms: args.delay_ms,
            jitter_ms: args.jitter_ms,
            disconnect_after_s: args.disconnect_after,
            reconnect_after_s: args.reconnect_after,
        },
        ..EmulatorOptions::default()
    };
    let emulator = Emulator::new(&rig, opts, args.pty)?;
    let mut port: Box<dyn EmulatorPort> = match (args.pty, args.udp, args.peer) {
        (true, _, _) => Box::new(PtyPort::new(args.link.clone()).on_path(|p| {
            println!("pty {}", p.display());
            let _ = std::io::Write::flush(&mut std::io::stdout());
        })),
        (false, Some(bind), Some(peer)) => {
            let port = UdpPort::bind(bind, peer)?;
            println!("udp {} → console {peer}", port.local_addr()?);
            Box::new(port)
        }
        _ => anyhow::bail!("give --pty, or --udp BIND --peer ADDR"),
    };
    if let Some(link) = &args.link {
        println!("link {}", link.display());
    }
    println!("emulating {} at {} Hz (Ctrl-C to stop)", rig.name, args.rate);
    let stop = shutdown_flag().context("installing the signal handler")?;
    let report = emulator.run(port.as_mut(), &stop)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&report)?);
    }
    Ok(())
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
    if let Some(l) = &s.link {
        out += &format!(
            "link           {} samples, {} missed, {} stale, {} late; bad frames {} (crc {}, framing {}, decode {}, \
             overlong {}); foreign {}; bridge errors {}; down {}× up {}×; ping rtt p50 {:.0} µs p99 {:.0} µs\n",
            l.samples,
            l.missed_samples,
            l.stale_samples,
            l.late_samples,
            l.bad_frames(),
            l.crc_errors,
            l.framing_errors,
            l.decode_errors,
            l.overlong,
            l.foreign_datagrams,
            l.bridge_errors,
            l.disconnects,
            l.reconnects,
            l.rtt_p50_us,
            l.rtt_p99_us
        );
    }
    if s.script_steps_not_run > 0 {
        out += &format!(
            "script         {} intent(s) timed after the session's end were not run\n",
            s.script_steps_not_run
        );
    }
    for e in &s.events {
        out += &format!("event          {:>8.3} s  {:?}: {}\n", e.t_s, e.kind, e.message);
    }
    out
}
