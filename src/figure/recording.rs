//! `cartlab plot`: a recording as a stack of panels on one time axis — x1 against x_max in mm
//! (every pixel column above x_max while armed shaded, a × where each crossing began), δ, u
//! with its bounds, h in mm, V, w — each trace coloured by the controller in force at its tick,
//! the legend beside the axes, the spans where the loop was not armed shaded, events ticked at
//! the panels' tops and named in the top one, and the controllers and Δ bounds in force in the
//! notes, all read from the recording itself.

use std::path::Path;
use std::str::FromStr;

use super::FigureError;
use super::decimate::{Columns, above_columns, min_max, one_per_column, runs, up_crossings, window};
use super::layout::GridFigure;
use super::output::{Existing, save};
use super::panel::{Line, Panel, Span, lines_by_key, ticks_every_nice_step, y_range};
use super::style;
use crate::control::ControllerKind;
use crate::record::preview::{BUCKET_S, Bucket, MIN_BUCKETS_PER_COLUMN, Preview, QUANTITIES, Quantity};
use crate::record::{Recording, RecordingFile, Topic, TopicFilter};
use crate::vocab::{EventRecord, SafetyState};

/// The quantities `--panels` can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanelKind {
    /// x1 (true when the recording has the simulator's truth, else the estimate), x_d, x_max.
    X,
    /// δ, the CLF row's slack (spec §2).
    Delta,
    /// u sent to the rig, with u_min and u_max.
    U,
    /// h = x_max − x1 (spec §3).
    H,
    /// V(η) (spec §2).
    V,
    /// The Theorem 1 monitor w (spec §6).
    W,
}

impl PanelKind {
    /// What a plain `cartlab plot` draws.
    pub const DEFAULT: [PanelKind; 4] = [PanelKind::X, PanelKind::Delta, PanelKind::U, PanelKind::V];
    /// Every panel, in the order the help lists them.
    pub const ALL: [PanelKind; 6] =
        [PanelKind::X, PanelKind::Delta, PanelKind::U, PanelKind::H, PanelKind::V, PanelKind::W];

    /// The largest magnitude drawn, in the panel's unit: far past anything a rig records
    /// (10 m of travel, 10 kN; the CLF's quantities at 1e9–1e12), so only a corrupted or
    /// crafted value is clipped to it ([`super::panel::clip_absurd`]).
    pub fn plausible_limit(self) -> f64 {
        match self {
            PanelKind::X | PanelKind::H => 1e4,
            PanelKind::U => 1e4,
            PanelKind::Delta | PanelKind::W => 1e9,
            PanelKind::V => 1e12,
        }
    }

    /// The panel's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PanelKind::X => "x",
            PanelKind::Delta => "delta",
            PanelKind::U => "u",
            PanelKind::H => "h",
            PanelKind::V => "V",
            PanelKind::W => "w",
        }
    }
}

impl FromStr for PanelKind {
    type Err = FigureError;
    fn from_str(s: &str) -> Result<Self, FigureError> {
        Ok(match s.trim() {
            "x" | "x1" => PanelKind::X,
            "delta" | "δ" => PanelKind::Delta,
            "u" => PanelKind::U,
            "h" => PanelKind::H,
            "V" | "v" => PanelKind::V,
            "w" => PanelKind::W,
            other => return Err(FigureError::Panel(other.to_string())),
        })
    }
}

/// What `cartlab plot` was asked for.
#[derive(Debug, Clone, Default)]
pub struct PlotOptions {
    /// Start of the window, session time (`--from`) \[s\]; `None`: the first tick.
    pub from_s: Option<f64>,
    /// End of the window, session time (`--to`) \[s\]; `None`: the last tick.
    pub to_s: Option<f64>,
    /// Empty: [`PanelKind::DEFAULT`].
    pub panels: Vec<PanelKind>,
    /// Decode every tick even where the recording's preview would draw the same figure.
    pub exact: bool,
    /// The x panel's vertical range \[mm\] (`None`: the data's).
    pub x_ylim_mm: Option<(f64, f64)>,
}

impl PlotOptions {
    /// A window given at both ends must run forwards (the command line keeps each end finite).
    pub fn check(&self) -> Result<(), FigureError> {
        match (self.from_s, self.to_s) {
            (Some(from_s), Some(to_s)) if from_s.partial_cmp(&to_s) != Some(std::cmp::Ordering::Less) => {
                Err(FigureError::Window { from_s, to_s })
            }
            _ => Ok(()),
        }
    }
}

/// The figure's width \[px\]; each panel is [`PANEL_PX`] high.
pub const WIDTH_PX: u32 = 1400;
/// Height of each panel of a recording's figure \[px\] (the header comes on top).
pub const PANEL_PX: u32 = 230;

/// Reads `recording` and writes its figure to `out` (SVG or PNG by extension).
///
/// A window whose pixel columns each span several of the preview's buckets is drawn from
/// the preview the recorder wrote (`record::preview`: min/max per 100 ms), which a one-hour
/// 1 kHz recording reads in a fraction of a second; a shorter window decodes its own chunks
/// only. Either way the sparse topics (parameters, events) are decoded whole: the bounds in
/// force at the window's start come from the last edit before it.
pub fn plot_recording(recording: &Path, out: &Path, opts: &PlotOptions, existing: Existing) -> Result<(), FigureError> {
    // Fail on a bad extension, an output that may not be written or a bad window before
    // reading a possibly large recording.
    super::output::check_existing(out, super::output::Format::of(out)?, existing)?;
    opts.check()?;
    save(&read_figure(recording, opts)?, out, existing)
}

/// The figure [`plot_recording`] draws of `recording`.
pub fn read_figure(recording: &Path, opts: &PlotOptions) -> Result<GridFigure, FigureError> {
    opts.check()?;
    let failed = |cause| FigureError::Recording { path: recording.to_path_buf(), cause };
    let file = RecordingFile::open(recording).map_err(failed)?;
    let index = file.index().map_err(failed)?;
    let mut rec = index.read(&TopicFilter::only(&[Topic::Params, Topic::Events]), None).map_err(failed)?;
    let Some((first, last)) = index.span_s(Topic::Tick) else {
        return Err(FigureError::NoTicks { path: recording.to_path_buf() });
    };
    // A window that misses the recording is said with the recording's span (the decoded
    // window alone would show only itself) before anything is decoded.
    let (from_s, to_s) = (opts.from_s.unwrap_or(first), opts.to_s.unwrap_or(last));
    if to_s < first || from_s > last {
        return Err(FigureError::EmptyWindow { path: rec.path, from_s, to_s, first_s: first, last_s: last });
    }
    let span_s = opts.to_s.unwrap_or(last).min(last) - opts.from_s.unwrap_or(first).max(first);
    let wide = span_s / f64::from(WIDTH_PX) >= MIN_BUCKETS_PER_COLUMN * BUCKET_S;
    if let Some(preview) = index.preview().filter(|_| wide && !opts.exact) {
        return figure_of(&rec, &Series::from_preview(&preview), opts);
    }
    // Only what the figure draws: the raw samples and the loop statistics are most of a
    // recording's bytes and none of its panels. The estimate stands in for the truth only
    // when the recording has none (a rig's).
    let window = (opts.from_s.is_some() || opts.to_s.is_some())
        .then(|| (opts.from_s.unwrap_or(f64::NEG_INFINITY), opts.to_s.unwrap_or(f64::INFINITY)));
    let dense = index.read(&TopicFilter::only(&[Topic::Tick, Topic::Truth]), window).map_err(failed)?;
    (rec.ticks, rec.truth) = (dense.ticks, dense.truth);
    if rec.ticks.is_empty() {
        let (from_s, to_s) = (opts.from_s.unwrap_or(first), opts.to_s.unwrap_or(last));
        return Err(FigureError::EmptyWindow { path: rec.path, from_s, to_s, first_s: first, last_s: last });
    }
    if rec.truth.is_empty() && !rec.ticks.is_empty() {
        rec.states = index.read(&TopicFilter::only(&[Topic::State]), window).map_err(failed)?.states;
    }
    recording_figure(&rec, opts)
}

/// Per-tick columns of a recording, in tick order — or two entries per preview bucket, its
/// extremes in the order they occurred at its first and last tick's times.
struct Series {
    t: Vec<f64>,
    controller: Vec<ControllerKind>,
    safety: Vec<SafetyState>,
    x1: Vec<f64>,
    x1_true: bool,
    x_d: Vec<f64>,
    x_max: Vec<f64>,
    delta: Vec<f64>,
    u: Vec<f64>,
    h: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    /// The preview's up-crossings of x_max (`None`: find them in the ticks).
    crossings: Option<Vec<(f64, f64)>>,
}

impl Series {
    fn with_capacity(n: usize, x1_true: bool) -> Self {
        Series {
            t: Vec::with_capacity(n),
            controller: Vec::with_capacity(n),
            safety: Vec::with_capacity(n),
            x1: Vec::with_capacity(n),
            x1_true,
            x_d: Vec::with_capacity(n),
            x_max: Vec::with_capacity(n),
            delta: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            h: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            w: Vec::with_capacity(n),
            crossings: None,
        }
    }

    fn push(&mut self, t: f64, controller: ControllerKind, safety: SafetyState, q: [f64; QUANTITIES]) {
        self.t.push(t);
        self.controller.push(controller);
        self.safety.push(safety);
        for (column, value) in [
            (&mut self.x1, q[Quantity::X1.index()]),
            (&mut self.x_d, q[Quantity::XD.index()]),
            (&mut self.x_max, q[Quantity::XMax.index()]),
            (&mut self.delta, q[Quantity::Delta.index()]),
            (&mut self.u, q[Quantity::U.index()]),
            (&mut self.h, q[Quantity::H.index()]),
            (&mut self.v, q[Quantity::V.index()]),
            (&mut self.w, q[Quantity::W.index()]),
        ] {
            column.push(value);
        }
    }

    fn of(rec: &Recording) -> Self {
        let mut order: Vec<usize> = (0..rec.ticks.len()).collect();
        order.sort_by_key(|&i| rec.ticks[i].tick);
        let x1_true = !rec.truth.is_empty();
        // x1 per tick by walking the (tick-ordered) truth or state messages beside the ticks.
        let mut source: Vec<(u64, f64)> = if x1_true {
            rec.truth.iter().map(|m| (m.tick, m.x_m.first().copied().unwrap_or(f64::NAN))).collect()
        } else {
            rec.states.iter().map(|m| (m.tick, m.x_m.first().copied().unwrap_or(f64::NAN))).collect()
        };
        source.sort_by_key(|p| p.0);
        let mut j = 0;
        let mut s = Series::with_capacity(order.len(), x1_true);
        for i in order {
            let m = &rec.ticks[i];
            while j < source.len() && source[j].0 < m.tick {
                j += 1;
            }
            let x1 = if j < source.len() && source[j].0 == m.tick { source[j].1 } else { f64::NAN };
            s.push(
                m.t_s,
                m.controller,
                m.safety,
                [x1, m.x_d_m, m.x_max_m, m.delta_slack, m.u_sent_n, m.h, m.v, m.w_monitor],
            );
        }
        s
    }

    fn from_preview(p: &Preview) -> Self {
        let mut s = Series::with_capacity(2 * p.buckets.len(), p.x1_truth);
        let value = |b: &Bucket, i: usize| b.q.map(|q| q.map_or(f64::NAN, |pair| f64::from(pair[i])));
        for b in &p.buckets {
            s.push(b.t0, b.controller, b.safety, value(b, 0));
            if b.n > 1 {
                s.push(b.t1, b.controller, b.safety, value(b, 1));
            }
        }
        // Crossings are marked over armed time only (issue 26): a bucket is of one safety state.
        s.crossings = Some(
            p.buckets
                .iter()
                .filter(|b| b.safety == SafetyState::Armed)
                .filter_map(|b| b.crossing)
                .map(|(t, x)| (t, f64::from(x)))
                .collect(),
        );
        s
    }
}

/// Events named in the notes; more are counted ("+N more").
const EVENTS_NOTED: usize = 8;

/// The Δ bounds of the settings JSON a session recorded (spec §4).
fn delta_bounds(profile_json: &str) -> Option<(f64, f64)> {
    let v: serde_json::Value = serde_json::from_str(profile_json).ok()?;
    let u = v.get("uncertainty")?;
    Some((u.get("delta1_max")?.as_f64()?, u.get("delta2_max")?.as_f64()?))
}

/// The notes under the title: the controllers in force and the Δ bounds, with the times
/// they changed inside the window.
fn notes(rec: &Recording, s: &Series, range: std::ops::Range<usize>, t0: f64, t1: f64) -> Vec<String> {
    let controllers: Vec<String> = runs(&s.controller[range.clone()])
        .into_iter()
        .map(|(k, r)| format!("{} from {:.2} s", k.name(), s.t[range.start + r.start]))
        .collect();
    let mut bounds = Vec::new();
    let start = rec.session.as_ref().and_then(|si| delta_bounds(&si.profile));
    // The bounds at t0: the last applied edit before it, else the session's start.
    let mut current = start;
    for p in rec.params.iter().filter(|p| p.applied && p.t_s <= t0) {
        current = Some((p.delta1_max, p.delta2_max));
    }
    if let Some((d1, d2)) = current {
        bounds.push(format!("Δ1max = {d1} m/s², Δ2max = {d2} at {t0:.2} s"));
    }
    for p in rec.params.iter().filter(|p| p.applied && p.t_s > t0 && p.t_s <= t1) {
        if current != Some((p.delta1_max, p.delta2_max)) {
            current = Some((p.delta1_max, p.delta2_max));
            bounds.push(format!("Δ1max = {}, Δ2max = {} from {:.2} s", p.delta1_max, p.delta2_max, p.t_s));
        }
    }
    let mut out = vec![format!("controller: {}", controllers.join(", "))];
    if !bounds.is_empty() {
        out.push(format!("Δ bounds (the uncertainty the robust rows cover): {}", bounds.join(", ")));
    }
    let in_window: Vec<&EventRecord> = rec.events.iter().filter(|e| e.t_s >= t0 && e.t_s <= t1).collect();
    let mut events: Vec<String> =
        in_window.iter().take(EVENTS_NOTED).map(|e| format!("{:.2} s {}", e.t_s, event_name(e))).collect();
    // Never a silent cut: the rest are counted (all of them are in `cartlab info`).
    if in_window.len() > EVENTS_NOTED {
        events.push(format!("+{} more (cartlab info lists them)", in_window.len() - EVENTS_NOTED));
    }
    if !events.is_empty() {
        out.push(format!(
            "events (ticks at the panels' tops; grey: disarmed, red: e-stop/watchdog): {}",
            events.join(", ")
        ));
    }
    out
}

/// An event's short name on the figure: its kind as recorded (`armed`, `infeasible`, …).
fn event_name(e: &EventRecord) -> String {
    serde_json::to_value(e.kind).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

/// The figure of `rec` (its ticks in `opts`' window).
pub fn recording_figure(rec: &Recording, opts: &PlotOptions) -> Result<GridFigure, FigureError> {
    figure_of(rec, &Series::of(rec), opts)
}

/// The spans where the loop was not armed, shaded in every panel (grey disarmed, red
/// e-stopped or tripped), each to the end of its last tick's period `dt`.
fn unarmed_spans(s: &Series, range: std::ops::Range<usize>, dt: f64, t1: f64) -> Vec<Span> {
    let mut spans = Vec::new();
    for (state, r) in runs(&s.safety[range.clone()]) {
        let colour = match state {
            SafetyState::Armed => continue,
            SafetyState::Disarmed => style::DISARMED,
            SafetyState::EStop | SafetyState::Watchdog => style::STOPPED,
        };
        let (a, b) = (range.start + r.start, range.start + r.end - 1);
        spans.push(Span { t0: s.t[a], t1: (s.t[b] + dt).min(t1), colour });
    }
    spans
}

/// The x panel's crossing marks, at most one per four pixel columns: the preview's
/// up-crossings where the figure is drawn from it, else those of the ticks — over armed time
/// only (a disarmed cart past x_max is shaded, not marked).
fn crossing_marks(s: &Series, range: std::ops::Range<usize>, grid: &Columns) -> Vec<(f64, f64)> {
    let marks = Columns { columns: grid.columns / 4, ..*grid };
    match &s.crossings {
        Some(c) => one_per_column(c.iter().copied().filter(|&(t, _)| t >= grid.t0 && t <= grid.t1), &marks),
        None => up_crossings(
            &s.t,
            &s.x1,
            |i| if s.safety[i] == SafetyState::Armed { s.x_max[i] } else { f64::INFINITY },
            range,
            &marks,
        ),
    }
}

/// The figure of `s`, with the session, parameters and events of `rec`.
fn figure_of(rec: &Recording, s: &Series, opts: &PlotOptions) -> Result<GridFigure, FigureError> {
    let path = rec.path.clone();
    if s.t.is_empty() {
        return Err(FigureError::NoTicks { path });
    }
    let (first, last) = (s.t[0], s.t[s.t.len() - 1]);
    let t0 = opts.from_s.unwrap_or(first);
    let t1 = opts.to_s.unwrap_or(last);
    let range = window(&s.t, t0, t1);
    // `t1 <= t0` is false for a NaN bound, so NaN bounds are refused by asking the other way.
    if range.is_empty() || t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
        return Err(FigureError::EmptyWindow { path, from_s: t0, to_s: t1, first_s: first, last_s: last });
    }
    // The axis spans what was recorded inside the window, not an asked-for range past the end.
    let (t0, t1) = (t0.max(first), t1.min(last).max(t0.max(first) + 1e-9));
    let grid = Columns { t0, t1, columns: WIDTH_PX as usize };
    // Each panel once, in the order first asked (a list of 20 000 x's is one panel, not a
    // 4.6-megapixel-tall figure).
    let mut kinds: Vec<PanelKind> = Vec::new();
    for k in if opts.panels.is_empty() { &PanelKind::DEFAULT[..] } else { &opts.panels[..] } {
        if !kinds.contains(k) {
            kinds.push(*k);
        }
    }

    let dt = rec.session.as_ref().map_or(0.0, |si| 1.0 / si.rate_hz.max(1e-9));
    let spans = unarmed_spans(s, range.clone(), dt, t1);
    // The axis runs to the end of the last tick's period (and a hair past, so a whole second
    // there gets its label: 10.0 on a 10 s session, not 9.0).
    let t_axis = if opts.to_s.is_none() { t1 + dt + 1e-9 * t1.abs().max(1.0) } else { t1 };
    let events: Vec<(f64, String)> =
        rec.events.iter().filter(|e| e.t_s >= t0 && e.t_s <= t1).map(|e| (e.t_s, event_name(e))).collect();
    let view = View { rec, s, range: range.clone(), grid, t0, t1 };
    let mut panels = Vec::new();
    let mut clipped = Vec::new();
    for kind in &kinds {
        let mut p = Panel {
            x_range: (t0, t_axis),
            spans: spans.clone(),
            events: events.clone(),
            event_labels: panels.is_empty(),
            ..Panel::default()
        };
        view.fill(&mut p, *kind);
        let n = super::panel::clip_absurd(&mut p, kind.plausible_limit());
        if n > 0 {
            clipped.push(format!("{} ({n})", kind.name()));
        }
        p.y_range = match (kind, opts.x_ylim_mm) {
            (PanelKind::X, Some(lim)) => lim,
            _ => y_range(&p.lines, &[]),
        };
        if matches!(kind, PanelKind::X | PanelKind::H) {
            p.y_ticks = ticks_every_nice_step(p.y_range, 12);
        }
        panels.push(p);
    }
    if let Some(last) = panels.last_mut() {
        last.x_label = Some("t [s]".to_string());
    }
    let name = rec.path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let title = match &rec.session {
        Some(si) => {
            format!("{name} — rig {} ({}), {} Hz, t ∈ [{t0:.2}, {t1:.2}] s", si.rig_name, si.backend, si.rate_hz)
        }
        None => format!("{name} — t ∈ [{t0:.2}, {t1:.2}] s"),
    };
    let mut notes = notes(rec, s, range, t0, t1);
    if !clipped.is_empty() {
        notes.push(format!(
            "values no rig records clipped for drawing in panel {} (a corrupted or crafted recording?)",
            clipped.join(", ")
        ));
    }
    if s.crossings.is_some() {
        notes.push(format!(
            "drawn from the recording's preview: min/max per {} ms, exact to a pixel column (--exact decodes every tick)",
            BUCKET_S * 1e3
        ));
    }
    let n = panels.len();
    Ok(GridFigure {
        title,
        height: super::layout::header_px(notes.len()) + PANEL_PX * n as u32,
        notes,
        panels,
        rows: n,
        cols: 1,
        width: WIDTH_PX,
    })
}

/// What every panel of one figure is drawn from: the recording, its series, the window's
/// ticks and pixel columns.
struct View<'a> {
    rec: &'a Recording,
    s: &'a Series,
    range: std::ops::Range<usize>,
    grid: Columns,
    t0: f64,
    t1: f64,
}

impl View<'_> {
    /// Each controller's run of `v`, coloured and labelled by the controller.
    fn traces(&self, v: &[f64]) -> Vec<Line> {
        let s = self.s;
        lines_by_key(&s.t, v, &s.controller, self.range.clone(), &self.grid, style::controller, |k| {
            k.name().to_string()
        })
    }

    fn reference(&self, v: &[f64], colour: plotters::style::RGBColor, width: u32, label: &str) -> Line {
        Line { points: min_max(&self.s.t, v, self.range.clone(), &self.grid), colour, width, label: Some(label.into()) }
    }

    /// The label, lines and marks of a `kind` panel.
    fn fill(&self, p: &mut Panel, kind: PanelKind) {
        let (s, range, grid, t0, t1) = (self.s, self.range.clone(), &self.grid, self.t0, self.t1);
        let mm = |v: &[f64]| v.iter().map(|x| x * 1e3).collect::<Vec<f64>>();
        match kind {
            // In mm, ticks every 1–2 mm where the data allow (issue 26): a 0.5 mm margin reads.
            PanelKind::X => {
                p.y_label = if s.x1_true { "x₁ (true) [mm]" } else { "x₁ (estimate) [mm]" }.to_string();
                let (x1, x_d, x_max) = (mm(&s.x1), mm(&s.x_d), mm(&s.x_max));
                p.lines = self.traces(&x1);
                p.lines.push(self.reference(&x_d, style::BOUND, 1, "x_d"));
                p.lines.push(self.reference(&x_max, style::X_MAX, 2, "x_max"));
                p.markers = crossing_marks(s, range.clone(), grid).into_iter().map(|(t, x)| (t, x * 1e3)).collect();
                let armed_level = |i: usize| if s.safety[i] == SafetyState::Armed { x_max[i] } else { f64::NAN };
                p.bands = above_columns(&s.t, &x1, armed_level, range, grid);
            }
            // Traces alone: the slack, the CLF and the monitor have no reference line.
            PanelKind::Delta | PanelKind::V | PanelKind::W => {
                let (label, v) = match kind {
                    PanelKind::Delta => ("δ, CLF slack [V/s]", &s.delta),
                    PanelKind::V => ("V(η), CLF [1]", &s.v),
                    _ => ("w, Theorem 1 monitor [1]", &s.w),
                };
                p.y_label = label.to_string();
                p.lines = self.traces(v);
            }
            PanelKind::U => {
                p.y_label = "u sent [N]".to_string();
                p.lines = self.traces(&s.u);
                if let Some((lo, hi)) = self.rec.session.as_ref().and_then(|si| si.input_bounds_n()) {
                    for (b, name) in [(lo, "u_min"), (hi, "u_max")] {
                        p.lines.push(Line {
                            points: vec![(t0, b), (t1, b)],
                            colour: style::BOUND,
                            width: 1,
                            label: (name == "u_max").then(|| "u_min, u_max".to_string()),
                        });
                    }
                }
            }
            PanelKind::H => {
                p.y_label = "h = x_max − x₁ [mm]".to_string();
                p.lines = self.traces(&mm(&s.h));
                p.lines.push(Line { points: vec![(t0, 0.0), (t1, 0.0)], colour: style::X_MAX, width: 1, label: None });
            }
        }
    }
}
