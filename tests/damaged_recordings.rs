//! Damaged recordings never crash a reader: a chunk whose length fields lie is skipped and
//! reported, not allocated for (issue: hardening, "Readers that never trust a length").

mod common;

use std::path::{Path, PathBuf};

use cartlab::config::Profile;
use cartlab::engine::{Intent, LoopMode, Script};
use cartlab::record::reader::{TopicFilter, read_recording};
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};
use common::Rng;

fn recording(name: &str, seconds: f64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-damaged-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(seconds),
        script: Script { steps: vec![(0.0, Intent::Arm)] },
        record: Some(path.clone()),
        ..SessionConfig::new(Rig::sim_case(3).expect("case"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    run_headless(&cfg, std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false))).expect("runs");
    path
}

fn damaged(src: &Path, name: &str, mutate: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(src).expect("read");
    mutate(&mut bytes);
    let out = src.with_file_name(format!("{name}.mcap"));
    std::fs::write(&out, &bytes).expect("write");
    out
}

#[test]
fn a_chunk_with_a_zeroed_header_is_skipped_by_info_export_and_review_not_aborted_on() {
    // The finding: zero 60 bytes at offset 264 of a 5 s recording, and `info`, `export` and
    // `review` died with "memory allocation of 8028075772644521074 bytes failed" (SIGABRT).
    let good = recording("zeroed", 5.0);
    let bad = damaged(&good, "zeroed-264", |b| b[264..324].fill(0));
    for args in [vec!["info", "--json"], vec!["export", "--csv"]] {
        let mut cmd = common::cartlab();
        cmd.arg(args[0]).arg(&bad);
        if args[0] == "export" {
            cmd.arg(bad.with_extension("csv-dir"));
        } else {
            cmd.arg(args[1]);
        }
        let out = cmd.output().expect("runs");
        assert_ne!(out.status.code(), None, "{args:?} was killed by a signal: {out:?}");
        assert_ne!(out.status.code(), Some(134), "{args:?} aborted");
        assert_ne!(out.status.code(), Some(101), "{args:?} panicked: {}", String::from_utf8_lossy(&out.stderr));
    }
    // The console's review loads whatever survives.
    let _ = cartlab::tui::review_app(&bad);
}

#[test]
fn thousands_of_mutated_recordings_never_panic_the_reader() {
    let good = recording("fuzz", 1.0);
    let original = std::fs::read(&good).expect("read");
    let mut rng = Rng::new(0xDA_4A6E);
    let path = good.with_file_name("mutant.mcap");
    for i in 0..3000 {
        let mut b = original.clone();
        match i % 4 {
            0 => {
                let n = rng.below(8) + 1;
                for _ in 0..n {
                    let at = rng.below(b.len() as u64) as usize;
                    b[at] ^= 1 << rng.below(8);
                }
            }
            1 => {
                let at = rng.below(b.len() as u64) as usize;
                let len = (rng.below(128) as usize).min(b.len() - at);
                b[at..at + len].fill(0);
            }
            2 => b.truncate(rng.below(b.len() as u64) as usize),
            _ => {
                let at = rng.below(b.len() as u64) as usize;
                let len = (rng.below(256) as usize).min(b.len() - at);
                let copy = b[at..at + len].to_vec();
                let to = rng.below(b.len() as u64) as usize;
                let end = (to + copy.len()).min(b.len());
                b[to..end].copy_from_slice(&copy[..end - to]);
            }
        }
        std::fs::write(&path, &b).expect("write");
        // Errors are fine (a file that is not an MCAP any more); panics and aborts are not.
        let _ = read_recording(&path, &TopicFilter::all());
        let _ = cartlab::record::info(&path);
    }
}
