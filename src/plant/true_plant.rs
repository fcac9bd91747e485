//! The chain of carts of the rig and its fixed-step RK4 integration (spec §7), with
//! stick–slip friction and hard end stops resolved on the substep grid.

use super::disturbance::{RandomPushState, TableState};
use super::{Disturbances, MIN_SUBSTEP_HZ, PlantError, PlantParams, Push};

/// The simulated true plant: 1–3 carts in a chain on a (possibly shaking) table.
///
/// Cart `i` obeys (spec §7, generalised to a chain)
///
/// ```text
/// m_i ẍ_i = F_e,i + F_f,i,
/// F_e,i = F_i − c_i ẋ_i − k_i x_i − k_{i−1,i} (x_i − x_{i−1}) − k_{i,i+1} (x_i − x_{i+1})
///         − m_i a_b(t) + F_push,i(t)
/// ```
///
/// with `m_i = mass_kg + load_kg`, `F_0` the motor force, `F_i = 0` otherwise, and `F_f,i` the
/// dry friction. Positions are relative to the base, which is why the table enters only
/// through the inertial force `−m_i a_b`.
///
/// **Friction is stick–slip**, Karnopp's model with its stick band replaced by the exact
/// event on the substep grid, so that each substep's right-hand side is smooth and RK4 keeps
/// its order between events (`Fc_i = coulomb_n`, `Fs_i` = [`super::CartParams::static_friction_n`]):
///
/// - a moving cart slides against Coulomb friction `F_f,i = −Fc_i sgn(ẋ_i)`, the sign taken
///   at the start of the substep and held over it;
/// - a cart at rest (`ẋ_i = 0` exactly) *sticks* — `ẋ_i = ẍ_i = 0` over the whole substep,
///   friction balancing `F_e,i` — while `|F_e,i| ≤ Fs_i` at the start of the substep; above
///   that it breaks away, sliding against `F_e,i`. A breakaway is thus late by less than one
///   substep (0.1 ms at 10 kHz);
/// - a sliding cart whose velocity reaches zero within a substep stops there (`ẋ_i := 0`) if
///   `|F_e,i| ≤ Fs_i` at the end of the substep (read off the last RK4 stage); otherwise it
///   slides on the other way, its velocity corrected for the friction that turned at the
///   zero crossing (interpolated linearly in time).
///
/// A frictionless cart (`Fs_i = 0`) never sticks.
///
/// **End stops** at `±end_stop_m` for every cart are exact inelastic stops: after each
/// substep a cart past its stop is put back on it and its velocity into the stop is zeroed
/// (the ECP 210's hard stops with no rebound). There is no contact stiffness, so nothing for
/// RK4 to go unstable on and no penetration on the substep grid; the impact is resolved to
/// one substep. A cart at rest on a stop while `F_e,i` presses it there stays held.
///
/// **Hold watch**: each [`TruePlant::advance`] also records, on its substep grid, the
/// highest position of cart 0 and the time it spent above a watch level
/// ([`TruePlant::set_watch_level`], [`HoldWatch`]), so that a peak or a short crossing
/// between two control ticks is not missed.
///
/// The state is `[x_0 … x_{n−1}, ẋ_0 … ẋ_{n−1}]`; all buffers are sized in [`TruePlant::new`]
/// so that [`TruePlant::advance`] allocates nothing.
#[derive(Debug, Clone)]
pub struct TruePlant {
    params: PlantParams,
    masses_kg: Vec<f64>,
    /// Static friction levels `Fs_i` \[N\].
    static_n: Vec<f64>,
    state: Vec<f64>,
    /// RK4 stage derivatives k1..k4.
    k: [Vec<f64>; 4],
    /// RK4 stage input `state + scale·k`.
    stage_state: Vec<f64>,
    /// Motor and push forces on each cart at the stage time \[N\].
    external_n: Vec<f64>,
    /// Each cart's friction regime over the current substep.
    friction: Vec<Friction>,
    time_s: f64,
    table: Option<TableState>,
    pushes: Vec<Push>,
    random_pushes: Option<RandomPushState>,
    watch_level_m: f64,
    hold: HoldWatch,
}

/// A cart's friction regime over one substep.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Friction {
    /// At rest over the whole substep: held by static friction or pressed against a stop.
    Held,
    /// Moving (or breaking away) in direction `dir` (±1; 0 only without friction), against
    /// Coulomb friction `−Fc·dir`.
    Slide { dir: f64 },
}

/// What cart 0 did during the last [`TruePlant::advance`], seen on its RK4 substep grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldWatch {
    /// Highest position of cart 0 on the substep grid of the call, both its ends included
    /// \[m\] (NaN if the state is).
    pub peak_x0_m: f64,
    /// Time cart 0 spent above the watch level during the call \[s\], the crossing times
    /// interpolated linearly between substeps.
    pub above_s: f64,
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
        let static_n = params.carts.iter().map(|c| c.static_friction_n()).collect();
        let zeros = || vec![0.0; 2 * n];
        Ok(Self {
            masses_kg,
            static_n,
            state: zeros(),
            k: [zeros(), zeros(), zeros(), zeros()],
            stage_state: zeros(),
            external_n: vec![0.0; n],
            friction: vec![Friction::Slide { dir: 0.0 }; n],
            time_s: 0.0,
            table: disturbances.table.map(TableState::new),
            pushes: disturbances.pushes,
            random_pushes: disturbances.random_pushes.as_ref().map(RandomPushState::new),
            watch_level_m: f64::INFINITY,
            hold: HoldWatch { peak_x0_m: 0.0, above_s: 0.0 },
            params,
        })
    }

    /// Advances the plant by `dt_s` with the motor force held at `motor_force_n` on cart 0
    /// (the zero-order hold of the DAC, spec §8), in `ceil(dt_s·substep_hz)` equal
    /// RK4 substeps. Time-varying disturbances (sines, pushes) are evaluated at each RK4
    /// stage's time; the table noise is held over each substep. Friction events and the end
    /// stops are resolved after each substep, and the [`HoldWatch`] of the call is kept. A
    /// `dt_s` that is not finite and positive leaves the plant unchanged.
    pub fn advance(&mut self, motor_force_n: f64, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let substeps = (dt_s * self.params.substep_hz * (1.0 - SUBSTEP_COUNT_SLACK)).ceil().max(1.0);
        let h_s = dt_s / substeps;
        let t0_s = self.time_s;
        let noise_coefficients = self.table.as_ref().map(|t| t.noise_step_coefficients(h_s));
        let substeps = substeps as u64;
        let mut x0_before = self.state[0];
        let mut hold = HoldWatch { peak_x0_m: x0_before, above_s: 0.0 };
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
            self.settle(h_s);
            if let (Some(table), Some(c)) = (&mut self.table, noise_coefficients) {
                table.step_noise(c);
            }
            let x0 = self.state[0];
            if x0 > hold.peak_x0_m || x0.is_nan() {
                hold.peak_x0_m = x0;
            }
            hold.above_s += time_above(x0_before, x0, self.watch_level_m, h_s);
            x0_before = x0;
        }
        self.hold = hold;
        self.time_s = t0_s + dt_s;
    }

    /// RK4 stage `which` (0-based): the derivative at `state + scale·k[which − 1]` and time
    /// `t_s` into `k[which]`. Stage 0 also decides each cart's friction regime for the
    /// substep, from the forces at its start.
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
        let n = self.masses_kg.len();
        let (x, v) = input.split_at(n);
        let (_, rest) = self.k.split_at_mut(which);
        let (dx, dv) = rest[0].split_at_mut(n);
        other_forces(&self.params, &self.masses_kg, input, &self.external_n, a_b, dv);
        if which == 0 {
            for (i, regime) in self.friction.iter_mut().enumerate() {
                *regime = friction_regime(x[i], v[i], dv[i], self.static_n[i], self.params.end_stop_m);
            }
        }
        for (i, regime) in self.friction.iter().enumerate() {
            match *regime {
                Friction::Held => {
                    dx[i] = 0.0;
                    dv[i] = 0.0;
                }
                Friction::Slide { dir } => {
                    dx[i] = v[i];
                    dv[i] = (dv[i] - self.params.carts[i].coulomb_n * dir) / self.masses_kg[i];
                }
            }
        }
    }

    /// After a substep of length `h_s`: the friction events (a sliding cart that reached
    /// zero velocity sticks or turns) and the end stops.
    fn settle(&mut self, h_s: f64) {
        let n = self.masses_kg.len();
        let (x, v) = self.state.split_at_mut(n);
        // The velocity at the start of the substep (stage 0's dx) and the acceleration at
        // its end (stage 4's dv).
        let (v_start, a_end) = (&self.k[0][..n], &self.k[3][n..]);
        for i in 0..n {
            if let Friction::Slide { dir } = self.friction[i]
                && self.static_n[i] > 0.0
                && dir != 0.0
                && v[i] * dir <= 0.0
            {
                let m = self.masses_kg[i];
                // The friction applied over the substep was −coulomb.
                let coulomb = self.params.carts[i].coulomb_n * dir;
                let other_n = m * a_end[i] + coulomb;
                let dv = v_start[i] - v[i];
                v[i] = if other_n.abs() <= self.static_n[i] || dv == 0.0 {
                    0.0
                } else {
                    // It turned at τ into the substep; from then on friction pushed the
                    // other way.
                    let tau_s = h_s * v_start[i] / dv;
                    let turned = v[i] + 2.0 * coulomb * (h_s - tau_s) / m;
                    if turned * dir < 0.0 { turned } else { 0.0 }
                };
            }
            let stop = self.params.end_stop_m;
            if x[i].abs() > stop {
                x[i] = stop.copysign(x[i]);
                if v[i] * x[i] > 0.0 {
                    v[i] = 0.0;
                }
            }
        }
    }

    /// Sets the level \[m\] that [`HoldWatch::above_s`] measures cart 0 against from the next
    /// [`TruePlant::advance`] on (+∞, never crossed, until set).
    pub fn set_watch_level(&mut self, level_m: f64) {
        self.watch_level_m = level_m;
    }

    /// Cart 0's peak and time above the watch level during the last [`TruePlant::advance`]
    /// (before any: its position now and 0 s).
    pub fn hold_watch(&self) -> HoldWatch {
        self.hold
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

/// A cart's friction regime for the substep starting at position `x_m`, velocity `v_m_s`,
/// with `other_n` the force on it from everything but friction and `static_n` its static
/// friction level.
fn friction_regime(x_m: f64, v_m_s: f64, other_n: f64, static_n: f64, end_stop_m: f64) -> Friction {
    if v_m_s != 0.0 {
        return Friction::Slide { dir: v_m_s.signum() };
    }
    let pressed_on_stop = x_m.abs() >= end_stop_m && other_n * x_m > 0.0;
    if pressed_on_stop || (static_n > 0.0 && other_n.abs() <= static_n) {
        Friction::Held
    } else if other_n > 0.0 {
        Friction::Slide { dir: 1.0 }
    } else if other_n < 0.0 {
        Friction::Slide { dir: -1.0 }
    } else {
        Friction::Slide { dir: 0.0 }
    }
}

/// Time a straight line from `a` to `b` over `h_s` spends above `level`.
fn time_above(a: f64, b: f64, level: f64, h_s: f64) -> f64 {
    match (a > level, b > level) {
        (true, true) => h_s,
        (false, false) => 0.0,
        (true, false) => h_s * (a - level) / (a - b),
        (false, true) => h_s * (b - level) / (b - a),
    }
}

/// Every force on each cart but friction, `F_e,i` of [`TruePlant`] (spec §7 for a chain of
/// carts), from the state `s = [x; ẋ]` into `out_n` \[N\].
fn other_forces(
    params: &PlantParams,
    masses_kg: &[f64],
    s: &[f64],
    external_n: &[f64],
    a_b_m_s2: f64,
    out_n: &mut [f64],
) {
    let n = masses_kg.len();
    let (x, v) = s.split_at(n);
    for (i, (cart, &m)) in params.carts.iter().zip(masses_kg).enumerate() {
        let mut f = external_n[i] - cart.damping_n_s_per_m * v[i] - cart.wall_spring_n_per_m * x[i] - m * a_b_m_s2;
        if i > 0 {
            f -= params.coupling_n_per_m[i - 1] * (x[i] - x[i - 1]);
        }
        if i + 1 < n {
            f -= params.coupling_n_per_m[i] * (x[i] - x[i + 1]);
        }
        out_n[i] = f;
    }
}

#[cfg(test)]
mod tests {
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
