//! The control path allocates nothing per tick: a counting global allocator around
//! `QpController::step` for every controller × solver, after one warm-up step.
//!
//! The one exception is inside clarabel 0.11 itself: its always-on internal timers reset the
//! "solve" timer at every solve, which drops and rebuilds a nested `HashMap` of sub-timers —
//! one small allocation per solve (two when a clipped problem is re-solved). Nothing in
//! cartlab's code allocates; the exact solver's path allocates nothing at all.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use cartlab::config::Profile;
use cartlab::control::{ControllerKind, SolverKind};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let mut fallbacks = 0;
            for x in &states {
                fallbacks += usize::from(ctl.step(x, 1e-3).fallback);
            }
            let count = ALLOCATIONS.load(Ordering::Relaxed) - before;
            let allowed = match solver {
                SolverKind::Exact => 0,
                SolverKind::Clarabel => 2 * states.len(),
            };
            assert!(count <= allowed, "{kind}/{solver:?}: {count} allocations in {} steps", states.len());
            assert!(fallbacks < states.len() / 2, "the sample must exercise the solver");
        }
    }
}
