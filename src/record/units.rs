//! The unit in every exported CSV column name (issue 28, item 6): the table from a recorded
//! field's name to its CSV column's, which both exports (`export`, per topic and merged) apply
//! to their header. Reviewers load the CSVs in pandas and must read the unit off the name; the
//! recorded MCAP fields and their schemas keep their names (recordings stay what they are, and
//! Foxglove layouts use those names), so only the CSV header changes, and only here.
//!
//! A column's name ends in its unit, in SI as everywhere in cartlab, written as the house
//! already writes it (`x_m`, `v_m_s`, `u_n`, `solve_time_us`): `_a_b` reads a/b, a digit a
//! power. An array element keeps its index after the unit (`x_m_0`, `settings_u_min_n_0`).
//!
//! | suffix | unit | columns |
//! |---|---|---|
//! | `_m` | m | positions, `h_m` (spec §3), `x_d_m` |
//! | `_m_s` | m/s | velocities, `h_dot_m_s` |
//! | `_m_s2` | m/s² | `mu_m_s2` (μ = ÿ, spec §1), `mu_b_m_s2`, `barrier_condition_m_s2` (spec §3), Δ1max and the CBF and constraint overrides' `d1_max` (spec §4), `a_max`, `approach` (spec §9.5) |
//! | `_m2_s2` | m²/s² | `v_m2_s2`: `V = ηᵀ P_ε η` (spec §2) |
//! | `_m2_s3` | m²/s³ | what bounds `V̇` (spec §2): `delta_slack`, `clf_condition`, `mu_v = L_G V μ` (spec §4), the CLF override's `d1_max` |
//! | `_s_m` | s/m | `b_recip_s_m`: `B = 1/h1`, `h1 = ḣ + λ h` in m/s (spec §3) |
//! | `_s_m2` | s/m² | the reciprocal barrier's `γ` (spec §3) |
//! | `_s2_m2` | s²/m² | the slack weight `p` of `μᵀμ + p δ²` (spec §5) |
//! | `_per_s` | 1/s | barrier poles, `λ` (spec §3), the braking pole (spec §9.4) |
//! | `_n` | N | forces, input bounds |
//! | `_s`, `_us`, `_ns` | s, µs, ns | times and durations |
//! | `_code` | DAC code | `dac_code` |
//! | `_counts` | encoder counts | `x_counts_0`: the sample's position (the rig's `counts_per_m` makes it m) |
//! | `_count` | a number of things | counters (`ticks_count`, `missed_deadlines_count`, the link's), tick counts |
//! | `_unitless` | dimensionless | Δ2 (spec §4), `w_monitor` (spec §6), `Q`, `pole_period_*` (spec §9.3, §9.8) |
//!
//! Where the unit comes from the spec: `η = [y − y_d; ẏ]`, `E = diag(I/ε, I)` with `ε` in s
//! (so `Eη` is in m/s and `P`, `Q` are pure numbers), `V = ηᵀ E P E η` in m²/s², `V̇` and the
//! CLF row in m²/s³ (spec §2); `w = ∫ max(δ, 0)/V dt` is dimensionless (spec §6).
//!
//! Columns with no unit ([`NO_UNIT`]): identifiers, text, enums, booleans, bit strings, and the
//! one empty column an absent optional group leaves. Any other name passes unchanged, so a
//! field added to a message keeps its recorded name until it is given a unit here
//! (`tests/csv_units.rs` fails on a column with neither).

use std::borrow::Cow;

use super::topic::Topic;

/// Every unit suffix a CSV column name may end in (before an array index), with its unit.
pub const SUFFIXES: &[(&str, &str)] = &[
    ("m", "m"),
    ("m_s", "m/s"),
    ("m_s2", "m/s²"),
    ("m2_s2", "m²/s²"),
    ("m2_s3", "m²/s³"),
    ("s_m", "s/m"),
    ("s_m2", "s/m²"),
    ("s2_m2", "s²/m²"),
    ("per_s", "1/s"),
    ("n", "N"),
    ("s", "s"),
    ("us", "µs"),
    ("ns", "ns"),
    ("code", "DAC code"),
    ("counts", "encoder counts"),
    ("count", "a number of things"),
    ("unitless", "dimensionless"),
];

/// The columns that carry no unit, by why.
pub const NO_UNIT: &[(&str, &[&str])] = &[
    ("an identifier: the tick every CSV joins on, the rig's sample sequence number", &["tick", "seq"]),
    (
        "text or an enum, read by name (`status`: the QP's on /control/tick, the rig's status bits on /cart/sample)",
        &[
            "controller",
            "solver",
            "status",
            "safety",
            "source",
            "intent",
            "reason",
            "kind",
            "message",
            "settings_kind",
            "settings_solver",
            "settings_barrier_form",
        ],
    ),
    (
        "a boolean",
        &[
            "fallback",
            "applied",
            "settings_sampling_aware",
            "link_up",
            "link_hello",
            "link_failsafe_ready",
            "link_braking",
        ],
    ),
    ("a bit string: 'b' and one bit per QP row", &["active_rows"]),
    (
        "an optional group the first row does not have: one empty column stands for it",
        &[
            "settings",
            "settings_uncertainty_clf_override",
            "settings_uncertainty_cbf_override",
            "settings_uncertainty_constraint_override",
            "link",
        ],
    ),
];

/// `(topic, recorded name, CSV name)`, array indices left out; names not here pass unchanged.
const RENAMES: &[(Topic, &str, &str)] = &[
    (Topic::Sample, "counts", "x_counts"),
    // /control/tick: the tick report (spec §6).
    (Topic::Tick, "v", "v_m2_s2"),
    (Topic::Tick, "h", "h_m"),
    (Topic::Tick, "h_dot", "h_dot_m_s"),
    (Topic::Tick, "b_recip", "b_recip_s_m"),
    (Topic::Tick, "delta_slack", "delta_slack_m2_s3"),
    (Topic::Tick, "mu", "mu_m_s2"),
    (Topic::Tick, "dac", "dac_code"),
    (Topic::Tick, "mu_v", "mu_v_m2_s3"),
    (Topic::Tick, "mu_b", "mu_b_m_s2"),
    (Topic::Tick, "clf_condition", "clf_condition_m2_s3"),
    (Topic::Tick, "barrier_condition", "barrier_condition_m_s2"),
    (Topic::Tick, "iterations", "iterations_count"),
    (Topic::Tick, "w_monitor", "w_monitor_unitless"),
    // /control/params: the edited bounds and every setting in force (`QpSettings`).
    (Topic::Params, "delta1_max", "delta1_max_m_s2"),
    (Topic::Params, "delta2_max", "delta2_max_unitless"),
    (Topic::Params, "settings_y_d", "settings_y_d_m"),
    (Topic::Params, "settings_q", "settings_q_unitless"),
    (Topic::Params, "settings_epsilon", "settings_epsilon_s"),
    (Topic::Params, "settings_barrier_p1", "settings_barrier_p1_per_s"),
    (Topic::Params, "settings_barrier_p2", "settings_barrier_p2_per_s"),
    (Topic::Params, "settings_barrier_lambda", "settings_barrier_lambda_per_s"),
    (Topic::Params, "settings_barrier_gamma", "settings_barrier_gamma_s_m2"),
    (Topic::Params, "settings_slack_weight", "settings_slack_weight_s2_m2"),
    (Topic::Params, "settings_u_min", "settings_u_min_n"),
    (Topic::Params, "settings_u_max", "settings_u_max_n"),
    (Topic::Params, "settings_a_max", "settings_a_max_m_s2"),
    (Topic::Params, "settings_uncertainty_delta1_max", "settings_uncertainty_delta1_max_m_s2"),
    (Topic::Params, "settings_uncertainty_delta2_min", "settings_uncertainty_delta2_min_unitless"),
    (Topic::Params, "settings_uncertainty_delta2_max", "settings_uncertainty_delta2_max_unitless"),
    (Topic::Params, "settings_uncertainty_clf_override_d1_max", "settings_uncertainty_clf_override_d1_max_m2_s3"),
    (Topic::Params, "settings_uncertainty_clf_override_d2_min", "settings_uncertainty_clf_override_d2_min_unitless"),
    (Topic::Params, "settings_uncertainty_clf_override_d2_max", "settings_uncertainty_clf_override_d2_max_unitless"),
    (Topic::Params, "settings_uncertainty_cbf_override_d1_max", "settings_uncertainty_cbf_override_d1_max_m_s2"),
    (Topic::Params, "settings_uncertainty_cbf_override_d2_min", "settings_uncertainty_cbf_override_d2_min_unitless"),
    (Topic::Params, "settings_uncertainty_cbf_override_d2_max", "settings_uncertainty_cbf_override_d2_max_unitless"),
    (
        Topic::Params,
        "settings_uncertainty_constraint_override_d1_max",
        "settings_uncertainty_constraint_override_d1_max_m_s2",
    ),
    (
        Topic::Params,
        "settings_uncertainty_constraint_override_d2_min",
        "settings_uncertainty_constraint_override_d2_min_unitless",
    ),
    (
        Topic::Params,
        "settings_uncertainty_constraint_override_d2_max",
        "settings_uncertainty_constraint_override_d2_max_unitless",
    ),
    (Topic::Params, "settings_sampling_brake_pole", "settings_sampling_brake_pole_per_s"),
    (Topic::Params, "settings_sampling_approach", "settings_sampling_approach_m_s2"),
    (Topic::Params, "settings_sampling_pole_period_max", "settings_sampling_pole_period_max_unitless"),
    (Topic::Params, "settings_sampling_pole_period_min", "settings_sampling_pole_period_min_unitless"),
    (Topic::Params, "settings_sampling_delay_ticks", "settings_sampling_delay_ticks_count"),
    (Topic::Params, "settings_cross_check_every", "settings_cross_check_every_count"),
    // /loop/stats: counters since the start, the bridge link's among them.
    (Topic::Stats, "ticks", "ticks_count"),
    (Topic::Stats, "missed_deadlines", "missed_deadlines_count"),
    (Topic::Stats, "recorder_dropped", "recorder_dropped_count"),
    (Topic::Stats, "live_dropped", "live_dropped_count"),
    (Topic::Stats, "infeasible_ticks", "infeasible_ticks_count"),
    (Topic::Stats, "disarmed_infeasible_ticks", "disarmed_infeasible_ticks_count"),
    (Topic::Stats, "link_frames_ok", "link_frames_ok_count"),
    (Topic::Stats, "link_crc_errors", "link_crc_errors_count"),
    (Topic::Stats, "link_framing_errors", "link_framing_errors_count"),
    (Topic::Stats, "link_decode_errors", "link_decode_errors_count"),
    (Topic::Stats, "link_overlong", "link_overlong_count"),
    (Topic::Stats, "link_foreign_datagrams", "link_foreign_datagrams_count"),
    (Topic::Stats, "link_samples", "link_samples_count"),
    (Topic::Stats, "link_missed_samples", "link_missed_samples_count"),
    (Topic::Stats, "link_stale_samples", "link_stale_samples_count"),
    (Topic::Stats, "link_duplicate_samples", "link_duplicate_samples_count"),
    (Topic::Stats, "link_wrong_channels", "link_wrong_channels_count"),
    (Topic::Stats, "link_clock_faults", "link_clock_faults_count"),
    (Topic::Stats, "link_bytes_discarded", "link_bytes_discarded_count"),
    (Topic::Stats, "link_late_samples", "link_late_samples_count"),
    (Topic::Stats, "link_samples_before_hello", "link_samples_before_hello_count"),
    (Topic::Stats, "link_bridge_errors", "link_bridge_errors_count"),
    (Topic::Stats, "link_tx_dropped", "link_tx_dropped_count"),
    (Topic::Stats, "link_disconnects", "link_disconnects_count"),
    (Topic::Stats, "link_reconnects", "link_reconnects_count"),
    (Topic::Stats, "link_pongs", "link_pongs_count"),
];

/// The prefixes of the merged export's joined parts, with their topics.
const MERGED_PARTS: [(&str, Topic); 2] = [("state_", Topic::State), ("truth_", Topic::Truth)];

/// The CSV column of `topic`'s flattened field `name` (`h` → `h_m`, `settings_u_min_0` →
/// `settings_u_min_n_0`); a name that already carries its unit, or needs none, unchanged.
pub fn csv_column(topic: Topic, name: &str) -> Cow<'_, str> {
    let (base, index) = split_index(name);
    match RENAMES.iter().find(|(t, from, _)| *t == topic && *from == base) {
        Some((_, _, to)) => Cow::Owned(format!("{to}{index}")),
        None => Cow::Borrowed(name),
    }
}

/// The CSV column of a merged export's field: `state_…` and `truth_…` are `/cart/state`'s and
/// `/sim/truth`'s fields under their prefix, every other one `/control/tick`'s.
pub fn merged_column(name: &str) -> Cow<'_, str> {
    for (prefix, topic) in MERGED_PARTS {
        if let Some(field) = name.strip_prefix(prefix) {
            return match csv_column(topic, field) {
                Cow::Borrowed(_) => Cow::Borrowed(name),
                Cow::Owned(c) => Cow::Owned(format!("{prefix}{c}")),
            };
        }
    }
    csv_column(Topic::Tick, name)
}

/// `name` as its field and its array index (`"x_m_0"` → `("x_m", "_0")`; no index: `""`).
fn split_index(name: &str) -> (&str, &str) {
    match name.rfind('_') {
        Some(i) if i + 1 < name.len() && name[i + 1..].bytes().all(|b| b.is_ascii_digit()) => name.split_at(i),
        _ => (name, ""),
    }
}

#[cfg(test)]
mod tests {
    use super::super::flatten::flatten_into;
    use super::super::types::topics::{SampleMsg, StateMsg, TickMsg, TruthMsg};
    use super::*;
    use crate::control::{BarrierSpec, ConstantBound};
    use crate::vocab::{EventKind, EventRecord, LinkHealth, ParamRecord, StatsRecord};

    fn has_unit(column: &str) -> bool {
        let (base, _) = split_index(column);
        SUFFIXES.iter().any(|(s, _)| base.ends_with(&format!("_{s}")))
    }

    fn exempt(column: &str) -> bool {
        NO_UNIT.iter().any(|(_, names)| names.contains(&column))
    }

    fn columns<T: serde::Serialize>(topic: Topic, msg: &T) -> Vec<String> {
        let mut fields = Vec::new();
        flatten_into(msg, "", &mut fields).unwrap();
        fields.iter().map(|(n, _)| csv_column(topic, n).into_owned()).collect()
    }

    fn tick() -> TickMsg {
        serde_json::from_str(
            r#"{"tick": 1, "t_s": 0.001, "controller": "robust-cbf-clf-qp", "solver": "clarabel",
                "status": "solved", "fallback": false, "x_d_m": 0.02, "x_max_m": 0.01, "v": 1.0, "h": 0.01,
                "h_dot": 0.0, "b_recip": 10.0, "dac": 7, "active_rows": "0101", "iterations": 8,
                "safety": "armed"}"#,
        )
        .unwrap()
    }

    fn params(settings: Option<crate::control::QpSettings>) -> ParamRecord {
        serde_json::from_value(serde_json::json!({
            "tick": 1, "t_s": 0.001, "source": "script", "intent": "set x_max = 0.012", "applied": true,
            "controller": "robust-cbf-clf-qp", "x_d_m": 0.02, "x_max_m": 0.012, "delta1_max": 4.0,
            "delta2_max": 0.75, "settings": settings,
        }))
        .unwrap()
    }

    fn stats(link: Option<LinkHealth>) -> StatsRecord {
        serde_json::from_value(serde_json::json!({
            "tick": 1000, "t_s": 1.0, "ticks": 1000, "period_error_p50_us": 0.0, "period_error_p99_us": 0.0,
            "period_error_max_us": 0.0, "missed_deadlines": 0, "latency_p50_us": 1.0, "latency_p99_us": 2.0,
            "solve_p99_us": 3.0, "step_p50_us": 1.0, "step_p99_us": 2.0, "recorder_dropped": 0,
            "infeasible_ticks": 0, "link": link,
        }))
        .unwrap()
    }

    /// Every column of every topic, each optional group present and absent, both barrier forms.
    fn every_column() -> Vec<(Topic, String)> {
        let mut out = Vec::new();
        let mut add = |topic: Topic, cols: Vec<String>| out.extend(cols.into_iter().map(|c| (topic, c)));
        // From JSON: a field the message gains later (a float, absent here) is still a column.
        let sample: SampleMsg =
            serde_json::from_str(r#"{"tick": 1, "t_s": 0.0, "seq": 9, "rig_t_us": 5, "counts": [3, 4], "status": 1}"#)
                .unwrap();
        add(Topic::Sample, columns(Topic::Sample, &sample));
        let state: StateMsg =
            serde_json::from_str(r#"{"tick": 1, "t_s": 0.0, "x_m": [0.0, 0.0], "v_m_s": [0.0, 0.0]}"#).unwrap();
        add(Topic::State, columns(Topic::State, &state));
        let truth: TruthMsg = serde_json::from_str(r#"{"tick": 1, "t_s": 0.0, "x_m": [0.0], "v_m_s": [0.0]}"#).unwrap();
        add(Topic::Truth, columns(Topic::Truth, &truth));
        add(Topic::Tick, columns(Topic::Tick, &tick()));
        let mut s = crate::config::Profile::embedded_default().unwrap().settings;
        add(Topic::Params, columns(Topic::Params, &params(Some(s.clone()))));
        add(Topic::Params, columns(Topic::Params, &params(None)));
        s.barrier = BarrierSpec::Reciprocal { lambda: 10.0, gamma: 1000.0 };
        let bound = Some(ConstantBound { d1_max: 1.0, d2_min: -0.5, d2_max: 0.5 });
        (s.uncertainty.clf_override, s.uncertainty.cbf_override, s.uncertainty.constraint_override) =
            (bound, bound, bound);
        s.sampling.approach = Some(35.0);
        add(Topic::Params, columns(Topic::Params, &params(Some(s))));
        let event = EventRecord { tick: 1, t_s: 0.001, kind: EventKind::Armed, message: "armed".into() };
        add(Topic::Events, columns(Topic::Events, &event));
        add(Topic::Stats, columns(Topic::Stats, &stats(None)));
        add(Topic::Stats, columns(Topic::Stats, &stats(Some(LinkHealth::default()))));
        out
    }

    #[test]
    fn every_column_of_every_topic_names_its_unit_or_needs_none() {
        let cols = every_column();
        let bad: Vec<String> =
            cols.iter().filter(|(_, c)| !has_unit(c) && !exempt(c)).map(|(t, c)| format!("{t}: {c}")).collect();
        assert!(bad.is_empty(), "columns without a unit: {bad:?}");
        // Every rename is in use (a field renamed in the message would leave a dead entry).
        for (t, from, to) in RENAMES {
            assert!(cols.iter().any(|(ct, c)| ct == t && split_index(c).0 == *to), "{t}: {from} → {to} unused");
        }
        let names: Vec<&str> = cols.iter().map(|(_, c)| c.as_str()).collect();
        for s in ["h_m", "v_m2_s2", "b_recip_s_m", "x_counts_1", "settings_q_unitless_3", "link_pongs_count"] {
            assert!(names.contains(&s), "{s}: {names:?}");
        }
    }

    #[test]
    fn the_table_only_appends_units_and_never_names_a_column_twice() {
        for (i, (t, from, to)) in RENAMES.iter().enumerate() {
            assert!(has_unit(to) && !exempt(from) && !exempt(to), "{t}: {from} → {to}");
            assert!(to.starts_with(from) || *from == "counts", "{from} → {to} keeps the field's name");
            for (t2, from2, to2) in &RENAMES[i + 1..] {
                assert!(!(t == t2 && (from == from2 || to == to2 || to == from2 || to2 == from)), "{from}, {from2}");
            }
        }
    }

    #[test]
    fn indices_follow_the_unit_and_other_names_pass_unchanged() {
        assert_eq!(csv_column(Topic::Params, "settings_u_min_0"), "settings_u_min_n_0");
        assert_eq!(csv_column(Topic::Params, "settings_barrier_p1"), "settings_barrier_p1_per_s");
        assert_eq!(csv_column(Topic::Sample, "counts_12"), "x_counts_12");
        assert!(matches!(csv_column(Topic::State, "x_m_0"), Cow::Borrowed("x_m_0")));
        // The same name on another topic is another field.
        assert_eq!(csv_column(Topic::Tick, "ticks"), "ticks");
        assert_eq!(csv_column(Topic::Stats, "h"), "h");
        assert_eq!(merged_column("h"), "h_m");
        assert_eq!(merged_column("state_x_m_1"), "state_x_m_1");
        assert_eq!(merged_column("truth_above_s"), "truth_above_s");
        assert_eq!(split_index("settings_q_"), ("settings_q_", ""));
    }

    #[test]
    fn no_tick_field_reads_as_a_merged_part() {
        // merged_column tells the parts apart by prefix: a tick field must not start with one.
        for c in columns(Topic::Tick, &tick()) {
            assert!(MERGED_PARTS.iter().all(|(p, _)| !c.starts_with(p)), "{c}");
        }
    }
}
