//! The recorded topics as a closed set, their JSON schemas, and the conversion of one
//! [`TickRecord`] into its per-topic messages. Writer, reader, `info` and export all go
//! through here, so a topic's name, schema and field layout are defined once.

use std::fmt;

use schemars::schema_for;

use super::error::{RecordError, Serialised};
use super::types::topics::{self, SampleMsg, StateMsg, TickMsg, TruthMsg};
use crate::vocab::{EventRecord, ParamRecord, StatsRecord, TickRecord};

/// One of the seven recorded topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `/cart/sample`: the raw encoder counts of every sample, as the rig sent them.
    Sample,
    /// `/cart/state`: the estimator's position and velocity per channel.
    State,
    /// `/sim/truth`: the simulator's true state and what cart 1 did over each hold (simulated rigs only).
    Truth,
    /// `/control/tick`: the controller's tick report and the command sent.
    Tick,
    /// `/control/params`: every intent, applied or refused, with the settings in force after it.
    Params,
    /// `/events`: arming, e-stops, trips, refusals and the session's other events.
    Events,
    /// `/loop/stats`: the loop's cumulative health, once a second.
    Stats,
}

impl Topic {
    /// In channel order (the writer adds channels in this order).
    pub const ALL: [Topic; 7] =
        [Topic::Sample, Topic::State, Topic::Truth, Topic::Tick, Topic::Params, Topic::Events, Topic::Stats];

    /// The topic's name on its MCAP channel, e.g. `/control/tick`.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Sample => topics::SAMPLE,
            Topic::State => topics::STATE,
            Topic::Truth => topics::TRUTH,
            Topic::Tick => topics::TICK,
            Topic::Params => topics::PARAMS,
            Topic::Events => topics::EVENTS,
            Topic::Stats => topics::STATS,
        }
    }

    /// The topic of a channel name; `None` for a name that is not one of the seven.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Position in [`Topic::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name of the schema record (the message type's name).
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Sample => "cartlab.SampleMsg",
            Topic::State => "cartlab.StateMsg",
            Topic::Truth => "cartlab.TruthMsg",
            Topic::Tick => "cartlab.TickMsg",
            Topic::Params => "cartlab.ParamRecord",
            Topic::Events => "cartlab.EventRecord",
            Topic::Stats => "cartlab.StatsRecord",
        }
    }

    /// The JSON schema of the topic's message type (`schemars::schema_for!`) in the subset
    /// Foxglove and Lichtblick parse (module `schema`), serialised.
    pub fn schema_json(self) -> Result<Vec<u8>, RecordError> {
        let schema = match self {
            Topic::Sample => schema_for!(SampleMsg),
            Topic::State => schema_for!(StateMsg),
            Topic::Truth => schema_for!(TruthMsg),
            Topic::Tick => schema_for!(TickMsg),
            Topic::Params => schema_for!(ParamRecord),
            Topic::Events => schema_for!(EventRecord),
            Topic::Stats => schema_for!(StatsRecord),
        };
        serde_json::to_value(&schema)
            .and_then(|s| serde_json::to_vec(&super::schema::for_viewers(&s)))
            .map_err(|cause| RecordError::Serialise { what: Serialised::Schema(self.name()), cause })
    }

    /// The CSV file a per-topic export writes: the topic with `/` replaced by `_`.
    pub fn csv_file_name(self) -> String {
        format!("{}.csv", self.name().replace('/', "_"))
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Topic {
    type Err = RecordError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Topic::from_name(s).ok_or_else(|| RecordError::UnknownTopic(s.to_string()))
    }
}

/// `TickMsg::active_rows`: one character per QP row, row 0 first (`'1'` active, `'0'` not),
/// `n_rows` characters long — it reads left to right against
/// [`crate::control::QpController::row_labels`]. An empty string when no QP was built.
pub fn active_rows_string(active: u128, n_rows: usize) -> String {
    (0..n_rows.min(128)).map(|i| if active & (1u128 << i) != 0 { '1' } else { '0' }).collect()
}

/// The bit mask back from [`active_rows_string`]; `None` for any other character or more
/// than 128 rows.
pub fn parse_active_rows(s: &str) -> Option<u128> {
    // A CSV writes it after a `b` (module `export`), so a reader keeps it as text.
    let s = s.strip_prefix('b').unwrap_or(s);
    if s.len() > 128 {
        return None;
    }
    let mut mask = 0u128;
    for (i, c) in s.bytes().enumerate() {
        match c {
            b'1' => mask |= 1u128 << i,
            b'0' => {}
            _ => return None,
        }
    }
    Some(mask)
}

/// The four per-tick messages of one tick (`truth` only from a simulator).
#[derive(Debug, Clone, PartialEq)]
pub struct TickMessages {
    /// The `/cart/sample` message: the rig's counts for this tick.
    pub sample: SampleMsg,
    /// The `/cart/state` message: the estimate for this tick.
    pub state: StateMsg,
    /// The `/sim/truth` message; `None` unless the backend is a simulator.
    pub truth: Option<TruthMsg>,
    /// The `/control/tick` message: the tick report and what was sent.
    pub tick: TickMsg,
}

/// What the recorder writes for one tick. Arrays are cut to the rig's channel count (and the
/// simulator's cart count for the truth); the cart has one output, so `mu`, `u_qp`, `u` are
/// their first entries.
pub fn tick_messages(r: &TickRecord) -> TickMessages {
    let ch = usize::from(r.channels).min(r.counts.len());
    let rep = &r.report;
    TickMessages {
        sample: SampleMsg {
            tick: r.tick,
            t_s: r.t_s,
            seq: r.sample_seq,
            rig_t_us: r.sample_t_us,
            counts: r.counts[..ch].to_vec(),
            status: r.status,
        },
        state: StateMsg { tick: r.tick, t_s: r.t_s, x_m: r.x_m[..ch].to_vec(), v_m_s: r.v_m_s[..ch].to_vec() },
        truth: r.truth.map(|t| {
            let n = usize::from(t.carts).min(t.x_m.len());
            TruthMsg {
                tick: r.tick,
                t_s: r.t_s,
                x_m: t.x_m[..n].to_vec(),
                v_m_s: t.v_m_s[..n].to_vec(),
                x1_peak_m: t.x1_peak_m,
                above_s: t.above_s,
                table_accel_m_s2: t.table_accel_m_s2,
            }
        }),
        tick: TickMsg {
            tick: r.tick,
            t_s: r.t_s,
            controller: rep.controller,
            solver: Some(rep.solver),
            status: rep.status,
            fallback: rep.fallback,
            x_d_m: r.x_d_m,
            x_max_m: r.x_max_m,
            v: rep.v,
            h: rep.h,
            h_dot: rep.h_dot,
            b_recip: rep.b_recip,
            delta_slack: rep.delta_slack,
            mu: rep.mu[0],
            u_qp_n: rep.u_qp[0],
            u_n: rep.u[0],
            u_sent_n: r.u_sent_n,
            dac: r.dac,
            mu_v: rep.mu_v,
            mu_b: rep.mu_b,
            clf_condition: rep.clf_condition,
            barrier_condition: rep.barrier_condition,
            active_rows: active_rows_string(rep.active_rows, rep.n_rows),
            iterations: rep.iterations,
            solve_time_us: rep.solve_time_us,
            w_monitor: rep.w_monitor,
            safety: r.safety,
            latency_us: r.latency_us,
            period_error_us: r.period_error_us,
        },
    }
}

/// MCAP log time of a message at session time `t_s`: the session start plus `t_s` in ns
/// (clamped at the start for a negative or non-finite time).
pub fn log_time_ns(start_unix_ns: u64, t_s: f64) -> u64 {
    let dt = t_s * 1e9;
    let dt = if dt.is_finite() && dt > 0.0 { dt.round() as u64 } else { 0 };
    start_unix_ns.saturating_add(dt)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn active_rows_round_trip() {
        assert_eq!(active_rows_string(0b1010, 5), "01010");
        assert_eq!(active_rows_string(0, 0), "");
        assert_eq!(parse_active_rows("01010"), Some(0b1010));
        assert_eq!(parse_active_rows("01x"), None);
        let all = u128::MAX;
        assert_eq!(parse_active_rows(&active_rows_string(all, 128)), Some(all));
    }

    #[test]
    fn topics_round_trip_their_names() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_name(t.name()), Some(t));
            assert_eq!(Topic::ALL[t.index()], t);
        }
        assert!("/nope".parse::<Topic>().is_err());
        assert_eq!(Topic::Tick.csv_file_name(), "_control_tick.csv");
    }

    #[test]
    fn schemas_are_json_objects_and_a_float_with_no_number_is_absent() {
        for t in Topic::ALL {
            let v: serde_json::Value = serde_json::from_slice(&t.schema_json().unwrap()).unwrap();
            assert!(v.get("properties").is_some() && v["type"] == "object", "{t}: {v}");
        }
        // One type per field (module `schema`), and a NaN h left out of the message, so the
        // field is not required.
        let v: serde_json::Value = serde_json::from_slice(&Topic::Tick.schema_json().unwrap()).unwrap();
        assert_eq!(v["properties"]["h"]["type"], "number", "{v}");
        let required = v["required"].as_array().unwrap();
        assert!(!required.contains(&"h".into()) && required.contains(&"tick".into()), "{v}");
    }

    #[test]
    fn log_time_clamps() {
        assert_eq!(log_time_ns(1_000, 1.5), 1_500_001_000);
        assert_eq!(log_time_ns(1_000, -1.0), 1_000);
        assert_eq!(log_time_ns(1_000, f64::NAN), 1_000);
    }
}
