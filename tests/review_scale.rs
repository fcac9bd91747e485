//! Review and export at scale (issue 30), an ignored benchmark that prints figures: for a
//! 10-minute and a 60-minute recording at 1 kHz (case 3, the shaken table, armed), the real
//! `cartlab review` in tmux — its time to the first screen and its peak resident set then,
//! after the background check of every chunk, and after a walk over the recording (End, ten
//! pages back, the residual scatter, Home), and zoomed out to the whole recording (the
//! overview: `End` to its screen) — and `cartlab export --csv` (per topic and
//! merged): wall time and peak resident set; and review of the hour cut at two thirds (no
//! whole preview).
//!
//!     cargo test --release --test review_scale -- --ignored --nocapture
//!
//! Targets: review's first screen within 1 s and its peak under 200 MB for the 60-minute
//! file; export's peak under 150 MB for both. They were 3 s and 614 MB, and 224 MB, on the
//! 10-minute file alone, and grew with it.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// `cartlab run --sim --case 3 --headless --lock-step --duration D`, armed at 0.1 s, to `out`.
fn recording(dir: &Path, duration_s: u32) -> PathBuf {
    let script = dir.join("arm.toml");
    std::fs::write(&script, "[[step]]\nat = 0.1\narm = true\n").unwrap();
    let out = dir.join(format!("r{duration_s}.mcap"));
    common::record_run(&["--case", "3", "--duration", &duration_s.to_string()], &script, &out);
    out
}

fn tmux(socket: &str, args: &[&str]) -> String {
    let out = Command::new("tmux").arg("-L").arg(socket).args(args).output().expect("tmux is installed");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Kills its tmux server when dropped, so a failed measurement leaves no review running.
struct Server(String);

impl Drop for Server {
    fn drop(&mut self) {
        tmux(&self.0, &["kill-server"]);
    }
}

/// The peak resident set \[MB\] of `pid` so far (`VmHWM`).
fn peak_mb(pid: &str) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("the review runs");
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).expect("VmHWM");
    line.split_whitespace().nth(1).and_then(|kb| kb.parse::<f64>().ok()).expect("kB") / 1024.0
}

/// Review's figures: time to the first screen \[s\]; the peak \[MB\] at it, once the header
/// has the verdict of the check of every chunk, and after a walk; the overview's.
struct ReviewFigures {
    first_screen_s: f64,
    peak_first_mb: f64,
    peak_checked_mb: f64,
    peak_walked_mb: f64,
    /// In the overview of the whole recording: `End` to its screen \[s\], and the peak after.
    overview_end_s: f64,
    peak_overview_mb: f64,
}

fn review_measured(rec: &Path) -> ReviewFigures {
    let socket = format!("cartlab-review-scale-{}", std::process::id());
    let server = Server(socket.clone());
    let command = format!("exec {} review {}", env!("CARGO_BIN_EXE_cartlab"), rec.display());
    let started = Instant::now();
    tmux(&socket, &["new-session", "-d", "-x", "160", "-y", "48", &command]);
    let pane = || tmux(&socket, &["capture-pane", "-p"]);
    // The first screen: the header names the file and the plots have drawn their axes.
    let name = rec.file_name().unwrap().to_string_lossy().into_owned();
    while !(pane().contains(&name) && pane().contains("x [cm]")) {
        assert!(started.elapsed() < Duration::from_secs(60), "no first screen in 60 s:\n{}", pane());
        std::thread::sleep(Duration::from_millis(5));
    }
    let first_screen_s = started.elapsed().as_secs_f64();
    // `exec`: the pane's process is the review itself.
    let pid = tmux(&socket, &["display", "-p", "#{pane_pid}"]).trim().to_string();
    let peak_first_mb = peak_mb(&pid);
    // The check of every chunk beside the screen: the header says so until it ends.
    while pane().contains("checking every chunk") {
        assert!(started.elapsed() < Duration::from_secs(120), "the chunk check did not end:\n{}", pane());
        std::thread::sleep(Duration::from_millis(50));
    }
    let peak_checked_mb = peak_mb(&pid);
    let keys: &[&str] = &["End", "PageUp", "PageUp", "PageUp", "PageUp", "PageUp", "PageUp", "PageUp", "PageUp"];
    for k in keys.iter().chain(&["PageUp", "PageUp", "s", "Home"]) {
        tmux(&socket, &["send-keys", k]);
        std::thread::sleep(Duration::from_millis(150));
    }
    std::thread::sleep(Duration::from_millis(500));
    let peak_walked_mb = peak_mb(&pid);
    assert!(pane().contains("at cursor 0.000 s"), "Home went back to the start:\n{}", pane());
    // Zoomed out to the whole recording: the overview from the preview.
    let mut tries = 0;
    while !pane().contains("overview: min/max") {
        tmux(&socket, &["send-keys", "-"]);
        tries += 1;
        assert!(tries < 40, "no overview:\n{}", pane());
        std::thread::sleep(Duration::from_millis(100));
    }
    let zoomed = Instant::now();
    tmux(&socket, &["send-keys", "End"]);
    while !pane().contains("at cursor") || pane().contains("at cursor 0.000 s") {
        assert!(zoomed.elapsed() < Duration::from_secs(30), "End in the overview:\n{}", pane());
        std::thread::sleep(Duration::from_millis(5));
    }
    let overview_end_s = zoomed.elapsed().as_secs_f64();
    let peak_overview_mb = peak_mb(&pid);
    tmux(&socket, &["send-keys", "q"]);
    drop(server);
    ReviewFigures { first_screen_s, peak_first_mb, peak_checked_mb, peak_walked_mb, overview_end_s, peak_overview_mb }
}

#[test]
#[ignore = "a benchmark: an hour's recording; run with --release --ignored --nocapture"]
fn review_and_export_are_bounded_by_what_they_show() {
    let dir = std::env::temp_dir().join(format!("cartlab-review-scale-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for minutes in [10, 60] {
        let t0 = Instant::now();
        let rec = recording(&dir, minutes * 60);
        let recorded_s = t0.elapsed().as_secs_f64();
        let mb = std::fs::metadata(&rec).unwrap().len() as f64 / 1e6;
        let r = review_measured(&rec);
        eprintln!(
            "{minutes:2} min ({mb:.0} MB, recorded in {recorded_s:.0} s): review first screen {:.3} s, \
             peak {:.0} MB at it, {:.0} MB after the chunk check, {:.0} MB after a walk; \
             overview of the whole: End in {:.3} s, peak {:.0} MB",
            r.first_screen_s,
            r.peak_first_mb,
            r.peak_checked_mb,
            r.peak_walked_mb,
            r.overview_end_s,
            r.peak_overview_mb
        );
        for merged in [false, true] {
            let out = dir.join(if merged { "merged.csv" } else { "csv" });
            let mut cmd = common::cartlab();
            cmd.arg("export").arg(&rec).arg("--csv").arg(&out);
            if merged {
                cmd.arg("--merged");
            }
            let (wall, peak, _) = common::run_measured(&mut cmd);
            eprintln!(
                "{minutes:2} min: export --csv{}: {wall:.1} s, peak {peak:.0} MB",
                if merged { " --merged" } else { "" }
            );
            assert!(peak < 150.0, "export of {minutes} min peaked at {peak:.0} MB");
            let _ = std::fs::remove_dir_all(&out);
            let _ = std::fs::remove_file(&out);
        }
        if minutes == 60 {
            assert!(r.first_screen_s <= 1.0, "first screen of the hour in {:.2} s", r.first_screen_s);
            // The hour cut at two thirds, as a killed session leaves it: no whole preview, so
            // review reads the preview records before the cut and streams only what follows.
            let cut = dir.join("cut.mcap");
            let bytes = std::fs::read(&rec).unwrap();
            std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
            drop(bytes);
            let c = review_measured(&cut);
            eprintln!(
                "60 min cut at 2/3: review first screen {:.3} s, peak {:.0} / {:.0} / {:.0} MB",
                c.first_screen_s, c.peak_first_mb, c.peak_checked_mb, c.peak_walked_mb
            );
            assert!(c.first_screen_s <= 2.0 && c.peak_walked_mb < 200.0, "the cut hour");
            let _ = std::fs::remove_file(&cut);
        }
        let peak = r.peak_first_mb.max(r.peak_checked_mb).max(r.peak_walked_mb).max(r.peak_overview_mb);
        assert!(peak < 200.0, "review of {minutes} min peaked at {peak:.0} MB");
        let _ = std::fs::remove_file(&rec);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
