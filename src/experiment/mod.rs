//! Headless work: benchmarks, the Fig. 7 table, Monte-Carlo sweeps, the identification
//! checked against the simulator.

pub mod bench;
pub mod closed_loop;
pub mod fig7;
pub mod identify;
pub mod rates;
pub mod sweep;
