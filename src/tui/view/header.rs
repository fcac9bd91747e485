//! The header: the safety (or review) badge, the controller, the backend and a bridge's link
//! health on the first line; the loop's timing and the recording on the second.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};

use super::theme;
use crate::tui::app::{App, Mode};
use crate::vocab::{LinkHealth, SafetyState};

pub(super) fn draw(f: &mut Frame, app: &App, area: Rect) {
    // With the link down no tick arrives, so the last tick's ARMED would stand beside LINK
    // DOWN while zero commands go out: the badge says what the rig gets.
    let link_down = app.stats.as_ref().and_then(|s| s.link).is_some_and(|l| !l.up);
    let badge = match app.mode() {
        Mode::Live if link_down && app.safety != SafetyState::EStop => safety_span(SafetyState::Watchdog),
        Mode::Live => safety_span(app.safety),
        Mode::Review => Span::styled(" REVIEW ", theme::REVIEW),
    };
    let mut first = vec![
        badge,
        Span::raw("  "),
        Span::styled(app.shown_controller().name(), theme::EMPHASIS),
        Span::raw(format!("   {}", app.header.backend)),
    ];
    if let Some(l) = app.stats.as_ref().and_then(|s| s.link) {
        first.push(Span::raw("   "));
        first.extend(link_spans(&l));
    }
    let stats = health_spans(app);
    let rec = match (&app.header.recording, app.recording_on) {
        // Review reads a recording; nothing is being recorded.
        (Some(p), _) if app.mode() == Mode::Review => {
            format!("   {p} ({:.1} MB)", app.header.recording_bytes as f64 / 1e6)
        }
        (Some(p), _) if app.recording_failed => format!("   ✖ RECORDING FAILED {p}"),
        (Some(p), true) => format!("   ● REC {p} ({:.1} MB)", app.header.recording_bytes as f64 / 1e6),
        (Some(p), false) => format!("   ‖ paused {p}"),
        (None, _) => "   not recording".into(),
    };
    let rec_style = if app.recording_failed { theme::ALARM } else { theme::RECORDING };
    let mut second = stats;
    second.push(Span::styled(rec, rec_style));
    let lines = vec![Line::from(first), Line::from(second)];
    f.render_widget(Paragraph::new(lines).block(Block::new().borders(Borders::BOTTOM)), area);
}

/// Period error p99 above this share of the period is a warning, above [`PERIOD_ALARM`] an
/// alarm: the loop's timing is what the sampled barrier's guarantee is computed for.
const PERIOD_WARNING: f64 = 0.10;
const PERIOD_ALARM: f64 = 0.50;

/// The loop's health on the header's second line, coloured where it needs the operator:
/// the period error p99 against the period, missed deadlines, infeasible ticks (armed) and
/// what the recorder and the live view dropped (shown only once something was).
fn health_spans(app: &App) -> Vec<Span<'static>> {
    let Some(s) = &app.stats else { return vec![Span::raw(format!("{:.0} Hz", app.header.rate_hz))] };
    let count = |label: &str, n: u64| {
        let style = if n > 0 { theme::WARNING } else { Style::new() };
        Span::styled(format!("   {label} {n}"), style)
    };
    let mut spans = if s.link.is_some() {
        // A bridge owns the period: what the console owes it is a quick answer to each sample.
        vec![Span::raw(format!(
            "{:.0} Hz (bridge)   turnaround p99 {:.0} µs   solve p99 {:.0} µs",
            app.header.rate_hz, s.latency_p99_us, s.solve_p99_us
        ))]
    } else {
        let share = s.period_error_p99_us * app.header.rate_hz * 1e-6;
        let style = if share > PERIOD_ALARM {
            theme::ALARM
        } else if share > PERIOD_WARNING {
            theme::WARNING
        } else {
            Style::new()
        };
        vec![
            Span::raw(format!("{:.0} Hz   ", app.header.rate_hz)),
            Span::styled(format!("period err p99 {:.0} µs", s.period_error_p99_us), style),
            Span::raw(format!("   solve p99 {:.0} µs", s.solve_p99_us)),
            count("missed", s.missed_deadlines),
        ]
    };
    spans.push(count("infeasible", s.infeasible_ticks));
    let dropped = s.recorder_dropped + s.live_dropped;
    if dropped > 0 {
        spans.push(Span::styled(
            format!("   dropped {} rec / {} live", s.recorder_dropped, s.live_dropped),
            theme::WARNING,
        ));
    }
    spans
}

fn safety_span(s: SafetyState) -> Span<'static> {
    match s {
        SafetyState::Armed => Span::styled(" ARMED ", theme::ARMED),
        SafetyState::Disarmed => Span::styled(" DISARMED ", theme::DISARMED),
        SafetyState::EStop => Span::styled(" E-STOP ", theme::ALARM),
        SafetyState::Watchdog => Span::styled(" NO LINK ", theme::NO_LINK),
    }
}

/// A bridge's link at a glance: up or down in colour, then what went wrong since the start
/// (bad frames, missed and late samples) and the link's round trip.
fn link_spans(l: &LinkHealth) -> Vec<Span<'static>> {
    let state = match (l.up, l.hello) {
        (false, _) => Span::styled(" LINK DOWN ", theme::ALARM),
        (true, false) => Span::styled(" no Hello ", theme::NO_HELLO),
        (true, true) => Span::styled("link up", theme::LINK_UP),
    };
    let trouble = l.bad_frames() + l.missed_samples + l.late_samples;
    let counts = format!(
        " rtt p99 {:.0} µs  bad {}  missed {}  late {}",
        l.rtt_p99_us,
        l.bad_frames(),
        l.missed_samples,
        l.late_samples
    );
    let style = if trouble > 0 { theme::WARNING } else { Style::new() };
    // Protocol 1.1 (rigs/README.md, "Failsafe braking"): whether a trip brakes or coasts.
    let brake = match (l.braking, l.failsafe_ready) {
        (true, _) => Span::styled(" BRAKING ", theme::ALARM),
        (false, true) => Span::styled(" BRAKE", theme::LINK_UP),
        (false, false) => Span::styled(" no brake", theme::WARNING),
    };
    vec![state, brake, Span::styled(counts, style)]
}
