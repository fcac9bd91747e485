//! Why an emulated bridge cannot start or go on: not a simulated rig, a plant it cannot
//! integrate, options out of range, a link that cannot be made.

use thiserror::Error;

use super::transport::TransportError;
use crate::plant::PlantError;

/// Why an emulator cannot start or go on.
#[derive(Debug, Error)]
pub enum EmulatorError {
    /// The rig, named by its source, is not a `backend = "sim"` rig: there is no plant to put behind the link.
    #[error("the emulator needs a simulated rig (backend = \"sim\"): {0}")]
    NotSimulated(String),
    /// The rig's simulated plant cannot be built from its parameters.
    #[error("the simulated plant: {0}")]
    Plant(#[from] PlantError),
    /// An option out of range (a probability, a delay, a zero rate or watchdog), the flag named in the message.
    #[error("{0}")]
    Options(String),
    /// The link could not be made or failed (a UDP socket that does not bind, an I/O error).
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The pseudo-terminal, or the symlink to its slave, could not be made.
    #[error("pseudo-terminal: {0}")]
    Pty(String),
}
