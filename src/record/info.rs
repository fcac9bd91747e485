//! `cartlab info`: what a recording holds, without decompressing its millions of ticks.
//!
//! Counts and rates come from the message indexes; controllers, `max x1` against `x_max`
//! and the violations — over the armed ticks, and apart over the others — from the writer's
//! tick digests ([`super::digest`]), merged. Where
//! `/sim/truth` records what x1 did during each hold (`x1_peak_m`, `above_s`, on the
//! simulator's substeps) those are the figures; older recordings give the tick-end x1. Ticks no
//! digest covers — the tail of a cut file, or a file written without digests — are decoded
//! (`/control/tick`, `/sim/truth`, `/cart/state`, through a field scanner) and accumulated
//! by the same code. `/control/params` and `/events` are small and decoded in full;
//! `/cart/sample` is only counted.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::digest::{Accumulator, TickDigest, TickFacts, TravelFigures};
use super::error::{MessageError, RecordError};
use super::mmap::FileBytes;
use super::reader::{Index, Recovery, TopicFilter};
use super::topic::Topic;
use super::types::SessionInfo;
use super::types::topics::{StateMsg, TickMsg, TruthMsg};
use crate::control::ControllerKind;
use crate::vocab::{EventRecord, ParamRecord, SafetyState, StatsRecord};

pub use super::digest::ENCODER_COUNT_M;

/// How `info` reads a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InfoOptions {
    /// Use the writer's tick digests where they cover the ticks (fast); `false` decodes
    /// every tick (slow on long recordings; the reference the digests are tested against).
    pub use_digests: bool,
}

impl Default for InfoOptions {
    fn default() -> Self {
        InfoOptions { use_digests: true }
    }
}

/// One topic's line in `info`: its message count and mean rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicInfo {
    /// The topic's name (`<channel N>` for a channel the file never described).
    pub topic: String,
    /// Messages of the topic in the readable part of the file.
    pub messages: u64,
    /// Mean rate over the topic's own span; `None` with fewer than two messages.
    pub rate_hz: Option<f64>,
}

/// A controller the recording ran or named: how many ticks it ran, and when.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerUse {
    /// The controller, by its stable `ControllerKind` name.
    pub controller: ControllerKind,
    /// Ticks it ran (from `/control/tick`).
    pub ticks: u64,
    /// Session time of its first tick \[s\]; `None` when it never ticked (only named in `/control/params`).
    pub first_t_s: Option<f64>,
    /// Session time of its last tick \[s\]; `None` when it never ticked.
    pub last_t_s: Option<f64>,
    /// Named in force by an applied `/control/params` record.
    pub in_params: bool,
}

/// The travel limit: the largest `x1` against `x_max`, and the excursions past it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TravelInfo {
    /// Where `x1` came from: `/sim/truth`, `/cart/state`, or both (truth where a tick has
    /// one, else the estimate). From a truth that records it, a tick's `x1` is the highest
    /// true x1 over its hold (`x1_peak_m`).
    pub x1_source: String,
    /// The largest `x1` over these ticks \[m\].
    pub max_x1_m: f64,
    /// Session time of the tick it occurred at \[s\].
    pub max_x1_t_s: f64,
    /// Number of that tick.
    pub max_x1_tick: u64,
    /// `x_max` in force at that tick.
    pub x_max_at_max_m: f64,
    /// Range of `x_max` over the recording.
    pub x_max_min_m: Option<f64>,
    /// Highest `x_max` in force over the recording \[m\]; `None` when no tick recorded one.
    pub x_max_max_m: Option<f64>,
    /// An excursion counts when `x1 − x_max` exceeds this (one encoder count).
    pub tolerance_m: f64,
    /// Ticks with `x1 − x_max > tolerance`.
    pub violation_samples: u64,
    /// Their total duration: per tick, the time x1 spent above x_max during its hold where
    /// `/sim/truth` records it (`above_s`), else the interval since the previous tick.
    pub violation_time_s: f64,
    /// Session time of the first violating tick \[s\]; `None` without a violation.
    pub first_violation_t_s: Option<f64>,
    /// Largest `x1 − x_max`.
    pub worst_excess_m: Option<f64>,
    /// The ticks these figures are over.
    pub ticks: u64,
    /// Of them, ticks with an `x1`.
    pub joined_ticks: u64,
}

/// How the tick figures were obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InfoMethod {
    /// Tick digests merged (0 when the options turned them off or the file has none).
    pub digests: u64,
    /// Ticks whose figures came from those digests.
    pub ticks_from_digests: u64,
    /// Ticks no digest covered, decoded from `/control/tick` instead.
    pub ticks_decoded: u64,
}

/// What `cartlab info` reports of one recording (`InfoReport::text` puts it for a human).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InfoReport {
    /// The recording's path, as given.
    pub path: String,
    /// The session metadata; `None` when the file lacks its `session` record.
    pub session: Option<SessionInfo>,
    /// From the first to the last message of any topic \[s\].
    pub duration_s: f64,
    /// The seven known topics (zero counts included), then any other the file holds, with counts and rates.
    pub topics: Vec<TopicInfo>,
    /// Controllers that ticked, by first tick, then those only named by an applied `/control/params` record.
    pub controllers: Vec<ControllerUse>,
    /// Every `/events` record, in session-time order.
    pub events: Vec<EventRecord>,
    /// The last `/loop/stats`: the loop's health at the end, with the bridge link's counters
    /// for a bridge session.
    pub last_stats: Option<StatsRecord>,
    /// Over the armed ticks: what the controllers are judged by (`None`: never armed, or no
    /// position recorded while armed).
    pub travel: Option<TravelInfo>,
    /// Over every other tick (disarmed, e-stopped, watchdog): the cart on its own.
    pub disarmed_travel: Option<TravelInfo>,
    /// How the tick figures were obtained: from digests, or decoded.
    pub method: InfoMethod,
    /// What of the file could be read; every chunk is verified, also those the digests cover.
    pub recovery: Recovery,
}

/// What a truth records of its tick's hold: `(x1_peak_m, above_s)`.
type Hold = (f64, f64);

/// What `info` keeps of a decoded tick.
#[derive(Debug, Clone, Copy)]
struct TickLite {
    tick: u64,
    t_s: f64,
    log_time_ns: u64,
    x_max_m: f64,
    controller: ControllerKind,
    armed: bool,
}

#[derive(Default)]
struct Acc {
    ticks: Vec<TickLite>,
    /// (tick, x1) from the truth and from the estimate, and (tick, (peak, above)) from the
    /// truth.
    truth: Vec<(u64, f64)>,
    state: Vec<(u64, f64)>,
    hold: Vec<(u64, Hold)>,
    params: Vec<ParamRecord>,
    events: Vec<EventRecord>,
    stats: Vec<StatsRecord>,
}

/// The raw text of the value of `"key":` in a flat JSON object (up to the next `,` `}` `]`).
/// Our writer emits compact JSON whose keys are unique and whose string values never
/// contain `":`, so the first match is the field.
fn raw_field<'a>(json: &'a [u8], key: &[u8]) -> Option<&'a [u8]> {
    let mut from = 0;
    while let Some(off) = json[from..].iter().position(|&b| b == b'"') {
        let at = from + off;
        let rest = &json[at + 1..];
        if rest.len() > key.len() + 1
            && &rest[..key.len()] == key
            && rest[key.len()] == b'"'
            && rest[key.len() + 1] == b':'
        {
            let v = &rest[key.len() + 2..];
            let end = v.iter().position(|&b| matches!(b, b',' | b'}' | b']')).unwrap_or(v.len());
            return Some(&v[..end]);
        }
        from = at + 1;
    }
    None
}

fn parse_f64(raw: &[u8]) -> Option<f64> {
    let s = std::str::from_utf8(raw).ok()?.trim();
    if s == "null" { Some(f64::NAN) } else { s.parse().ok() }
}

fn parse_u64(raw: &[u8]) -> Option<u64> {
    std::str::from_utf8(raw).ok()?.trim().parse().ok()
}

fn parse_controller(raw: &[u8]) -> Option<ControllerKind> {
    let s = std::str::from_utf8(raw).ok()?.trim().strip_prefix('"')?.strip_suffix('"')?;
    ControllerKind::ALL.into_iter().find(|k| k.name() == s)
}

fn tick_lite(json: &[u8], log_time_ns: u64) -> Result<TickLite, MessageError> {
    let fast = || {
        Some(TickLite {
            tick: parse_u64(raw_field(json, b"tick")?)?,
            t_s: parse_f64(raw_field(json, b"t_s")?)?,
            log_time_ns,
            x_max_m: parse_f64(raw_field(json, b"x_max_m")?)?,
            controller: parse_controller(raw_field(json, b"controller")?)?,
            armed: raw_field(json, b"safety")? == b"\"armed\"",
        })
    };
    match fast() {
        Some(t) => Ok(t),
        // Not laid out as our writer lays it out: decode it properly.
        None => {
            let m: TickMsg = serde_json::from_slice(json)?;
            Ok(TickLite {
                tick: m.tick,
                t_s: m.t_s,
                log_time_ns,
                x_max_m: m.x_max_m,
                controller: m.controller,
                armed: m.safety == SafetyState::Armed,
            })
        }
    }
}

/// (tick, x_m[0]) of a truth or state message (`None` for an empty `x_m`).
fn x1_lite(json: &[u8], topic: Topic) -> Result<Option<(u64, f64)>, MessageError> {
    let fast = || {
        let x = raw_field(json, b"x_m")?.strip_prefix(b"[")?;
        let tick = parse_u64(raw_field(json, b"tick")?)?;
        if x.is_empty() { Some(None) } else { Some(Some((tick, parse_f64(x)?))) }
    };
    match fast() {
        Some(v) => Ok(v),
        None => {
            let (tick, x) = if topic == Topic::Truth {
                let m: TruthMsg = serde_json::from_slice(json)?;
                (m.tick, m.x_m)
            } else {
                let m: StateMsg = serde_json::from_slice(json)?;
                (m.tick, m.x_m)
            };
            Ok(x.first().map(|&x1| (tick, x1)))
        }
    }
}

/// (tick, (x1_peak_m, above_s)) of a truth message that records them (`None` for one
/// written before they were).
fn hold_lite(json: &[u8]) -> Result<Option<(u64, Hold)>, MessageError> {
    let fast = || {
        let tick = parse_u64(raw_field(json, b"tick")?)?;
        match (raw_field(json, b"x1_peak_m"), raw_field(json, b"above_s")) {
            (Some(peak), Some(above)) => Some(Some((tick, (parse_f64(peak)?, parse_f64(above)?)))),
            _ => Some(None),
        }
    };
    match fast() {
        Some(v) => Ok(v),
        None => {
            let m: TruthMsg = serde_json::from_slice(json)?;
            Ok((!m.x1_peak_m.is_nan()).then_some((m.tick, (m.x1_peak_m, m.above_s))))
        }
    }
}

/// Log-time intervals the digests cover, merged and sorted.
struct Coverage(Vec<(u64, u64)>);

impl Coverage {
    fn new(digests: &[TickDigest]) -> Coverage {
        let mut v: Vec<(u64, u64)> =
            digests.iter().filter_map(|d| Some((d.first_log_time_ns?, d.last_log_time_ns?))).collect();
        v.sort_unstable();
        let mut merged: Vec<(u64, u64)> = Vec::with_capacity(v.len());
        for (a, b) in v {
            match merged.last_mut() {
                Some(last) if a <= last.1 => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        Coverage(merged)
    }

    /// Whether `[a, b]` lies inside one covered interval.
    fn covers(&self, a: u64, b: u64) -> bool {
        let i = self.0.partition_point(|iv| iv.0 <= a);
        i > 0 && self.0[i - 1].1 >= b
    }
}

/// Reads what `info` reports from `path` (complete or truncated), using the digests.
pub fn info(path: &Path) -> Result<InfoReport, RecordError> {
    info_with(path, &InfoOptions::default())
}

/// [`info`] with options.
pub fn info_with(path: &Path, opts: &InfoOptions) -> Result<InfoReport, RecordError> {
    let bytes = FileBytes::open(path)?;
    // The mapped pages go back behind the walk and each verified chunk: `info`'s memory
    // follows what it keeps, not the file's size (an hour's 1.2 GB file had peaked at 1.16 GB).
    info_releasing(path, bytes.as_slice(), opts, &|r| bytes.release(r))
}

/// [`info_with`] of a file already in memory; `path` only names it.
///
/// Every chunk is verified (decompressed, its CRC and sizes checked, in parallel), also those
/// whose ticks the digests cover: a damaged chunk is found without decoding a message, and
/// reported in [`InfoReport::recovery`].
pub fn info_bytes(path: &Path, bytes: &[u8], opts: &InfoOptions) -> Result<InfoReport, RecordError> {
    info_releasing(path, bytes, opts, &|_| {})
}

/// [`info_bytes`], handing each range of `bytes` it is done with to `release`.
fn info_releasing(
    path: &Path,
    bytes: &[u8],
    opts: &InfoOptions,
    release: &(dyn Fn(std::ops::Range<usize>) + Sync),
) -> Result<InfoReport, RecordError> {
    let index = Index::build_releasing(path, bytes, release)?;
    release(0..bytes.len());
    let counts = index.topic_counts();
    let digests: &[TickDigest] = if opts.use_digests { &index.digests } else { &[] };
    let coverage = Coverage::new(digests);
    let per_tick = |t: Topic| matches!(t, Topic::Tick | Topic::Truth | Topic::State);
    let units = index.units_where(|t, a, b| {
        matches!(t, Topic::Params | Topic::Events | Topic::Stats) || (per_tick(t) && !coverage.covers(a, b))
    });
    let filter =
        TopicFilter::only(&[Topic::Tick, Topic::Truth, Topic::State, Topic::Params, Topic::Events, Topic::Stats]);
    let visit = |acc: &mut Acc, topic: Topic, log_time: u64, json: &[u8]| -> Result<(), MessageError> {
        if per_tick(topic) && coverage.covers(log_time, log_time) {
            return Ok(());
        }
        match topic {
            Topic::Tick => acc.ticks.push(tick_lite(json, log_time)?),
            Topic::Truth => {
                acc.truth.extend(x1_lite(json, topic)?);
                acc.hold.extend(hold_lite(json)?);
            }
            Topic::State => acc.state.extend(x1_lite(json, topic)?),
            Topic::Params => acc.params.push(serde_json::from_slice(json)?),
            Topic::Events => acc.events.push(serde_json::from_slice(json)?),
            Topic::Stats => acc.stats.push(serde_json::from_slice(json)?),
            Topic::Sample => {}
        }
        Ok(())
    };
    // A batch at a time, its pages given back after it: the slow topics have a small chunk
    // in every flush, thousands in an hour, and each read maps its neighbours too.
    let (mut parts, mut skips) = (Vec::new(), Vec::new());
    for batch in units.chunks(64) {
        let (mut p, mut s) = index.decode_units(batch, &filter, visit)?;
        parts.append(&mut p);
        skips.append(&mut s);
        batch.iter().filter_map(|&i| index.unit_range(i)).for_each(release);
    }
    // The chunks not decoded (those the digests cover, /cart/sample, /loop/stats) are verified
    // all the same; the decoded ones were as they were decoded.
    skips.extend(index.verify_chunks_releasing(&units, release, &|| true));
    let mut all = Acc::default();
    for mut p in parts {
        all.ticks.append(&mut p.ticks);
        all.truth.append(&mut p.truth);
        all.state.append(&mut p.state);
        all.hold.append(&mut p.hold);
        all.params.append(&mut p.params);
        all.events.append(&mut p.events);
        all.stats.append(&mut p.stats);
    }
    let last_stats = std::mem::take(&mut all.stats).into_iter().max_by(|a, b| a.t_s.total_cmp(&b.t_s));

    let rate_hz = index.session.as_ref().map_or(f64::NAN, |s| s.rate_hz);
    let decoded = digest_decoded(&mut all, digests, rate_hz);
    let mut total = TickDigest::default();
    for d in digests {
        total.merge(d);
    }
    let ticks_from_digests = total.ticks;
    total.merge(&decoded);

    let first = counts.iter().filter_map(|c| c.first_log_time_ns).min();
    let last = counts.iter().filter_map(|c| c.last_log_time_ns).max();
    let duration_s = match (first, last) {
        (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 1e-9,
        _ => 0.0,
    };
    let topics = counts
        .iter()
        .map(|c| {
            let rate_hz = match (c.first_log_time_ns, c.last_log_time_ns) {
                (Some(a), Some(b)) if c.messages >= 2 && b > a => {
                    Some((c.messages - 1) as f64 / ((b - a) as f64 * 1e-9))
                }
                _ => None,
            };
            TopicInfo { topic: c.topic.clone(), messages: c.messages, rate_hz }
        })
        .collect();
    all.events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(InfoReport {
        path: path.display().to_string(),
        session: index.session.clone(),
        duration_s,
        topics,
        controllers: controllers_used(&total, &all.params),
        events: all.events,
        last_stats,
        travel: travel(&total, &total.armed),
        disarmed_travel: travel(&total, &total.disarmed),
        method: InfoMethod { digests: digests.len() as u64, ticks_from_digests, ticks_decoded: decoded.ticks },
        recovery: index.recovery(&skips),
    })
}

/// The digest of the decoded ticks: each joined with its truth (else its estimate) and
/// accumulated in tick order, its interval taken from the latest earlier tick, decoded or
/// in a digest.
fn digest_decoded(all: &mut Acc, digests: &[TickDigest], rate_hz: f64) -> TickDigest {
    // Per-topic chunks keep each topic in tick order; sort only if something else wrote it.
    if !all.ticks.is_sorted_by_key(|t| t.tick) {
        all.ticks.sort_by_key(|t| t.tick);
    }
    for v in [&mut all.truth, &mut all.state] {
        if !v.is_sorted_by_key(|x| x.0) {
            v.sort_by_key(|x| x.0);
        }
    }
    if !all.hold.is_sorted_by_key(|x| x.0) {
        all.hold.sort_by_key(|x| x.0);
    }
    let mut ends: Vec<(u64, f64)> = digests.iter().filter_map(|d| Some((d.last_log_time_ns?, d.last_t_s?))).collect();
    ends.sort_by_key(|e| e.0);
    fn find<T: Copy>(v: &[(u64, T)], tick: u64) -> Option<T> {
        v.binary_search_by_key(&tick, |x| x.0).ok().map(|i| v[i].1)
    }
    let mut acc = Accumulator::new(rate_hz, None);
    let mut prev: Option<(u64, f64)> = None;
    for t in &all.ticks {
        let k = ends.partition_point(|e| e.0 < t.log_time_ns);
        let from_digest = k.checked_sub(1).map(|i| ends[i]);
        let before = match (prev, from_digest) {
            (Some(p), Some(d)) => Some(if d.0 > p.0 { d.1 } else { p.1 }),
            (p, d) => p.or(d).map(|x| x.1),
        };
        acc.set_prev_t_s(before);
        let x1 = find(&all.truth, t.tick).map(|x| (x, true)).or_else(|| find(&all.state, t.tick).map(|x| (x, false)));
        acc.add(&TickFacts {
            tick: t.tick,
            t_s: t.t_s,
            log_time_ns: t.log_time_ns,
            controller: t.controller,
            x_max_m: t.x_max_m,
            armed: t.armed,
            x1,
            hold: find(&all.hold, t.tick),
        });
        prev = Some((t.log_time_ns, t.t_s));
    }
    acc.take()
}

fn controllers_used(total: &TickDigest, params: &[ParamRecord]) -> Vec<ControllerUse> {
    let mut uses: Vec<ControllerUse> = total
        .controllers
        .iter()
        .map(|c| ControllerUse {
            controller: c.controller,
            ticks: c.ticks,
            first_t_s: Some(c.first_t_s),
            last_t_s: Some(c.last_t_s),
            in_params: false,
        })
        .collect();
    uses.sort_by(|a, b| a.first_t_s.unwrap_or(f64::INFINITY).total_cmp(&b.first_t_s.unwrap_or(f64::INFINITY)));
    for p in params.iter().filter(|p| p.applied) {
        match uses.iter_mut().find(|u| u.controller == p.controller) {
            Some(u) => u.in_params = true,
            None => uses.push(ControllerUse {
                controller: p.controller,
                ticks: 0,
                first_t_s: None,
                last_t_s: None,
                in_params: true,
            }),
        }
    }
    uses
}

fn travel(d: &TickDigest, f: &TravelFigures) -> Option<TravelInfo> {
    let m = f.max_x1?;
    let x1_source = match (f.x1_from_truth, f.x1_from_state) {
        (_, 0) => Topic::Truth.name().to_string(),
        (0, _) => Topic::State.name().to_string(),
        _ => format!("{} where a tick has one, else {}", Topic::Truth.name(), Topic::State.name()),
    };
    Some(TravelInfo {
        x1_source,
        max_x1_m: m.x1_m,
        max_x1_t_s: m.t_s,
        max_x1_tick: m.tick,
        x_max_at_max_m: m.x_max_m,
        x_max_min_m: d.x_max_min_m,
        x_max_max_m: d.x_max_max_m,
        tolerance_m: ENCODER_COUNT_M,
        violation_samples: f.violation_samples,
        violation_time_s: f.violation_time_s,
        first_violation_t_s: f.first_violation_t_s,
        worst_excess_m: f.worst_excess_m,
        ticks: f.ticks,
        joined_ticks: f.x1_from_truth + f.x1_from_state,
    })
}

impl InfoReport {
    /// The report for a human.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{}", self.path);
        if let Some(info) = &self.session {
            let _ = writeln!(
                s,
                "  rig {} ({}), backend {}, profile {}, {} Hz, cartlab {}",
                info.rig_name, info.rig_source, info.backend, info.profile_source, info.rate_hz, info.cartlab_version
            );
        } else {
            let _ = writeln!(s, "  no session metadata");
        }
        let r = &self.recovery;
        let _ = writeln!(
            s,
            "  {}: {:.3} s, {} messages, {} bytes{}",
            match (r.complete, r.damaged_chunks > 0) {
                (true, false) => "complete",
                (true, true) => "complete, DAMAGED",
                (false, false) => "INCOMPLETE",
                (false, true) => "INCOMPLETE, DAMAGED",
            },
            self.duration_s,
            r.messages_recovered,
            r.bytes_total,
            if r.bytes_unread_tail > 0 {
                format!(" ({} unreadable at the end)", r.bytes_unread_tail)
            } else {
                String::new()
            }
        );
        if let Some(damage) = r.damage_summary() {
            let _ = writeln!(s, "  {damage}");
            for d in &r.damaged {
                let _ = writeln!(s, "    {}", d.note());
            }
        }
        if !r.complete {
            let _ = writeln!(s, "  recovery: {}", r.note);
        }
        let _ = writeln!(s, "topics:");
        for t in &self.topics {
            let rate = t.rate_hz.map_or_else(|| "-".to_string(), |r| format!("{r:.1} Hz"));
            let _ = writeln!(s, "  {:<18} {:>10} msgs  {:>12}", t.topic, t.messages, rate);
        }
        let _ = writeln!(s, "controllers:");
        if self.controllers.is_empty() {
            let _ = writeln!(s, "  none recorded");
        }
        for c in &self.controllers {
            let span = match (c.first_t_s, c.last_t_s) {
                (Some(a), Some(b)) => format!("t = {a:.3} … {b:.3} s"),
                _ => "never ticked".into(),
            };
            let _ = writeln!(s, "  {:<38} {:>10} ticks  {}", c.controller.name(), c.ticks, span);
        }
        match &self.travel {
            Some(t) => travel_text(&mut s, "travel over the armed ticks", t),
            None => {
                let _ = writeln!(s, "travel over the armed ticks: never armed, or no position recorded while armed");
            }
        }
        if let Some(t) = &self.disarmed_travel {
            travel_text(&mut s, "travel while not armed, the cart on its own", t);
        }
        let m = &self.method;
        let _ =
            writeln!(s, "  ({} ticks from {} digests, {} decoded)", m.ticks_from_digests, m.digests, m.ticks_decoded);
        if let Some(st) = &self.last_stats {
            let _ = writeln!(
                s,
                "loop (last /loop/stats at {:.1} s): {} ticks, period error p99 {:.0} µs, missed deadlines {}, infeasible {}",
                st.t_s, st.ticks, st.period_error_p99_us, st.missed_deadlines, st.infeasible_ticks
            );
            if let Some(l) = &st.link {
                let _ = writeln!(
                    s,
                    "link: {} samples, {} missed, {} late, {} stale, {} duplicate; bad frames {} (crc {}, framing {}, decode {}, overlong {}); \
                     bridge errors {}, clock faults {}; disconnects {}; rtt p50 {:.0} µs p99 {:.0} µs; failsafe {}",
                    l.samples,
                    l.missed_samples,
                    l.late_samples,
                    l.stale_samples,
                    l.duplicate_samples,
                    l.bad_frames(),
                    l.crc_errors,
                    l.framing_errors,
                    l.decode_errors,
                    l.overlong,
                    l.bridge_errors,
                    l.clock_faults,
                    l.disconnects,
                    l.rtt_p50_us,
                    l.rtt_p99_us,
                    if l.failsafe_ready { "confirmed" } else { "none" }
                );
            }
        }
        let _ = writeln!(s, "events ({}):", self.events.len());
        for e in &self.events {
            let kind =
                serde_json::to_value(e.kind).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
            let _ = writeln!(s, "  t = {:>10.3} s  {:<16} {}", e.t_s, kind, e.message);
        }
        s
    }
}

/// One [`TravelInfo`] for a human, under `title`.
fn travel_text(s: &mut String, title: &str, t: &TravelInfo) {
    let _ = writeln!(s, "{title} ({} ticks, x1 from {}):", t.ticks, t.x1_source);
    let _ = writeln!(
        s,
        "  max x1 = {:.6} m at t = {:.3} s (tick {}), x_max there = {:.6} m",
        t.max_x1_m, t.max_x1_t_s, t.max_x1_tick, t.x_max_at_max_m
    );
    let _ = writeln!(
        s,
        "  violations (x1 > x_max + {:.2} µm): {} samples, {:.6} s{}",
        t.tolerance_m * 1e6,
        t.violation_samples,
        t.violation_time_s,
        t.first_violation_t_s.map_or_else(String::new, |f| format!(", first at t = {f:.3} s"))
    );
    if let Some(w) = t.worst_excess_m {
        let _ = writeln!(s, "  worst x1 − x_max = {:.3} µm", w * 1e6);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_field_finds_values() {
        let j = br#"{"tick":12,"t_s":0.012,"controller":"cbf-clf-qp","x_max_m":null,"x_m":[0.5,1e-7]}"#;
        assert_eq!(raw_field(j, b"tick"), Some(&b"12"[..]));
        assert_eq!(raw_field(j, b"t_s"), Some(&b"0.012"[..]));
        assert_eq!(parse_controller(raw_field(j, b"controller").unwrap()), Some(ControllerKind::CbfClfQp));
        assert!(parse_f64(raw_field(j, b"x_max_m").unwrap()).unwrap().is_nan());
        assert_eq!(raw_field(j, b"x_m"), Some(&b"[0.5"[..]));
        assert_eq!(raw_field(j, b"nope"), None);
        // A key that is a suffix of another is not confused with it.
        assert_eq!(raw_field(br#"{"xt_s":1,"t_s":2}"#, b"t_s"), Some(&b"2"[..]));
    }

    #[test]
    fn a_truth_without_its_hold_reads_as_one_written_before_it_was_recorded() {
        let new = br#"{"tick":7,"t_s":0.007,"x_m":[0.01],"v_m_s":[0.0],"x1_peak_m":0.0102,"above_s":0.0005}"#;
        assert_eq!(hold_lite(new).unwrap(), Some((7, (0.0102, 0.0005))));
        let old = br#"{"tick":7,"t_s":0.007,"x_m":[0.01],"v_m_s":[0.0]}"#;
        assert_eq!(hold_lite(old).unwrap(), None);
        assert_eq!(x1_lite(old, Topic::Truth).unwrap(), Some((7, 0.01)));
        let m: TruthMsg = serde_json::from_slice(old).unwrap();
        assert!(m.x1_peak_m.is_nan() && m.above_s.is_nan(), "absent fields read as NaN");
    }
}
