//! Review's residual scatter (`s`, spec §10): the residuals of a recorded session under its
//! own nominal model carry the plant's true Δ2 as their slope against μ, the scatter draws
//! them with the bounds in force and counts the points outside, and a recording that cannot
//! give residuals says why.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;

use cartlab::experiment::identify::EXCITE_SCRIPT_TOML;
use cartlab::record::RecordingFile;
use cartlab::tui::review::Reviewer;
use cartlab::tui::view::scatter::stats;
use cartlab::tui::{input, view};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

fn record(name: &str, case: usize, script: &str, duration_s: f64) -> PathBuf {
    common::record_lock_step("scatter", name, case, script, duration_s)
}

fn render(app: &cartlab::tui::app::App) -> String {
    let mut t = Terminal::new(TestBackend::new(160, 44)).expect("terminal");
    t.draw(|f| view::draw(f, app)).expect("draw");
    let buf = t.backend().buffer().clone();
    (0..buf.area.height)
        .map(|y| (0..buf.area.width).map(|x| buf[(x, y)].symbol().to_string()).collect::<String>() + "\n")
        .collect()
}

fn press(app: &mut cartlab::tui::app::App, c: char) {
    input::handle_key(app, KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE));
}

#[test]
fn the_scatter_shows_the_residuals_against_the_bounds_in_force() {
    // Case 2: cart 1 carries 2 kg, the model says 0.77 kg — r = Δ2·μ + Δ1 with
    // Δ2 = 0.77/2.77 − 1 = −0.722 and Δ1 only the friction (spec §7).
    let path = record("case2", 2, &EXCITE_SCRIPT_TOML.replace("duration_s = 60.0", "duration_s = 10.0"), 11.5);
    let file = RecordingFile::open(&path).expect("open");
    let index = file.index().expect("index");
    let (mut reviewer, mut app) = Reviewer::open(&index, &path).expect("review");
    // `s` asks for the scatter; the reviewer computes the loaded span's residuals (here the
    // whole 11.5 s) before the next draw.
    assert!(!render(&app).contains("residual r"));
    press(&mut app, 's');
    reviewer.refresh(&mut app).expect("refresh");
    let res = app.review.as_ref().expect("a review").residuals.clone().expect("residuals");
    assert!(res.t_s.len() > 9000, "{} ticks", res.t_s.len());
    let n = res.mu.len() as f64;
    let (mu_mean, r_mean) = (res.mu.iter().sum::<f64>() / n, res.r.iter().sum::<f64>() / n);
    let cov: f64 = res.mu.iter().zip(&res.r).map(|(m, r)| (m - mu_mean) * (r - r_mean)).sum();
    let var: f64 = res.mu.iter().map(|m| (m - mu_mean).powi(2)).sum();
    let slope = cov / var;
    let delta2 = 0.77 / 2.77 - 1.0;
    assert!((slope - delta2).abs() < 0.05, "slope {slope} against the true Δ2 {delta2}");

    // `s` swaps the time plots for the scatter, with the shipped bounds at the cursor.
    assert!(app.review.as_ref().is_some_and(|r| r.scatter));
    app.set_cursor_s(6.0);
    reviewer.refresh(&mut app).expect("refresh");
    let screen = render(&app);
    assert!(screen.contains("residual r = ÿ − μ"), "{screen}");
    assert!(screen.contains("Δ1max 4.000, Δ2 ∈ [-0.75, 0.75]"), "{screen}");
    let (t0, t1) = view::time_window(&app);
    let s = stats(&res, t0, t1, (4.0, -0.75, 0.75)).expect("points in the window");
    let share = 100.0 * (s.points - s.outside) as f64 / s.points as f64;
    assert!(screen.contains(&format!("{share:.1} % inside ({} outside)", s.outside)), "{screen}");
    // The shipped bounds hold Δ2 = −0.72 with Δ1 = friction: every point inside, with margin.
    assert_eq!(s.outside, 0);
    assert!(s.least_margin > 0.5 && s.median_margin > s.least_margin, "{s:?}");
    // Narrower bounds than the plant needs put points outside, and the scatter says so.
    let tight = stats(&res, t0, t1, (0.05, -0.3, 0.3)).expect("points");
    assert!(tight.outside > tight.points / 10 && tight.least_margin < 0.0, "{tight:?}");
    press(&mut app, 's');
    assert!(render(&app).contains("x [cm]"), "back to the time plots");

    // A session never armed has no residuals: the key says why instead.
    let idle = record("idle", 1, "", 1.0);
    let file = RecordingFile::open(&idle).expect("open");
    let index = file.index().expect("index");
    let (mut reviewer, mut app) = Reviewer::open(&index, &idle).expect("review");
    press(&mut app, 's');
    reviewer.refresh(&mut app).expect("refresh");
    assert!(app.review.as_ref().is_some_and(|r| !r.scatter));
    assert!(app.status.as_deref().is_some_and(|s| s.starts_with("no residual scatter:")), "{:?}", app.status);
}
