//! The non-causal smoothing differentiator of spec §10.2: Savitzky–Golay, a least-squares
//! quadratic over `2M + 1` samples centred on each tick, giving the smoothed position, the
//! velocity and the acceleration at the centre; the same local fit's kernel applied to the
//! held force (so that the force and the acceleration are averaged alike); and the two error
//! terms the bound adds: the quantisation's hard bound and the smoothing bias by a Richardson
//! comparison of two widths.

/// One Savitzky–Golay window: the weights of the three estimates on samples `−M..=M` and the
/// weights of the held force over the periods `[iT, (i+1)T]`, `i = −M..M−1`.
#[derive(Debug, Clone, PartialEq)]
pub struct SavitzkyGolay {
    /// The half-width `M` \[ticks\] (at least 1): the window spans `2M + 1` samples.
    pub half_width: usize,
    /// The sample period `T` the weights are scaled for \[s\].
    pub period_s: f64,
    /// Weights of the smoothed position (dimensionless).
    pub position: Vec<f64>,
    /// Weights of the velocity \[1/s\].
    pub velocity: Vec<f64>,
    /// Weights of the acceleration \[1/s²\].
    pub acceleration: Vec<f64>,
    /// Weights of the force held over each period (they sum to 1), index `i + M`.
    pub hold: Vec<f64>,
    /// Weights on the positions `−M..=M` of the velocity averaged by the acceleration's kernel,
    /// `∫ K(τ) ẋ(t + τ) dτ` \[1/s\] (spec §10.2).
    pub held_velocity: Vec<f64>,
}

impl SavitzkyGolay {
    /// The quadratic fit over `2M + 1` samples `period_s` apart (`M ≥ 1`). For the position
    /// and the acceleration a cubic over a symmetric window has the same weights, so those are
    /// exact on cubics; the velocity on quadratics.
    pub fn new(half_width: usize, period_s: f64) -> Self {
        let m = half_width.max(1) as i64;
        // Gram matrix of the basis [1, j, j²] over the window; its inverse maps each sample to
        // the fitted coefficients.
        let (mut s0, mut s2, mut s4) = (0.0, 0.0, 0.0);
        for j in -m..=m {
            let j = j as f64;
            s0 += 1.0;
            s2 += j * j;
            s4 += j * j * j * j;
        }
        // [[s0, 0, s2], [0, s2, 0], [s2, 0, s4]]: the odd row decouples.
        let det = s0 * s4 - s2 * s2;
        let t = period_s;
        let mut sg = Self {
            half_width: m as usize,
            period_s,
            position: Vec::with_capacity(2 * m as usize + 1),
            velocity: Vec::with_capacity(2 * m as usize + 1),
            acceleration: Vec::with_capacity(2 * m as usize + 1),
            hold: Vec::with_capacity(2 * m as usize),
            held_velocity: Vec::with_capacity(2 * m as usize + 1),
        };
        for j in -m..=m {
            let j = j as f64;
            let a0 = (s4 - s2 * j * j) / det;
            let a2 = (s0 * j * j - s2) / det;
            sg.position.push(a0);
            sg.velocity.push(j / s2 / t);
            sg.acceleration.push(2.0 * a2 / (t * t));
        }
        // spec §10.2: the acceleration estimate is Σ c_j x(t + jT) = ∫ K(τ) ẍ(t + τ) dτ with the
        // Peano kernel K(τ) = Σ_{jT > τ} c_j (jT − τ) for τ > 0 (and its mirror for τ < 0);
        // integrated over one period it weighs the force held there.
        let c = |j: i64| sg.acceleration[(j + m) as usize];
        for i in -m..m {
            let w = if i >= 0 {
                ((i + 1)..=m).map(|j| c(j) * (j - i) as f64 - 0.5 * c(j)).sum::<f64>()
            } else {
                (-m..=i).map(|j| c(j) * (i - j) as f64 + 0.5 * c(j)).sum::<f64>()
            };
            sg.hold.push(w * t * t);
        }
        // The kernel at the ticks, K(iT) (zero at ±MT). K is linear over each period, so by
        // parts ∫ K ẋ = −Σ_i (K_{i+1} − K_i)/T ∫_period x, and the trapezoid's ∫ x ≈ T (x_i +
        // x_{i+1})/2 errs by T³ ẍ/12 per period, which cancels with Σ (K_{i+1} − K_i) = 0 for a
        // constant ẍ: what is left follows the changes of ẍ, O(T²) m/s. Smoothing the velocity first (the
        // window's own velocity estimate per period) would average it twice, and bias the
        // damping by the double window's curvature.
        let kernel_at = |i: i64| -> f64 {
            if i.abs() >= m {
                0.0
            } else if i >= 0 {
                ((i + 1)..=m).map(|j| c(j) * (j - i) as f64).sum::<f64>() * t
            } else {
                (-m..i).map(|j| c(j) * (i - j) as f64).sum::<f64>() * t
            }
        };
        for l in -m..=m {
            sg.held_velocity.push(-0.5 * (kernel_at(l + 1) - kernel_at(l - 1)));
        }
        sg
    }

    /// The window for a half-width in seconds at this period (at least one sample each side).
    pub fn for_half_width_s(half_width_s: f64, period_s: f64) -> Self {
        Self::new(((half_width_s / period_s).round() as usize).max(1), period_s)
    }

    /// The hard bound on the acceleration error from positions each within `±e_m` of the
    /// truth (an encoder rounds to within half a count): `e_m Σ|c_j|` \[m/s²\].
    pub fn acceleration_error_bound(&self, e_m: f64) -> f64 {
        e_m * self.acceleration.iter().map(|c| c.abs()).sum::<f64>()
    }

    /// The standard deviation of the acceleration from independent position noise of RMS
    /// `sigma_m`: `σ ‖c‖₂` \[m/s²\].
    pub fn acceleration_noise_rms(&self, sigma_m: f64) -> f64 {
        sigma_m * self.acceleration.iter().map(|c| c * c).sum::<f64>().sqrt()
    }

    /// The leading smoothing bias of the acceleration per unit fourth derivative,
    /// `Σ c_j (jT)⁴ / 24` \[s²\]: `ẍ̂ − ẍ ≈ β x⁽⁴⁾` (the odd and the quadratic terms cancel).
    pub fn bias_per_fourth_derivative(&self) -> f64 {
        let m = self.half_width as i64;
        (-m..=m).map(|j| self.acceleration[(j + m) as usize] * (j as f64 * self.period_s).powi(4) / 24.0).sum()
    }

    /// The three estimates at sample `k` of `x` (`None` if the window leaves the data):
    /// `(position, velocity, acceleration)`.
    pub fn estimate(&self, x: &[f64], k: usize) -> Option<(f64, f64, f64)> {
        let m = self.half_width;
        if k < m || k + m >= x.len() {
            return None;
        }
        let w = &x[k - m..=k + m];
        let dot = |c: &[f64]| c.iter().zip(w).map(|(c, x)| c * x).sum::<f64>();
        Some((dot(&self.position), dot(&self.velocity), dot(&self.acceleration)))
    }

    /// The velocity averaged by the acceleration's own kernel at sample `k`, from the
    /// positions alone (`None` if the window leaves the data).
    pub fn held_velocity(&self, x: &[f64], k: usize) -> Option<f64> {
        let m = self.half_width;
        if k < m || k + m >= x.len() {
            return None;
        }
        Some(self.held_velocity.iter().zip(&x[k - m..=k + m]).map(|(w, x)| w * x).sum())
    }

    /// The force averaged by the acceleration's own kernel at sample `k`, where `u[j]` is held
    /// over `[t_j, t_{j+1}]` (`None` if the window leaves the data).
    pub fn held_force(&self, u: &[f64], k: usize) -> Option<f64> {
        let m = self.half_width;
        if k < m || k + m > u.len() {
            return None;
        }
        Some(self.hold.iter().zip(&u[k - m..k + m]).map(|(w, u)| w * u).sum())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_on_a_cubic() {
        let t = 1e-3;
        let sg = SavitzkyGolay::new(12, t);
        let x: Vec<f64> = (0..200)
            .map(|k| {
                let s = k as f64 * t;
                0.01 + 0.2 * s - 3.0 * s * s + 40.0 * s * s * s
            })
            .collect();
        // The velocity is a quadratic's slope: exact on quadratics (odd terms do not cancel).
        let quad: Vec<f64> = (0..200).map(|k| 0.01 + 0.2 * (k as f64 * t) - 3.0 * (k as f64 * t).powi(2)).collect();
        for k in [12, 50, 187] {
            let s = k as f64 * t;
            let (p, _, a) = sg.estimate(&x, k).unwrap();
            assert!((p - x[k]).abs() < 1e-13);
            assert!((a - (-6.0 + 240.0 * s)).abs() < 1e-7, "{a}");
            let (_, v, _) = sg.estimate(&quad, k).unwrap();
            assert!((v - (0.2 - 6.0 * s)).abs() < 1e-10, "{v}");
        }
        assert_eq!(sg.estimate(&x, 11), None);
        assert_eq!(sg.estimate(&x, 188), None);
    }

    #[test]
    fn sinusoid_matches_the_closed_form_gain_and_its_bias() {
        // Σ c_j A sin(ω(t + jT)) = A sin(ωt) Σ c_j cos(ωjT) (c is symmetric): the estimate is
        // the true acceleration times a known gain, whose leading error is β ω⁴.
        let (t, amp, w) = (1e-3, 0.004, std::f64::consts::TAU * 6.0);
        let sg = SavitzkyGolay::new(15, t);
        let gain: f64 =
            (0..sg.acceleration.len()).map(|i| sg.acceleration[i] * (w * (i as f64 - 15.0) * t).cos()).sum::<f64>();
        let x: Vec<f64> = (0..400).map(|k| amp * (w * k as f64 * t).sin()).collect();
        for k in [40, 123, 300] {
            let (_, _, a) = sg.estimate(&x, k).unwrap();
            let s = (w * k as f64 * t).sin();
            assert!((a - amp * s * gain).abs() < 1e-10);
            let truth = -amp * w * w * s;
            let predicted_bias = sg.bias_per_fourth_derivative() * amp * w.powi(4) * s;
            assert!(((a - truth) - predicted_bias).abs() < 0.1 * predicted_bias.abs() + 1e-12);
        }
        // The gain is below one: smoothing shrinks fast accelerations.
        assert!(gain / (-w * w) < 1.0 && gain / (-w * w) > 0.9);
    }

    #[test]
    fn quantised_positions_stay_within_the_hard_bound() {
        let t = 1e-3;
        let q = 0.0706 / 16_000.0;
        let sg = SavitzkyGolay::new(10, t);
        let truth = |s: f64| 0.003 * (9.0 * s).sin() + 0.001 * (31.0 * s).cos();
        let x: Vec<f64> = (0..3000).map(|k| (truth(k as f64 * t) / q).round() * q).collect();
        let exact: Vec<f64> = (0..3000).map(|k| truth(k as f64 * t)).collect();
        let bound = sg.acceleration_error_bound(q / 2.0);
        let mut worst = 0.0f64;
        for k in 10..2990 {
            let (_, _, a) = sg.estimate(&x, k).unwrap();
            let (_, _, a0) = sg.estimate(&exact, k).unwrap();
            worst = worst.max((a - a0).abs());
        }
        assert!(worst <= bound, "{worst} > {bound}");
        // The bound is attainable in order of magnitude, not a formality.
        assert!(worst > 0.1 * bound, "{worst} ≪ {bound}");
        assert!(sg.acceleration_noise_rms(q / 12f64.sqrt()) < bound);
    }

    #[test]
    fn held_force_is_the_acceleration_kernel_exactly() {
        // A free mass under a force held per period: the positions are exact (no integration
        // error), and the acceleration estimate equals the kernel-weighted force over m.
        let (t, m) = (1e-3, 0.77);
        for half in [1, 3, 20] {
            let sg = SavitzkyGolay::new(half, t);
            assert!((sg.hold.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let u: Vec<f64> =
                (0..500).map(|k| (k as f64 * 0.37).sin() * 5.0 + if k % 7 == 0 { 3.0 } else { 0.0 }).collect();
            let (mut x, mut v) = (vec![0.0; 501], 0.0);
            for k in 0..500 {
                x[k + 1] = x[k] + v * t + u[k] * t * t / (2.0 * m);
                v += u[k] * t / m;
            }
            for k in [half, 100, 499 - half] {
                let (_, _, a) = sg.estimate(&x, k).unwrap();
                let f = sg.held_force(&u, k).unwrap();
                assert!((a - f / m).abs() < 1e-8 * (1.0 + a.abs()), "M = {half}, k = {k}: {a} vs {}", f / m);
            }
        }
    }

    #[test]
    fn held_velocity_closes_the_damped_law_between_the_averages() {
        // m ẍ + c ẋ = u holds at every instant, so between kernel averages too: with the exact
        // ZOH step of a damped cart, m·acc + c·held_velocity = held_force up to the trapezoid's
        // error — where the window's own velocity estimate, averaged again, is off by far more.
        let (t, m, c): (f64, f64, f64) = (1e-3, 0.77, 2.0);
        let a = c / m;
        let phi = (-a * t).exp();
        let gamma = (1.0 - phi) / a;
        let u: Vec<f64> =
            (0..600).map(|k| 8.0 * (k as f64 * 0.05).sin() + if k % 5 == 0 { 2.0 } else { -0.5 }).collect();
        let (mut x, mut v) = (vec![0.0; 601], 0.1);
        for k in 0..600 {
            let w = u[k] / m;
            x[k + 1] = x[k] + gamma * v + (t - gamma) / a * w;
            v = phi * v + gamma * w;
        }
        for half in [2, 15] {
            let sg = SavitzkyGolay::new(half, t);
            assert!(sg.held_velocity.iter().sum::<f64>().abs() < 1e-9);
            for k in [2 * half + 1, 300, 598 - 2 * half] {
                let (_, _, acc) = sg.estimate(&x, k).unwrap();
                let vel = sg.held_velocity(&x, k).unwrap();
                let f = sg.held_force(&u, k).unwrap();
                let err = m * acc + c * vel - f;
                // The trapezoid errs by T² ẍ/12 per period, and ẍ jumps with the force every period
                // here: a few 1e-4 N against forces of ~10 N.
                assert!(err.abs() < 2.5e-4, "M = {half}, k = {k}: residual {err} N");
                // The double-smoothed alternative the fit used before.
                let twice: f64 = (0..2 * half)
                    .map(|i| {
                        let j = k + i - half;
                        sg.hold[i] * 0.5 * (sg.estimate(&x, j).unwrap().1 + sg.estimate(&x, j + 1).unwrap().1)
                    })
                    .sum();
                if half == 15 {
                    assert!((c * (twice - vel)).abs() > 10.0 * err.abs(), "M = {half}, k = {k}");
                }
            }
        }
    }
}
