//! The sampling-aware robust barrier (spec §9) on plants nobody tuned for: drawn inside the
//! shipped bounds (|Δ2| ≤ 0.75 across the whole interval, lighter and heavier carts, a second
//! cart on a spring, shaking near the two-cart resonance, pushes, encoder noise), at the
//! paper's 100 Hz with the command acting one tick late. The robust controller must never be
//! above x_max on the simulator's substeps and must not fall into a braking limit cycle.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use cartlab::config::Profile;
use cartlab::experiment::closed_loop::run;
use cartlab::plant::{CartParams, Push, Sine, TableShake};
use cartlab::rig::Rig;
use common::Rng;

/// A plant inside the bounds of the shipped robust profile (Δ1max 4 m/s², |Δ2| ≤ 0.75 about
/// the case-1 nominal model m̃ = 0.77 kg).
fn drawn_plant(seed: u64) -> (String, Rig) {
    let mut rng = Rng::new(seed);
    let mut rig = Rig::sim_case(1).expect("case 1");
    let sim = rig.sim.as_mut().expect("simulated");
    sim.compute_delay_ticks = 1;
    // Δ2 = m̃/m1 − 1 uniform over [−0.72, +0.72]: carts lighter and heavier than the model.
    let m1 = 0.77 / (1.0 + rng.uniform(-0.72, 0.72));
    sim.plant.carts[0].mass_kg = m1.min(0.77);
    sim.plant.carts[0].load_kg = (m1 - 0.77).max(0.0);
    sim.plant.carts[0].damping_n_s_per_m = rng.uniform(1.5, 3.0);
    let mut what = format!("m1 {m1:.2} kg");
    if rng.uniform(0.0, 1.0) < 0.5 {
        let load2 = rng.uniform(0.0, 2.0);
        let spring = rng.uniform(200.0, 600.0);
        sim.plant.carts.push(CartParams { mass_kg: 0.6, load_kg: load2, ..sim.plant.carts[0].clone() });
        sim.plant.coupling_n_per_m = vec![spring];
        rig.conv.channels = 2;
        rig.conv.counts_per_m[1] = rig.conv.counts_per_m[0];
        what += &format!(", cart 2 {:.2} kg on {spring:.0} N/m", 0.6 + load2);
    }
    let sim = rig.sim.as_mut().expect("simulated");
    if rng.uniform(0.0, 1.0) < 0.6 {
        // Shaking near the two-cart resonance (≈ 1.9 Hz) is the hardest (spec §8).
        let (amp, hz) = (rng.uniform(0.5, 1.5), rng.uniform(1.5, 3.0));
        sim.disturbances.table = Some(TableShake {
            sines: vec![Sine { amplitude_m_s2: amp, freq_hz: hz, phase_rad: rng.uniform(0.0, std::f64::consts::TAU) }],
            noise_rms_m_s2: 0.1,
            noise_bandwidth_hz: 20.0,
            noise_highpass_hz: 1.0,
            seed: rng.next_u64(),
        });
        what += &format!(", shaken {amp:.1} m/s² at {hz:.1} Hz");
    }
    if rng.uniform(0.0, 1.0) < 0.5 {
        let cart = sim.plant.carts.len() - 1;
        for (i, at) in [3.0, 5.0, 7.0].into_iter().enumerate() {
            let f = rng.uniform(1.0, 3.0) * if i % 2 == 0 { 1.0 } else { -1.0 };
            sim.disturbances.pushes.push(Push { cart, start_s: at, duration_s: 0.2, force_n: f });
        }
        what += ", pushed";
    }
    sim.encoder_noise_counts_rms = rng.uniform(0.0, 1.0);
    sim.encoder_seed = rng.next_u64();
    (what, rig)
}

/// A bound on the true |Δ1| of cart 1 along a run (spec §7: Δ1 collects the spring to cart
/// 2, the damping and friction the model lacks, the table's acceleration and any push), from
/// the simulator's truth at the ticks: `(|c1 − c̃| |v1| + k12 |x1 − x2| + Fs1 + |F_push,1|)/m1 + |a_b|max`.
fn delta1_bound(rig: &Rig, truth: &cartlab::vocab::Truth) -> f64 {
    let sim = rig.sim.as_ref().expect("simulated");
    let c = &sim.plant.carts[0];
    let m1 = c.mass_kg + c.load_kg;
    let spring = sim.plant.coupling_n_per_m.first().map_or(0.0, |k| k * (truth.x_m[0] - truth.x_m[1]).abs());
    let table = sim
        .disturbances
        .table
        .as_ref()
        .map_or(0.0, |t| t.sines.iter().map(|s| s.amplitude_m_s2).sum::<f64>() + 3.0 * t.noise_rms_m_s2);
    // A push on cart 1 itself is part of Δ1 (pushes on cart 2 reach it through the spring).
    let push = sim.disturbances.pushes.iter().filter(|p| p.cart == 0).map(|p| p.force_n.abs()).fold(0.0, f64::max);
    ((c.damping_n_s_per_m - 2.1).abs() * truth.v_m_s[0].abs() + spring + c.static_friction_n() + push) / m1 + table
}

#[test]
fn robust_at_100_hz_with_a_one_tick_delay_is_safe_on_drawn_plants() {
    let profile = Profile::embedded_default().expect("profile");
    let mut failures = Vec::new();
    let mut tested = 0;
    for seed in 0..120 {
        let (what, rig) = drawn_plant(0xC0FFEE ^ seed);
        let mut inside = true;
        let m = run(&rig, &profile, 100.0, 10.0, None, |t| {
            if let Some(truth) = &t.truth {
                inside &= delta1_bound(&rig, truth) <= profile.settings.uncertainty.delta1_max;
            }
        })
        .expect("runs");
        if !inside {
            // Not a plant inside the bounds: the guarantee does not cover it.
            continue;
        }
        tested += 1;
        // Never above x_max on the substeps; at most a handful of braking ticks after a push,
        // never a cycle of them.
        if m.max_x1_m > profile.x_max || m.infeasible_ticks > 5 {
            failures.push(format!(
                "seed {seed} ({what}): max x1 {:.3} mm, {} infeasible ticks",
                m.max_x1_m * 1e3,
                m.infeasible_ticks
            ));
        }
    }
    assert!(tested >= 40, "only {tested} of the drawn plants stayed inside the bounds");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
