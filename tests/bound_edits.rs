//! Δ bounds edited while the cart moves (issue 27): frozen while an excitation runs (its
//! amplitude was judged against them), and narrowed below the profile's while armed only when
//! the operator confirms (`y` in the console) or the script says `force = true` — on the real
//! engine in lock-step and on the console's key handling.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use cartlab::config::Profile;
use cartlab::engine::{Intent, LoopMode, Param, RunSummary, Script};
use cartlab::experiment::identify::EXCITE_SCRIPT_TOML;
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};
use cartlab::tui::app::{Action, App, Dialog, Header, Mode, TABLE};
use cartlab::tui::input;
use cartlab::vocab::SafetyState;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

fn session(case: usize, script: &str, duration_s: f64) -> RunSummary {
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("s.toml"), script).expect("script"),
        ..SessionConfig::new(Rig::sim_case(case).expect("rig"), Profile::embedded_default().expect("profile"), 1000.0)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session").0
}

fn messages(s: &RunSummary) -> Vec<String> {
    s.events.iter().map(|e| e.message.clone()).collect()
}

#[test]
fn bounds_narrowed_mid_excitation_are_refused_and_the_excitation_holds_x_max() {
    // The finding: `set = {delta1_max = 0, delta2_max = 0}` during a maximal excitation on
    // case 3 was applied, and the cart crossed (10.086 mm). Forced or not, it is refused now.
    for force in ["", "force = true\n"] {
        let script = EXCITE_SCRIPT_TOML.replace("duration_s = 60.0", "duration_s = 8.0")
            + &format!("\n[[step]]\nat = 2.0\nset = {{ delta1_max = 0.0, delta2_max = 0.0 }}\n{force}");
        let s = session(3, &script, 10.0);
        let m = messages(&s);
        assert_eq!(s.intents_refused, 1, "{force:?}: {m:?}");
        assert!(m.iter().any(|e| e.contains("an excitation is running")), "{m:?}");
        assert_eq!(s.violations, 0, "{force:?}: the bounds held, so x_max held: {m:?}");
    }
}

#[test]
fn narrowing_the_bounds_while_armed_needs_force_and_widening_does_not() {
    let script = "[[step]]\nat = 0.0\narm = true\n\
        [[step]]\nat = 0.5\nset = { delta1_max = 0.0, delta2_max = 0.0 }\n\
        [[step]]\nat = 0.6\nset = { delta1_max = 5.0 }\n\
        [[step]]\nat = 0.7\nset = { delta1_max = 4.5 }\n\
        [[step]]\nat = 1.0\nset = { delta1_max = 1.0 }\nforce = true\n";
    let s = session(1, script, 1.5);
    let m = messages(&s);
    // 0.5 s: refused with the bounds it would leave and the way to confirm it.
    let refusal = m.iter().find(|e| e.contains("narrows the bounds")).expect("the narrowing refused");
    assert!(refusal.contains("Δ1max 4 → 0 m/s²") && refusal.contains("force = true"), "{refusal}");
    // 0.6 s wider, 0.7 s back towards the profile but not below it: both plain edits; 1.0 s
    // below it, forced: applied, with the warning the narrower bounds carry.
    assert_eq!(s.intents_refused, 1, "{m:?}");
    assert!(m.iter().any(|e| e.contains("delta1_max 4 → 5")), "{m:?}");
    assert!(m.iter().any(|e| e.contains("delta1_max 5 → 4.5")), "{m:?}");
    assert!(m.iter().any(|e| e.contains("delta1_max 4.5 → 1") && e.contains("narrower uncertainty")), "{m:?}");

    // Disarmed, narrowing needs nothing: the operator arms on the bounds they set.
    let disarmed = session(1, "[[step]]\nat = 0.2\nset = { delta2_max = 0.1 }\n", 0.5);
    assert_eq!(disarmed.intents_refused, 0, "{:?}", messages(&disarmed));
}

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

#[test]
fn the_console_asks_before_narrowing_the_bounds_while_armed() {
    let p = Profile::embedded_default().expect("profile");
    let header = Header { backend: "sim".into(), rate_hz: 1000.0, recording: None, recording_bytes: 0 };
    let mut app = App::new(Mode::Live, header, p.settings.clone(), p.x_max, 1000);
    app.selected = TABLE.iter().position(|&q| q == Param::Delta1Max).expect("in the table");
    let type_value = |app: &mut App, text: &str| {
        assert!(input::handle_key(app, key(KeyCode::Enter)).is_empty());
        for c in text.chars() {
            input::handle_key(app, key(KeyCode::Char(c)));
        }
        input::handle_key(app, key(KeyCode::Enter))
    };
    // Disarmed: sent as it is.
    assert_eq!(type_value(&mut app, "1"), vec![Action::Intent(Intent::Set(Param::Delta1Max, 1.0))]);
    // Armed: the dialog, with the engine's reason; any key but y keeps the bounds.
    app.safety = SafetyState::Armed;
    assert!(type_value(&mut app, "1").is_empty());
    let Some(Dialog::ConfirmNarrow(_, why)) = app.dialog.clone() else { panic!("asks") };
    assert!(why.contains("Δ1max 4 → 1 m/s²"), "{why}");
    assert!(input::dialog_open(&app));
    assert!(input::handle_key(&mut app, key(KeyCode::Char('n'))).is_empty());
    assert!(app.dialog.is_none() && app.status.as_deref().unwrap_or("").contains("kept the Δ bounds"));
    // y sends it confirmed.
    type_value(&mut app, "1");
    match input::handle_key(&mut app, key(KeyCode::Char('y'))).as_slice() {
        [Action::Intent(Intent::SetForced(edits))] => {
            assert_eq!(edits.iter().collect::<Vec<_>>(), vec![(Param::Delta1Max, 1.0)]);
        }
        other => panic!("expected a confirmed edit, got {other:?}"),
    }
    // Widening, armed: no question.
    assert_eq!(type_value(&mut app, "6"), vec![Action::Intent(Intent::Set(Param::Delta1Max, 6.0))]);
    // The nudge that narrows asks too; Esc closes the dialog and never e-stops.
    assert!(input::handle_key(&mut app, key(KeyCode::Left)).is_empty());
    assert!(matches!(app.dialog, Some(Dialog::ConfirmNarrow(..))));
    assert!(input::handle_key(&mut app, key(KeyCode::Esc)).is_empty());
    assert!(app.dialog.is_none());
}
