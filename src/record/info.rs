//! `cartlab info`: what a recording holds, in one pass that decodes only what it reports —
//! `/control/tick` (time, controller, `x_max`) and `/sim/truth` (or `/cart/state` when there
//! is no truth) through a field scanner, the small topics in full. `/cart/sample` is only
//! counted, from the message indexes.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::convert::Topic;
use super::error::RecordError;
use super::reader::{Index, Recovery, TopicFilter};
use super::types::topics::{StateMsg, TickMsg, TruthMsg};
use super::types::{EventRecord, ParamRecord, SessionInfo};
use crate::control::ControllerKind;

/// One encoder count of the rig [m]: an excursion past `x_max` by less is quantisation.
pub const ENCODER_COUNT_M: f64 = 1.0 / 226_628.9;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicInfo {
    pub topic: String,
    pub messages: u64,
    /// Mean rate over the topic's own span; `None` with fewer than two messages.
    pub rate_hz: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ControllerUse {
    pub controller: ControllerKind,
    /// Ticks it ran (from `/control/tick`).
    pub ticks: u64,
    pub first_t_s: Option<f64>,
    pub last_t_s: Option<f64>,
    /// Named in force by an applied `/control/params` record.
    pub in_params: bool,
}

/// The travel limit: the largest `x1` against `x_max`, and the excursions past it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TravelInfo {
    /// Where `x1` came from: `/sim/truth`, else `/cart/state`.
    pub x1_source: String,
    pub max_x1_m: f64,
    pub max_x1_t_s: f64,
    pub max_x1_tick: u64,
    /// `x_max` in force at that tick (`None` if that tick has no `/control/tick`).
    pub x_max_at_max_m: Option<f64>,
    /// Range of `x_max` over the recording.
    pub x_max_min_m: Option<f64>,
    pub x_max_max_m: Option<f64>,
    /// An excursion counts when `x1 − x_max` exceeds this (one encoder count).
    pub tolerance_m: f64,
    /// Ticks with `x1 − x_max > tolerance`.
    pub violation_samples: u64,
    /// Their total duration (each lasts until the next tick).
    pub violation_time_s: f64,
    pub first_violation_t_s: Option<f64>,
    /// Largest `x1 − x_max` over the joined ticks.
    pub worst_excess_m: Option<f64>,
    /// Ticks with both an `x1` and an `x_max`.
    pub joined_ticks: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InfoReport {
    pub path: String,
    pub session: Option<SessionInfo>,
    /// From the first to the last message of any topic [s].
    pub duration_s: f64,
    pub topics: Vec<TopicInfo>,
    pub controllers: Vec<ControllerUse>,
    pub events: Vec<EventRecord>,
    pub travel: Option<TravelInfo>,
    pub recovery: Recovery,
}

/// What `info` keeps of a tick.
#[derive(Debug, Clone, Copy)]
struct TickLite {
    tick: u64,
    t_s: f64,
    x_max_m: f64,
    controller: ControllerKind,
}

#[derive(Default)]
struct Acc {
    ticks: Vec<TickLite>,
    /// (tick, t_s, x1) from truth or state.
    x1: Vec<(u64, f64, f64)>,
    params: Vec<ParamRecord>,
    events: Vec<EventRecord>,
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

fn tick_lite(json: &[u8]) -> Result<TickLite, String> {
    let fast = || {
        Some(TickLite {
            tick: parse_u64(raw_field(json, b"tick")?)?,
            t_s: parse_f64(raw_field(json, b"t_s")?)?,
            x_max_m: parse_f64(raw_field(json, b"x_max_m")?)?,
            controller: parse_controller(raw_field(json, b"controller")?)?,
        })
    };
    match fast() {
        Some(t) => Ok(t),
        // Not laid out as our writer lays it out: decode it properly.
        None => {
            let m: TickMsg = serde_json::from_slice(json).map_err(|e| e.to_string())?;
            Ok(TickLite { tick: m.tick, t_s: m.t_s, x_max_m: m.x_max_m, controller: m.controller })
        }
    }
}

/// (tick, t_s, x_m[0]) of a truth or state message.
fn x1_lite(json: &[u8], topic: Topic) -> Result<(u64, f64, f64), String> {
    let fast = || {
        let x = raw_field(json, b"x_m")?;
        let first = x.strip_prefix(b"[")?;
        Some((parse_u64(raw_field(json, b"tick")?)?, parse_f64(raw_field(json, b"t_s")?)?, parse_f64(first)?))
    };
    match fast() {
        Some(v) => Ok(v),
        None => {
            let (tick, t_s, x) = if topic == Topic::Truth {
                let m: TruthMsg = serde_json::from_slice(json).map_err(|e| e.to_string())?;
                (m.tick, m.t_s, m.x_m)
            } else {
                let m: StateMsg = serde_json::from_slice(json).map_err(|e| e.to_string())?;
                (m.tick, m.t_s, m.x_m)
            };
            Ok((tick, t_s, x.first().copied().unwrap_or(f64::NAN)))
        }
    }
}

/// Reads what `info` reports from `path` (complete or truncated).
pub fn info(path: &Path) -> Result<InfoReport, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::io(path, e))?;
    let index = Index::build(path, &bytes)?;
    let counts = index.topic_counts();
    let count = |t: Topic| counts.iter().find(|c| c.topic == t.name()).map_or(0, |c| c.messages);
    let x1_topic = if count(Topic::Truth) > 0 { Topic::Truth } else { Topic::State };
    let filter = TopicFilter::only(&[Topic::Tick, x1_topic, Topic::Params, Topic::Events]);
    let (parts, notes) = index.decode(&filter, |acc: &mut Acc, topic, _t, json| {
        match topic {
            Topic::Tick => acc.ticks.push(tick_lite(json)?),
            Topic::Truth | Topic::State => acc.x1.push(x1_lite(json, topic)?),
            Topic::Params => acc.params.push(serde_json::from_slice(json).map_err(|e| e.to_string())?),
            Topic::Events => acc.events.push(serde_json::from_slice(json).map_err(|e| e.to_string())?),
            Topic::Sample | Topic::Stats => {}
        }
        Ok(())
    })?;
    let mut all = Acc::default();
    for mut p in parts {
        all.ticks.append(&mut p.ticks);
        all.x1.append(&mut p.x1);
        all.params.append(&mut p.params);
        all.events.append(&mut p.events);
    }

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

    let rate_hz = index.session.as_ref().map(|s| s.rate_hz).filter(|r| r.is_finite() && *r > 0.0);
    let controllers = controllers_used(&all.ticks, &all.params);
    let travel = travel(&mut all.ticks, &mut all.x1, x1_topic, rate_hz);
    all.events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(InfoReport {
        path: path.display().to_string(),
        session: index.session.clone(),
        duration_s,
        topics,
        controllers,
        events: all.events,
        travel,
        recovery: index.recovery(&notes),
    })
}

fn controllers_used(ticks: &[TickLite], params: &[ParamRecord]) -> Vec<ControllerUse> {
    let mut uses: Vec<ControllerUse> = Vec::new();
    let entry = |uses: &mut Vec<ControllerUse>, k: ControllerKind| -> usize {
        match uses.iter().position(|u| u.controller == k) {
            Some(i) => i,
            None => {
                uses.push(ControllerUse { controller: k, ticks: 0, first_t_s: None, last_t_s: None, in_params: false });
                uses.len() - 1
            }
        }
    };
    for t in ticks {
        let i = entry(&mut uses, t.controller);
        let u = &mut uses[i];
        u.ticks += 1;
        u.first_t_s = Some(u.first_t_s.map_or(t.t_s, |f| f.min(t.t_s)));
        u.last_t_s = Some(u.last_t_s.map_or(t.t_s, |l| l.max(t.t_s)));
    }
    for p in params.iter().filter(|p| p.applied) {
        let i = entry(&mut uses, p.controller);
        uses[i].in_params = true;
    }
    uses
}

fn travel(
    ticks: &mut [TickLite],
    x1: &mut [(u64, f64, f64)],
    source: Topic,
    rate_hz: Option<f64>,
) -> Option<TravelInfo> {
    // Per-topic chunks keep each topic in tick order; sort only if something else wrote it.
    if !ticks.is_sorted_by_key(|t| t.tick) {
        ticks.sort_by_key(|t| t.tick);
    }
    if !x1.is_sorted_by_key(|v| v.0) {
        x1.sort_by_key(|v| v.0);
    }
    let &(max_tick, max_t, max_x1) = x1.iter().filter(|v| !v.2.is_nan()).max_by(|a, b| a.2.total_cmp(&b.2))?;
    let x_max_at = |tick: u64| ticks.binary_search_by_key(&tick, |t| t.tick).ok().map(|i| ticks[i].x_max_m);
    let finite_xmax = ticks.iter().map(|t| t.x_max_m).filter(|x| x.is_finite());
    let x_max_min_m = finite_xmax.clone().reduce(f64::min);
    let x_max_max_m = finite_xmax.reduce(f64::max);

    let mut info = TravelInfo {
        x1_source: source.name().into(),
        max_x1_m: max_x1,
        max_x1_t_s: max_t,
        max_x1_tick: max_tick,
        x_max_at_max_m: x_max_at(max_tick),
        x_max_min_m,
        x_max_max_m,
        tolerance_m: ENCODER_COUNT_M,
        violation_samples: 0,
        violation_time_s: 0.0,
        first_violation_t_s: None,
        worst_excess_m: None,
        joined_ticks: 0,
    };
    // Merge-join on the tick number.
    let mut j = 0;
    for (i, t) in ticks.iter().enumerate() {
        while j < x1.len() && x1[j].0 < t.tick {
            j += 1;
        }
        if j >= x1.len() {
            break;
        }
        if x1[j].0 != t.tick {
            continue;
        }
        let excess = x1[j].2 - t.x_max_m;
        if excess.is_nan() {
            continue;
        }
        info.joined_ticks += 1;
        info.worst_excess_m = Some(info.worst_excess_m.map_or(excess, |w| w.max(excess)));
        if excess > ENCODER_COUNT_M {
            info.violation_samples += 1;
            info.first_violation_t_s.get_or_insert(t.t_s);
            // A sample's state holds until the next tick.
            let dt = match (ticks.get(i + 1), i.checked_sub(1).and_then(|k| ticks.get(k))) {
                (Some(next), _) => next.t_s - t.t_s,
                (None, Some(prev)) => t.t_s - prev.t_s,
                (None, None) => rate_hz.map_or(0.0, |r| 1.0 / r),
            };
            info.violation_time_s += dt.max(0.0);
        }
    }
    Some(info)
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
            if r.complete { "complete" } else { "INCOMPLETE" },
            self.duration_s,
            r.messages_recovered,
            r.bytes_total,
            if r.bytes_unread_tail > 0 {
                format!(" ({} unreadable at the end)", r.bytes_unread_tail)
            } else {
                String::new()
            }
        );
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
            Some(t) => {
                let _ = writeln!(s, "travel ({}):", t.x1_source);
                let xm = t.x_max_at_max_m.map_or_else(|| "?".to_string(), |x| format!("{:.6} m", x));
                let _ = writeln!(
                    s,
                    "  max x1 = {:.6} m at t = {:.3} s (tick {}), x_max there = {}",
                    t.max_x1_m, t.max_x1_t_s, t.max_x1_tick, xm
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
            None => {
                let _ = writeln!(s, "travel: no position recorded");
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
}
