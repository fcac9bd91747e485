//! `cartlab plot` from the recorder's preview (`record::preview`): a long synthetic recording
//! (single-tick spikes, x_max crossings, a controller switch, disarmed and e-stopped spans,
//! several flushes) drawn from the preview and from every tick gives the same figure to a
//! pixel column; a recording cut before its last flush, a short window and `--exact` decode
//! the ticks; an ignored measurement times an hour at 1 kHz.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cartlab::config::Profile;
use cartlab::control::{ControllerKind, TickReport};
use cartlab::figure::layout::GridFigure;
use cartlab::figure::{PlotOptions, read_figure, recording::WIDTH_PX};
use cartlab::record::preview::BUCKET_S;
use cartlab::record::{Recorder, RecorderOptions, RecordingFile, SessionInfo};
use cartlab::vocab::{RecordMsg, SafetyState, TickRecord, Truth};

const START_NS: u64 = 1_700_000_000_000_000_000;
const X_MAX: f64 = 0.01;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-preview-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir.join(name)
}

fn session(rate_hz: f64) -> SessionInfo {
    SessionInfo {
        rig_name: "preview-rig".into(),
        rig_source: "rigs/test.toml".into(),
        backend: "sim".into(),
        profile_source: "embedded:default".into(),
        profile: "{}".into(),
        cartlab_version: env!("CARGO_PKG_VERSION").into(),
        rate_hz,
        start_unix_ns: START_NS,
        settings: "{}".into(),
        settings_schema: "{}".into(),
        x_max_m: X_MAX,
        model: "{}".into(),
        profile_text: String::new(),
        rig_text: String::new(),
    }
}

/// Tick `k` at `rate_hz`: x1 a slow wave with a fast ripple and one-tick spikes above x_max
/// every 37 s; u a wave with one-tick spikes elsewhere; the nominal controller until half
/// way, then the robust one; disarmed for the first 10 s and e-stopped from 60 % to 62 % of
/// the run.
fn tick(k: u64, rate_hz: f64, duration_s: f64, base: &TickReport) -> TickRecord {
    let t = k as f64 / rate_hz;
    let spike = k % (37 * rate_hz as u64) == 123;
    let x1 = if spike { X_MAX + 5e-4 } else { 0.008 * (0.05 * t).sin() + 0.001 * (3.0 * t).sin() };
    let mut report = *base;
    report.controller = if t < duration_s / 2.0 { ControllerKind::CbfClfQp } else { ControllerKind::RobustCbfClfQp };
    report.delta_slack = (0.3 * t).sin().abs() * 2.0;
    report.h = X_MAX - x1;
    report.v = (0.11 * t).cos().powi(2);
    report.w_monitor = (0.02 * t).sin();
    let u = if k % (53 * rate_hz as u64) == 77 { 40.0 } else { 5.0 * (0.7 * t).sin() };
    let safety = if t < 10.0 {
        SafetyState::Disarmed
    } else if (0.6..0.62).contains(&(t / duration_s)) {
        SafetyState::EStop
    } else {
        SafetyState::Armed
    };
    TickRecord {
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
        report,
        dac: 0,
        u_sent_n: u,
        safety,
        latency_us: 0.0,
        period_error_us: 0.0,
    }
}

/// Writes `duration_s` at `rate_hz` through the recorder, with a flush every `flush_every`
/// ticks (a pause longer than the flush interval), so the preview comes in several records.
fn record(path: &Path, rate_hz: f64, duration_s: f64, flush_every: u64) {
    let opts = RecorderOptions { flush_interval: Duration::from_millis(2), ..RecorderOptions::default() };
    let rec = Recorder::create_with(path, &session(rate_hz), opts).expect("recorder");
    let tap = rec.tap();
    let base = Profile::embedded_default().unwrap().controller().unwrap().step(&[0.0, 0.0], 1e-3);
    let n = (duration_s * rate_hz) as u64;
    for k in 0..n {
        // Wait for room rather than drop: the test compares every tick.
        loop {
            let d = tap.dropped();
            tap.send(RecordMsg::Tick(tick(k, rate_hz, duration_s, &base)));
            if tap.dropped() == d {
                break;
            }
            std::thread::yield_now();
        }
        if k % flush_every == flush_every - 1 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    // Drops were retried above: every tick is in the file.
    rec.finish().expect("finish");
}

/// Per pixel column of the figure's time axis, the smallest and largest value any line of a
/// panel draws there.
fn column_extremes(fig: &GridFigure, panel: usize) -> Vec<Option<(f64, f64)>> {
    let p = &fig.panels[panel];
    let (t0, t1) = p.x_range;
    let mut cols = vec![None::<(f64, f64)>; WIDTH_PX as usize];
    for line in &p.lines {
        for &(t, v) in &line.points {
            let c = (((t - t0) / (t1 - t0)) * WIDTH_PX as f64).floor().clamp(0.0, WIDTH_PX as f64 - 1.0) as usize;
            cols[c] = Some(cols[c].map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v))));
        }
    }
    cols
}

/// Every column's extremes in `a` are matched in `b` within one column either side (a
/// preview bucket straddling a column edge puts its extremes in the neighbouring column), to
/// `f32` precision.
fn columns_agree(a: &[Option<(f64, f64)>], b: &[Option<(f64, f64)>], what: &str) {
    let tol = |x: f64| 1e-6 * x.abs().max(1e-3);
    for (c, ext) in a.iter().enumerate() {
        let Some((lo, hi)) = *ext else { continue };
        let near: Vec<(f64, f64)> = b[c.saturating_sub(1)..(c + 2).min(b.len())].iter().flatten().copied().collect();
        let near_lo = near.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let near_hi = near.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert!(near_lo <= lo + tol(lo), "{what}: column {c}: minimum {lo} not reached nearby ({near_lo})");
        assert!(near_hi >= hi - tol(hi), "{what}: column {c}: maximum {hi} not reached nearby ({near_hi})");
    }
}

fn preview_note(fig: &GridFigure) -> bool {
    fig.notes.iter().any(|n| n.contains("drawn from the recording's preview"))
}

#[test]
fn the_preview_draws_what_every_tick_draws() {
    let (rate_hz, duration_s) = (200.0, 800.0);
    let path = scratch("long.mcap");
    record(&path, rate_hz, duration_s, 20_000);
    let file = RecordingFile::open(&path).unwrap();
    let index = file.index().unwrap();
    let preview = index.preview().expect("a complete preview");
    assert_eq!(preview.ticks(), (duration_s * rate_hz) as u64);
    assert!(preview.x1_truth);
    // Ten buckets a second, plus a split at each flush (every 2 ms of the writer's wall time
    // here) and at the state and controller changes.
    let buckets = preview.buckets.len() as f64;
    assert!((duration_s / BUCKET_S..1.05 * duration_s / BUCKET_S).contains(&buckets), "{buckets} buckets");

    let panels: Vec<_> = ["x", "delta", "u", "h", "V", "w"].iter().map(|p| p.parse().unwrap()).collect();
    let auto = PlotOptions { panels: panels.clone(), ..PlotOptions::default() };
    let from_preview = read_figure(&path, &auto).expect("figure from the preview");
    let exact = read_figure(&path, &PlotOptions { exact: true, ..auto.clone() }).expect("figure from the ticks");
    assert!(preview_note(&from_preview) && !preview_note(&exact));
    assert_eq!(from_preview.panels.len(), 6);
    for (i, (p, e)) in from_preview.panels.iter().zip(&exact.panels).enumerate() {
        let what = &e.y_label;
        assert_eq!(p.x_range, e.x_range, "{what}");
        let scale = (e.y_range.1 - e.y_range.0).abs();
        assert!(
            (p.y_range.0 - e.y_range.0).abs() <= 1e-6 * scale && (p.y_range.1 - e.y_range.1).abs() <= 1e-6 * scale,
            "{what}: y range {:?} vs {:?}",
            p.y_range,
            e.y_range
        );
        let (cp, ce) = (column_extremes(&from_preview, i), column_extremes(&exact, i));
        columns_agree(&ce, &cp, &format!("{what}, exact in preview"));
        columns_agree(&cp, &ce, &format!("{what}, preview in exact"));
        // The traces' colours: the same runs of controllers, labelled the same.
        let labels =
            |f: &[cartlab::figure::panel::Line]| f.iter().map(|l| (l.colour, l.label.clone())).collect::<Vec<_>>();
        assert_eq!(labels(&p.lines), labels(&e.lines), "{what}");
        // Shaded spans (disarmed at the start, the e-stop): the same, to a bucket.
        assert_eq!(p.spans.len(), e.spans.len(), "{what}");
        for (a, b) in p.spans.iter().zip(&e.spans) {
            assert!((a.t0 - b.t0).abs() <= BUCKET_S && (a.t1 - b.t1).abs() <= BUCKET_S, "{what}");
            assert_eq!(a.colour, b.colour);
        }
    }
    // The one-tick spikes above x_max: every crossing marked in both, at the same tick.
    let (mp, me) = (&from_preview.panels[0].markers, &exact.panels[0].markers);
    assert!(me.len() >= 20, "{} crossings", me.len());
    assert_eq!(mp.len(), me.len());
    for (a, b) in mp.iter().zip(me) {
        // In mm; the preview keeps each value as an f32 (1e-7 mm at 10 mm).
        assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-5, "{a:?} vs {b:?}");
    }
    // The spikes of u survive in the preview at full height.
    let u_max = from_preview.panels[2].lines.iter().flat_map(|l| l.points.iter().map(|p| p.1)).fold(0.0, f64::max);
    assert_eq!(u_max, 40.0);

    // A short window decodes its ticks (a column narrower than four buckets).
    let short = PlotOptions { from_s: Some(100.0), to_s: Some(300.0), ..auto.clone() };
    assert!(!preview_note(&read_figure(&path, &short).unwrap()));
    let long = PlotOptions { from_s: Some(100.0), to_s: Some(700.0), ..auto };
    assert!(preview_note(&read_figure(&path, &long).unwrap()));

    // Cut inside the last preview record (after its flush's chunks): the preview no longer
    // covers every tick, so the figure is drawn from the ticks that remain.
    let bytes = std::fs::read(&path).unwrap();
    let name = b"cartlab.preview";
    // A metadata record (opcode 0x0c, u64 length, u32 name length, name); the summary's
    // metadata indexes name it too, after other fields.
    let last_record = (13..bytes.len() - name.len())
        .rev()
        .find(|&i| &bytes[i..i + name.len()] == name && bytes[i - 13] == 0x0c && bytes[i - 4..i] == [15, 0, 0, 0])
        .expect("a preview record");
    let cut = scratch("cut.mcap");
    std::fs::write(&cut, &bytes[..last_record - 12]).unwrap();
    let cut_file = RecordingFile::open(&cut).unwrap();
    assert!(cut_file.index().unwrap().preview().is_none());
    let fig = read_figure(&cut, &PlotOptions::default()).expect("a cut file still plots");
    assert!(!preview_note(&fig));
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&cut);
}

/// The figure: an hour at 1 kHz written through the recorder, then `plot` to PNG
/// (from the preview) and with `--exact`, timed.
/// `cargo test --release --test figure_preview -- --ignored --nocapture`.
#[test]
#[ignore = "measurement: run in release"]
fn an_hour_at_1khz_plots_in_under_two_seconds() {
    let path = scratch("hour.mcap");
    let t = Instant::now();
    record(&path, 1000.0, 3600.0, 200_000);
    let bytes = std::fs::metadata(&path).unwrap().len();
    eprintln!("recorded 3.6 M ticks in {:?} ({bytes} bytes)", t.elapsed());
    let png = scratch("hour.png");
    let mut times = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        cartlab::figure::plot_recording(&path, &png, &PlotOptions::default(), cartlab::figure::Existing::ReplaceFigure)
            .unwrap();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let t = Instant::now();
    cartlab::figure::plot_recording(
        &path,
        &png,
        &PlotOptions { exact: true, ..PlotOptions::default() },
        cartlab::figure::Existing::ReplaceFigure,
    )
    .unwrap();
    eprintln!(
        "plot from the preview: median {:.3} s, max {:.3} s (of {}); --exact: {:.2} s",
        times[times.len() / 2],
        times[times.len() - 1],
        times.len(),
        t.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_file(&path);
    assert!(times[times.len() / 2] < 2.0);
}
