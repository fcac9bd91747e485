//! Physics tests of the true plant's RK4 chain (`true_plant.rs`): natural frequency,
//! damping, the integrator's order, momentum, friction, end stops, the hold watch.

use super::*;
use crate::plant::{CartParams, DEFAULT_END_STOP_M, DEFAULT_SUBSTEP_HZ, RandomPushes, Sine, TableShake};
use std::f64::consts::{FRAC_PI_2, TAU};

fn cart(mass_kg: f64, damping: f64, coulomb_n: f64, wall: f64) -> CartParams {
    CartParams {
        mass_kg,
        load_kg: 0.0,
        damping_n_s_per_m: damping,
        coulomb_n,
        static_n: None,
        wall_spring_n_per_m: wall,
    }
}

/// The stops far out of the way (10 m): the physics tests below are about the free
/// dynamics; the end stop has its own test with the default travel.
fn params(carts: Vec<CartParams>, coupling: Vec<f64>) -> PlantParams {
    PlantParams { carts, coupling_n_per_m: coupling, substep_hz: DEFAULT_SUBSTEP_HZ, end_stop_m: 10.0 }
}

fn plant(carts: Vec<CartParams>, coupling: Vec<f64>) -> TruePlant {
    TruePlant::new(params(carts, coupling), Disturbances::default()).unwrap()
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn free_oscillation_has_the_natural_frequency() {
    let mut c = cart(0.77, 0.0, 0.0, 400.0);
    c.load_kg = 0.5;
    let m = c.total_mass_kg();
    let mut p = plant(vec![c], vec![]);
    p.set_state(&[0.01], &[0.0]);
    let dt = 1e-3;
    let mut crossings = Vec::new();
    let mut prev = p.positions_m()[0];
    for _ in 0..5000 {
        p.advance(0.0, dt);
        let x = p.positions_m()[0];
        if prev.signum() != x.signum() {
            // Linear interpolation of the zero between the two samples.
            crossings.push(p.time_s() - dt * x / (x - prev));
        }
        prev = x;
    }
    assert!(crossings.len() >= 20, "{} crossings", crossings.len());
    let half_periods = (crossings.len() - 1) as f64;
    let measured_hz = half_periods / (2.0 * (crossings[crossings.len() - 1] - crossings[0]));
    let expected_hz = (400.0 / m).sqrt() / TAU;
    assert!(rel_err(measured_hz, expected_hz) < 0.005, "{measured_hz} vs {expected_hz}");
    // Without damping the energy stays put (RK4 loses ~(ωh)⁶ per step: nothing here).
    let energy = 0.5 * 400.0 * p.positions_m()[0].powi(2) + 0.5 * m * p.velocities_m_s()[0].powi(2);
    assert!(rel_err(energy, 0.5 * 400.0 * 0.01f64.powi(2)) < 1e-9);
}

#[test]
fn viscous_damping_decays_exponentially() {
    let (m, c, v0) = (0.77, 2.0, 0.1);
    let mut p = plant(vec![cart(m, c, 0.0, 0.0)], vec![]);
    p.set_state(&[0.0], &[v0]);
    let dt = 1e-3;
    let mut tick = 0;
    for check_tick in [100, 500, 1000, 2000] {
        while tick < check_tick {
            p.advance(0.0, dt);
            tick += 1;
        }
        let t = p.time_s();
        let v = v0 * (-c * t / m).exp();
        let x = v0 * m / c * (1.0 - (-c * t / m).exp());
        assert!(rel_err(p.velocities_m_s()[0], v) < 1e-6, "v at {t}");
        assert!(rel_err(p.positions_m()[0], x) < 1e-6, "x at {t}");
    }
}

#[test]
fn rk4_error_shrinks_sixteenfold_when_the_substep_halves() {
    // Damped oscillator m ẍ = −c ẋ − k x with exact solution, at coarse substeps so that
    // the error is far above round-off.
    let (m, c, k, x0): (f64, f64, f64, f64) = (1.0, 2.0, 400.0, 0.01);
    let omega = (k / m).sqrt();
    let zeta = c / (2.0 * (k * m).sqrt());
    let omega_d = omega * (1.0 - zeta * zeta).sqrt();
    let t: f64 = 1.0;
    let exact = x0 * (-zeta * omega * t).exp() * ((omega_d * t).cos() + zeta * omega / omega_d * (omega_d * t).sin());
    let error_at = |substep_hz: f64| {
        let mut pp = params(vec![cart(m, c, 0.0, k)], vec![]);
        pp.substep_hz = substep_hz;
        let mut p = TruePlant::build(pp, Disturbances::default(), 1.0).unwrap();
        p.set_state(&[x0], &[0.0]);
        p.advance(0.0, t);
        (p.positions_m()[0] - exact).abs()
    };
    let errors = [100.0, 200.0, 400.0, 800.0].map(error_at);
    assert!(errors[3] > 1e-12, "errors {errors:?} are at round-off");
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!((12.0..=20.0).contains(&ratio), "ratio {ratio}, errors {errors:?}");
    }
}

#[test]
fn coupled_carts_conserve_momentum() {
    let mut a = cart(0.77, 0.0, 0.0, 0.0);
    a.load_kg = 2.0;
    let b = cart(0.5, 0.0, 0.0, 0.0);
    let mut p = plant(vec![a, b], vec![400.0]);
    p.set_state(&[0.01, -0.005], &[0.02, -0.1]);
    let momentum = |p: &TruePlant| p.masses_kg().iter().zip(p.velocities_m_s()).map(|(m, v)| m * v).sum::<f64>();
    let energy = |p: &TruePlant| {
        let (x, v) = (p.positions_m(), p.velocities_m_s());
        0.5 * 400.0 * (x[0] - x[1]).powi(2) + p.masses_kg().iter().zip(v).map(|(m, v)| 0.5 * m * v * v).sum::<f64>()
    };
    let (p0, e0) = (momentum(&p), energy(&p));
    let v1_start = p.velocities_m_s()[1];
    for _ in 0..2000 {
        p.advance(0.0, 1e-3);
        assert!((momentum(&p) - p0).abs() < 1e-14, "momentum drift {}", momentum(&p) - p0);
    }
    // The spring really exchanged momentum, and energy is kept to RK4 accuracy.
    assert!((p.velocities_m_s()[1] - v1_start).abs() > 1e-2);
    assert!(rel_err(energy(&p), e0) < 1e-9);
}

#[test]
fn table_acceleration_moves_a_free_cart_the_other_way() {
    let a_b = 2.0;
    let table = TableShake {
        // A zero-frequency sine with phase π/2 is the constant a_b.
        sines: vec![Sine { amplitude_m_s2: a_b, freq_hz: 0.0, phase_rad: FRAC_PI_2 }],
        noise_rms_m_s2: 0.0,
        noise_bandwidth_hz: 0.0,
        noise_highpass_hz: 0.0,
        seed: 0,
    };
    let d = Disturbances { table: Some(table), ..Default::default() };
    let mut p = TruePlant::new(params(vec![cart(1.3, 0.0, 0.0, 0.0)], vec![]), d).unwrap();
    assert_eq!(p.table_accel_m_s2(0.3), a_b);
    for _ in 0..500 {
        p.advance(0.0, 1e-3);
    }
    let t = p.time_s();
    // RK4 is exact on this quadratic trajectory.
    assert!((p.velocities_m_s()[0] + a_b * t).abs() < 1e-12);
    assert!((p.positions_m()[0] + 0.5 * a_b * t * t).abs() < 1e-12);
}

#[test]
fn motor_force_is_held_over_the_tick_on_cart_zero_only() {
    let m = 0.77;
    let mut p = plant(vec![cart(m, 0.0, 0.0, 0.0), cart(0.5, 0.0, 0.0, 0.0)], vec![0.0]);
    let f = 1.5;
    // 1.5 substeps rounds up to 2: the time still advances by exactly dt.
    for _ in 0..1000 {
        p.advance(f, 1.5e-4);
    }
    let t = p.time_s();
    assert!((t - 0.15).abs() < 1e-12);
    assert!(rel_err(p.velocities_m_s()[0], f / m * t) < 1e-12);
    assert!(rel_err(p.positions_m()[0], 0.5 * f / m * t * t) < 1e-10);
    assert_eq!(p.velocities_m_s()[1], 0.0);
}

#[test]
fn coulomb_friction_decelerates_then_stops_the_cart() {
    let (m, fc, v0) = (0.77, 0.3, 0.1);
    let mut p = plant(vec![cart(m, 0.0, fc, 0.0)], vec![]);
    p.set_state(&[0.0], &[v0]);
    for _ in 0..100 {
        p.advance(0.0, 1e-3);
    }
    // While sliding, friction is the sign: constant deceleration Fc/m.
    assert!(rel_err(p.velocities_m_s()[0], v0 - fc / m * 0.1) < 1e-9);
    for _ in 0..900 {
        p.advance(0.0, 1e-3);
    }
    // Stopped after v0·m/Fc ≈ 0.26 s and stays stopped (no chatter, no blow-up).
    assert!(p.velocities_m_s()[0].abs() < 1e-9, "v = {}", p.velocities_m_s()[0]);
    let stop = v0 * v0 * m / (2.0 * fc);
    assert!((p.positions_m()[0] - stop).abs() < 1e-5);
}

#[test]
fn static_friction_holds_a_cart_below_breakaway_and_lets_go_above() {
    let (m, fc) = (0.77, 0.3);
    let fs = 1.5 * fc;
    // Between Fc and Fs: a cart at rest stays exactly where it is (the smoothed Coulomb
    // term let it creep at v_s·atanh(F/Fc)).
    let mut p = plant(vec![cart(m, 2.0, fc, 0.0)], vec![]);
    for _ in 0..2000 {
        p.advance(0.9 * fs, 1e-3);
    }
    assert_eq!((p.positions_m()[0], p.velocities_m_s()[0]), (0.0, 0.0));
    // Above Fs it breaks away and slides against Fc: m v̇ = F − Fc − c v from rest.
    let (f, c) = (1.1 * fs, 2.0);
    let mut p = plant(vec![cart(m, c, fc, 0.0)], vec![]);
    for _ in 0..500 {
        p.advance(f, 1e-3);
    }
    let t = p.time_s();
    let v = (f - fc) / c * (1.0 - (-c * t / m).exp());
    // Late by less than one substep at the breakaway.
    assert!((p.velocities_m_s()[0] - v).abs() < (f - fc) / m * 1e-4, "{} vs {v}", p.velocities_m_s()[0]);
}

#[test]
fn a_sprung_cart_comes_to_rest_inside_its_static_band() {
    // 100 N/m to the wall: released from 2 cm (2 N, above Fs) it rings down, each swing
    // 2·Fc/k = 6 mm shorter, turning where the spring beats Fs, and sticks for good
    // wherever the spring force is below Fs = 0.45 N, i.e. within ±4.5 mm.
    let (k, fs) = (100.0, 0.45);
    let mut p = plant(vec![cart(0.77, 0.5, 0.3, k)], vec![]);
    p.set_state(&[0.02], &[0.0]);
    let mut turns = 0;
    let mut prev_v = 0.0;
    for _ in 0..3000 {
        p.advance(0.0, 1e-3);
        let v = p.velocities_m_s()[0];
        turns += usize::from(prev_v * v < 0.0);
        prev_v = v;
    }
    let x = p.positions_m()[0];
    assert!(turns >= 2, "it turned {turns} times");
    assert_eq!(p.velocities_m_s()[0], 0.0, "stuck");
    assert!(x.abs() <= fs / k, "x = {x}");
    for _ in 0..1000 {
        p.advance(0.0, 1e-3);
    }
    assert_eq!(p.positions_m()[0], x, "and stays stuck");
    // Held 3 mm off centre (0.3 N < Fs) it does not move at all.
    p.set_state(&[0.003], &[0.0]);
    p.advance(0.0, 1.0);
    assert_eq!((p.positions_m()[0], p.velocities_m_s()[0]), (0.003, 0.0));
}

#[test]
fn a_cart_turned_round_by_a_large_force_keeps_its_momentum() {
    // Moving at +0.1 m/s against −5 N (well above Fs): it stops after
    // t1 = 0.1·m/(5 + Fc) and then accelerates the other way at (5 − Fc)/m. The substep
    // in which it turns is corrected for the friction that turned with it.
    let (m, fc, f, v0) = (0.77, 0.3, -5.0, 0.1);
    let mut p = plant(vec![cart(m, 0.0, fc, 0.0)], vec![]);
    p.set_state(&[0.0], &[v0]);
    for _ in 0..50 {
        p.advance(f, 1e-3);
    }
    let t1 = v0 * m / (-f + fc);
    let t = p.time_s();
    let v = (f + fc) / m * (t - t1);
    let x = 0.5 * v0 * t1 + 0.5 * (f + fc) / m * (t - t1).powi(2);
    assert!(rel_err(p.velocities_m_s()[0], v) < 1e-9, "{} vs {v}", p.velocities_m_s()[0]);
    assert!((p.positions_m()[0] - x).abs() < 1e-8, "{} vs {x}", p.positions_m()[0]);
}

#[test]
fn a_cart_pushed_into_the_end_stop_stops_there_and_stays() {
    let mut pp = params(vec![cart(0.77, 2.0, 0.3, 0.0), cart(2.6, 2.0, 0.3, 0.0)], vec![400.0]);
    pp.end_stop_m = DEFAULT_END_STOP_M;
    let stop = pp.end_stop_m;
    let mut p = TruePlant::new(pp, Disturbances::default()).unwrap();
    // 10 N drives cart 1 (and cart 2 behind it on the spring) into the +5 cm stop at
    // about 0.6 m/s.
    let (mut x_max, mut hit_s) = (f64::MIN, None);
    for _ in 0..1500 {
        p.advance(10.0, 1e-3);
        let x = p.positions_m()[0];
        x_max = x_max.max(x).max(p.hold_watch().peak_x0_m);
        if x == stop && hit_s.is_none() {
            hit_s = Some(p.time_s());
        }
        assert!(p.positions_m().iter().all(|x| x.abs() <= stop), "{:?}", p.positions_m());
    }
    assert!(hit_s.is_some_and(|t| t < 0.5), "hit at {hit_s:?}");
    assert_eq!(x_max, stop, "no penetration, even between ticks");
    // Pressed there it rests on the stop; cart 2 has rung down against its spring.
    assert_eq!((p.positions_m()[0], p.velocities_m_s()[0]), (stop, 0.0));
    // Released and pulled back, it leaves the stop.
    for _ in 0..100 {
        p.advance(-10.0, 1e-3);
    }
    assert!(p.positions_m()[0] < stop - 1e-3 && p.velocities_m_s()[0] < 0.0);
    // The other stop, with a frictionless cart thrown at it.
    let mut pp = params(vec![cart(0.77, 0.0, 0.0, 0.0)], vec![]);
    pp.end_stop_m = stop;
    let mut p = TruePlant::new(pp, Disturbances::default()).unwrap();
    p.set_state(&[0.0], &[-2.0]);
    p.advance(0.0, 0.1);
    assert_eq!((p.positions_m()[0], p.velocities_m_s()[0]), (-stop, 0.0), "inelastic: no rebound");
}

/// Plain RK4 of one frictionless cart `m ẍ = F − c ẋ − k x` from `(x, v)` over `dt` in
/// steps of `h`; returns the end state, the highest x on the step grid and the time
/// above `level` (crossings interpolated linearly).
#[allow(clippy::too_many_arguments)]
fn brute_force(
    (m, c, k, f): (f64, f64, f64, f64),
    (mut x, mut v): (f64, f64),
    dt: f64,
    h: f64,
    level: f64,
) -> ((f64, f64), f64, f64) {
    let acc = |x: f64, v: f64| (f - c * v - k * x) / m;
    let steps = (dt / h).round() as usize;
    let (mut peak, mut above) = (x, 0.0);
    for _ in 0..steps {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        let x_next = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        peak = peak.max(x_next);
        above += time_above(x, x_next, level, h);
        x = x_next;
    }
    ((x, v), peak, above)
}

#[test]
fn the_hold_peak_is_the_substep_peak_of_a_brute_force_integration() {
    // A sprung, damped cart under a held force, sampled at 100 Hz: over each 10 ms hold
    // the plant's peak and time above the watch level agree with a plain RK4 100 times
    // finer, and where the peak falls mid-hold it is well above the tick-end value.
    let (m, c, k, f) = (0.77, 2.0, 400.0, 1.0);
    let level = 0.012;
    let mut p = plant(vec![cart(m, c, 0.0, k)], vec![]);
    p.set_state(&[0.0], &[0.35]);
    p.set_watch_level(level);
    let (dt, h_fine) = (1e-2, 1e-6);
    let mut fine = (0.0, 0.35);
    let (mut worst_peak, mut worst_above, mut best_gain, mut total_above) = (0.0f64, 0.0f64, 0.0f64, 0.0);
    for _ in 0..40 {
        p.advance(f, dt);
        let (end, peak, above) = brute_force((m, c, k, f), fine, dt, h_fine, level);
        fine = end;
        let hold = p.hold_watch();
        worst_peak = worst_peak.max((hold.peak_x0_m - peak).abs());
        worst_above = worst_above.max((hold.above_s - above).abs());
        best_gain = best_gain.max(hold.peak_x0_m - p.positions_m()[0]);
        total_above += hold.above_s;
        assert!(hold.peak_x0_m >= p.positions_m()[0]);
    }
    assert!(worst_peak < 1e-8, "peak off by {worst_peak} m");
    assert!(worst_above < 1e-6, "time above off by {worst_above} s");
    assert!(total_above > 0.02, "the level was crossed: {total_above} s above");
    assert!(best_gain > 1e-4, "a mid-hold peak {best_gain} m above its tick end");
}

#[test]
fn a_push_gives_its_impulse_to_its_cart() {
    let m = 0.77;
    let (force, duration) = (5.0, 0.2);
    let d = Disturbances {
        pushes: vec![Push { cart: 1, start_s: 0.1, duration_s: duration, force_n: force }],
        ..Default::default()
    };
    let pp = params(vec![cart(0.5, 0.0, 0.0, 0.0), cart(m, 0.0, 0.0, 0.0)], vec![0.0]);
    let mut p = TruePlant::new(pp, d).unwrap();
    for _ in 0..500 {
        p.advance(0.0, 1e-3);
    }
    // Resolved to a fraction of a substep at each edge.
    let dv = force * duration / m;
    assert!((p.velocities_m_s()[1] - dv).abs() < force / m * 1e-4, "{}", p.velocities_m_s()[1]);
    assert_eq!(p.velocities_m_s()[0], 0.0);
}

fn noisy_run(table_seed: u64, push_seed: u64) -> Vec<u64> {
    let mut a = cart(0.77, 2.0, 0.3, 0.0);
    a.load_kg = 2.0;
    let mut b = cart(0.77, 2.0, 0.3, 0.0);
    b.load_kg = 2.0;
    let d = Disturbances {
        table: Some(TableShake {
            sines: vec![Sine { amplitude_m_s2: 2.0, freq_hz: 3.0, phase_rad: 0.0 }],
            noise_rms_m_s2: 0.5,
            noise_bandwidth_hz: 20.0,
            noise_highpass_hz: 1.0,
            seed: table_seed,
        }),
        pushes: vec![Push { cart: 1, start_s: 0.5, duration_s: 0.2, force_n: 4.0 }],
        random_pushes: Some(RandomPushes {
            cart: 1,
            mean_interval_s: 0.3,
            max_force_n: 5.0,
            duration_s: 0.1,
            seed: push_seed,
        }),
    };
    let mut p = TruePlant::new(params(vec![a, b], vec![400.0]), d).unwrap();
    let mut bits = Vec::new();
    for _ in 0..2000 {
        // A crude PD loop so that the motor force depends on the trajectory too.
        let u = -300.0 * (p.positions_m()[0] - 0.01) - 20.0 * p.velocities_m_s()[0];
        p.advance(u, 1e-3);
        bits.extend(p.positions_m().iter().chain(p.velocities_m_s()).map(|x| x.to_bits()));
        bits.push(p.table_accel_m_s2(p.time_s()).to_bits());
    }
    bits
}

#[test]
fn same_seed_is_bit_identical_and_another_seed_is_not() {
    let reference = noisy_run(1, 2);
    assert_eq!(reference, noisy_run(1, 2));
    assert_ne!(reference, noisy_run(3, 2));
    assert_ne!(reference, noisy_run(1, 4));
}

#[test]
fn non_positive_or_non_finite_dt_is_ignored() {
    let mut p = plant(vec![cart(1.0, 0.0, 0.0, 0.0)], vec![]);
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        p.advance(1.0, dt);
    }
    assert_eq!(p.time_s(), 0.0);
    assert_eq!(p.velocities_m_s(), &[0.0]);
}

#[test]
#[should_panic(expected = "the plant has 2 carts")]
fn set_state_checks_lengths() {
    let mut p = plant(vec![cart(1.0, 0.0, 0.0, 0.0); 2], vec![100.0]);
    p.set_state(&[0.0], &[0.0]);
}

#[test]
fn new_rejects_invalid_disturbances() {
    let d = Disturbances {
        random_pushes: Some(RandomPushes { cart: 1, mean_interval_s: 1.0, max_force_n: 1.0, duration_s: 0.1, seed: 0 }),
        ..Default::default()
    };
    let err = TruePlant::new(params(vec![cart(1.0, 0.0, 0.0, 0.0)], vec![]), d).unwrap_err();
    assert!(err.to_string().starts_with("random_pushes.cart"), "{err}");
}
