//! Continuous algebraic Riccati equation `Fᵀ P + P F − P G Gᵀ P + Q = 0` for the transverse
//! dynamics of `m` relative-degree-two outputs (spec §2).
//!
//! General `2m × 2m` solver: the matrix sign function of the Hamiltonian (Newton iteration
//! with determinant scaling) gives the stable invariant subspace `[I; P]`, then Kleinman's
//! Newton iteration on the Lyapunov equation polishes `P` to machine precision. Setup-time
//! only (it allocates); nothing here runs per tick.

use nalgebra::DMatrix;
use thiserror::Error;

/// Why the CARE could not be solved for a CLF weight `Q`.
#[derive(Debug, Error, PartialEq)]
pub enum CareError {
    /// `Q` is not square of the size the outputs need, or not symmetric.
    #[error("Q must be a symmetric {n}×{n} matrix")]
    BadShape {
        /// The size `Q` must have: `2m` in `solve_care`, `Q`'s own row count in `check_positive_definite`.
        n: usize,
    },
    /// `Q` has a non-finite entry or is not positive definite (no Cholesky factor).
    #[error("Q is not symmetric positive definite")]
    NotPositiveDefinite,
    /// The sign-function iteration or the read-off of `P` failed, or `P` came out non-finite.
    #[error("the Riccati iteration did not converge (singular Hamiltonian)")]
    NoConvergence,
}

/// `F = [[0, I], [0, 0]]` of the transverse state `η = [y; ẏ]` (spec §1).
pub fn transverse_f(m: usize) -> DMatrix<f64> {
    let mut f = DMatrix::zeros(2 * m, 2 * m);
    for i in 0..m {
        f[(i, m + i)] = 1.0;
    }
    f
}

/// `G = [[0], [I]]` of the transverse state.
pub fn transverse_g(m: usize) -> DMatrix<f64> {
    let mut g = DMatrix::zeros(2 * m, m);
    for i in 0..m {
        g[(m + i, i)] = 1.0;
    }
    g
}

/// Checks that `q` is symmetric positive definite (the CARE and `c3` need it).
pub fn check_positive_definite(q: &DMatrix<f64>) -> Result<(), CareError> {
    let n = q.nrows();
    if n == 0 || q.ncols() != n {
        return Err(CareError::BadShape { n });
    }
    let asym = (q - q.transpose()).abs().max();
    if asym.is_nan() || asym > 1e-12 * q.abs().max().max(1.0) {
        return Err(CareError::BadShape { n });
    }
    if q.iter().any(|v| !v.is_finite()) || q.clone().cholesky().is_none() {
        return Err(CareError::NotPositiveDefinite);
    }
    Ok(())
}

/// Solves the CARE for `m` outputs with weight `q` (`2m × 2m`, symmetric positive definite).
pub fn solve_care(m: usize, q: &DMatrix<f64>) -> Result<DMatrix<f64>, CareError> {
    let n = 2 * m;
    if q.nrows() != n || q.ncols() != n {
        return Err(CareError::BadShape { n });
    }
    check_positive_definite(q)?;
    let f = transverse_f(m);
    let g = transverse_g(m);
    let ggt = &g * g.transpose();

    // Hamiltonian H = [[F, −G Gᵀ], [−Q, −Fᵀ]]; its stable subspace is spanned by [I; P].
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&f);
    h.view_mut((0, n), (n, n)).copy_from(&(-&ggt));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-f.transpose()));

    let mut z = h;
    let mut converged = false;
    for _ in 0..100 {
        let inv = z.clone().try_inverse().ok_or(CareError::NoConvergence)?;
        let det = z.determinant().abs();
        let c = if det.is_finite() && det > 0.0 { det.powf(1.0 / (2 * n) as f64) } else { 1.0 };
        let next = (&z / c + inv * c) * 0.5;
        let change = (&next - &z).norm();
        z = next;
        if change <= 1e-12 * z.norm() {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(CareError::NoConvergence);
    }
    // (W + I) [I; P] = 0  ⇒  [W12; W22 + I] P = −[W11 + I; W21].
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n)).copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n)).copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n)).copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n)).copy_from(&(-z.view((n, 0), (n, n))));
    // `solve` fails only for a negative tolerance or an SVD without U or Vᵀ, neither of which
    // happens here: the mapping loses no cause.
    let p = lhs.svd(true, true).solve(&rhs, 1e-14).map_err(|_| CareError::NoConvergence)?;
    let mut p = (&p + p.transpose()) * 0.5;

    // Kleinman refinement: with K = Gᵀ P, solve (F − G K)ᵀ X + X (F − G K) = −(Q + Kᵀ K).
    for _ in 0..3 {
        let k = g.transpose() * &p;
        let acl = &f - &g * &k;
        let rhs = -(q + k.transpose() * &k);
        match solve_lyapunov(&acl, &rhs) {
            Some(x) => p = (&x + x.transpose()) * 0.5,
            None => break,
        }
    }
    if p.iter().any(|v| !v.is_finite()) {
        return Err(CareError::NoConvergence);
    }
    Ok(p)
}

/// `Fᵀ P + P F − P G Gᵀ P + Q`, whose norm tests a CARE solution.
pub fn care_residual(m: usize, q: &DMatrix<f64>, p: &DMatrix<f64>) -> DMatrix<f64> {
    let f = transverse_f(m);
    let g = transverse_g(m);
    f.transpose() * p + p * &f - p * &g * g.transpose() * p + q
}

/// Solves `Aᵀ X + X A = C` by the Kronecker form (small `n` only).
fn solve_lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    // vec(Aᵀ X + X A) = (I ⊗ Aᵀ + Aᵀ ⊗ I) vec(X), column-major vec.
    let kron = eye.kronecker(&a.transpose()) + a.transpose().kronecker(&eye);
    let vec_c = DMatrix::from_column_slice(n * n, 1, c.as_slice());
    let x = kron.lu().solve(&vec_c)?;
    Some(DMatrix::from_column_slice(n, n, x.as_slice()))
}
