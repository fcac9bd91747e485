//! Bounded work from any recorded value (issue 27): a recording is input like any other file,
//! and a crafted or corrupted value — ±1.7e308, an infinity, a NaN — in a tick must neither
//! hang nor crash a command that reads it; a figure clips what it cannot draw and says so. The
//! command line's lists are bounded too.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cartlab::config::Profile;
use cartlab::figure::{Existing, PlotOptions};
use cartlab::record::{Recorder, RecorderOptions, SessionInfo};
use cartlab::vocab::{RecordMsg, SafetyState, TickRecord, Truth};

const X_MAX: f64 = 0.01;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-values-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn session() -> SessionInfo {
    SessionInfo {
        rig_name: "values-rig".into(),
        rig_source: "rigs/test.toml".into(),
        backend: "sim".into(),
        profile_source: "embedded:default".into(),
        profile: "{}".into(),
        cartlab_version: env!("CARGO_PKG_VERSION").into(),
        rate_hz: 1000.0,
        start_unix_ns: 1_700_000_000_000_000_000,
        settings: "{}".into(),
        settings_schema: "{}".into(),
        x_max_m: X_MAX,
        model: "{}".into(),
        profile_text: String::new(),
        rig_text: String::new(),
    }
}

/// Two seconds at 1 kHz, armed, with `craft` applied to tick 1000.
fn recording(path: &Path, craft: impl Fn(&mut TickRecord)) {
    recording_of(path, &session(), craft)
}

/// [`recording`] with `info` as its session.
fn recording_of(path: &Path, info: &SessionInfo, craft: impl Fn(&mut TickRecord)) {
    let rec = Recorder::create_with(path, info, RecorderOptions { queue_capacity: 4096, ..Default::default() })
        .expect("recorder");
    let tap = rec.tap();
    let base = Profile::embedded_default().unwrap().controller().unwrap().step(&[0.0, 0.0], 1e-3);
    for k in 0..2000u64 {
        let t = k as f64 * 1e-3;
        let x1 = 0.005 * (3.0 * t).sin();
        let mut tick = TickRecord {
            tick: k,
            t_s: t,
            sample_seq: k as u32,
            sample_t_us: k * 1000,
            counts: [0; 3],
            channels: 1,
            status: 0,
            x_m: [x1, 0.0, 0.0],
            v_m_s: [0.0; 3],
            truth: Some(Truth {
                carts: 1,
                x_m: [x1, 0.0, 0.0],
                v_m_s: [0.0; 3],
                x1_peak_m: x1,
                above_s: 0.0,
                table_accel_m_s2: 0.0,
            }),
            x_d_m: 0.02,
            x_max_m: X_MAX,
            report: base,
            dac: 0,
            u_sent_n: 3.0 * (2.0 * t).sin(),
            safety: SafetyState::Armed,
            latency_us: 0.0,
            period_error_us: 0.0,
        };
        if k == 1000 {
            craft(&mut tick);
        }
        loop {
            let d = tap.dropped();
            tap.send(RecordMsg::Tick(tick));
            if tap.dropped() == d {
                break;
            }
            std::thread::yield_now();
        }
    }
    rec.finish().expect("finish");
}

#[test]
fn a_crafted_tick_with_absurd_values_is_plotted_in_bounded_time_and_said_to_be_clipped() {
    let dir = scratch("absurd");
    // (what, the craft, whether a drawn value is hit: the estimate's x1 is not drawn beside
    // the simulator's truth, and a NaN is a gap, not a value to clip).
    type Craft = Box<dyn Fn(&mut TickRecord)>;
    let crafts: Vec<(&str, Craft, bool)> = vec![
        ("x_max_m = +1.7e308", Box::new(|t| t.x_max_m = 1.7e308), true),
        ("x_max_m = -1.7e308", Box::new(|t| t.x_max_m = -1.7e308), true),
        ("u_sent_n = +1.7e308", Box::new(|t| t.u_sent_n = 1.7e308), true),
        ("u_sent_n = -1.7e308", Box::new(|t| t.u_sent_n = -1.7e308), true),
        ("estimated x1 = 1e300", Box::new(|t| t.x_m[0] = 1e300), false),
        ("true x1 = -1e300", Box::new(|t| t.truth.as_mut().unwrap().x_m[0] = -1e300), true),
        ("delta = 1e308", Box::new(|t| t.report.delta_slack = 1e308), true),
        // JSON has no infinity: the recorder writes it as null, which reads back as a gap.
        ("V = inf", Box::new(|t| t.report.v = f64::INFINITY), false),
        ("h = NaN", Box::new(|t| t.report.h = f64::NAN), false),
    ];
    for (i, (what, craft, drawn)) in crafts.iter().enumerate() {
        let rec = dir.join(format!("r{i}.mcap"));
        recording(&rec, craft);
        for exact in [false, true] {
            let png = dir.join(format!("r{i}-{exact}.png"));
            let opts =
                PlotOptions { exact, panels: cartlab::figure::PanelKind::ALL.to_vec(), ..PlotOptions::default() };
            let t0 = Instant::now();
            let r = cartlab::figure::plot_recording(&rec, &png, &opts, Existing::Refuse);
            let took = t0.elapsed();
            assert!(took < Duration::from_secs(20), "{what}: plotted in {took:?}");
            r.unwrap_or_else(|e| panic!("{what}: {e}"));
            let fig = cartlab::figure::read_figure(&rec, &opts).expect("figure");
            assert_eq!(
                fig.notes.iter().any(|n| n.contains("clipped")),
                *drawn,
                "{what}: the figure says a value was clipped when one was: {:?}",
                fig.notes
            );
            for p in &fig.panels {
                assert!(p.y_range.0.abs() < 1e13 && p.y_range.1.abs() < 1e13, "{what}: axis {:?}", p.y_range);
            }
        }
    }
}

#[test]
fn a_panel_list_of_20000_x_draws_one_panel() {
    let dir = scratch("panels");
    let rec = dir.join("r.mcap");
    recording(&rec, |_| {});
    let list = vec!["x"; 20_000].join(",");
    let png = dir.join("p.png");
    let out = common::cartlab().arg("plot").arg(&rec).arg("-o").arg(&png).args(["--panels", &list]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let opts = PlotOptions { panels: vec![cartlab::figure::PanelKind::X; 20_000], ..PlotOptions::default() };
    let fig = cartlab::figure::read_figure(&rec, &opts).expect("figure");
    assert_eq!(fig.panels.len(), 1);
    assert!(fig.height < 2000, "one panel's height: {}", fig.height);
}

#[test]
fn a_window_past_the_end_names_the_span_the_recording_has() {
    let dir = scratch("window");
    let rec = dir.join("r.mcap");
    recording(&rec, |_| {});
    let out = common::cartlab().arg("plot").arg(&rec).arg("-o").arg(dir.join("w.png")).args(["--to", "-5"]).output();
    let err = String::from_utf8_lossy(&out.unwrap().stderr).into_owned();
    assert!(err.contains("spans 0.000 s to 1.999 s"), "{err}");
}

/// A session identify can read: the shipped profile's settings, a simulated rig's file.
fn identifiable_session(rig_name: &str) -> SessionInfo {
    let p = Profile::embedded_default().unwrap();
    SessionInfo {
        rig_name: rig_name.into(),
        settings: serde_json::to_string(&p.settings).unwrap(),
        rig_text: include_str!("../rigs/sim-case1.toml").into(),
        rig_source: "rigs/sim-case1.toml".into(),
        profile_text: cartlab::config::profile::DEFAULT_PROFILE_TOML.into(),
        ..session()
    }
}

/// Issue 23, item 8: tick numbers that would size the series past any session's are refused
/// before anything is allocated (a last tick of 2^40 aborted on 8.8 TB; a first tick above
/// the last panicked with a capacity overflow).
#[test]
fn identify_refuses_crafted_tick_numbers_instead_of_sizing_from_them() {
    let dir = scratch("ticks");
    for (what, tick) in [("a last tick of 2^40", 1u64 << 40), ("a tick of u64::MAX", u64::MAX)] {
        let rec = dir.join(format!("t{}.mcap", tick.count_ones()));
        recording_of(&rec, &identifiable_session("case 1"), |t| t.tick = tick);
        let t0 = Instant::now();
        let err = cartlab::identify::identify(&rec, &Default::default()).map(|_| ()).expect_err(what);
        assert!(t0.elapsed() < Duration::from_secs(10), "{what}: refused at once");
        let text = err.to_string();
        assert!(text.contains("corrupt or crafted") && text.contains("2000 recorded"), "{what}: {text}");
    }
    // A tick numbered above the ones after it (out of order, or the first above the last):
    // no overflow; the span is the numbers' least to greatest.
    let rec = dir.join("order.mcap");
    recording_of(&rec, &identifiable_session("case 1"), |t| t.tick = 1999);
    let out = common::cartlab().arg("identify").arg(&rec).output().expect("runs");
    assert_ne!(out.status.code(), Some(101), "no panic: {}", String::from_utf8_lossy(&out.stderr));
}

/// Issue 23, item 9: `--coverage -1` gets its range, not clap's "unexpected argument" (the
/// rig name with a line break is `tests/identify.rs`).
#[test]
fn coverage_out_of_range_says_its_range() {
    let dir = scratch("coverage");
    let rec = dir.join("r.mcap");
    recording_of(&rec, &identifiable_session("case 1"), |_| {});
    for bad in ["-1", "0", "1", "1.5", "x"] {
        let out = common::cartlab().arg("identify").arg(&rec).args(["--coverage", bad]).output().expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("must be a number in (0, 1)"), "{bad}: {err}");
    }
}
