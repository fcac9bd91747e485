//! The operator console: the live screen over a running engine, and the review of a
//! recording. The UI thread draws at ~30 FPS from the records the engine's tap hands it and
//! sends intents on the engine's bounded queue; it holds nothing the loop waits for.

pub mod app;
pub mod decimation;
pub mod input;
pub mod log;
pub mod log_filter;
pub mod review;
pub mod view;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, DisableMouseCapture, EnableMouseCapture, Event, KeyEventKind};
use ratatui::crossterm::execute;
use thiserror::Error;

use crate::engine::{Intent, RunSummary};
use crate::record::{RecordError, RecordingSummary};
use crate::rig::LinkSpec;
use crate::session::{SessionConfig, SessionError};
use crate::vocab::ChannelTap;
use crate::vocab::IntentSource;
use app::{Action, App, Header, Mode};

/// Why the console (live or review) could not start or ended in error.
#[derive(Debug, Error)]
pub enum TuiError {
    /// The session could not be built from its configuration (live).
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The recording could not be read (review).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The terminal failed (raw mode, drawing, input), or the engine thread could not be started.
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
    /// The engine thread or the console's screen panicked; in review, also the embedded profile failing to load.
    #[error("the engine thread died: {0}")]
    Engine(String),
}

const FRAME: Duration = Duration::from_millis(33);

/// Puts the terminal back however the console ends (normal exit, error, panic unwinding).
/// Quietly: on a terminal that went away every write fails, and a report of that on the
/// same dead terminal would itself fail — which `eprintln!` turns into a panic, and a panic
/// there into an abort that would leave the recording unfinished.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = execute!(std::io::stdout(), DisableMouseCapture);
        let _ = ratatui::try_restore();
    }
}

/// Raw mode, the alternate screen and mouse capture, without ratatui's panic hook (which
/// reports a failed restore with `eprintln!`, see [`TerminalGuard`]); the guard restores.
fn open_terminal() -> Result<(ratatui::DefaultTerminal, TerminalGuard), std::io::Error> {
    ratatui::crossterm::terminal::enable_raw_mode()?;
    let guard = TerminalGuard;
    execute!(std::io::stdout(), ratatui::crossterm::terminal::EnterAlternateScreen, EnableMouseCapture)?;
    let terminal = ratatui::Terminal::new(ratatui::backend::CrosstermBackend::new(std::io::stdout()))?;
    Ok((terminal, guard))
}

/// Runs `f` on the console's terminal and puts the terminal back on every way out. The
/// `Terminal` is not dropped but forgotten: its drop shows the cursor and reports a failure
/// to do so with `eprintln!` (a panic on a terminal that went away).
fn with_terminal<R>(f: impl FnOnce(&mut ratatui::DefaultTerminal) -> Result<R, TuiError>) -> Result<R, TuiError> {
    let (mut terminal, guard) = open_terminal()?;
    let out = f(&mut terminal);
    let _ = terminal.show_cursor();
    std::mem::forget(terminal);
    drop(guard);
    out
}

/// Runs the live console until `q` (or a signal raises `stop`). Returns the engine's summary.
pub fn run_live(
    cfg: &SessionConfig,
    stop: Arc<AtomicBool>,
) -> Result<(RunSummary, Option<RecordingSummary>), TuiError> {
    // In the console a script does not arm by itself: each arming step asks the operator.
    let (script, script_arms) = cfg.script.without_arms();
    let cfg = &SessionConfig { script, ..cfg.clone() };
    let mut session = cfg.build(Some(stop.clone()))?;
    let capacity = (cfg.rate_hz * 60.0) as usize + 16;
    let (tap, rx, _) = ChannelTap::new(capacity);
    session.engine.add_tap(Box::new(tap));
    let handle = session.handle.clone();
    let gate = session.recording_gate.clone();
    let header = Header {
        backend: match &cfg.rig.link {
            Some(LinkSpec::Serial { port, .. }) => {
                format!("serial {}", port.as_ref().map(|p| p.display().to_string()).unwrap_or_default())
            }
            Some(LinkSpec::Udp { peer, .. }) => format!("UDP DAQ {peer}"),
            None => format!("SIM {}", cfg.rig.name),
        } + &session.live.as_ref().map(|l| format!(" · live ws://{}", l.local_addr())).unwrap_or_default(),
        rate_hz: cfg.rate_hz,
        recording: cfg.record.as_ref().map(|p| p.display().to_string()),
        recording_bytes: 0,
    };
    let mut app = App::new(Mode::Live, header, cfg.profile.settings.clone(), cfg.profile.x_max, capacity);
    app.script_arms = script_arms.into();
    let engine = session.engine;
    let thread = std::thread::Builder::new().name("cartlab-engine".into()).spawn(move || engine.run())?;

    // Whatever ends the screen — `q`, a signal, a terminal that went away (an ssh session
    // dropped: its writes fail) — the engine is stopped with its zero command and the
    // recording finished before the error, if any, is returned.
    // A panic while drawing must not skip the shutdown below either: it is caught, the
    // engine stopped and the recording finished, and then it is reported.
    let ui = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        with_terminal(|terminal| {
            let mut next_frame = Instant::now();
            let mut table_top = 0;
            'ui: loop {
                if stop.load(Ordering::Relaxed) || thread.is_finished() {
                    break;
                }
                // Our own wait on the terminal first: on one that hung up (an ssh session dropped,
                // `tmux kill-session`) the terminal library sees input for ever and never returns,
                // so the loop would not see the SIGHUP that came with it. At most a frame's worth
                // of input between two looks at the stop flag.
                let wait = next_frame.saturating_duration_since(Instant::now());
                if crate::host::wait_for_terminal(wait) == crate::host::TerminalWait::Gone {
                    break 'ui;
                }
                let mut budget = 256;
                while budget > 0 && !stop.load(Ordering::Relaxed) && event::poll(Duration::ZERO)? {
                    budget -= 1;
                    let actions = match event::read()? {
                        Event::Key(k) if k.kind != KeyEventKind::Release => input::handle_key(&mut app, k),
                        Event::Mouse(m) => input::handle_mouse(&mut app, m, table_top),
                        _ => vec![],
                    };
                    for a in actions {
                        match a {
                            Action::Intent(i) => {
                                if let Err(e) = handle.send(i, IntentSource::Operator) {
                                    app.status = Some(format!("refused: {i} — {e}"));
                                }
                            }
                            Action::Quit => break 'ui,
                            Action::ToggleRecording => {
                                if let Some(why) = app.toggle_recording() {
                                    app.status = Some(why);
                                }
                                gate.store(app.recording_on, Ordering::SeqCst);
                            }
                            Action::ExportWindow | Action::FigureWindow => {
                                app.status = Some("export and figures are review-mode keys".into())
                            }
                        }
                    }
                }
                for msg in rx.try_iter() {
                    app.ingest(&msg);
                }
                gate.store(app.recording_on, Ordering::SeqCst);
                app.ask_due_script_arm();
                if let Some(p) = &cfg.record {
                    app.header.recording_bytes = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
                }
                terminal.draw(|f| {
                    table_top = view::table_top(f.area());
                    view::draw(f, &app);
                })?;
                next_frame += FRAME;
                if next_frame < Instant::now() {
                    next_frame = Instant::now() + FRAME;
                }
            }
            Ok(())
        })
    }))
    .unwrap_or_else(|_| Err(TuiError::Engine("the console's screen panicked".into())));
    // Disarm, zero (the engine sends it on its way out), finish the recording.
    let _ = handle.send(Intent::Disarm, IntentSource::Operator);
    std::thread::sleep(Duration::from_millis(20));
    handle.stop();
    let summary = thread.join().map_err(|_| TuiError::Engine("panicked".into()));
    let recording = session.recorder.map(|r| r.finish()).transpose();
    ui?;
    let summary = summary?.map_err(SessionError::from)?;
    Ok((summary, recording?))
}

/// The review's first screen of a recording (complete, cut or damaged), every chunk
/// verified so the header says what was lost: the state `run_review` shows first, for a
/// caller without a terminal. Its points are those around the first window; moving the
/// cursor beyond them needs the [`review::Reviewer`] itself, which `run_review` keeps.
pub fn review_app(path: &Path) -> Result<App, TuiError> {
    let file = crate::record::RecordingFile::open(path)?;
    let index = file.index()?;
    let (mut reviewer, mut app) = review::Reviewer::open(&index, path)?;
    match index.verify_chunks(&AtomicBool::new(false)) {
        Some(damaged) => reviewer.checked(damaged),
        None => reviewer.not_checked("the chunk check ended without a verdict"),
    }
    app.header.recording = Some(reviewer.header_line());
    Ok(app)
}

/// Writes the points of the visible window to a CSV beside the recording; returns its path.
pub fn export_window(app: &App, recording: &Path) -> Result<PathBuf, std::io::Error> {
    let (t0, t1) = view::time_window(app);
    if app.is_overview() {
        // The overview's points are the preview's extremes, not ticks: no CSV of them.
        let widest = app.review.as_ref().map_or(app::FULL_RATE_WINDOW_S, |r| r.full_rate_window_s);
        return Err(std::io::Error::other(format!(
            "the overview is not ticks: zoom to {widest:.0} s or less (+) to export the window, or use cartlab export"
        )));
    }
    let out = recording.with_extension(format!("window-{t0:.3}-{t1:.3}.csv"));
    // Whole or not at all (crate::output): nothing under the name until the last row is in.
    let mut w =
        crate::output::WholeFile::create(&out, crate::output::Overwrite::Refuse).map_err(std::io::Error::other)?;
    writeln!(w, "t_s,tick,controller,x1_m,x2_m,x_d_m,x_max_m,delta_slack_m2_s3,u_n,v_m2_s2,h_m,w_monitor_unitless")?;
    let (lo, hi) = decimation::window(&app.series, t0, t1);
    for p in app.series.range(lo..hi) {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            p.t_s,
            p.tick,
            p.controller.map(|k| k.name()).unwrap_or(""),
            p.x1,
            p.x2.map(|v| v.to_string()).unwrap_or_default(),
            p.x_d,
            p.x_max,
            p.delta,
            p.u,
            p.v,
            p.h,
            p.w
        )?;
    }
    w.finish().map_err(std::io::Error::other)?;
    Ok(out)
}

/// Review's `f`: the visible window of `recording` drawn by the figure module (the same
/// figure as `cartlab plot --from --to`), as PNG and SVG beside the recording.
pub fn figure_window(app: &App, recording: &Path) -> Result<(PathBuf, PathBuf), crate::figure::FigureError> {
    let (t0, t1) = view::time_window(app);
    let first = app.t_start();
    let last = app.t_end();
    let opts = crate::figure::PlotOptions {
        from_s: Some(t0.max(first)),
        to_s: Some(t1.min(last)),
        ..crate::figure::PlotOptions::default()
    };
    let stem = format!("window-{:.3}-{:.3}", t0.max(first), t1.min(last));
    let (png, svg) = (recording.with_extension(format!("{stem}.png")), recording.with_extension(format!("{stem}.svg")));
    let refuse = crate::figure::Existing::Refuse;
    crate::figure::plot_recording(recording, &png, &opts, refuse)?;
    crate::figure::plot_recording(recording, &svg, &opts, refuse)?;
    Ok((png, svg))
}

/// Runs review mode on a recording until `q`. The screen comes up from the recording's
/// index, preview and sparse topics (`review`); every chunk is verified beside it, on a
/// thread of its own, and the header says what was lost when that ends.
pub fn run_review(path: &Path) -> Result<(), TuiError> {
    let file = crate::record::RecordingFile::open(path)?;
    let index = file.index()?;
    let (mut reviewer, mut app) = review::Reviewer::open(&index, path)?;
    let index = &index;
    let stop = AtomicBool::new(false);
    let stop = &stop;
    std::thread::scope(|scope| {
        let (tx, verified) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new().name("cartlab-verify".into()).spawn_scoped(scope, move || {
            // A pool of one: the window's decoding (the global pool) never waits behind it.
            let damaged = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(pool) => pool.install(|| index.verify_chunks(stop)),
                Err(_) => index.verify_chunks(stop),
            };
            let _ = tx.send(damaged);
        });
        if let Err(e) = spawned {
            reviewer.not_checked(&format!("the chunk check could not start: {e}"));
        }
        /// Ends the check however the screen ends (`q`, an error, a panic unwinding): the
        /// scope joins its thread, which must not keep the process for the rest of the file.
        struct StopOnDrop<'a>(&'a AtomicBool);
        impl Drop for StopOnDrop<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::Relaxed);
            }
        }
        let _stop = StopOnDrop(stop);
        with_terminal(|terminal| review_loop(terminal, &mut app, &mut reviewer, path, &verified))
    })
}

fn review_loop(
    terminal: &mut ratatui::DefaultTerminal,
    app: &mut App,
    reviewer: &mut review::Reviewer<'_>,
    path: &Path,
    verified: &std::sync::mpsc::Receiver<Option<Vec<crate::record::reader::Skip>>>,
) -> Result<(), TuiError> {
    let mut waiting = true;
    loop {
        if waiting {
            match verified.try_recv() {
                Ok(Some(damaged)) => reviewer.checked(damaged),
                // Cut short (not while the screen runs), or its thread gone without a verdict.
                Ok(None) | Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    reviewer.not_checked("the chunk check ended without a verdict")
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {}
            }
            if !reviewer.checking() {
                app.header.recording = Some(reviewer.header_line());
                waiting = false;
            }
        }
        reviewer.refresh(app)?;
        terminal.draw(|f| view::draw(f, app))?;
        // As in the live console: a terminal that went away ends the review.
        match crate::host::wait_for_terminal(FRAME) {
            crate::host::TerminalWait::Gone => return Ok(()),
            crate::host::TerminalWait::Quiet => continue,
            crate::host::TerminalWait::Input => {}
        }
        if !event::poll(Duration::ZERO)? {
            continue;
        }
        let actions = match event::read()? {
            Event::Key(k) if k.kind != KeyEventKind::Release => input::handle_key(app, k),
            Event::Mouse(m) => input::handle_mouse(app, m, 0),
            _ => vec![],
        };
        for a in actions {
            match a {
                Action::Quit => return Ok(()),
                Action::ExportWindow => {
                    app.status = Some(match export_window(app, path) {
                        Ok(p) => format!("exported {}", p.display()),
                        Err(e) => format!("export failed: {e}"),
                    })
                }
                Action::FigureWindow => {
                    app.status = Some(match figure_window(app, path) {
                        Ok((png, svg)) => format!("figure written to {} and {}", png.display(), svg.display()),
                        Err(e) => format!("figure failed: {e}"),
                    })
                }
                Action::Intent(_) | Action::ToggleRecording => {}
            }
        }
    }
}
