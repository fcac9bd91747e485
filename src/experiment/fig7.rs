//! `cartlab experiment fig7`: the paper's Fig. 7 on the simulated rig — the nominal and the
//! robust CBF-CLF-QP, both with the case-1 nominal model, `x_d = 2 cm`, `x_max = 1 cm`, on
//! the six cases of spec §7, from rest at 0.

use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::closed_loop::{RunError, RunMetrics, run};
use crate::config::Profile;
use crate::config::profile::NOMINAL_PROFILE_TOML;
use crate::rig::Rig;

/// One run of the experiment: a shipped case under one of the two controllers.
#[derive(Debug, Clone, Serialize)]
pub struct Fig7Row {
    /// The shipped simulated case, 1 to 6 (spec §7).
    pub case: usize,
    /// The run's figures (peak and resting x1, time above x_max, verdict…).
    #[serde(flatten)]
    pub metrics: RunMetrics,
}

/// The Fig. 7 table: the twelve runs, case by case, nominal before robust.
#[derive(Debug, Clone, Serialize)]
pub struct Fig7Report {
    /// One row per case × controller, cases in order.
    pub rows: Vec<Fig7Row>,
}

/// One run's true x1 at every tick, for the figure (`cartlab experiment fig7 --plot`).
#[derive(Debug, Clone, Default)]
pub struct Fig7Trace {
    /// Session time of each tick's sample \[s\].
    pub t_s: Vec<f64>,
    /// True x1 at the end of each tick's hold \[m\].
    pub x1_m: Vec<f64>,
    /// Highest true x1 during each hold \[m\] (what a crossing between ticks shows in).
    pub x1_peak_m: Vec<f64>,
}

/// The two controllers of the experiment: the shipped nominal and robust profiles (the same
/// gains; only the controller differs).
pub fn profiles() -> Result<[Profile; 2], crate::config::ConfigError> {
    Ok([Profile::parse(Path::new("embedded:cbf-clf-qp.toml"), NOMINAL_PROFILE_TOML)?, Profile::embedded_default()?])
}

/// Shipped case `case` with its command acting `delay_ticks` ticks after its sample (the
/// case file's own delay when `None`).
pub fn case_rig(case: usize, delay_ticks: Option<u32>) -> Result<Rig, Fig7Error> {
    if let Some(d) = delay_ticks
        && d > 1
    {
        // The simulator's compute delay is zero or one tick (`[sim] compute_delay_ticks`).
        return Err(Fig7Error::Delay(d));
    }
    let mut rig = Rig::sim_case(case)?;
    if let (Some(d), Some(sim)) = (delay_ticks, rig.sim.as_mut()) {
        sim.compute_delay_ticks = d;
    }
    Ok(rig)
}

/// Runs the 12 runs (in parallel); with `record_dir`, one MCAP recording per run
/// (`fig7-case<N>-<controller>.mcap`).
pub fn run_fig7(
    rate_hz: Option<f64>,
    delay_ticks: Option<u32>,
    duration_s: f64,
    record_dir: Option<&Path>,
) -> Result<Fig7Report, Fig7Error> {
    Ok(run_fig7_traced(rate_hz, delay_ticks, duration_s, record_dir, false)?.0)
}

/// [`run_fig7`], and with `traced` each run's x1 trace (in the report's row order; empty
/// traces without it).
pub fn run_fig7_traced(
    rate_hz: Option<f64>,
    delay_ticks: Option<u32>,
    duration_s: f64,
    record_dir: Option<&Path>,
    traced: bool,
) -> Result<(Fig7Report, Vec<Fig7Trace>), Fig7Error> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(Fig7Error::Duration(duration_s));
    }
    let profiles = profiles()?;
    let jobs: Vec<(usize, &Profile)> = (1..=6).flat_map(|case| profiles.iter().map(move |p| (case, p))).collect();
    let runs = jobs
        .par_iter()
        .map(|&(case, profile)| {
            let rig = case_rig(case, delay_ticks)?;
            let rate = rate_hz.unwrap_or(profile.loop_rate_hz);
            let path = record_dir.map(|d| d.join(format!("fig7-case{case}-{}.mcap", profile.settings.kind.name())));
            let mut trace = Fig7Trace::default();
            let metrics = run(&rig, profile, rate, duration_s, path.as_deref(), |t| {
                // Truth is always there on a simulated rig; the estimate stands in otherwise.
                if traced {
                    let (x1, peak) = t.truth.as_ref().map_or((t.x_m[0], t.x_m[0]), |tr| (tr.x_m[0], tr.x1_peak_m));
                    trace.t_s.push(t.t_s);
                    trace.x1_m.push(x1);
                    trace.x1_peak_m.push(peak);
                }
            })?;
            Ok((Fig7Row { case, metrics }, trace))
        })
        .collect::<Result<Vec<_>, Fig7Error>>()?;
    let (rows, traces) = runs.into_iter().unzip();
    Ok((Fig7Report { rows }, traces))
}

/// Why `experiment fig7` (or `experiment rates`) could not run.
#[derive(Debug, thiserror::Error)]
pub enum Fig7Error {
    /// A shipped profile or case rig file did not load.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// One of the closed-loop runs failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The asked run length \[s\] is not finite and positive.
    #[error("--duration must be a finite number of seconds > 0, got {0}")]
    Duration(f64),
    /// The asked command delay \[ticks\] is more than the simulator's one tick.
    #[error("--delay-ticks: the simulator delays a command by 0 or 1 tick, got {0}")]
    Delay(u32),
}

impl Fig7Report {
    /// The report as a text table, one line per run: peak x1 and resting x1 \[cm\], time above
    /// x_max \[s\], max |u| \[N\], mean δ, infeasible ticks, step p99 \[µs\] and SAFE/VIOLATED.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<4} {:<18} {:>10} {:>12} {:>14} {:>9} {:>10} {:>7} {:>9}  {}\n",
            "case",
            "controller",
            "max x1 cm",
            "t>x_max s",
            "mean x1 2s cm",
            "max|u| N",
            "mean δ",
            "infeas",
            "p99 µs",
            "verdict"
        );
        for r in &self.rows {
            let m = &r.metrics;
            s += &format!(
                "{:<4} {:<18} {:>10.4} {:>12.3} {:>14.4} {:>9.2} {:>10.3} {:>7} {:>9.1}  {}\n",
                r.case,
                m.controller.name(),
                m.max_x1_m * 100.0,
                m.time_above_s,
                m.mean_x1_last2s_m * 100.0,
                m.max_abs_u_n,
                m.mean_delta,
                m.infeasible_ticks,
                m.step_p99_us,
                if m.violated { "VIOLATED" } else { "SAFE" }
            );
        }
        s
    }
}
