//! The console: key → intent mapping, rendering through ratatui's TestBackend (insta
//! snapshots), and an end-to-end session in a real terminal (tmux).

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{Edits, Intent, Param};
use cartlab::tui::app::{Action, App, Dialog, Header, Mode, Point, Review, TABLE};
use cartlab::tui::{input, view};
use cartlab::vocab::{
    EventKind, EventRecord, IntentSource, LinkHealth, ParamRecord, RecordMsg, SafetyState, StatsRecord,
};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

fn live_app() -> App {
    let p = Profile::embedded_default().expect("profile");
    let header = Header {
        backend: "case 1: nominal single cart (SIM)".into(),
        rate_hz: 1000.0,
        recording: Some("recordings/test.mcap".into()),
        recording_bytes: 1_234_567,
    };
    App::new(Mode::Live, header, p.settings.clone(), p.x_max, 60_000)
}

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

/// 12 s of a cart approaching x_max (crossing it when `cross`).
fn fill(app: &mut App, cross: bool) {
    for k in 0..12_000 {
        let t = k as f64 * 1e-3;
        let x1 = 0.01 * (1.0 - (-t).exp()) * if cross { 1.1 } else { 0.9 };
        app.push(Point {
            t_s: t,
            x1,
            x2: None,
            x_max: 0.01,
            x_d: 0.02,
            delta: if t > 2.0 { 120.0 } else { 0.0 },
            u: 10.0 * (-t).exp(),
            u_min: -50.0,
            u_max: 50.0,
            v: 100.0 * (-t).exp(),
            h: 0.01 - x1,
            w: t * 0.5,
            tick: k,
            controller: Some(ControllerKind::RobustCbfClfQp),
            armed: true,
            x1_true: false,
            v1: f64::NAN,
            status: None,
            solve_us: f64::NAN,
        });
    }
}

fn render(app: &App, w: u16, h: u16) -> String {
    let mut term = Terminal::new(TestBackend::new(w, h)).expect("terminal");
    term.draw(|f| view::draw(f, app)).expect("draw");
    let buf = term.backend().buffer().clone();
    (0..h).map(|y| (0..w).map(|x| buf[(x, y)].symbol().to_string()).collect::<String>() + "\n").collect()
}

/// A switch to a controller without a barrier while armed asks first (finding: a live switch
/// to clf-qp went to 16.8 mm against x_max 10 mm with no warning): `y` sends it forced, any
/// other key keeps the controller, and the dialog's Esc closes it without an e-stop.
#[test]
fn a_switch_to_a_controller_without_a_barrier_while_armed_needs_a_confirmation() {
    let mut app = live_app();
    app.safety = SafetyState::Armed;
    app.controller = ControllerKind::RobustCbfClfQp;
    let pick_clf_qp = |app: &mut App| {
        input::handle_key(app, key(KeyCode::Char('c')));
        while ControllerKind::ALL[app.picker_entry().expect("picker open")] != ControllerKind::ClfQp {
            input::handle_key(app, key(KeyCode::Down));
        }
        input::handle_key(app, key(KeyCode::Enter))
    };
    assert!(pick_clf_qp(&mut app).is_empty(), "nothing sent before the confirmation");
    assert_eq!(app.dialog, Some(Dialog::ConfirmSwitch(ControllerKind::ClfQp)));
    let screen = render(&app, 120, 40);
    assert!(screen.contains("clf-qp has no barrier: x_max = 1.00 cm is not held."), "{screen}");
    assert_eq!(
        input::handle_key(&mut app, key(KeyCode::Char('y'))),
        vec![Action::Intent(Intent::SelectController { kind: ControllerKind::ClfQp, force: true })]
    );
    assert!(pick_clf_qp(&mut app).is_empty());
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![], "Esc cancels, no e-stop");
    assert!(app.dialog.is_none() && app.status.as_deref().is_some_and(|s| s.contains("cancelled")));
    // Disarmed, no question: the barrier matters only while driving.
    app.safety = SafetyState::Disarmed;
    assert_eq!(
        pick_clf_qp(&mut app),
        vec![Action::Intent(Intent::SelectController { kind: ControllerKind::ClfQp, force: false })]
    );
}

#[test]
fn keys_map_to_intents() {
    let mut app = live_app();
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char(' '))), vec![Action::Intent(Intent::Arm)]);
    app.safety = SafetyState::Armed;
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char(' '))), vec![Action::Intent(Intent::Disarm)]);
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('!'))), vec![Action::Intent(Intent::EStop)]);
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![Action::Intent(Intent::EStop)]);
    // x_max is selected by default: → nudges it up 1 %, Shift ×10, ← down.
    assert_eq!(app.selected, 1);
    let set_value = |actions: Vec<Action>| match actions.as_slice() {
        [Action::Intent(Intent::Set(Param::XMax, v))] => *v,
        other => panic!("expected a set x_max, got {other:?}"),
    };
    assert!((set_value(input::handle_key(&mut app, key(KeyCode::Right))) - 0.0101).abs() < 1e-15);
    let shift = KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT);
    assert!((set_value(input::handle_key(&mut app, shift)) - 0.009).abs() < 1e-15);
    // Enter, type 0.8 (cm), Enter → x_max = 0.008 m.
    assert!(input::handle_key(&mut app, key(KeyCode::Enter)).is_empty());
    for c in "0.8".chars() {
        input::handle_key(&mut app, key(KeyCode::Char(c)));
    }
    assert!((set_value(input::handle_key(&mut app, key(KeyCode::Enter))) - 0.008).abs() < 1e-15);
    // ! inside an edit is still an e-stop; Esc inside an edit only cancels the edit.
    input::handle_key(&mut app, key(KeyCode::Enter));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![]);
    assert!(app.edit_buffer().is_none());
    input::handle_key(&mut app, key(KeyCode::Enter));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('!'))), vec![Action::Intent(Intent::EStop)]);
    app.dialog = None;
    // A typed value that is not a number is refused locally and keeps the old value.
    input::handle_key(&mut app, key(KeyCode::Enter));
    input::handle_key(&mut app, key(KeyCode::Char('.')));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Enter)), vec![]);
    assert!(app.status.as_deref().unwrap_or("").contains("not a number"));
    // c opens the picker; ↓ Enter selects the next controller.
    app.controller = ControllerKind::CbfClfQp;
    input::handle_key(&mut app, key(KeyCode::Char('c')));
    input::handle_key(&mut app, key(KeyCode::Down));
    assert_eq!(
        input::handle_key(&mut app, key(KeyCode::Enter)),
        vec![Action::Intent(Intent::SelectController { kind: ControllerKind::CbfClfQpConstrained, force: false })]
    );
    // window, freeze, record, quit
    input::handle_key(&mut app, key(KeyCode::Char('-')));
    assert!(app.window_s > 10.0);
    input::handle_key(&mut app, key(KeyCode::Char('f')));
    assert!(app.frozen);
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('r'))), vec![Action::ToggleRecording]);
    // Armed, `q` asks first (see `quitting_while_armed_asks_first`); disarmed it quits.
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('q'))), vec![]);
    assert_eq!(app.dialog, Some(Dialog::ConfirmQuit));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('y'))), vec![Action::Quit]);
    app.safety = SafetyState::Disarmed;
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('q'))), vec![Action::Quit]);
}

#[test]
fn closing_a_dialog_with_esc_never_latches_the_e_stop() {
    // `c` then Esc, `?` then Esc: the dialog closes and nothing is sent; `!` still e-stops
    // from inside any dialog.
    let mut app = live_app();
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('c'))), vec![]);
    assert!(app.picker_entry().is_some());
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![], "Esc closes the picker");
    assert!(app.picker_entry().is_none());
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('?'))), vec![]);
    assert_eq!(app.dialog, Some(Dialog::Help));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![], "Esc closes the help");
    assert!(app.dialog.is_none());
    input::handle_key(&mut app, key(KeyCode::Char('c')));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('!'))), vec![Action::Intent(Intent::EStop)]);
    assert!(app.picker_entry().is_none(), "the e-stop closes the dialog too");
}

#[test]
fn render_disarmed() {
    let mut app = live_app();
    fill(&mut app, false);
    insta::assert_snapshot!("disarmed", render(&app, 120, 40));
}

fn bridge_stats(link: LinkHealth) -> StatsRecord {
    StatsRecord {
        tick: 12_000,
        t_s: 12.0,
        ticks: 12_000,
        period_error_p50_us: 0.0,
        period_error_p99_us: 0.0,
        period_error_max_us: 0.0,
        missed_deadlines: 0,
        latency_p50_us: 60.0,
        latency_p99_us: 110.0,
        solve_p99_us: 41.0,
        step_p50_us: 60.0,
        step_p99_us: 110.0,
        recorder_dropped: 0,
        live_dropped: 0,
        infeasible_ticks: 0,
        disarmed_infeasible_ticks: 0,
        link: Some(link),
    }
}

/// Issue 26: the loop's health is coloured where it needs the operator: a period error p99
/// above half the period in the alarm colour (above a tenth, a warning), missed deadlines,
/// armed infeasible ticks and what the taps dropped in the warning colour; a healthy loop in
/// neither.
#[test]
fn the_loops_health_is_coloured_at_its_thresholds() {
    let style_of = |app: &App, needle: &str| {
        let mut term = Terminal::new(TestBackend::new(160, 40)).expect("terminal");
        term.draw(|f| view::draw(f, app)).expect("draw");
        let buf = term.backend().buffer().clone();
        let screen = render(app, 160, 40);
        let y = row_of(&screen, needle).unwrap_or_else(|| panic!("`{needle}` missing:\n{screen}"));
        let x = screen.lines().nth(y).and_then(|l| l.find(needle)).expect("column");
        let x = screen.lines().nth(y).map(|l| l[..x].chars().count()).expect("chars");
        (buf[(x as u16, y as u16)].fg, buf[(x as u16, y as u16)].bg)
    };
    let mut app = live_app();
    let healthy = StatsRecord { link: None, period_error_p99_us: 40.0, ..bridge_stats(LinkHealth::default()) };
    app.stats = Some(healthy);
    assert_eq!(style_of(&app, "period err p99 40 µs").0, ratatui::style::Color::Reset, "4 % of the period");
    assert_eq!(style_of(&app, "missed 0").0, ratatui::style::Color::Reset);
    assert!(!render(&app, 160, 40).contains("dropped"), "nothing dropped, nothing said");
    let sick = StatsRecord {
        period_error_p99_us: 600.0,
        missed_deadlines: 3,
        infeasible_ticks: 2,
        recorder_dropped: 5,
        ..healthy
    };
    app.stats = Some(sick);
    assert_eq!(style_of(&app, "period err p99 600 µs").1, ratatui::style::Color::Red, "60 % of the period");
    assert_eq!(style_of(&app, "missed 3").0, ratatui::style::Color::Yellow);
    assert_eq!(style_of(&app, "infeasible 2").0, ratatui::style::Color::Yellow);
    assert_eq!(style_of(&app, "dropped 5 rec / 0 live").0, ratatui::style::Color::Yellow);
    app.stats = Some(StatsRecord { period_error_p99_us: 150.0, ..healthy });
    assert_eq!(style_of(&app, "period err p99 150 µs").0, ratatui::style::Color::Yellow, "15 %: a warning");
}

#[test]
fn render_bridge_link_up_and_down() {
    // The header shows a bridge's link at a glance: up (green) with its round trip and
    // counters, or LINK DOWN (red) while the engine sits in its watchdog state.
    let mut app = live_app();
    app.header.backend = "serial /dev/ttyACM0".into();
    fill(&mut app, false);
    let healthy = LinkHealth { up: true, hello: true, samples: 12_000, rtt_p99_us: 251.0, ..LinkHealth::default() };
    app.stats = Some(bridge_stats(healthy));
    let up = render(&app, 120, 40);
    // A 1.0 bridge (no failsafe confirmed): the operator is told a trip coasts.
    assert!(up.contains("link up no brake rtt p99 251 µs  bad 0  missed 0  late 0"), "{up}");
    app.stats = Some(bridge_stats(LinkHealth { failsafe_ready: true, ..healthy }));
    assert!(render(&app, 120, 40).contains("link up BRAKE rtt p99"), "failsafe confirmed");
    app.stats = Some(bridge_stats(LinkHealth { failsafe_ready: true, braking: true, ..healthy }));
    assert!(render(&app, 120, 40).contains("link up BRAKING  rtt p99"), "the bridge braking");
    let broken =
        LinkHealth { up: false, crc_errors: 3, framing_errors: 1, missed_samples: 12, late_samples: 4, ..healthy };
    app.stats = Some(bridge_stats(broken));
    app.safety = SafetyState::Watchdog;
    app.events.push_back(EventRecord {
        tick: 11_990,
        t_s: 11.99,
        kind: EventKind::LinkDown,
        message: "serial /dev/ttyACM0: the other end closed: zero command, waiting for the link".into(),
    });
    insta::assert_snapshot!("link_down", render(&app, 120, 40));
    // The last tick said ARMED, then the link died (no tick since): the badge must not say
    // ARMED beside LINK DOWN while zero commands go out.
    app.safety = SafetyState::Armed;
    let stale = render(&app, 120, 40);
    assert!(stale.contains("NO LINK") && !stale.contains(" ARMED "), "{stale}");
}

#[test]
fn render_armed_and_tracking() {
    let mut app = live_app();
    fill(&mut app, false);
    app.safety = SafetyState::Armed;
    app.events.push_back(EventRecord { tick: 500, t_s: 0.5, kind: EventKind::Armed, message: "armed".into() });
    insta::assert_snapshot!("armed", render(&app, 120, 40));
}

#[test]
fn render_x_max_violation_is_highlighted() {
    let mut app = live_app();
    fill(&mut app, true);
    app.safety = SafetyState::Armed;
    let screen = render(&app, 120, 40);
    assert!(screen.contains("x_max CROSSED"));
    insta::assert_snapshot!("violation", screen);
}

#[test]
fn render_help_overlay() {
    let mut app = live_app();
    fill(&mut app, false);
    input::handle_key(&mut app, key(KeyCode::Char('?')));
    insta::assert_snapshot!("help", render(&app, 120, 40));
}

#[test]
fn render_refused_edit_with_reason() {
    let mut app = live_app();
    fill(&mut app, false);
    app.ingest(&RecordMsg::Param(ParamRecord {
        tick: 100,
        t_s: 0.1,
        source: IntentSource::Operator,
        intent: "set delta2_max = 1.5".into(),
        applied: false,
        reason: Some("robust.delta2_max: must be < 1 (got 1.5)".into()),
        controller: ControllerKind::RobustCbfClfQp,
        x_d_m: 0.02,
        x_max_m: 0.01,
        delta1_max: 4.0,
        delta2_max: 0.75,
        settings: None,
    }));
    let screen = render(&app, 120, 40);
    assert!(screen.contains("must be < 1"));
    assert!(screen.contains("0.7500"), "the old value stays");
    insta::assert_snapshot!("refused", screen);
}

#[test]
fn render_review_with_cursor_on_an_event() {
    let mut app = live_app();
    app.review = Some(Review::default());
    fill(&mut app, false);
    app.events.push_back(EventRecord { tick: 500, t_s: 0.5, kind: EventKind::Armed, message: "armed".into() });
    app.events.push_back(EventRecord {
        tick: 6000,
        t_s: 6.0,
        kind: EventKind::Refused,
        message: "set x_max = nan: refused".into(),
    });
    app.set_cursor_s(1.0);
    // `{` `}` step through the events; `[` `]` through the edits and crossings.
    input::handle_key(&mut app, key(KeyCode::Char('}')));
    assert_eq!(app.cursor_s(), 6.0);
    insta::assert_snapshot!("review", render(&app, 120, 40));
}

#[test]
fn render_80x24_and_too_small() {
    let mut app = live_app();
    fill(&mut app, false);
    insta::assert_snapshot!("min_80x24", render(&app, 80, 24));
    assert!(render(&app, 79, 24).contains("terminal too small"));
}

/// A measurement, not a check: `cargo test --release --test tui frame_time -- --ignored --nocapture`
/// prints the per-frame draw time at 200×50 with a full 60 s × 1 kHz window. The window
/// advances by one 30 FPS frame's worth of ticks (33) between frames, as it does live, so
/// what the plots keep between frames is measured doing its real work; a second run draws
/// every frame with nothing kept (the first frame after a new window length or a resize,
/// and every frame of review scrubbing). Median and p99 rather than a mean: the VM steals
/// CPU, and a mean hides whether the outliers are ours.
#[test]
#[ignore = "measurement: run in release with --ignored --nocapture"]
fn frame_time_of_a_full_window() {
    const FRAMES: usize = 200;
    const TICKS_PER_FRAME: u64 = 33;
    let mut app = live_app();
    app.window_s = 60.0;
    let point = |k: u64| {
        let t = k as f64 * 1e-3;
        Point { t_s: t, x1: 0.01 * (t * 3.0).sin(), x_max: 0.01, tick: k, armed: true, ..Point::default() }
    };
    let mut k = 0;
    while k < 60_000 {
        app.push(point(k));
        k += 1;
    }
    let mut term = Terminal::new(TestBackend::new(200, 50)).expect("terminal");
    term.draw(|f| view::draw(f, &app)).expect("draw");
    for cold in [false, true] {
        let mut frames = Vec::with_capacity(FRAMES);
        for _ in 0..FRAMES {
            for _ in 0..TICKS_PER_FRAME {
                app.push(point(k));
                k += 1;
            }
            if cold {
                *app.decimation.borrow_mut() = Default::default();
            }
            let start = std::time::Instant::now();
            term.draw(|f| view::draw(f, &app)).expect("draw");
            frames.push(start.elapsed().as_secs_f64() * 1e3);
        }
        frames.sort_by(f64::total_cmp);
        eprintln!(
            "frame at 200×50, 60 s × 1 kHz window, {FRAMES} frames, {}: median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            if cold { "nothing kept" } else { "live" },
            frames[FRAMES / 2],
            frames[(FRAMES * 99).div_ceil(100) - 1],
            frames[FRAMES - 1],
        );
    }
}

// ---------------------------------------------------------------- a real terminal

fn tmux(args: &[&str]) -> String {
    let out = Command::new("tmux").args(args).output().expect("tmux is installed (.ci/run installs it)");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Polls the pane for `needle` for up to 10 s.
fn wait_for_pane(pane: &dyn Fn() -> String, needle: &str) -> bool {
    for _ in 0..100 {
        if pane().contains(needle) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// Starts `cartlab run --sim --record <rec>` in a fresh tmux server of its own (socket and
/// session named `name`), `w`×`h`; the shell echoes the exit code and lingers. Returns the
/// recording's path and the socket.
fn console_in_tmux(name: &str, w: &str, h: &str) -> (PathBuf, String, TmuxServer) {
    console_in_tmux_with(name, w, h, "")
}

/// Kills its tmux server when dropped: a test that fails half-way must not leave a console
/// running (one spun a core for 40 minutes once and skewed every timing after it). It also
/// holds [`ONE_CONSOLE`]: the consoles of these tests run one at a time, so that on the 2-core
/// CI machine they do not starve each other into `stall` disarms.
struct TmuxServer(String, #[allow(dead_code)] std::sync::MutexGuard<'static, ()>);

static ONE_CONSOLE: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Drop for TmuxServer {
    fn drop(&mut self) {
        let _ = Command::new("tmux").args(["-L", &self.0, "kill-server"]).output();
    }
}

/// [`console_in_tmux`] with more `cartlab run` arguments (`--case 3`).
fn console_in_tmux_with(name: &str, w: &str, h: &str, args: &str) -> (PathBuf, String, TmuxServer) {
    let dir = std::env::temp_dir().join(format!("cartlab-tmux-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let rec = dir.join(format!("{name}.mcap"));
    let socket = format!("cartlab-{name}-{}", std::process::id());
    let cmd = format!(
        "{} run --sim {args} --record {}; echo CARTLAB-EXITED-$?; sleep 120",
        env!("CARGO_BIN_EXE_cartlab"),
        rec.display()
    );
    let turn = ONE_CONSOLE.lock().unwrap_or_else(|p| p.into_inner());
    tmux(&["-L", &socket, "new-session", "-d", "-s", name, "-x", w, "-y", h, &cmd]);
    let server = TmuxServer(socket.clone(), turn);
    (rec, socket, server)
}

/// Findings: cases 3 and 5 could not be armed (the cart drifted past the travel limit on the
/// shaken table while disarmed), and after an e-stop there was no way back. In a real terminal:
/// case 3, wait 3 s, Space arms; `!` e-stops, `R` resets, `h` re-homes, Space arms again;
/// `?` then Esc closes the help and leaves it armed.
#[test]
fn case_3_arms_and_comes_back_from_an_e_stop_in_tmux() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host("case_3_arms_and_comes_back_from_an_e_stop_in_tmux", || {
        let (_rec, socket, _server) = console_in_tmux_with("case3", "160", "48", "--case 3");
        let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "case3", "-p"]);
        let keys = |k: &[&str]| {
            let mut a = vec!["-L", socket.as_str(), "send-keys", "-t", "case3"];
            a.extend_from_slice(k);
            tmux(&a);
            std::thread::sleep(Duration::from_millis(400));
        };
        let wait_for = |needle: &str| wait_for_pane(&pane, needle);
        let header = || pane().lines().next().unwrap_or_default().to_string();
        assert!(wait_for("DISARMED"), "console did not start:\n{}", pane());
        std::thread::sleep(Duration::from_secs(3));
        // Arms, with a retry: on a loaded host a `stall` (the loop held ≥ 50 ms) disarms by rule.
        let arm = || {
            for _ in 0..3 {
                keys(&["Space"]);
                for _ in 0..20 {
                    if header().contains(" ARMED ") {
                        return true;
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
            false
        };
        assert!(arm(), "case 3 not armed after 3 s:\n{}", pane());
        assert!(!pane().contains("arming refused"), "{}", pane());
        keys(&["!"]);
        assert!(wait_for("E-STOP"), "no e-stop:\n{}", pane());
        keys(&["R"]);
        assert!(wait_for("e-stop reset"), "no reset:\n{}", pane());
        keys(&["h"]);
        assert!(wait_for("re-homed"), "no re-home:\n{}", pane());
        // On a loaded host the disarmed cart on the shaken table can drift past x_max before the
        // Space lands, and arming there is refused by rule (outside the safe set): re-home and
        // arm again, as an operator would.
        let rearm = || {
            for _ in 0..3 {
                if arm() {
                    return true;
                }
                keys(&["h"]);
            }
            false
        };
        assert!(rearm(), "not armed again:\n{}", pane());
        keys(&["?"]);
        keys(&["Escape"]);
        std::thread::sleep(Duration::from_millis(500));
        assert!(!header().contains("E-STOP"), "Esc closing the help e-stopped:\n{}", pane());
        keys(&["q"]);
        keys(&["y"]);
        assert!(wait_for("CARTLAB-EXITED-0"), "did not quit cleanly:\n{}", pane());
        tmux(&["-L", &socket, "kill-server"]);
    });
}

#[test]
fn end_to_end_in_tmux() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host("end_to_end_in_tmux", || {
        let (rec, socket, _server) = console_in_tmux("e2e", "160", "48");
        let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "e2e", "-p"]);
        let keys = |k: &[&str]| {
            let mut a = vec!["-L", socket.as_str(), "send-keys", "-t", "e2e"];
            a.extend_from_slice(k);
            tmux(&a);
            std::thread::sleep(Duration::from_millis(400));
        };
        let wait_for = |needle: &str| wait_for_pane(&pane, needle);
        assert!(wait_for("DISARMED"), "console did not start:\n{}", pane());
        keys(&["Space"]);
        assert!(wait_for("ARMED "), "not armed:\n{}", pane());
        // The robust controller is the default; pick the one above it (robust-clf-qp, no barrier:
        // armed, that takes a confirmation), then back to the robust one.
        keys(&["c", "Up", "Enter"]);
        assert!(wait_for("robust-clf-qp has no barrier"), "no confirmation asked:\n{}", pane());
        keys(&["y"]);
        assert!(wait_for(" robust-clf-qp "), "picker did not switch:\n{}", pane());
        keys(&["c", "Down", "Enter"]);
        assert!(wait_for("robust-cbf-clf-qp "), "not back on the robust controller:\n{}", pane());
        // x_max is the selected row: Enter, 0.5, Enter is refused (the cart rests near 0.9 cm, it
        // would be outside the safe set); Enter, 1.2, Enter is applied.
        keys(&["Enter", "0.5", "Enter"]);
        assert!(wait_for("below the cart"), "the refusal is not on screen:\n{}", pane());
        keys(&["Enter", "1.2", "Enter"]);
        assert!(wait_for("1.2000"), "x_max not shown as 1.2 cm:\n{}", pane());
        let screen = pane();
        assert!(screen.contains("robust-cbf-clf-qp") && screen.contains("ARMED"), "{screen}");
        // Armed, `q` asks first: Esc keeps the console running (and is no e-stop there), `q` `y`
        // quits. (Re-armed first if a host stall disarmed it by rule meanwhile.)
        if !pane().lines().next().unwrap_or_default().contains(" ARMED ") {
            keys(&["Space"]);
            assert!(wait_for(" ARMED "), "not re-armed:\n{}", pane());
        }
        keys(&["q"]);
        assert!(wait_for("Quit now?"), "no quit confirmation while armed:\n{}", pane());
        keys(&["Escape"]);
        assert!(wait_for("quit cancelled"), "Esc did not cancel the quit:\n{}", pane());
        // (A host stall may disarm the rig meanwhile: that is the stall rule, not Esc.)
        let top = pane().lines().next().unwrap_or_default().to_string();
        assert!(!top.contains("E-STOP"), "Esc in the quit dialog must not e-stop:\n{}", pane());
        keys(&["q", "y"]);
        assert!(wait_for("CARTLAB-EXITED-0"), "did not quit cleanly:\n{}", pane());
        // The terminal was restored: the shell's output is on a normal screen, no UI left.
        let after = pane();
        assert!(!after.contains("parameters (↑↓"), "UI still on screen after quit:\n{after}");
        tmux(&["-L", &socket, "kill-server"]);

        let info =
            Command::new(env!("CARGO_BIN_EXE_cartlab")).arg("info").arg(&rec).arg("--json").output().expect("info");
        assert!(info.status.success(), "{}", String::from_utf8_lossy(&info.stderr));
        let rec_read =
            cartlab::record::reader::read_recording(&rec, &cartlab::record::reader::TopicFilter::all()).expect("reads");
        assert!(rec_read.recovery.complete, "the recording was finalised");
        let intents: Vec<String> = rec_read.params.iter().filter(|p| p.applied).map(|p| p.intent.clone()).collect();
        assert!(intents.iter().any(|i| i == "arm"), "{intents:?}");
        assert!(intents.iter().any(|i| i == "controller = robust-clf-qp (forced)"), "{intents:?}");
        assert!(intents.iter().any(|i| i == "controller = robust-cbf-clf-qp"), "{intents:?}");
        assert!(intents.iter().any(|i| i == "set x_max = 0.012"), "{intents:?}");
        let refused = rec_read.params.iter().find(|p| !p.applied).expect("the refused edit is recorded");
        assert_eq!(refused.intent, "set x_max = 0.005");
        assert!(rec_read.params.iter().all(|p| p.source == IntentSource::Operator));
    });
}

#[test]
fn sigterm_restores_the_terminal_and_finalises_the_recording() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host("sigterm_restores_the_terminal_and_finalises_the_recording", || {
        let (rec, socket, _server) = console_in_tmux("t", "120", "40");
        let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "t", "-p"]);
        let alternate = || tmux(&["-L", &socket, "display-message", "-p", "-t", "t", "#{alternate_on}"]);
        let wait_for = |needle: &str| wait_for_pane(&pane, needle);
        assert!(wait_for("DISARMED"), "console did not start:\n{}", pane());
        assert_eq!(alternate().trim(), "1", "the console draws on the alternate screen");
        tmux(&["-L", &socket, "send-keys", "-t", "t", "Space"]);
        assert!(wait_for("ARMED "), "not armed:\n{}", pane());
        // SIGTERM, as a service manager or `kill` would send it.
        // Anchored on the binary: the tmux server's and the shell's command lines hold the same
        // words, and killing either would take the pane with it.
        let pattern = format!("^{} run --sim --record {}", env!("CARGO_BIN_EXE_cartlab"), rec.display());
        let pid = Command::new("pgrep").arg("-f").arg(pattern).output().expect("pgrep");
        let pid = String::from_utf8_lossy(&pid.stdout).lines().next().map(str::to_string).expect("the console's pid");
        let killed = Command::new("kill").args(["-TERM", &pid]).status().expect("kill");
        assert!(killed.success());
        assert!(wait_for("CARTLAB-EXITED-0"), "did not end cleanly on SIGTERM:\n{}", pane());
        assert_eq!(alternate().trim(), "0", "the terminal is back on the normal screen");
        assert!(!pane().contains("parameters (↑↓"), "UI left on screen:\n{}", pane());
        tmux(&["-L", &socket, "kill-server"]);
        let r =
            cartlab::record::reader::read_recording(&rec, &cartlab::record::reader::TopicFilter::all()).expect("reads");
        assert!(r.recovery.complete, "the recording was finalised");
        assert!(r.events.iter().any(|e| e.kind == EventKind::Shutdown), "the zero command on the way out is recorded");
    });
}

#[test]
fn a_console_whose_terminal_goes_away_still_stops_the_cart_and_finishes_the_recording() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host(
        "a_console_whose_terminal_goes_away_still_stops_the_cart_and_finishes_the_recording",
        || {
            // `tmux kill-session` (or an ssh session dropped at the rig): the console gets SIGHUP and
            // its terminal is gone. The engine still sends its zero command and the recording is
            // finished, although nothing can be drawn any more.
            let (rec, socket, _server) = console_in_tmux("hup", "120", "40");
            let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "hup", "-p"]);
            assert!(wait_for_pane(&pane, "DISARMED"), "console did not start:\n{}", pane());
            tmux(&["-L", &socket, "send-keys", "-t", "hup", "Space"]);
            assert!(wait_for_pane(&pane, "ARMED "), "not armed:\n{}", pane());
            let pattern = format!("^{} run --sim --record {}", env!("CARGO_BIN_EXE_cartlab"), rec.display());
            let before = Command::new("pgrep").arg("-f").arg(&pattern).output().expect("pgrep");
            assert!(!before.stdout.is_empty(), "the console runs before its terminal goes");
            tmux(&["-L", &socket, "kill-server"]);
            // The console finishes on its own after losing its terminal.
            let deadline = std::time::Instant::now() + Duration::from_secs(10);
            while std::time::Instant::now() < deadline {
                let alive = Command::new("pgrep").arg("-f").arg(&pattern).output().expect("pgrep");
                if alive.stdout.is_empty() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            let alive = Command::new("pgrep").arg("-f").arg(&pattern).output().expect("pgrep");
            assert!(alive.stdout.is_empty(), "the console outlived its terminal");
            let r = cartlab::record::reader::read_recording(&rec, &cartlab::record::reader::TopicFilter::all())
                .expect("reads");
            assert!(r.recovery.complete, "the recording was finalised");
            let last = r.events.last().expect("events");
            assert_eq!(last.kind, EventKind::Shutdown, "{:?}", r.events);
            assert!(last.message.contains("zero command sent"), "{}", last.message);
        },
    );
}

/// A recording whose writes fail is an alarm on the screen, not a quiet `● REC`.
#[test]
fn a_failed_recording_is_shown_in_the_header() {
    let mut app = live_app();
    fill(&mut app, false);
    assert!(render(&app, 120, 40).contains("● REC recordings/test.mcap"));
    app.ingest(&RecordMsg::Event(EventRecord {
        tick: 4770,
        t_s: 4.77,
        kind: EventKind::RecorderFailed,
        message: "recording failed: recordings/test.mcap: No space left on device (at session time 4.77 s): disarmed, the session goes on unrecorded".into(),
    }));
    let screen = render(&app, 120, 40);
    assert!(screen.contains("✖ RECORDING FAILED recordings/test.mcap") && !screen.contains("● REC"), "{screen}");
}

// ---------------------------------------------------------------- the console's new panes

/// A tick as the engine hands it to the console: cart 1 at `x1` against `x_max`, command `u`.
fn tick_record(k: u64, x1: f64, x_max: f64, u: f64) -> cartlab::vocab::TickRecord {
    use cartlab::vocab::{TickRecord, Truth};
    let p = Profile::embedded_default().expect("profile");
    let mut report = p.controller().expect("controller").step(&[0.0, 0.0], 1e-3);
    report.v = 0.0123;
    report.h = x_max - x1;
    report.delta_slack = 0.5;
    report.w_monitor = 0.25;
    report.solve_time_us = 12.0;
    TickRecord {
        tick: k,
        t_s: k as f64 * 1e-3,
        sample_seq: k as u32,
        sample_t_us: k * 1000,
        counts: [0; 3],
        channels: 1,
        status: 0,
        x_m: [x1, 0.0, 0.0],
        v_m_s: [0.0123, 0.0, 0.0],
        truth: Some(Truth {
            carts: 1,
            x_m: [x1, 0.0, 0.0],
            v_m_s: [0.0123, 0.0, 0.0],
            x1_peak_m: x1,
            above_s: 0.0,
            table_accel_m_s2: 0.0,
        }),
        x_d_m: 0.005,
        x_max_m: x_max,
        report,
        dac: 0,
        u_sent_n: u,
        safety: SafetyState::Armed,
        latency_us: 60.0,
        period_error_us: 0.0,
    }
}

/// 12 s of ticks through `ingest`: a cart settling at 0.95 cm under x_max = 1 cm, u → 12.5 N.
fn ingest_run(app: &mut App) {
    for k in 0..12_000_u64 {
        let t = k as f64 * 1e-3;
        let x1 = 0.0095 * (1.0 - (-t).exp());
        app.ingest(&RecordMsg::Tick(tick_record(k, x1, 0.01, 12.5 + 10.0 * (-t).exp())));
    }
}

fn event(t_s: f64, kind: EventKind, message: &str) -> RecordMsg {
    RecordMsg::Event(EventRecord { tick: (t_s * 1e3) as u64, t_s, kind, message: message.into() })
}

fn applied(t_s: f64, intent: &str, x_max_m: f64, delta2_max: f64) -> ParamRecord {
    ParamRecord {
        tick: (t_s * 1e3) as u64,
        t_s,
        source: IntentSource::Operator,
        intent: intent.into(),
        applied: true,
        reason: None,
        controller: ControllerKind::RobustCbfClfQp,
        x_d_m: 0.005,
        x_max_m,
        delta1_max: 4.0,
        delta2_max,
        settings: None,
    }
}

/// The screen's row holding `needle` (the first one).
fn row_of(screen: &str, needle: &str) -> Option<usize> {
    screen.lines().position(|l| l.contains(needle))
}

#[test]
fn rehome_and_push_keys() {
    let mut app = live_app();
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('h'))), vec![Action::Intent(Intent::Rehome)]);
    assert_eq!(
        input::handle_key(&mut app, key(KeyCode::Char('p'))),
        vec![Action::Intent(Intent::Push { cart: 0, force_n: 20.0, duration_s: 0.2 })]
    );
    // Shift+p arrives as `P` with the Shift modifier (and as a bare `P` on some terminals).
    let expected = vec![Action::Intent(Intent::Push { cart: 0, force_n: -20.0, duration_s: 0.2 })];
    assert_eq!(input::handle_key(&mut app, KeyEvent::new(KeyCode::Char('P'), KeyModifiers::SHIFT)), expected);
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('P'))), expected);
    // Shift+s restarts the case's scripted pushes (issue 26).
    let restart = vec![Action::Intent(Intent::RestartScenario)];
    assert_eq!(input::handle_key(&mut app, KeyEvent::new(KeyCode::Char('S'), KeyModifiers::SHIFT)), restart);
    // In review they move nothing.
    app.review = Some(Review::default());
    assert!(input::handle_key(&mut app, key(KeyCode::Char('h'))).is_empty());
    assert!(input::handle_key(&mut app, key(KeyCode::Char('p'))).is_empty());
    assert!(input::handle_key(&mut app, key(KeyCode::Char('S'))).is_empty());
    // Documented in the help and the footer.
    app.review = None;
    let screen = render(&app, 200, 50);
    assert!(screen.contains("h re-home") && screen.contains("p/P push ±20 N"), "{screen}");
    app.dialog = Some(Dialog::Help);
    let help = render(&app, 120, 40);
    assert!(help.contains("re-home: simulated carts back to 0"), "{help}");
    assert!(help.contains("push cart 1 by +20 N / −20 N for 0.2 s"), "{help}");
}

#[test]
fn a_refused_intent_shows_its_reason_until_the_next_key() {
    let mut app = live_app();
    ingest_run(&mut app);
    app.ingest(&event(12.0, EventKind::Refused, "arm: no samples from the rig (watchdog): cannot arm"));
    assert_eq!(app.status.as_deref(), Some("arming refused: no samples from the rig (watchdog): cannot arm"));
    // At once, on the smallest screen too.
    let screen = render(&app, 80, 24);
    assert!(screen.contains("arming refused: no samples from the rig (watchdog): cannot arm"), "{screen}");
    // The refused record that follows says the same.
    app.ingest(&RecordMsg::Param(ParamRecord {
        applied: false,
        reason: Some("re-home moves the cart: disarm first".into()),
        ..applied(12.0, "re-home", 0.01, 0.75)
    }));
    assert!(render(&app, 80, 24).contains("re-home refused: re-home moves the cart: disarm first"));
    // An applied record does not hide it; the next key does.
    app.ingest(&RecordMsg::Param(applied(12.1, "set x_max = 0.012", 0.012, 0.75)));
    assert!(app.status.is_some());
    input::handle_key(&mut app, key(KeyCode::Down));
    assert!(app.status.is_none());
    // The status line is gone (the event log, inside its border, still lists the refusals).
    let screen = render(&app, 80, 24);
    assert!(!screen.lines().any(|l| l.contains("refused") && !l.starts_with('│')), "{screen}");
}

#[test]
fn the_numbers_pane_shows_the_newest_tick_with_units() {
    let mut app = live_app();
    ingest_run(&mut app);
    let screen = render(&app, 120, 40);
    for needle in [
        "x1    +0.9500 cm",
        "v1 +0.0123 m/s",
        "x_max +1.0000 cm",
        "x_d +0.500 cm",
        "margin +0.500 mm to x_max (true)",
        "u     +12.50 N  25 % of +50 N",
        "δ     0.500 V/s",
        "ĥ +0.050 cm",
        "V     0.0123  w 0.2500",
        "QP solved  solve 12 µs  step 60 µs",
        "worst x1 +0.950 cm +0.50 mm",
    ] {
        assert!(screen.contains(needle), "`{needle}` missing:\n{screen}");
    }
    // Beyond x_max: the margin goes negative, in the alarm colour, and the worst follows.
    app.ingest(&RecordMsg::Tick(tick_record(12_000, 0.0105, 0.01, -50.0)));
    let mut term = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
    term.draw(|f| view::draw(f, &app)).expect("draw");
    let screen = render(&app, 120, 40);
    assert!(screen.contains("margin -0.500 mm") && screen.contains("100 % of -50 N"), "{screen}");
    assert!(screen.contains("worst x1 +1.050 cm -0.50 mm @12.0 s"), "{screen}");
    let y = row_of(&screen, "margin -0.500 mm").expect("margin row") as u16;
    let x = screen.lines().nth(y as usize).unwrap().chars().position(|c| c == '-').unwrap() as u16;
    assert_eq!(term.backend().buffer()[(x, y)].bg, ratatui::style::Color::Red, "a negative margin is red");
    // Frozen plots do not freeze the numbers.
    app.frozen = true;
    app.ingest(&RecordMsg::Tick(tick_record(12_001, 0.009, 0.01, 1.0)));
    assert!(render(&app, 120, 40).contains("margin +1.000 mm"));
    // A reset starts the worst afresh.
    app.ingest(&event(12.002, EventKind::Reset, "e-stop reset: disarmed"));
    assert!(app.worst.is_none());
    app.ingest(&RecordMsg::Tick(tick_record(12_003, 0.009, 0.01, 1.0)));
    assert!(render(&app, 120, 40).contains("worst x1 +0.900 cm +1.00 mm")); // The worst is per arm: an arming starts it afresh, and ticks not armed never count.
    app.ingest(&event(12.004, EventKind::Armed, "armed"));
    assert!(app.worst.is_none());
    let mut disarmed = tick_record(12_005, 0.012, 0.01, 0.0);
    disarmed.safety = SafetyState::Disarmed;
    app.ingest(&RecordMsg::Tick(disarmed));
    assert!(app.worst.is_none(), "a disarmed cart past x_max is no worst of the controller's");
}

#[test]
fn the_event_log_scrolls_filters_and_coalesces() {
    let mut app = live_app();
    ingest_run(&mut app);
    app.ingest(&event(0.5, EventKind::Armed, "armed"));
    // 37 watchdog trips in 10.2 s, alike but for their numbers.
    for i in 0..37 {
        let t = 1.0 + i as f64 * 10.2 / 36.0;
        app.ingest(&event(
            t,
            EventKind::WatchdogTrip,
            &format!("no sample for {:.1} ms: zero command", 20.0 + i as f64),
        ));
    }
    app.ingest(&event(11.5, EventKind::LinkDown, "serial /dev/ttyACM0: the other end closed"));
    app.ingest(&RecordMsg::Param(applied(11.8, "set x_max = 0.012", 0.012, 0.75)));
    app.ingest(&event(11.9, EventKind::Push, "push cart 1 +20 N for 0.2 s"));
    assert_eq!(app.events.len(), 40, "the list itself is kept whole");
    let screen = render(&app, 200, 50);
    assert!(screen.contains("1.000 s  watchdog-trip ×37 in 10.2 s: no sample for 56.0 ms: zero command"), "{screen}");
    assert!(screen.contains("11.800 s  edit: set x_max = 0.012"), "applied edits are in the log:\n{screen}");
    assert!(screen.contains("armed: armed") && screen.contains("push: push cart 1"), "{screen}");
    // `l` cycles the filter: alarms/safety, link, edits, all.
    let cycle = |app: &mut App| {
        input::handle_key(app, key(KeyCode::Char('l')));
        render(app, 200, 50)
    };
    let alarms = cycle(&mut app);
    assert!(alarms.contains("events [alarms/safety]") && alarms.contains("armed: armed"), "{alarms}");
    assert!(!alarms.contains("edit: set x_max") && !alarms.contains("link-down"), "{alarms}");
    let link = cycle(&mut app);
    assert!(link.contains("link-down: serial") && !link.contains("armed: armed"), "{link}");
    let edits = cycle(&mut app);
    assert!(edits.contains("edit: set x_max = 0.012") && edits.contains("push: push cart 1"), "{edits}");
    assert!(!edits.contains("watchdog-trip"), "{edits}");
    assert!(cycle(&mut app).contains("armed: armed"));
    // Scrolling: Home shows the oldest, End the newest again.
    for i in 0..30 {
        app.ingest(&event(20.0 + i as f64 * 20.0, EventKind::ControllerChanged, &format!("controller switch {i}")));
    }
    let newest = render(&app, 200, 50);
    assert!(newest.contains("controller switch 29") && !newest.contains("armed: armed"), "{newest}");
    input::handle_key(&mut app, key(KeyCode::Home));
    let oldest = render(&app, 200, 50);
    assert!(oldest.contains("armed: armed") && !oldest.contains("controller switch 29"), "{oldest}");
    input::handle_key(&mut app, key(KeyCode::PageDown));
    assert!(render(&app, 200, 50).contains("newer below"));
    input::handle_key(&mut app, key(KeyCode::End));
    assert!(render(&app, 200, 50).contains("controller switch 29"));
    input::handle_key(&mut app, key(KeyCode::PageUp));
    let up = render(&app, 200, 50);
    assert!(up.contains("controller switch 24") && !up.contains("controller switch 29"), "{up}");
}

#[test]
fn plots_say_stale_when_no_tick_arrives() {
    let mut app = live_app();
    let t0 = std::time::Instant::now();
    app.clock = Some(t0);
    ingest_run(&mut app);
    assert!(!render(&app, 120, 40).contains("STALE"));
    app.clock = Some(t0 + Duration::from_millis(400));
    assert!(!render(&app, 120, 40).contains("STALE"), "0.4 s is not stale yet");
    app.clock = Some(t0 + Duration::from_millis(2300));
    let screen = render(&app, 120, 40);
    assert!(screen.contains("STALE (no data for 2.3 s)"), "{screen}");
    assert!(screen.matches("STALE (no data for 2.3 s)").count() >= 4, "on every plot's title:\n{screen}");
    // A new tick clears it; the watchdog state alone marks it.
    app.ingest(&RecordMsg::Tick(tick_record(12_000, 0.0095, 0.01, 12.5)));
    assert!(!render(&app, 120, 40).contains("STALE"));
    app.safety = SafetyState::Watchdog;
    assert!(render(&app, 120, 40).contains("STALE (watchdog: no samples)"));
    app.clock = Some(t0 + Duration::from_millis(3000));
    assert!(render(&app, 120, 40).contains("STALE (no data for 0.7 s)"));
    // Never in review: a recording is not late.
    app.review = Some(Review::default());
    app.clock = Some(t0 + Duration::from_secs(60));
    assert!(!render(&app, 120, 40).contains("STALE"));
}

/// The footer's first line holds whole keys only (ending on a key's label), and the help's
/// first line is on screen whole.
fn assert_first_help_line_whole(app: &mut App, w: u16, h: u16) {
    let screen = render(app, w, h);
    let footer = screen.lines().find(|l| l.starts_with("! E-STOP")).unwrap_or_else(|| panic!("no footer:\n{screen}"));
    let labels = [
        "E-STOP",
        "arm/disarm",
        "quit",
        "help",
        "reset",
        "controller",
        "select",
        "nudge",
        "type",
        "re-home",
        "push ±20 N",
        "log filter",
        "log",
        "rec",
        "freeze",
        "window",
    ];
    assert!(labels.iter().any(|l| footer.trim_end().ends_with(l)), "footer cut at {w}×{h}: `{footer}`");
    assert!(footer.contains("? help"), "{footer}");
    app.dialog = Some(Dialog::Help);
    let help = render(app, w, h);
    assert!(help.contains("!              E-STOP (zero command, latched) — works everywhere"), "{w}×{h}:\n{help}");
    app.dialog = None;
}

#[test]
fn small_terminals_keep_what_matters() {
    let mut app = live_app();
    app.ingest(&event(0.5, EventKind::Armed, "armed"));
    ingest_run(&mut app);
    app.ingest(&RecordMsg::Param(applied(3.0, "set x_max = 0.01", 0.01, 0.75)));
    app.status = Some("arming refused: e-stop is latched: reset first".into());
    let small = render(&app, 80, 24);
    for needle in [
        " ARMED ",
        "robust-cbf-clf-qp",
        "x [cm]",
        "slack δ [V/s]",
        "x1    +0.9500 cm",
        "x_max +1.0000 cm",
        "margin +0.500 mm",
        "u     +12.50 N",
        "arming refused: e-stop is latched",
        "● REC recordings/test.mcap",
        "┌ events",
        "! E-STOP  Space arm/disarm",
    ] {
        assert!(small.contains(needle), "`{needle}` missing at 80×24:\n{small}");
    }
    // Three event lines inside the log's border, and a long one ellipsised, never cut silently.
    let top = row_of(&small, "┌ events").expect("the event log");
    assert!(small.lines().nth(top + 4).is_some_and(|l| l.starts_with('└')), "three lines:\n{small}");
    let mut long = app.clone();
    long.ingest(&event(5.0, EventKind::Edited, &"applied: a very long confirmation ".repeat(4)));
    let shown = render(&long, 80, 24);
    assert!(shown.lines().any(|l| l.starts_with('│') && l.contains("…│")), "{shown}");
    insta::assert_snapshot!("live_80x24", small);
    let mid = render(&app, 120, 40);
    // δ and u: at least 4 rows of plot inside their borders.
    let (d, u, v) =
        (row_of(&mid, "slack δ").unwrap(), row_of(&mid, " u [N]").unwrap(), row_of(&mid, "V — CLF").unwrap());
    assert!(u - d >= 6 && v - u >= 6, "δ {} rows, u {} rows:\n{mid}", u - d, v - u);
    insta::assert_snapshot!("live_120x40", mid);
    let big = render(&app, 200, 50);
    for needle in ["x [cm]", "slack δ", " u [N]", "V — CLF", "w(t)", "barrier h", "events", "delta1_max", "a_max"] {
        assert!(big.contains(needle), "`{needle}` missing at 200×50:\n{big}");
    }
    insta::assert_snapshot!("live_200x50", big);
    app.status = None;
    for (w, h) in [(80, 24), (120, 40), (200, 50)] {
        assert_first_help_line_whole(&mut app, w, h);
    }
    // The legend and the time axis in seconds.
    assert!(mid.contains("━x1 ━x_max") && mid.contains("━u ━u_min/u_max") && mid.contains("12.0 s"), "{mid}");
}

#[test]
fn a_click_selects_the_row_drawn_under_it() {
    use ratatui::crossterm::event::{MouseButton, MouseEvent, MouseEventKind};
    let mut app = live_app();
    ingest_run(&mut app);
    let screen = render(&app, 120, 40);
    let row = row_of(&screen, "epsilon").expect("epsilon row") as u16;
    let click =
        MouseEvent { kind: MouseEventKind::Down(MouseButton::Left), column: 3, row, modifiers: KeyModifiers::NONE };
    input::handle_mouse(&mut app, click, 0);
    assert_eq!(cartlab::tui::app::TABLE[app.selected], Param::Epsilon);
}

#[test]
fn quitting_while_armed_asks_first() {
    let mut app = live_app();
    ingest_run(&mut app);
    assert_eq!(app.safety, SafetyState::Armed);
    assert!(input::handle_key(&mut app, key(KeyCode::Char('q'))).is_empty());
    let screen = render(&app, 80, 24);
    assert!(screen.contains("The rig is ARMED. Quit now?") && screen.contains("y: quit"), "{screen}");
    // Esc in the dialog keeps running and is no e-stop; so is any other key.
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![]);
    assert!(app.dialog.is_none() && app.status.as_deref() == Some("still running: quit cancelled"));
    input::handle_key(&mut app, key(KeyCode::Char('q')));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('n'))), vec![]);
    assert!(app.dialog.is_none());
    // `!` in the dialog e-stops and closes it.
    input::handle_key(&mut app, key(KeyCode::Char('q')));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('!'))), vec![Action::Intent(Intent::EStop)]);
    assert!(app.dialog.is_none());
    input::handle_key(&mut app, key(KeyCode::Char('q')));
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('y'))), vec![Action::Quit]);
    // Esc with no dialog open is still the e-stop.
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Esc)), vec![Action::Intent(Intent::EStop)]);
    // Disarmed, `q` quits as before.
    app.safety = SafetyState::Disarmed;
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('q'))), vec![Action::Quit]);
}

/// A review app over `fill`'s 12 s (crossing x_max from about 2.4 s), with the recording's
/// edits: delta2_max 0.75 → 0.5 at 4 s, x_max → 1.2 cm at 8 s (the ticks carry it).
fn review_with_edits() -> App {
    let mut app = live_app();
    app.review = Some(Review::default());
    fill(&mut app, true);
    for p in app.series.iter_mut().filter(|p| p.t_s >= 8.0) {
        p.x_max = 0.012;
    }
    // What `tui::review` reads from a recording's preview: its span and every up-crossing of
    // x_max at its own tick.
    let span_s = (app.series[0].t_s, app.series[app.series.len() - 1].t_s);
    let crossings = app
        .series
        .iter()
        .zip(app.series.iter().skip(1))
        .filter(|(a, b)| a.x1 <= a.x_max && b.x1 > b.x_max)
        .map(|(_, b)| (b.t_s, format!("x1 {:.3} cm crosses x_max {:.3} cm", b.x1 * 100.0, b.x_max * 100.0)))
        .collect();
    app.review = Some(Review { span_s, crossings, ..Review::default() });
    app.load_params(&[
        ParamRecord { applied: false, reason: Some("no".into()), ..applied(1.0, "set delta2_max = 1.5", 0.01, 0.75) },
        applied(2.0, "arm", 0.01, 0.75),
        applied(4.0, "set delta2_max = 0.5", 0.01, 0.5),
        applied(8.0, "set x_max = 0.012", 0.012, 0.5),
    ]);
    app.set_cursor_s(0.0);
    app
}

#[test]
fn review_shows_the_values_in_force_at_the_cursor() {
    let mut app = review_with_edits();
    let value = |app: &App, p: Param| app.table_value(p).unwrap();
    assert_eq!(value(&app, Param::Delta2Max), 0.75, "the session's start value");
    assert_eq!(value(&app, Param::XMax), 1.0);
    app.set_cursor_s(5.0);
    assert_eq!(value(&app, Param::Delta2Max), 0.5);
    assert_eq!(value(&app, Param::XMax), 1.0);
    app.set_cursor_s(9.0);
    assert_eq!(value(&app, Param::XMax), 1.2);
    app.set_cursor_s(3.9);
    assert_eq!(value(&app, Param::Delta2Max), 0.75, "before the edit");
    // `]` / `[`: the x_max crossing, then the edits (not the arm, not the refusal).
    app.set_cursor_s(0.0);
    let crossing = app.series.iter().find(|p| p.x1 > p.x_max).unwrap().t_s;
    input::handle_key(&mut app, key(KeyCode::Char(']')));
    assert_eq!(app.cursor_s(), crossing);
    assert!(app.status.as_deref().unwrap().contains("crosses x_max"), "{:?}", app.status);
    input::handle_key(&mut app, key(KeyCode::Char(']')));
    assert_eq!(app.cursor_s(), 4.0);
    assert_eq!(app.status.as_deref(), Some("at 4.000 s: set delta2_max = 0.5"));
    input::handle_key(&mut app, key(KeyCode::Char(']')));
    assert_eq!(app.cursor_s(), 8.0);
    // Under the raised x_max x1 stays below it: nothing further; the cursor stays.
    input::handle_key(&mut app, key(KeyCode::Char(']')));
    assert_eq!(app.cursor_s(), 8.0);
    assert!(app.status.as_deref().unwrap().starts_with("no further"), "{:?}", app.status);
    input::handle_key(&mut app, key(KeyCode::Char('[')));
    assert_eq!(app.cursor_s(), 4.0);
    let screen = render(&app, 120, 40);
    assert!(screen.contains("in force at cursor") && screen.contains("delta2_max    0.5000"), "{screen}");
    assert!(screen.contains("at cursor 4.000 s"), "{screen}");
    insta::assert_snapshot!("review_after_edit", screen);
}

/// Issue 26: `r` never leaves a gap in the record of a driven cart: a pause while armed is
/// refused with the reason, a pause while disarmed is allowed, and an arming resumes it.
#[test]
fn the_recording_is_not_paused_while_armed_and_an_arming_resumes_it() {
    let mut app = live_app();
    app.safety = SafetyState::Armed;
    let why = app.toggle_recording().expect("refused while armed");
    assert!(why.contains("disarm first") && app.recording_on, "{why}");
    app.safety = SafetyState::Disarmed;
    assert_eq!(app.toggle_recording(), None);
    assert!(!app.recording_on, "paused while disarmed");
    assert!(render(&app, 120, 40).contains("‖ paused"));
    app.ingest(&event(1.0, EventKind::Armed, "armed"));
    assert!(app.recording_on && app.status.as_deref().is_some_and(|s| s.contains("recording resumed")));
    assert!(render(&app, 120, 40).contains("● REC"));
}

/// Issue 26: in the console a script's arming step asks the operator: it opens a question at
/// its time, `y` arms, any other key (Esc included, which never e-stops a dialog) leaves the
/// rig disarmed with the way on; an arming step due while armed asks nothing.
#[test]
fn a_scripts_arming_step_asks_the_operator() {
    let mut app = live_app();
    app.script_arms = [0.1, 0.4].into();
    app.ingest(&RecordMsg::Tick(tick_record(50, 0.0, 0.01, 0.0)));
    app.ask_due_script_arm();
    assert_eq!(app.dialog, None, "not yet at 0.05 s");
    app.ingest(&RecordMsg::Tick(tick_record(100, 0.0, 0.01, 0.0)));
    app.safety = SafetyState::Disarmed;
    app.ask_due_script_arm();
    assert_eq!(app.dialog, Some(Dialog::ScriptArm(0.1)));
    let screen = render(&app, 120, 40);
    assert!(screen.contains("The script arms the rig at 0.10 s") && screen.contains("y: arm"), "{screen}");
    let actions = input::handle_key(&mut app, key(KeyCode::Esc));
    assert!(actions.is_empty() && app.dialog.is_none(), "Esc closes, no e-stop: {actions:?}");
    assert!(app.status.as_deref().is_some_and(|s| s.contains("was not taken: Space arms")));
    app.ingest(&RecordMsg::Tick(tick_record(400, 0.0, 0.01, 0.0)));
    app.safety = SafetyState::Disarmed;
    app.ask_due_script_arm();
    assert_eq!(app.dialog, Some(Dialog::ScriptArm(0.4)));
    let actions = input::handle_key(&mut app, key(KeyCode::Char('y')));
    assert!(matches!(actions.as_slice(), [Action::Intent(Intent::Arm)]), "{actions:?}");
    // Already armed when a step comes due: nothing to ask.
    app.script_arms = [0.5].into();
    app.ingest(&RecordMsg::Tick(tick_record(500, 0.0, 0.01, 0.0)));
    app.safety = SafetyState::Armed;
    app.ask_due_script_arm();
    assert_eq!(app.dialog, None);
}

/// The same in a real terminal: `run --sim --script` with an arm at 0.5 s asks, stays
/// disarmed until `y`, and arms on it.
#[test]
fn a_scripts_arm_asks_in_tmux() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host("a_scripts_arm_asks_in_tmux", || {
        let dir = std::env::temp_dir().join(format!("cartlab-tmux-script-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let script = dir.join("arm.toml");
        std::fs::write(&script, "[[step]]\nat = 0.5\narm = true\n").expect("script");
        let (_rec, socket, _server) =
            console_in_tmux_with("scriptarm", "160", "48", &format!("--script {}", script.display()));
        let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "scriptarm", "-p"]);
        let header = || pane().lines().next().unwrap_or_default().to_string();
        assert!(wait_for_pane(&pane, "The script arms the rig at 0.50 s"), "no question:\n{}", pane());
        std::thread::sleep(Duration::from_millis(500));
        assert!(header().contains("DISARMED"), "armed without the operator:\n{}", pane());
        tmux(&["-L", &socket, "send-keys", "-t", "scriptarm", "y"]);
        assert!(wait_for_pane(&|| header(), " ARMED "), "y did not arm:\n{}", pane());
        // Armed, `q` asks first and `y` quits.
        tmux(&["-L", &socket, "send-keys", "-t", "scriptarm", "q"]);
        std::thread::sleep(Duration::from_millis(400));
        tmux(&["-L", &socket, "send-keys", "-t", "scriptarm", "y"]);
        assert!(wait_for_pane(&pane, "CARTLAB-EXITED-0"), "did not quit cleanly:\n{}", pane());
    });
}

/// Issue 26, in a real terminal: an arm with the cart outside the safe set is refused with the
/// way out and the loop runs on (a push sends the cart past x_max; `h` re-homes; Space arms);
/// the table does not wrap and the edit prompt names the key and its unit; `u` undoes the
/// applied edit of x_d; a profile whose x_max lies below the start is refused naming the key before
/// the console starts; review shows the controller at the cursor and `f` writes the window's
/// figure beside the recording.
#[test]
fn the_operators_truth_in_tmux() {
    // A real terminal in real time: judged against the host's own lateness in the same run
    // (on a late host a failed attempt runs again, up to four; common::realtime).
    common::realtime::judged_against_host("the_operators_truth_in_tmux", || {
        let (rec, socket, server) = console_in_tmux("truth", "160", "48");
        let pane = || tmux(&["-L", &socket, "capture-pane", "-t", "truth", "-p"]);
        let keys = |k: &[&str]| {
            let mut a = vec!["-L", socket.as_str(), "send-keys", "-t", "truth"];
            a.extend_from_slice(k);
            tmux(&a);
            std::thread::sleep(Duration::from_millis(400));
        };
        let header = || pane().lines().next().unwrap_or_default().to_string();
        assert!(wait_for_pane(&pane, "DISARMED"), "console did not start:\n{}", pane());
        // +20 N for 0.2 s sends the resting cart far past x_max: the arm is refused, with the way out.
        keys(&["p"]);
        std::thread::sleep(Duration::from_millis(1200));
        keys(&["Space"]);
        assert!(wait_for_pane(&pane, "move the cart back"), "no refusal with the way out:\n{}", pane());
        assert!(header().contains("DISARMED"), "armed outside the safe set:\n{}", pane());
        keys(&["h"]);
        assert!(wait_for_pane(&pane, "re-homed"), "no re-home:\n{}", pane());
        let arm = || {
            for _ in 0..3 {
                keys(&["Space"]);
                if wait_for_pane(&|| header(), " ARMED ") {
                    return true;
                }
            }
            false
        };
        assert!(arm(), "not armed after the re-home:\n{}", pane());
        // Up on the first row stays there (it used to wrap to a_max); Enter opens x_d's prompt in cm.
        keys(&["Up", "Up", "Enter"]);
        keys(&["1", ".", "5"]);
        assert!(wait_for_pane(&pane, "x_d [cm] = 1.5"), "the prompt does not name key and unit:\n{}", pane());
        assert!(pane().contains("0.015 m"), "the prompt shows the SI value:\n{}", pane());
        keys(&["Enter"]);
        assert!(wait_for_pane(&pane, "x_d 0.02 → 0.015 m"), "the edit was not applied:\n{}", pane());
        keys(&["u"]);
        assert!(wait_for_pane(&pane, "x_d 0.015 → 0.02 m"), "u did not undo it:\n{}", pane());
        keys(&["q"]);
        keys(&["y"]);
        assert!(wait_for_pane(&pane, "CARTLAB-EXITED-0"), "did not quit cleanly:\n{}", pane());
        drop(server);

        // A profile whose x_max is below the cart's start: refused at load, naming the key.
        let dir = rec.parent().expect("dir").to_path_buf();
        let bad = dir.join("below.toml");
        std::fs::write(
            &bad,
            cartlab::config::profile::DEFAULT_PROFILE_TOML.replacen("x_max = 0.01 ", "x_max = -0.01 ", 1),
        )
        .expect("profile");
        let (_r, socket, server) =
            console_in_tmux_with("badprofile", "160", "48", &format!("--profile {}", bad.display()));
        let pane_bad = || tmux(&["-L", &socket, "capture-pane", "-t", "badprofile", "-p"]);
        assert!(wait_for_pane(&pane_bad, "CARTLAB-EXITED-"), "no exit:\n{}", pane_bad());
        let text = pane_bad();
        assert!(text.contains("targets.x_max") && !text.contains("CARTLAB-EXITED-0"), "{text}");
        drop(server);

        // Review: the controller at the cursor, a tick step, and `f` writes the figure.
        let socket = format!("cartlab-review-{}", std::process::id());
        let cmd =
            format!("{} review {}; echo CARTLAB-EXITED-$?; sleep 120", env!("CARGO_BIN_EXE_cartlab"), rec.display());
        let turn = ONE_CONSOLE.lock().unwrap_or_else(|p| p.into_inner());
        tmux(&["-L", &socket, "new-session", "-d", "-s", "review", "-x", "160", "-y", "48", &cmd]);
        let _server = TmuxServer(socket.clone(), turn);
        let pane_review = || tmux(&["-L", &socket, "capture-pane", "-t", "review", "-p"]);
        assert!(wait_for_pane(&pane_review, "robust-cbf-clf-qp"), "no controller at the cursor:\n{}", pane_review());
        for k in ["Home", ".", "f"] {
            tmux(&["-L", &socket, "send-keys", "-t", "review", k]);
            std::thread::sleep(Duration::from_millis(400));
        }
        assert!(wait_for_pane(&pane_review, "figure written to"), "f wrote no figure:\n{}", pane_review());
        let figures: Vec<_> = std::fs::read_dir(&dir)
            .expect("dir")
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .filter(|n| n.contains("window-") && (n.ends_with(".png") || n.ends_with(".svg")))
            .collect();
        assert_eq!(figures.len(), 2, "a PNG and an SVG beside the recording: {figures:?}");
        tmux(&["-L", &socket, "send-keys", "-t", "review", "q"]);
        assert!(wait_for_pane(&pane_review, "CARTLAB-EXITED-0"), "review did not quit cleanly:\n{}", pane_review());
    });
}

/// Issue 26: the table does not wrap; the edit prompt names the key and its unit, shows what
/// it would set in SI and judges it as it is typed; `u` undoes the operator's last applied
/// edit (and a refused undo stays on the stack), `U` reverts every value to the profile.
#[test]
fn edits_name_their_unit_do_not_wrap_and_can_be_undone_or_reverted() {
    let mut app = live_app();
    app.selected = 0;
    input::handle_key(&mut app, key(KeyCode::Up));
    assert_eq!(app.selected, 0, "Up on the first row stays");
    app.selected = TABLE.len() - 1;
    input::handle_key(&mut app, key(KeyCode::Down));
    assert_eq!(app.selected, TABLE.len() - 1, "Down on the last row stays");

    app.selected = 1; // x_max
    input::handle_key(&mut app, key(KeyCode::Enter));
    input::handle_key(&mut app, key(KeyCode::Char('-')));
    let (prompt, ok) = app.edit_prompt().expect("editing");
    assert!(!ok && prompt.starts_with("x_max [cm] = -▏") && prompt.contains("not a number yet"), "{prompt}");
    input::handle_key(&mut app, key(KeyCode::Backspace));
    for c in "1.2".chars() {
        input::handle_key(&mut app, key(KeyCode::Char(c)));
    }
    let (prompt, ok) = app.edit_prompt().expect("editing");
    assert!(ok && prompt.contains("x_max [cm] = 1.2▏") && prompt.contains("→ 0.012 m"), "{prompt}");
    assert!(render(&app, 120, 40).contains("x_max [cm] = 1.2▏"), "the prompt is on screen");
    let sent = input::handle_key(&mut app, key(KeyCode::Enter));
    assert_eq!(sent, vec![Action::Intent(Intent::Set(Param::XMax, 0.012))]);
    // A value the settings refuse is judged before it is sent.
    app.selected = TABLE.iter().position(|p| *p == Param::Epsilon).expect("epsilon");
    input::handle_key(&mut app, key(KeyCode::Enter));
    input::handle_key(&mut app, key(KeyCode::Char('0')));
    let (prompt, ok) = app.edit_prompt().expect("editing");
    assert!(!ok && prompt.contains('✗'), "{prompt}");
    input::handle_key(&mut app, key(KeyCode::Esc));

    // The edit comes back applied: `u` puts x_max back to 1 cm.
    let back = |app: &mut App, intent: &str, x_max: f64, taken: bool| {
        let mut p = applied(0.5, intent, x_max, 0.75);
        p.applied = taken;
        app.ingest(&RecordMsg::Param(p));
    };
    back(&mut app, "set x_max = 0.012", 0.012, true);
    let undo = input::handle_key(&mut app, key(KeyCode::Char('u')));
    assert_eq!(undo, vec![Action::Intent(Intent::SetMany(Edits::default().with(Param::XMax, 0.01)))]);
    back(&mut app, "set {x_max = 0.01}", 0.012, false);
    assert_eq!(app.undo.len(), 1, "a refused undo stays on the stack");
    let again = input::handle_key(&mut app, key(KeyCode::Char('u')));
    assert_eq!(again, undo);
    back(&mut app, "set {x_max = 0.01}", 0.01, true);
    assert!(app.undo.is_empty() && app.pending_undo.is_none());
    input::handle_key(&mut app, key(KeyCode::Char('u')));
    assert_eq!(app.status.as_deref(), Some("nothing to undo"));

    // `U`: every value back to the profile's, in one edit.
    back(&mut app, "set {x_max = 0.015, delta1_max = 5}", 0.015, true);
    let revert = input::handle_key(&mut app, key(KeyCode::Char('U')));
    let Some(Action::Intent(Intent::SetMany(edits))) = revert.first().cloned() else { panic!("{revert:?}") };
    let set: Vec<(Param, f64)> = edits.iter().collect();
    assert!(set.contains(&(Param::XMax, 0.01)) && set.contains(&(Param::Delta1Max, 4.0)), "{set:?}");
}

/// Issue 26: review says what was so at the cursor — the controller in charge there (the
/// header), the QP's status, its solve time and v1 — steps one recorded tick with `,` `.`,
/// and `f` writes the visible window as a PNG and an SVG beside the recording.
#[test]
fn review_at_the_cursor_shows_that_ticks_controller_and_qp_and_f_writes_a_figure() {
    let dir = std::env::temp_dir().join(format!("cartlab-review-cursor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let script = dir.join("s.toml");
    std::fs::write(&script, "[[step]]\nat = 0.0\narm = true\n[[step]]\nat = 1.0\ncontroller = \"cbf-clf-qp\"\n")
        .expect("script");
    let rec = dir.join("run.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_cartlab"))
        .args(["run", "--sim", "--case", "2", "--headless", "--lock-step", "--duration", "2", "--script"])
        .arg(&script)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut app = cartlab::tui::review_app(&rec).expect("review");
    app.set_cursor_s(0.5);
    let screen = render(&app, 160, 48);
    let header = screen.lines().next().unwrap_or_default();
    assert!(header.contains("robust-cbf-clf-qp"), "the controller at 0.5 s: {header}");
    assert!(screen.contains("QP solved") && !screen.contains("solve —"), "{screen}");
    assert!(!screen.contains("v1 —"), "v1 at the cursor: {screen}");
    app.set_cursor_s(1.5);
    let header = render(&app, 160, 48).lines().next().unwrap_or_default().to_string();
    assert!(header.contains(" cbf-clf-qp") && !header.contains("robust"), "the controller at 1.5 s: {header}");
    input::handle_key(&mut app, key(KeyCode::Char('.')));
    assert!((app.cursor_s() - 1.501).abs() < 1e-9, "one tick on: {}", app.cursor_s());
    input::handle_key(&mut app, key(KeyCode::Char(',')));
    input::handle_key(&mut app, key(KeyCode::Char(',')));
    assert!((app.cursor_s() - 1.499).abs() < 1e-9, "two ticks back: {}", app.cursor_s());
    assert_eq!(input::handle_key(&mut app, key(KeyCode::Char('f'))), vec![Action::FigureWindow]);
    let (png, svg) = cartlab::tui::figure_window(&app, &rec).expect("figure");
    let png_bytes = std::fs::read(&png).expect("png written");
    assert_eq!(&png_bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", png.display());
    let svg_text = std::fs::read_to_string(&svg).expect("svg written");
    assert!(svg_text.contains("<svg") && svg_text.contains("x_max"), "{}", svg.display());
    let _ = std::fs::remove_dir_all(&dir);
}
