//! cartlab: a lab console for robust safety-critical control of a spring-cart rig.
//!
//! The controllers are those of Nguyen & Sreenath, *Optimal Robust Safety-Critical Control
//! for Dynamic Robotics* (see `control`); the rest of the crate runs them on a simulator or a
//! rig, records and reviews sessions.

// Index loops mirror the subscripts of the spec's equations (μ_i, A_ij); iterator chains
// over several arrays at once would hide them.
#![allow(clippy::needless_range_loop)]
// Habits the compiler enforces (issue 22; `cargo clippy --all-targets -- -D warnings` in CI):
// no `unwrap`/`expect` in the library outside its tests (real input gets a typed error), and
// every `unsafe` says why it is sound.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used))]
#![warn(clippy::undocumented_unsafe_blocks)]

pub mod backend;
pub mod bridge;
pub mod clock;
pub mod config;
pub mod control;
pub mod engine;
pub mod estimator;
pub mod experiment;
pub mod figure;
pub mod host;
pub mod identify;
pub mod live;
pub mod model;
pub mod output;
pub mod plant;
pub mod record;
pub mod rig;
pub mod session;
pub mod sim;
pub mod tui;
pub mod vocab;
