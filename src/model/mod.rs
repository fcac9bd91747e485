//! Control-affine models `ẋ = f̃(x) + g̃(x) u` with `m` outputs of relative degree two
//! (spec §1).
//!
//! This module owns the [`ControlAffineModel`] trait the controller core is generic over, the
//! spring-cart nominal model that the console ships, and a fixed-step RK4 integrator for
//! closed loops on an *exact* model (tests, benchmarks). The true, uncertain plant of the rig
//! lives in `plant`, not here.

use nalgebra::{DMatrix, DVector};

mod cart;

pub use cart::SpringCartModel;

/// The largest number of outputs (and inputs) the controller core supports. Reports use
/// fixed-size arrays of this length so that the control path never allocates.
pub const MAX_OUTPUTS: usize = 3;

/// Output dynamics of a model at one state (spec §1, eq. (2)):
/// `ÿ = b(x) + A(x) u`, with `A = L_g̃ L_f̃ y` (m×m) and `b = L_f̃² y`.
#[derive(Debug, Clone)]
pub struct OutputDynamics {
    /// Outputs `y(x)`.
    pub y: DVector<f64>,
    /// Output rates `ẏ = L_f̃ y(x)`.
    pub y_dot: DVector<f64>,
    /// Decoupling matrix `A(x) = L_g̃ L_f̃ y(x)`.
    pub a: DMatrix<f64>,
    /// Drift of the output accelerations `b(x) = L_f̃² y(x)`.
    pub b: DVector<f64>,
}

impl OutputDynamics {
    /// Zeroed buffers for `m` outputs.
    pub fn zeros(m: usize) -> Self {
        Self { y: DVector::zeros(m), y_dot: DVector::zeros(m), a: DMatrix::zeros(m, m), b: DVector::zeros(m) }
    }
}

/// A nominal control-affine model with as many inputs as outputs, every output of relative
/// degree two. Implementations write into caller-owned buffers so that evaluating the model
/// on the control path allocates nothing.
pub trait ControlAffineModel {
    /// Dimension of the state `x`.
    fn n_states(&self) -> usize;
    /// Number of outputs `m` (equal to the number of inputs).
    fn n_outputs(&self) -> usize;
    /// Drift `f̃(x)` into `f` (length `n_states`).
    fn drift(&self, x: &[f64], f: &mut [f64]);
    /// Input matrix `g̃(x)` into `g` (`n_states × m`).
    fn input_matrix(&self, x: &[f64], g: &mut DMatrix<f64>);
    /// Outputs `y(x)` into `y` (length `m`).
    fn output(&self, x: &[f64], y: &mut [f64]);
    /// `y`, `ẏ`, `A(x)` and `b(x)` (spec §1), analytically.
    fn output_dynamics(&self, x: &[f64], out: &mut OutputDynamics);
    /// The linear law of output `i` under a held input, if the model has one:
    /// `ÿ_i = w_i − a ẏ_i − ω² y_i` with `w = A u` constant, as `(a, ω²)` (spec §9). The
    /// sampled-data barrier needs it; `None` (the default) keeps a model to the continuous rows.
    fn held_output_law(&self, _output: usize) -> Option<(f64, f64)> {
        None
    }
}

/// Fixed-step RK4 of `ẋ = f̃(x) + g̃(x) u` with `u` held constant over the step.
///
/// Used for closed loops on an exact model, where the nominal model *is* the plant; the
/// uncertain rig simulator has its own integrator in `plant`.
pub struct Rk4<'m, M: ControlAffineModel> {
    model: &'m M,
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    f: Vec<f64>,
    g: DMatrix<f64>,
}

impl<'m, M: ControlAffineModel> Rk4<'m, M> {
    /// An integrator for `model`, its stage buffers allocated once so that `Rk4::step` does not allocate.
    pub fn new(model: &'m M) -> Self {
        let n = model.n_states();
        let zeros = || vec![0.0; n];
        Self {
            model,
            k: [zeros(), zeros(), zeros(), zeros()],
            tmp: zeros(),
            f: zeros(),
            g: DMatrix::zeros(n, model.n_outputs()),
        }
    }

    fn rate(&mut self, x: &[f64], u: &[f64], which: usize) {
        self.model.drift(x, &mut self.f);
        self.model.input_matrix(x, &mut self.g);
        let k = &mut self.k[which];
        for (i, ki) in k.iter_mut().enumerate() {
            *ki = self.f[i] + (0..u.len()).map(|j| self.g[(i, j)] * u[j]).sum::<f64>();
        }
    }

    /// Advances `x` by `dt` seconds under the constant input `u`.
    pub fn step(&mut self, x: &mut [f64], u: &[f64], dt: f64) {
        let n = x.len();
        self.rate(x, u, 0);
        for (stage, scale) in [(1usize, 0.5), (2, 0.5), (3, 1.0)] {
            for i in 0..n {
                self.tmp[i] = x[i] + scale * dt * self.k[stage - 1][i];
            }
            let tmp = std::mem::take(&mut self.tmp);
            self.rate(&tmp, u, stage);
            self.tmp = tmp;
        }
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += dt / 6.0 * (self.k[0][i] + 2.0 * self.k[1][i] + 2.0 * self.k[2][i] + self.k[3][i]);
        }
    }
}
