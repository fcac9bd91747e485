//! `cartlab emulate --pty --link L` ends on SIGTERM and SIGINT within a second whatever the
//! console is doing — none attached yet, one reading, one that came and left — prints its
//! report, and removes its link. (It once sat in a blocking read for ever: a signal made the
//! wait report "readable" with nothing to read.)

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use cartlab::bridge::transport::{SerialLink, Transport};

/// Starts the emulator on a pty with its link at `link`, and waits until it has made the pty.
fn start(link: &Path) -> (Child, BufReader<std::process::ChildStdout>) {
    let mut child = common::cartlab()
        .args(["emulate", "--pty", "--case", "2", "--json", "--link"])
        .arg(link)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn cartlab emulate");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut line = String::new();
    while !line.starts_with("pty ") {
        line.clear();
        assert!(out.read_line(&mut line).expect("read") > 0, "the emulator ended before making its pty");
    }
    assert!(link.symlink_metadata().is_ok(), "the link exists while it runs");
    (child, out)
}

/// Sends `signal` and returns how long the emulator took to exit, and what it printed last.
fn stop_with(mut child: Child, mut out: BufReader<std::process::ChildStdout>, signal: i32) -> (Duration, String) {
    let t0 = Instant::now();
    // SAFETY: signalling our own child by its pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("still running 5 s after signal {signal}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = t0.elapsed();
    assert!(status.success(), "exit status {status:?}");
    let mut rest = String::new();
    out.read_to_string(&mut rest).expect("read the report");
    (took, rest)
}

fn link_path(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("emulator-signals");
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn check(took: Duration, report: &str, link: &Path, label: &str) {
    eprintln!("{label}: exited {:.0} ms after the signal", took.as_secs_f64() * 1e3);
    assert!(took < Duration::from_secs(1), "{label}: {took:?}");
    let json: serde_json::Value =
        serde_json::from_str(report.trim()).unwrap_or_else(|e| panic!("{label}: {e}: {report}"));
    assert!(json["samples_latched"].as_u64().is_some_and(|n| n > 0), "{label}: {json}");
    assert!(link.symlink_metadata().is_err(), "{label}: {} left behind", link.display());
}

#[test]
fn sigterm_with_no_console_ends_it_and_removes_the_link() {
    // Real time: judged against the host's own lateness in the same run (a busy host may
    // delay the exit past 1 s or the first frames past 2 s; then the attempt runs again).
    common::realtime::judged_against_host("sigterm with no console", || {
        let link = link_path("alone");
        let (child, out) = start(&link);
        std::thread::sleep(Duration::from_millis(300));
        let (took, report) = stop_with(child, out, libc::SIGTERM);
        check(took, &report, &link, "no console");
    });
}

#[test]
fn sigint_with_a_console_reading_ends_it_and_removes_the_link() {
    // Real time: judged against the host's own lateness in the same run (a busy host may
    // delay the exit past 1 s or the first frames past 2 s; then the attempt runs again).
    common::realtime::judged_against_host("sigint with a console reading", || {
        let link = link_path("reading");
        let (child, out) = start(&link);
        let mut console = SerialLink::open(&link, 921_600).expect("open the link like a serial port");
        // The console hears the bridge.
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut frames = 0;
        while frames < 5 && Instant::now() < deadline {
            if let Ok(Some(Ok(_))) = console.recv(Instant::now() + Duration::from_millis(50)) {
                frames += 1;
            }
        }
        assert!(frames >= 5, "the console heard {frames} frames");
        let (took, report) = stop_with(child, out, libc::SIGINT);
        check(took, &report, &link, "console reading");
    });
}

#[test]
fn sigterm_after_a_console_left_ends_it_and_removes_the_link() {
    // Real time: judged against the host's own lateness in the same run (a busy host may
    // delay the exit past 1 s or the first frames past 2 s; then the attempt runs again).
    common::realtime::judged_against_host("sigterm after a console left", || {
        let link = link_path("left");
        let (child, out) = start(&link);
        {
            let mut console = SerialLink::open(&link, 921_600).expect("open");
            let _ = console.recv(Instant::now() + Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(300));
        let (took, report) = stop_with(child, out, libc::SIGTERM);
        check(took, &report, &link, "console left");
    });
}
