//! The command line's clap definitions: every command's flags, their help, and the value
//! parsers that refuse a flag that could not run (a NaN duration, a rate of 1e9 Hz) before
//! anything starts.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use cartlab::control::ControllerKind;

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
    /// Write the split-conformal quantile of this coverage, in (0, 1), as Δ1max, instead of
    /// the bound that covers every segment of the recording (the default; the report then names
    /// the segments the quantile leaves out).
    #[arg(long, value_parser = coverage, allow_negative_numbers = true)]
    pub coverage: Option<f64>,
    /// The point of the Pareto front to write: conservative (every mass the data support,
    /// the default), balanced (the most guaranteed braking at the input bound) or tight (the
    /// least uncertainty at the recording's typical input).
    #[arg(long, value_parser = pick_name, conflicts_with = "delta2_max")]
    pub pick: Option<cartlab::identify::pick::Pick>,
    /// Write Δ2 ∈ [−X, X] with the Δ1max it needs on the same data, X in (0, 0.95].
    #[arg(long, value_parser = delta2_max, allow_negative_numbers = true)]
    pub delta2_max: Option<f64>,
    /// Write the recorded profile with the identified model and bounds to this file (never
    /// overwritten).
    #[arg(long)]
    pub write_profile: Option<PathBuf>,
    /// With --write-profile: the written profile's controller (default robust-cbf-clf-qp, the
    /// one that uses the bounds; another is written with a warning if it ignores them).
    #[arg(long, requires = "write_profile", value_parser = controller_name)]
    pub controller: Option<cartlab::control::ControllerKind>,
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
/// x_max crossing, `+`/`-` the window (2 s to the whole recording: past 60 s an overview drawn
/// from the preview, with the ticks around the cursor decoded), `?` help, `q` quit. The parameters shown at the cursor
/// are those the recording says were in force there.
#[derive(Debug, Args)]
#[command(
    after_help = "A truncated or damaged recording is reviewed as far as it reads; the header says what was lost \
                  (every chunk is checked beside the screen). Only the chunks around the visible window are decoded: \
                  an hour's recording opens in a fraction of a second."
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
    /// Output figure: .svg or .png (never over an existing file, unless --force).
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
    /// Replace the output if it is an earlier figure of the same format (never a recording,
    /// a profile or any other file, never through a symbolic link).
    #[arg(long)]
    pub force: bool,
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
    /// The x panel's vertical range [mm], `LO,HI` (default: the data's), e.g. `--ylim 8,10.5`
    /// to zoom on the approach to x_max.
    #[arg(long, value_parser = millimetre_range, allow_hyphen_values = true)]
    pub ylim: Option<(f64, f64)>,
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

/// `--coverage`: a fraction strictly between 0 and 1, refused with its range (a negative one
/// was clap's "unexpected argument").
fn coverage(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(c) if c > 0.0 && c < 1.0 => Ok(c),
        Ok(c) => Err(format!("must be a number in (0, 1), got {c}")),
        Err(e) => Err(format!("must be a number in (0, 1): {e}")),
    }
}

/// `--pick`: one of the three names.
fn pick_name(text: &str) -> Result<cartlab::identify::pick::Pick, String> {
    text.parse().map_err(|e: cartlab::identify::pick::UnknownPick| e.to_string())
}

/// `--delta2-max`: a Δ2max in (0, 0.95], refused with its range.
fn delta2_max(text: &str) -> Result<f64, String> {
    let limit = cartlab::identify::pick::DELTA2_MAX_LIMIT;
    match text.parse::<f64>() {
        Ok(x) if x > 0.0 && x <= limit => Ok(x),
        Ok(x) => Err(format!("must be a number in (0, {limit}], got {x}")),
        Err(e) => Err(format!("must be a number in (0, {limit}]: {e}")),
    }
}

/// A controller by its stable name, refused with the names there are.
fn controller_name(text: &str) -> Result<cartlab::control::ControllerKind, String> {
    text.parse().map_err(|e: cartlab::control::UnknownController| e.to_string())
}

/// `LO,HI` in millimetres: finite, `LO < HI`, within ±10 m of the rig's origin.
fn millimetre_range(text: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = text.split_once(',').ok_or_else(|| format!("must be LO,HI in mm, got `{text}`"))?;
    let parse = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{}`: {e}", v.trim()));
    let (lo, hi) = (parse(lo)?, parse(hi)?);
    if !(lo.abs() <= 1e4 && hi.abs() <= 1e4) {
        return Err(format!("must lie within ±10000 mm, got {lo},{hi}"));
    }
    if lo >= hi {
        return Err(format!("LO must be below HI, got {lo},{hi}"));
    }
    Ok((lo, hi))
}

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
