//! Whole sessions through the binary: a scripted headless run recorded to MCAP, read back by
//! `cartlab info`, `cartlab export` and the independent Python `mcap` reader; a SIGKILL in
//! the middle of a recording loses at most about a second.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn scripted_recorded_run_reads_back_everywhere() {
    let dir = scratch("scripted");
    let script = dir.join("script.toml");
    std::fs::write(
        &script,
        "[[step]]\nat = 0.2\narm = true\n[[step]]\nat = 1.0\nset = { x_max = 0.012 }\n\
         [[step]]\nat = 1.5\nset = { delta2_max = 1.2 }\n[[step]]\nat = 2.0\ncontroller = \"cbf-clf-qp\"\n",
    )
    .expect("script");
    let rec = dir.join("run.mcap");
    let out = common::cartlab()
        .args(["run", "--sim", "--case", "2", "--headless", "--duration", "3", "--lock-step", "--json", "--script"])
        .arg(&script)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("runs");
    let summary = common::json(&out);
    assert_eq!(summary["ticks"], 3000);
    assert_eq!(summary["intents_applied"], 3);
    assert_eq!(summary["intents_refused"], 1);

    // An existing recording is never overwritten.
    let again = common::cartlab()
        .args(["run", "--sim", "--headless", "--duration", "0.1", "--lock-step", "--record"])
        .arg(&rec)
        .output()
        .expect("runs");
    assert!(!again.status.success(), "must refuse to overwrite");
    assert!(String::from_utf8_lossy(&again.stderr).contains("run.mcap"));

    let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
    let text = info.to_string();
    assert!(text.contains("robust-cbf-clf-qp") && text.contains("cbf-clf-qp"), "controllers used: {text}");
    assert!(text.contains("/control/params"));

    // The intents and their effect are in the recording (Python, independent of our reader).
    let py = common::python();
    let check =
        Command::new(py).arg(common::repo_path("tests/support/read_mcap.py")).arg(&rec).output().expect("python");
    assert!(
        check.status.success(),
        "python reader: {}\n{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    let counts: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&check.stdout).lines().last().unwrap_or("{}"))
            .expect("counts line");
    let count = |topic: &str| counts.to_string().matches(topic).count();
    assert!(count("/control/tick") > 0, "{counts}");
    assert!(counts.to_string().contains("3000"), "3000 ticks per topic: {counts}");

    // Export round-trips the tick data.
    let csv_dir = dir.join("csv");
    common::json(&common::cartlab().arg("export").arg(&rec).arg("--csv").arg(&csv_dir).output().expect("export"));
    let tick_csv = std::fs::read_to_string(csv_dir.join("_control_tick.csv")).expect("tick csv");
    let mut lines = tick_csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col =
        |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    assert_eq!(rows.len(), 3000);
    let x_max_at = |tick: usize| rows[tick][col("x_max_m")].parse::<f64>().expect("number");
    assert_eq!(x_max_at(999), 0.01);
    assert_eq!(x_max_at(1000), 0.012, "x_max changed at the scripted tick");
    assert_eq!(rows[1999][col("controller")], "robust-cbf-clf-qp");
    assert_eq!(rows[2000][col("controller")], "cbf-clf-qp");
}

#[test]
fn sigkill_mid_recording_loses_at_most_about_a_second() {
    let dir = scratch("sigkill");
    let rec = dir.join("killed.mcap");
    let mut child = common::cartlab()
        .args(["run", "--sim", "--headless", "--duration", "30", "--record"])
        .arg(&rec)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let started = Instant::now();
    // Let it record for ~3.5 s of real time, then kill -9.
    while started.elapsed() < Duration::from_millis(3500) {
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().expect("SIGKILL");
    let ran_s = started.elapsed().as_secs_f64();
    let _ = child.wait();
    let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
    let duration = info["duration_s"].as_f64().expect("duration");
    assert_eq!(info["recovery"]["complete"], false, "a killed recording has no summary: {info}");
    // Start-up (building 7 controllers) takes a moment; what was recorded must reach within
    // ~1 s (the chunk flush period) plus that start-up of the kill.
    assert!(duration >= ran_s - 1.6, "recovered {duration:.2} s of a {ran_s:.2} s run: {info}");
    assert!(Path::new(&rec).exists());
}

#[test]
fn review_draws_the_input_bounds_the_recording_ran_with() {
    // A profile whose bounds differ from the embedded one (±50 N), and a live edit of u_min:
    // review must show what was in force at each tick, read from the recording alone.
    use cartlab::config::Profile;
    use cartlab::engine::{Intent, LoopMode, Param, Script};
    use cartlab::rig::Rig;
    use cartlab::session::{SessionConfig, run_headless};

    let dir = scratch("review-bounds");
    let rec = dir.join("bounds.mcap");
    let mut profile = Profile::embedded_default().expect("profile");
    profile.settings.u_max[0] = 30.0;
    profile.settings.u_min[0] = -35.0;
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(1.0),
        script: Script { steps: vec![(0.0, Intent::Arm), (0.5, Intent::Set(Param::UMin, -20.0))] },
        record: Some(rec.clone()),
        ..SessionConfig::new(Rig::sim_case(1).expect("case"), profile, 1000.0)
    };
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (summary, _) = run_headless(&cfg, stop).expect("runs");
    assert_eq!(summary.intents_applied, 2);

    let app = cartlab::tui::review_app(&rec).expect("review");
    let points: Vec<_> = app.series.iter().collect();
    assert_eq!(points.len(), 1000);
    assert!(points.iter().all(|p| p.u_max == 30.0), "u_max from the recording, not the embedded profile");
    assert!(points.iter().filter(|p| p.t_s < 0.499).all(|p| p.u_min == -35.0), "u_min before the edit");
    assert!(points.iter().filter(|p| p.t_s > 0.501).all(|p| p.u_min == -20.0), "u_min after the edit");
}

/// A headless, real-time, armed session recording to `rec`, its stdout captured.
fn armed_session(dir: &Path, rec: &Path, duration_s: &str) -> std::process::Child {
    let script = dir.join("arm.toml");
    std::fs::write(&script, "[[step]]\nat = 0.0\narm = true\n").expect("script");
    common::cartlab()
        .args(["run", "--sim", "--headless", "--json", "--duration", duration_s, "--script"])
        .arg(&script)
        .arg("--record")
        .arg(rec)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn")
}

fn signal(child: &std::process::Child, sig: i32) {
    // SAFETY: a plain kill(2) to our own child's pid.
    let rc = unsafe { libc::kill(child.id() as i32, sig) };
    assert_eq!(rc, 0, "kill({sig})");
}

#[test]
fn every_catchable_signal_ends_in_a_zero_command_a_summary_and_a_complete_recording() {
    // An ssh session dropped at the rig (HUP), Ctrl-\ (QUIT), the user signals and a reader
    // gone from a pipe (PIPE) end the session the same orderly way as Ctrl-C and TERM.
    for (name, sig) in
        [("hup", libc::SIGHUP), ("quit", libc::SIGQUIT), ("usr1", libc::SIGUSR1), ("pipe", libc::SIGPIPE)]
    {
        let dir = scratch(&format!("signal-{name}"));
        let rec = dir.join("run.mcap");
        let child = armed_session(&dir, &rec, "20");
        std::thread::sleep(Duration::from_millis(1500));
        signal(&child, sig);
        let out = child.wait_with_output().expect("waits");
        assert!(out.status.success(), "SIG{name}: exit {:?}", out.status);
        let summary = common::json(&out);
        let events = summary["events"].as_array().expect("events");
        let last = events.last().expect("an event");
        assert_eq!(last["kind"], "shutdown", "SIG{name}: {last}");
        assert!(last["message"].as_str().unwrap_or("").contains("zero command sent"), "{last}");
        assert!(summary["duration_s"].as_f64().unwrap_or(99.0) < 19.0, "SIG{name} stopped it early");
        let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
        assert_eq!(info["recovery"]["complete"], true, "SIG{name}: the recording is finished: {info}");
    }
}

#[test]
fn a_stopped_process_disarms_on_resuming_and_replays_no_ticks() {
    // SIGSTOP for 1.5 s while armed: on SIGCONT the loop moves its schedule on (an event, the
    // rig disarmed) instead of running 1500 catch-up ticks back to back.
    let dir = scratch("sigstop");
    let rec = dir.join("run.mcap");
    let started = Instant::now();
    let child = armed_session(&dir, &rec, "4");
    std::thread::sleep(Duration::from_millis(1200));
    signal(&child, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, libc::SIGCONT);
    let out = child.wait_with_output().expect("waits");
    let wall_s = started.elapsed().as_secs_f64();
    assert!(out.status.success());
    let summary = common::json(&out);
    let events = summary["events"].as_array().expect("events");
    let stall = events.iter().find(|e| e["kind"] == "stall").unwrap_or_else(|| panic!("a stall event: {events:?}"));
    let held = stall["message"].as_str().unwrap_or("");
    assert!(held.contains("disarmed"), "{held}");
    // 4 s of session time at 1 kHz, with the stopped 1.5 s not replayed.
    let ticks = summary["ticks"].as_u64().expect("ticks");
    assert!((3900..=4001).contains(&ticks), "{ticks} ticks");
    // Catching up would have run the 4 s of session time in about 4 s of wall time; moving
    // the schedule on takes the stopped 1.5 s on top.
    assert!(wall_s >= 5.3, "the session took {wall_s:.2} s of wall time: ticks were replayed");
}

/// A lock-step headless session on simulated `case` for `duration` seconds with `profile`
/// (a repo path), `script` (TOML text), recorded; returns its JSON summary and the recording.
fn scripted_run(name: &str, case: &str, duration: &str, profile: &str, script: &str) -> (serde_json::Value, PathBuf) {
    let dir = scratch(name);
    let script_path = dir.join("script.toml");
    std::fs::write(&script_path, script).expect("script");
    let rec = dir.join("run.mcap");
    let out = common::cartlab()
        .args(["run", "--sim", "--case", case, "--headless", "--duration", duration, "--lock-step", "--json"])
        .arg("--profile")
        .arg(common::repo_path(profile))
        .arg("--script")
        .arg(&script_path)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("runs");
    (common::json(&out), rec)
}

/// The nominal controller's session ([`scripted_run`] with `profiles/cbf-clf-qp.toml`).
fn nominal_run(name: &str, case: &str, duration: &str, script: &str) -> (serde_json::Value, PathBuf) {
    scripted_run(name, case, duration, "profiles/cbf-clf-qp.toml", script)
}

/// Issue 26: on case 5 the disarmed cart slides past x_max for 8 s; the robust controller,
/// armed from 8 s (the operator presses again every 0.1 s while the swinging cart is beyond
/// x_max), never crosses. The summary and `info` count 0 violations and 0 infeasible ticks
/// over the armed ticks, and report the disarmed figures apart, agreeing tick for tick.
#[test]
fn violations_are_counted_over_armed_ticks_and_the_disarmed_apart() {
    let script: String = (0..10).map(|k| format!("[[step]]\nat = {:.1}\narm = true\n", 8.0 + 0.1 * k as f64)).collect();
    let (summary, rec) = scripted_run("armed-only", "5", "15", "profiles/robust-cbf-clf-qp.toml", &script);
    let u = |k: &str| summary[k].as_u64().unwrap_or_else(|| panic!("{k} in {summary}"));
    let f = |k: &str| summary[k].as_f64().unwrap_or_else(|| panic!("{k} in {summary}"));
    assert!(u("disarmed_violations") > 100, "the disarmed cart slides past x_max: {summary}");
    assert!(f("disarmed_max_x1_m") > 0.012, "{summary}");
    assert_eq!((u("violations"), u("infeasible_ticks")), (0, 0), "robust, armed: {summary}");
    assert!(f("max_x1_m") <= 0.01 && u("armed_ticks") > 6000 && u("armed_ticks") < u("ticks"), "{summary}");
    let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
    let (armed, disarmed) = (&info["travel"], &info["disarmed_travel"]);
    assert_eq!(armed["violation_samples"].as_u64(), Some(0), "{armed}");
    assert_eq!(armed["ticks"].as_u64(), Some(u("armed_ticks")), "{armed}");
    assert_eq!(armed["max_x1_m"].as_f64(), Some(f("max_x1_m")), "{armed}");
    assert_eq!(disarmed["violation_samples"].as_u64(), Some(u("disarmed_violations")), "{disarmed}");
    assert_eq!(disarmed["max_x1_m"].as_f64(), Some(f("disarmed_max_x1_m")), "{disarmed}");
    let text = common::cartlab().arg("info").arg(&rec).output().expect("info");
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("travel over the armed ticks") && text.contains("travel while not armed"), "{text}");
}

/// Finding: the headless summary said 0 violations where `info` said 1 867. Both judge the
/// true x1 (the peak over each hold, where the simulator knows it) against the x_max in force,
/// one encoder count of tolerance: on a run that crosses, they agree tick for tick.
#[test]
fn headless_and_info_agree_on_violations() {
    let (summary, rec) = nominal_run("agree", "5", "4", "[[step]]\nat = 0.1\narm = true\n");
    let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
    let travel = &info["travel"];
    let violations = summary["violations"].as_u64().expect("violations");
    assert!(violations > 100, "the nominal controller crosses on case 5: {violations}");
    assert_eq!(summary["x1_source"], "true");
    assert_eq!(travel["x1_source"], "/sim/truth");
    assert_eq!(travel["violation_samples"].as_u64(), Some(violations), "{travel}");
    assert_eq!(travel["max_x1_m"].as_f64(), summary["max_x1_m"].as_f64(), "{travel}");
}

/// The recording says everything that was in force: ten live edits of different keys, and a
/// Python reader that knows nothing of cartlab's code rebuilds the settings at every tick
/// from the session metadata and `/control/params` alone, then recomputes what the controller
/// computed — the barrier h, the CLF value V (its CARE in closed form), the input bounds —
/// and matches every tick (tests/support/rebuild_settings.py).
#[test]
fn ten_live_edits_rebuild_exactly_from_the_recording_alone() {
    let (summary, rec) = nominal_run(
        "rebuild",
        "1",
        "3.5",
        "[[step]]\nat = 0.1\narm = true\n\
         [[step]]\nat = 0.5\nset = { x_d = 0.015 }\n\
         [[step]]\nat = 0.8\nset = { x_max = 0.012 }\n\
         [[step]]\nat = 1.1\nset = { q1 = 20000.0 }\n\
         [[step]]\nat = 1.4\nset = { q2 = 5000.0 }\n\
         [[step]]\nat = 1.7\nset = { epsilon = 0.3 }\n\
         [[step]]\nat = 2.0\nset = { u_max = 30.0, u_min = -40.0 }\n\
         [[step]]\nat = 2.3\nset = { p1 = 70.0 }\n\
         [[step]]\nat = 2.6\nset = { slack_weight = 2.0 }\n\
         [[step]]\nat = 2.9\nset = { delta1_max = 3.0, delta2_max = 0.5, delta2_min = -0.7 }\nforce = true\n\
         [[step]]\nat = 3.2\nset = { a_max = 40.0 }\n",
    );
    assert_eq!(summary["intents_applied"], 11, "every edit applied: {}", summary["events"]);
    let py = common::python();
    let out = Command::new(py)
        .arg(common::repo_path("tests/support/rebuild_settings.py"))
        .arg(&rec)
        .output()
        .expect("python");
    assert!(out.status.success(), "the rebuild disagrees: {}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the rebuild's report");
    eprintln!("rebuild: {report}");
    assert!(report["ticks_checked"].as_u64().is_some_and(|n| n >= 3400), "{report}");
    assert_eq!(report["edits_checked"], 13, "every key of the ten steps' edits: {report}");
}

#[test]
fn a_cut_lock_step_recording_loses_the_same_stretch_of_every_topic_and_its_chunks_stay_under_1_mib() {
    // Lock-step runs a second of session in far less than the recorder's one-second flush, so
    // the groups are cut by size: all of them together (issue 28: they were cut one by one,
    // and a file cut at 60 % had lost every /events, /control/params and /loop/stats message,
    // /sim/truth ending 5 s before /control/tick).
    let dir = scratch("lockstep-cut");
    let rec = dir.join("lockstep.mcap");
    let out = common::cartlab()
        .args(["run", "--sim", "--case", "3", "--headless", "--lock-step", "--duration", "30", "--record"])
        .arg(&rec)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&rec).expect("recording");
    // Every chunk under the 1 MiB Foxglove recommends, uncompressed and record headers counted.
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("a complete file has one");
    let largest = summary.chunk_indexes.iter().map(|c| c.uncompressed_size).max().expect("chunks");
    assert!(largest < 1 << 20, "a chunk of {largest} bytes uncompressed");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("cut copy");
    let r = cartlab::record::read_recording(&cut, &cartlab::record::TopicFilter::all()).expect("a cut file reads");
    assert!(!r.recovery.complete, "{:?}", r.recovery);
    let last = |name: &'static str, t: Option<f64>| {
        (name, t.unwrap_or_else(|| panic!("{name} lost entirely: {:?}", r.recovery)))
    };
    let ends = [
        last("/cart/sample", r.samples.last().map(|m| m.t_s)),
        last("/cart/state", r.states.last().map(|m| m.t_s)),
        last("/sim/truth", r.truth.last().map(|m| m.t_s)),
        last("/control/tick", r.ticks.last().map(|m| m.t_s)),
        last("/loop/stats", r.stats.last().map(|m| m.t_s)),
    ];
    assert!(!r.events.is_empty(), "the table's scripted disturbance is an event at 0 s");
    let latest = ends.iter().map(|e| e.1).fold(f64::MIN, f64::max);
    // The groups of one cut are written one after another, so a file cut inside that write
    // keeps some of them: the topics' ends may differ by one cut's span, no more (the largest
    // chunk's span; /loop/stats, once a second, a second more).
    let one_cut_s = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.message_end_time - c.message_start_time) as f64 / 1e9)
        .fold(0.0, f64::max);
    assert!(one_cut_s < 2.0, "a chunk spans {one_cut_s:.2} s");
    for (name, end) in &ends {
        let limit = one_cut_s + if *name == "/loop/stats" { 1.0 } else { 0.01 };
        assert!(
            latest - end <= limit,
            "{name} ends {:.2} s before the latest topic (one cut {one_cut_s:.2} s): {ends:?}",
            latest - end
        );
    }
}

#[test]
fn log_times_start_at_the_loops_own_start_not_at_the_sessions_setup() {
    // Building the live view's server, the recorder and the controllers takes milliseconds
    // (2.6–43 ms measured); log times taken from an instant before that ran early by as much.
    // Time 0 is now the instant the engine starts its loop: after `build` returns.
    use cartlab::engine::LoopMode;
    use cartlab::rig::Rig;
    use cartlab::session::SessionConfig;

    let dir = scratch("origin");
    let rec = dir.join("origin.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::RealTime,
        duration_s: Some(0.3),
        record: Some(rec.clone()),
        ..SessionConfig::new(Rig::sim_case(1).expect("case"), common::profile("robust-cbf-clf-qp.toml"), 1000.0)
    };
    let before_build = cartlab::vocab::origin::unix_now_ns();
    let session = cfg.build(None).expect("builds");
    let built = cartlab::vocab::origin::unix_now_ns();
    session.run_to_end().expect("runs");
    let done = cartlab::vocab::origin::unix_now_ns();
    let r = cartlab::record::read_recording(&rec, &cartlab::record::TopicFilter::all()).expect("reads");
    let start = r.session.as_ref().expect("session metadata").start_unix_ns;
    assert!(
        start >= built && start <= done,
        "time 0 at {start}: built at {built} ({} ns after {before_build}), done at {done}",
        built - before_build
    );
    // Each message's log time is that start plus its session time (the first tick at 0).
    let ticks = cartlab::record::RecordingFile::open(&rec).expect("open");
    let index = ticks.index().expect("index");
    let first = index.span_s(cartlab::record::Topic::Tick).expect("ticks").0;
    assert!(first.abs() < 1e-9, "the first tick at {first} s after time 0");
}
