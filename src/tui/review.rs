//! Review of a recording at any length (issue 30): what the review owns is the recording's
//! index and a bounded cache of decoded chunks; the console state (`App`) holds only the
//! points around the visible window.
//!
//! - **At open**, nothing dense is decoded: the index walk (no decompression), the `session`
//!   metadata, the sparse topics (`/control/params`, `/events`: only the chunks that hold
//!   them) and the writer's preview (`record::preview`) give the header, the table in force
//!   at any time, the log, the jump marks (the first x_max up-crossing of each 0.1 s bucket is
//!   kept at its own tick in the preview; every one inside the loaded window is marked too) and the worst x1 (the preview's worst armed bucket, decoded to its tick).
//!   A recording without a whole preview — cut before its last flush — has the preview
//!   records it holds merged, and the ticks after them streamed a few chunks at a time
//!   through the writer's own accumulator, with a progress line, never all at once.
//! - **Per window**: the points of `[t0 − W, t1 + W]` around the visible `[t0, t1]` (W its
//!   width, less where the span would pass [`SPAN_TICKS`]) are assembled from the chunks whose message indexes say they hold ticks there;
//!   decoded chunks stay in an LRU of at most [`CACHED_TICKS`] ticks (beyond what the span
//!   itself needs), so paging back and forth decodes nothing twice and memory is bounded by
//!   the window, not by the file.
//! - **The residual scatter** is computed for the loaded span when it is shown.
//! - **Damage**: every chunk is verified in the background (one thread of its own, so the
//!   window's decoding is never queued behind it); the header says so when it ends.

use std::collections::{HashMap, VecDeque};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use super::TuiError;
use super::app::{self, App, FULL_RATE_WINDOW_S, Header, Mode, Point, Worst};
use crate::config::Profile;
use crate::engine::Param;
use crate::record::preview::{Bucket, Preview, PreviewAccumulator, Quantity};
use crate::record::reader::{Recovery, Skip, TopicFilter};
use crate::record::types::topics::{StateMsg, TickMsg, TruthMsg};
use crate::record::{RecordError, RecordingIndex, Topic};
use crate::vocab::SafetyState;

/// Decoded ticks the chunk cache keeps beyond those of the loaded span (about 40 MB: a point
/// and its truth and estimate rows are about 200 B). Zooming out to a minute at 1 kHz had
/// reached 240 MB with 500 000.
pub const CACHED_TICKS: usize = 200_000;

/// Most ticks the loaded span holds (about 30 MB of points): a minute's window at 1 kHz and
/// a window-width either side; less margin at higher rates.
pub const SPAN_TICKS: usize = 200_000;

/// Preview buckets decoded at most to find the worst x1 (a first screen's bound).
pub const WORST_BUCKETS: usize = 64;

/// In the overview, the ticks of the preview buckets this close to the cursor are decoded \[s\].
pub const EXACT_AROUND_CURSOR_S: f64 = 1.0;

/// The dense topics a plotted point is made of.
fn dense() -> TopicFilter {
    TopicFilter::only(&[Topic::Tick, Topic::State, Topic::Truth])
}

/// One decoded chunk: its ticks as points (x1, x2, v1 and the input bounds still to be
/// joined) and the truth and estimate rows to join them with, by tick number.
#[derive(Debug, Default)]
struct ChunkTicks {
    ticks: Vec<Point>,
    /// (tick, x1, x2, v1) of `/sim/truth`.
    truth: Vec<(u64, f64, Option<f64>, f64)>,
    /// (tick, x1, v1) of `/cart/state`.
    states: Vec<(u64, f64, f64)>,
}

impl ChunkTicks {
    fn visit(&mut self, topic: Topic, data: &[u8]) -> Result<(), crate::record::error::MessageError> {
        match topic {
            Topic::Tick => {
                let t: TickMsg = serde_json::from_slice(data)?;
                self.ticks.push(Point {
                    t_s: t.t_s,
                    x1: f64::NAN,
                    x2: None,
                    x_max: t.x_max_m,
                    x_d: t.x_d_m,
                    delta: t.delta_slack,
                    u: t.u_sent_n,
                    u_min: f64::NAN,
                    u_max: f64::NAN,
                    v: t.v,
                    h: t.h,
                    w: t.w_monitor,
                    tick: t.tick,
                    controller: Some(t.controller),
                    armed: t.safety == SafetyState::Armed,
                    x1_true: false,
                    v1: f64::NAN,
                    status: Some(t.status),
                    solve_us: t.solve_time_us,
                });
            }
            Topic::Truth => {
                let t: TruthMsg = serde_json::from_slice(data)?;
                let first = t.x_m.first().copied().unwrap_or(f64::NAN);
                let v1 = t.v_m_s.first().copied().unwrap_or(f64::NAN);
                self.truth.push((t.tick, first, t.x_m.get(1).copied(), v1));
            }
            Topic::State => {
                let s: StateMsg = serde_json::from_slice(data)?;
                let first = s.x_m.first().copied().unwrap_or(f64::NAN);
                self.states.push((s.tick, first, s.v_m_s.first().copied().unwrap_or(f64::NAN)));
            }
            _ => {}
        }
        Ok(())
    }
}

/// Where the check of every chunk beside the screen stands (the header says it).
#[derive(Debug, Clone, PartialEq)]
enum ChunkCheck {
    Running,
    Done,
    /// It could not start or was cut short, and why.
    NotRun(String),
}

/// A review's source: the recording's index, what was read of it at open, and the chunk cache.
pub struct Reviewer<'i> {
    path: PathBuf,
    index: &'i RecordingIndex<'i>,
    /// The input bounds in force at the start, and every applied edit of them (tick, session
    /// time, which, value).
    start_bounds: (f64, f64),
    bound_edits: Vec<(u64, f64, Param, f64)>,
    /// The recording's preview (whole, or built at open): the overview's points.
    preview: Preview,
    /// The overview last built: its window and the cursor \[s\].
    overview_at: Option<(f64, f64, f64)>,
    /// Decoded chunks, least recently used first.
    cache: VecDeque<(usize, ChunkTicks)>,
    /// The span whose points `App::series` holds \[s\]; `None` before the first.
    loaded: Option<(f64, f64)>,
    /// The span the review's residuals were computed for.
    residuals_for: Option<(f64, f64)>,
    /// Damaged chunks met while decoding windows, and those the check of every chunk found.
    skips: Vec<Skip>,
    /// Where the check of every chunk stands.
    check: ChunkCheck,
    /// Damaged units met while decoding windows: not decoded again.
    damaged_units: Vec<usize>,
    /// The recording's parameter records (for the residuals' input bounds).
    params: Vec<crate::vocab::ParamRecord>,
    /// Ticks the chunk cache keeps beyond the loaded span's ([`CACHED_TICKS`]).
    cache_ticks: usize,
    /// Chunks decoded since open (for tests and the benchmark: paging back decodes none).
    pub chunks_decoded: usize,
}

impl<'i> Reviewer<'i> {
    /// Opens the recording at `path` (its `index`) for review: the sparse topics and the
    /// preview (built, with a progress line on stderr, when the file has none that covers it).
    /// Returns the reviewer and the console's state at its first screen (the window at the
    /// start).
    pub fn open(index: &'i RecordingIndex<'i>, path: &Path) -> Result<(Reviewer<'i>, App), TuiError> {
        let sparse = index.read(&TopicFilter::only(&[Topic::Params, Topic::Events]), None)?;
        let profile = Profile::embedded_default().map_err(|e| TuiError::Engine(e.to_string()))?;
        let session = index.session().cloned();
        let recovery = index.recovery(&[]);
        let header = Header {
            backend: session.as_ref().map(|s| s.rig_name.clone()).unwrap_or_else(|| "recording".into()),
            rate_hz: session.as_ref().map(|s| s.rate_hz).unwrap_or(0.0),
            recording: Some(recording_line(path, &recovery)),
            recording_bytes: recovery.bytes_total,
        };
        // The settings the recording says the session started with; today's embedded profile
        // only for a recording made before cartlab recorded them.
        let recorded = session.as_ref().and_then(|s| {
            let settings = serde_json::from_str::<crate::control::QpSettings>(&s.settings).ok()?;
            Some((settings, if s.x_max_m.is_finite() { s.x_max_m } else { profile.x_max }))
        });
        let (settings, x_max) = recorded.unwrap_or_else(|| (profile.settings.clone(), profile.x_max));
        let mut app = App::new(Mode::Review, header, settings, x_max, 1);
        // The input bounds are the recording's, not today's profile's: those in force at the
        // start, then every applied live edit of them at its tick.
        let start_bounds = session
            .as_ref()
            .and_then(|s| s.input_bounds_n())
            .unwrap_or((profile.settings.u_min[0], profile.settings.u_max[0]));
        let bound_edits = sparse
            .params
            .iter()
            .filter(|p| p.applied)
            .filter_map(|p| app::parse_set(&p.intent).map(|(param, v)| (p.tick, p.t_s, param, v)))
            .filter(|(_, _, param, _)| matches!(param, Param::UMin | Param::UMax))
            .collect();
        app.events = sparse.events.iter().cloned().collect();
        app.load_params(&sparse.params);
        let preview = match index.preview() {
            Some(p) => p,
            None => preview_by_streaming(index, path)?,
        };
        let span_s = match (preview.buckets.first(), preview.buckets.last()) {
            (Some(a), Some(b)) => (a.t0, b.t1),
            _ => (0.0, 0.0),
        };
        if let Some(last) = preview.buckets.last() {
            app.controller = last.controller;
        }
        // The widest window decoded at full rate: a minute, less where a minute would pass
        // SPAN_TICKS (above about 3.3 kHz; the margins either side shrink first).
        let rate = session.as_ref().map_or(1000.0, |s| s.rate_hz).max(1.0);
        let full_rate_window_s = (SPAN_TICKS as f64 / rate).clamp(2.0, FULL_RATE_WINDOW_S);
        app.review = Some(app::Review {
            cursor_s: span_s.0,
            span_s,
            full_rate_window_s,
            crossings: crossings(&preview),
            ..app::Review::default()
        });
        let mut reviewer = Reviewer {
            path: path.to_path_buf(),
            index,
            start_bounds,
            bound_edits,
            preview: Preview::default(),
            overview_at: None,
            cache: VecDeque::new(),
            loaded: None,
            residuals_for: None,
            skips: Vec::new(),
            check: ChunkCheck::Running,
            damaged_units: Vec::new(),
            params: sparse.params.clone(),
            cache_ticks: CACHED_TICKS,
            chunks_decoded: 0,
        };
        app.header.recording = Some(reviewer.header_line());
        app.worst = reviewer.worst(&preview)?;
        reviewer.preview = preview;
        reviewer.refresh(&mut app)?;
        Ok((reviewer, app))
    }

    /// Brings the console's state up to what the screen needs: the points around the visible
    /// window (decoding only the chunks the cache lacks), and the residuals of that span when
    /// the scatter is shown. Call before each draw; cheap when nothing moved.
    pub fn refresh(&mut self, app: &mut App) -> Result<(), TuiError> {
        let Some(review) = app.review.as_ref() else { return Ok(()) };
        let (first, last) = review.span_s;
        let (t0, t1) = super::view::time_window(app);
        if app.is_overview() {
            let cursor = app.cursor_s();
            if self.overview_at != Some((t0, t1, cursor)) {
                app.series = self.overview_points((t0, t1), cursor, (first, last))?.into();
                self.overview_at = Some((t0, t1, cursor));
                self.loaded = None;
                app.header.recording = Some(self.header_line());
            }
            return self.refresh_residuals(app);
        }
        self.overview_at = None;
        let covered = self.loaded.is_some_and(|(a, b)| (a <= t0 || a <= first) && (b >= t1 || b >= last));
        if !covered {
            // One window-width either side, so scrubbing and paging stay inside it; less at
            // rates where that would pass SPAN_TICKS (a 60 s window at 20 kHz).
            let width = t1 - t0;
            let rate = if app.header.rate_hz > 0.0 { app.header.rate_hz } else { 1000.0 };
            let margin = width.min((SPAN_TICKS as f64 / rate - width) / 2.0).max(0.0);
            let span = ((t0 - margin).max(first), (t1 + margin).min(last).max(first));
            app.series = self.points(span)?.into();
            self.loaded = Some(span);
            app.header.recording = Some(self.header_line());
        }
        self.refresh_residuals(app)
    }

    /// The scatter's residuals for the loaded span, when it is shown; a span without any
    /// ends the scatter with the reason on the status line.
    fn refresh_residuals(&mut self, app: &mut App) -> Result<(), TuiError> {
        let overview = app.is_overview();
        let Some(review) = app.review.as_mut() else { return Ok(()) };
        if review.scatter && overview {
            review.scatter = false;
            app.status = Some(format!(
                "the residual scatter is computed at full rate: zoom to {:.0} s or less (+)",
                review.full_rate_window_s
            ));
            return Ok(());
        }
        if !review.scatter {
            return Ok(());
        }
        if self.residuals_for == self.loaded {
            // Asked again where there are none: the reason again, not a silent time plot.
            if let Err(why) = &review.residuals {
                review.scatter = false;
                app.status = Some(format!("no residual scatter: {why}"));
            }
            return Ok(());
        }
        let Some(span) = self.loaded else { return Ok(()) };
        // Decoded into what the residuals use (a few dozen bytes a tick), not whole messages:
        // a minute's span of whole ticks had reached 240 MB.
        review.residuals = crate::identify::residual::window_residuals(self.index, &self.path, span, &self.params)
            .map_err(|e| e.to_string())
            .and_then(|r| {
                if r.t_s.is_empty() { Err("no armed, unsaturated ticks to compute them from".into()) } else { Ok(r) }
            });
        self.residuals_for = self.loaded;
        if let Err(why) = &review.residuals {
            review.scatter = false;
            app.status = Some(format!("no residual scatter: {why}"));
        }
        Ok(())
    }

    /// The header's recording line: the path, what is known lost (cut, damaged chunks), and
    /// whether the check of every chunk is still running.
    pub fn header_line(&self) -> String {
        let line = recording_line(&self.path, &self.index.recovery(&self.skips));
        match &self.check {
            ChunkCheck::Running => line + " · checking every chunk…",
            ChunkCheck::Done => line,
            ChunkCheck::NotRun(why) => format!("{line} · chunks not checked: {why}"),
        }
    }

    /// The check of every chunk (`RecordingIndex::verify_chunks`) ended and found `damaged`.
    pub(crate) fn checked(&mut self, damaged: Vec<Skip>) {
        self.skips.extend(damaged);
        self.check = ChunkCheck::Done;
    }

    /// The check of every chunk did not run to its end, and why: the header says so (a
    /// damaged chunk no window read may then go unreported).
    pub fn not_checked(&mut self, why: &str) {
        self.check = ChunkCheck::NotRun(why.to_string());
    }

    /// The check of every chunk is still running.
    pub fn checking(&self) -> bool {
        self.check == ChunkCheck::Running
    }

    /// Sets the chunk cache's bound beyond the loaded span \[ticks\] (tests: eviction on a
    /// short recording).
    pub fn set_cache_ticks(&mut self, ticks: usize) {
        self.cache_ticks = ticks;
    }

    /// Ticks the chunk cache holds now (the loaded span's and up to [`CACHED_TICKS`] more).
    pub fn cached_ticks(&self) -> usize {
        self.cache.iter().map(|(_, t)| t.ticks.len()).sum()
    }

    /// The points of every tick in the chunks that hold ticks inside `span`, joined with
    /// their truth and estimate, the input bounds in force at each.
    fn points(&mut self, span: (f64, f64)) -> Result<Vec<Point>, RecordError> {
        let units = self.index.units_in(&dense(), span);
        // A damaged chunk is decoded once: it stays skipped (and reported) after that.
        let missing: Vec<usize> = units
            .iter()
            .copied()
            .filter(|u| !self.cache.iter().any(|(c, _)| c == u) && !self.damaged_units.contains(u))
            .collect();
        let (decoded, skips) =
            self.index
                .decode_units(&missing, &dense(), |acc: &mut ChunkTicks, topic, _, data| acc.visit(topic, data))?;
        self.chunks_decoded += decoded.len();
        self.damaged_units.extend(skips.iter().map(Skip::unit));
        self.skips.extend(skips);
        self.cache.extend(decoded);
        // The span's chunks to the back (most recently used), the oldest others out.
        for &u in &units {
            if let Some(i) = self.cache.iter().position(|(c, _)| *c == u)
                && let Some(entry) = self.cache.remove(i)
            {
                self.cache.push_back(entry);
            }
        }
        let needed: usize = self.cache.iter().filter(|(c, _)| units.contains(c)).map(|(_, t)| t.ticks.len()).sum();
        while self.cache.iter().map(|(_, t)| t.ticks.len()).sum::<usize>() > needed + self.cache_ticks {
            self.cache.pop_front();
        }
        let parts: Vec<&ChunkTicks> =
            units.iter().filter_map(|u| self.cache.iter().find(|(c, _)| c == u)).map(|(_, t)| t).collect();
        // A chunk of ticks may reach past the span, where the truth and estimate chunks it
        // would be joined with were not asked for: only the span's ticks are kept.
        let mut points = join(&parts, self.start_bounds, &self.bound_edits);
        points.retain(|p| p.t_s >= span.0 && p.t_s <= span.1);
        Ok(points)
    }

    /// The overview of `window`: two points per preview bucket (its minimum and maximum of
    /// every quantity, in the order they occurred — a pixel column's extremes are exact), and
    /// the decoded ticks of the buckets within [`EXACT_AROUND_CURSOR_S`] of the cursor, so
    /// the numbers, the table and `,` `.` at the cursor read real ticks.
    fn overview_points(
        &mut self,
        window: (f64, f64),
        cursor: f64,
        span: (f64, f64),
    ) -> Result<Vec<Point>, RecordError> {
        let near = |b: &Bucket| b.t1 >= cursor - EXACT_AROUND_CURSOR_S && b.t0 <= cursor + EXACT_AROUND_CURSOR_S;
        let exact_from = self.preview.buckets.iter().find(|b| near(b)).map_or(cursor, |b| b.t0).max(span.0);
        let exact_to = self.preview.buckets.iter().rev().find(|b| near(b)).map_or(cursor, |b| b.t1).min(span.1);
        let exact = self.points((exact_from, exact_to))?;
        let (mut u_min, mut u_max) = self.start_bounds;
        let mut edits = self.bound_edits.iter().peekable();
        let mut out = Vec::new();
        let mut exact = Some(exact);
        for b in self.preview.buckets.iter().filter(|b| b.t1 >= window.0 && b.t0 <= window.1) {
            // Each point with the bounds in force at its own time: an edit inside the bucket
            // shows at its second point.
            let mut at = |t: f64| {
                while let Some((_, _, param, v)) = edits.next_if(|(_, at, _, _)| *at <= t) {
                    match param {
                        Param::UMin => u_min = *v,
                        _ => u_max = *v,
                    }
                }
                (u_min, u_max)
            };
            let bounds = [at(b.t0), at(b.t1)];
            if near(b) {
                out.extend(exact.take().into_iter().flatten());
                continue;
            }
            out.extend(bucket_points(b, self.preview.x1_truth, bounds));
        }
        Ok(out)
    }

    /// The worst x1 over the armed ticks, exactly: the armed preview buckets in the order of
    /// their least possible margin (lowest x_max less highest x1: no tick of the bucket has
    /// less), each decoded to its ticks, until the next one's least possible margin is above
    /// the least found (x_max edited inside a bucket makes its bound loose, so the first
    /// bucket is not always the worst). At most [`WORST_BUCKETS`] are decoded.
    fn worst(&mut self, preview: &Preview) -> Result<Option<Worst>, RecordError> {
        let bound = |b: &Bucket| {
            let x1 = b.q[Quantity::X1.index()]?;
            let x_max = b.q[Quantity::XMax.index()]?;
            Some(f64::from(x_max[0].min(x_max[1])) - f64::from(x1[0].max(x1[1])))
        };
        let mut candidates: Vec<(f64, f64, f64)> = preview
            .buckets
            .iter()
            .filter(|b| b.safety == SafetyState::Armed)
            .filter_map(|b| Some((bound(b)?, b.t0, b.t1)))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut worst: Option<Worst> = None;
        for &(least, t0, t1) in candidates.iter().take(WORST_BUCKETS) {
            // The bound is in f32: within a few of its ulps of the best, the bucket is read too.
            if worst.is_some_and(|w| least > w.margin_m() + 1e-8) {
                break;
            }
            let points = self.points((t0, t1))?;
            let here = points
                .iter()
                .filter(|p| p.armed && p.t_s >= t0 && p.t_s <= t1 && (p.x_max - p.x1).is_finite())
                .min_by(|a, b| (a.x_max - a.x1).total_cmp(&(b.x_max - b.x1)));
            if let Some(p) = here
                && worst.is_none_or(|w| p.x_max - p.x1 < w.margin_m())
            {
                worst = Some(Worst { t_s: p.t_s, x1: p.x1, x_max: p.x_max });
            }
        }
        Ok(worst)
    }
}

/// A preview bucket as the two points the overview draws (one for a bucket of one tick):
/// every quantity's extremes in the order they occurred. x_max is the bucket's highest for
/// both, so a point is above it only where x1 rose above every x_max of the bucket (the
/// overview never shows a crossing that was not; one under an x_max lowered inside a 0.1 s
/// bucket shows at full rate).
fn bucket_points(b: &Bucket, x1_true: bool, bounds: [(f64, f64); 2]) -> impl Iterator<Item = Point> {
    let q = |k: Quantity, i: usize| b.q[k.index()].map_or(f64::NAN, |p| f64::from(p[i]));
    let x_max = b.q[Quantity::XMax.index()].map_or(f64::NAN, |p| f64::from(p[0].max(p[1])));
    let point = move |i: usize, t_s: f64| Point {
        t_s,
        x1: q(Quantity::X1, i),
        x2: None,
        x_max,
        x_d: q(Quantity::XD, i),
        delta: q(Quantity::Delta, i),
        u: q(Quantity::U, i),
        u_min: bounds[i].0,
        u_max: bounds[i].1,
        v: q(Quantity::V, i),
        h: q(Quantity::H, i),
        w: q(Quantity::W, i),
        tick: 0,
        controller: Some(b.controller),
        armed: b.safety == SafetyState::Armed,
        x1_true,
        v1: f64::NAN,
        status: None,
        solve_us: f64::NAN,
    };
    let second = (b.n > 1).then(|| point(1, b.t1));
    std::iter::once(point(0, b.t0)).chain(second)
}

/// The chunks' ticks in file order, each joined with its truth (x1, x2, v1) or else its
/// estimate, and the input bounds in force at it.
fn join(parts: &[&ChunkTicks], start_bounds: (f64, f64), edits: &[(u64, f64, Param, f64)]) -> Vec<Point> {
    let truth: HashMap<u64, (f64, Option<f64>, f64)> =
        parts.iter().flat_map(|c| c.truth.iter()).map(|&(k, x1, x2, v1)| (k, (x1, x2, v1))).collect();
    let states: HashMap<u64, (f64, f64)> =
        parts.iter().flat_map(|c| c.states.iter()).map(|&(k, x1, v1)| (k, (x1, v1))).collect();
    let (mut u_min, mut u_max) = start_bounds;
    let mut edits = edits.iter().peekable();
    let mut out = Vec::with_capacity(parts.iter().map(|c| c.ticks.len()).sum());
    for p in parts.iter().flat_map(|c| c.ticks.iter()) {
        while let Some((_, _, param, v)) = edits.next_if(|(tick, _, _, _)| *tick <= p.tick) {
            match param {
                Param::UMin => u_min = *v,
                _ => u_max = *v,
            }
        }
        let mut p = *p;
        let tr = truth.get(&p.tick);
        let st = states.get(&p.tick);
        p.x1_true = tr.is_some_and(|t| !t.0.is_nan());
        p.x1 = tr.map(|t| t.0).filter(|x| !x.is_nan()).or_else(|| st.map(|s| s.0)).unwrap_or(f64::NAN);
        p.x2 = tr.and_then(|t| t.1);
        p.v1 = tr.map(|t| t.2).filter(|v| !v.is_nan()).or_else(|| st.map(|s| s.1)).unwrap_or(f64::NAN);
        p.u_min = u_min;
        p.u_max = u_max;
        out.push(p);
    }
    out
}

/// Every up-crossing of x_max the preview kept, at its own tick, as a jump mark.
fn crossings(preview: &Preview) -> Vec<(f64, String)> {
    preview
        .buckets
        .iter()
        .filter_map(|b| {
            let (t, x1) = b.crossing?;
            let x_max = b.q[Quantity::XMax.index()].map_or(f64::NAN, |m| f64::from(m[0].min(m[1])));
            Some((t, format!("x1 {:.3} cm crosses x_max {:.3} cm", f64::from(x1) * 100.0, x_max * 100.0)))
        })
        .collect()
}

/// The header's recording line: the path, with any damage and truncation noted.
fn recording_line(path: &Path, recovery: &Recovery) -> String {
    format!(
        "{}{}{}",
        path.display(),
        recovery.damage_summary().map(|d| format!(" ({d})")).unwrap_or_default(),
        if recovery.complete { String::new() } else { format!(" (truncated: {})", recovery.note) }
    )
}

/// A preview for a recording that has none covering it (cut before its last flush): the
/// preview records it holds, then the ticks after their last bucket streamed a few chunks at
/// a time through the writer's own accumulator, with a progress line on stderr when it is a
/// terminal.
fn preview_by_streaming(index: &RecordingIndex<'_>, path: &Path) -> Result<Preview, RecordError> {
    let mut preview = index.preview_prefix();
    let after = preview.buckets.last().map_or(f64::NEG_INFINITY, |b| b.t1);
    preview.merge(stream_preview(index, path, after)?);
    Ok(preview)
}

/// The preview of the ticks after `after_s` (session time), streamed.
fn stream_preview(index: &RecordingIndex<'_>, path: &Path, after_s: f64) -> Result<Preview, RecordError> {
    #[derive(Default)]
    struct Part {
        ticks: Vec<TickMsg>,
        states: Vec<StateMsg>,
        truth: Vec<TruthMsg>,
    }
    let units = index.units_in(&dense(), (after_s, f64::INFINITY));
    let total = units.len().max(1);
    let tty = std::io::stderr().is_terminal();
    let mut acc = PreviewAccumulator::default();
    let (mut pending, mut states, mut truth) = (VecDeque::<TickMsg>::new(), HashMap::new(), HashMap::new());
    // Each topic is in chunks of its own, in any order within a flush: a tick is added once
    // its estimate's topic and (in a simulated session) its truth's have reached two ticks
    // beyond it, so whatever of it the file holds is in.
    let has_truth = index.span_s(Topic::Truth).is_some();
    let mut done = 0usize;
    let mut newest = [0u64; 3];
    let mut drain = |pending: &mut VecDeque<TickMsg>,
                     states: &mut HashMap<u64, StateMsg>,
                     truth: &mut HashMap<u64, TruthMsg>,
                     upto: u64| {
        while pending.front().is_some_and(|t| t.tick.saturating_add(2) <= upto) {
            let Some(t) = pending.pop_front() else { break };
            let st =
                states.remove(&t.tick).unwrap_or(StateMsg { tick: t.tick, t_s: t.t_s, x_m: vec![], v_m_s: vec![] });
            let tr = truth.remove(&t.tick);
            if t.t_s > after_s { acc.add(&t, &st, tr.as_ref()) } else { acc.follow(&t, &st, tr.as_ref()) }
        }
    };
    index.stream_units(
        &units,
        &dense(),
        |p: &mut Part, topic, _, data| {
            match topic {
                Topic::Tick => {
                    let t: TickMsg = serde_json::from_slice(data)?;
                    // The last tick the prefix covers is taken too, as the one before.
                    if t.t_s >= after_s {
                        p.ticks.push(t);
                    }
                }
                Topic::State => p.states.push(serde_json::from_slice(data)?),
                Topic::Truth => p.truth.push(serde_json::from_slice(data)?),
                _ => {}
            }
            Ok(())
        },
        |p: Part| {
            newest[0] = newest[0].max(p.ticks.last().map_or(0, |t| t.tick));
            newest[1] = newest[1].max(p.states.last().map_or(0, |t| t.tick));
            newest[2] = newest[2].max(p.truth.last().map_or(0, |t| t.tick));
            pending.extend(p.ticks);
            states.extend(p.states.into_iter().map(|s| (s.tick, s)));
            truth.extend(p.truth.into_iter().map(|t| (t.tick, t)));
            let upto = newest[0].min(newest[1]).min(if has_truth { newest[2] } else { u64::MAX });
            drain(&mut pending, &mut states, &mut truth, upto);
            done += 1;
            if tty {
                // A terminal gone (an ssh session dropped) must not end the review here.
                let share = 100.0 * done as f64 / total as f64;
                let _ =
                    write!(std::io::stderr(), "\rreading {} (it has no whole preview): {share:3.0} %", path.display());
            }
        },
    )?;
    drain(&mut pending, &mut states, &mut truth, u64::MAX);
    if tty {
        let _ = writeln!(std::io::stderr());
    }
    Ok(acc.take())
}
