//! Review's residual scatter (`s`): for the ticks of the reviewed window, the residual
//! r = ÿ − μ against the virtual input μ (spec §10), with the lines of the Δ bounds in force
//! at the cursor — r = Δ2·μ ± Δ1max for Δ2 at the ends of [Δ2min, Δ2max] — so the operator
//! sees how much margin the bounds leave: the points outside are drawn in the alarm colour,
//! and the title gives the share inside and the least and median margin.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType};

use super::{theme, time_window};
use crate::figure::decimate::window;
use crate::identify::bounds::score;
use crate::tui::app::{App, Residuals};

/// Points drawn at most (a stride over the window beyond it; every outside point is kept).
const MAX_POINTS: usize = 4000;

/// What the scatter shows of a window: the points inside and outside the bounds, and the
/// margins.
#[derive(Debug, Clone, PartialEq)]
pub struct ScatterStats {
    /// The residual ticks in the window with a finite margin.
    pub points: usize,
    /// Of those, the ticks outside the bounds (negative margin).
    pub outside: usize,
    /// Smallest and median Δ1max − score over the points (negative: outside).
    pub least_margin: f64,
    /// Median Δ1max − score \[m/s²\] (negative: outside).
    pub median_margin: f64,
}

/// The margins of the window's points under the bounds `(Δ1max, Δ2min, Δ2max)`.
pub fn stats(res: &Residuals, t0: f64, t1: f64, bounds: (f64, f64, f64)) -> Option<ScatterStats> {
    let (d1, d2_min, d2_max) = bounds;
    let mut margins: Vec<f64> = window(&res.t_s, t0, t1)
        .map(|i| d1 - score(res.r[i], res.mu[i], d2_min, d2_max))
        .filter(|m| m.is_finite())
        .collect();
    if margins.is_empty() {
        return None;
    }
    margins.sort_by(f64::total_cmp);
    Some(ScatterStats {
        points: margins.len(),
        outside: margins.iter().filter(|&&m| m < 0.0).count(),
        least_margin: margins[0],
        median_margin: margins[margins.len() / 2],
    })
}

pub(super) fn draw(f: &mut Frame, app: &App, res: &Residuals, area: Rect) {
    let (t0, t1) = time_window(app);
    let (settings, _) = app.settings_at(app.cursor_s());
    let u = &settings.uncertainty;
    let bounds = (u.delta1_max, u.delta2_min, u.delta2_max);
    let range = window(&res.t_s, t0, t1);
    let stride = range.len().div_ceil(MAX_POINTS).max(1);
    let (mut inside, mut outside) = (Vec::new(), Vec::new());
    for i in range.clone() {
        let (mu, r) = (res.mu[i], res.r[i]);
        if !(mu.is_finite() && r.is_finite()) {
            continue;
        }
        if score(r, mu, bounds.1, bounds.2) > bounds.0 {
            outside.push((mu, r));
        } else if (i - range.start).is_multiple_of(stride) {
            inside.push((mu, r));
        }
    }
    let all = || inside.iter().chain(&outside);
    let (mut mu_lo, mut mu_hi) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    if !(mu_lo.is_finite() && mu_hi > mu_lo) {
        (mu_lo, mu_hi) = (-1.0, 1.0);
    }
    // The bound lines at the ends of the μ range: r = Δ2·μ ± Δ1max, the upper taking the
    // larger Δ2·μ and the lower the smaller (the two ends swap sign with μ).
    let edge = |mu: f64, up: bool| {
        let (a, b) = (bounds.1 * mu, bounds.2 * mu);
        if up { a.max(b) + bounds.0 } else { a.min(b) - bounds.0 }
    };
    let line = |up: bool| -> Vec<(f64, f64)> {
        // Through μ = 0 as well: the bound bends there when Δ2min ≠ −Δ2max.
        [mu_lo, 0.0_f64.clamp(mu_lo, mu_hi), mu_hi].iter().map(|&m| (m, edge(m, up))).collect()
    };
    let (upper, lower) = (line(true), line(false));
    let (mut r_lo, mut r_hi) = all()
        .map(|p| p.1)
        .chain(upper.iter().chain(&lower).map(|p| p.1))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| (a.min(r), b.max(r)));
    if !(r_lo.is_finite() && r_hi > r_lo) {
        (r_lo, r_hi) = (-1.0, 1.0);
    }
    let pad = 0.05 * (r_hi - r_lo);
    let title = Line::from(format!(
        " residual r = ÿ − μ vs μ [m/s²], {t0:.1}–{t1:.1} s · bounds at the cursor: Δ1max {:.3}, Δ2 ∈ [{:.2}, {:.2}] ",
        bounds.0, bounds.1, bounds.2
    ));
    let summary = match stats(res, t0, t1, bounds) {
        Some(s) => {
            let share = 100.0 * (s.points - s.outside) as f64 / s.points as f64;
            let style = if s.outside > 0 { theme::ALARM } else { theme::EMPHASIS };
            Span::styled(
                format!(
                    " {share:.1} % inside ({} outside) · least margin {:.3} · median {:.3} ",
                    s.outside, s.least_margin, s.median_margin
                ),
                style,
            )
        }
        None => Span::styled(" no residuals in this window ", theme::WARNING),
    };
    let sets = vec![
        Dataset::default()
            .name("bounds")
            .graph_type(GraphType::Line)
            .marker(Marker::Braille)
            .style(theme::X_MAX_TRACE)
            .data(&upper),
        Dataset::default().graph_type(GraphType::Line).marker(Marker::Braille).style(theme::X_MAX_TRACE).data(&lower),
        Dataset::default()
            .name("inside")
            .graph_type(GraphType::Scatter)
            .marker(Marker::Braille)
            .style(theme::X1_TRACE)
            .data(&inside),
        Dataset::default()
            .name("outside")
            .graph_type(GraphType::Scatter)
            .marker(Marker::Dot)
            .style(theme::CROSSING)
            .data(&outside),
    ];
    let block = Block::bordered()
        .title(title)
        .title_bottom(Line::from(format!(" {mu_lo:.2} ")).left_aligned())
        .title_bottom(Line::from(summary).centered())
        .title_bottom(Line::from(format!(" {mu_hi:.2} ")).right_aligned());
    let y = [r_lo - pad, r_hi + pad];
    let chart = Chart::new(sets)
        .block(block)
        .x_axis(Axis::default().bounds([mu_lo, mu_hi]))
        .y_axis(Axis::default().bounds(y).labels([format!("{:>7.2}", y[0]), format!("{:>7.2}", y[1])]))
        .legend_position(None);
    f.render_widget(chart, area);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_score_is_the_distance_to_the_segment_and_margins_count_the_outside() {
        assert_eq!(score(0.5, 1.0, -0.5, 0.7), 0.0);
        assert!((score(1.0, 1.0, -0.5, 0.7) - 0.3).abs() < 1e-12);
        // μ < 0 flips the segment: [−0.7, 0.5].
        assert!((score(-1.0, -1.0, -0.5, 0.7) - 0.3).abs() < 1e-12);
        assert!((score(0.75, -1.0, -0.5, 0.7) - 0.25).abs() < 1e-12);
        let res =
            Residuals { t_s: vec![0.0, 1.0, 2.0, 3.0], mu: vec![1.0, 1.0, 1.0, 1.0], r: vec![0.0, 0.5, 1.0, 2.0] };
        // Δ1 = 0.5 around [0, 0.5]·μ: margins 0.5, 0.5, 0.0, −1.0.
        let s = stats(&res, 0.0, 3.0, (0.5, 0.0, 0.5)).unwrap();
        assert_eq!((s.points, s.outside), (4, 1));
        assert_eq!((s.least_margin, s.median_margin), (-1.0, 0.5));
        assert_eq!(stats(&res, 1.5, 2.5, (0.5, 0.0, 0.5)).unwrap().points, 1);
        assert!(stats(&res, 10.0, 11.0, (0.5, 0.0, 0.5)).is_none());
    }
}
