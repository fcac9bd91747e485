//! The built-in simulated rig: the true plant (`plant`) behind the same integers a bridge
//! exchanges — encoder counts in, DAC codes out — so the console cannot tell it from the
//! hardware. Owns the plant-side actuator and encoders, the optional compute delay and the
//! sample clock.

use crate::backend::{self, Backend, BackendPacing, GroundTruth, LinkError, PushError, SampleSource, SimControls};
use crate::plant::{DriveChain, Encoder, OneTickDelay, PlantError, TruePlant};
use crate::rig::{Rig, SimSpec};
use crate::vocab::{Command, MAX_CHANNELS, Sample, Truth};

/// The strongest push the console may give \[N\] (a firm hand on the ECP-210's cart).
pub const MAX_PUSH_N: f64 = 200.0;
/// The longest push \[s\].
pub const MAX_PUSH_S: f64 = 2.0;

/// A simulated rig stepping in lock-step with the caller.
pub struct SimRig {
    plant: TruePlant,
    actuator: DriveChain,
    encoders: [Encoder; MAX_CHANNELS],
    delay: Option<OneTickDelay>,
    channels: usize,
    seq: u32,
    /// The DAC code acting on the plant now (after the delay line).
    applied_dac: i32,
}

impl SimRig {
    /// Builds the rig's simulated plant. `rig.sim` must be present.
    pub fn new(rig: &Rig) -> Result<Self, PlantError> {
        let spec: &SimSpec = rig.sim.as_ref().ok_or(PlantError::NotSimulated)?;
        let conv = &rig.conv;
        let actuator = DriveChain {
            n_per_volt: conv.n_per_volt,
            dac_bits: conv.dac_bits,
            v_max: conv.dac_full_scale_v,
            force_limit_n: conv.force_limit_n,
        };
        actuator.validate()?;
        // The plant-side encoder counts in the cart's own direction; the rig's sign says how
        // the console must read it, so the simulated counts carry that sign.
        let encoders = std::array::from_fn(|ch| {
            Encoder::new(
                conv.counts_per_m[ch],
                spec.encoder_noise_counts_rms,
                spec.encoder_seed.wrapping_add(ch as u64),
            )
        });
        Ok(Self {
            plant: TruePlant::new(spec.plant.clone(), spec.disturbances.clone())?,
            actuator,
            encoders,
            delay: (spec.compute_delay_ticks == 1).then(OneTickDelay::new),
            channels: conv.channels,
            seq: 0,
            applied_dac: 0,
        })
    }

    /// Reads the encoders now.
    pub fn sample(&mut self, sign: &[f64; MAX_CHANNELS]) -> Sample {
        let mut counts = [0i32; MAX_CHANNELS];
        let x = self.plant.positions_m();
        for ch in 0..self.channels {
            counts[ch] = (sign[ch] as i64 * self.encoders[ch].read(x[ch])) as i32;
        }
        let s = Sample {
            seq: self.seq,
            t_us: (self.plant.time_s() * 1e6).round() as u64,
            counts,
            channels: self.channels as u8,
            status: 0,
        };
        self.seq = self.seq.wrapping_add(1);
        s
    }

    /// Holds DAC code `dac` for `dt_s` seconds (after the optional one-tick delay).
    pub fn apply(&mut self, dac: i32, dt_s: f64) {
        let code = match &mut self.delay {
            Some(d) => d.push(dac),
            None => dac,
        };
        self.hold(code, dt_s);
    }

    /// Drops the command still waiting in the delay line and holds 0 for `dt_s`: the motor
    /// is undriven from now, not one tick later.
    pub fn stop(&mut self, dt_s: f64) {
        if let Some(d) = &mut self.delay {
            *d = OneTickDelay::new();
        }
        self.hold(0, dt_s);
    }

    /// Every cart at rest at 0 and the motor undriven; time and disturbances carry on.
    pub fn rehome(&mut self) {
        if let Some(d) = &mut self.delay {
            *d = OneTickDelay::new();
        }
        self.applied_dac = 0;
        let zeros = vec![0.0; self.plant.n_carts()];
        self.plant.set_state(&zeros, &zeros);
    }

    /// The case's scripted pushes again from now ([`TruePlant::restart_scenario`]).
    pub fn restart_scenario(&mut self) {
        self.plant.restart_scenario();
    }

    /// A push starting now, checked: an existing cart, at most [`MAX_PUSH_N`], at most
    /// [`MAX_PUSH_S`].
    pub fn push(&mut self, cart: usize, force_n: f64, duration_s: f64) -> Result<(), PushError> {
        let n = self.plant.n_carts();
        if cart >= n {
            return Err(PushError::NoSuchCart { cart: cart + 1, carts: n });
        }
        if !(force_n.is_finite() && force_n.abs() <= MAX_PUSH_N) {
            return Err(PushError::Force { force_n, limit_n: MAX_PUSH_N });
        }
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_PUSH_S) {
            return Err(PushError::Duration { duration_s, limit_s: MAX_PUSH_S });
        }
        self.plant.push_now(cart, force_n, duration_s);
        Ok(())
    }

    /// The DAC code acting on the plant now.
    pub fn applied_dac(&self) -> i32 {
        self.applied_dac
    }

    /// Holds DAC code `dac` for `dt_s` seconds, bypassing the compute-delay line: for the
    /// bridge emulator, where the delay is the link's own (its commands act when they arrive).
    pub fn hold(&mut self, dac: i32, dt_s: f64) {
        self.applied_dac = dac;
        self.plant.advance(self.actuator.counts_to_force(dac), dt_s);
    }

    /// The true plant behind the rig: its state, time and hold watch.
    pub fn plant(&self) -> &TruePlant {
        &self.plant
    }

    /// The level \[m\] the plant's hold watch measures cart 1 against (`TruePlant::set_watch_level`).
    pub fn set_watch_level(&mut self, level_m: f64) {
        self.plant.set_watch_level(level_m);
    }
}

/// The simulated rig as an engine backend: each `send` holds the command for one control
/// period and advances the plant; `recv` samples the encoders now.
pub struct SimBackend {
    rig: SimRig,
    sign: [f64; MAX_CHANNELS],
    period_s: f64,
    label: String,
}

impl SimBackend {
    /// A simulated `rig` as a backend sampled at `rate_hz` \[Hz\], each command held for one period;
    /// `label` is what `describe` returns.
    pub fn new(rig: &Rig, rate_hz: f64, label: impl Into<String>) -> Result<Self, PlantError> {
        Ok(Self { rig: SimRig::new(rig)?, sign: rig.conv.sign, period_s: 1.0 / rate_hz, label: label.into() })
    }
    /// The simulated rig behind this backend.
    pub fn sim(&self) -> &SimRig {
        &self.rig
    }
}

impl SampleSource for SimBackend {
    fn pacing(&self) -> BackendPacing {
        BackendPacing::Host
    }
    fn recv(&mut self, _deadline: std::time::Instant) -> Result<Option<Sample>, LinkError> {
        Ok(Some(self.rig.sample(&self.sign)))
    }
}

impl backend::Actuator for SimBackend {
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        // Like the bridge firmware: a command that is not armed drives nothing.
        self.rig.apply(if cmd.armed { cmd.dac } else { 0 }, self.period_s);
        Ok(())
    }
}

impl GroundTruth for SimBackend {
    fn truth(&self) -> Truth {
        let p = self.rig.plant();
        let n = p.n_carts().min(MAX_CHANNELS);
        let hold = p.hold_watch();
        let mut t = Truth {
            carts: n as u8,
            x_m: [0.0; MAX_CHANNELS],
            v_m_s: [0.0; MAX_CHANNELS],
            x1_peak_m: hold.peak_x0_m,
            above_s: hold.above_s,
            table_accel_m_s2: p.table_accel_m_s2(p.time_s()),
        };
        t.x_m[..n].copy_from_slice(&p.positions_m()[..n]);
        t.v_m_s[..n].copy_from_slice(&p.velocities_m_s()[..n]);
        t
    }
    fn watch_level(&mut self, level_m: f64) {
        self.rig.set_watch_level(level_m);
    }
}

impl Backend for SimBackend {
    fn describe(&self) -> String {
        self.label.clone()
    }
    fn stop(&mut self, _last_seq: u32, _brake: bool) -> Result<(), LinkError> {
        // Not the default (a zero command through `send`): with a compute delay the command
        // before it would still act for a period.
        self.rig.stop(self.period_s);
        Ok(())
    }
    fn ground_truth(&self) -> Option<&dyn GroundTruth> {
        Some(self)
    }
    fn sim_controls(&mut self) -> Option<&mut dyn SimControls> {
        Some(self)
    }
    fn ground_truth_mut(&mut self) -> Option<&mut dyn GroundTruth> {
        Some(self)
    }
}

impl SimControls for SimBackend {
    fn rehome(&mut self) {
        self.rig.rehome();
    }
    fn push(&mut self, cart: usize, force_n: f64, duration_s: f64) -> Result<(), PushError> {
        self.rig.push(cart, force_n, duration_s)
    }
    fn restart_scenario(&mut self) {
        self.rig.restart_scenario();
    }
}
