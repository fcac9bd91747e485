//! The Fig. 7 analogue (`cartlab experiment fig7 --plot`): one panel per case, the nominal
//! and the robust CBF-CLF-QP's true x1 against x_max (spec §7), every panel on the same axes
//! so the cases compare at a glance; and `experiment rates --plot`: per case, the peak x1
//! of both controllers against the loop rate, for each command delay (spec §9).

use std::path::Path;

use super::FigureError;
use super::decimate::{Columns, above_columns, min_max, up_crossings};
use super::layout::GridFigure;
use super::output::{Existing, save};
use super::panel::{Line, Panel, ticks_every_nice_step, y_range};
use super::style::{self, TRACE_PX};
use crate::experiment::fig7::{Fig7Report, Fig7Trace};
use crate::experiment::rates::RatesReport;

/// Size of the six-panel figures \[px\] (two rows of three cases, each with its legend
/// above the axes).
pub const WIDTH_PX: u32 = 1500;
/// Height of the six-panel figures, header included \[px\].
pub const HEIGHT_PX: u32 = 860;
const CASES: usize = 6;
/// Fig. 7's axes show the traces from this time on \[s\]: the approach is over by then.
const SETTLE_S: f64 = 1.0;

/// The Fig. 7 figure of `report` and its `traces` (in the report's row order).
pub fn fig7_figure(report: &Fig7Report, traces: &[Fig7Trace]) -> Result<GridFigure, FigureError> {
    let (Some(first), true) = (report.rows.first(), traces.len() == report.rows.len()) else {
        return Err(FigureError::NoRuns);
    };
    let m = &first.metrics;
    let x_max = m.x_max_m;
    let duration = report.rows.iter().map(|r| r.metrics.duration_s).fold(0.0, f64::max);
    // Columns per panel: a third of the figure's width.
    let grid = Columns { t0: 0.0, t1: duration, columns: (WIDTH_PX / 3) as usize };
    let mut panels: Vec<Panel> = (1..=CASES)
        .map(|case| Panel {
            caption: Some(format!("case {case}")),
            x_range: (0.0, duration),
            y_label: "x₁ (true) [mm]".to_string(),
            legend_above: true,
            x_label: (case > CASES / 2).then(|| "t [s]".to_string()),
            ..Panel::default()
        })
        .collect();
    for (row, trace) in report.rows.iter().zip(traces) {
        let Some(p) = panels.get_mut(row.case.wrapping_sub(1)) else { continue };
        let kind = row.metrics.controller;
        let all = 0..trace.t_s.len();
        // In mm: a 0.5 mm margin must read on the axis (issue 26).
        let x1_mm: Vec<f64> = trace.x1_m.iter().map(|x| x * 1e3).collect();
        let peak_mm: Vec<f64> = trace.x1_peak_m.iter().map(|x| x * 1e3).collect();
        // Ends of the holds and their peaks together: the line reaches every peak a crossing
        // between two ticks made.
        let mut points = min_max(&trace.t_s, &x1_mm, all.clone(), &grid);
        let peaks = min_max(&trace.t_s, &peak_mm, all.clone(), &grid);
        // Where each crossing began, coarser than the trace's columns so marks stay apart;
        // and every column the peaks spent above x_max, stroked from x_max up.
        let marks = Columns { columns: grid.columns / 4, ..grid };
        p.markers.extend(up_crossings(&trace.t_s, &peak_mm, |_| x_max * 1e3, all.clone(), &marks));
        p.bands.extend(above_columns(&trace.t_s, &peak_mm, |_| x_max * 1e3, all, &grid));
        points.extend(peaks);
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        let verdict = if row.metrics.violated { "VIOLATED" } else { "safe" };
        p.lines.push(Line {
            points,
            colour: style::controller(kind),
            width: TRACE_PX,
            label: Some(format!("{}: max {:.2} mm, {verdict}", kind.name(), row.metrics.max_x1_m * 1e3)),
        });
    }
    // One y range for all six panels: the same height means the same distance from x_max.
    // Zoomed on how each controller holds x_max: what every trace does after the first second
    // (the approach from 0 runs in from below), so a 0.1 mm rest reads at 1 kHz (issue 26).
    let after_approach: Vec<Line> = panels
        .iter()
        .flat_map(|p| &p.lines)
        .map(|l| Line {
            points: l.points.iter().copied().filter(|q| q.0 >= SETTLE_S.min(duration / 2.0)).collect(),
            ..l.clone()
        })
        .collect();
    let range = y_range(&after_approach, &[x_max * 1e3]);
    let y_ticks = ticks_every_nice_step(range, 12);
    for p in &mut panels {
        // Under the traces: a trace resting on the boundary stays visible.
        p.lines.insert(
            0,
            Line {
                points: vec![(0.0, x_max * 1e3), (duration, x_max * 1e3)],
                colour: style::X_MAX,
                width: 2,
                label: Some("x_max".to_string()),
            },
        );
        p.y_range = range;
        p.y_ticks = y_ticks;
    }
    let delay = m.delay_ticks;
    Ok(GridFigure {
        title: format!(
            "Fig. 7 analogue: nominal vs robust CBF-CLF-QP, {} Hz, command delay {delay} tick(s)",
            m.rate_hz
        ),
        notes: vec![format!(
            "x_d = 20 mm, outside the safe set x₁ ≤ x_max = {:.1} mm; the case-1 nominal model on each case's true plant; \
             shaded red: x₁ above x_max on the plant's substeps (× where each crossing began)",
            x_max * 1e3
        )],
        panels,
        rows: 2,
        cols: 3,
        width: WIDTH_PX,
        height: HEIGHT_PX,
    })
}

/// Runs nothing: draws `report` and `traces` to `out` (SVG or PNG), replacing an earlier
/// figure there (regenerating the README's) but no other file.
pub fn plot_fig7(report: &Fig7Report, traces: &[Fig7Trace], out: &Path) -> Result<(), FigureError> {
    save(&fig7_figure(report, traces)?, out, Existing::ReplaceFigure)
}

/// The rates study as six panels: peak true x1 against the loop rate, per controller and
/// command delay, with x_max; the same axes in every panel.
pub fn rates_figure(report: &RatesReport) -> Result<GridFigure, FigureError> {
    if report.rows.is_empty() {
        return Err(FigureError::NoRuns);
    }
    let (lo, hi) = report.rows.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), r| (a.min(r.rate_hz), b.max(r.rate_hz)));
    let mut panels: Vec<Panel> = (1..=CASES)
        .map(|case| Panel {
            caption: Some(format!("case {case}")),
            x_range: (lo * 0.9, hi * 1.02),
            y_label: "peak x₁ (true) [mm]".to_string(),
            x_label: (case > CASES / 2).then(|| "loop rate [Hz]".to_string()),
            ..Panel::default()
        })
        .collect();
    for row in &report.rows {
        let Some(p) = panels.get_mut(row.case.wrapping_sub(1)) else { continue };
        let label = format!("{} d={}", row.controller.name(), row.delay_ticks);
        match p.lines.iter_mut().find(|l| l.label.as_deref() == Some(label.as_str())) {
            Some(l) => l.points.push((row.rate_hz, row.max_x1_m * 1e3)),
            None => p.lines.push(Line {
                points: vec![(row.rate_hz, row.max_x1_m * 1e3)],
                colour: style::controller(row.controller),
                // A late command (d = 1) in a thinner line of the same colour.
                width: if row.delay_ticks == 0 { 3 } else { 1 },
                label: Some(label),
            }),
        }
        if row.violated {
            p.markers.push((row.rate_hz, row.max_x1_m * 1e3));
        }
    }
    let x_max_mm = report.x_max_m * 1e3;
    let range = y_range(panels.iter().flat_map(|p| &p.lines), &[x_max_mm]);
    let y_ticks = ticks_every_nice_step(range, 12);
    for p in &mut panels {
        for l in &mut p.lines {
            l.points.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        p.lines.push(Line {
            points: vec![(lo * 0.9, x_max_mm), (hi * 1.02, x_max_mm)],
            colour: style::X_MAX,
            width: 2,
            label: Some("x_max".to_string()),
        });
        p.y_range = range;
        p.y_ticks = y_ticks;
    }
    Ok(GridFigure {
        title: format!("Loop rate and command delay (spec §9): peak true x₁ over {} s runs", report.duration_s),
        notes: vec![
            "thick: command acts at its tick (d = 0); thin: one tick late (d = 1); crosses: violated".to_string(),
        ],
        panels,
        rows: 2,
        cols: 3,
        width: WIDTH_PX,
        height: HEIGHT_PX,
    })
}

/// Draws the rate study to `out`, replacing an earlier figure there but no other file.
pub fn plot_rates(report: &RatesReport, out: &Path) -> Result<(), FigureError> {
    save(&rates_figure(report)?, out, Existing::ReplaceFigure)
}
