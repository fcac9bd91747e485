//! The console's state: what the operator sees, fed by the engine's records (live) or a
//! recording (review). Pure data and pure updates — rendering (`view`) and key handling
//! (`input`) are functions of it, so both are tested without a terminal.

use std::cell::RefCell;
use std::collections::VecDeque;

use super::plot::Decimation;
/// The series' element. It lives in `plot`, which reads it, so that `plot` needs nothing
/// from here; re-exported so the state's own types are all found in one place.
pub use super::plot::Point;

use crate::control::{ControllerKind, QpSettings};
use crate::engine::{Intent, Param};
use crate::vocab::{EventRecord, ParamRecord, RecordMsg, SafetyState, StatsRecord, TickRecord};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Live,
    Review,
}

/// The parameters the table shows, in order.
pub const TABLE: [Param; 11] = [
    Param::XD,
    Param::XMax,
    Param::Delta1Max,
    Param::Delta2Max,
    Param::Pole1,
    Param::Pole2,
    Param::Epsilon,
    Param::SlackWeight,
    Param::UMin,
    Param::UMax,
    Param::AMax,
];

/// Header facts that do not change per tick.
#[derive(Debug, Clone, Default)]
pub struct Header {
    pub backend: String,
    pub rate_hz: f64,
    pub recording: Option<String>,
    pub recording_bytes: u64,
}

#[derive(Debug, Clone)]
pub struct App {
    pub mode: Mode,
    pub header: Header,
    pub series: VecDeque<Point>,
    pub capacity: usize,
    pub safety: SafetyState,
    pub controller: ControllerKind,
    pub settings: QpSettings,
    pub x_max: f64,
    pub stats: Option<StatsRecord>,
    pub events: VecDeque<EventRecord>,
    pub selected: usize,
    /// Text being typed for the selected parameter.
    pub edit: Option<String>,
    /// Controller picker open, with the highlighted entry.
    pub picker: Option<usize>,
    pub help: bool,
    /// A switch to this controller (no barrier) waits for the operator's `y` while armed.
    pub confirm: Option<ControllerKind>,
    /// The recording stopped (a write failed): the header says so in red.
    pub recording_failed: bool,
    pub frozen: bool,
    pub window_s: f64,
    pub recording_on: bool,
    /// Last refusal or notice, shown under the table.
    pub status: Option<String>,
    /// Review: cursor time and the full recording's span.
    pub cursor_s: f64,
    pub ticks_seen: u64,
    /// The plots' per-column min/max, kept between frames so a frame reads only the columns
    /// that changed. A memo, not state: it checks itself against `series` and the window, so
    /// nothing that changes the App has to invalidate it, and drawing stays a function of
    /// `&App`.
    pub decimation: RefCell<Decimation>,
}

impl App {
    pub fn new(mode: Mode, header: Header, settings: QpSettings, x_max: f64, capacity: usize) -> Self {
        Self {
            mode,
            header,
            series: VecDeque::with_capacity(capacity),
            capacity,
            safety: SafetyState::Disarmed,
            controller: settings.kind,
            settings,
            x_max,
            stats: None,
            events: VecDeque::new(),
            selected: 1,
            edit: None,
            picker: None,
            help: false,
            confirm: None,
            recording_failed: false,
            frozen: false,
            window_s: 10.0,
            recording_on: true,
            status: None,
            cursor_s: 0.0,
            ticks_seen: 0,
            decimation: RefCell::default(),
        }
    }

    /// Folds one engine record into the state.
    pub fn ingest(&mut self, msg: &RecordMsg) {
        match msg {
            RecordMsg::Tick(t) => self.ingest_tick(t),
            RecordMsg::Param(p) => self.ingest_param(p),
            RecordMsg::Event(e) => {
                if e.kind == crate::vocab::EventKind::RecorderFailed {
                    self.recording_failed = true;
                }
                if self.events.len() == 500 {
                    self.events.pop_front();
                }
                self.events.push_back(e.clone());
            }
            RecordMsg::Stats(s) => self.stats = Some(*s),
        }
    }

    fn ingest_tick(&mut self, t: &TickRecord) {
        self.ticks_seen += 1;
        self.safety = t.safety;
        self.controller = t.report.controller;
        if self.frozen {
            return;
        }
        let x1 = t.truth.map(|tr| tr.x_m[0]).unwrap_or(t.x_m[0]);
        let x2 = match t.truth {
            Some(tr) if tr.carts > 1 => Some(tr.x_m[1]),
            _ if t.channels > 1 => Some(t.x_m[1]),
            _ => None,
        };
        self.push(Point {
            t_s: t.t_s,
            x1,
            x2,
            x_max: t.x_max_m,
            x_d: t.x_d_m,
            delta: t.report.delta_slack,
            u: t.u_sent_n,
            u_min: self.settings.u_min[0],
            u_max: self.settings.u_max[0],
            v: t.report.v,
            h: t.report.h,
            w: t.report.w_monitor,
            tick: t.tick,
            controller: Some(t.report.controller),
        });
    }

    pub fn push(&mut self, p: Point) {
        if self.series.len() == self.capacity {
            self.series.pop_front();
        }
        self.series.push_back(p);
    }

    fn ingest_param(&mut self, p: &ParamRecord) {
        if p.applied {
            self.controller = p.controller;
            self.settings.kind = p.controller;
            self.x_max = p.x_max_m;
            if let Some((param, v)) = parse_set(&p.intent) {
                let mut x_max = self.x_max;
                let _ = param.set(&mut self.settings, &mut x_max, v);
                self.x_max = x_max;
            }
            self.status = None;
        } else {
            self.status = Some(format!("refused: {} — {}", p.intent, p.reason.as_deref().unwrap_or("")));
        }
    }

    /// The selected parameter's value in display units (cm for positions).
    pub fn display_value(&self, p: Param) -> Option<f64> {
        p.get(&self.settings, self.x_max).map(|v| v * display_scale(p))
    }

    /// Latest time in the series.
    pub fn t_end(&self) -> f64 {
        self.series.back().map(|p| p.t_s).unwrap_or(0.0)
    }
}

/// Positions are shown in cm (the operator's unit), everything else in SI.
pub fn display_scale(p: Param) -> f64 {
    match p {
        Param::XD | Param::XMax => 100.0,
        _ => 1.0,
    }
}

pub fn display_unit(p: Param) -> &'static str {
    match p {
        Param::XD | Param::XMax => "cm",
        other => other.unit(),
    }
}

/// `set NAME = VALUE` (the engine's Display of `Intent::Set`) back into its parts.
pub fn parse_set(intent: &str) -> Option<(Param, f64)> {
    let rest = intent.strip_prefix("set ")?;
    let (name, value) = rest.split_once(" = ")?;
    Some((name.trim().parse().ok()?, value.trim().parse().ok()?))
}

/// What a key asks the console to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Intent(Intent),
    Quit,
    ToggleRecording,
    ExportWindow,
}
