//! A console session: the rig, the profile, the engine and its recorder, put together the
//! same way for headless runs and for the console UI.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use thiserror::Error;

use crate::bridge::console::{BridgeBackend, BridgeExpectations};
use crate::bridge::transport::{DatagramTransport, SerialLink, Transport, TransportError};
use crate::config::Profile;
use crate::engine::clock::RealClock;
use crate::engine::{Engine, EngineError, EngineHandle, EngineOptions, LoopMode, RunSummary, Script, Tap, sim_engine};
use crate::record::{RecordError, RecordMsg, Recorder, RecordingSummary, SessionInfo};
use crate::rig::{BackendKind, LinkSpec, Rig};

#[derive(Debug, Error)]
pub enum SessionError {
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("rig `{rig}`: {reason}")]
    Backend { rig: String, reason: String },
    #[error(transparent)]
    Link(#[from] TransportError),
}

/// Everything a session needs.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub rig: Rig,
    pub profile: Profile,
    pub rate_hz: f64,
    pub mode: LoopMode,
    pub duration_s: Option<f64>,
    pub script: Script,
    pub record: Option<PathBuf>,
}

/// A built session: the engine (not yet running), its handle and its recorder.
pub struct Session {
    pub engine: Engine,
    pub handle: EngineHandle,
    pub recorder: Option<Recorder>,
    /// Recording on (true) or paused: the console's `r` key.
    pub recording_gate: Arc<AtomicBool>,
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
}

impl SessionConfig {
    pub fn session_info(&self) -> SessionInfo {
        SessionInfo {
            rig_name: self.rig.name.clone(),
            rig_source: self.rig.source.display().to_string(),
            backend: match &self.rig.link {
                Some(link) => format!("{:?} {link:?}", self.rig.backend),
                None => format!("{:?}", self.rig.backend),
            },
            profile_source: self.profile.source.display().to_string(),
            profile: format!("{:#?}", self.profile.settings),
            cartlab_version: env!("CARGO_PKG_VERSION").to_string(),
            rate_hz: self.rate_hz,
            start_unix_ns: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0),
        }
    }

    /// Opens the rig's link to its bridge; returns the backend and the bridge's sample rate.
    fn bridge_backend(&self) -> Result<(BridgeBackend, u32), SessionError> {
        let fail = |reason: String| SessionError::Backend { rig: self.rig.name.clone(), reason };
        let link = self.rig.link.as_ref().ok_or_else(|| fail("no [serial] or [udp] table".into()))?;
        let transport: Box<dyn Transport> = match link {
            LinkSpec::Serial { port: Some(port), baud, .. } => Box::new(SerialLink::open(port, *baud)?),
            LinkSpec::Serial { port: None, .. } => {
                return Err(fail("no serial port: give --port PATH or set serial.port in the rig file".into()));
            }
            LinkSpec::Udp { bind, peer, .. } => Box::new(DatagramTransport::bind(*bind, *peer)?),
        };
        let rate = link.sample_rate_hz();
        Ok((BridgeBackend::new(transport, BridgeExpectations::of(&self.rig, rate)), rate))
    }

    /// Builds the engine (with the recorder tap when recording) and wires `stop` into it.
    pub fn build(&self, stop: Option<Arc<AtomicBool>>) -> Result<Session, SessionError> {
        let mut opts = EngineOptions {
            rate_hz: self.rate_hz,
            mode: self.mode,
            duration_s: self.duration_s,
            script: self.script.clone(),
            // A bridge paces the loop; the loop thread still wants the CPU when a sample lands.
            realtime_priority: self.mode == LoopMode::RealTime || self.rig.backend != BackendKind::Sim,
        };
        let (mut engine, mut handle) = match self.rig.backend {
            BackendKind::Sim => sim_engine(&self.rig, &self.profile, opts, Box::new(RealClock))?,
            BackendKind::Serial | BackendKind::Udp => {
                let backend = self.bridge_backend()?;
                // The bridge's rate is the loop's rate (its Hello must agree).
                opts.rate_hz = f64::from(backend.1);
                Engine::new(Box::new(backend.0), Box::new(RealClock), &self.rig, &self.profile, opts)?
            }
        };
        if let Some(stop) = stop {
            engine.share_stop_flag(&mut handle, stop);
        }
        let recording_gate = Arc::new(AtomicBool::new(true));
        let recorder = match &self.record {
            Some(path) => {
                let r = Recorder::create(path, &self.session_info(), 1 << 14)?;
                engine.add_tap(Box::new(GatedTap { inner: r.tap(), on: recording_gate.clone() }));
                Some(r)
            }
            None => None,
        };
        Ok(Session { engine, handle, recorder, recording_gate })
    }
}

/// Runs a session without the console UI until its duration or `stop`; finalises the
/// recording whatever happened in the loop.
pub fn run_headless(
    cfg: &SessionConfig,
    stop: Arc<AtomicBool>,
) -> Result<(RunSummary, Option<RecordingSummary>), SessionError> {
    let Session { engine, recorder, .. } = cfg.build(Some(stop))?;
    let outcome = engine.run();
    let recording = recorder.map(Recorder::finish).transpose()?;
    Ok((outcome?, recording))
}
