//! The controller core (control-spec §1–§6): RES-CLF, barriers, robust rows, the QP family
//! and its two solvers. Pure functions of (state, settings) → command + report; nothing here
//! knows about time, threads, files or the rig.

pub mod barrier;
pub mod care;
pub mod clf;
mod controller;
pub mod family;
pub mod qp;
pub mod report;
pub mod robust;
mod rows;
mod settings;

pub use barrier::{BarrierForm, BarrierValues, OutputBarrier, UpperLimit};
pub use clf::ResClf;
pub use controller::{ControlError, QpController};
pub use family::{ControllerKind, UnknownController};
pub use qp::{QpSolveError, QpStatus, SolverKind};
pub use report::{RowLabel, TickReport};
pub use robust::{ConstantBound, Uncertainty};
pub use settings::{BarrierSpec, QpSettings, SettingsError};

use crate::model::SpringCartModel;

/// The controller the console runs on the cart: the spring-cart nominal model and the
/// barrier `h = x_max − x1`.
pub type CartController = QpController<SpringCartModel, UpperLimit>;
