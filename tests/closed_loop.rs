//! Closed loops on an *exact* model (the nominal model is the plant): the controllers settle
//! where the spec says they should, and never cross x_max.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(clippy::needless_range_loop)]

mod common;

use cartlab::config::Profile;
use cartlab::control::{BarrierSpec, SolverKind};
use cartlab::model::Rk4;

use common::profile;

struct Run {
    max_x: f64,
    first_within_half_mm: Option<f64>,
    final_x: f64,
}

fn run(p: &Profile, target: f64, seconds: f64) -> Run {
    let mut ctl = p.controller().expect("controller builds");
    let mut rk4 = Rk4::new(&p.model);
    let dt = 1.0 / p.loop_rate_hz;
    let mut x = [0.0, 0.0];
    let mut out = Run { max_x: f64::MIN, first_within_half_mm: None, final_x: 0.0 };
    let steps = (seconds / dt).round() as usize;
    for k in 0..steps {
        let r = ctl.step(&x, dt);
        assert!(!r.fallback, "tick {k}: unexpected fallback {:?}", r.status);
        rk4.step(&mut x, &r.u[..1], dt);
        out.max_x = out.max_x.max(x[0]);
        if out.first_within_half_mm.is_none() && (x[0] - target).abs() <= 0.5e-3 {
            out.first_within_half_mm = Some((k + 1) as f64 * dt);
        }
    }
    out.final_x = x[0];
    out
}

#[test]
fn default_profiles_reach_x_max_within_half_mm_in_3s_without_crossing() {
    for name in ["robust-cbf-clf-qp.toml", "cbf-clf-qp.toml"] {
        for solver in SolverKind::ALL {
            let mut p = profile(name);
            p.settings.solver = solver;
            // The robust barrier row (1 ± Δ2max) μ ≤ k1 ḣ + k0 h − Δ1max stands off x_max by
            // Δ1max/k0 at rest (spec §4): that is where it must settle.
            let k0 = match p.settings.barrier {
                BarrierSpec::Exponential { p1, p2 } => p1 * p2,
                BarrierSpec::Reciprocal { .. } => unreachable!("shipped profiles use the exponential CBF"),
            };
            let target =
                if p.settings.kind.is_robust() { p.x_max - p.settings.uncertainty.delta1_max / k0 } else { p.x_max };
            let r = run(&p, target, 5.0);
            eprintln!(
                "{name} {solver:?}: max {:.6} first {:?} final {:.6}",
                r.max_x, r.first_within_half_mm, r.final_x
            );
            assert!(r.max_x <= p.x_max + 1e-9, "{name}/{solver:?} crossed x_max: {}", r.max_x);
            let t = r.first_within_half_mm.expect("reaches x_max");
            assert!(t < 3.0, "{name}/{solver:?} took {t} s");
            assert!((r.final_x - target).abs() <= 0.5e-3);
        }
    }
}
