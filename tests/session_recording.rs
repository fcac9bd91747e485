//! Whole sessions through the binary: a scripted headless run recorded to MCAP, read back by
//! `cartlab info`, `cartlab export` and the independent Python `mcap` reader; a SIGKILL in
//! the middle of a recording loses at most about a second.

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
        "[[step]]\nat = 0.2\narm = true\n[[step]]\nat = 1.0\nset = { x_max = 0.008 }\n\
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
    assert_eq!(x_max_at(1000), 0.008, "x_max changed at the scripted tick");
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
