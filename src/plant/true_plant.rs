//! The chain of carts of the rig and its fixed-step RK4 integration (control-spec §7).

use super::disturbance::{RandomPushState, TableState};
use super::{Disturbances, MIN_SUBSTEP_HZ, PlantError, PlantParams, Push};

/// The simulated true plant: 1–3 carts in a chain on a (possibly shaking) table.
///
/// Cart `i` obeys (control-spec §7, generalised to a chain)
///
/// ```text
/// m_i ẍ_i = F_i − c_i ẋ_i − k_i x_i − k_{i−1,i} (x_i − x_{i−1}) − k_{i,i+1} (x_i − x_{i+1})
///           − Fc_i tanh(ẋ_i / v_s) − m_i a_b(t) + F_push,i(t)
/// ```
///
/// with `m_i = mass_kg + load_kg`, `F_0` the motor force and `F_i = 0` otherwise. Positions
/// are relative to the base, which is why the table enters only through the inertial force
/// `−m_i a_b`.
///
/// The state is `[x_0 … x_{n−1}, ẋ_0 … ẋ_{n−1}]`; all buffers are sized in [`TruePlant::new`]
/// so that [`TruePlant::advance`] allocates nothing.
#[derive(Debug, Clone)]
pub struct TruePlant {
    params: PlantParams,
    masses_kg: Vec<f64>,
    state: Vec<f64>,
    /// RK4 stage derivatives k1..k4.
    k: [Vec<f64>; 4],
    /// RK4 stage input `state + scale·k`.
    stage_state: Vec<f64>,
    /// Motor and push forces on each cart at the stage time \[N\].
    external_n: Vec<f64>,
    time_s: f64,
    table: Option<TableState>,
    pushes: Vec<Push>,
    random_pushes: Option<RandomPushState>,
}

/// `dt·substep_hz` is rounded up to whole substeps after removing this relative slack, so
/// that e.g. 1 ms at 10 kHz is 10 substeps and not 11 because of round-off in `0.001·10⁴`.
const SUBSTEP_COUNT_SLACK: f64 = 1e-9;

impl TruePlant {
    /// A plant at rest at the origin at `t = 0`, after validating the parameters and the
    /// disturbances.
    pub fn new(params: PlantParams, disturbances: Disturbances) -> Result<Self, PlantError> {
        Self::build(params, disturbances, MIN_SUBSTEP_HZ)
    }

    /// [`TruePlant::new`] with another floor on `substep_hz` (tests of the integrator's order
    /// need coarse steps).
    fn build(params: PlantParams, disturbances: Disturbances, min_substep_hz: f64) -> Result<Self, PlantError> {
        params.validate_with_min_substep(min_substep_hz)?;
        let n = params.carts.len();
        disturbances.validate(n)?;
        let masses_kg = params.carts.iter().map(|c| c.total_mass_kg()).collect();
        let zeros = || vec![0.0; 2 * n];
        Ok(Self {
            masses_kg,
            state: zeros(),
            k: [zeros(), zeros(), zeros(), zeros()],
            stage_state: zeros(),
            external_n: vec![0.0; n],
            time_s: 0.0,
            table: disturbances.table.map(TableState::new),
            pushes: disturbances.pushes,
            random_pushes: disturbances.random_pushes.as_ref().map(RandomPushState::new),
            params,
        })
    }

    /// Advances the plant by `dt_s` with the motor force held at `motor_force_n` on cart 0
    /// (the zero-order hold of the DAC, control-spec §8), in `ceil(dt_s·substep_hz)` equal
    /// RK4 substeps. Time-varying disturbances (sines, pushes) are evaluated at each RK4
    /// stage's time; the table noise is held over each substep. A `dt_s` that is not finite
    /// and positive leaves the plant unchanged.
    pub fn advance(&mut self, motor_force_n: f64, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let substeps = (dt_s * self.params.substep_hz * (1.0 - SUBSTEP_COUNT_SLACK)).ceil().max(1.0);
        let h_s = dt_s / substeps;
        let t0_s = self.time_s;
        let noise_coefficients = self.table.as_ref().map(|t| t.noise_step_coefficients(h_s));
        let substeps = substeps as u64;
        for j in 0..substeps {
            // Stage times from the start of the call, so they agree between substeps.
            let t_s = t0_s + j as f64 * h_s;
            let t_mid_s = t0_s + (j as f64 + 0.5) * h_s;
            let t_end_s = t0_s + (j + 1) as f64 * h_s;
            self.stage(0, t_s, 0.0, motor_force_n);
            self.stage(1, t_mid_s, 0.5 * h_s, motor_force_n);
            self.stage(2, t_mid_s, 0.5 * h_s, motor_force_n);
            self.stage(3, t_end_s, h_s, motor_force_n);
            let [k1, k2, k3, k4] = &self.k;
            for (i, s) in self.state.iter_mut().enumerate() {
                *s += h_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            if let (Some(table), Some(c)) = (&mut self.table, noise_coefficients) {
                table.step_noise(c);
            }
        }
        self.time_s = t0_s + dt_s;
    }

    /// RK4 stage `which` (0-based): the derivative at `state + scale·k[which − 1]` and time
    /// `t_s` into `k[which]`.
    fn stage(&mut self, which: usize, t_s: f64, scale_s: f64, motor_force_n: f64) {
        let input: &[f64] = if which == 0 {
            &self.state
        } else {
            let prev = &self.k[which - 1];
            for ((x, s), k) in self.stage_state.iter_mut().zip(&self.state).zip(prev) {
                *x = s + scale_s * k;
            }
            &self.stage_state
        };
        self.external_n.fill(0.0);
        self.external_n[0] = motor_force_n;
        for p in &self.pushes {
            if p.start_s <= t_s && t_s < p.start_s + p.duration_s {
                self.external_n[p.cart] += p.force_n;
            }
        }
        if let Some(r) = &mut self.random_pushes {
            self.external_n[r.cart] += r.force_n(t_s);
        }
        let a_b = self.table.as_ref().map_or(0.0, |t| t.accel_m_s2(t_s));
        let (_, rest) = self.k.split_at_mut(which);
        rates(&self.params, &self.masses_kg, input, &self.external_n, a_b, &mut rest[0]);
    }

    /// Simulated time \[s\].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Cart positions relative to the base \[m\].
    pub fn positions_m(&self) -> &[f64] {
        &self.state[..self.masses_kg.len()]
    }

    /// Cart velocities relative to the base [m/s].
    pub fn velocities_m_s(&self) -> &[f64] {
        &self.state[self.masses_kg.len()..]
    }

    /// Table acceleration `a_b(t)` [m/s²]: the sines at `t` plus the noise sample currently
    /// held (the one applied over the next substep; the noise is not stored as a function of
    /// time). Zero without table shaking.
    pub fn table_accel_m_s2(&self, t: f64) -> f64 {
        self.table.as_ref().map_or(0.0, |table| table.accel_m_s2(t))
    }

    /// Overwrites positions \[m\] and velocities [m/s]; time and disturbances carry on.
    ///
    /// # Panics
    /// If either slice's length is not the number of carts.
    pub fn set_state(&mut self, positions: &[f64], velocities: &[f64]) {
        let n = self.masses_kg.len();
        assert!(
            positions.len() == n && velocities.len() == n,
            "set_state: the plant has {n} carts, got {} positions and {} velocities",
            positions.len(),
            velocities.len()
        );
        let (x, v) = self.state.split_at_mut(n);
        x.copy_from_slice(positions);
        v.copy_from_slice(velocities);
    }

    /// Number of carts.
    pub fn n_carts(&self) -> usize {
        self.masses_kg.len()
    }

    /// Total moving masses `m_i` \[kg\].
    pub fn masses_kg(&self) -> &[f64] {
        &self.masses_kg
    }

    /// The parameters the plant was built with.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }
}

/// Derivative of `s = [x; ẋ]` (control-spec §7 for a chain of carts).
fn rates(params: &PlantParams, masses_kg: &[f64], s: &[f64], external_n: &[f64], a_b_m_s2: f64, out: &mut [f64]) {
    let n = masses_kg.len();
    let (x, v) = s.split_at(n);
    let (dx, dv) = out.split_at_mut(n);
    dx.copy_from_slice(v);
    let v_s = params.coulomb_smoothing_m_per_s;
    for (i, (cart, &m)) in params.carts.iter().zip(masses_kg).enumerate() {
        let mut f = external_n[i]
            - cart.damping_n_s_per_m * v[i]
            - cart.wall_spring_n_per_m * x[i]
            - cart.coulomb_n * (v[i] / v_s).tanh()
            - m * a_b_m_s2;
        if i > 0 {
            f -= params.coupling_n_per_m[i - 1] * (x[i] - x[i - 1]);
        }
        if i + 1 < n {
            f -= params.coupling_n_per_m[i] * (x[i] - x[i + 1]);
        }
        dv[i] = f / m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{
        CartParams, DEFAULT_COULOMB_SMOOTHING_M_PER_S, DEFAULT_SUBSTEP_HZ, RandomPushes, Sine, TableShake,
    };
    use std::f64::consts::{FRAC_PI_2, TAU};

    fn cart(mass_kg: f64, damping: f64, coulomb_n: f64, wall: f64) -> CartParams {
        CartParams { mass_kg, load_kg: 0.0, damping_n_s_per_m: damping, coulomb_n, wall_spring_n_per_m: wall }
    }

    fn params(carts: Vec<CartParams>, coupling: Vec<f64>) -> PlantParams {
        PlantParams {
            carts,
            coupling_n_per_m: coupling,
            coulomb_smoothing_m_per_s: DEFAULT_COULOMB_SMOOTHING_M_PER_S,
            substep_hz: DEFAULT_SUBSTEP_HZ,
        }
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
        let exact =
            x0 * (-zeta * omega * t).exp() * ((omega_d * t).cos() + zeta * omega / omega_d * (omega_d * t).sin());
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
        // While |v| ≫ v_s, tanh is the sign: constant deceleration Fc/m.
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
            random_pushes: Some(RandomPushes {
                cart: 1,
                mean_interval_s: 1.0,
                max_force_n: 1.0,
                duration_s: 0.1,
                seed: 0,
            }),
            ..Default::default()
        };
        let err = TruePlant::new(params(vec![cart(1.0, 0.0, 0.0, 0.0)], vec![]), d).unwrap_err();
        assert!(err.to_string().starts_with("random_pushes.cart"), "{err}");
    }
}
