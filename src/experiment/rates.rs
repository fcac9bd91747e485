//! `cartlab experiment rates`: the six cases × {nominal, robust} × loop rates {1000, 500, 200,
//! 100} Hz × command delay d ∈ {0, 1} ticks, one row each — how the barrier's guarantee holds
//! as the loop slows and the command acts late (spec §9). Figures are on the simulator's
//! substeps (peak x1, time above x_max), not at the ticks.

use rayon::prelude::*;
use serde::Serialize;

use super::closed_loop::run;
use super::fig7::{Fig7Error, case_rig, profiles};
use crate::control::ControllerKind;

/// The loop rates of the study \[Hz\].
pub const RATES_HZ: [f64; 4] = [1000.0, 500.0, 200.0, 100.0];
/// The command delays of the study \[ticks\].
pub const DELAYS: [u32; 2] = [0, 1];

/// One run of the study.
#[derive(Debug, Clone, Serialize)]
pub struct RateRow {
    /// The shipped simulated case, 1 to 6 (spec §7).
    pub case: usize,
    /// The nominal or the robust CBF-CLF-QP.
    pub controller: ControllerKind,
    /// Loop rate of the run, one of `RATES_HZ` \[Hz\].
    pub rate_hz: f64,
    /// Ticks between a sample and the instant its command acts, one of `DELAYS`.
    pub delay_ticks: u32,
    /// Largest true x1 over the plant's substeps while armed \[m\].
    pub max_x1_m: f64,
    /// Time the true x1 spent above x_max while armed, over the substeps \[s\].
    pub time_above_s: f64,
    /// Mean true x1 over the last 2 s of the run \[m\].
    pub mean_x1_last2s_m: f64,
    /// Armed ticks whose QP had no solution (the braking fallback acted).
    pub infeasible_ticks: usize,
    /// The true x1 passed x_max by more than one encoder count at some substep.
    pub violated: bool,
    /// Control step p99 \[µs\] (estimate, QP, safety; not the simulator).
    pub step_p99_us: f64,
}

/// The rate study: every case × controller × rate × delay, and what they share.
#[derive(Debug, Clone, Serialize)]
pub struct RatesReport {
    /// The barrier limit x_max of the robust profile (the nominal one has the same) \[m\].
    pub x_max_m: f64,
    /// Length of every run \[s\].
    pub duration_s: f64,
    /// One row per run, case by case, then controller, rate and delay.
    pub rows: Vec<RateRow>,
}

/// Runs the 96 runs in parallel, each `duration_s` long.
pub fn run_rates(duration_s: f64) -> Result<RatesReport, Fig7Error> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(Fig7Error::Duration(duration_s));
    }
    let profiles = profiles()?;
    let mut jobs = Vec::new();
    for case in 1..=6 {
        for p in 0..profiles.len() {
            for rate in RATES_HZ {
                for d in DELAYS {
                    jobs.push((case, p, rate, d));
                }
            }
        }
    }
    let rows = jobs
        .par_iter()
        .map(|&(case, p, rate_hz, d)| {
            let rig = case_rig(case, Some(d))?;
            let m = run(&rig, &profiles[p], rate_hz, duration_s, None, |_| {})?;
            Ok(RateRow {
                case,
                controller: m.controller,
                rate_hz,
                delay_ticks: d,
                max_x1_m: m.max_x1_m,
                time_above_s: m.time_above_s,
                mean_x1_last2s_m: m.mean_x1_last2s_m,
                infeasible_ticks: m.infeasible_ticks,
                violated: m.violated,
                step_p99_us: m.step_p99_us,
            })
        })
        .collect::<Result<Vec<_>, Fig7Error>>()?;
    Ok(RatesReport { x_max_m: profiles[1].x_max, duration_s, rows })
}

impl RatesReport {
    /// The study as a text table, one line per run: peak and resting x1 \[cm\], time above x_max
    /// \[s\], infeasible ticks and the SAFE/VIOLATED verdict.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<4} {:<18} {:>7} {:>2} {:>10} {:>10} {:>14} {:>7}  {}\n",
            "case", "controller", "rate Hz", "d", "max x1 cm", "t>x_max s", "mean x1 2s cm", "infeas", "verdict"
        );
        for r in &self.rows {
            s += &format!(
                "{:<4} {:<18} {:>7.0} {:>2} {:>10.4} {:>10.3} {:>14.4} {:>7}  {}\n",
                r.case,
                r.controller.name(),
                r.rate_hz,
                r.delay_ticks,
                r.max_x1_m * 100.0,
                r.time_above_s,
                r.mean_x1_last2s_m * 100.0,
                r.infeasible_ticks,
                if r.violated { "VIOLATED" } else { "SAFE" }
            );
        }
        s
    }
}
