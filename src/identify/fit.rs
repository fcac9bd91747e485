//! Least squares on the pre-control law (spec §10.3): the force held over the
//! differentiator's window regressed on the acceleration, the velocity, the position and
//! the sign of the velocity, `ū = m ẍ + c ẋ + k x + F_c sgn(ẋ)`, with the conditioning of the
//! regressors and two standard errors (the classical one, and one from interleaved batches
//! that does not assume independent residuals).

use nalgebra::{Matrix4, SymmetricEigen, Vector4};

/// The regressors' names, in column order (for refusals).
pub const COLUMNS: [&str; 4] = ["acceleration", "velocity", "position", "sgn(velocity)"];

/// One row: the regressors and the force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The acceleration `ẍ` (in `identify`, averaged by the differentiator's kernel) \[m/s²\].
    pub acc_m_s2: f64,
    /// The velocity `ẋ`, averaged alike \[m/s\].
    pub vel_m_s: f64,
    /// The position `x`, averaged alike \[m\].
    pub pos_m: f64,
    /// The Coulomb regressor: `sgn(ẋ)`, or its average over the differentiator's kernel.
    pub sgn: f64,
    /// The force acting `ū`, averaged alike: the regressand \[N\].
    pub force_n: f64,
}

impl Row {
    fn x(&self) -> Vector4<f64> {
        Vector4::new(self.acc_m_s2, self.vel_m_s, self.pos_m, self.sgn)
    }
}

/// The fitted law `ū = m ẍ + c ẋ + k x + F_c sgn(ẋ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// `[m, c, k, F_c]` (kg, N·s/m, N/m, N).
    pub theta: [f64; 4],
    /// The larger of the classical and the batch standard error, per parameter.
    pub std_error: [f64; 4],
    /// Classical `s² (XᵀX)⁻¹` standard errors (valid for independent residuals).
    pub classical_std_error: [f64; 4],
    /// Condition number of the regressors with each column scaled to unit norm.
    pub condition: f64,
    /// RMS of the force residual \[N\].
    pub residual_rms_n: f64,
    /// The number of rows (ticks) fitted.
    pub rows: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Normal {
    xtx: Matrix4<f64>,
    xty: Vector4<f64>,
    yty: f64,
    n: usize,
}

impl Normal {
    fn new() -> Self {
        Self { xtx: Matrix4::zeros(), xty: Vector4::zeros(), yty: 0.0, n: 0 }
    }
    fn add(&mut self, r: &Row) {
        let x = r.x();
        self.xtx += x * x.transpose();
        self.xty += x * r.force_n;
        self.yty += r.force_n * r.force_n;
        self.n += 1;
    }
    /// `(θ, (XᵀX)⁻¹, condition)`; `None` when singular.
    fn solve(&self) -> Option<(Vector4<f64>, Matrix4<f64>, f64)> {
        // Column scaling: the Gram matrix of unit-norm columns, whose condition number is
        // the square of the regressors'.
        let d = Vector4::from_fn(|i, _| self.xtx[(i, i)].sqrt());
        if d.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return None;
        }
        let scaled = Matrix4::from_fn(|i, j| self.xtx[(i, j)] / (d[i] * d[j]));
        let eig = SymmetricEigen::new(scaled);
        let (lo, hi) = eig.eigenvalues.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &l| (lo.min(l), hi.max(l)));
        let condition = if lo > 0.0 { (hi / lo).sqrt() } else { f64::INFINITY };
        let inv_scaled = scaled.try_inverse()?;
        let inv = Matrix4::from_fn(|i, j| inv_scaled[(i, j)] / (d[i] * d[j]));
        Some((inv * self.xty, inv, condition))
    }
    fn rss(&self, theta: &Vector4<f64>) -> f64 {
        (self.yty - 2.0 * theta.dot(&self.xty) + (theta.transpose() * self.xtx * theta)[(0, 0)]).max(0.0)
    }
}

/// Fits `rows`; `batch[i]` (in `0..batches`) assigns row `i` to an interleaved batch for the
/// batch standard error. `None` when the regressors are singular or too few.
pub fn fit(rows: &[Row], batch: &[usize], batches: usize) -> Option<Fit> {
    let mut all = Normal::new();
    let mut parts = vec![Normal::new(); batches.max(1)];
    for (r, &b) in rows.iter().zip(batch) {
        all.add(r);
        if let Some(p) = parts.get_mut(b) {
            p.add(r);
        }
    }
    if all.n <= 4 {
        return None;
    }
    let (theta, inv, condition) = all.solve()?;
    let s2 = all.rss(&theta) / (all.n - 4) as f64;
    let classical: [f64; 4] = std::array::from_fn(|i| (s2 * inv[(i, i)]).max(0.0).sqrt());
    // Batch means: the spread of the batches' own fits, over √B. Residuals of neighbouring
    // ticks are correlated (the window, and the disturbances), which the classical error
    // ignores; batches interleaved over the whole session each see every part of it.
    let fits: Vec<Vector4<f64>> = parts.iter().filter(|p| p.n > 4).filter_map(|p| p.solve().map(|s| s.0)).collect();
    let batch_se: [f64; 4] = if fits.len() >= 2 {
        let b = fits.len() as f64;
        std::array::from_fn(|i| {
            let mean = fits.iter().map(|f| f[i]).sum::<f64>() / b;
            (fits.iter().map(|f| (f[i] - mean).powi(2)).sum::<f64>() / (b - 1.0) / b).sqrt()
        })
    } else {
        [f64::INFINITY; 4]
    };
    Some(Fit {
        theta: std::array::from_fn(|i| theta[i]),
        std_error: std::array::from_fn(|i| classical[i].max(batch_se[i])),
        classical_std_error: classical,
        condition,
        residual_rms_n: s2.sqrt(),
        rows: all.n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::rng::Rng;

    /// Rows of a known law with Gaussian force noise of RMS `sigma`.
    fn synthetic(n: usize, sigma: f64, seed: u64) -> Vec<Row> {
        let mut rng = Rng::seed_from_u64(seed);
        let theta = [2.77, 2.1, 150.0, 0.3];
        (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let (w1, w2) = (std::f64::consts::TAU * 1.3, std::f64::consts::TAU * 4.1);
                let pos = 0.004 * (w1 * t).sin() + 0.001 * (w2 * t).cos();
                let vel = 0.004 * w1 * (w1 * t).cos() - 0.001 * w2 * (w2 * t).sin();
                let acc = -0.004 * w1 * w1 * (w1 * t).sin() - 0.001 * w2 * w2 * (w2 * t).cos();
                let force = theta[0] * acc
                    + theta[1] * vel
                    + theta[2] * pos
                    + theta[3] * vel.signum()
                    + sigma * rng.standard_normal();
                Row { acc_m_s2: acc, vel_m_s: vel, pos_m: pos, sgn: vel.signum(), force_n: force }
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_law_with_sensible_standard_errors() {
        let truth = [2.77, 2.1, 150.0, 0.3];
        let mut z_all = Vec::new();
        for seed in 1..=20 {
            let rows = synthetic(20_000, 0.2, seed);
            let batch: Vec<usize> = (0..rows.len()).map(|i| (i / 500) % 8).collect();
            let f = fit(&rows, &batch, 8).unwrap();
            for i in 0..4 {
                let z = (f.theta[i] - truth[i]) / f.classical_std_error[i];
                z_all.push(z);
                // Never wildly off its own error, and the error small in absolute terms.
                assert!(z.abs() < 5.0, "seed {seed}, {}: z = {z}", COLUMNS[i]);
                assert!(f.std_error[i] >= f.classical_std_error[i]);
            }
            assert!((f.theta[0] - 2.77).abs() < 0.01);
            assert!((f.residual_rms_n - 0.2).abs() < 0.01);
            assert!(f.condition.is_finite() && f.condition < 100.0);
        }
        // Independent noise: the classical errors are calibrated (z has unit spread).
        let rms = (z_all.iter().map(|z| z * z).sum::<f64>() / z_all.len() as f64).sqrt();
        assert!((0.7..1.4).contains(&rms), "RMS z = {rms}");
    }

    #[test]
    fn collinear_regressors_show_in_the_condition_number() {
        // Position proportional to acceleration (a pure sine): stiffness and mass inseparable.
        let rows: Vec<Row> = (0..5000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let w = std::f64::consts::TAU * 2.0;
                let pos = 0.004 * (w * t).sin();
                Row {
                    acc_m_s2: -w * w * pos,
                    vel_m_s: 0.004 * w * (w * t).cos(),
                    pos_m: pos,
                    sgn: (0.004 * w * (w * t).cos()).signum(),
                    force_n: 1.0 * (-w * w * pos),
                }
            })
            .collect();
        let batch = vec![0; rows.len()];
        let cond = fit(&rows, &batch, 1).map_or(f64::INFINITY, |f| f.condition);
        assert!(cond > 1e6, "{cond}");
    }
}
