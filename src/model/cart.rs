//! The spring-cart nominal model `m̃ ẍ = u − c̃ ẋ − k̃ x` (spec §7), one output `y = x1`.

use nalgebra::DMatrix;

use super::{ControlAffineModel, OutputDynamics};

/// Single-cart nominal model of the ECP-210 rectilinear plant. State `[x1, ẋ1]` in m and m/s,
/// input `u` in N, output `y = x1`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SpringCartModel {
    /// Nominal moving mass m̃ \[kg\] (cart, motor and pinion reflected inertia).
    pub mass_kg: f64,
    /// Nominal viscous damping c̃ [N·s/m].
    pub damping_n_s_per_m: f64,
    /// Nominal spring to the wall k̃ [N/m].
    pub stiffness_n_per_m: f64,
}

impl ControlAffineModel for SpringCartModel {
    fn n_states(&self) -> usize {
        2
    }
    fn n_outputs(&self) -> usize {
        1
    }
    fn drift(&self, x: &[f64], f: &mut [f64]) {
        f[0] = x[1];
        f[1] = (-self.damping_n_s_per_m * x[1] - self.stiffness_n_per_m * x[0]) / self.mass_kg;
    }
    fn input_matrix(&self, _x: &[f64], g: &mut DMatrix<f64>) {
        g[(0, 0)] = 0.0;
        g[(1, 0)] = 1.0 / self.mass_kg;
    }
    fn output(&self, x: &[f64], y: &mut [f64]) {
        y[0] = x[0];
    }
    fn output_dynamics(&self, x: &[f64], out: &mut OutputDynamics) {
        // spec §1: A = L_g̃ L_f̃ y = 1/m̃, b = L_f̃² y = (−c̃ ẋ − k̃ x)/m̃.
        out.y[0] = x[0];
        out.y_dot[0] = x[1];
        out.a[(0, 0)] = 1.0 / self.mass_kg;
        out.b[0] = (-self.damping_n_s_per_m * x[1] - self.stiffness_n_per_m * x[0]) / self.mass_kg;
    }
    fn held_output_law(&self, output: usize) -> Option<(f64, f64)> {
        // spec §9.1: ÿ = u/m̃ − (c̃/m̃) ẏ − (k̃/m̃) y, linear with u held.
        (output == 0).then(|| (self.damping_n_s_per_m / self.mass_kg, self.stiffness_n_per_m / self.mass_kg))
    }
}
