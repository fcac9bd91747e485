//! A full disk mid-session (finding: the session ran on for its full length, exited 1 with
//! `mcap: I/O error …` naming no file and no time, printed no summary, kept 1.0 s). Simulated
//! with the real binary under a file-size limit (`RLIMIT_FSIZE`, its signal ignored): writes
//! past the limit fail as on a full disk. The failure is an alarm at once — an event naming the
//! file and the session time, the rig disarmed — the summary still prints, the command exits 1,
//! and what was written before is kept and readable.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::os::unix::process::CommandExt;
use std::path::Path;

#[test]
fn a_recording_whose_disk_fills_raises_an_alarm_disarms_and_keeps_what_it_wrote() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("full-disk");
    std::fs::create_dir_all(&dir).expect("dir");
    let rec = dir.join("full.mcap");
    let _ = std::fs::remove_file(&rec);
    let script = dir.join("arm.toml");
    std::fs::write(&script, "[[step]]\nat = 0.1\narm = true\n").expect("script");
    const LIMIT_BYTES: u64 = 300_000;
    let mut cmd = common::cartlab();
    cmd.args(["run", "--sim", "--case", "2", "--headless", "--lock-step", "--duration", "20", "--json", "--script"])
        .arg(&script)
        .arg("--record")
        .arg(&rec);
    // SAFETY: between fork and exec only async-signal-safe calls (signal, setrlimit).
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit { rlim_cur: LIMIT_BYTES, rlim_max: LIMIT_BYTES };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let out = cmd.output().expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit 1: the record is not whole\n{stderr}");
    // The error names the file and the time, once.
    assert!(stderr.contains(rec.to_str().expect("path")) && stderr.contains("stopped early"), "{stderr}");
    assert!(stderr.contains("at session time"), "{stderr}");
    // The summary printed all the same, the whole session long, with the alarm in it.
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the summary is on stdout");
    assert_eq!(summary["ticks"], 20_000, "the session ran to its end");
    let events = summary["events"].as_array().expect("events");
    let failed = events.iter().find(|e| e["kind"] == "recorder-failed").expect("a recorder-failed event");
    let t_fail = failed["t_s"].as_f64().expect("t");
    assert!(t_fail > 0.1 && t_fail < 19.0, "early, at the failure: {failed}");
    assert!(failed["message"].as_str().is_some_and(|m| m.contains("disarmed")), "{failed}");
    assert!(summary["recording"]["error"].as_str().is_some(), "{}", summary["recording"]);
    // What was written is kept, and reads back up to about the failure.
    let bytes = std::fs::metadata(&rec).expect("the file is kept").len();
    assert!(bytes > 100_000 && bytes <= LIMIT_BYTES, "{bytes} bytes");
    let info = common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info");
    let info = common::json(&info);
    let kept_s = info["duration_s"].as_f64().unwrap_or(0.0);
    eprintln!("failed at {t_fail:.2} s; {bytes} bytes kept, {kept_s:.2} s readable");
    assert!(kept_s > 0.5 * t_fail && kept_s <= t_fail + 1.0, "kept {kept_s} s of {t_fail} s: {info}");
}
