//! The tiny quadratic programs of the controller family and the two solvers behind one
//! interface (spec §5).
//!
//! # The scaled problem
//!
//! Every controller minimises `μᵀμ + p δ²` over `z = [μ, δ]` subject to linear rows
//! `G z ≤ g` (u is eliminated through eq. (42)). In SI units these rows and the objective span
//! many decades (`L_G V` can be 1e-4 while `k0 h` is 1e1; the objective 1e-8..1e-4 or
//! 1e1..1e4), and an interior-point solver's absolute tolerances then stop it early. So the
//! controller hands the solvers a *scaled* problem:
//!
//! * variables `z̃ = D⁻¹ z` with `D = diag(s_μ, …, s_μ, s_μ/√p)`, where `s_μ` is the largest
//!   virtual acceleration the input bounds can produce (`max_i Σ_j |A_ij| max|u_j|`). The
//!   objective becomes `s_μ² ‖z̃‖²`: the Hessian is the identity whatever `p`;
//! * every row `G_i D z̃ ≤ g_i` divided by its Euclidean norm, so each row's residual is a
//!   distance in the scaled space.
//!
//! The scaled QP is the projection of the origin onto a polyhedron, `min ½‖z̃‖²` s.t.
//! `G̃ z̃ ≤ g̃`, well conditioned for any state, and both solvers below solve exactly that.
//! `P = I` and `q = 0` are constant, so per tick only `A` and `b` change in clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DataUpdateError, DefaultSettingsBuilder, DefaultSettingsBuilderError, DefaultSolver, IPSolver, SolverError,
    SolverStatus, SupportedConeT,
};
use thiserror::Error;

use crate::model::MAX_OUTPUTS;

/// Decision variables: `μ` (one per output) and the CLF slack `δ`.
pub const MAX_VARS: usize = MAX_OUTPUTS + 1;
/// Rows of the largest QP (robust rows of three outputs need 2³ vertices per condition).
pub const MAX_ROWS: usize = 128;

/// Feasibility tolerance in the scaled space (rows have unit norm, so this is a distance
/// relative to the largest virtual acceleration `s_μ`).
pub const FEAS_TOL: f64 = 1e-9;

/// A scaled QP `min ½‖z̃‖²  s.t.  G̃ z̃ ≤ g̃` (see the module docs). Buffers are allocated
/// once with capacity [`MAX_ROWS`].
#[derive(Debug, Clone)]
pub struct ScaledQp {
    /// Number of variables.
    pub n: usize,
    /// Number of rows in use.
    pub rows: usize,
    /// Row-major `rows × n` constraint matrix.
    pub g: Vec<f64>,
    /// Right-hand side.
    pub rhs: Vec<f64>,
}

impl ScaledQp {
    /// An empty QP (no rows) in `n` variables, with buffers for `MAX_ROWS` rows.
    pub fn new(n: usize) -> Self {
        Self { n, rows: 0, g: vec![0.0; MAX_ROWS * MAX_VARS], rhs: vec![0.0; MAX_ROWS] }
    }
    /// The coefficients `G̃_i` of row `i` (`n` of them).
    pub fn row(&self, i: usize) -> &[f64] {
        &self.g[i * self.n..(i + 1) * self.n]
    }
    /// `G̃_i z̃ − g̃_i` (≤ 0 when row `i` holds).
    pub fn residual(&self, i: usize, z: &[f64]) -> f64 {
        self.row(i).iter().zip(z).map(|(a, b)| a * b).sum::<f64>() - self.rhs[i]
    }
}

/// How a solve ended. Non-convergence and infeasibility are data, not errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum QpStatus {
    /// Optimal (clarabel: solved or almost solved).
    Solved,
    /// No `z` satisfies the rows (e.g. the hard CBF against the input bounds).
    Infeasible,
    /// The solver stopped without an answer (iteration limit, numerical trouble).
    SolverFailed,
    /// The state or model produced a non-finite number; no QP was solved.
    InvalidState,
}

/// A solver's answer in the scaled variables.
#[derive(Debug, Clone, Copy)]
pub struct QpSolution {
    /// How the solve ended; `z` and `active` are the answer only when it is `Solved`.
    pub status: QpStatus,
    /// The optimum `z̃ = D⁻¹ [μ, δ]` in the scaled variables (the first `n` entries).
    pub z: [f64; MAX_VARS],
    /// Rows with a positive multiplier.
    pub active: u128,
    /// Solver effort: interior-point iterations (clarabel) or active sets tried (exact).
    pub iterations: u32,
}

impl Default for QpSolution {
    fn default() -> Self {
        Self { status: QpStatus::Solved, z: [0.0; MAX_VARS], active: 0, iterations: 0 }
    }
}

/// Which solver a profile selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// Clarabel's interior-point method, updated in place each tick and polished (`ClarabelQp`).
    Clarabel,
    /// Active-set enumeration (`ExactQp`): exact for these QPs, the tests' reference.
    Exact,
}

impl SolverKind {
    /// Every solver a profile may select.
    pub const ALL: [SolverKind; 2] = [SolverKind::Clarabel, SolverKind::Exact];
    /// The solver's name in profiles (key `solver`) and reports: `clarabel` or `exact`.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Clarabel => "clarabel",
            SolverKind::Exact => "exact",
        }
    }
}

/// Why a solver could not be built for a QP shape.
#[derive(Debug, Error)]
pub enum QpBuildError {
    /// Clarabel refused the solver settings.
    #[error("clarabel setup failed: {0}")]
    ClarabelSettings(#[from] DefaultSettingsBuilderError),
    /// Clarabel refused the problem at setup.
    #[error("clarabel setup failed: {0}")]
    Clarabel(#[from] SolverError),
    /// The shape does not fit the fixed buffers (`MAX_VARS` variables, `MAX_ROWS` rows).
    #[error("a QP needs 1..={MAX_VARS} variables and at most {MAX_ROWS} rows, got {n} and {rows}")]
    Size {
        /// Variables asked for.
        n: usize,
        /// Rows asked for.
        rows: usize,
    },
}

/// Why a solve ended [`QpStatus::SolverFailed`] before the solver could run: the status stays
/// data, this is its cause ([`QpSolver::last_error`]). No variant allocates.
#[derive(Debug, Error)]
pub enum QpSolveError {
    /// Clarabel refused the tick's in-place update of `A` or `b`.
    #[error("clarabel refused the data update: {0}")]
    Update(#[from] DataUpdateError),
    /// The QP's shape is not the one the solver was built for.
    #[error("a {n}-variable, {rows}-row QP handed to a solver built for {solver_n} and {solver_rows}")]
    Shape {
        /// Variables of the QP handed in.
        n: usize,
        /// Rows of the QP handed in.
        rows: usize,
        /// Variables the solver was built for.
        solver_n: usize,
        /// Rows the solver was built for.
        solver_rows: usize,
    },
}

/// One interface for both solvers; a solver is built once for a problem shape and reused.
pub trait QpSolver: Send {
    /// Which solver this is (what a tick's report names as its `solver`).
    fn kind(&self) -> SolverKind;
    /// Solves `qp` (whose shape must match the one the solver was built for).
    fn solve(&mut self, qp: &ScaledQp) -> QpSolution;
    /// The cause when the last [`solve`](QpSolver::solve) returned [`QpStatus::SolverFailed`]
    /// without running the solver; `None` after a solve that ran (whatever its status).
    fn last_error(&self) -> Option<&QpSolveError> {
        None
    }
}

/// Builds the selected solver for `n` variables and `rows` rows.
pub fn build_solver(kind: SolverKind, n: usize, rows: usize) -> Result<Box<dyn QpSolver>, QpBuildError> {
    if n == 0 || n > MAX_VARS || rows > MAX_ROWS {
        return Err(QpBuildError::Size { n, rows });
    }
    Ok(match kind {
        SolverKind::Exact => Box::new(ExactQp::default()),
        SolverKind::Clarabel => Box::new(ClarabelQp::new(n, rows)?),
    })
}

/// Active-set enumeration: the unconstrained optimum, then every set of one, two, … `n`
/// linearly independent rows, stopping at the first point that satisfies the KKT conditions
/// (primal feasible, multipliers ≥ 0). The QP is strictly convex so that point is *the*
/// optimum; a KKT point always has a linearly independent active set with non-negative
/// multipliers, so sets of at most `n` rows suffice. Allocation-free; doubles as the oracle
/// in tests.
///
/// Consecutive ticks usually share their active set, so the previous tick's set is tried
/// first (a warm start that changes nothing about the answer: the KKT check is the same).
#[derive(Debug, Clone, Copy, Default)]
pub struct ExactQp {
    last: [usize; MAX_VARS],
    last_len: usize,
}

impl QpSolver for ExactQp {
    fn kind(&self) -> SolverKind {
        SolverKind::Exact
    }

    fn solve(&mut self, qp: &ScaledQp) -> QpSolution {
        let mut sol = QpSolution::default();
        let n = qp.n;
        let rows = qp.rows;
        if self.last_len <= n && self.last[..self.last_len].iter().all(|&r| r < rows) {
            let last = self.last;
            if try_active_set(qp, &last[..self.last_len], &mut sol) {
                sol.iterations = 1;
                return sol;
            }
        }
        let mut idx = [0usize; MAX_VARS];
        let mut candidates = 1u32;
        for k in 0..=n.min(rows) {
            // lexicographic combinations of k rows out of `rows`
            for (i, slot) in idx.iter_mut().enumerate().take(k) {
                *slot = i;
            }
            loop {
                candidates += 1;
                if try_active_set(qp, &idx[..k], &mut sol) {
                    sol.iterations = candidates;
                    self.last = idx;
                    self.last_len = k;
                    return sol;
                }
                if !next_combination(&mut idx[..k], rows) {
                    break;
                }
            }
        }
        sol.status = QpStatus::Infeasible;
        sol.z = [0.0; MAX_VARS];
        sol.active = 0;
        sol.iterations = candidates;
        sol
    }
}

fn next_combination(idx: &mut [usize], rows: usize) -> bool {
    let k = idx.len();
    if k == 0 {
        return false;
    }
    let mut i = k;
    while i > 0 {
        i -= 1;
        if idx[i] < rows - k + i {
            idx[i] += 1;
            for j in i + 1..k {
                idx[j] = idx[j - 1] + 1;
            }
            return true;
        }
    }
    false
}

/// KKT point for the active set `set`: `z = −G_Sᵀ λ`, `(G_S G_Sᵀ) λ = −g_S`.
fn try_active_set(qp: &ScaledQp, set: &[usize], sol: &mut QpSolution) -> bool {
    let k = set.len();
    let n = qp.n;
    let mut lambda = [0.0; MAX_VARS];
    if k > 0 {
        let mut gram = [[0.0; MAX_VARS]; MAX_VARS];
        for a in 0..k {
            for b in 0..k {
                gram[a][b] = qp.row(set[a]).iter().zip(qp.row(set[b])).map(|(x, y)| x * y).sum();
            }
            lambda[a] = -qp.rhs[set[a]];
        }
        if !solve_small(&mut gram, &mut lambda, k) {
            return false;
        }
        if lambda[..k].iter().any(|&l| l < -1e-12) {
            return false;
        }
    }
    let mut z = [0.0; MAX_VARS];
    for (a, &row) in set.iter().enumerate() {
        for (zj, gj) in z.iter_mut().zip(qp.row(row)) {
            *zj -= lambda[a] * gj;
        }
    }
    for i in 0..qp.rows {
        if qp.residual(i, &z[..n]) > FEAS_TOL {
            return false;
        }
    }
    sol.status = QpStatus::Solved;
    sol.z = z;
    sol.active =
        set.iter().zip(&lambda).filter(|(_, l)| **l > 1e-12).fold(0u128, |mask, (&row, _)| mask | (1u128 << row));
    true
}

/// Gaussian elimination with partial pivoting on a `k × k` system; `false` when singular.
fn solve_small(a: &mut [[f64; MAX_VARS]; MAX_VARS], b: &mut [f64; MAX_VARS], k: usize) -> bool {
    for col in 0..k {
        let mut piv = col;
        for r in col + 1..k {
            if a[r][col].abs() > a[piv][col].abs() {
                piv = r;
            }
        }
        // Rows are unit vectors, so a pivot this small means (near-)parallel rows: that set
        // is not linearly independent and a smaller one covers it.
        if a[piv][col].abs() < 1e-10 {
            return false;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..k {
            let factor = a[r][col] / a[col][col];
            for c in col..k {
                a[r][c] -= factor * a[col][c];
            }
            b[r] -= factor * b[col];
        }
    }
    for col in (0..k).rev() {
        let mut acc = b[col];
        for c in col + 1..k {
            acc -= a[col][c] * b[c];
        }
        b[col] = acc / a[col][col];
    }
    b[..k].iter().all(|v| v.is_finite())
}

/// Clarabel, built once for a problem shape (dense `A`, so the sparsity pattern never
/// changes) and updated in place each tick with `update_A`/`update_b`. Presolve, zero
/// dropping and equilibration are off: the first two would forbid in-place updates, and
/// clarabel re-applies the *setup-time* equilibration to updated data, which would be stale;
/// the controller's own scaling (module docs) replaces it.
///
/// Two instances of the same problem: a fast one (long steps toward the cone boundary, about
/// one iteration in seven fewer) and a careful one with clarabel's default step, used only
/// when the fast one reports a numerical failure.
pub struct ClarabelQp {
    solvers: [DefaultSolver<f64>; 2],
    n: usize,
    rows: usize,
    a_nz: Vec<f64>,
    b: Vec<f64>,
    /// Why the last solve failed before clarabel ran (see [`QpSolver::last_error`]).
    last_error: Option<QpSolveError>,
}

const FAST: usize = 0;
const CAREFUL: usize = 1;

impl ClarabelQp {
    /// Sets up both clarabel instances for `n` variables and `rows` rows, with placeholder
    /// data that every solve overwrites.
    pub fn new(n: usize, rows: usize) -> Result<Self, QpBuildError> {
        let build = |max_step_fraction: f64| -> Result<DefaultSolver<f64>, QpBuildError> {
            let p = CscMatrix::identity(n);
            let q = vec![0.0; n];
            // Dense column-major pattern with explicit entries so every row keeps its slots.
            let colptr: Vec<usize> = (0..=n).map(|j| j * rows).collect();
            let rowval: Vec<usize> = (0..n).flat_map(|_| 0..rows).collect();
            let a = CscMatrix::new(rows, n, colptr, rowval, vec![1.0; n * rows]);
            let b = vec![1.0; rows];
            let cones = if rows > 0 { vec![SupportedConeT::NonnegativeConeT(rows)] } else { vec![] };
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .equilibrate_enable(false)
                // The problem is scaled so that clarabel's default tolerances are relative to
                // ‖z*‖ (see `solve`); they are enough to identify the active rows, and
                // polishing then makes the answer exact to rounding.
                .tol_gap_abs(1e-8)
                .tol_gap_rel(1e-8)
                .tol_feas(1e-8)
                .max_iter(50)
                // Iterative refinement costs ~20 % of the solve here and buys nothing that the
                // polishing step does not deliver exactly.
                .iterative_refinement_enable(false)
                .max_step_fraction(max_step_fraction)
                .build()?;
            Ok(DefaultSolver::new(&p, &q, &a, &b, &cones, settings)?)
        };
        Ok(Self {
            solvers: [build(0.999)?, build(0.99)?],
            n,
            rows,
            a_nz: vec![0.0; n * rows],
            b: vec![0.0; rows],
            last_error: None,
        })
    }

    /// Loads `qp` scaled by `rho` (rhs clipped at `clip`) into solver `which` and solves;
    /// returns whether a row was clipped.
    fn load_and_solve(&mut self, which: usize, qp: &ScaledQp, rho: f64, clip: f64) -> Result<bool, QpSolveError> {
        let mut clipped = false;
        for i in 0..self.rows {
            for j in 0..self.n {
                self.a_nz[j * self.rows + i] = qp.g[i * self.n + j];
            }
            let b = rho * qp.rhs[i];
            clipped |= b > clip;
            self.b[i] = b.min(clip);
        }
        let solver = &mut self.solvers[which];
        solver.update_A(&self.a_nz)?;
        solver.update_b(&self.b)?;
        solver.solve();
        Ok(clipped)
    }

    fn status(&self, which: usize) -> QpStatus {
        match self.solvers[which].solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpStatus::Infeasible,
            _ => QpStatus::SolverFailed,
        }
    }

    /// Whether a clipped row is active (or violated) at solver `which`'s solution.
    fn clipped_row_binds(&self, which: usize, clip: f64) -> bool {
        let x = &self.solvers[which].solution.x;
        (0..self.rows).any(|i| {
            self.b[i] >= clip
                && (0..self.n).map(|j| self.a_nz[j * self.rows + i] * x[j]).sum::<f64>() >= clip * (1.0 - 1e-9)
        })
    }

    /// Solves with solver `which`, un-clipping when the clip may have mattered.
    fn solve_with(&mut self, which: usize, qp: &ScaledQp, rho: f64) -> Result<u32, QpSolveError> {
        let mut iterations = 0;
        if self.load_and_solve(which, qp, rho, CLARABEL_RHS_CLIP)? {
            iterations += self.solvers[which].solution.iterations;
            if self.status(which) == QpStatus::Solved && !self.clipped_row_binds(which, CLARABEL_RHS_CLIP) {
                return Ok(iterations);
            }
            self.load_and_solve(which, qp, rho, f64::INFINITY)?;
        }
        Ok(iterations + self.solvers[which].solution.iterations)
    }

    /// Solves with the fast solver, and with the careful one when the fast one fails
    /// numerically; returns the solver whose answer stands and the iterations of both.
    fn solve_fast_then_careful(&mut self, qp: &ScaledQp, rho: f64) -> Result<(usize, u32), QpSolveError> {
        let fast = self.solve_with(FAST, qp, rho)?;
        if self.status(FAST) != QpStatus::SolverFailed {
            return Ok((FAST, fast));
        }
        let careful = self.solve_with(CAREFUL, qp, rho)?;
        Ok((CAREFUL, careful + fast))
    }
}

/// Solution polishing (as in OSQP): take the rows clarabel's duals call active and solve the
/// equality-constrained projection on them exactly; keep it only if it passes the full KKT
/// check (feasible, multipliers ≥ 0), which makes it *the* optimum (the scaled problem is
/// strictly convex). Interior-point iterates
/// approach the optimum only to the stopping tolerance; the polished point is exact to
/// rounding. Near-duplicate rows (a robust row beside an input bound) split their multiplier,
/// so subsets of the candidates are tried, largest first.
fn polish(qp: &ScaledQp, duals: &[f64], slacks: &[f64], sol: &mut QpSolution) {
    const MAX_CANDIDATES: usize = 6;
    let mut cand = [0usize; MAX_CANDIDATES];
    let mut count = 0;
    // Complementarity: at an interior-point iterate an active row's dual dominates its
    // slack, an inactive row's slack dominates its dual.
    for (i, (&d, &s)) in duals.iter().zip(slacks).enumerate() {
        if d > s {
            if count == MAX_CANDIDATES {
                return;
            }
            cand[count] = i;
            count += 1;
        }
    }
    let mut trial = QpSolution { iterations: sol.iterations, ..QpSolution::default() };
    let mut set = [0usize; MAX_VARS];
    for k in (0..=count.min(qp.n)).rev() {
        let mut pick = [0usize; MAX_VARS];
        for (i, p) in pick.iter_mut().enumerate().take(k) {
            *p = i;
        }
        loop {
            for i in 0..k {
                set[i] = cand[pick[i]];
            }
            if try_active_set(qp, &set[..k], &mut trial) {
                *sol = trial;
                return;
            }
            if !next_combination(&mut pick[..k], count) {
                break;
            }
        }
    }
}

/// Rows whose rhs (in units of the worst violation at the origin) exceeds this are handed to
/// clarabel with this rhs instead: a far-away row (the reciprocal barrier's `γ h1³` can be 1e5
/// times the others) wrecks the interior-point start. The clipped problem is a restriction of
/// the original, so when no clipped row is active at its optimum that optimum is also the
/// original's (same KKT multipliers); otherwise the original is solved as it is.
const CLARABEL_RHS_CLIP: f64 = 1e4;

impl QpSolver for ClarabelQp {
    fn kind(&self) -> SolverKind {
        SolverKind::Clarabel
    }

    fn last_error(&self) -> Option<&QpSolveError> {
        self.last_error.as_ref()
    }

    fn solve(&mut self, qp: &ScaledQp) -> QpSolution {
        let mut sol = QpSolution::default();
        self.last_error = None;
        if qp.n != self.n || qp.rows != self.rows {
            sol.status = QpStatus::SolverFailed;
            self.last_error =
                Some(QpSolveError::Shape { n: qp.n, rows: qp.rows, solver_n: self.n, solver_rows: self.rows });
            return sol;
        }
        // Clarabel's relative gap is normalised by max(1, |objective|), so an optimum close
        // to the origin would only be solved to an *absolute* gap. Rescale by the largest
        // violation at the origin (a lower bound on ‖z̃*‖), so that ‖z*‖ ≥ 1 whenever a row
        // is violated and the stopping rule is truly relative; when the origin is feasible
        // (z̃* = 0), rescale so the nearest row is at distance one instead.
        let worst = (0..self.rows).map(|i| -qp.rhs[i]).fold(f64::MIN, f64::max);
        let reference = if worst > 0.0 { worst } else { -worst };
        let rho = if reference > 1e-12 { (1.0 / reference).clamp(1e-6, 1e12) } else { 1.0 };
        let (which, iterations) = match self.solve_fast_then_careful(qp, rho) {
            Ok(done) => done,
            Err(e) => {
                sol.status = QpStatus::SolverFailed;
                self.last_error = Some(e);
                return sol;
            }
        };
        sol.status = self.status(which);
        sol.iterations = iterations;
        let s = &self.solvers[which].solution;
        if sol.status == QpStatus::Solved {
            for (zj, xj) in sol.z.iter_mut().zip(&s.x) {
                *zj = xj / rho;
            }
            let zmax = s.z.iter().fold(0.0f64, |a, &b| a.max(b));
            sol.active =
                s.z.iter()
                    .enumerate()
                    .filter(|(_, zi)| **zi > 1e-7 * (1.0 + zmax))
                    .fold(0u128, |mask, (i, _)| mask | (1u128 << i));
            polish(qp, &s.z, &s.s, &mut sol);
        }
        sol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_solve_that_cannot_run_is_a_status_with_its_cause_kept() {
        let mut solver = build_solver(SolverKind::Clarabel, 2, 1).expect("builds");
        let mut qp = ScaledQp::new(2);
        qp.rows = 2;
        assert_eq!(solver.solve(&qp).status, QpStatus::SolverFailed);
        assert!(matches!(
            solver.last_error(),
            Some(QpSolveError::Shape { n: 2, rows: 2, solver_n: 2, solver_rows: 1 })
        ));
        // One row `z̃₀ ≤ −1`: the projection of the origin is `(−1, 0)`; a solve that ran
        // leaves no cause behind.
        qp.rows = 1;
        qp.g[..2].copy_from_slice(&[1.0, 0.0]);
        qp.rhs[0] = -1.0;
        let sol = solver.solve(&qp);
        assert_eq!(sol.status, QpStatus::Solved);
        assert!((sol.z[0] + 1.0).abs() < 1e-9 && sol.z[1].abs() < 1e-9);
        assert!(solver.last_error().is_none());
    }
}
