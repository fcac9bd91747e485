//! Why an emulated bridge cannot start or go on: not a simulated rig, a plant it cannot
//! integrate, options out of range, a link that cannot be made.

use thiserror::Error;

use super::transport::TransportError;
use crate::plant::PlantError;

/// Why an emulator cannot start or go on.
#[derive(Debug, Error)]
pub enum EmulatorError {
    #[error("the emulator needs a simulated rig (backend = \"sim\"): {0}")]
    NotSimulated(String),
    #[error("the simulated plant: {0}")]
    Plant(#[from] PlantError),
    #[error("{0}")]
    Options(String),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("pseudo-terminal: {0}")]
    Pty(String),
}
