//! Units in every exported CSV column name (issue 28, item 6): real sessions through the
//! binary (the simulator in lock-step with a scripted arm and an x_max edit, the shaken table
//! of case 3, two carts under the reciprocal barrier with every override, a bridge session on
//! a pty for the link's counters), exported per topic and merged. Every column must end in a
//! unit or be one of the few that need none, and the renamed columns must hold exactly what
//! the recording holds under the field's own name (read independently, in Python).

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The unit suffixes (before an array index): `_a_b` reads a/b.
const UNITS: [&str; 17] = [
    "m", "m_s", "m_s2", "m2_s2", "m2_s3", "s_m", "s_m2", "s2_m2", "per_s", "n", "s", "us", "ns", "code", "counts",
    "count", "unitless",
];

/// The columns that need no unit: identifiers, text and enums, booleans, the QP rows' bit
/// string, and the one empty column an absent optional group leaves.
const NO_UNIT: [&str; 27] = [
    "tick",
    "seq",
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
    "fallback",
    "applied",
    "settings_sampling_aware",
    "link_up",
    "link_hello",
    "link_failsafe_ready",
    "link_braking",
    "active_rows",
    "settings",
    "settings_uncertainty_clf_override",
    "settings_uncertainty_cbf_override",
    "settings_uncertainty_constraint_override",
    "link",
];

const SCRIPT: &str = "[[step]]\nat = 0.5\narm = true\n[[step]]\nat = 1.0\nset = { x_max = 0.012 }\n";

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-test-{}-csv-units-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A scripted lock-step session of the simulator, recorded.
fn record(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let script = dir.join("script.toml");
    std::fs::write(&script, SCRIPT).expect("script");
    let rec = dir.join(format!("{name}.mcap"));
    let out = common::cartlab()
        .args(["run", "--sim", "--headless", "--lock-step", "--duration", "2.5", "--json", "--script"])
        .arg(&script)
        .args(extra)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("runs");
    let summary = common::json(&out);
    assert_eq!(summary["intents_applied"], 2, "{name}: the arm and the x_max edit: {summary}");
    rec
}

fn export(rec: &Path, out: &Path, merged: bool) {
    let mut c = common::cartlab();
    c.arg("export").arg(rec).arg("--csv").arg(out);
    if merged {
        c.arg("--merged");
    }
    common::json(&c.output().expect("export"));
}

fn header(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().next().expect("a header").split(',').map(str::to_string).collect()
}

/// `x_m_0` → `x_m`: the column without its array index.
fn without_index(column: &str) -> &str {
    match column.rsplit_once('_') {
        Some((base, i)) if !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()) => base,
        _ => column,
    }
}

fn has_unit(column: &str) -> bool {
    let base = without_index(column);
    UNITS.iter().any(|u| base.ends_with(&format!("_{u}")))
}

/// Every column of `path` names its unit or needs none, once; returns the header.
fn checked(path: &Path, prefixes: &[&str]) -> Vec<String> {
    let h = header(path);
    let bad: Vec<&String> = h
        .iter()
        .filter(|c| {
            let field = prefixes.iter().find_map(|p| c.strip_prefix(p)).unwrap_or(c);
            !has_unit(c) && !NO_UNIT.contains(&field)
        })
        .collect();
    assert!(bad.is_empty(), "{}: columns without a unit: {bad:?}\nin {h:?}", path.display());
    let unique: HashSet<&String> = h.iter().collect();
    assert_eq!(unique.len(), h.len(), "{}: a column twice: {h:?}", path.display());
    assert_eq!(h[..3], ["tick", "t_s", "log_time_ns"], "{}", path.display());
    h
}

fn assert_has(h: &[String], file: &str, columns: &[&str]) {
    for c in columns {
        assert!(h.iter().any(|n| n == c), "{file}: no column {c} in {h:?}");
    }
}

/// The columns of every file of a per-topic export, checked.
fn per_topic(dir: &Path) -> Vec<(String, Vec<String>)> {
    let files = [
        "_cart_sample.csv",
        "_cart_state.csv",
        "_sim_truth.csv",
        "_control_tick.csv",
        "_control_params.csv",
        "_events.csv",
        "_loop_stats.csv",
    ];
    files.iter().map(|f| (f.to_string(), checked(&dir.join(f), &[]))).collect()
}

fn columns_of<'a>(files: &'a [(String, Vec<String>)], file: &str) -> &'a [String] {
    &files.iter().find(|(f, _)| f == file).expect(file).1
}

/// What every tick CSV, per topic or merged, must name.
const TICK_COLUMNS: [&str; 13] = [
    "v_m2_s2",
    "h_m",
    "h_dot_m_s",
    "b_recip_s_m",
    "delta_slack_m2_s3",
    "mu_m_s2",
    "dac_code",
    "mu_v_m2_s3",
    "mu_b_m_s2",
    "clf_condition_m2_s3",
    "barrier_condition_m_s2",
    "iterations_count",
    "w_monitor_unitless",
];

#[test]
fn every_column_of_every_export_names_its_unit() {
    let dir = scratch("every");
    let profile = reciprocal_profile(&dir);
    let sessions: [(&str, Vec<&str>); 3] = [
        ("case1", vec![]),
        ("case3", vec!["--case", "3"]),
        ("reciprocal", vec!["--case", "4", "--profile", profile.to_str().expect("utf-8")]),
    ];
    for (name, extra) in sessions {
        let rec = record(&dir, name, &extra);
        let out = dir.join(format!("{name}-csv"));
        export(&rec, &out, false);
        let files = per_topic(&out);
        assert_has(columns_of(&files, "_control_tick.csv"), name, &TICK_COLUMNS);
        assert_has(
            columns_of(&files, "_control_params.csv"),
            name,
            &[
                "delta1_max_m_s2",
                "delta2_max_unitless",
                "settings_y_d_m_0",
                "settings_q_unitless_0",
                "settings_q_unitless_3",
                "settings_epsilon_s",
                "settings_slack_weight_s2_m2",
                "settings_u_min_n_0",
                "settings_u_max_n_0",
                "settings_a_max_m_s2",
                "settings_uncertainty_delta2_min_unitless",
                "settings_sampling_brake_pole_per_s",
                "settings_sampling_pole_period_max_unitless",
                "settings_sampling_delay_ticks_count",
                "settings_cross_check_every_count",
            ],
        );
        assert_has(
            columns_of(&files, "_loop_stats.csv"),
            name,
            &["ticks_count", "missed_deadlines_count", "recorder_dropped_count", "infeasible_ticks_count", "link"],
        );
        assert_has(columns_of(&files, "_cart_sample.csv"), name, &["seq", "rig_t_us", "x_counts_0", "status"]);
        let merged = dir.join(format!("{name}-merged.csv"));
        export(&rec, &merged, true);
        let m = checked(&merged, &["state_", "truth_"]);
        assert_has(&m, name, &TICK_COLUMNS);
        assert_has(&m, name, &["state_x_m_0", "state_v_m_s_0", "truth_x_m_0", "truth_x1_peak_m"]);
    }
    // The exponential barrier's poles; the reciprocal's λ and γ, every override, two carts.
    let exp = per_topic(&dir.join("case1-csv"));
    assert_has(
        columns_of(&exp, "_control_params.csv"),
        "case1",
        &["settings_barrier_p1_per_s", "settings_barrier_p2_per_s"],
    );
    let rec = per_topic(&dir.join("reciprocal-csv"));
    assert_has(
        columns_of(&rec, "_control_params.csv"),
        "reciprocal",
        &[
            "settings_barrier_lambda_per_s",
            "settings_barrier_gamma_s_m2",
            "settings_uncertainty_clf_override_d1_max_m2_s3",
            "settings_uncertainty_clf_override_d2_min_unitless",
            "settings_uncertainty_cbf_override_d1_max_m_s2",
            "settings_uncertainty_constraint_override_d1_max_m_s2",
            "settings_uncertainty_constraint_override_d2_max_unitless",
            "settings_sampling_approach_m_s2",
        ],
    );
    assert_has(columns_of(&rec, "_cart_sample.csv"), "reciprocal", &["x_counts_0", "x_counts_1"]);
    assert_has(columns_of(&rec, "_cart_state.csv"), "reciprocal", &["x_m_1", "v_m_s_1"]);
}

/// The shipped robust profile with the reciprocal barrier, every override, an approach cap
/// and the controller that reads them all.
fn reciprocal_profile(dir: &Path) -> PathBuf {
    let shipped = std::fs::read_to_string(common::repo_path("profiles/robust-cbf-clf-qp.toml")).expect("profile");
    let mut text = String::new();
    for line in shipped.lines() {
        if line.starts_with("controller =") {
            text += "controller = \"robust-cbf-clf-qp-robust-constraints\"\n";
        } else if line.starts_with("form =") {
            text += "form = \"reciprocal\"\nlambda = 10.0\ngamma = 1000.0\n";
        } else if line.starts_with("poles =") {
            continue;
        } else if line.starts_with("aware =") {
            text += "aware = true\napproach = 35.0\n";
        } else {
            text += line;
            text += "\n";
        }
    }
    for table in ["clf_override", "cbf_override", "constraint_override"] {
        text += &format!("\n[robust.{table}]\nd1_max = 4.0\nd2_max = 0.75\n");
    }
    let path = dir.join("reciprocal.toml");
    std::fs::write(&path, text).expect("profile");
    path
}

/// Python (csv and the official `mcap` reader, no cartlab code): every renamed column holds,
/// row by row, exactly the recorded field of the same message (absent: an empty cell or NaN),
/// and in the merged export `h_m = x_max_m − state_x_m_0` on every tick.
const SAME_VALUES: &str = r#"
import csv, json, math, sys
from mcap.reader import make_reader

rec, out, merged = sys.argv[1:4]
RENAMED = {
    "/control/tick": ("_control_tick.csv", {
        "v": "v_m2_s2", "h": "h_m", "h_dot": "h_dot_m_s", "b_recip": "b_recip_s_m",
        "delta_slack": "delta_slack_m2_s3", "mu": "mu_m_s2", "dac": "dac_code", "mu_v": "mu_v_m2_s3",
        "mu_b": "mu_b_m_s2", "clf_condition": "clf_condition_m2_s3",
        "barrier_condition": "barrier_condition_m_s2", "iterations": "iterations_count",
        "w_monitor": "w_monitor_unitless"}),
    "/control/params": ("_control_params.csv", {
        "delta1_max": "delta1_max_m_s2", "delta2_max": "delta2_max_unitless",
        "settings.epsilon": "settings_epsilon_s", "settings.q.0": "settings_q_unitless_0",
        "settings.q.3": "settings_q_unitless_3", "settings.barrier.lambda": "settings_barrier_lambda_per_s",
        "settings.barrier.gamma": "settings_barrier_gamma_s_m2",
        "settings.slack_weight": "settings_slack_weight_s2_m2", "settings.u_min.0": "settings_u_min_n_0",
        "settings.u_max.0": "settings_u_max_n_0", "settings.a_max": "settings_a_max_m_s2",
        "settings.uncertainty.delta2_min": "settings_uncertainty_delta2_min_unitless",
        "settings.uncertainty.clf_override.d1_max": "settings_uncertainty_clf_override_d1_max_m2_s3",
        "settings.sampling.brake_pole": "settings_sampling_brake_pole_per_s",
        "settings.sampling.approach": "settings_sampling_approach_m_s2",
        "settings.sampling.delay_ticks": "settings_sampling_delay_ticks_count"}),
    "/loop/stats": ("_loop_stats.csv", {
        "ticks": "ticks_count", "missed_deadlines": "missed_deadlines_count",
        "infeasible_ticks": "infeasible_ticks_count"}),
    "/cart/sample": ("_cart_sample.csv", {"counts.0": "x_counts_0", "counts.1": "x_counts_1"}),
}

def field(msg, path):
    for key in path.split("."):
        if isinstance(msg, list):
            msg = msg[int(key)] if int(key) < len(msg) else None
        elif isinstance(msg, dict):
            msg = msg.get(key)
        if msg is None:
            return None
    return msg

recorded = {t: [] for t in RENAMED}
with open(rec, "rb") as f:
    for _, channel, message in make_reader(f).iter_messages():
        if channel.topic in recorded:
            recorded[channel.topic].append(json.loads(message.data))
checked = 0
for topic, (name, renamed) in RENAMED.items():
    rows = list(csv.DictReader(open(f"{out}/{name}", newline="")))
    msgs = recorded[topic]
    if len(rows) != len(msgs) or not rows:
        sys.exit(f"{name}: {len(rows)} rows, {len(msgs)} messages")
    for row, msg in zip(rows, msgs):
        if int(row["tick"]) != msg["tick"]:
            sys.exit(f"{name}: row of tick {row['tick']} against message of tick {msg['tick']}")
        for path, column in renamed.items():
            value, cell = field(msg, path), row[column]
            if value is None:
                if cell not in ("", "NaN"):
                    sys.exit(f"{name} tick {msg['tick']}: {column} = {cell!r}, {path} not recorded")
            elif float(cell) != value:
                sys.exit(f"{name} tick {msg['tick']}: {column} = {cell!r}, recorded {path} = {value!r}")
            checked += 1
worst, ticks = 0.0, 0
for row in csv.DictReader(open(merged, newline="")):
    h, x_max, x1 = (float(row[c]) for c in ("h_m", "x_max_m", "state_x_m_0"))
    if math.isnan(h):
        continue
    worst, ticks = max(worst, abs(h - (x_max - x1))), ticks + 1
if ticks == 0 or worst > 1e-12:
    sys.exit(f"merged: h_m against x_max_m - state_x_m_0: worst {worst} over {ticks} ticks")
print(json.dumps({"cells": checked, "merged_ticks": ticks, "worst_h": worst}))
"#;

#[test]
fn the_renamed_columns_hold_the_recorded_values() {
    let dir = scratch("values");
    let profile = reciprocal_profile(&dir);
    let rec = record(&dir, "reciprocal", &["--case", "4", "--profile", profile.to_str().expect("utf-8")]);
    let out = dir.join("csv");
    export(&rec, &out, false);
    let merged = dir.join("merged.csv");
    export(&rec, &merged, true);
    let run = Command::new(common::python())
        .arg("-c")
        .arg(SAME_VALUES)
        .arg(&rec)
        .arg(&out)
        .arg(&merged)
        .output()
        .expect("python");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "python: {stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).expect("the JSON line");
    // 2500 ticks × 13 columns, the samples' 2 × 2500, the params and stats rows.
    assert!(report["cells"].as_u64().is_some_and(|n| n > 2500 * 15), "{report}");
    assert_eq!(report["merged_ticks"], 2500, "{report}");
}

#[test]
fn a_bridge_session_names_the_units_of_its_link_counters() {
    // The link's health is on /loop/stats only behind a bridge: `cartlab emulate` on a pty.
    let dir = scratch("bridge");
    let link = dir.join("cart0");
    let mut emulator = common::cartlab()
        .args(["emulate", "--pty", "--case", "2", "--duration", "10", "--link"])
        .arg(&link)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("emulate starts");
    let t0 = Instant::now();
    while !link.exists() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = emulator.kill();
            let _ = emulator.wait();
            panic!("the emulator made no pty link");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let rec = dir.join("bridge.mcap");
    let run = common::cartlab()
        .args(["run", "--rig"])
        .arg(common::repo_path("rigs/ecp210-serial.toml"))
        .arg("--port")
        .arg(&link)
        .args(["--headless", "--duration", "1.5", "--json", "--record"])
        .arg(&rec)
        .output();
    let _ = emulator.kill();
    let _ = emulator.wait();
    common::json(&run.expect("run"));
    let out = dir.join("csv");
    export(&rec, &out, false);
    let h = checked(&out.join("_loop_stats.csv"), &[]);
    assert_has(
        &h,
        "_loop_stats.csv",
        &[
            "link_up",
            "link_frames_ok_count",
            "link_crc_errors_count",
            "link_samples_count",
            "link_bytes_discarded_count",
            "link_disconnects_count",
            "link_rtt_p50_us",
            "link_pongs_count",
        ],
    );
    assert!(!h.iter().any(|c| c == "link"), "the link's group is present: {h:?}");
    checked(&out.join("_control_tick.csv"), &[]);
    checked(&out.join("_cart_sample.csv"), &[]);
}
