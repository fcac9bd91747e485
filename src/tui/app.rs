//! The console's state: what the operator sees, fed by the engine's records (live) or a
//! recording (review). Pure data and pure updates — rendering (`view`) and key handling
//! (`input`) are functions of it, so both are tested without a terminal.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

use super::decimation::Decimation;
/// The series' element. It lives in `decimation`, which reads it, so that `decimation` needs nothing
/// from here; re-exported so the state's own types are all found in one place.
pub use super::decimation::Point;
/// The log's filter, re-exported beside the state that holds it.
pub use super::log_filter::LogFilter;

use crate::control::{ControllerKind, QpSettings};
use crate::engine::{Edits, Intent, Param};
use crate::vocab::{
    EventKind, EventRecord, IntentSource, ParamRecord, RecordMsg, SafetyState, StatsRecord, TickRecord,
};

/// Wall time without a tick after which the plots say STALE.
pub const STALE_AFTER: Duration = Duration::from_millis(500);
/// Events kept for the log (the oldest are dropped).
pub const EVENTS_KEPT: usize = 5000;
/// Parameter records kept (live; review keeps the recording's all).
pub const PARAMS_KEPT: usize = 5000;
/// Consecutive log entries of one kind and one message pattern, each within this of the
/// previous, are shown as one line.
pub const COALESCE_GAP_S: f64 = 10.0;
/// The push keys: cart 1, ±this force, for [`PUSH_S`].
pub const PUSH_N: f64 = 20.0;
/// How long a push key's force is applied \[s\].
pub const PUSH_S: f64 = 0.2;

/// Review's residual scatter data (spec §10), per tick of the recording.
pub use crate::identify::residual::Residuals;

/// The widest window drawn from decoded ticks \[s\] (the live window's limit). In review a
/// wider one — up to the whole recording — is an overview drawn from the recording's preview
/// (min/max per 100 ms), with the ticks around the cursor decoded (`tui::review`).
pub const FULL_RATE_WINDOW_S: f64 = 60.0;

/// Which screen the console is: the live one over a running engine, or the review of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Live: records come from the engine's tap and keys send intents to it.
    Live,
    /// Review: a cursor moves through a recording (the points around the window loaded as
    /// it goes, `tui::review`); nothing is sent.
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
    /// What drives the rig: `SIM <rig>`, `serial <port>` or `UDP DAQ <peer>` live (plus the live view's
    /// address); in review, the recording's rig name.
    pub backend: String,
    /// The control loop's tick rate \[Hz\] (review: the recording's, 0 when it does not say).
    pub rate_hz: f64,
    /// The recording's path: the one being written (live), the one shown with any damage or truncation noted
    /// (review); `None`: no recording.
    pub recording: Option<String>,
    /// The recording's size \[bytes\]: the file's, polled each frame (live); the bytes read (review).
    pub recording_bytes: u64,
}

/// A dialog over the console (module `input` gives it the keys, module `view` draws it over
/// the panes). One at a time, so a state with two questions open cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub enum Dialog {
    /// The value being typed for the selected parameter, in its display unit.
    Edit(String),
    /// The controller picker, with the highlighted entry of `ControllerKind::ALL`.
    Picker(usize),
    /// The key help.
    Help,
    /// A switch to this controller (no barrier) waits for the operator's `y` while armed.
    ConfirmSwitch(ControllerKind),
    /// `q` while armed waits for the operator's `y`.
    ConfirmQuit,
    /// An edit that narrows the Δ bounds below the profile's while armed, and why: waits for
    /// the operator's `y` (then sent as `Intent::SetForced`).
    ConfirmNarrow(Edits, String),
    /// The script's arming step due at this session time \[s\] waits for the operator's `y`:
    /// in the console a script does not arm by itself, it asks.
    ScriptArm(f64),
}

/// What only a review of a recording has: the cursor, the recording's span and jump marks,
/// and the residual scatter. `App::series` holds only the points around the visible window
/// (`tui::review` loads them); what concerns the whole recording is here.
#[derive(Debug, Clone)]
pub struct Review {
    /// Cursor time \[s of session time\]: the tick the numbers, the table and the log show.
    pub cursor_s: f64,
    /// Session times of the recording's first and last tick \[s\] (the cursor's range).
    pub span_s: (f64, f64),
    /// The first tick of each 0.1 s preview bucket where x1 goes above x_max, with its mark's
    /// text, in time order (from the recording's preview, so without decoding the recording;
    /// `App::marks` adds every crossing inside the loaded window).
    pub crossings: Vec<(f64, String)>,
    /// The widest window drawn from decoded ticks \[s\]: [`FULL_RATE_WINDOW_S`], less at rates
    /// where its span would hold too many ticks; wider is the overview.
    pub full_rate_window_s: f64,
    /// The residuals (spec §10) of the loaded span for the scatter, or why there are none.
    pub residuals: Result<Residuals, String>,
    /// The right pane shows the residual scatter instead of the time plots (asked for with
    /// `s`; `tui::review` computes the residuals, or ends it saying why there are none).
    pub scatter: bool,
}

impl Default for Review {
    fn default() -> Self {
        Self {
            cursor_s: 0.0,
            span_s: (0.0, 0.0),
            crossings: Vec::new(),
            full_rate_window_s: FULL_RATE_WINDOW_S,
            residuals: Err("the recording's residuals were not loaded".into()),
            scatter: false,
        }
    }
}

/// The console's whole state, live or in review.
#[derive(Debug, Clone)]
pub struct App {
    /// Live console or review of a recording.
    /// What only a review of a recording has (its cursor, the residual scatter); `None` live.
    /// The console's mode is which of the two this is (`App::mode`).
    pub review: Option<Review>,
    /// The header's facts for the session (backend, tick rate, recording).
    pub header: Header,
    /// The plotted points, oldest first: about the last minute live; in review, those around
    /// the visible window (`tui::review` replaces them as the window moves).
    pub series: VecDeque<Point>,
    /// Most points `series` keeps; beyond it the oldest is dropped.
    pub capacity: usize,
    /// The safety layer's state at the newest tick (disarmed until the first).
    pub safety: SafetyState,
    /// The controller in charge: the newest tick's or applied switch's (live), the last tick's (review; the header
    /// uses `App::shown_controller`).
    pub controller: ControllerKind,
    /// The QP settings in force (live), kept up to date from the applied edits; the table and edit prompt read them.
    pub settings: QpSettings,
    /// The barrier's limit x_max in force \[m\] (live; review keeps the session's start value here).
    pub x_max: f64,
    /// The engine's newest loop statistics (rate, latency, solve time, link) for the header; `None` until the first.
    pub stats: Option<StatsRecord>,
    /// The events for the log, oldest first (live: at most `EVENTS_KEPT`).
    pub events: VecDeque<EventRecord>,
    /// The parameter table's selected row, an index into `TABLE`.
    pub selected: usize,
    /// The one dialog open over the console, if any: it takes every key until it closes.
    pub dialog: Option<Dialog>,
    /// The recording stopped (a write failed): the header says so in red.
    pub recording_failed: bool,
    /// `f` (live): the plots hold still; new ticks still update the numbers pane but are not added to `series`.
    pub frozen: bool,
    /// Length of the plots' time window \[s\] (`+`/`-` and the mouse wheel, 2 to 60 s).
    pub window_s: f64,
    /// The recording is being written (live: `r` pauses it, arming resumes it); the engine's recording gate follows it.
    pub recording_on: bool,
    /// Last refusal or notice, shown under the table.
    pub status: Option<String>,
    /// The session times of the script's arming steps still to come: in the console a script
    /// does not arm by itself, it asks (issue 26).
    pub script_arms: VecDeque<f64>,
    /// The values before each of the operator's applied edits, newest last (`u` undoes the
    /// newest; a revert to the profile is one entry too).
    pub undo: Vec<Vec<(Param, f64)>>,
    /// An undo sent and not yet answered: dropped when applied, put back when refused.
    pub pending_undo: Option<Vec<(Param, f64)>>,
    /// The newest tick (live), for the numbers pane; kept while the plots are frozen.
    pub last_tick: Option<TickRecord>,
    /// The newest tick as a plotted point, frozen or not.
    pub latest: Option<Point>,
    /// Wall time the newest tick was ingested (for the STALE mark).
    pub last_tick_wall: Option<Instant>,
    /// "Now" for the STALE mark; `None` is the wall clock (tests set it).
    pub clock: Option<Instant>,
    /// The smallest margin x_max − x1 seen since the start or the last reset.
    pub worst: Option<Worst>,
    /// Every intent's record (`/control/params`), applied or refused, in time order.
    pub params: VecDeque<ParamRecord>,
    /// The settings and x_max the session started with (review rebuilds the values at the
    /// cursor from these and the records up to it).
    pub initial_settings: QpSettings,
    /// The x_max the session started with \[m\].
    pub initial_x_max: f64,
    /// The event log's filter and its scroll (lines up from the newest; 0 follows).
    pub log_filter: LogFilter,
    /// The event log's scroll: lines up from the newest (0 follows the newest; `l` resets it).
    pub log_scroll: usize,
    /// Where the parameter table was last drawn: its header row, its first shown row and how
    /// many rows it shows (for mouse clicks). A memo of the last frame, like `decimation`.
    pub table_view: Cell<(u16, usize, usize)>,
    /// The plots' per-column min/max, kept between frames so a frame reads only the columns
    /// that changed. A memo, not state: it checks itself against `series` and the window, so
    /// nothing that changes the App has to invalidate it, and drawing stays a function of
    /// `&App`.
    pub decimation: RefCell<Decimation>,
}

impl App {
    /// A console state with no data yet: disarmed, `settings` and `x_max` in force, a 10 s window, the recording
    /// on and the x_max row selected; `series` keeps at most `capacity` points.
    pub fn new(mode: Mode, header: Header, settings: QpSettings, x_max: f64, capacity: usize) -> Self {
        Self {
            review: (mode == Mode::Review).then(Review::default),
            header,
            series: VecDeque::with_capacity(capacity),
            capacity,
            safety: SafetyState::Disarmed,
            controller: settings.kind,
            x_max,
            stats: None,
            events: VecDeque::new(),
            selected: 1,
            dialog: None,
            recording_failed: false,
            frozen: false,
            window_s: 10.0,
            recording_on: true,
            status: None,
            script_arms: VecDeque::new(),
            undo: Vec::new(),
            pending_undo: None,
            last_tick: None,
            latest: None,
            last_tick_wall: None,
            clock: None,
            worst: None,
            params: VecDeque::new(),
            initial_settings: settings.clone(),
            initial_x_max: x_max,
            log_filter: LogFilter::All,
            log_scroll: 0,
            table_view: Cell::new((0, 0, TABLE.len())),
            decimation: RefCell::default(),
            settings,
        }
    }

    /// Loads a recording's parameter records (review): the log's edits, the values at the
    /// cursor and the `[` `]` jumps are built from them.
    pub fn load_params(&mut self, params: &[ParamRecord]) {
        self.params = params.iter().cloned().collect();
    }

    /// Live over a running engine, or the review of a recording.
    pub fn mode(&self) -> Mode {
        if self.review.is_some() { Mode::Review } else { Mode::Live }
    }

    /// The review's cursor time \[s\] (0 live, where there is none).
    pub fn cursor_s(&self) -> f64 {
        self.review.as_ref().map_or(0.0, |r| r.cursor_s)
    }

    /// Moves the review's cursor to `t_s` \[s\]; live there is no cursor and nothing changes.
    pub fn set_cursor_s(&mut self, t_s: f64) {
        if let Some(r) = self.review.as_mut() {
            r.cursor_s = t_s;
        }
    }

    /// "Now" for the STALE mark.
    pub fn now(&self) -> Instant {
        self.clock.unwrap_or_else(Instant::now)
    }

    /// Live: the wall time since the last tick when the data is stale (no tick for more than
    /// [`STALE_AFTER`], or the watchdog holds the rig), else `None`. Never in review.
    pub fn stale_for(&self) -> Option<Duration> {
        if self.mode() != Mode::Live {
            return None;
        }
        let age = self.last_tick_wall.map(|w| self.now().saturating_duration_since(w));
        match age {
            Some(a) if a > STALE_AFTER => Some(a),
            _ if self.safety == SafetyState::Watchdog => Some(age.unwrap_or_default()),
            _ => None,
        }
    }

    /// Opens the question for the script's arming step once its time has come (the latest
    /// one due, if several are: each asks the same). Already armed, a step asks nothing. While
    /// another dialog is open the question waits for it to close: the operator's typing or
    /// choice is never cut off by it.
    pub fn ask_due_script_arm(&mut self) {
        if self.dialog.as_ref().is_some_and(|d| !matches!(d, Dialog::ScriptArm(_))) {
            return;
        }
        let now = self.latest.map_or(0.0, |p| p.t_s);
        let mut due = None;
        while self.script_arms.front().is_some_and(|&at| at <= now) {
            due = self.script_arms.pop_front();
        }
        if let Some(at) = due
            && self.safety != SafetyState::Armed
            && self.dialog.is_none()
        {
            self.dialog = Some(Dialog::ScriptArm(at));
        }
    }

    /// The `r` key: pauses or resumes the recording. A pause while armed is refused (the
    /// reason returned for the status line): the record of a driven cart has no gaps, so
    /// `info` never has to report one; resuming is always allowed.
    pub fn toggle_recording(&mut self) -> Option<String> {
        if self.recording_on && self.safety == SafetyState::Armed {
            return Some("the recording stays on while armed: disarm first to pause it".into());
        }
        self.recording_on = !self.recording_on;
        None
    }

    /// Folds one engine record into the state.
    pub fn ingest(&mut self, msg: &RecordMsg) {
        match msg {
            RecordMsg::Tick(t) => self.ingest_tick(t),
            RecordMsg::Param(p) => self.ingest_param(p),
            RecordMsg::Event(e) => {
                match e.kind {
                    EventKind::RecorderFailed => self.recording_failed = true,
                    // The worst x1 is per arm: it starts afresh at each arming, and an armed
                    // cart is always recorded (a pause ends at the arming).
                    EventKind::Armed => {
                        self.worst = None;
                        if !self.recording_on {
                            self.recording_on = true;
                            self.status = Some("recording resumed: an armed cart is always recorded".into());
                        }
                    }
                    EventKind::Reset | EventKind::Rehomed => self.worst = None,
                    EventKind::Refused => self.status = Some(refusal_text(&e.message)),
                    _ => {}
                }
                if self.events.len() == EVENTS_KEPT {
                    self.events.pop_front();
                }
                self.events.push_back(e.clone());
            }
            RecordMsg::Stats(s) => self.stats = Some(*s),
        }
    }

    fn ingest_tick(&mut self, t: &TickRecord) {
        self.safety = t.safety;
        self.controller = t.report.controller;
        self.last_tick = Some(*t);
        self.last_tick_wall = Some(self.now());
        let x1 = t.truth.map(|tr| tr.x_m[0]).unwrap_or(t.x_m[0]);
        let x2 = match t.truth {
            Some(tr) if tr.carts > 1 => Some(tr.x_m[1]),
            _ if t.channels > 1 => Some(t.x_m[1]),
            _ => None,
        };
        let p = Point {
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
            armed: t.safety == SafetyState::Armed,
            x1_true: t.truth.is_some(),
            v1: t.truth.map(|tr| tr.v_m_s[0]).unwrap_or(t.v_m_s[0]),
            status: Some(t.report.status),
            solve_us: t.report.solve_time_us,
        };
        self.latest = Some(p);
        self.track_worst(&p);
        if !self.frozen {
            self.push(p);
        }
    }

    /// Keeps the smallest margin to x_max (the worst x1 against the limit in force) over the
    /// armed ticks.
    fn track_worst(&mut self, p: &Point) {
        let margin = p.x_max - p.x1;
        if !p.armed || !margin.is_finite() {
            return;
        }
        if self.worst.is_none_or(|w| margin < w.margin_m()) {
            self.worst = Some(Worst { t_s: p.t_s, x1: p.x1, x_max: p.x_max });
        }
    }

    /// Appends a point to `series` (dropping the oldest once `capacity` is reached) and counts it for the worst x1.
    pub fn push(&mut self, p: Point) {
        self.track_worst(&p);
        if self.series.len() == self.capacity {
            self.series.pop_front();
        }
        self.series.push_back(p);
    }

    fn ingest_param(&mut self, p: &ParamRecord) {
        if self.params.len() == PARAMS_KEPT {
            self.params.pop_front();
        }
        self.params.push_back(p.clone());
        let sets = parse_sets(&p.intent);
        if p.source == IntentSource::Operator && !sets.is_empty() {
            self.remember_for_undo(p.applied, &sets);
        }
        if p.applied {
            self.controller = p.controller;
            self.settings.kind = p.controller;
            self.x_max = p.x_max_m;
            let mut x_max = self.x_max;
            for (param, v) in sets {
                let _ = param.set(&mut self.settings, &mut x_max, v);
            }
            self.x_max = x_max;
        } else {
            self.status =
                Some(refusal_text(&format!("{}: {}", p.intent, p.reason.as_deref().unwrap_or("no reason given"))));
        }
    }

    /// An operator's edit came back: an applied one's old values go on the undo stack, unless
    /// it was the undo itself (then it is done, or back on the stack if refused).
    fn remember_for_undo(&mut self, applied: bool, sets: &[(Param, f64)]) {
        if let Some(entry) = self.pending_undo.take() {
            if !applied {
                self.undo.push(entry);
            }
            return;
        }
        if applied {
            let old: Vec<(Param, f64)> =
                sets.iter().filter_map(|(p, _)| p.get(&self.settings, self.x_max).map(|v| (*p, v))).collect();
            self.undo.push(old);
        }
    }

    /// `u`: the intent that puts back the values before the newest applied edit.
    pub fn undo_intent(&mut self) -> Result<Intent, String> {
        let entry = self.undo.pop().ok_or_else(|| "nothing to undo".to_string())?;
        let edits: Edits = entry.iter().copied().collect();
        self.pending_undo = Some(entry);
        Ok(Intent::SetMany(edits))
    }

    /// `U`: the intent that puts every table value back to the profile's (one edit, so `u`
    /// undoes it).
    pub fn revert_intent(&self) -> Result<Intent, String> {
        let back: Vec<(Param, f64)> = TABLE
            .iter()
            .filter_map(|p| {
                let profile = p.get(&self.initial_settings, self.initial_x_max)?;
                (p.get(&self.settings, self.x_max) != Some(profile)).then_some((*p, profile))
            })
            .collect();
        if back.is_empty() {
            return Err("every value is the profile's already".into());
        }
        Ok(Intent::SetMany(back.into_iter().collect()))
    }

    /// The text being typed for the selected parameter, while the edit prompt is open.
    pub fn edit_buffer(&self) -> Option<&str> {
        match &self.dialog {
            Some(Dialog::Edit(buf)) => Some(buf),
            _ => None,
        }
    }

    /// The picker's highlighted entry of `ControllerKind::ALL`, while the picker is open.
    pub fn picker_entry(&self) -> Option<usize> {
        match self.dialog {
            Some(Dialog::Picker(i)) => Some(i),
            _ => None,
        }
    }

    /// The edit prompt while typing: the key, its display unit, the buffer and what it would
    /// set — in SI, and whether the settings' own ranges take it (the engine checks the safe
    /// set and the travel on top when it is sent).
    pub fn edit_prompt(&self) -> Option<(String, bool)> {
        let buf = self.edit_buffer()?;
        let p = TABLE[self.selected];
        let unit = display_unit(p);
        let head = if unit.is_empty() { format!("{p} = {buf}▏") } else { format!("{p} [{unit}] = {buf}▏") };
        let Ok(v) = buf.trim().parse::<f64>() else {
            return Some((format!("{head}   not a number yet (Enter sets, Esc cancels)"), false));
        };
        let si = v / display_scale(p);
        let (mut s, mut x_max) = (self.settings.clone(), self.x_max);
        let verdict = match p
            .set(&mut s, &mut x_max, si)
            .map_err(|e| e.to_string())
            .and_then(|()| s.validate(1).map_err(|e| format!("{}: {}", e.key, e.reason)))
        {
            Ok(()) => (format!("{head}   → {si} {}   Enter sets, Esc cancels", p.unit()), true),
            Err(why) => (format!("{head}   ✗ {why}"), false),
        };
        Some(verdict)
    }

    /// The selected parameter's value in display units (cm for positions).
    pub fn display_value(&self, p: Param) -> Option<f64> {
        p.get(&self.settings, self.x_max).map(|v| v * display_scale(p))
    }

    /// Latest time in the series (live); the recording's last tick (review).
    pub fn t_end(&self) -> f64 {
        match &self.review {
            Some(r) => r.span_s.1,
            None => self.series.back().map(|p| p.t_s).unwrap_or(0.0),
        }
    }

    /// The widest window `+`/`-` reach: [`FULL_RATE_WINDOW_S`] live; in review, the whole
    /// recording (and at least that).
    pub fn max_window_s(&self) -> f64 {
        match &self.review {
            Some(r) => (r.span_s.1 - r.span_s.0).max(FULL_RATE_WINDOW_S),
            None => FULL_RATE_WINDOW_S,
        }
    }

    /// Review with a window wider than `Review::full_rate_window_s`: the plots show the
    /// preview's min/max per 100 ms, and only the ticks around the cursor are decoded.
    pub fn is_overview(&self) -> bool {
        self.review.as_ref().is_some_and(|r| self.window_s > r.full_rate_window_s)
    }

    /// The earliest time there is: the series' first point (live), the recording's first
    /// tick (review).
    pub fn t_start(&self) -> f64 {
        match &self.review {
            Some(r) => r.span_s.0,
            None => self.series.front().map(|p| p.t_s).unwrap_or(0.0),
        }
    }

    /// A table value in display units: live, the value in force; in review, the value in
    /// force at the cursor.
    pub fn table_value(&self, p: Param) -> Option<f64> {
        match self.mode() {
            Mode::Live => self.display_value(p),
            Mode::Review => {
                let (s, x_max) = self.settings_at(self.cursor_s());
                p.get(&s, x_max).map(|v| v * display_scale(p))
            }
        }
    }

    /// The settings and x_max in force at `t_s`: the session's start values, then every
    /// applied record up to `t_s` (its complete settings where it carries them; in older
    /// recordings controller, x_d, x_max, Δ1max, Δ2max and its `set`); x_d, x_max and the controller
    /// are then those of the tick at `t_s` when there is one (ticks carry them).
    pub fn settings_at(&self, t_s: f64) -> (QpSettings, f64) {
        let mut s = self.initial_settings.clone();
        let mut x_max = self.initial_x_max;
        for p in self.params.iter().take_while(|p| p.t_s <= t_s + 1e-9).filter(|p| p.applied) {
            // A record that carries the complete settings in force is the whole answer.
            if let Some(recorded) = &p.settings {
                s = recorded.clone();
                x_max = p.x_max_m;
                continue;
            }
            // Older recordings: replay the edit and the fields the record carries.
            for (param, v) in parse_sets(&p.intent) {
                let _ = param.set(&mut s, &mut x_max, v);
            }
            s.kind = p.controller;
            s.y_d[0] = p.x_d_m;
            x_max = p.x_max_m;
            s.uncertainty.delta1_max = p.delta1_max;
            let _ = Param::Delta2Max.set(&mut s, &mut x_max, p.delta2_max);
        }
        if let Some(pt) = self.point_at(t_s) {
            s.y_d[0] = pt.x_d;
            x_max = pt.x_max;
            if let Some(k) = pt.controller {
                s.kind = k;
            }
        }
        (s, x_max)
    }

    /// The first sample at or after `t_s` (the last one past the end).
    pub fn point_at(&self, t_s: f64) -> Option<&Point> {
        let i = self.series.partition_point(|p| p.t_s < t_s - 1e-9);
        self.series.get(i.min(self.series.len().saturating_sub(1)))
    }

    /// The controller the header names: the one in charge now (live), the one in charge at
    /// the cursor (review).
    pub fn shown_controller(&self) -> ControllerKind {
        match self.mode() {
            Mode::Live => self.controller,
            Mode::Review => self.point_at(self.cursor_s()).and_then(|p| p.controller).unwrap_or(self.controller),
        }
    }

    /// Review: the cursor moved by `ticks` recorded ticks (−1 the previous one, +1 the next).
    pub fn step_cursor_ticks(&mut self, ticks: isize) {
        if self.series.is_empty() {
            return;
        }
        let i = self.series.partition_point(|p| p.t_s < self.cursor_s() - 1e-9);
        let j = i.saturating_add_signed(ticks).min(self.series.len() - 1);
        self.set_cursor_s(self.series[j].t_s);
    }

    /// What the numbers pane shows: the newest tick live, the cursor's sample in review.
    pub fn shown_point(&self) -> Option<Point> {
        match self.mode() {
            Mode::Live => self.latest.or_else(|| self.series.back().copied()),
            Mode::Review => self.point_at(self.cursor_s()).copied(),
        }
    }

    /// The review's jump marks, in time order: every applied edit (a `set` or a controller
    /// switch) and every tick where x1 goes above x_max.
    pub fn marks(&self) -> Vec<(f64, String)> {
        let mut marks: Vec<(f64, String)> =
            self.params.iter().filter(|p| p.applied && is_edit(&p.intent)).map(|p| (p.t_s, p.intent.clone())).collect();
        marks.extend(self.review.iter().flat_map(|r| r.crossings.iter().cloned()));
        // Inside the loaded window every crossing, not only each bucket's first (the
        // overview's points are extremes, not ticks: none from them).
        if !self.is_overview() {
            let mut above: Option<bool> = None;
            for p in &self.series {
                let now = p.x1 > p.x_max;
                if now && above == Some(false) && !marks.iter().any(|m| m.0 == p.t_s) {
                    marks.push((p.t_s, format!("x1 {:.3} cm crosses x_max {:.3} cm", p.x1 * 100.0, p.x_max * 100.0)));
                }
                above = Some(now);
            }
        }
        marks.sort_by(|a, b| a.0.total_cmp(&b.0));
        marks
    }
}

/// The worst x1 against x_max: where the margin x_max − x1 was smallest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Worst {
    /// Session time of the worst tick \[s\].
    pub t_s: f64,
    /// Cart 1's position at that tick \[m\].
    pub x1: f64,
    /// The limit x_max in force at that tick \[m\].
    pub x_max: f64,
}

impl Worst {
    /// The smallest margin x_max − x1 \[m\] (negative: the cart was past the limit).
    pub fn margin_m(&self) -> f64 {
        self.x_max - self.x1
    }
}

/// Whether an intent's record is an edit (the review's `[` `]` stop there).
fn is_edit(intent: &str) -> bool {
    intent.starts_with("set ") || intent.starts_with("controller ")
}

/// `INTENT: REASON` (a Refused event's message, a refused record) as the status line says
/// it: `arming refused: e-stop is latched: reset first`.
pub fn refusal_text(message: &str) -> String {
    let (intent, reason) = message.split_once(": ").unwrap_or((message, ""));
    let what = match intent {
        "arm" => "arming".to_string(),
        "disarm" => "disarming".to_string(),
        "re-home" => "re-home".to_string(),
        other => other.to_string(),
    };
    if reason.is_empty() { format!("{what} refused") } else { format!("{what} refused: {reason}") }
}

/// Positions are shown in cm (the operator's unit), everything else in SI.
pub fn display_scale(p: Param) -> f64 {
    match p {
        Param::XD | Param::XMax => 100.0,
        _ => 1.0,
    }
}

/// The unit a parameter is shown and typed in: cm for x_d and x_max, its own SI unit otherwise.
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

/// Every `NAME = VALUE` of a `set` intent: `set x = 1` or `set {x = 1, y = 2}`
/// (`Intent::SetMany`). Anything else is no edit.
pub fn parse_sets(intent: &str) -> Vec<(Param, f64)> {
    let Some(rest) = intent.strip_prefix("set ") else { return vec![] };
    let rest = rest.trim();
    let inner = rest.strip_prefix('{').and_then(|r| r.strip_suffix('}')).unwrap_or(rest);
    inner
        .split(", ")
        .filter_map(|kv| {
            let (name, value) = kv.split_once(" = ")?;
            Some((name.trim().parse().ok()?, value.trim().parse().ok()?))
        })
        .collect()
}

/// What a key asks the console to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send this intent to the engine (live; review ignores it).
    Intent(Intent),
    /// End the console (live: the engine is then disarmed and stopped, and the recording finished).
    Quit,
    /// `r` (live): pause or resume the recording, unless `App::toggle_recording` refuses.
    ToggleRecording,
    /// `e` (review): the visible window's points as a CSV beside the recording.
    ExportWindow,
    /// Review: the visible window as a figure (PNG and SVG).
    FigureWindow,
}
