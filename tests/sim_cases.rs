//! The six shipped simulated cases as an operator meets them: the cart sits disarmed while
//! the case's disturbances run (an operator presses Space after looking at the screen, not
//! at t = 0), stays well inside the software travel limit for the first 10 s — resting
//! under stiction where nothing moves it, not drifting off a shaken table — and can be
//! armed at 7 s without a travel-limit trip.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::Instant;

use cartlab::backend::{Actuator, Backend, Command, GroundTruth, SampleSource};
use cartlab::clock::ManualClock;
use cartlab::config::Profile;
use cartlab::engine::{EngineOptions, LoopMode, Script};
use cartlab::rig::Rig;
use cartlab::session::sim_engine;
use cartlab::sim::SimBackend;
use cartlab::vocab::{ChannelTap, EventKind, RecordMsg, SafetyState};

const RATE_HZ: f64 = 1000.0;

/// What a disarmed cart 1 did over `seconds` of lock-step simulation.
struct Disarmed {
    /// Largest |x1| on the plant's substeps (the peak) and at the ticks [m].
    max_abs_x1_m: f64,
    /// Mean true ẋ1 over the last second [m/s].
    mean_v1_last_s: f64,
    /// Largest |x| of any cart at the ticks [m].
    max_abs_any_m: f64,
}

fn disarmed(case: usize, seconds: f64) -> Disarmed {
    let rig = Rig::sim_case(case).expect("case");
    let mut sim = SimBackend::new(&rig, RATE_HZ, "SIM disarmed").expect("sim");
    sim.start().expect("start");
    let ticks = (seconds * RATE_HZ).round() as usize;
    let mut out = Disarmed { max_abs_x1_m: 0.0, mean_v1_last_s: 0.0, max_abs_any_m: 0.0 };
    for k in 0..ticks {
        let s = sim.recv(Instant::now()).expect("recv").expect("a sample");
        // What the engine sends while disarmed: an unarmed zero command.
        sim.send(&Command::zero(s.seq)).expect("send");
        let t = sim.truth();
        let n = usize::from(t.carts);
        out.max_abs_x1_m = out.max_abs_x1_m.max(t.x_m[0].abs()).max(t.x1_peak_m);
        out.max_abs_any_m = t.x_m[..n].iter().fold(out.max_abs_any_m, |m, x| m.max(x.abs()));
        if k + RATE_HZ as usize >= ticks {
            out.mean_v1_last_s += t.v_m_s[0] / RATE_HZ;
        }
    }
    out
}

#[test]
fn a_disarmed_cart_stays_well_inside_the_travel_limit_for_ten_seconds_in_every_case() {
    let mut failures = Vec::new();
    for case in 1..=6 {
        let x_hard = Rig::sim_case(case).expect("case").x_hard_m;
        let d = disarmed(case, 10.0);
        println!(
            "case {case}: max |x1| {:.2} mm, any cart {:.2} mm, mean ẋ1 over the last second {:+.3} mm/s",
            d.max_abs_x1_m * 1e3,
            d.max_abs_any_m * 1e3,
            d.mean_v1_last_s * 1e3
        );
        // Well inside: three quarters of the limit leaves the operator room to arm.
        if d.max_abs_x1_m >= 0.75 * x_hard {
            failures.push(format!(
                "case {case}: |x1| reached {:.2} mm of ±{:.0} mm",
                d.max_abs_x1_m * 1e3,
                x_hard * 1e3
            ));
        }
        if d.max_abs_any_m >= 0.75 * x_hard {
            failures.push(format!("case {case}: a cart reached {:.2} mm", d.max_abs_any_m * 1e3));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn stiction_holds_a_disarmed_cart_where_nothing_moves_it_and_none_drifts_on_the_shaken_table() {
    // Cases 1, 2, 4: nothing acts on the carts, which stay exactly at rest.
    for case in [1, 2, 4] {
        let d = disarmed(case, 2.0);
        assert_eq!((d.max_abs_any_m, d.mean_v1_last_s), (0.0, 0.0), "case {case}");
    }
    // Cases 3, 5: no static friction holds a 2.77 kg cart against a 2 m/s² table (that takes
    // ≈ 5.5 N); it slides to and fro under the table but does not drift off: its velocity
    // over the last of the ten seconds averages to nearly nothing (the table it sat on drifted
    // at 0.11 m/s in the case files before their shaking was given zero mean velocity).
    for case in [3, 5] {
        let d = disarmed(case, 10.0);
        assert!(d.mean_v1_last_s.abs() < 5e-3, "case {case}: drifting at {:.2} mm/s", d.mean_v1_last_s * 1e3);
        assert!(d.max_abs_x1_m < Rig::sim_case(case).expect("case").x_hard_m, "case {case}");
    }
}

/// Every case can be armed from 7 s: the operator presses arm every 0.1 s until it is taken.
/// Where the shaken disarmed cart is outside the safe set at that moment (cases 3 and 5 swing
/// past x_max) the arm is refused with the reason; it is taken within half a second.
#[test]
fn every_case_can_be_armed_at_seven_seconds() {
    let profile = Profile::embedded_default().expect("profile");
    let script: String = (0..30).map(|k| format!("[[step]]\nat = {:.1}\narm = true\n", 7.0 + 0.1 * k as f64)).collect();
    let script = script.as_str();
    std::thread::scope(|scope| {
        let runs: Vec<_> = (1..=6)
            .map(|case| {
                let profile = &profile;
                scope.spawn(move || {
                    let rig = Rig::sim_case(case).expect("case");
                    let opts = EngineOptions {
                        rate_hz: RATE_HZ,
                        mode: LoopMode::LockStep,
                        duration_s: Some(10.0),
                        script: Script::parse(Path::new("arm-at-7.toml"), script).expect("script"),
                        realtime_priority: false,
                    };
                    let (mut engine, _h) =
                        sim_engine(&rig, profile, opts, Box::new(ManualClock::default())).expect("engine");
                    let (tap, rx, _) = ChannelTap::new(1 << 15);
                    engine.add_tap(Box::new(tap));
                    let summary = engine.run().expect("runs");
                    (case, summary, rx.try_iter().collect::<Vec<_>>())
                })
            })
            .collect();
        for run in runs {
            let (case, summary, msgs) = run.join().expect("no panic");
            let trips: Vec<_> = summary.events.iter().filter(|e| e.kind == EventKind::TravelLimit).collect();
            assert!(trips.is_empty(), "case {case}: {trips:?}");
            let ticks: Vec<_> =
                msgs.iter().filter_map(|m| if let RecordMsg::Tick(t) = m { Some(*t) } else { None }).collect();
            let arms: Vec<_> = msgs
                .iter()
                .filter_map(|m| match m {
                    RecordMsg::Param(p) if p.intent == "arm" => Some(p.clone()),
                    _ => None,
                })
                .collect();
            let arm = arms.iter().find(|p| p.applied).expect("an arm is taken");
            assert!(arm.t_s < 7.5, "case {case}: taken only at {} s", arm.t_s);
            for refused in arms.iter().take_while(|p| !p.applied) {
                let x1 = ticks[refused.tick as usize - 1].x_m[0];
                let why = refused.reason.as_deref().unwrap_or_default();
                assert!(x1 > 0.01 && why.contains("> x_max = 10.00 mm"), "case {case}: x1 {x1}: {why}");
            }
            let armed_at = arm.t_s;
            assert!(ticks.iter().filter(|t| t.t_s < armed_at).all(|t| t.safety == SafetyState::Disarmed && t.dac == 0));
            let after: Vec<_> = ticks.iter().filter(|t| t.t_s >= armed_at).collect();
            assert!(after.iter().all(|t| t.safety == SafetyState::Armed), "case {case}: still armed at the end");
            assert!(after.iter().any(|t| t.dac != 0), "case {case}: driven once armed");
            // The truth's peak over each hold is never below its end point.
            assert!(ticks.iter().all(|t| t.truth.is_some_and(|tr| tr.x1_peak_m >= tr.x_m[0])), "case {case}");
        }
    });
}
