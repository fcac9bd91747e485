//! Headless work: benchmarks, the Fig. 7 table, Monte-Carlo sweeps.

pub mod bench;
pub mod closed_loop;
pub mod fig7;
pub mod rates;
pub mod sweep;
