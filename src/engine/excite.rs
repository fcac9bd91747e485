//! The excitation session (spec §10.1): `x_d` moved along a multisine or a chirp so that a
//! recording holds enough excitation to identify the nominal model and the Δ bounds from
//! (`crate::identify`). Owns the signal's description ([`Excitation`], what a script step
//! says), its checks, and its evaluation per tick ([`ExcitationSignal`], precomputed when the
//! intent is applied: a sum of at most [`MAX_TONES`] sines per tick, no allocation).
//!
//! Safe by construction: the set point never leaves `[center − amplitude, center + amplitude]`
//! (the tones' amplitudes sum to `amplitude`, the taper only shrinks them), which must lie
//! below `x_max` and inside the travel limit, and only a robust controller with a barrier may
//! be in charge; the barrier still holds `x_max` whatever the cart does.

use std::f64::consts::{PI, TAU};
use std::fmt;

/// The most tones of a multisine.
pub const MAX_TONES: usize = 16;

/// The shape of the set point's motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalKind {
    /// `tones` sines at integer multiples of `f_min`, log-spaced up to `f_max`, equal
    /// amplitudes, Schroeder phases (a low crest factor: the motion uses the amplitude well).
    Multisine,
    /// A logarithmic sweep from `f_min` to `f_max` over the whole duration.
    Chirp,
}

impl SignalKind {
    /// The kind's name in scripts and messages: `multisine` or `chirp`.
    pub fn name(self) -> &'static str {
        match self {
            SignalKind::Multisine => "multisine",
            SignalKind::Chirp => "chirp",
        }
    }
}

/// What an excitation step asks for (SI; a small `Copy` value, as every intent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// The shape of the set point's motion: a multisine or a chirp.
    pub signal: SignalKind,
    /// The set point's centre \[m\].
    pub center_m: f64,
    /// The largest excursion of `x_d` from the centre \[m\].
    pub amplitude_m: f64,
    /// The band \[Hz\]: the lowest tone (the multisine's period is `1/f_min`) and the highest.
    pub f_min_hz: f64,
    /// The band's top \[Hz\]: a multisine's highest tone is at most this, a chirp ends at it.
    pub f_max_hz: f64,
    /// Length \[s\]; `x_d` returns to the value it had before when it ends.
    pub duration_s: f64,
    /// Tones of a multisine (1..=[`MAX_TONES`]).
    pub tones: u8,
}

impl fmt::Display for Excitation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "excite {} ±{} mm about {} mm, {}–{} Hz for {} s",
            self.signal.name(),
            self.amplitude_m * 1e3,
            self.center_m * 1e3,
            self.f_min_hz,
            self.f_max_hz,
            self.duration_s
        )?;
        if self.signal == SignalKind::Multisine {
            write!(f, " ({} tones)", self.tones)?;
        }
        Ok(())
    }
}

impl Excitation {
    /// Why this excitation cannot run at `rate_hz` with the safe set `x1 ≤ x_max` inside the
    /// travel limit `±x_hard_m`; `None` if it can.
    pub fn check(&self, rate_hz: f64, x_max: f64, x_hard_m: f64) -> Option<String> {
        let mm = |m: f64| format!("{:.2} mm", m * 1e3);
        let finite = [self.center_m, self.amplitude_m, self.f_min_hz, self.f_max_hz, self.duration_s];
        if finite.iter().any(|v| !v.is_finite()) {
            return Some("every value must be a finite number".into());
        }
        if self.amplitude_m <= 0.0 {
            return Some(format!("amplitude_m must be > 0, got {}", self.amplitude_m));
        }
        if self.center_m + self.amplitude_m >= x_max {
            return Some(format!(
                "x_d would reach {} (center_m + amplitude_m), at or above x_max = {}: the set point must stay below the limit",
                mm(self.center_m + self.amplitude_m),
                mm(x_max)
            ));
        }
        if self.center_m.abs() + self.amplitude_m >= x_hard_m {
            return Some(format!(
                "x_d would reach {} from centre, beyond the travel limit ±{}",
                mm(self.center_m.abs() + self.amplitude_m),
                mm(x_hard_m)
            ));
        }
        if !(self.f_min_hz > 0.0 && self.f_max_hz > self.f_min_hz) {
            return Some(format!(
                "the band must be 0 < f_min_hz < f_max_hz, got {}–{} Hz",
                self.f_min_hz, self.f_max_hz
            ));
        }
        // Ten ticks per period of the fastest tone: slower than that the hold distorts it.
        if self.f_max_hz > rate_hz / 10.0 {
            return Some(format!(
                "f_max_hz = {} is above a tenth of the loop rate ({} Hz)",
                self.f_max_hz,
                rate_hz / 10.0
            ));
        }
        // Four periods of the slowest tone at least (README, "Identifying Δ bounds").
        if self.duration_s < 4.0 / self.f_min_hz {
            return Some(format!(
                "duration_s = {} is shorter than four periods of f_min_hz ({} s)",
                self.duration_s,
                4.0 / self.f_min_hz
            ));
        }
        if self.signal == SignalKind::Multisine && !(1..=MAX_TONES as u8).contains(&self.tones) {
            return Some(format!("tones must be 1 to {MAX_TONES}, got {}", self.tones));
        }
        None
    }
}

/// An excitation in progress (the engine's): its signal, when it started, and the `x_d` it
/// returns to.
#[derive(Debug, Clone, Copy)]
pub(super) struct RunningExcitation {
    pub(super) signal: ExcitationSignal,
    pub(super) t0_s: f64,
    pub(super) x_d_before_m: f64,
}

impl RunningExcitation {
    /// `x_d` at session time `t_s`, or `None` once the excitation is over.
    pub(super) fn x_d_at(&self, t_s: f64) -> Option<f64> {
        let t = t_s - self.t0_s;
        (t <= self.signal.spec().duration_s).then(|| self.signal.x_d(t))
    }
}

/// An excitation ready to evaluate: tone frequencies, amplitudes and phases precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExcitationSignal {
    spec: Excitation,
    n: usize,
    freq_hz: [f64; MAX_TONES],
    amp_m: [f64; MAX_TONES],
    phase: [f64; MAX_TONES],
    /// Raised-cosine fade in and out \[s\]: no step in `x_d` at either end.
    fade_s: f64,
}

impl ExcitationSignal {
    /// `spec` ready to evaluate: its tones (harmonics of `f_min`, Schroeder phases) and its fade
    /// computed; `spec` is taken as given (`Excitation::check` judges it).
    pub fn new(spec: Excitation) -> Self {
        let mut s = Self {
            spec,
            n: 0,
            freq_hz: [0.0; MAX_TONES],
            amp_m: [0.0; MAX_TONES],
            phase: [0.0; MAX_TONES],
            fade_s: (spec.duration_s / 10.0).min(2.0),
        };
        if spec.signal == SignalKind::Multisine {
            // Integer harmonics of f_min, log-spaced: the sum repeats every 1/f_min, so a
            // session of whole periods sees every tone an integer number of times.
            let n_max = usize::from(spec.tones).clamp(1, MAX_TONES);
            let top = (spec.f_max_hz / spec.f_min_hz).floor().max(1.0);
            let mut last = 0.0;
            for i in 0..n_max {
                let frac = if n_max > 1 { i as f64 / (n_max - 1) as f64 } else { 0.0 };
                let k = top.powf(frac).round().max(last + 1.0);
                if k > top {
                    break;
                }
                s.freq_hz[s.n] = k * spec.f_min_hz;
                last = k;
                s.n += 1;
            }
            // Equal amplitudes summing to the amplitude (the bound on |x_d − centre|), phases
            // after Schroeder (1970): φ_i = −π i (i − 1) / n, i counted from 1.
            for i in 0..s.n {
                s.amp_m[i] = spec.amplitude_m / s.n as f64;
                s.phase[i] = -PI * (i * (i + 1)) as f64 / s.n as f64;
            }
        }
        s
    }

    /// The excitation this signal was built from.
    pub fn spec(&self) -> &Excitation {
        &self.spec
    }

    /// The tones of a multisine `(f [Hz], amplitude [m])` (none for a chirp).
    pub fn tones(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        (0..self.n).map(|i| (self.freq_hz[i], self.amp_m[i]))
    }

    /// `x_d` at `t_s` seconds into the excitation; the centre outside `[0, duration]`.
    pub fn x_d(&self, t_s: f64) -> f64 {
        let e = &self.spec;
        if !(0.0..=e.duration_s).contains(&t_s) {
            return e.center_m;
        }
        let fade = |u: f64| if u >= self.fade_s { 1.0 } else { 0.5 - 0.5 * (PI * u / self.fade_s).cos() };
        let taper = fade(t_s).min(fade(e.duration_s - t_s));
        let wave = match e.signal {
            SignalKind::Multisine => {
                (0..self.n).map(|i| self.amp_m[i] * (TAU * self.freq_hz[i] * t_s + self.phase[i]).sin()).sum::<f64>()
            }
            SignalKind::Chirp => {
                // Instantaneous frequency f_min·e^(t/L), L = D / ln(f_max/f_min).
                let l = e.duration_s / (e.f_max_hz / e.f_min_hz).ln();
                e.amplitude_m * (TAU * e.f_min_hz * l * ((t_s / l).exp() - 1.0)).sin()
            }
        };
        e.center_m + taper * wave
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn multisine() -> Excitation {
        Excitation {
            signal: SignalKind::Multisine,
            center_m: 0.0,
            amplitude_m: 0.005,
            f_min_hz: 0.5,
            f_max_hz: 8.0,
            duration_s: 20.0,
            tones: 8,
        }
    }

    #[test]
    fn the_set_point_never_leaves_its_band_and_ends_at_the_centre() {
        for signal in [SignalKind::Multisine, SignalKind::Chirp] {
            let e = Excitation { signal, center_m: 0.001, ..multisine() };
            let s = ExcitationSignal::new(e);
            let mut peak = 0.0f64;
            for k in 0..=20_000 {
                let x = s.x_d(k as f64 * 1e-3);
                peak = peak.max((x - e.center_m).abs());
            }
            assert!(peak <= e.amplitude_m + 1e-15, "{signal:?}: {peak}");
            // The multisine's Schroeder phases use most of the amplitude; the chirp all of it.
            assert!(peak > 0.5 * e.amplitude_m, "{signal:?}: {peak}");
            assert_eq!(s.x_d(0.0), e.center_m);
            assert!((s.x_d(e.duration_s) - e.center_m).abs() < 1e-18);
            assert_eq!(s.x_d(e.duration_s + 1.0), e.center_m);
        }
    }

    #[test]
    fn multisine_tones_are_distinct_harmonics_of_f_min_inside_the_band() {
        let s = ExcitationSignal::new(multisine());
        let f: Vec<f64> = s.tones().map(|(f, _)| f).collect();
        assert_eq!(f.first(), Some(&0.5));
        assert_eq!(f.last(), Some(&8.0));
        for w in f.windows(2) {
            assert!(w[1] > w[0]);
            assert!(((w[1] / 0.5) - (w[1] / 0.5).round()).abs() < 1e-12);
        }
        let total: f64 = s.tones().map(|(_, a)| a).sum();
        assert!((total - 0.005).abs() < 1e-15);
    }

    #[test]
    fn checks_name_what_is_wrong() {
        let e = multisine();
        assert_eq!(e.check(1000.0, 0.01, 0.03), None);
        let why = |e: Excitation| e.check(1000.0, 0.01, 0.03).unwrap_or_default();
        assert!(why(Excitation { center_m: 0.006, ..e }).contains("x_max"));
        assert!(why(Excitation { center_m: -0.027, ..e }).contains("travel limit"));
        assert!(why(Excitation { f_max_hz: 200.0, ..e }).contains("tenth of the loop rate"));
        assert!(why(Excitation { duration_s: 4.0, ..e }).contains("four periods"));
        assert!(why(Excitation { f_min_hz: 9.0, ..e }).contains("band"));
        assert!(why(Excitation { amplitude_m: 0.0, ..e }).contains("amplitude_m"));
        assert!(why(Excitation { tones: 0, ..e }).contains("tones"));
        assert!(why(Excitation { duration_s: f64::NAN, ..e }).contains("finite"));
    }
}
