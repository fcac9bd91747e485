//! The composition root: the one place a session is put together. Every entry point — the
//! headless run, the console, the headless experiments and sweeps — describes what it wants
//! in a [`SessionConfig`] and gets back a [`Session`]: the backend the rig file names (the
//! simulator or a bridge over its link), the engine with its controllers and estimator, the
//! recorder tap, the live view (`--foxglove`), and the handle the console sends intents on.
//! `Engine::new` is called here and nowhere else in the crate; the rules that tie a session's
//! rate to its rig and the command line's link overrides live here too, so the CLI only parses
//! and hands over.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use thiserror::Error;

use crate::backend::Backend;
use crate::bridge::backend::{BridgeBackend, BridgeExpectations};
use crate::bridge::failsafe::failsafe_msg;
use crate::bridge::transport::{DatagramTransport, SerialLink, Transport, TransportError};
use crate::clock::{Clock, RealClock};
use crate::config::Profile;
use crate::engine::{Engine, EngineError, EngineHandle, EngineOptions, LoopMode, RunSummary, Script};
use crate::live::{LiveError, LiveOptions, LiveServer, LiveSummary};
use crate::record::{RecordError, Recorder, RecordingSummary, SessionInfo};
use crate::rig::{BackendKind, LinkSpec, Rig};
use crate::sim::SimBackend;
use crate::vocab::{RecordMsg, SessionOrigin, Tap};

/// Why a session could not be put together, or did not run to its end.
#[derive(Debug, Error)]
pub enum SessionError {
    /// The engine could not be built (a controller, the loop rate) or its run failed (the backend's start, a panic in the loop).
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// The recording could not be created, written or finished.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The rig's backend could not be set up (a bridge rig without its link table or serial
    /// port, a failsafe that cannot be put in the bridge's units, a simulated plant that cannot
    /// be built from the rig's `[sim]` tables).
    #[error("rig `{rig}`: {reason}")]
    Backend {
        /// The rig's name.
        rig: String,
        /// What is missing or wrong, as the operator reads it.
        reason: String,
    },
    /// The link to the bridge (its serial port or UDP socket) could not be opened.
    #[error(transparent)]
    Link(#[from] TransportError),
    /// The live view (the Foxglove server) could not start: its address in use, or its runtime.
    #[error(transparent)]
    Live(#[from] LiveError),
    /// A command-line option that does not fit the rig file (named with both).
    #[error("{flag}: {reason}")]
    Option {
        /// The option as typed (`--rate`, `--port`, `--bind`, `--peer`).
        flag: &'static str,
        /// Why it does not fit, naming the rig file.
        reason: String,
    },
    /// The directory of the console's default recordings could not be created.
    #[error("creating {path}: {source}")]
    RecordingDir {
        /// The directory (`recordings/`).
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A profile value the rig cannot hold (named by the profile's file and key).
    #[error("{profile}: `{key}`: {reason}")]
    ProfileRig {
        /// The profile file the value comes from.
        profile: PathBuf,
        /// The value's profile key (`targets.x_max`, `targets.x_d`).
        key: &'static str,
        /// Why the rig cannot hold it (against its travel limit `x_hard_m`).
        reason: String,
    },
}

/// Everything a session needs.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// The rig file: its backend (the simulator or a bridge's link), conversions and travel limit.
    pub rig: Rig,
    /// The profile as loaded (model, controller settings, x_max), before it is fitted to the rig
    /// and the rate (`SessionConfig::session_profile`).
    pub profile: Profile,
    /// Loop rate \[Hz\]; a bridge rig runs at its bridge's sample rate instead (`loop_rate_hz`).
    pub rate_hz: f64,
    /// Pacing of a host-paced backend: real time, or lock-step as fast as possible.
    pub mode: LoopMode,
    /// Session time after which the loop stops \[s\]; `None`: until stopped.
    pub duration_s: Option<f64>,
    /// Timed intents applied as the session runs (`--script`).
    pub script: Script,
    /// The MCAP file the session is recorded to; `None`: not recorded.
    pub record: Option<PathBuf>,
    /// Records the recorder's queue holds before its tap drops and counts.
    pub recorder_queue: usize,
    /// Serve the session live to Foxglove (`--foxglove`, the rig's `live.foxglove`).
    pub live_view: Option<LiveOptions>,
}

/// The recorder queue of a live session: about 16 s of ticks at 1 kHz.
pub const DEFAULT_RECORDER_QUEUE: usize = 1 << 14;

/// A built session: the engine (not yet running), its handle and its recorder.
pub struct Session {
    /// The engine, built but not yet running (`Session::run_to_end` runs it).
    pub engine: Engine,
    /// The handle the console sends intents on and stops the engine with.
    pub handle: EngineHandle,
    /// The recording being written, if the session is recorded; finished by `Session::run_to_end`.
    pub recorder: Option<Recorder>,
    /// Recording on (true) or paused: the console's `r` key.
    pub recording_gate: Arc<AtomicBool>,
    /// The live view, serving from the build on; dropping it stops it.
    pub live: Option<LiveServer>,
}

/// A recorder tap that can be paused without touching the engine.
struct GatedTap<T: Tap> {
    inner: T,
    on: Arc<AtomicBool>,
}

impl<T: Tap> Tap for GatedTap<T> {
    fn offer(&self, msg: &RecordMsg) {
        // Intents and events are always recorded; only the tick stream pauses.
        if self.on.load(Ordering::Relaxed) || !matches!(msg, RecordMsg::Tick(_)) {
            self.inner.offer(msg);
        }
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
    fn failure(&self) -> Option<&str> {
        self.inner.failure()
    }
}

/// The command line's replacements for a rig file's link settings (`--port`, `--bind`,
/// `--peer`); each must fit the rig's kind of link.
#[derive(Debug, Clone, Default)]
pub struct LinkOverrides {
    /// `--port`: the serial device, in place of the rig's `serial.port`.
    pub port: Option<PathBuf>,
    /// `--bind`: the console's own UDP address, in place of the rig's `udp.bind`.
    pub bind: Option<std::net::SocketAddr>,
    /// `--peer`: the bridge's UDP address, in place of the rig's `udp.peer`.
    pub peer: Option<std::net::SocketAddr>,
}

impl LinkOverrides {
    /// Writes the given overrides into `rig`'s link; refuses one its kind of link does not have
    /// (any at all on a simulated rig), naming the option and the rig file.
    pub fn apply(&self, rig: &mut Rig) -> Result<(), SessionError> {
        let source = rig.source.display().to_string();
        let wrong = |flag: &'static str, kind: &str| SessionError::Option {
            flag,
            reason: format!("{source} is not a {kind} rig"),
        };
        match &mut rig.link {
            Some(LinkSpec::Serial { port, .. }) => {
                if self.bind.is_some() {
                    return Err(wrong("--bind", "UDP"));
                }
                if self.peer.is_some() {
                    return Err(wrong("--peer", "UDP"));
                }
                if let Some(p) = &self.port {
                    *port = Some(p.clone());
                }
            }
            Some(LinkSpec::Udp { bind, peer, .. }) => {
                if self.port.is_some() {
                    return Err(wrong("--port", "serial"));
                }
                if let Some(b) = self.bind {
                    *bind = b;
                }
                if let Some(p) = self.peer {
                    *peer = p;
                }
            }
            None => {
                for (flag, given) in
                    [("--port", self.port.is_some()), ("--bind", self.bind.is_some()), ("--peer", self.peer.is_some())]
                {
                    if given {
                        return Err(SessionError::Option {
                            flag,
                            reason: format!("{source} is a simulated rig, with no link"),
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// The operator's choices for a run beyond the rig, profile and script files (what
/// `cartlab run`'s flags say), and the policy that turns them into a [`SessionConfig`]: the
/// console records every session to [`default_recording_path`] unless told where (a headless
/// run records only when asked); the rig file's live view is on for every run of the rig
/// unless refused, and `--foxglove` moves it (else to [`crate::live::DEFAULT_ADDR`]);
/// `--watchdog-periods` overrides the rig's; the loop rate is [`loop_rate_hz`]'s.
#[derive(Debug, Clone, Default)]
pub struct RunChoices {
    /// `--port`, `--bind`, `--peer`: replacements for the rig file's link settings.
    pub link: LinkOverrides,
    /// `--watchdog-periods`: consecutive missing samples ridden through before the watchdog
    /// trips, in place of the rig's `safety.watchdog_periods`.
    pub watchdog_periods: Option<u32>,
    /// `--rate` \[Hz\].
    pub rate_hz: Option<f64>,
    /// The console (`true`) or a headless run.
    pub console: bool,
    /// `--record FILE`: the MCAP file to record to; `None`: the console's default path, or no
    /// recording for a headless run.
    pub record: Option<PathBuf>,
    /// `--foxglove [ADDR]`: `Some(None)` asks for the live view at the rig's or the default
    /// address.
    pub foxglove: Option<Option<std::net::SocketAddr>>,
    /// `--no-foxglove`: no live view for this run, whatever the rig file's `live.foxglove` says.
    pub no_foxglove: bool,
    /// `--lock-step`: a headless run as fast as possible instead of in real time.
    pub lock_step: bool,
    /// `--duration` \[s\]: session time after which the run stops; `None`: until stopped.
    pub duration_s: Option<f64>,
    /// `--script`: the timed intents to run.
    pub script: Script,
}

impl RunChoices {
    /// The session these choices make of `rig` and `profile`.
    pub fn session(self, mut rig: Rig, profile: Profile) -> Result<SessionConfig, SessionError> {
        self.link.apply(&mut rig)?;
        if let Some(n) = self.watchdog_periods {
            rig.watchdog_periods = n;
        }
        let record = match (self.record, self.console) {
            (Some(p), _) => Some(p),
            (None, true) => Some(default_recording_path(&rig)?),
            (None, false) => None,
        };
        let rate_hz = loop_rate_hz(&rig, &profile, self.rate_hz)?;
        let live_addr = match self.foxglove {
            Some(addr) => Some(addr.or(rig.foxglove).unwrap_or(crate::live::DEFAULT_ADDR)),
            None if self.no_foxglove => None,
            None => rig.foxglove,
        };
        Ok(SessionConfig {
            live_view: live_addr.map(LiveOptions::at),
            mode: if self.lock_step { LoopMode::LockStep } else { LoopMode::RealTime },
            duration_s: self.duration_s,
            script: self.script,
            record,
            ..SessionConfig::new(rig, profile, rate_hz)
        })
    }
}

/// The loop rate of a session on `rig`: a bridge samples at its own rate (the rig file's,
/// which its Hello must confirm), so `--rate` may only repeat it; the simulator runs at
/// `--rate`, else the profile's rate.
pub fn loop_rate_hz(rig: &Rig, profile: &Profile, requested_hz: Option<f64>) -> Result<f64, SessionError> {
    match &rig.link {
        Some(link) => {
            let hz = f64::from(link.sample_rate_hz());
            if requested_hz.is_some_and(|r| r != hz) {
                return Err(SessionError::Option {
                    flag: "--rate",
                    reason: format!(
                        "the bridge of {} samples at {hz} Hz (its rig file); the loop runs at the bridge's rate",
                        rig.source.display()
                    ),
                });
            }
            Ok(hz)
        }
        None => Ok(requested_hz.unwrap_or(profile.loop_rate_hz)),
    }
}

/// Where the console records a session on `rig` when not told: `recordings/` (created if
/// need be), named by the local date and time and what ran
/// (`cartlab-2026-12-21T18-26-52-case2.mcap`), with `-2`, `-3`, … added rather than
/// overwriting a recording of the same second.
pub fn default_recording_path(rig: &Rig) -> Result<PathBuf, SessionError> {
    recording_path_in(&PathBuf::from("recordings"), rig)
}

/// [`default_recording_path`] under `dir`.
fn recording_path_in(dir: &std::path::Path, rig: &Rig) -> Result<PathBuf, SessionError> {
    let dir = dir.to_path_buf();
    std::fs::create_dir_all(&dir).map_err(|source| SessionError::RecordingDir { path: dir.clone(), source })?;
    let stem = format!("cartlab-{}-{}", crate::host::local_time_for_file_names(), recording_label(rig));
    let mut path = dir.join(format!("{stem}.mcap"));
    let mut n = 2;
    while path.exists() {
        path = dir.join(format!("{stem}-{n}.mcap"));
        n += 1;
    }
    Ok(path)
}

/// What ran, for a file name: a shipped case as `caseN`, else the rig file's stem, kept to
/// letters, digits, `-` and `_`.
fn recording_label(rig: &Rig) -> String {
    let stem = rig.source.file_stem().map_or_else(|| "rig".into(), |s| s.to_string_lossy().into_owned());
    let stem = stem.strip_prefix("embedded:").unwrap_or(&stem);
    let stem = stem.strip_prefix("sim-").unwrap_or(stem);
    let label: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '-' }).collect();
    if label.is_empty() { "rig".into() } else { label }
}

/// `profile` as a session on `rig` runs it at `rate_hz` (spec §9): the loop's period, the rig's
/// command delay, and what its estimator knows — the velocity's lag (half a period of the
/// backward difference plus the low-pass's `(1 − α)/α` periods), the position's error (half an
/// encoder count, and four standard deviations of a simulated encoder's noise) — and the
/// travel limit that bounds where the nominal spring can act against braking.
pub fn profile_on_rig(rig: &Rig, profile: &Profile, rate_hz: f64) -> Profile {
    let t = 1.0 / rate_hz;
    let alpha = 1.0 - (-std::f64::consts::TAU * rig.velocity_cutoff_hz * t).exp();
    let lag = t / 2.0 + if alpha > 1e-9 { t * (1.0 - alpha) / alpha } else { 0.0 };
    let noise_counts = rig.sim.as_ref().map_or(0.0, |s| s.encoder_noise_counts_rms);
    let position_error = (0.5 + 4.0 * noise_counts) / rig.conv.counts_per_m[0];
    let mut p = profile.sampled_at(rate_hz, rig.command_delay_ticks(), lag, position_error);
    p.settings.sampling.travel_m = rig.x_hard_m;
    p
}

/// Builds an engine over any backend: the one call of `Engine::new` in the crate.
pub fn assemble(
    backend: Box<dyn Backend>,
    clock: Box<dyn Clock>,
    rig: &Rig,
    profile: &Profile,
    opts: EngineOptions,
) -> Result<(Engine, EngineHandle), EngineError> {
    Engine::new(backend, clock, rig, profile, opts)
}

/// The engine over the built-in simulator of `rig` (`--sim`, experiments, tests). A rig whose
/// `[sim]` tables the plant cannot be built from is a backend that cannot be set up, named by
/// the rig.
pub fn sim_engine(
    rig: &Rig,
    profile: &Profile,
    opts: EngineOptions,
    clock: Box<dyn Clock>,
) -> Result<(Engine, EngineHandle), SessionError> {
    let backend = SimBackend::new(rig, opts.rate_hz, format!("SIM {}", rig.name))
        .map_err(|e| SessionError::Backend { rig: rig.name.clone(), reason: format!("simulated plant: {e}") })?;
    Ok(assemble(Box::new(backend), clock, rig, profile, opts)?)
}

impl SessionConfig {
    /// A session of `profile` on `rig` at `rate_hz`, real time, unrecorded and without a live
    /// view (the fields say how to change each).
    pub fn new(rig: Rig, profile: Profile, rate_hz: f64) -> Self {
        Self {
            rig,
            profile,
            rate_hz,
            mode: LoopMode::RealTime,
            duration_s: None,
            script: Script::default(),
            record: None,
            recorder_queue: DEFAULT_RECORDER_QUEUE,
            live_view: None,
        }
    }

    /// How a recording and the live view describe this session: the rig and its backend, the
    /// settings as run at `rate_hz`, the rig and profile texts, and the start time (now).
    pub fn session_info(&self) -> SessionInfo {
        SessionInfo {
            rig_name: self.rig.name.clone(),
            rig_source: self.rig.source.display().to_string(),
            backend: match &self.rig.link {
                Some(LinkSpec::Serial { port, baud, sample_rate_hz }) => format!(
                    "serial {} at {baud} baud, {sample_rate_hz} Hz",
                    port.as_ref().map_or("(no port)".to_string(), |p| p.display().to_string())
                ),
                Some(LinkSpec::Udp { bind, peer, sample_rate_hz }) => {
                    format!("udp {bind} ↔ bridge {peer}, {sample_rate_hz} Hz")
                }
                None => "simulator".into(),
            },
            profile_source: self.profile.source.display().to_string(),
            // The settings in force at the start as JSON, so a review reads what ran (input
            // bounds, gains) from the recording itself rather than from today's profile.
            profile: serde_json::to_string_pretty(&self.session_profile(self.rate_hz).settings)
                .unwrap_or_else(|_| format!("{:#?}", self.profile.settings)),
            cartlab_version: env!("CARGO_PKG_VERSION").to_string(),
            // What the controllers ran: the profile at this rate, the rig's delay filled in.
            settings: serde_json::to_string(&self.session_profile(self.rate_hz).settings).unwrap_or_default(),
            settings_schema: serde_json::to_string(&schemars::schema_for!(crate::control::QpSettings))
                .unwrap_or_default(),
            x_max_m: self.profile.x_max,
            model: serde_json::to_string(&self.profile.model).unwrap_or_default(),
            profile_text: self.profile.text.clone(),
            rig_text: self.rig.text.clone(),
            rate_hz: self.rate_hz,
            start_unix_ns: crate::vocab::origin::unix_now_ns(),
        }
    }

    /// The profile as this session runs it at `rate_hz` ([`profile_on_rig`]).
    pub fn session_profile(&self, rate_hz: f64) -> Profile {
        profile_on_rig(&self.rig, &self.profile, rate_hz)
    }

    /// The safe set and the target must lie inside the rig's travel limit: an `x_max` at or
    /// beyond `x_hard_m` would let the cart reach the limit before the barrier holds it.
    fn check_profile_fits_rig(&self) -> Result<(), SessionError> {
        let (p, r) = (&self.profile, &self.rig);
        let cm = |m: f64| format!("{:.2} cm", m * 100.0);
        let refuse = |key, what: String| SessionError::ProfileRig {
            profile: p.source.clone(),
            key,
            reason: format!("{what} the travel limit x_hard_m = {} of {}", cm(r.x_hard_m), r.source.display()),
        };
        if p.x_max < crate::config::X_MAX_ABOVE_START_MIN_M {
            return Err(SessionError::ProfileRig {
                profile: p.source.clone(),
                key: "targets.x_max",
                reason: crate::config::x_max_below_start(p.x_max),
            });
        }
        if p.x_max >= r.x_hard_m {
            return Err(refuse("targets.x_max", format!("{} is at or beyond", cm(p.x_max))));
        }
        if p.settings.y_d.iter().any(|x| x.abs() >= r.x_hard_m) {
            return Err(refuse("targets.x_d", format!("{} is beyond", cm(p.settings.y_d[0]))));
        }
        // spec §9.7: the hold gap at this session's rate and the rig's delay must leave the
        // held cart inside the travel.
        let session = self.session_profile(self.rate_hz);
        if let Ok(c) = session.controller()
            && let Some(gap) = c.hold_gap(&session.settings)
            && p.x_max - gap <= -r.x_hard_m
        {
            return Err(SessionError::ProfileRig {
                profile: p.source.clone(),
                key: "targets.x_max",
                reason: format!(
                    "{} at {} Hz with a {}-tick delay ({})",
                    crate::engine::hold_gap_reason(p.x_max, gap, r.x_hard_m),
                    self.rate_hz,
                    r.command_delay_ticks(),
                    r.source.display()
                ),
            });
        }
        Ok(())
    }

    /// Opens the rig's link to its bridge; returns the backend and the bridge's sample rate.
    fn bridge_backend(&self, clock: &dyn Clock) -> Result<(BridgeBackend, u32), SessionError> {
        let fail = |reason: String| SessionError::Backend { rig: self.rig.name.clone(), reason };
        let link = self.rig.link.as_ref().ok_or_else(|| fail("no [serial] or [udp] table".into()))?;
        let rate = link.sample_rate_hz();
        // Protocol 1.1's failsafe in the bridge's units: needs the profile's nominal mass
        // (the braking gain's stability check) and the bridge's rate.
        let failsafe = self
            .rig
            .failsafe
            .as_ref()
            .map(|f| failsafe_msg(f, &self.rig.conv, rate, self.profile.model.mass_kg))
            .transpose()
            .map_err(|e| fail(e.to_string()))?;
        let transport: Box<dyn Transport> = match link {
            LinkSpec::Serial { port: Some(port), baud, .. } => {
                Box::new(SerialLink::open(port, *baud)?.with_clock(clock.clone_box()))
            }
            LinkSpec::Serial { port: None, .. } => {
                return Err(fail("no serial port: give --port PATH or set serial.port in the rig file".into()));
            }
            LinkSpec::Udp { bind, peer, .. } => {
                Box::new(DatagramTransport::bind(*bind, *peer)?.with_clock(clock.clone_box()))
            }
        };
        let expect = BridgeExpectations::of(&self.rig, rate).with_failsafe(failsafe);
        Ok((BridgeBackend::with_clock(transport, expect, clock.clone_box()), rate))
    }

    /// Builds the session on the host's clock and wires `stop` into it.
    pub fn build(&self, stop: Option<Arc<AtomicBool>>) -> Result<Session, SessionError> {
        self.build_with_clock(Box::new(RealClock), stop)
    }

    /// Builds the backend the rig names, the engine on `clock` (with the recorder tap when
    /// recording) and wires `stop` into it.
    pub fn build_with_clock(
        &self,
        clock: Box<dyn Clock>,
        stop: Option<Arc<AtomicBool>>,
    ) -> Result<Session, SessionError> {
        self.check_profile_fits_rig()?;
        let mut opts = EngineOptions {
            rate_hz: self.rate_hz,
            mode: self.mode,
            duration_s: self.duration_s,
            script: self.script.clone(),
            // A bridge paces the loop; the loop thread still wants the CPU when a sample lands.
            realtime_priority: self.mode == LoopMode::RealTime || self.rig.backend != BackendKind::Sim,
        };
        let (mut engine, mut handle) = match self.rig.backend {
            BackendKind::Sim => sim_engine(&self.rig, &self.session_profile(opts.rate_hz), opts, clock)?,
            BackendKind::Serial | BackendKind::Udp => {
                let (backend, rate) = self.bridge_backend(clock.as_ref())?;
                // The bridge's rate is the loop's rate (its Hello must agree).
                opts.rate_hz = f64::from(rate);
                let profile = self.session_profile(opts.rate_hz);
                assemble(Box::new(backend), clock, &self.rig, &profile, opts)?
            }
        };
        if let Some(stop) = stop {
            engine.share_stop_flag(&mut handle, stop);
        }
        let recording_gate = Arc::new(AtomicBool::new(true));
        // One time 0 for the recording and the live view, so their log times agree: estimated
        // now, the loop's own start once the engine begins it (module `vocab::origin`).
        let info = (self.record.is_some() || self.live_view.is_some()).then(|| self.session_info());
        let origin = info.as_ref().map(|i| SessionOrigin::new(i.start_unix_ns));
        if let Some(origin) = &origin {
            engine.share_origin(origin.clone());
        }
        // The live view first: a taken port then fails before a recording file exists.
        let live = match (self.live_view, &origin) {
            (Some(opts), Some(origin)) => {
                let (server, tap) = LiveServer::start(opts, &format!("cartlab {}", self.rig.name), origin.clone())?;
                engine.add_tap(Box::new(tap));
                Some(server)
            }
            _ => None,
        };
        let recorder = match (&self.record, &info, &origin) {
            (Some(path), Some(info), Some(origin)) => {
                let r = Recorder::create_for_session(path, info, self.recorder_queue, origin.clone())?;
                engine.add_tap(Box::new(GatedTap { inner: r.tap(), on: recording_gate.clone() }));
                Some(r)
            }
            _ => None,
        };
        Ok(Session { engine, handle, recorder, recording_gate, live })
    }
}

/// Runs a session without the console UI until its duration or `stop`; finalises the
/// recording whatever happened in the loop.
pub fn run_headless(
    cfg: &SessionConfig,
    stop: Arc<AtomicBool>,
) -> Result<(RunSummary, Option<RecordingSummary>), SessionError> {
    cfg.build(Some(stop))?.run_to_end().map(|(summary, recording, _)| (summary, recording))
}

impl Session {
    /// Runs the engine until its duration or stop flag, then finishes the recording and the
    /// live view (which serves until the engine's last records are out), whatever happened in
    /// the loop.
    pub fn run_to_end(self) -> Result<(RunSummary, Option<RecordingSummary>, Option<LiveSummary>), SessionError> {
        let Session { engine, recorder, live, .. } = self;
        let outcome = engine.run();
        let recording = recorder.map(Recorder::finish).transpose();
        let live = live.map(LiveServer::finish);
        let recording = recording?;
        Ok((outcome?, recording, live))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_default_recording_is_named_by_local_time_and_what_ran_and_never_overwrites() {
        let dir = std::env::temp_dir().join(format!("cartlab-names-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let case2 = Rig::sim_case(2).expect("case 2");
        let first = recording_path_in(&dir, &case2).expect("a path");
        let name = first.file_name().and_then(|n| n.to_str()).expect("utf-8").to_string();
        // cartlab-YYYY-MM-DDTHH-MM-SS-case2.mcap
        let stamp = name.strip_prefix("cartlab-").and_then(|n| n.strip_suffix("-case2.mcap")).expect(&name);
        assert_eq!(stamp.len(), 19, "{name}");
        assert!(stamp.chars().enumerate().all(|(i, c)| match i {
            4 | 7 | 13 | 16 => c == '-',
            10 => c == 'T',
            _ => c.is_ascii_digit(),
        }));
        std::fs::write(&first, b"taken").expect("write");
        let second = recording_path_in(&dir, &case2).expect("a path");
        // Unless the second turned between the two calls, the same stem gets `-2`.
        let turned = !second.to_string_lossy().contains(stamp);
        assert!(turned || second.to_string_lossy().ends_with("-case2-2.mcap"), "{}", second.display());
        assert_ne!(first, second);
        let mut rig = case2.clone();
        rig.source = PathBuf::from("rigs/my rig (2).toml");
        assert_eq!(recording_label(&rig), "my-rig--2-");
        rig.source = PathBuf::from("rigs/ecp210-daq.toml");
        assert_eq!(recording_label(&rig), "ecp210-daq");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
