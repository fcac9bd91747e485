//! The robust guarantee under the input limits (spec §9.7), attacked at the corners of the
//! bounds. The plant here is the one the bounds describe, played by an adversary:
//! `ÿ = (1 + Δ2(t)) (u/m̃ − (c̃/m̃) ẏ) + Δ1(t)`, `Δ2 ∈ [Δ2min, Δ2max]`, `|Δ1| ≤ Δ1max`, both
//! chosen on every 10 µs substep (the worst vertex for the limit, the worst for the travel,
//! switching every hold, at random, or held at a corner). The controller sees it through the
//! real encoder quantisation, the real velocity estimator, the DAC's rounding and the rig's
//! command delay. Every run must stay at or below `x_max` on every substep, never solve an
//! infeasible QP, never see its enclosure contradicted (the plant is inside the bounds, so
//! an enclosure that is one is never wrong), and keep the cart inside the travel limit.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use cartlab::config::Profile;
use cartlab::control::CartController;
use cartlab::estimator::Estimator;
use cartlab::rig::Rig;
use cartlab::session::profile_on_rig;
use common::Rng;

const M_NOM: f64 = 0.77;
const C_NOM: f64 = 2.1;
const X_HARD: f64 = 0.03;

/// How the adversary picks Δ at each substep.
#[derive(Debug, Clone, Copy)]
enum Adversary {
    /// Δ1 = +Δ1max and the Δ2 end that accelerates the cart towards `x_max` most.
    Toward,
    /// Δ1 = −Δ1max and the Δ2 end that drags the cart away most.
    Away,
    /// `Toward` and `Away` exchanged at every hold.
    SwitchEveryHold,
    /// A vertex drawn per hold.
    RandomPerHold(u64),
    /// A vertex drawn per substep.
    RandomPerSubstep(u64),
    /// A steady force at the bound: constant Δ1 and Δ2.
    Steady { d1: f64, d2: f64 },
}

#[derive(Debug)]
struct Outcome {
    max_y: f64,
    min_y: f64,
    infeasible: usize,
    contradictions: u64,
    /// Mean position over the last second.
    mean_last_s: f64,
}

struct Setup {
    rate_hz: f64,
    delay: u32,
    x_d: f64,
    y0: f64,
    duration_s: f64,
}

fn profile(rate_hz: f64, delay: u32) -> (Profile, Rig) {
    let mut rig = Rig::sim_case(1).expect("case 1");
    rig.sim.as_mut().expect("sim").compute_delay_ticks = delay;
    let p = profile_on_rig(&rig, &Profile::embedded_default().expect("profile"), rate_hz);
    (p, rig)
}

fn run(setup: &Setup, adversary: Adversary, mut edit: impl FnMut(f64, f64, &mut CartController)) -> Outcome {
    let (mut p, rig) = profile(setup.rate_hz, setup.delay);
    p.settings.y_d[0] = setup.x_d;
    let bounds = p.settings.uncertainty;
    let (d1max, d2min, d2max) = (bounds.delta1_max, bounds.delta2_min, bounds.delta2_max);
    let mut ctl = p.controller().expect("builds");
    let mut est = Estimator::new(rig.conv, rig.velocity_cutoff_hz);
    let t = 1.0 / setup.rate_hz;
    let n_sub = ((t / 1e-5).round() as usize).max(10);
    let h = t / n_sub as f64;
    let a = C_NOM / M_NOM;
    let (mut y, mut v) = (setup.y0, 0.0f64);
    // Forces queued for the delay: the one acting now first.
    let mut queue = vec![0.0f64; setup.delay as usize];
    let mut rng = match adversary {
        Adversary::RandomPerHold(s) | Adversary::RandomPerSubstep(s) => Rng::new(s),
        _ => Rng::new(0),
    };
    let mut out = Outcome { max_y: f64::MIN, min_y: f64::MAX, infeasible: 0, contradictions: 0, mean_last_s: 0.0 };
    let ticks = (setup.duration_s * setup.rate_hz).round() as usize;
    let last_s = (setup.rate_hz as usize).min(ticks);
    let mut vertex = (d1max, d2max);
    for k in 0..ticks {
        let tk = k as f64 * t;
        let counts = rig.conv.m_to_counts(0, y);
        let e = est.update(&[counts], if k == 0 { 0.0 } else { t });
        edit(tk, y, &mut ctl);
        let r = ctl.step(&[e.x_m[0], e.v_m_s[0]], t);
        out.infeasible += usize::from(r.fallback);
        let dac = rig.conv.force_to_dac_toward(r.u[0], r.round_toward[0]);
        let sent = rig.conv.dac_to_force(dac);
        ctl.commanded(sent);
        // The command acts `delay` ticks later, held for one period.
        queue.push(sent);
        let u = queue.remove(0);
        match adversary {
            Adversary::SwitchEveryHold => {
                vertex = if k % 2 == 0 { (d1max, d2max) } else { (-d1max, d2min) };
            }
            Adversary::RandomPerHold(_) => {
                vertex = (rng.uniform(-d1max, d1max), if rng.below(2) == 0 { d2min } else { d2max });
            }
            _ => {}
        }
        for _ in 0..n_sub {
            let mu_t = |v: f64| u / M_NOM - a * v;
            let (d1, d2) = match adversary {
                Adversary::Toward => (d1max, if mu_t(v) >= 0.0 { d2max } else { d2min }),
                Adversary::Away => (-d1max, if mu_t(v) >= 0.0 { d2min } else { d2max }),
                Adversary::SwitchEveryHold => {
                    // The hold's vertex, its Δ2 end taken where it hurts most in that direction.
                    let toward = vertex.0 > 0.0;
                    let push = mu_t(v) >= 0.0;
                    (vertex.0, if toward == push { d2max } else { d2min })
                }
                Adversary::RandomPerHold(_) => vertex,
                Adversary::RandomPerSubstep(_) => {
                    (rng.uniform(-d1max, d1max), if rng.below(2) == 0 { d2min } else { d2max })
                }
                Adversary::Steady { d1, d2 } => (d1, d2),
            };
            let f = |v: f64| (1.0 + d2) * mu_t(v) + d1;
            // RK4 on (y, v) with Δ held over the substep.
            let (k1y, k1v) = (v, f(v));
            let (k2y, k2v) = (v + 0.5 * h * k1v, f(v + 0.5 * h * k1v));
            let (k3y, k3v) = (v + 0.5 * h * k2v, f(v + 0.5 * h * k2v));
            let (k4y, k4v) = (v + h * k3v, f(v + h * k3v));
            y += h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            out.max_y = out.max_y.max(y);
            out.min_y = out.min_y.min(y);
        }
        if k + last_s >= ticks {
            out.mean_last_s += y / last_s as f64;
        }
    }
    out.contradictions = ctl.history().observer.contradictions;
    out
}

fn no_edits(_: f64, _: f64, _: &mut CartController) {}

/// Every run of the matrix: rates, delays, adversaries, starts.
fn adversaries() -> Vec<Adversary> {
    let (p, _) = profile(100.0, 0);
    let b = p.settings.uncertainty;
    vec![
        Adversary::Toward,
        Adversary::Away,
        Adversary::SwitchEveryHold,
        Adversary::RandomPerHold(11),
        Adversary::RandomPerSubstep(12),
        Adversary::Steady { d1: b.delta1_max, d2: b.delta2_min },
        Adversary::Steady { d1: b.delta1_max, d2: b.delta2_max },
        Adversary::Steady { d1: -b.delta1_max, d2: b.delta2_min },
        Adversary::Steady { d1: -b.delta1_max, d2: b.delta2_max },
    ]
}

/// The safety claim of spec §9.7, on one run: never above `x_max` on a substep, no infeasible
/// tick, no contradicted enclosure. Returns the outcome for the caller's own checks.
fn check_safe(setup: &Setup, adv: Adversary, x_max: f64) -> Outcome {
    let o = run(setup, adv, no_edits);
    let tag = format!("{} Hz, d = {}, from {} mm, {adv:?}", setup.rate_hz, setup.delay, setup.y0 * 1e3);
    assert!(o.max_y <= x_max + 1e-9, "{tag}: x1 reached {:.4} mm above x_max {:.1} mm", o.max_y * 1e3, x_max * 1e3);
    assert_eq!(o.infeasible, 0, "{tag}: infeasible ticks ({o:?})");
    assert_eq!(o.contradictions, 0, "{tag}: the enclosure was contradicted by a plant inside the bounds ({o:?})");
    o
}

/// [`check_safe`], and the cart kept inside the travel limit (no travel-limit disarm).
fn check_held(setup: &Setup, adv: Adversary, x_max: f64) {
    let o = check_safe(setup, adv, x_max);
    let tag = format!("{} Hz, d = {}, from {} mm, {adv:?}", setup.rate_hz, setup.delay, setup.y0 * 1e3);
    assert!(o.min_y > -X_HARD, "{tag}: dragged to the travel limit ({:.2} mm)", o.min_y * 1e3);
}

#[test]
fn every_corner_of_the_bounds_stays_below_x_max_at_100_hz() {
    for delay in [0, 1] {
        for y0 in [0.0, -0.025] {
            let setup = Setup { rate_hz: 100.0, delay, x_d: 0.02, y0, duration_s: 4.0 };
            for adv in adversaries() {
                check_safe(&setup, adv, 0.01);
            }
        }
    }
}

#[test]
fn every_corner_of_the_bounds_is_held_inside_the_travel_at_1_khz_and_at_100_hz_without_delay() {
    for (rate, delay) in [(1000.0, 0), (1000.0, 1), (100.0, 0)] {
        let setup = Setup { rate_hz: rate, delay, x_d: 0.02, y0: -0.02, duration_s: 2.0 };
        for adv in adversaries() {
            check_held(&setup, adv, 0.01);
        }
    }
}

#[test]
fn the_carts_weights_can_make_are_held_at_100_hz_with_a_one_tick_delay() {
    // Δ2 from the nominal cart to fully loaded (Δ2 ∈ [Δ2min, 0]: added weights), pushed and
    // pulled at Δ1max, or switched between those every hold. (The symmetric interval also covers
    // carts lighter than the empty one; at 100 Hz with d = 1 those are kept safe but not held:
    // see the closing note of issue 21 and spec §9.6.)
    let (p, _) = profile(100.0, 1);
    let b = p.settings.uncertainty;
    let setup = Setup { rate_hz: 100.0, delay: 1, x_d: 0.02, y0: 0.0, duration_s: 4.0 };
    for d2 in [b.delta2_min, 0.5 * b.delta2_min, 0.0] {
        for d1 in [b.delta1_max, -b.delta1_max, 0.0] {
            if (d1, d2) == (-b.delta1_max, b.delta2_min) {
                continue;
            }
            check_held(&setup, Adversary::Steady { d1, d2 }, 0.01);
        }
    }
    // The corner itself, the fully loaded cart under the steady pull the bounds allow: the stop
    // row admits the push that holds it (Δ1max/(1 + Δ2min) = 16 m/s²) only 33 mm or more from
    // x_max (spec §9.7's hold gap), so the cart rests about 23 mm below 0; the first drift there
    // overshoots by some 9 mm. Safe, and at rest inside the travel.
    let o = check_safe(&setup, Adversary::Steady { d1: -b.delta1_max, d2: b.delta2_min }, 0.01);
    assert!(o.mean_last_s > -X_HARD + 0.005, "rests inside the travel: {:.2} mm", o.mean_last_s * 1e3);
}

#[test]
fn the_fastest_approach_the_profile_allows_towards_a_target_far_beyond_x_max_stops_in_time() {
    // x_d at the travel limit, from the far end: the CLF pushes as hard as the rows allow, and
    // the worst plant pushes with it.
    for (rate, delay) in [(100.0, 1), (100.0, 0), (1000.0, 1)] {
        let setup = Setup { rate_hz: rate, delay, x_d: 0.029, y0: -0.029, duration_s: 2.0 };
        check_safe(&setup, Adversary::Toward, 0.01);
        check_safe(&setup, Adversary::SwitchEveryHold, 0.01);
    }
}

// ------------------------------------------------------------------ the brute-force invariance

#[test]
fn from_the_edge_of_the_stop_set_every_vertex_plant_leaves_the_next_qp_feasible() {
    // spec §9.7's induction, by brute force: a cart moving towards x_max at speeds from 0 to
    // 0.8 m/s, placed (by bisection on its position) where full braking is only just admissible
    // — on the boundary of what the controller certifies — then every vertex plant for the next
    // holds (each Δ1, Δ2 end held, and the worst vertex switching every hold), at 100 Hz and
    // 1 kHz, d = 0 and 1: the QP is feasible at every following sample and the cart never passes
    // x_max.
    for (rate, delay) in [(100.0, 0), (100.0, 1), (1000.0, 1)] {
        let (p, rig) = profile(rate, delay);
        let t = 1.0 / rate;
        let b = p.settings.uncertainty;
        let vertices = [
            (b.delta1_max, b.delta2_min),
            (b.delta1_max, b.delta2_max),
            (-b.delta1_max, b.delta2_min),
            (-b.delta1_max, b.delta2_max),
        ];
        for v0 in [0.0, 0.05, 0.2, 0.4, 0.8] {
            // The controller after three samples of steady motion at v0 ending at y, no force.
            let prime = |y: f64| {
                let mut ctl = p.controller().expect("builds");
                for k in (0..3).rev() {
                    let yk = y - v0 * t * k as f64;
                    let q = rig.conv.counts_to_m(0, rig.conv.m_to_counts(0, yk));
                    ctl.step(&[q, v0], t);
                    ctl.commanded(0.0);
                }
                ctl
            };
            let ok = |y: f64| prime(y).check_stoppable(&p.settings, p.x_max).is_ok();
            let (mut lo, mut hi) = (p.x_max - 0.06, p.x_max);
            assert!(ok(lo) && !ok(hi), "v0 {v0}: the bracket");
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if ok(mid) { lo = mid } else { hi = mid }
            }
            for holds in [1usize, 2, 3] {
                for switching in [false, true] {
                    for (vi, &(d1, d2)) in vertices.iter().enumerate() {
                        // The last primed sample at `lo` sent no force; the plant runs a period
                        // on it before the first sample the QP must answer.
                        let mut ctl = prime(lo);
                        let (mut y, mut v) = (lo, v0);
                        let mut queue = vec![0.0f64; delay as usize];
                        let a = C_NOM / M_NOM;
                        let advance = |y: &mut f64, v: &mut f64, u: f64, (d1, d2): (f64, f64)| {
                            let n = 200;
                            let h = t / n as f64;
                            for _ in 0..n {
                                let acc = (1.0 + d2) * (u / M_NOM - a * *v) + d1;
                                *y += h * *v + 0.5 * h * h * acc;
                                *v += h * acc;
                                assert!(
                                    *y <= p.x_max + 1e-9,
                                    "{rate} Hz d {delay} v0 {v0} vertex {vi}: y {:.4} mm",
                                    *y * 1e3
                                );
                            }
                        };
                        advance(&mut y, &mut v, 0.0, (d1, d2));
                        for k in 0..holds + delay as usize + 1 {
                            let q = rig.conv.counts_to_m(0, rig.conv.m_to_counts(0, y));
                            let r = ctl.step(&[q, v], t);
                            let tag = format!("{rate} Hz d {delay} v0 {v0} vertex {vi} switching {switching}");
                            assert!(!r.fallback, "{tag}: infeasible at hold {k}");
                            assert_eq!(ctl.history().observer.contradictions, 0, "{tag}");
                            let sent = rig.conv.dac_to_force(rig.conv.force_to_dac_toward(r.u[0], r.round_toward[0]));
                            ctl.commanded(sent);
                            queue.push(sent);
                            let u = queue.remove(0);
                            let vertex = if switching && k % 2 == 0 { vertices[3 - vi] } else { (d1, d2) };
                            advance(&mut y, &mut v, u, vertex);
                        }
                    }
                }
            }
        }
    }
}

// ------------------------------------------------------------------ live edits and refusals

#[test]
fn a_live_x_max_edit_the_moving_cart_cannot_stop_before_is_refused_with_the_reason() {
    // The finding: x_max = 9 mm accepted against the last sample (7.90 mm) while the cart was at
    // 9.81 mm moving at 0.18 m/s; the next QP was infeasible and the cart crossed. Here the cart
    // moves towards x_max = 1 cm at 0.18 m/s, 100 Hz, d = 1; the edit to just above it is refused
    // (the reason names the position, the speed and the new limit), one with room is accepted.
    let (p, rig) = profile(100.0, 1);
    let t = 0.01;
    let mut ctl = p.controller().expect("builds");
    let v = 0.18;
    let y_now = 0.0081;
    for k in (0..4).rev() {
        let y = y_now - v * t * k as f64;
        ctl.step(&[rig.conv.counts_to_m(0, rig.conv.m_to_counts(0, y)), v], t);
        ctl.commanded(0.0);
    }
    let e = ctl.check_stoppable(&p.settings, 0.0095).expect_err("9.5 mm is too close");
    assert!(e.contains("cannot stop before 9.50 mm") && e.contains("at 8.10 mm moving up to 0.2"), "{e}");
    assert!(ctl.check_stoppable(&p.settings, 0.02).is_ok());
    // A Δ1max the cart's speed no longer fits under is refused the same way.
    let mut s = p.settings.clone();
    s.uncertainty.delta1_max = 12.0;
    assert!(ctl.check_stoppable(&s, p.x_max).is_err());
}

#[test]
fn a_refused_edit_in_a_running_session_leaves_x_max_and_the_loop_as_they_were() {
    // Through the engine: the cart approaching x_max on case 1 at 100 Hz, d = 1; an x_max edit
    // to just ahead of it is refused (the recorded x_max stays 1 cm and the loop runs on, no
    // infeasible tick), and a later one with room takes effect.
    use cartlab::engine::{Intent, Param, Script};
    use cartlab::experiment::closed_loop::run_scripted;
    let mut rig = Rig::sim_case(1).expect("case 1");
    rig.sim.as_mut().expect("sim").compute_delay_ticks = 1;
    let p = Profile::embedded_default().expect("profile");
    // Where the cart moves fastest towards x_max, from a first run.
    let mut at = (0.0, 0.0, 0.0);
    run_scripted(&rig, &p, 100.0, 0.5, Script { steps: vec![(0.0, Intent::Arm)] }, None, |tk| {
        if tk.v_m_s[0] > at.2 {
            at = (tk.t_s, tk.x_m[0], tk.v_m_s[0]);
        }
    })
    .expect("runs");
    assert!(at.2 > 0.05, "moving towards x_max: {at:?}");
    // Applied at the next tick boundary, a tick after the sample the cart was at.
    let too_close = at.1 + at.2 * 0.01 + 0.3e-3;
    let script = Script {
        steps: vec![
            (0.0, Intent::Arm),
            (at.0 + 0.005, Intent::Set(Param::XMax, too_close)),
            (1.0, Intent::Set(Param::XMax, 0.012)),
        ],
    };
    let mut x_max_seen = Vec::new();
    let m = run_scripted(&rig, &p, 100.0, 2.0, script, None, |tk| x_max_seen.push((tk.t_s, tk.x_max_m))).expect("runs");
    assert!(
        x_max_seen.iter().all(|(t, x)| if *t < 1.0 { *x == 0.01 } else { *t < 1.02 || *x == 0.012 }),
        "x_max over time"
    );
    assert_eq!(m.infeasible_ticks, 0);
    assert!(!m.violated);
}

// ------------------------------------------------------------------ the recorded counterexample

#[test]
fn a_loaded_cart_pushed_steadily_inside_the_bounds_never_crosses_x_max() {
    // The finding of issue 21: case 2's loaded cart (Δ2 = −0.72), a steady push on cart 1 from
    // t = 2 s of 8.6 N and of 10 N (|Δ1| ≤ 3.3 and 3.6 m/s², inside Δ1max = 4), x_d = −25 mm then
    // 2 cm at 2 s. Before: 1 kHz crossed (10.38 mm, 33 infeasible ticks; with d = 1, 10.20 mm),
    // and with x_max = 2 cm 100 Hz did too. Now: never above x_max on the substeps, no
    // infeasible tick, armed throughout.
    use cartlab::engine::{Intent, Param, Script};
    use cartlab::experiment::closed_loop::run_scripted;
    use cartlab::plant::Push;
    use cartlab::vocab::SafetyState;
    for (rate, delay, x_max) in [(1000.0, 0, 0.01), (1000.0, 1, 0.01), (100.0, 0, 0.02), (100.0, 1, 0.02)] {
        for force_n in [8.6, 10.0] {
            let mut rig = Rig::sim_case(2).expect("case 2");
            let sim = rig.sim.as_mut().expect("sim");
            sim.compute_delay_ticks = delay;
            sim.disturbances.pushes.push(Push { cart: 0, start_s: 2.0, duration_s: 60.0, force_n });
            let mut p = Profile::embedded_default().expect("profile");
            p.x_max = x_max;
            let script = Script {
                steps: vec![
                    (0.0, Intent::Set(Param::XD, -0.025)),
                    (0.0, Intent::Arm),
                    (2.0, Intent::Set(Param::XD, 0.02)),
                ],
            };
            let mut disarmed = 0usize;
            let m = run_scripted(&rig, &p, rate, 6.0, script, None, |tk| {
                disarmed += usize::from(tk.tick > 0 && tk.safety != SafetyState::Armed);
            })
            .expect("runs");
            let tag = format!("{rate} Hz, d = {delay}, x_max {x_max}, {force_n} N");
            assert!(m.max_x1_m <= x_max, "{tag}: max x1 {:.3} mm", m.max_x1_m * 1e3);
            assert_eq!(m.infeasible_ticks, 0, "{tag}");
            assert_eq!(disarmed, 0, "{tag}: disarmed");
        }
    }
}

#[test]
fn a_recordings_profile_block_states_the_sessions_period_and_delay() {
    // The finding: the metadata's `profile` recorded T = 1 ms and d = 0 for a 100 Hz, d = 1
    // session (only `settings` was right). Both now say what ran.
    use cartlab::session::SessionConfig;
    let mut rig = Rig::sim_case(1).expect("case 1");
    rig.sim.as_mut().expect("sim").compute_delay_ticks = 1;
    let info = SessionConfig::new(rig, Profile::embedded_default().expect("profile"), 100.0).session_info();
    for text in [&info.profile, &info.settings] {
        let v: serde_json::Value = serde_json::from_str(text).expect("json");
        assert_eq!(v["sampling"]["period_s"].as_f64(), Some(0.01), "{text}");
        assert_eq!(v["sampling"]["delay_ticks"].as_u64(), Some(1), "{text}");
        assert_eq!(v["sampling"]["travel_m"].as_f64(), Some(0.03), "{text}");
    }
}

#[test]
fn an_x_max_whose_hold_gap_reaches_past_the_travel_is_refused_at_the_start_and_live() {
    // spec §9.7: at 100 Hz with d = 1 the slowest cart pulled at Δ1max is held only 32.6 mm below
    // x_max; with x_max = 2 mm that is past the −3 cm travel limit. Refused when the session
    // starts (naming the profile key and the rate), accepted at 1 kHz (0.4 mm), and refused as a
    // live edit in a running 100 Hz session (made while the cart is still below 2 mm).
    use cartlab::engine::{Intent, LoopMode, Param, Script};
    use cartlab::experiment::closed_loop::run_scripted;
    use cartlab::session::SessionConfig;
    let mut rig = Rig::sim_case(1).expect("case 1");
    rig.sim.as_mut().expect("sim").compute_delay_ticks = 1;
    let mut p = Profile::embedded_default().expect("profile");
    p.x_max = 0.002;
    let cfg = |rate: f64| SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(0.05),
        ..SessionConfig::new(rig.clone(), p.clone(), rate)
    };
    match cfg(100.0).build(None) {
        Ok(_) => panic!("x_max = 2 mm at 100 Hz, d = 1 should be refused"),
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains("targets.x_max") && e.contains("held only 32.6 mm") && e.contains("100 Hz"), "{e}");
        }
    }
    assert!(cfg(1000.0).build(None).is_ok(), "at 1 kHz the hold gap is 0.4 mm");
    let script = Script { steps: vec![(0.0, Intent::Arm), (0.01, Intent::Set(Param::XMax, 0.002))] };
    let mut last = 0.0;
    run_scripted(&rig, &Profile::embedded_default().expect("profile"), 100.0, 0.5, script, None, |tk| {
        last = tk.x_max_m
    })
    .expect("runs");
    assert_eq!(last, 0.01, "the live edit was refused");
}
