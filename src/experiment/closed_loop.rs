//! A headless closed loop of a profile's controller on a simulated rig: the engine in
//! lock-step (as fast as the machine goes), armed from the first tick, from rest at 0.
//! Produces the figures of one Fig. 7 row and, optionally, a recording.

use std::path::Path;

use serde::Serialize;
use thiserror::Error;

use crate::config::Profile;
use crate::control::{ControllerKind, SolverKind};
use crate::engine::{Intent, LoopMode, Script};
use crate::rig::Rig;
use crate::session::{Session, SessionConfig, SessionError};
use crate::vocab::{ChannelTap, RecordMsg, SafetyState, TickRecord};

/// Why a headless closed-loop run produced no figures.
#[derive(Debug, Error)]
pub enum RunError {
    /// The session could not be built (profile, rig or recorder set-up).
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The engine stopped the loop with an error.
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    /// The run's MCAP recording could not be finished.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The named rig has no `[sim]` section: these experiments need the simulator's truth.
    #[error("rig `{0}` is not a simulated rig")]
    NotSimulated(String),
    /// A shutdown signal stopped the session before its end.
    #[error("interrupted by a signal during the run on `{rig}` (its recording, if any, was finished)")]
    Interrupted {
        /// Name of the rig the interrupted run was on.
        rig: String,
    },
    /// Clarabel's answer to a checked tick's QP differed from the exact solver's by more than
    /// `CROSS_CHECK_TOLERANCE`.
    #[error("rig `{rig}`, tick {tick}: the exact solver and clarabel disagree by {disagreement:e} of s_μ")]
    CrossCheck {
        /// Name of the rig the run was on.
        rig: String,
        /// The tick whose two solutions disagreed.
        tick: u64,
        /// Their difference in the scaled variables, as a fraction of `s_μ`.
        disagreement: f64,
    },
}

/// The figures of one run (a row of `cartlab experiment fig7`).
#[derive(Debug, Clone, Serialize)]
pub struct RunMetrics {
    /// Name of the simulated rig (the Fig. 7 case or a sweep draw).
    pub rig: String,
    /// The profile's controller, the QP run at every tick.
    pub controller: ControllerKind,
    /// Loop rate of the run \[Hz\].
    pub rate_hz: f64,
    /// Ticks between a sample and the instant its command acts (`[sim] compute_delay_ticks`).
    pub delay_ticks: u32,
    /// Length of the run \[s\].
    pub duration_s: f64,
    /// The profile's barrier limit x_max \[m\].
    pub x_max_m: f64,
    /// Largest *true* x1 over the armed ticks \[m\], over the plant's RK4 substeps (not only
    /// at the ticks); `f64::MIN` if never armed. This and the travel figures below are over
    /// the armed ticks only (issue 26): a scripted run's disarmed time is the cart on its own.
    pub max_x1_m: f64,
    /// Time the true x1 spent above the x_max in force \[s\], over the substeps (crossings
    /// interpolated), while armed.
    pub time_above_s: f64,
    /// Mean true x1 over the last 2 s \[m\].
    pub mean_x1_last2s_m: f64,
    /// Largest |u| the controller commanded over the run's ticks \[N\].
    pub max_abs_u_n: f64,
    /// The CLF slack δ averaged over the run's ticks (spec §2; on a fallback tick, the CLF
    /// violation its braking command implies).
    pub mean_delta: f64,
    /// Armed ticks whose QP had no solution.
    pub infeasible_ticks: usize,
    /// Ticks the loop was armed (all of them for `run`, which arms at 0).
    pub armed_ticks: usize,
    /// 99th percentile of the engine's control step, sample arrival to just before the send
    /// \[µs\] (estimate, QP, safety; not the simulator's integration).
    pub step_p99_us: f64,
    /// The true x1 exceeded the x_max in force by more than one encoder count at some
    /// substep of an armed tick.
    pub violated: bool,
    /// Ticks clarabel solved beside the exact solver, and their largest disagreement (in
    /// the scaled variables: a fraction of the input's reach `s_μ`).
    pub cross_checked_ticks: usize,
    /// Largest disagreement over the cross-checked ticks, as a fraction of `s_μ` (0 if none).
    pub worst_cross_check: f64,
}

/// Every this many ticks clarabel solves the exact solver's QP too.
pub const CROSS_CHECK_EVERY: u32 = 64;
/// The largest disagreement accepted, as a fraction of `s_μ` (scaled variables).
pub const CROSS_CHECK_TOLERANCE: f64 = 1e-6;

/// Runs `profile` on the simulated `rig` for `duration_s` at `rate_hz`; `on_tick` sees every
/// tick afterwards; `record` writes the run to an MCAP file.
pub fn run(
    rig: &Rig,
    profile: &Profile,
    rate_hz: f64,
    duration_s: f64,
    record: Option<&Path>,
    on_tick: impl FnMut(&TickRecord),
) -> Result<RunMetrics, RunError> {
    run_scripted(rig, profile, rate_hz, duration_s, Script { steps: vec![(0.0, Intent::Arm)] }, record, on_tick)
}

/// [`run`] with `script` instead of arming at 0 (an excitation session, `experiment identify`).
pub fn run_scripted(
    rig: &Rig,
    profile: &Profile,
    rate_hz: f64,
    duration_s: f64,
    script: Script,
    record: Option<&Path>,
    mut on_tick: impl FnMut(&TickRecord),
) -> Result<RunMetrics, RunError> {
    if rig.sim.is_none() {
        return Err(RunError::NotSimulated(rig.name.clone()));
    }
    // The cart's QP is tiny: the exact solver answers it in a few µs, and clarabel checks it
    // on a sample of ticks (spec §5).
    let mut profile = profile.with_solver(SolverKind::Exact);
    profile.settings.cross_check_every = CROSS_CHECK_EVERY;
    let profile = &profile;
    let ticks = (duration_s * rate_hz).round() as usize;
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script,
        record: record.map(Path::to_path_buf),
        // Room for every tick plus the intents, events and stats: nothing may be dropped here.
        recorder_queue: ticks + 1024,
        ..SessionConfig::new(rig.clone(), profile.clone(), rate_hz)
    };
    // A caught shutdown signal (host::catch_interrupts) stops the session the orderly way,
    // its recording finished like `run`'s, and ends the experiment.
    let Session { mut engine, recorder, .. } = cfg.build(crate::host::interrupt_flag())?;
    let (tap, rx, dropped) = ChannelTap::new(ticks + 1024);
    engine.add_tap(Box::new(tap));
    let summary = engine.run()?;
    if let Some(r) = recorder {
        r.finish()?;
    }
    if crate::host::interrupted() {
        return Err(RunError::Interrupted { rig: rig.name.clone() });
    }
    debug_assert_eq!(dropped.load(std::sync::atomic::Ordering::Relaxed), 0);

    let one_count_m = 1.0 / rig.conv.counts_per_m[0];
    let dt = 1.0 / rate_hz;
    let last2_from = ticks.saturating_sub((2.0 * rate_hz).round() as usize);
    let mut m = RunMetrics {
        rig: rig.name.clone(),
        controller: profile.settings.kind,
        rate_hz,
        delay_ticks: rig.sim.as_ref().map_or(0, |s| s.compute_delay_ticks),
        duration_s,
        x_max_m: profile.x_max,
        max_x1_m: f64::MIN,
        time_above_s: 0.0,
        mean_x1_last2s_m: 0.0,
        max_abs_u_n: 0.0,
        mean_delta: 0.0,
        infeasible_ticks: 0,
        armed_ticks: 0,
        step_p99_us: summary.step_p99_us,
        violated: false,
        cross_checked_ticks: 0,
        worst_cross_check: 0.0,
    };
    let (mut n, mut sum_last2, mut n_last2) = (0usize, 0.0, 0usize);
    for msg in rx.try_iter() {
        let RecordMsg::Tick(t) = msg else { continue };
        // The engine reads the truth after the tick's command was applied: the true state
        // at the end of the tick, and the peak and the time above x_max over the hold.
        let (x1, peak, above_s) = match t.truth {
            Some(tr) => (tr.x_m[0], tr.x1_peak_m, tr.above_s),
            None => (t.x_m[0], t.x_m[0], if t.x_m[0] > t.x_max_m { dt } else { 0.0 }),
        };
        let armed = t.safety == SafetyState::Armed;
        if armed {
            m.armed_ticks += 1;
            m.max_x1_m = m.max_x1_m.max(peak);
            m.time_above_s += above_s;
            m.infeasible_ticks += usize::from(t.report.fallback);
            // spec §7 verdict: the *true* x1 above x_max by more than one count.
            if peak > t.x_max_m + one_count_m {
                m.violated = true;
            }
        }
        if t.tick as usize >= last2_from {
            sum_last2 += x1;
            n_last2 += 1;
        }
        m.max_abs_u_n = m.max_abs_u_n.max(t.report.u[0].abs());
        m.mean_delta += t.report.delta_slack;
        let check = t.report.cross_check;
        if !check.is_nan() {
            m.cross_checked_ticks += 1;
            m.worst_cross_check = m.worst_cross_check.max(check);
            if check > CROSS_CHECK_TOLERANCE {
                return Err(RunError::CrossCheck { rig: rig.name.clone(), tick: t.tick, disagreement: check });
            }
        }
        n += 1;
        on_tick(&t);
    }
    m.mean_delta /= n.max(1) as f64;
    m.mean_x1_last2s_m = sum_last2 / n_last2.max(1) as f64;
    Ok(m)
}
