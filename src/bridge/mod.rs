//! The console ↔ bridge link: the wire protocol a hardware bridge speaks (a microcontroller
//! on a serial line, or a LabVIEW/FPGA DAQ on UDP), as a sans-io codec shared by both
//! transports ([`protocol`]).
//!
//! The protocol itself is specified in `rigs/README.md`, section "Bridge wire protocol",
//! which is written so that the firmware can be written from it alone. In short:
//!
//! - every message is a fixed-layout, little-endian **payload** whose first byte is its type
//!   and whose second byte is the protocol version ([`protocol::PROTOCOL_VERSION`] = 1);
//! - a **frame** is `COBS(payload ‖ CRC-32(payload) LE) ‖ 0x00`;
//! - on a serial line frames follow each other as one byte stream
//!   ([`protocol::FrameDecoder`]); over UDP each datagram carries exactly one frame
//!   ([`protocol::decode_datagram`]);
//! - the bridge numbers its samples; the console answers each one with a command echoing
//!   its number ([`protocol::SeqTracker`], [`protocol::command_is_current`]).
//!
//! On top of the protocol: [`transport`] carries frames over a serial line or UDP,
//! [`backend`] is the console's side as an engine backend, [`failsafe`] the braking a 1.1
//! bridge applies after a trip (and the Failsafe that asks for it), and [`emulator`] plays a
//! bridge in front of the simulated plant, with fault injection. `rigs/bridge/` holds a
//! reference bridge in portable C, written from the document.
//!
//! Nothing in [`protocol`] does I/O or allocates: the encoders write into caller buffers, the
//! stream decoder keeps one fixed buffer of [`protocol::MAX_FRAME_LEN`] bytes, and every
//! message and error type is `Copy`.

pub mod backend;
pub mod emulator;
mod emulator_error;
mod emulator_port;
mod emulator_report;
pub mod failsafe;
pub mod protocol;
pub mod transport;

pub use protocol::{
    CodecError, CommandMsg, DecoderStats, ErrorKind, ErrorMsg, FrameDecoder, HelloMsg, MAX_FRAME_LEN, MAX_PAYLOAD_LEN,
    Message, PROTOCOL_VERSION, PingMsg, PongMsg, SampleMsg, SeqClass, SeqTracker, command_is_current, decode_datagram,
    encode_frame,
};
