#![doc = include_str!("spec.md")]

pub mod barrier;
pub mod care;
pub mod clf;
mod controller;
pub mod family;
pub mod qp;
pub mod reach;
pub mod report;
pub mod robust;
mod rows;
pub mod sampled;
mod settings;

pub use barrier::{BarrierForm, BarrierValues, OutputBarrier, UpperLimit};
pub use clf::ResClf;
pub use controller::{ControlError, QpController};
pub use family::{ControllerKind, UnknownController};
pub use qp::{QpSolveError, QpStatus, SolverKind};
pub use report::{RowLabel, TickReport};
pub use robust::{ConstantBound, Uncertainty};
pub use sampled::{MAX_DELAY_TICKS, SamplingSpec};
/// The plausibility ranges every profile value and live edit is checked against.
pub use settings::ranges as settings_ranges;
pub use settings::{BarrierSpec, QpSettings, SettingsError};

use crate::model::SpringCartModel;

/// The controller the console runs on the cart: the spring-cart nominal model and the
/// barrier `h = x_max − x1`.
pub type CartController = QpController<SpringCartModel, UpperLimit>;
