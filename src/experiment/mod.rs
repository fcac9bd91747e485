//! Headless work: benchmarks, the Fig. 7 table, Monte-Carlo sweeps.

pub mod bench;
