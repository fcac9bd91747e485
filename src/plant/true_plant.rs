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
    /// The case's scripted pushes as configured (from t = 0), for a scenario restart.
    scripted: Vec<Push>,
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
            scripted: disturbances.pushes.clone(),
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

    /// Starts the scripted pushes again from now (the console's scenario restart): those not
    /// yet begun are dropped, and every configured push is scheduled at its time after now.
    /// Pushes under way finish; the table and the random pushes run on, on the plant's clock.
    pub fn restart_scenario(&mut self) {
        let now = self.time_s;
        self.pushes.retain(|p| p.start_s <= now);
        self.pushes.extend(self.scripted.iter().map(|p| Push { start_s: now + p.start_s, ..*p }));
    }

    /// A push starting now (the experimenter's hand, from the console), on top of the scheduled
    /// disturbances: `force_n` \[N\] on cart index `cart` for `duration_s` \[s\].
    /// `cart` is not checked here: an index past the last cart panics at the next `advance`.
    pub fn push_now(&mut self, cart: usize, force_n: f64, duration_s: f64) {
        self.pushes.push(Push { cart, start_s: self.time_s, duration_s, force_n });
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
#[path = "true_plant_tests.rs"]
mod tests;
