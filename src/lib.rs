//! cartlab: a lab console for robust safety-critical control of a spring-cart rig.
//!
//! The controllers are those of Nguyen & Sreenath, *Optimal Robust Safety-Critical Control
//! for Dynamic Robotics* (see `control`); the rest of the crate runs them on a simulator or a
//! rig, records and reviews sessions.

pub mod config;
pub mod control;
pub mod model;
