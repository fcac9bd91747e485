//! The control path allocates nothing per tick: a counting global allocator around
//! `QpController::step` for every controller × solver, after one warm-up step; and neither
//! does the simulated plant's `TruePlant::advance`.
//!
//! The one exception is inside clarabel 0.11 itself: its always-on internal timers reset the
//! "solve" timer at every solve, which drops and rebuilds a nested `HashMap` of sub-timers —
//! one small allocation per solve (two when a clipped problem is re-solved). Nothing in
//! cartlab's code allocates; the exact solver's path allocates nothing at all.
//!
//! Allocations are counted on the measuring thread only, so the tests can run in parallel.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use cartlab::config::Profile;
use cartlab::control::{ControllerKind, SolverKind};
use cartlab::plant::{Push, RandomPushes, Sine, TableShake, TruePlant};
use cartlab::rig::Rig;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the allocator also runs while thread-locals are torn down.
    let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: every method forwards the caller's arguments unchanged to the system allocator, whose
// contract the caller upholds; the bookkeeping beside it never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn control_step_does_not_allocate() {
    let base = Profile::embedded_default().expect("embedded profile");
    let states: Vec<[f64; 2]> =
        (0..400).map(|k| [-0.02 + 0.0001 * k as f64, 0.3 * ((k as f64) * 0.05).sin()]).collect();
    for kind in ControllerKind::ALL {
        for solver in SolverKind::ALL {
            let mut ctl = base.with_kind(kind).with_solver(solver).controller().expect("builds");
            ctl.step(&states[0], 1e-3);
            let before = allocations();
            let mut fallbacks = 0;
            for x in &states {
                fallbacks += usize::from(ctl.step(x, 1e-3).fallback);
            }
            let count = allocations() - before;
            let allowed = match solver {
                SolverKind::Exact => 0,
                SolverKind::Clarabel => 2 * states.len(),
            };
            assert!(count <= allowed, "{kind}/{solver:?}: {count} allocations in {} steps", states.len());
            assert!(fallbacks < states.len() / 2, "the sample must exercise the solver");
        }
    }
}

#[test]
fn the_plant_advances_without_allocating() {
    // Case 5 (two carts, a shaken table with high-passed noise) with scheduled and random
    // pushes on top, driven into its end stop and back: every regime of the friction and
    // the stops is visited.
    let mut spec = Rig::sim_case(5).expect("case 5").sim.expect("simulated");
    spec.disturbances.pushes.push(Push { cart: 1, start_s: 0.05, duration_s: 0.1, force_n: 4.0 });
    spec.disturbances.random_pushes =
        Some(RandomPushes { cart: 1, mean_interval_s: 0.05, max_force_n: 3.0, duration_s: 0.02, seed: 3 });
    let table = spec.disturbances.table.get_or_insert(TableShake {
        sines: vec![],
        noise_rms_m_s2: 0.0,
        noise_bandwidth_hz: 0.0,
        noise_highpass_hz: 0.0,
        seed: 0,
    });
    table.sines.push(Sine { amplitude_m_s2: 0.5, freq_hz: 1.0, phase_rad: 0.0 });
    let mut plant = TruePlant::new(spec.plant, spec.disturbances).expect("plant");
    plant.set_watch_level(0.01);
    plant.advance(0.0, 1e-3);
    let before = allocations();
    for k in 0..2000 {
        let force = if k < 1000 { 40.0 } else { -0.2 };
        plant.advance(force, 1e-3);
    }
    assert_eq!(allocations() - before, 0);
    assert!(plant.hold_watch().peak_x0_m.is_finite());
}

/// An excitation's set point per tick (spec §10.1): the chirp and the multisine evaluated and
/// handed to the controller as its target, without allocating.
#[test]
fn an_excitation_moves_x_d_without_allocating() {
    use cartlab::engine::{Excitation, ExcitationSignal, SignalKind};
    let mut ctl = Profile::embedded_default().expect("embedded profile").controller().expect("builds");
    for signal in [SignalKind::Chirp, SignalKind::Multisine] {
        let spec = Excitation {
            signal,
            center_m: -0.006,
            amplitude_m: 0.012,
            f_min_hz: 0.5,
            f_max_hz: 8.0,
            duration_s: 60.0,
            tones: 8,
        };
        let excitation = ExcitationSignal::new(spec);
        let before = allocations();
        let mut moved = 0.0_f64;
        for k in 0..60_000 {
            let x_d = excitation.x_d(k as f64 * 1e-3);
            ctl.set_target(0, x_d);
            moved = moved.max((x_d - spec.center_m).abs());
        }
        assert_eq!(allocations() - before, 0, "{signal:?}");
        assert!(moved > 0.5 * spec.amplitude_m && moved <= spec.amplitude_m + 1e-12, "{signal:?}: {moved}");
    }
}

#[test]
fn the_live_views_tap_offers_a_tick_without_allocating() {
    use std::sync::Arc;
    use std::sync::atomic::AtomicUsize;

    use cartlab::live::LiveTap;
    use cartlab::vocab::{RecordMsg, SafetyState, Tap, TickRecord};

    let mut ctl = Profile::embedded_default().expect("embedded profile").controller().expect("builds");
    let report = ctl.step(&[0.001, 0.0], 1e-3);
    let tick = |k: u64| TickRecord {
        tick: k,
        t_s: k as f64 * 1e-3,
        sample_seq: k as u32,
        sample_t_us: k * 1000,
        counts: [k as i32, 0, 0],
        channels: 1,
        status: 0,
        x_m: [0.001, 0.0, 0.0],
        v_m_s: [0.0; 3],
        truth: None,
        x_d_m: 0.005,
        x_max_m: 0.01,
        report,
        dac: 0,
        u_sent_n: report.u[0],
        safety: SafetyState::Armed,
        latency_us: 30.0,
        period_error_us: 1.0,
    };
    // Watched (one subscription), and with nobody watching: both paths of the loop's side.
    for watching in [1, 0] {
        let (tap, rx, _) = LiveTap::new(64, Arc::new(AtomicUsize::new(watching)));
        tap.offer(&RecordMsg::Tick(tick(0)));
        let before = allocations();
        for k in 1..200 {
            tap.offer(&RecordMsg::Tick(tick(k)));
        }
        assert_eq!(allocations() - before, 0, "watching {watching}");
        let expected = if watching == 1 { (64, 200 - 64) } else { (0, 0) };
        assert_eq!((rx.try_iter().count(), tap.dropped()), expected, "a queue of 64 keeps 64 and counts the rest");
    }
}
