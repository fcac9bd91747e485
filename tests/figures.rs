//! Figures (`cartlab plot`, `experiment fig7 --plot`): a recorded lock-step session and a
//! short Fig. 7 drawn to SVG and PNG; the SVG parsed as XML (panel labels with their units, the
//! x_max line and each controller's trace by colour), the PNG's header, size and pixels of
//! the same colours; the errors name the file; and an ignored timing of a one-hour 1 kHz
//! series decimated and drawn.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{Edits, Intent, LoopMode, Param, Script};
use cartlab::figure::{self, FigureError, Format, PanelKind, PlotOptions, style};
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};
use plotters::style::RGBColor;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-fig-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A 3 s lock-step session of case 2: armed at 0.2 s, x_max raised at 1 s, Δ2max lowered at
/// 1.5 s, the nominal controller from 2 s (so both controllers' traces are in it).
fn record_session(dir: &Path) -> PathBuf {
    let rec = dir.join("session.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(3.0),
        script: Script {
            steps: vec![
                (0.2, Intent::Arm),
                (1.0, Intent::Set(Param::XMax, 0.012)),
                // Narrower than the profile's while armed: confirmed, as an operator would.
                (1.5, Intent::SetForced(Edits::default().with(Param::Delta2Max, 0.6))),
                (2.0, Intent::SelectController { kind: ControllerKind::CbfClfQp, force: false }),
            ],
        },
        record: Some(rec.clone()),
        ..SessionConfig::new(Rig::sim_case(2).expect("case"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    let (summary, _) = run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("runs");
    assert_eq!(summary.ticks, 3000);
    rec
}

/// Every `<text>` of the SVG, and every stroke colour used by a line.
fn svg_texts_and_strokes(path: &Path) -> (Vec<String>, Vec<String>) {
    let text = std::fs::read_to_string(path).expect("svg");
    let doc = roxmltree::Document::parse(&text).expect("the SVG is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let texts = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| {
            n.descendants().filter(|d| d.is_text()).filter_map(|d| d.text()).collect::<String>().trim().to_string()
        })
        .collect();
    let strokes = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline") || n.has_tag_name("path") || n.has_tag_name("line"))
        .filter_map(|n| n.attribute("stroke").map(str::to_ascii_uppercase))
        .collect();
    (texts, strokes)
}

/// The PNG's (width, height) from its IHDR, and how many pixels have each of `colours`.
fn png_size_and_counts(path: &Path, colours: &[RGBColor]) -> ((u32, u32), Vec<usize>) {
    let bytes = std::fs::read(path).expect("png");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG magic");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().expect("4 bytes"));
    let h = u32::from_be_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let mut reader = png::Decoder::new(std::io::Cursor::new(&bytes)).read_info().expect("decodes");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("frame");
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let counts = colours
        .iter()
        .map(|c| buf[..info.buffer_size()].chunks_exact(3).filter(|p| p == &[c.0, c.1, c.2]).count())
        .collect();
    ((w, h), counts)
}

const ROBUST: ControllerKind = ControllerKind::RobustCbfClfQp;
const NOMINAL: ControllerKind = ControllerKind::CbfClfQp;

#[test]
fn recording_plots_to_svg_and_png() {
    let dir = scratch("recording");
    let rec = record_session(&dir);
    let svg = dir.join("session.svg");
    let png = dir.join("session.png");
    // No flags: the default panels.
    figure::plot_recording(&rec, &svg, &PlotOptions::default(), cartlab::figure::Existing::ReplaceFigure).expect("svg");
    figure::plot_recording(&rec, &png, &PlotOptions::default(), cartlab::figure::Existing::ReplaceFigure).expect("png");

    let (texts, strokes) = svg_texts_and_strokes(&svg);
    let all = texts.join("\n");
    for label in ["t [s]", "x₁ (true) [mm]", "u sent [N]", "δ, CLF slack [V/s]", "V(η), CLF [1]"] {
        assert!(texts.iter().any(|t| t == label), "axis label {label:?} in {all}");
    }
    for legend in ["robust-cbf-clf-qp", "cbf-clf-qp", "x_max", "Δ bounds", "Δ2max = 0.6 from 1.50 s"] {
        assert!(all.contains(legend), "{legend:?} in the legend or notes: {all}");
    }
    for (what, c) in
        [("x_max", style::X_MAX), ("robust", style::controller(ROBUST)), ("nominal", style::controller(NOMINAL))]
    {
        assert!(strokes.contains(&style::hex(c)), "{what} line ({}) in the SVG: {strokes:?}", style::hex(c));
    }

    let colours = [style::X_MAX, style::controller(ROBUST), style::controller(NOMINAL), style::DISARMED];
    let ((w, h), counts) = png_size_and_counts(&png, &colours);
    let fig = figure::recording_figure(
        &cartlab::record::read_recording(&rec, &cartlab::record::TopicFilter::all()).expect("reads"),
        &PlotOptions::default(),
    )
    .expect("figure");
    assert_eq!((w, h), figure::Figure::size(&fig));
    assert_eq!(fig.panels.len(), PanelKind::DEFAULT.len());
    assert!(counts[0] > 200, "x_max line pixels: {counts:?}");
    assert!(counts[1] > 200 && counts[2] > 200, "robust and nominal trace pixels: {counts:?}");
}

/// Every `<text>` of the SVG with its `x` attribute \[px\].
fn svg_texts_at(path: &Path) -> Vec<(String, f64)> {
    let text = std::fs::read_to_string(path).expect("svg");
    let doc = roxmltree::Document::parse(&text).expect("the SVG is well-formed XML");
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| {
            let x = n.attribute("x")?.parse::<f64>().ok()?;
            let t = n.descendants().filter(|d| d.is_text()).filter_map(|d| d.text()).collect::<String>();
            Some((t.trim().to_string(), x))
        })
        .collect()
}

/// Issue 26, item 12: x in mm with ticks every 1–2 mm on a 10 mm-scale window, the excursion
/// above x_max drawn in every pixel column it spans (checked against the recording's own
/// ticks), legends beside the axes, events named at their ticks, the last second labelled,
/// and `--ylim` choosing the x panel's range.
#[test]
fn figures_read_in_mm_with_every_column_above_x_max_legends_outside_and_named_events() {
    let dir = scratch("mm");
    // Case 2 under the nominal controller: the loaded cart rests above x_max (Fig. 7).
    let rec = dir.join("nominal.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(3.0),
        script: Script {
            steps: vec![(0.1, Intent::SelectController { kind: NOMINAL, force: false }), (0.2, Intent::Arm)],
        },
        record: Some(rec.clone()),
        ..SessionConfig::new(Rig::sim_case(2).expect("case"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("runs");
    let recording = cartlab::record::read_recording(&rec, &cartlab::record::TopicFilter::all()).expect("reads");
    let fig = figure::recording_figure(&recording, &PlotOptions::default()).expect("figure");
    let x = &fig.panels[0];
    assert_eq!(x.y_label, "x₁ (true) [mm]");
    let (lo, hi) = x.y_range;
    assert!(lo > -5.0 && hi < 25.0, "the x panel is in mm (x_d = 20 mm in it): {lo}..{hi}");
    let step = (hi - lo) / (x.y_ticks as f64 - 1.0);
    assert!((0.9..=2.2).contains(&step), "about a tick per 1–2 mm: {} ticks over {lo:.1}..{hi:.1}", x.y_ticks);

    // The columns where the armed true x1 exceeds x_max, straight from the recorded ticks.
    let t: Vec<f64> = recording.ticks.iter().map(|m| m.t_s).collect();
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let width = (t1 - t0) / figure::recording::WIDTH_PX as f64;
    let mut columns = std::collections::BTreeSet::new();
    for m in &recording.ticks {
        let truth = recording.truth.iter().find(|s| s.tick == m.tick).expect("truth per tick");
        if m.safety == cartlab::vocab::SafetyState::Armed && truth.x_m[0] > m.x_max_m {
            columns.insert((((m.t_s - t0) / width).floor() as usize).min(figure::recording::WIDTH_PX as usize - 1));
        }
    }
    assert!(!columns.is_empty(), "the nominal controller crosses on the loaded cart");
    assert_eq!(x.bands.len(), columns.len(), "one band stroke per column above x_max");
    assert!(x.bands.iter().all(|&(_, from, to)| to > from), "each stroke runs from x_max up to the peak");
    assert!(x.markers.len() < x.bands.len(), "the × marks only where each crossing began");

    let svg = dir.join("mm.svg");
    figure::plot_recording(&rec, &svg, &PlotOptions::default(), cartlab::figure::Existing::ReplaceFigure).expect("svg");
    let texts = svg_texts_at(&svg);
    // The legend lies right of the axes, in its own strip.
    let strip = (figure::recording::WIDTH_PX - figure::panel::LEGEND_PX) as f64;
    let legend: Vec<&(String, f64)> = texts.iter().filter(|(t, _)| t == "x_max" || t == "cbf-clf-qp").collect();
    assert!(!legend.is_empty() && legend.iter().all(|(_, x)| *x >= strip), "legend beside the axes: {legend:?}");
    // The events' names at their ticks, and the session's last second on the time axis.
    assert!(texts.iter().any(|(t, _)| t == "armed"), "the arm named at its tick");
    assert!(texts.iter().any(|(t, _)| t == "3.0"), "the last second labelled on a 3 s session");

    // `--ylim` picks the x panel's range, in mm.
    let zoom = PlotOptions { x_ylim_mm: Some((8.0, 12.5)), ..PlotOptions::default() };
    let zoomed = figure::recording_figure(&recording, &zoom).expect("figure");
    assert_eq!(zoomed.panels[0].y_range, (8.0, 12.5));
    assert!(zoomed.panels[0].y_ticks >= 5, "ticks every 1 mm or less when zoomed");
    let plot_ylim = |ylim: &str| {
        common::cartlab().arg("plot").arg(&rec).arg("-o").arg(dir.join("z.png")).args(["--ylim", ylim]).output()
    };
    let out = plot_ylim("8,12.5").expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = plot_ylim("12,8").expect("runs");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("LO must be below HI"));
}

#[test]
fn window_panels_and_errors() {
    let dir = scratch("window");
    let rec = record_session(&dir);
    let svg = dir.join("late.svg");
    let opts = PlotOptions {
        from_s: Some(2.2),
        to_s: Some(2.9),
        panels: vec![PanelKind::H, PanelKind::W],
        ..PlotOptions::default()
    };
    figure::plot_recording(&rec, &svg, &opts, cartlab::figure::Existing::ReplaceFigure).expect("plots");
    let (texts, strokes) = svg_texts_and_strokes(&svg);
    assert!(texts.iter().any(|t| t == "h = x_max − x₁ [mm]") && texts.iter().any(|t| t == "w, Theorem 1 monitor [1]"));
    assert!(!strokes.contains(&style::hex(style::controller(ROBUST))), "only the nominal controller after 2 s");
    assert!(strokes.contains(&style::hex(style::controller(NOMINAL))));

    let bad = figure::plot_recording(
        &rec,
        &dir.join("out.jpg"),
        &PlotOptions::default(),
        cartlab::figure::Existing::ReplaceFigure,
    )
    .expect_err("jpg");
    assert!(matches!(bad, FigureError::Format { .. }) && bad.to_string().contains("out.jpg"), "{bad}");
    let empty = PlotOptions { from_s: Some(10.0), to_s: Some(11.0), ..PlotOptions::default() };
    let err =
        figure::plot_recording(&rec, &svg, &empty, cartlab::figure::Existing::ReplaceFigure).expect_err("empty window");
    assert!(matches!(err, FigureError::EmptyWindow { .. }) && err.to_string().contains("session.mcap"), "{err}");
    for (from, to) in [(2.0, 1.0), (1.5, 1.5)] {
        let backwards = PlotOptions { from_s: Some(from), to_s: Some(to), ..PlotOptions::default() };
        let err = figure::plot_recording(&rec, &svg, &backwards, cartlab::figure::Existing::ReplaceFigure)
            .expect_err("backwards window");
        assert!(matches!(err, FigureError::Window { .. }) && err.to_string().contains("is not before --to"), "{err}");
    }
    let missing = dir.join("missing.mcap");
    let err = figure::plot_recording(&missing, &svg, &PlotOptions::default(), cartlab::figure::Existing::ReplaceFigure)
        .expect_err("missing");
    assert!(err.to_string().contains("missing.mcap"), "{err}");
    assert!(matches!("q".parse::<PanelKind>(), Err(FigureError::Panel(_))));

    // Through the binary: the flags, and an error that names the file.
    let png = dir.join("cli.png");
    let out = common::cartlab()
        .arg("plot")
        .arg(&rec)
        .arg("-o")
        .arg(&png)
        .args(["--from", "0.5", "--panels", "x,u"])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(Format::of(&png).expect("png"), Format::Png);
    let out = common::cartlab().arg("plot").arg(&rec).args(["-o", "x.gif"]).output().expect("runs");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("x.gif"));
}

#[test]
fn fig7_plots_six_panels_with_both_controllers() {
    let dir = scratch("fig7");
    let (report, traces) = cartlab::experiment::fig7::run_fig7_traced(None, None, 2.0, None, true).expect("fig7");
    assert_eq!(traces.len(), 12);
    assert!(traces.iter().all(|t| t.t_s.len() == 2000));
    let svg = dir.join("fig7.svg");
    let png = dir.join("fig7.png");
    figure::plot_fig7(&report, &traces, &svg).expect("svg");
    figure::plot_fig7(&report, &traces, &png).expect("png");

    let (texts, strokes) = svg_texts_and_strokes(&svg);
    for case in 1..=6 {
        assert!(texts.iter().any(|t| t == &format!("case {case}")), "panel of case {case}: {texts:?}");
    }
    let count = |c: RGBColor| strokes.iter().filter(|s| **s == style::hex(c)).count();
    assert!(count(style::X_MAX) >= 6, "an x_max line per panel");
    assert!(count(style::controller(ROBUST)) >= 6 && count(style::controller(NOMINAL)) >= 6, "both traces per panel");
    let fig = figure::fig7_figure(&report, &traces).expect("figure");
    assert!(fig.panels.windows(2).all(|p| p[0].y_range == p[1].y_range && p[0].x_range == p[1].x_range), "same axes");

    let colours = [style::X_MAX, style::controller(ROBUST), style::controller(NOMINAL)];
    let (size, counts) = png_size_and_counts(&png, &colours);
    assert_eq!(size, (figure::fig7::WIDTH_PX, figure::fig7::HEIGHT_PX));
    assert!(counts.iter().all(|&n| n > 500), "x_max, robust, nominal pixels: {counts:?}");
}

/// The drawing alone: a one-hour 1 kHz series (3.6 M points), decimated per pixel column
/// and drawn to PNG in four panels (with a controller switch, so two runs per panel).
/// `cargo test --release --test figures -- --ignored --nocapture` (reading the recording:
/// `tests/figure_preview.rs`).
#[test]
#[ignore = "measurement: run in release"]
fn an_hours_series_decimates_and_draws_in_under_two_seconds() {
    use cartlab::figure::decimate::{Columns, window};
    use cartlab::figure::layout::GridFigure;
    use cartlab::figure::panel::{Panel, lines_by_key, y_range};

    let n = 3_600_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
    let channels: Vec<Vec<f64>> = (0..4)
        .map(|c| t.iter().map(|&s| (s * (0.3 + c as f64)).sin() * 0.01 + (s * 37.0).sin() * 1e-4).collect())
        .collect();
    let keys: Vec<ControllerKind> = t.iter().map(|&s| if s < 1800.0 { ROBUST } else { NOMINAL }).collect();
    let mut times = Vec::new();
    for _ in 0..7 {
        let start = Instant::now();
        let range = window(&t, 0.0, 3600.0);
        let grid = Columns { t0: 0.0, t1: 3600.0, columns: 1400 };
        let panels = channels
            .iter()
            .map(|v| {
                let lines =
                    lines_by_key(&t, v, &keys, range.clone(), &grid, style::controller, |k| k.name().to_string());
                Panel {
                    y_label: "x₁ [m]".into(),
                    x_range: (0.0, 3600.0),
                    y_range: y_range(&lines, &[]),
                    lines,
                    ..Panel::default()
                }
            })
            .collect();
        let fig = GridFigure {
            title: "1 h at 1 kHz".into(),
            notes: vec![],
            panels,
            rows: 4,
            cols: 1,
            width: 1400,
            height: 960,
        };
        let png = figure::render(&fig, Format::Png).expect("renders");
        assert!(png.len() > 1000);
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let p99 = times[times.len() - 1];
    println!("3.6 M points × 4 panels → PNG: median {median:.3} s, p99 (max of {}) {p99:.3} s", times.len());
    assert!(median < 2.0, "median {median:.3} s");
}

/// `experiment rates --plot` on a report made up here (the study itself is slow): six
/// panels on the same axes, both controllers and x_max drawn.
#[test]
fn rates_figure_draws_both_controllers_per_case() {
    use cartlab::experiment::rates::{DELAYS, RATES_HZ, RateRow, RatesReport};
    let mut rows = Vec::new();
    for case in 1..=6 {
        for controller in [NOMINAL, ROBUST] {
            for rate_hz in RATES_HZ {
                for delay_ticks in DELAYS {
                    let max_x1_m = if controller == ROBUST { 0.0095 } else { 0.0105 + 1e-6 * rate_hz };
                    rows.push(RateRow {
                        case,
                        controller,
                        rate_hz,
                        delay_ticks,
                        max_x1_m,
                        time_above_s: 0.0,
                        mean_x1_last2s_m: max_x1_m,
                        infeasible_ticks: 0,
                        violated: controller == NOMINAL,
                        step_p99_us: 10.0,
                    });
                }
            }
        }
    }
    let report = RatesReport { x_max_m: 0.01, duration_s: 1.0, rows };
    let dir = scratch("rates");
    let svg = dir.join("rates.svg");
    figure::plot_rates(&report, &svg).expect("svg");
    let (texts, strokes) = svg_texts_and_strokes(&svg);
    assert!(texts.iter().any(|t| t == "loop rate [Hz]") && texts.iter().any(|t| t == "case 6"));
    for c in [style::X_MAX, style::controller(ROBUST), style::controller(NOMINAL)] {
        assert!(strokes.iter().filter(|s| **s == style::hex(c)).count() >= 6, "{} in every panel", style::hex(c));
    }
}

/// Issue 26: the notes name at most eight events and count the rest ("+N more"), never a
/// silent cut; the bounds are named in plain words.
#[test]
fn a_figure_with_many_events_counts_the_ones_it_does_not_name() {
    let dir = scratch("many-events");
    let rec = dir.join("events.mcap");
    // Twelve refused edits (x_max beyond the 3 cm travel limit), each an event.
    let steps = (0..12).map(|k| (0.1 + 0.1 * k as f64, Intent::Set(Param::XMax, 0.05))).collect();
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(1.5),
        script: Script { steps },
        record: Some(rec.clone()),
        ..SessionConfig::new(Rig::sim_case(1).expect("case"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("runs");
    let recording = cartlab::record::read_recording(&rec, &cartlab::record::TopicFilter::all()).expect("reads");
    let events = recording.events.len();
    assert!(events >= 12, "{events} events");
    let fig = figure::recording_figure(&recording, &PlotOptions::default()).expect("figure");
    let notes = fig.notes.join("\n");
    assert!(notes.contains(&format!("+{} more (cartlab info lists them)", events - 8)), "{notes}");
    assert!(!notes.contains("spec §"), "plain words: {notes}");
}
