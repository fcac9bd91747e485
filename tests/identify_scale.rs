//! `cartlab identify` at scale (issue 23, item 7), an ignored benchmark that prints figures:
//! the wall time and the peak resident memory of the binary on a 62 s excitation at 20 kHz
//! (1.24 million ticks, a window of ±300 ticks) and on an hour's excitation at 1 kHz
//! (3.6 million ticks). It had cost the rate cubed (a 20 kHz recording ran for more than
//! 180 s) and held every decoded message (20 minutes at 1 kHz took 1.23 GB).
//!
//!     cargo test --release --test identify_scale -- --ignored --nocapture
//!
//! Targets: the 20 kHz recording in seconds, the hour in under 60 s and under 1 GB.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::time::Instant;

/// Records `cartlab run --sim --case 2 --rate RATE --lock-step` of a chirp excitation lasting
/// `duration_s` (the shipped `profiles/excite.toml`, lengthened) to `out`.
fn excitation(dir: &Path, rate_hz: u32, duration_s: f64) -> PathBuf {
    let script = dir.join(format!("excite-{rate_hz}-{duration_s}.toml"));
    std::fs::write(
        &script,
        format!(
            "[[step]]\nat = 0.0\nset = {{ x_d = -0.006 }}\n[[step]]\nat = 0.1\narm = true\n[[step]]\nat = 1.0\n\
             excite = {{ signal = \"chirp\", center_m = -0.006, amplitude_m = 0.012, f_min_hz = 0.5, f_max_hz = 8.0, duration_s = {} }}\n",
            duration_s - 2.0
        ),
    )
    .unwrap();
    let out = dir.join(format!("excite-{rate_hz}-{duration_s}.mcap"));
    let (rate, duration) = (rate_hz.to_string(), duration_s.to_string());
    common::record_run(&["--case", "2", "--rate", &rate, "--duration", &duration], &script, &out);
    out
}

/// `cartlab identify FILE --json`: wall time \[s\], the child's peak resident set \[MB\] and
/// its report.
fn identify_measured(rec: &Path) -> (f64, f64, serde_json::Value) {
    let (wall, peak_mb, out) = common::run_measured(common::cartlab().arg("identify").arg(rec).arg("--json"));
    (wall, peak_mb, serde_json::from_str(&out).expect("json"))
}

#[test]
#[ignore = "a benchmark: minutes of recording; run with --release --ignored --nocapture"]
fn identify_is_linear_in_the_ticks_and_bounded_in_memory() {
    let dir = std::env::temp_dir().join(format!("cartlab-identify-scale-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (rate, duration_s, max_s, max_mb) in [(20_000, 62.0, 20.0, 1024.0), (1000, 3600.0, 60.0, 1024.0)] {
        let t0 = Instant::now();
        let rec = excitation(&dir, rate, duration_s);
        let recorded_s = t0.elapsed().as_secs_f64();
        let bytes = std::fs::metadata(&rec).unwrap().len();
        let (wall, peak_mb, report) = identify_measured(&rec);
        eprintln!(
            "identify {rate} Hz × {duration_s} s ({} ticks, {:.0} MB file, recorded in {recorded_s:.0} s): {wall:.2} s, peak RSS {peak_mb:.0} MB; Δ1max {} Δ2 [{}, {}]",
            (rate as f64 * duration_s) as u64,
            bytes as f64 / 1e6,
            report["bounds"]["delta1_max"],
            report["bounds"]["delta2_min"],
            report["bounds"]["delta2_max"],
        );
        assert!(wall < max_s, "{rate} Hz × {duration_s} s: {wall:.1} s");
        assert!(peak_mb < max_mb, "{rate} Hz × {duration_s} s: {peak_mb:.0} MB");
        let _ = std::fs::remove_file(&rec);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
