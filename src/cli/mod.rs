//! The command line: one dispatch function per command (the clap definitions are in
//! `args.rs`). Library calls only; errors become `anyhow` here, at the application edge.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};

use cartlab::bridge::emulator::{Emulator, EmulatorOptions, EmulatorPort, Faults, PtyPort, UdpPort};
use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::Script;
use cartlab::experiment::{bench, fig7, identify as identify_experiment, rates, sweep};
use cartlab::figure;
use cartlab::host::shutdown_flag;
use cartlab::rig::Rig;
use cartlab::session::{LinkOverrides, RunChoices};

mod args;
pub use args::*;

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
    // Commands that write files or run experiments: a signal discards an output under way
    // (nothing half written under its name) and stops an experiment's session the orderly way.
    // (`identify` only when it writes: without a file to protect, Ctrl-C stops it at once.)
    let writes = match &cli.command {
        Command::Identify(a) => a.write_profile.is_some(),
        Command::Plot(_) | Command::Export(_) | Command::Experiment(_) | Command::Sweep(_) => true,
        _ => false,
    };
    if writes {
        cartlab::host::catch_interrupts().context("installing the signal handler")?;
    }
    match cli.command {
        Command::Bench(args) => {
            let profile = load_profile(args.profile.as_ref())?;
            let kinds = if args.controller.is_empty() { ControllerKind::ALL.to_vec() } else { args.controller };
            let report = bench::run(&profile, &kinds, args.states, args.warmup).context("building a controller")?;
            print_report(args.json, &report, |r| r.table())?;
        }
        Command::Experiment(ExperimentCommand::Fig7(args)) => experiment_fig7(args)?,
        Command::Experiment(ExperimentCommand::Identify(args)) => {
            let cases: Vec<usize> = args.case.map_or((1..=6).collect(), |c| vec![usize::from(c)]);
            let report = identify_experiment::run_cases(&cases, args.rate)?;
            print_report(args.json, &report, |r| r.table())?;
        }
        Command::Identify(args) => {
            let pick = match (args.pick, args.delta2_max) {
                (_, Some(x)) => cartlab::identify::pick::Pick::Delta2Max(x),
                (Some(p), None) => p,
                (None, None) => cartlab::identify::pick::Pick::Conservative,
            };
            let opts = cartlab::identify::IdentifyOptions::asking(args.coverage).picking(pick);
            let id = cartlab::identify::identify(&args.file, &opts)?;
            // The profile first: a refusal to write it (the file exists) comes before a report
            // that would otherwise look like success.
            if let Some(out) = &args.write_profile {
                let choice = cartlab::identify::profile_out::WriteChoice { controller: args.controller };
                let (_, warnings, replayed) = cartlab::identify::profile_out::write_profile(&id, out, choice)?;
                for w in warnings {
                    eprintln!("warning: {}: {w}", out.display());
                }
                eprintln!("{}: {replayed}", out.display());
            }
            print_report(args.json, &id, |r| r.text())?;
            if let Some(out) = &args.write_profile {
                eprintln!("profile written to {}", out.display());
            } else if args.coverage.is_some() && !id.beyond_quantile.is_empty() {
                // The quantile asked for leaves segments out: say whether that matters.
                let choice = cartlab::identify::profile_out::WriteChoice { controller: args.controller };
                eprintln!("{}", cartlab::identify::profile_out::replay_verdict(&id, choice)?);
            }
        }
        Command::Experiment(ExperimentCommand::Rates(args)) => {
            if let Some(out) = &args.plot {
                figure::check_existing(out, figure::Format::of(out)?, figure::Existing::ReplaceFigure)?;
            }
            let report = rates::run_rates(args.duration)?;
            if let Some(out) = &args.plot {
                figure::plot_rates(&report, out)?;
                eprintln!("figure written to {}", out.display());
            }
            print_report(args.json, &report, |r| r.table())?;
        }
        Command::Run(args) => run(args)?,
        Command::Review(args) => cartlab::tui::run_review(&args.file)?,
        Command::Info(args) => {
            let report = cartlab::record::info::info(&args.file)?;
            if args.json {
                print_report(true, &report, |_| String::new())?;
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
            let opts = figure::PlotOptions {
                from_s: args.from,
                to_s: args.to,
                panels,
                exact: args.exact,
                x_ylim_mm: args.ylim,
            };
            let existing = if args.force { figure::Existing::ReplaceFigure } else { figure::Existing::Refuse };
            figure::plot_recording(&args.file, &args.out, &opts, existing)?;
            println!("{}", args.out.display());
        }
        Command::Export(args) => export(&args)?,
        Command::Sweep(args) => {
            let report = sweep::run_sweep(args.runs, args.seed, args.duration, !args.json)?;
            print_report(args.json, &report, |r| r.summary())?;
        }
    }
    Ok(())
}

/// `cartlab export`: the CSVs, with a progress line on a terminal (an hour's export takes
/// half a minute; none in a pipe), what was lost on stderr (exit 0) and the summary on stdout.
fn export(args: &ExportArgs) -> Result<()> {
    let tty = std::io::stderr().is_terminal();
    let progress = |done: usize, total: usize| {
        if tty {
            let share = 100.0 * done as f64 / total.max(1) as f64;
            let _ = write!(std::io::stderr(), "\rexporting {}: {share:3.0} %", args.file.display());
        }
    };
    let summary =
        cartlab::record::export::export_csv_reporting(&args.file, &args.csv, &args.topics, args.merged, &progress);
    if tty {
        let _ = writeln!(std::io::stderr());
    }
    let summary = summary?;
    // Everything readable is exported; what was lost is said on stderr (exit 0).
    if let Some(w) = summary.warning() {
        let _ = writeln!(std::io::stderr(), "warning: {}: {w}", args.file.display());
    }
    println!("{}", serde_json::to_string(&summary)?);
    Ok(())
}

/// `--case N`: a case that does not exist is a usage error (exit code 2), like any bad flag.
fn sim_case(n: usize) -> Result<Rig> {
    Rig::sim_case(n).map_err(|e| UsageError(e.to_string()).into())
}

/// Prints `report` as pretty JSON (`--json`) or as its text.
fn print_report<T: serde::Serialize>(json: bool, report: &T, text: impl FnOnce(&T) -> String) -> Result<()> {
    if json {
        let mut v = serde_json::to_value(report)?;
        cartlab::vocab::json::ns_for_tools(&mut v);
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", text(report));
    }
    Ok(())
}

fn experiment_fig7(args: Fig7Args) -> Result<()> {
    if let Some(dir) = &args.record {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    if let Some(out) = &args.plot {
        // A bad extension or an output that may not be replaced fails before twelve runs.
        figure::check_existing(out, figure::Format::of(out)?, figure::Existing::ReplaceFigure)?;
    }
    let (report, traces) =
        fig7::run_fig7_traced(args.rate, args.delay_ticks, args.duration, args.record.as_deref(), args.plot.is_some())?;
    if let Some(out) = &args.plot {
        figure::plot_fig7(&report, &traces, out)?;
        eprintln!("figure written to {}", out.display());
    }
    print_report(args.json, &report, |r| r.table())?;
    Ok(())
}

fn run(args: RunArgs) -> Result<()> {
    let rig = match &args.rig {
        Some(path) => Rig::load(path)?,
        None => sim_case(args.case.unwrap_or(1))?,
    };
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
    let choices = RunChoices {
        link: LinkOverrides { port: args.port.clone(), bind: args.bind, peer: args.peer },
        watchdog_periods: args.watchdog_periods,
        rate_hz: args.rate,
        console: !args.headless,
        record: args.record.clone(),
        foxglove: args.foxglove,
        no_foxglove: args.no_foxglove,
        lock_step: args.lock_step,
        duration_s: args.duration,
        script,
    };
    let cfg = choices.session(rig, profile)?;
    let record = cfg.record.clone();
    let stop = shutdown_flag().context("installing the signal handler")?;
    if !args.headless {
        let (summary, recording) = cartlab::tui::run_live(&cfg, stop)?;
        // The terminal may be gone (the session ended because it went away): the closing
        // lines are a courtesy, and a failure to print them is not the session's.
        let mut out = std::io::stdout();
        let _ = writeln!(out, "session ended after {:.1} s ({} ticks)", summary.duration_s, summary.ticks);
        let _ = write!(out, "{}", summary.closing_lines());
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
        cartlab::vocab::json::ns_for_tools(&mut v);
        writeln!(std::io::stdout(), "{}", serde_json::to_string_pretty(&v)?).context("writing the summary")?;
    } else {
        let mut text = summary.text();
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
        None => sim_case(args.case.unwrap_or(2))?,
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
            restart_after_s: None,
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
