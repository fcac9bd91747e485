//! Rapidly exponentially stabilising CLF (RES-CLF) of the transverse dynamics
//! (spec §2, paper eqs. (11)–(16)).

use nalgebra::{DMatrix, DVector};

use super::care::{CareError, solve_care};

/// `V = ηᵀ P_ε η` with `P_ε = diag(I/ε, I) P diag(I/ε, I)` and `P` from the CARE.
#[derive(Debug, Clone)]
pub struct ResClf {
    m: usize,
    epsilon: f64,
    p: DMatrix<f64>,
    p_eps: DMatrix<f64>,
    c3: f64,
    // workspace: P_ε η
    p_eta: DVector<f64>,
}

/// What the CLF says at one state (spec §2).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClfValues {
    /// `V(η)`.
    pub v: f64,
    /// `L_F V = ηᵀ (Fᵀ P_ε + P_ε F) η`.
    pub lf_v: f64,
}

impl ResClf {
    /// Builds the RES-CLF for `m` outputs from `Q` (`2m × 2m`) and `ε > 0`.
    pub fn new(m: usize, q: &DMatrix<f64>, epsilon: f64) -> Result<Self, CareError> {
        let p = solve_care(m, q)?;
        let mut scale = DMatrix::<f64>::identity(2 * m, 2 * m);
        for i in 0..m {
            scale[(i, i)] = 1.0 / epsilon;
        }
        let p_eps = &scale * &p * &scale;
        // c3 = λmin(Q) / λmax(P) (spec §2).
        let lambda_min_q = q.clone().symmetric_eigen().eigenvalues.min();
        let lambda_max_p = p.clone().symmetric_eigen().eigenvalues.max();
        Ok(Self { m, epsilon, c3: lambda_min_q / lambda_max_p, p, p_eps, p_eta: DVector::zeros(2 * m) })
    }

    /// The stabilising CARE solution `P` (`2m × 2m`), before the `ε` scaling.
    pub fn p(&self) -> &DMatrix<f64> {
        &self.p
    }
    /// `P_ε = E P E` with `E = diag(I/ε, I)`: the matrix of `V(η) = ηᵀ P_ε η`.
    pub fn p_eps(&self) -> &DMatrix<f64> {
        &self.p_eps
    }
    /// `c3 = λmin(Q) / λmax(P)` \[1/s\]: the decay rate of the unscaled CLF (spec §2).
    pub fn c3(&self) -> f64 {
        self.c3
    }
    /// The RES-CLF scaling `ε` (`clf.epsilon`, dimensionless): the guaranteed rate is `c3/ε`.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }
    /// The guaranteed convergence rate `c3/ε` of the CLF condition (23).
    pub fn rate(&self) -> f64 {
        self.c3 / self.epsilon
    }

    /// Evaluates `V`, `L_F V` and writes `L_G V = 2 ηᵀ P_ε G` (1×m) into `lg_v`.
    /// `eta = [y − y_d; ẏ]`. Allocation-free.
    pub fn evaluate(&mut self, eta: &DVector<f64>, lg_v: &mut [f64]) -> ClfValues {
        let m = self.m;
        self.p_eta.gemv(1.0, &self.p_eps, eta, 0.0);
        let v = eta.dot(&self.p_eta);
        // F η = [ẏ; 0] so L_F V = 2 (P_ε η)ᵀ F η = 2 Σ (P_ε η)_i ẏ_i over the position block.
        let mut lf_v = 0.0;
        for i in 0..m {
            lf_v += 2.0 * self.p_eta[i] * eta[m + i];
            // Gᵀ picks the velocity block.
            lg_v[i] = 2.0 * self.p_eta[m + i];
        }
        ClfValues { v, lf_v }
    }
}
