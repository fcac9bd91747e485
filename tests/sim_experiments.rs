//! The simulated rig reproduces the paper's Fig. 7, deterministically.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::experiment::closed_loop::run;
use cartlab::experiment::fig7::{profiles, run_fig7};
use cartlab::experiment::sweep::run_sweep;
use cartlab::rig::Rig;
use cartlab::session::profile_on_rig;
use cartlab::vocab::TickRecord;

#[test]
fn at_the_papers_100_hz_with_a_one_tick_delay_the_robust_controller_stays_safe_and_close() {
    // spec §9.6: the shipped robust profile, sampling-aware, at the rig's rate with the command
    // acting one tick late. Robust: safe on the substeps, no infeasible tick, resting within
    // 0.5 mm of the least resting gap g* any safe controller can have (spec §9.7) in cases 1,
    // 2, 4 and 6, within 4 mm in case 5; case 3 (the loaded cart on the table shaken at 3 Hz)
    // rests 5 mm below, measured and explained in spec §9.6, and is held to that.
    // Nominal, at its rate (spec §9.8): smooth — no infeasible tick, no saturated chatter —
    // below x_max in case 1 and crossing it in cases 2–6, for the model's error alone.
    let report = run_fig7(Some(100.0), Some(1), 10.0, None).expect("fig7 runs");
    let g_star = {
        let mut rig = Rig::sim_case(1).expect("case 1");
        rig.sim.as_mut().expect("sim").compute_delay_ticks = 1;
        let p = profile_on_rig(&rig, &Profile::embedded_default().expect("profile"), 100.0);
        p.controller().expect("builds").rest_gap(&p.settings).expect("the sampled barrier's g*")
    };
    assert!((g_star - 1.64e-3).abs() < 0.01e-3, "spec §9.7's table: g* = {:.3} mm", g_star * 1e3);
    for row in &report.rows {
        let m = &row.metrics;
        assert_eq!((m.rate_hz, m.delay_ticks), (100.0, 1));
        assert_eq!(m.infeasible_ticks, 0, "case {} {}", row.case, m.controller);
        let gap = m.x_max_m - m.mean_x1_last2s_m;
        if m.controller == ControllerKind::RobustCbfClfQp {
            assert!(!m.violated && m.max_x1_m <= m.x_max_m, "case {}: max x1 {:.4} mm", row.case, m.max_x1_m * 1e3);
            let within = match row.case {
                3 => 5.5e-3,
                5 => 4e-3,
                _ => g_star + 0.5e-3,
            };
            assert!(gap <= within, "case {}: rests {:.2} mm below x_max", row.case, gap * 1e3);
        } else {
            assert_eq!(
                m.violated,
                row.case >= 2,
                "case {}: nominal at 100 Hz, max x1 {:.3} mm",
                row.case,
                m.max_x1_m * 1e3
            );
            assert!(m.max_abs_u_n < 45.0, "case {}: the nominal pushed {:.1} N (chatter)", row.case, m.max_abs_u_n);
            assert!(gap.abs() < 5e-3, "case {}: the nominal settles near x_max, not at the travel limit", row.case);
        }
    }
}

#[test]
fn at_1_khz_a_one_tick_delay_changes_no_verdict() {
    // The same verdicts as without delay, and the robust rest within 0.3 mm of x_max (spec
    // §9.6: 0.4–0.7 mm before the sampled rows ran λ at 3/T).
    let report = run_fig7(None, Some(1), 10.0, None).expect("fig7 runs");
    for row in &report.rows {
        let m = &row.metrics;
        let robust = m.controller == ControllerKind::RobustCbfClfQp;
        assert_eq!(m.violated, !robust && row.case >= 2, "case {} {}", row.case, m.controller);
        if robust {
            assert_eq!(m.infeasible_ticks, 0);
            assert!(m.x_max_m - m.mean_x1_last2s_m <= 0.3e-3, "case {}", row.case);
        }
    }
}

#[test]
fn fig7_robust_is_safe_everywhere_and_nominal_fails_in_cases_2_to_6() {
    let report = run_fig7(None, None, 10.0, None).expect("fig7 runs");
    assert_eq!(report.rows.len(), 12);
    for row in &report.rows {
        let m = &row.metrics;
        let robust = m.controller == ControllerKind::RobustCbfClfQp;
        let expect_violation = !robust && row.case >= 2;
        assert_eq!(
            m.violated,
            expect_violation,
            "case {} {}: max x1 {:.5} cm, verdict {}",
            row.case,
            m.controller,
            m.max_x1_m * 100.0,
            m.violated
        );
        if robust {
            // Safe by control, not by timidity: its standing margin is about Δ1max/k0.
            assert!(m.max_x1_m <= m.x_max_m, "case {}: robust touched x_max", row.case);
            assert!(
                m.x_max_m - m.mean_x1_last2s_m <= 3e-3,
                "case {}: robust mean over the last 2 s {:.4} cm is more than 3 mm below x_max",
                row.case,
                m.mean_x1_last2s_m * 100.0
            );
        }
        assert_eq!(m.infeasible_ticks, 0, "case {} {}", row.case, m.controller);
    }
}

fn trajectory(case: usize, kind: usize) -> Vec<TickRecord> {
    let rig = Rig::sim_case(case).expect("case");
    let p = &profiles().expect("profiles")[kind];
    let mut ticks = Vec::new();
    run(&rig, p, 1000.0, 3.0, None, |t| ticks.push(*t)).expect("runs");
    ticks
}

#[test]
fn same_seed_gives_bit_identical_trajectories() {
    // Case 5 has seeded table noise; case 6 pushes.
    for case in [5, 6] {
        let a = trajectory(case, 1);
        let b = trajectory(case, 1);
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            let (tx, ty) = (x.truth.expect("truth"), y.truth.expect("truth"));
            assert_eq!(tx.x_m[0].to_bits(), ty.x_m[0].to_bits());
            assert_eq!(tx.v_m_s[0].to_bits(), ty.v_m_s[0].to_bits());
            assert_eq!(x.report.u[0].to_bits(), y.report.u[0].to_bits());
            assert_eq!(x.dac, y.dac);
        }
    }
    // and another noise seed gives another trajectory
    let mut rig = Rig::sim_case(5).expect("case");
    if let Some(t) = rig.sim.as_mut().and_then(|s| s.disturbances.table.as_mut()) {
        t.seed += 1;
    }
    let p = &profiles().expect("profiles")[1];
    let mut other = Vec::new();
    run(&rig, p, 1000.0, 3.0, None, |t| other.push(t.truth.expect("truth").x_m[0])).expect("runs");
    let base = trajectory(5, 1);
    assert!(base.iter().zip(&other).any(|(a, b)| a.truth.expect("truth").x_m[0] != *b));
}

#[test]
fn sweep_is_deterministic_across_thread_counts() {
    let with_threads = |n: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("pool");
        pool.install(|| run_sweep(6, 42, 1.0, false)).expect("sweep")
    };
    let one = serde_json::to_string(&with_threads(1)).expect("json");
    let two = serde_json::to_string(&with_threads(2)).expect("json");
    assert_eq!(one, two);
    let other_seed = pool_free_sweep(43);
    assert_ne!(one, other_seed, "another seed draws other plants");
}

fn pool_free_sweep(seed: u64) -> String {
    serde_json::to_string(&run_sweep(6, seed, 1.0, false).expect("sweep")).expect("json")
}
