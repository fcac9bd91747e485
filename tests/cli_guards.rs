//! Command lines that cannot run as given are refused at once with one line and exit code 2,
//! before anything is created (issue: hardening, "No hang" and "Command line").

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::Stdio;

fn refused(args: &[&str], needle: &str) {
    let dir =
        std::env::temp_dir().join(format!("cartlab-guard-{}-{}", std::process::id(), args.join("_").replace('/', "")));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let out = common::cartlab()
        .args(args)
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!dir.join("recordings").exists(), "{args:?} created a recording before refusing");
}

#[test]
fn the_console_without_a_terminal_is_refused_before_it_records() {
    refused(&["run", "--sim"], "the console needs a terminal");
}

#[test]
fn durations_and_rates_that_would_never_end_are_refused() {
    for d in ["nan", "inf", "-1", "0"] {
        refused(&["run", "--headless", "--lock-step", "--duration", d], "must be a finite number of seconds > 0");
        refused(&["experiment", "fig7", "--duration", d], "must be a finite number of seconds > 0");
        refused(&["sweep", "--duration", d], "must be a finite number of seconds > 0");
    }
    for r in ["1e-9", "0", "1e9", "nan"] {
        refused(&["run", "--headless", "--duration", "1", "--rate", r], "must be 1 to 20000 Hz");
    }
}

#[test]
fn headless_only_flags_and_contradictions_are_refused() {
    refused(&["run", "--sim", "--json"], "--headless");
    refused(&["run", "--sim", "--lock-step"], "--headless");
    let serial = common::repo_path("rigs/ecp210-serial.toml");
    let serial = serial.to_str().expect("utf-8 path");
    refused(&["run", "--sim", "--rig", serial, "--headless", "--duration", "1"], "cannot be used with");
}

#[test]
fn a_plot_window_must_be_finite() {
    for t in ["nan", "inf", "-inf", "1e999"] {
        let (from, to) = (format!("--from={t}"), format!("--to={t}"));
        refused(&["plot", "x.mcap", "-o", "x.png", &from], "must be a finite time in seconds");
        refused(&["plot", "x.mcap", "-o", "x.png", &to], "must be a finite time in seconds");
    }
}

#[test]
fn a_case_that_does_not_exist_is_a_usage_error() {
    for case in ["0", "7"] {
        let needle = format!("no simulated case {case}: the cases are 1 to 6");
        refused(&["run", "--sim", "--case", case, "--headless", "--duration", "1"], &needle);
        refused(&["emulate", "--case", case, "--duration", "1", "--pty"], &needle);
    }
}
