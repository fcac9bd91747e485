//! Outputs are whole or absent, and never written over what they should not be (issue 27):
//! on the real binary, with real signals, on real recordings. A file under its final name
//! is always complete; an interrupted command leaves nothing under that name (and, where it
//! caught the signal, no temporary either); a write that fails midway (a full disk) leaves
//! nothing either; `plot` never overwrites a recording.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-whole-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A lock-step armed session of `duration_s` recorded to `dir/NAME.mcap`.
fn record(dir: &Path, name: &str, duration_s: &str) -> PathBuf {
    let script = dir.join("arm.toml");
    std::fs::write(&script, "[[step]]\nat = 0.0\narm = true\n").expect("script");
    let rec = dir.join(format!("{name}.mcap"));
    let out = common::cartlab()
        .args(["run", "--sim", "--case", "2", "--headless", "--lock-step", "--duration", duration_s, "--script"])
        .arg(&script)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    rec
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: a plain kill(2) to our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0, "kill({sig})");
}

/// Waits until a file whose name ends in `suffix` appears under `dir` (the command is then
/// mid-write), or the child ends first; true when it appeared.
fn wait_for(dir: &Path, suffix: &str, child: &mut Child, timeout: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if dir.exists() && names(dir).iter().any(|n| n.ends_with(suffix)) {
            return true;
        }
        if child.try_wait().expect("try_wait").is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

fn export(rec: &Path, out: &Path, merged: bool) -> Command {
    let mut c = common::cartlab();
    c.arg("export").arg(rec).arg("--csv").arg(out).stdout(Stdio::null()).stderr(Stdio::piped());
    if merged {
        c.arg("--merged");
    }
    c
}

#[test]
fn an_export_interrupted_by_a_signal_leaves_no_csv_under_its_name_and_a_rerun_works() {
    let dir = scratch("export");
    let rec = record(&dir, "long", "40");
    for (name, sig) in [("term", libc::SIGTERM), ("int", libc::SIGINT), ("hup", libc::SIGHUP), ("kill", libc::SIGKILL)]
    {
        for merged in [false, true] {
            let tag = format!("SIG{name}, merged = {merged}");
            let out_dir = dir.join(format!("csv-{name}-{merged}"));
            std::fs::create_dir_all(&out_dir).expect("dir");
            let target = if merged { out_dir.join("merged.csv") } else { out_dir.join("per-topic") };
            let watch = if merged { out_dir.clone() } else { target.clone() };
            let mut child = export(&rec, &target, merged).spawn().expect("spawn");
            // The temporaries appear before the first row is decoded: 40 000 rows take far
            // longer than this poll, so the signal lands mid-export.
            assert!(
                wait_for(&watch, ".partial", &mut child, Duration::from_secs(60)),
                "{tag}: the export was still writing when signalled"
            );
            signal(&child, sig);
            let out = child.wait_with_output().expect("waits");
            assert!(!out.status.success(), "{tag}: an interrupted export does not report success");
            let left = names(&watch);
            assert!(left.iter().all(|n| !n.ends_with(".csv")), "{tag}: nothing under a final name: {left:?}");
            if sig == libc::SIGKILL {
                // Nothing could clean up: what is left says what it is.
                assert!(left.iter().all(|n| n.ends_with(".partial")), "{tag}: {left:?}");
            } else {
                assert!(left.is_empty(), "{tag}: the caught signal removed the temporaries: {left:?}");
                let err = String::from_utf8_lossy(&out.stderr);
                assert!(err.contains("interrupted"), "{tag}: says why: {err}");
            }
            // The re-run is not refused with "already exists", and its files are whole.
            let out = export(&rec, &target, merged).output().expect("re-runs");
            assert!(out.status.success(), "{tag}: re-run: {}", String::from_utf8_lossy(&out.stderr));
            let tick_csv = if merged { target.clone() } else { target.join("_control_tick.csv") };
            let text = std::fs::read_to_string(&tick_csv).expect("the tick CSV");
            assert_eq!(text.lines().count(), 40_001, "{tag}: header + one row per tick at 1 kHz for 40 s");
        }
    }
}

#[test]
fn plot_never_writes_over_a_recording_and_replaces_only_its_own_figures_with_force() {
    let dir = scratch("plot");
    let rec = record(&dir, "r", "1");
    let original = std::fs::read(&rec).expect("reads");
    let plot = |input: &Path, out: &Path, force: bool| {
        let mut c = common::cartlab();
        c.arg("plot").arg(input).arg("-o").arg(out);
        if force {
            c.arg("--force");
        }
        c.output().expect("runs")
    };
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();

    // `cp r.mcap r.png; cartlab plot r.png -o r.png`: refused, with or without --force.
    let copy = dir.join("r.png");
    std::fs::copy(&rec, &copy).expect("copy");
    for force in [false, true] {
        let o = plot(&copy, &copy, force);
        assert!(!o.status.success(), "force = {force}: refused");
        assert!(stderr(&o).contains("r.png"), "names the file: {}", stderr(&o));
        assert_eq!(std::fs::read(&copy).expect("reads"), original, "force = {force}: the recording is intact");
    }
    assert!(stderr(&plot(&copy, &copy, true)).contains("not a PNG figure"));

    // A .svg symlink to the recording: refused, and never written through.
    let link = dir.join("r.svg");
    std::os::unix::fs::symlink(&rec, &link).expect("symlink");
    for force in [false, true] {
        let o = plot(&rec, &link, force);
        assert!(!o.status.success(), "force = {force}: a link is refused");
        assert_eq!(std::fs::read(&rec).expect("reads"), original, "the recording behind the link is intact");
    }
    assert!(stderr(&plot(&rec, &link, true)).contains("symbolic link"));

    // A figure: written once, refused the second time, replaced with --force.
    let png = dir.join("fig.png");
    assert!(plot(&rec, &png, false).status.success());
    let o = plot(&rec, &png, false);
    assert!(!o.status.success() && stderr(&o).contains("--force"), "{}", stderr(&o));
    std::fs::write(&png, b"\x89PNG\r\n\x1a\nstale").expect("stale figure");
    assert!(plot(&rec, &png, true).status.success());
    assert!(std::fs::read(&png).expect("reads").len() > 1000, "replaced by the new figure");
    // And nothing but the outputs is left beside them.
    assert!(names(&dir).iter().all(|n| !n.ends_with(".partial")), "{:?}", names(&dir));
}

#[test]
fn an_experiment_interrupted_at_1_5_s_finishes_every_recording_it_began() {
    for (name, sig) in [("term", libc::SIGTERM), ("int", libc::SIGINT), ("hup", libc::SIGHUP)] {
        let dir = scratch(&format!("fig7-{name}"));
        let out_dir = dir.join("runs");
        let mut child = common::cartlab()
            .args(["experiment", "fig7", "--duration", "30", "--record"])
            .arg(&out_dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        assert!(wait_for(&out_dir, ".mcap", &mut child, Duration::from_secs(60)), "SIG{name}: a recording began");
        std::thread::sleep(Duration::from_millis(1500));
        signal(&child, sig);
        let t0 = Instant::now();
        let out = child.wait_with_output().expect("waits");
        assert!(t0.elapsed() < Duration::from_secs(20), "SIG{name}: stops promptly ({:?})", t0.elapsed());
        assert!(!out.status.success(), "SIG{name}: an interrupted experiment does not report success");
        assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"), "SIG{name}: says why");
        let recs: Vec<String> = names(&out_dir).into_iter().filter(|n| n.ends_with(".mcap")).collect();
        assert!(!recs.is_empty());
        for r in &recs {
            let info =
                common::json(&common::cartlab().arg("info").arg(out_dir.join(r)).arg("--json").output().expect("info"));
            assert_eq!(info["recovery"]["complete"], true, "SIG{name}: {r} is finished: {}", info["recovery"]);
        }
    }
}

#[test]
fn a_plot_whose_write_fails_midway_leaves_no_figure_and_no_temporary() {
    // A full disk, as the process meets it: writes past a limit fail (RLIMIT_FSIZE gives
    // EFBIG; SIGXFSZ, which would kill the process instead, is ignored as a daemon would).
    // The finding: a plot write that failed on a full disk reported an error but left a
    // 20 000-byte partial figure under the final name. Now the error is reported and nothing
    // is left: not the figure, not its temporary.
    use std::os::unix::process::CommandExt;
    let dir = scratch("plot-full");
    let rec = record(&dir, "r", "3");
    let before = names(&dir);
    for ext in ["png", "svg"] {
        let out = dir.join(format!("figure.{ext}"));
        let mut c = common::cartlab();
        c.arg("plot").arg(&rec).arg("-o").arg(&out);
        // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal),
        // changing the child alone.
        unsafe {
            c.pre_exec(|| {
                let limit = libc::rlimit { rlim_cur: 16 * 1024, rlim_max: 16 * 1024 };
                libc::setrlimit(libc::RLIMIT_FSIZE, &limit);
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                Ok(())
            });
        }
        let done = c.output().expect("plot runs");
        let err = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(1), "{ext}: the write fails, and says so: {err}");
        assert!(
            err.contains(&format!("figure.{ext}")) && err.contains("too large"),
            "{ext}: names the file and why: {err}"
        );
        assert_eq!(names(&dir), before, "{ext}: nothing left behind: {err}");
        // Without the limit the same command writes the whole figure.
        let ok = common::cartlab().arg("plot").arg(&rec).arg("-o").arg(&out).output().expect("plot runs");
        assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
        assert!(std::fs::metadata(&out).expect("written").len() > 16 * 1024, "{ext}: larger than the limit");
        std::fs::remove_file(&out).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_plot_killed_or_interrupted_at_any_moment_never_leaves_a_partial_figure_under_its_name() {
    // The finding: INT or KILL during a PNG write left partial files under the final name (3
    // of 10 tries). A figure is written in milliseconds, too short to aim at, so signals land
    // at spread moments across whole runs (decoding, drawing, encoding, renaming): after each,
    // the final name holds either nothing or a whole PNG (its IEND chunk last), and after a
    // caught INT no temporary is left either (a KILL's may stay, named `.partial`).
    let dir = scratch("plot-kill");
    let rec = record(&dir, "r", "20");
    let out = dir.join("figure.png");
    let plot = || {
        let mut c = common::cartlab();
        c.arg("plot").arg(&rec).arg("--exact").arg("-o").arg(&out).stdout(Stdio::null()).stderr(Stdio::null());
        c.spawn().expect("plot runs")
    };
    // How long a whole plot takes here, to spread the signals over it.
    let t0 = Instant::now();
    assert!(plot().wait().expect("wait").success());
    let whole = t0.elapsed();
    std::fs::remove_file(&out).unwrap();
    let (mut written, mut absent) = (0, 0);
    for i in 0..24u32 {
        let sig = if i % 2 == 0 { libc::SIGINT } else { libc::SIGKILL };
        let mut child = plot();
        std::thread::sleep(whole.mul_f64(f64::from(i % 12) / 11.0 * 1.2));
        if child.try_wait().expect("try_wait").is_none() {
            signal(&child, sig);
        }
        let _ = child.wait();
        match std::fs::read(&out) {
            Ok(png) => {
                assert!(
                    png.starts_with(b"\x89PNG") && png.ends_with(&[0xAE, 0x42, 0x60, 0x82]),
                    "try {i}: a whole PNG"
                );
                written += 1;
                std::fs::remove_file(&out).unwrap();
            }
            Err(_) => absent += 1,
        }
        let partials: Vec<String> = names(&dir).into_iter().filter(|n| n.contains(".partial")).collect();
        if sig == libc::SIGINT {
            assert!(partials.is_empty(), "try {i}: a caught INT leaves no temporary: {partials:?}");
        }
        for p in partials {
            std::fs::remove_file(dir.join(p)).unwrap();
        }
    }
    eprintln!("24 signalled plots: {written} whole figures, {absent} none (a whole plot takes {whole:?})");
    assert!(absent > 0, "some signals landed before the figure was in place");
    let _ = std::fs::remove_dir_all(&dir);
}
