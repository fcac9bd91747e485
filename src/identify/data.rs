//! What the identification takes from a recording (spec §10.1): per tick, the position the
//! encoder counts give, the force sent (after clipping and the DAC), whether the rig was
//! armed, and what the session says of the loop — period, command delay, input bounds,
//! encoder resolution, the velocity filter's lag, the profile it ran.

use std::path::Path;

use super::error::IdentifyError;
use crate::control::QpSettings;
use serde::Deserialize;

use crate::record::types::topics::nullable;
use crate::record::{RecordingFile, RecordingIndex, Recovery, SessionInfo, Topic, TopicFilter};
use crate::rig::Rig;
use crate::vocab::{EventKind, EventRecord, ParamRecord, SafetyState};

/// Ticks on one grid from the first recorded tick; a tick missing from the recording is
/// `present = false`.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The loop period `T` the session ran at \[s\].
    pub period_s: f64,
    /// Session time of the grid's first tick \[s\].
    pub first_t_s: f64,
    /// The recorded upper input bound `u_max` \[N\] (the session's).
    pub u_max_n: f64,
    /// Ticks between a sample and the period its command acts in (`[sim]
    /// compute_delay_ticks`, a bridge's `command_delay_ticks`).
    pub delay_ticks: usize,
    /// Cart position at each tick, from the recorded state \[m\]; NaN where none was recorded.
    pub x_m: Vec<f64>,
    /// Force sent at each tick, after clipping and the DAC \[N\]; 0 where none was recorded.
    pub u_sent_n: Vec<f64>,
    /// Whether the rig was armed at each tick.
    pub armed: Vec<bool>,
    /// Whether each tick was recorded with a finite force and position.
    pub present: Vec<bool>,
    /// The force sent sat at an input bound.
    pub saturated: Vec<bool>,
    /// One encoder count \[m\] and the simulated encoder's noise (0 on a real rig: unknown).
    pub count_m: f64,
    /// The simulated encoder's noise \[counts RMS\], from the recorded rig's `[sim]`; 0 on a real rig.
    pub noise_counts_rms: f64,
    /// Lag of the console's velocity estimate \[s\] (spec §9.2).
    pub velocity_lag_s: f64,
    /// The recording's session metadata: rig, profile, settings and model as run.
    pub session: SessionInfo,
    /// What the recording lost, for the report: cut short, damaged chunks, missing ticks
    /// (issue 23: identify printed bounds from damaged files without saying so).
    pub lost: Vec<String>,
    /// What ended the armed time, from the recording's events, for a refusal to quote (issue
    /// 23: excitations ended by a travel-limit disarm were refused without saying so); empty
    /// when nothing did, else `"; …"`.
    pub disarmed_by: String,
}

impl Series {
    /// Number of ticks on the grid, recorded or not.
    pub fn len(&self) -> usize {
        self.x_m.len()
    }
    /// Whether the grid has no tick at all.
    pub fn is_empty(&self) -> bool {
        self.x_m.is_empty()
    }
    /// The force acting over each period: the one sent `delay_ticks` earlier (spec §9), zero
    /// before the first.
    pub fn acting_force(&self) -> Vec<f64> {
        (0..self.len()).map(|j| j.checked_sub(self.delay_ticks).map_or(0.0, |i| self.u_sent_n[i])).collect()
    }
}

/// How many tick numbers a recorded tick may stand for (gaps: a recorder that dropped, a
/// damaged chunk), and a fixed allowance besides: past that the numbers are not a session's.
const MAX_SPAN_PER_TICK: u64 = 4;
const MAX_SPAN_SLACK: u64 = 100_000;

/// Events that end the armed time (a request, or a fault the safety layer disarms on), as a
/// refusal quotes them: `"; the rig was disarmed at 7.58 s: travel-limit (…)"`, the first few.
fn disarmed_by(events: &[EventRecord]) -> String {
    const QUOTED: usize = 4;
    let ending: Vec<&EventRecord> = events
        .iter()
        .filter(|e| {
            matches!(
                e.kind,
                EventKind::Disarmed
                    | EventKind::EStop
                    | EventKind::TravelLimit
                    | EventKind::WatchdogTrip
                    | EventKind::NonFinite
                    | EventKind::BridgeAlarm
                    | EventKind::LinkDown
                    | EventKind::Stall
                    | EventKind::RecorderFailed
                    | EventKind::Panic
            )
        })
        .collect();
    if ending.is_empty() {
        return String::new();
    }
    let name = |k: EventKind| serde_json::to_value(k).ok().and_then(|v| v.as_str().map(str::to_owned));
    let mut said: Vec<String> = ending
        .iter()
        .take(QUOTED)
        .map(|e| format!("at {:.2} s: {} ({})", e.t_s, name(e.kind).as_deref().unwrap_or("event"), e.message))
        .collect();
    if ending.len() > QUOTED {
        said.push(format!("and {} more", ending.len() - QUOTED));
    }
    format!("; the rig was disarmed {}", said.join(", "))
}

/// What the recording lost, each said with its size: the file cut short, damaged chunks,
/// ticks missing between the first and the last.
fn data_lost(r: &Recovery, ticks: usize, span_ticks: usize) -> Vec<String> {
    let mut lost = Vec::new();
    if !r.complete {
        lost.push(format!(
            "the recording is incomplete (cut short: {} bytes after its last complete record); identified from what was read",
            r.bytes_unread_tail
        ));
    }
    if let Some(d) = r.damage_summary() {
        lost.push(format!("the recording is {d}; identified without them"));
    }
    let missing = span_ticks.saturating_sub(ticks);
    if missing > 0 {
        lost.push(format!(
            "{missing} of {span_ticks} ticks between the first and the last are missing (not recorded or lost): the windows across them are not used"
        ));
    }
    lost
}

/// What identify reads of a `/control/tick` message.
#[derive(Debug, Clone, Copy, Deserialize)]
struct TickFacts {
    tick: u64,
    t_s: f64,
    #[serde(default = "nullable::absent", deserialize_with = "nullable::f64")]
    u_sent_n: f64,
    safety: SafetyState,
}

/// What identify reads of a `/cart/state` message: its tick and cart 1's position.
#[derive(Debug, Deserialize)]
struct StateFacts {
    tick: u64,
    #[serde(deserialize_with = "nullable::vec_f64")]
    x_m: Vec<f64>,
}

/// The parts of a recording identify uses: a few dozen bytes a tick, not the whole messages
/// (issue 23: an hour at 1 kHz decoded whole took 3.7 GB).
#[derive(Debug, Default)]
struct Facts {
    ticks: Vec<TickFacts>,
    /// (tick, cart 1's estimated position \[m\]).
    states: Vec<(u64, f64)>,
    params: Vec<ParamRecord>,
    events: Vec<EventRecord>,
}

impl Facts {
    fn push(&mut self, topic: Topic, data: &[u8]) -> Result<(), serde_json::Error> {
        match topic {
            Topic::Tick => self.ticks.push(serde_json::from_slice(data)?),
            Topic::State => {
                let st: StateFacts = serde_json::from_slice(data)?;
                self.states.push((st.tick, st.x_m.first().copied().unwrap_or(f64::NAN)));
            }
            Topic::Params => self.params.push(serde_json::from_slice(data)?),
            Topic::Events => self.events.push(serde_json::from_slice(data)?),
            _ => {}
        }
        Ok(())
    }

    fn append(&mut self, mut other: Facts) {
        self.ticks.append(&mut other.ticks);
        self.states.append(&mut other.states);
        self.params.append(&mut other.params);
        self.events.append(&mut other.events);
    }
}

/// Reads `path`'s ticks, states, parameter records and events, streamed a few chunks at a
/// time into what identify uses of them (memory a few dozen bytes a tick).
pub fn read(path: &Path) -> Result<Series, IdentifyError> {
    let file = RecordingFile::open(path)?;
    let ix = file.index()?;
    let mut facts = Facts::default();
    let filter = TopicFilter::only(&[Topic::Tick, Topic::State, Topic::Params, Topic::Events]);
    let recovery = ix.stream(
        &filter,
        |acc: &mut Facts, topic, _log_time, data| Ok(acc.push(topic, data)?),
        |part| facts.append(part),
    )?;
    series(path, ix.session().cloned(), &facts, &recovery)
}

/// The series of the messages of an open recording inside `window_s` (session time), only the
/// chunks that hold them decoded, with each tick's (number, time): what review's residual
/// scatter needs of the window it shows. `params` are the recording's parameter records
/// (sparse, read once by the caller): every one up to the window's end counts, so an input
/// bound edited before the window is in force in it. Refused as [`read`] is.
pub fn read_window(
    index: &RecordingIndex<'_>,
    path: &Path,
    window_s: (f64, f64),
    params: &[ParamRecord],
) -> Result<(Series, Vec<(u64, f64)>), IdentifyError> {
    let filter = TopicFilter::only(&[Topic::Tick, Topic::State, Topic::Events]);
    let mut facts = Facts::default();
    let recovery = index.stream_units(
        &index.units_in(&filter, window_s),
        &filter,
        |acc: &mut Facts, topic, _log_time, data| Ok(acc.push(topic, data)?),
        |part| facts.append(part),
    )?;
    let inside = |t: f64| t >= window_s.0 && t <= window_s.1;
    facts.ticks.retain(|t| inside(t.t_s));
    let (first, last) = (facts.ticks.first().map_or(0, |t| t.tick), facts.ticks.last().map_or(0, |t| t.tick));
    facts.states.retain(|(tick, _)| (first..=last).contains(tick));
    facts.params = params.iter().filter(|p| p.t_s <= window_s.1).cloned().collect();
    facts.events.retain(|e| inside(e.t_s));
    let times = facts.ticks.iter().map(|t| (t.tick, t.t_s)).collect();
    Ok((series(path, index.session().cloned(), &facts, &recovery)?, times))
}

fn series(
    path: &Path,
    session: Option<SessionInfo>,
    rec: &Facts,
    recovery: &Recovery,
) -> Result<Series, IdentifyError> {
    let session = session.ok_or_else(|| IdentifyError::NoSession { path: path.into() })?;
    let settings: QpSettings = serde_json::from_str(&session.settings)
        .map_err(|e| IdentifyError::Settings { path: path.into(), cause: e.to_string() })?;
    let period_s = if settings.sampling.period_s > 0.0 { settings.sampling.period_s } else { 1.0 / session.rate_hz };
    // The rig file as recorded gives the encoder; the settings' half count stands in for it.
    let rig = Rig::parse(Path::new(&session.rig_source), &session.rig_text).ok();
    let count_m =
        rig.as_ref().map(|r| 1.0 / r.conv.counts_per_m[0]).unwrap_or(2.0 * settings.sampling.position_error_m);
    let noise_counts_rms = rig.as_ref().and_then(|r| r.sim.as_ref()).map_or(0.0, |s| s.encoder_noise_counts_rms);
    let (u_min, u_max) =
        (settings.u_min.first().copied().unwrap_or(f64::MIN), settings.u_max.first().copied().unwrap_or(f64::MAX));
    // The span is sized from the tick numbers: checked against the ticks there are before
    // anything is allocated (a crafted last tick of 2^40 asked for 8.8 TB; a first tick above
    // the last overflowed).
    let first = rec.ticks.iter().map(|t| t.tick).min().unwrap_or(0);
    let last = rec.ticks.iter().map(|t| t.tick).max().unwrap_or(0);
    let n = if rec.ticks.is_empty() { 0 } else { (last - first).saturating_add(1) };
    if n > MAX_SPAN_PER_TICK.saturating_mul(rec.ticks.len() as u64).saturating_add(MAX_SPAN_SLACK) {
        return Err(IdentifyError::TickSpan { path: path.into(), first, last, ticks: rec.ticks.len() });
    }
    let n = n as usize;
    let first_t_s = rec.ticks.iter().find(|t| t.tick == first).map_or(0.0, |t| t.t_s);
    let mut s = Series {
        period_s,
        first_t_s,
        u_max_n: u_max,
        delay_ticks: settings.sampling.delay_ticks as usize,
        x_m: vec![f64::NAN; n],
        u_sent_n: vec![0.0; n],
        armed: vec![false; n],
        present: vec![false; n],
        saturated: vec![false; n],
        count_m,
        noise_counts_rms,
        velocity_lag_s: settings.sampling.velocity_lag_s,
        session,
        lost: Vec::new(),
        disarmed_by: disarmed_by(&rec.events),
    };
    // The input bounds in force at each tick: the session's, then every applied edit's (each
    // parameter record carries the settings after it).
    let mut edits: Vec<(u64, f64, f64)> = rec
        .params
        .iter()
        .filter(|p| p.applied)
        .filter_map(|p| {
            let st = p.settings.as_ref()?;
            Some((p.tick, *st.u_min.first()?, *st.u_max.first()?))
        })
        .collect();
    edits.sort_by_key(|e| e.0);
    let mut edits = edits.into_iter().peekable();
    let (mut u_min, mut u_max) = (u_min, u_max);
    let mut ticks: Vec<_> = rec.ticks.iter().collect();
    ticks.sort_by_key(|t| t.tick);
    for t in ticks {
        while let Some((_, lo, hi)) = edits.next_if(|e| e.0 <= t.tick) {
            (u_min, u_max) = (lo, hi);
        }
        // Within 0.1 % of the range of a bound counts as at it (the DAC rounds toward the
        // bound, and a clipped command sits a fraction of a step inside).
        let tol = 1e-3 * (u_max - u_min).abs().max(1.0);
        let Some(i) = t.tick.checked_sub(first).map(|i| i as usize).filter(|&i| i < n) else { continue };
        s.u_sent_n[i] = t.u_sent_n;
        s.armed[i] = t.safety == SafetyState::Armed;
        s.saturated[i] = t.u_sent_n >= u_max - tol || t.u_sent_n <= u_min + tol;
        s.present[i] = t.u_sent_n.is_finite();
    }
    for &(tick, x) in &rec.states {
        if let Some(i) = tick.checked_sub(first).map(|i| i as usize).filter(|&i| i < n) {
            s.x_m[i] = x;
        }
    }
    for i in 0..n {
        s.present[i] &= s.x_m[i].is_finite();
    }
    if !s.present.contains(&true) {
        // Said plainly rather than as "armed in 0 % of 0 ticks": usually a file cut short, its
        // positions in the chunk that was lost.
        let r = recovery;
        let why = if !r.complete {
            format!(
                ": the file is incomplete ({} bytes unreadable at its end); `cartlab info` shows what was recovered",
                r.bytes_unread_tail
            )
        } else if r.damaged_chunks > 0 {
            format!(": {} damaged chunks were skipped; `cartlab info` names them", r.damaged_chunks)
        } else {
            String::new()
        };
        return Err(IdentifyError::NoPositions {
            path: path.into(),
            ticks: rec.ticks.len(),
            states: rec.states.len(),
            why,
        });
    }
    s.lost = data_lost(recovery, rec.ticks.len(), n);
    if let Some(gaps) = gaps_said(&s.present, s.first_t_s, s.period_s) {
        s.lost.push(gaps);
    }
    Ok(s)
}

/// Where the grid has no recorded tick with a position and a force: the first few stretches
/// with their session times, for the report (issue 23: how many, and when).
fn gaps_said(present: &[bool], first_t_s: f64, period_s: f64) -> Option<String> {
    const NAMED: usize = 3;
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (i, &p) in present.iter().enumerate() {
        match (p, runs.last_mut()) {
            (false, Some((_, end))) if *end == i => *end = i + 1,
            (false, _) => runs.push((i, i + 1)),
            _ => {}
        }
    }
    if runs.is_empty() {
        return None;
    }
    let at = |i: usize| first_t_s + i as f64 * period_s;
    let mut named: Vec<String> =
        runs.iter().take(NAMED).map(|&(a, b)| format!("{} at {:.2}–{:.2} s", b - a, at(a), at(b))).collect();
    if runs.len() > NAMED {
        named.push(format!("and {} more stretches", runs.len() - NAMED));
    }
    let total: usize = runs.iter().map(|(a, b)| b - a).sum();
    Some(format!("{total} of {} ticks have no recorded position and force: {}", present.len(), named.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::gaps_said;

    #[test]
    fn gaps_are_counted_and_placed_in_session_time() {
        let mut present = vec![true; 100];
        for i in (10..20).chain(50..51).chain(70..72).chain(90..91) {
            present[i] = false;
        }
        let said = gaps_said(&present, 2.0, 0.01).unwrap();
        assert_eq!(
            said,
            "14 of 100 ticks have no recorded position and force: 10 at 2.10–2.20 s, 1 at 2.50–2.51 s, 2 at 2.70–2.72 s, and 1 more stretches"
        );
        assert_eq!(gaps_said(&[true; 5], 0.0, 0.01), None);
    }
}
