//! `cartlab experiment identify`: the identification checked against the simulator's truth
//! (spec §10.7). Per case: the shipped excitation script (`profiles/excite.toml`) recorded
//! under the shipped robust profile, `identify` on the recording, the profile it writes loaded
//! back, and the robust controller run with it on the same plant beside the shipped profile —
//! the identified model against the true one, the bounds against the true Δ along the
//! validation run, and the two runs' peak and resting x1.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use super::closed_loop::{self, RunError, RunMetrics, run_scripted};
use crate::config::Profile;
use crate::engine::{Intent, Script};
use crate::identify::bounds::score;
use crate::identify::{IdentifiedBounds, IdentifiedModel, IdentifyError, IdentifyOptions, identify, profile_out};
use crate::rig::Rig;

/// The excitation session the experiment records (the file README.md documents).
pub const EXCITE_SCRIPT_TOML: &str = include_str!("../../profiles/excite.toml");
/// The validation runs' length \[s\] (as `experiment fig7`).
pub const VALIDATION_S: f64 = 10.0;

/// Why `experiment identify` could not finish a case.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyExperimentError {
    /// A shipped profile, the excitation script, a case rig or the written profile did not load.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The excitation or a validation run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// `identify` refused the case's excitation recording, or could not write its profile.
    #[error("case {case}: {source}")]
    Identify {
        /// The shipped simulated case, 1 to 6.
        case: usize,
        /// The identification's own error.
        source: IdentifyError,
    },
    /// The case's rig has no simulator, hence no truth to check against.
    #[error("case {0} is not a simulated rig")]
    NotSimulated(usize),
    /// A scratch file (the recording or the written profile) could not be used.
    #[error("{path}: {cause}")]
    Scratch {
        /// The scratch file under the temporary directory.
        path: PathBuf,
        /// The I/O error on it.
        cause: std::io::Error,
    },
}

/// Cart 1 as the simulator has it, and the chain it drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrueCart {
    /// Cart 1's total mass, damping, Coulomb level and spring to the base.
    pub mass_kg: f64,
    /// Cart 1's viscous damping c1 \[N·s/m\].
    pub damping_n_s_per_m: f64,
    /// Cart 1's Coulomb friction level Fc1 \[N\].
    pub coulomb_n: f64,
    /// Stiffness of cart 1's spring to the base \[N/m\] (0 if none).
    pub stiffness_n_per_m: f64,
    /// Every cart's mass together (what a cart dragged along rigidly would add).
    pub chain_mass_kg: f64,
}

/// The true Δ along the validation run against the identified bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrueDelta {
    /// `Δ2 = m̃/m1 − 1` of the identified m̃.
    pub delta2: f64,
    /// The largest `|Δ1|` over the holds, `Δ1 = ẍ1 − (1 + Δ2) μ` (hold averages).
    pub max_abs_delta1: f64,
    /// Holds of the validation run scored, one per tick carrying the simulator's truth.
    pub holds: usize,
    /// Holds whose true acceleration the bounds explain: some `Δ2 ∈ [Δ2min, Δ2max]` and
    /// `|Δ1| ≤ Δ1max` give it (what the robust rows rely on, spec §10.7).
    pub explained: f64,
    /// Holds whose own pair `(Δ1, Δ2)` lies in the box.
    pub in_box: f64,
}

/// One case of the experiment: the identified model beside the true cart, the bounds beside
/// the true Δ, and the validation run beside the shipped profile's.
#[derive(Debug, Clone, Serialize)]
pub struct CaseRow {
    /// The shipped simulated case, 1 to 6 (spec §7).
    pub case: usize,
    /// Cart 1 and the chain as the simulator has them.
    pub truth: TrueCart,
    /// Mass, damping, Coulomb level and stiffness `identify` found in the excitation recording.
    pub identified: IdentifiedModel,
    /// Standard errors of mass, damping, Coulomb, stiffness.
    pub std_error: [f64; 4],
    /// The Δ1max and \[Δ2min, Δ2max\] `identify` chose (spec §10.4).
    pub bounds: IdentifiedBounds,
    /// The true Δ over the validation run's holds against those bounds.
    pub true_delta: TrueDelta,
    /// The robust controller run for `VALIDATION_S` with the written (identified) profile.
    pub validation: RunMetrics,
    /// The same run with the shipped robust profile, for comparison.
    pub shipped: RunMetrics,
    /// The warnings `identify` gave for the recording.
    pub warnings: Vec<String>,
}

impl CaseRow {
    /// Relative error of the mass against cart 1's.
    pub fn mass_error(&self) -> f64 {
        self.identified.mass_kg / self.truth.mass_kg - 1.0
    }
}

/// What `experiment identify` found, case by case.
#[derive(Debug, Clone, Serialize)]
pub struct IdentifyReport {
    /// Loop rate of the excitation and validation runs \[Hz\].
    pub rate_hz: f64,
    /// Length of the recorded excitation session: the script's last excitation end plus 1 s \[s\].
    pub excitation_s: f64,
    /// One row per case asked, in the order asked.
    pub rows: Vec<CaseRow>,
}

/// A scratch file name unique to this process, case and purpose.
fn scratch(case: usize, what: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    std::env::temp_dir().join(format!("cartlab-identify-{}-{case}-{nanos}-{what}", std::process::id()))
}

/// Runs `cases` (in parallel) at `rate_hz` (default: the shipped profile's).
pub fn run_cases(cases: &[usize], rate_hz: Option<f64>) -> Result<IdentifyReport, IdentifyExperimentError> {
    let shipped = Profile::embedded_default()?;
    let script = Script::parse(Path::new("embedded:profiles/excite.toml"), EXCITE_SCRIPT_TOML)?;
    let end = script
        .steps
        .iter()
        .map(|(at, i)| match i {
            Intent::Excite(e) => at + e.duration_s,
            _ => *at,
        })
        .fold(0.0, f64::max);
    let excitation_s = end + 1.0;
    let rate = rate_hz.unwrap_or(shipped.loop_rate_hz);
    let rows = cases
        .par_iter()
        .map(|&case| one_case(case, &shipped, &script, rate, excitation_s))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(IdentifyReport { rate_hz: rate, excitation_s, rows })
}

fn one_case(
    case: usize,
    shipped: &Profile,
    script: &Script,
    rate: f64,
    excitation_s: f64,
) -> Result<CaseRow, IdentifyExperimentError> {
    let rig = Rig::sim_case(case)?;
    let plant = &rig.sim.as_ref().ok_or(IdentifyExperimentError::NotSimulated(case))?.plant;
    let cart1 = &plant.carts[0];
    let truth = TrueCart {
        mass_kg: cart1.total_mass_kg(),
        damping_n_s_per_m: cart1.damping_n_s_per_m,
        coulomb_n: cart1.coulomb_n,
        stiffness_n_per_m: cart1.wall_spring_n_per_m,
        chain_mass_kg: plant.carts.iter().map(|c| c.total_mass_kg()).sum(),
    };
    let recording = scratch(case, "excite.mcap");
    let written = scratch(case, "identified.toml");
    let cleanup = || {
        let _ = std::fs::remove_file(&recording);
        let _ = std::fs::remove_file(&written);
    };
    let result = (|| {
        run_scripted(&rig, shipped, rate, excitation_s, script.clone(), Some(&recording), |_| {})?;
        let id = identify(&recording, &IdentifyOptions::default())
            .map_err(|source| IdentifyExperimentError::Identify { case, source })?;
        let (profile, _, _) = profile_out::write_profile(&id, &written, profile_out::WriteChoice::default())
            .map_err(|source| IdentifyExperimentError::Identify { case, source })?;
        let profile = Profile::load(&written).map(|p| Profile { text: profile.text, ..p })?;
        Ok::<_, IdentifyExperimentError>((id, profile))
    })();
    cleanup();
    let (id, profile) = result?;

    // The true Δ of every hold of the validation run (spec §10.7): hold j runs from the
    // truth of tick j − 1 to that of tick j under the force sent d ticks before.
    let (m, b) = (id.model, id.bounds);
    let delta2 = m.mass_kg / truth.mass_kg - 1.0;
    let d = rig.sim.as_ref().map_or(0, |s| s.compute_delay_ticks as usize);
    let t = 1.0 / rate;
    let (mut prev, mut sent) = ((0.0f64, 0.0f64), Vec::new());
    let (mut holds, mut explained, mut in_box, mut max_d1) = (0usize, 0usize, 0usize, 0.0f64);
    let validation = closed_loop::run(&rig, &profile, rate, VALIDATION_S, None, |tick| {
        sent.push(tick.u_sent_n);
        let Some(tr) = tick.truth else { return };
        let (x1, v1) = (tr.x_m[0], tr.v_m_s[0]);
        let acting = sent.len().checked_sub(1 + d).map_or(0.0, |i| sent[i]);
        let acc = (v1 - prev.1) / t;
        let (x_mid, v_mid) = ((x1 + prev.0) / 2.0, (v1 + prev.1) / 2.0);
        let mu = (acting - m.damping_n_s_per_m * v_mid - m.stiffness_n_per_m * x_mid) / m.mass_kg;
        let delta1 = acc - (1.0 + delta2) * mu;
        max_d1 = max_d1.max(delta1.abs());
        holds += 1;
        explained += usize::from(score(acc - mu, mu, b.delta2_min, b.delta2_max) <= b.delta1_max);
        in_box += usize::from((b.delta2_min..=b.delta2_max).contains(&delta2) && delta1.abs() <= b.delta1_max);
        prev = (x1, v1);
    })?;
    let shipped_run = closed_loop::run(&rig, shipped, rate, VALIDATION_S, None, |_| {})?;
    let n = holds.max(1) as f64;
    Ok(CaseRow {
        case,
        truth,
        identified: m,
        std_error: id.details.std_error,
        bounds: b,
        true_delta: TrueDelta {
            delta2,
            max_abs_delta1: max_d1,
            holds,
            explained: explained as f64 / n,
            in_box: in_box as f64 / n,
        },
        validation,
        shipped: shipped_run,
        warnings: id.warnings,
    })
}

impl IdentifyReport {
    /// The report as two text tables: per case the identified model ± standard error against the
    /// truth, then the bounds against the true Δ and the two validation runs' peak and resting x1 \[mm\].
    pub fn table(&self) -> String {
        let mut s = format!(
            "excitation {:.0} s (profiles/excite.toml) under the shipped robust profile, validation {VALIDATION_S} s, {:.0} Hz\n\n",
            self.excitation_s, self.rate_hz
        );
        s += &format!(
            "{:<4} {:>17} {:>8} {:>17} {:>16} {:>15} {:>16}\n",
            "case", "mass kg (err)", "cart1", "damping N·s/m", "Coulomb N", "stiffness N/m", "chain mass kg"
        );
        for r in &self.rows {
            let (i, t, se) = (&r.identified, &r.truth, &r.std_error);
            s += &format!(
                "{:<4} {:>7.3}±{:<5.3}{:>+4.0}% {:>8.3} {:>7.2}±{:<4.2}({:>4.1}) {:>6.3}±{:<4.3}({:.2}) {:>7.1}±{:<4.1}({:>3.0}) {:>10.3}\n",
                r.case,
                i.mass_kg,
                se[0],
                r.mass_error() * 100.0,
                t.mass_kg,
                i.damping_n_s_per_m,
                se[1],
                t.damping_n_s_per_m,
                i.coulomb_n,
                se[2],
                t.coulomb_n,
                i.stiffness_n_per_m,
                se[3],
                t.stiffness_n_per_m,
                t.chain_mass_kg
            );
        }
        s += &format!(
            "\n{:<4} {:>10} {:>17} {:>9} {:>11} {:>10} {:>9}   {:>20} {:>20}\n",
            "case",
            "Δ1max",
            "Δ2 interval",
            "true Δ2",
            "max|Δ1|",
            "explained",
            "in box",
            "max x1 mm id/ship",
            "mean 2 s mm id/ship"
        );
        for r in &self.rows {
            let (b, d, v, sh) = (&r.bounds, &r.true_delta, &r.validation, &r.shipped);
            s += &format!(
                "{:<4} {:>10.3} [{:>6.3}, {:>6.3}] {:>9.3} {:>11.3} {:>9.2}% {:>8.2}%   {:>9.3} / {:<8.3} {:>9.3} / {:<8.3} {}\n",
                r.case,
                b.delta1_max,
                b.delta2_min,
                b.delta2_max,
                d.delta2,
                d.max_abs_delta1,
                d.explained * 100.0,
                d.in_box * 100.0,
                v.max_x1_m * 1e3,
                sh.max_x1_m * 1e3,
                v.mean_x1_last2s_m * 1e3,
                sh.mean_x1_last2s_m * 1e3,
                if v.violated || v.max_x1_m > v.x_max_m { "CROSSED" } else { "safe" }
            );
        }
        s
    }
}
