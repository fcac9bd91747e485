//! `cartlab identify`: the nominal model and the Δ bounds from a recording (spec §10). Owns
//! the pipeline — the ticks taken from the recording ([`data`]), the smoothing differentiator
//! ([`differentiator`]), the least-squares fit ([`fit`]), the bounds, the Pareto front and the
//! conformal quantile ([`bounds`]), the written Δ1max against every segment ([`cover`]), the refusals ([`error`]) and the profile written from the
//! result ([`profile_out`]); and the residuals of a session under its own model, for review's
//! scatter ([`residual`]).

pub mod bounds;
pub mod cover;
pub mod data;
pub mod differentiator;
pub mod error;
pub mod fit;
pub mod pick;
pub mod profile_out;
pub mod replay;
mod report;
pub mod residual;

use std::path::{Path, PathBuf};

use serde::Serialize;

use bounds::{ParetoPoint, Quantile, Residual, calibration_needed, conformal_quantile, pareto, segment_scores};
use data::Series;
use differentiator::SavitzkyGolay;
pub use error::IdentifyError;
use fit::{Fit, Row};

/// The coverage of `--coverage` when not given.
pub const DEFAULT_COVERAGE: f64 = 0.99;
/// The longest a conformal segment lasts \[s\] (spec §10.4): short enough that a 60 s session
/// holds the 99 held-out segments coverage 0.99 needs, long enough to span the
/// differentiator's window several times.
pub const SEGMENT_S: f64 = 0.25;
/// The differentiator's half-width \[s\] (spec §10.2).
pub const HALF_WIDTH_S: f64 = 0.015;
/// Refusal thresholds (spec §10.5).
pub const MIN_ARMED_FRACTION: f64 = 0.5;
/// The least share of the ticks between the first and the last recorded with a position and
/// a force (spec §10.5).
pub const MIN_RECORDED_FRACTION: f64 = 0.5;
/// The largest fraction of the armed ticks whose force may sit at an input bound.
pub const MAX_SATURATED_FRACTION: f64 = 0.05;
/// The largest condition number of the fit's unit-norm regressors.
pub const MAX_CONDITION: f64 = 1e3;
/// The largest relative standard error of the fitted mass (above it: no excitation).
pub const MAX_MASS_RELATIVE_SE: f64 = 0.05;
/// The smallest fraction of the fit's usable ticks on which the cart moves faster than `STICK_SPEED_M_S`.
pub const MIN_MOVING_FRACTION: f64 = 0.2;
/// Below this speed \[m/s\] a tick is left out of the fit: a cart at rest is held by static
/// friction, which `F_c sgn(ẋ)` does not model (its residual still enters the bounds).
pub const STICK_SPEED_M_S: f64 = 2e-3;
/// Δ2's interval is the mass's `±3` standard errors (spec §10.4).
pub const MASS_SIGMAS: f64 = 3.0;
/// Interleaved batches of the batch standard error.
pub const BATCHES: usize = 8;

/// How `cartlab identify` cuts and smooths the recording, and the coverage it asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// Conformal coverage `C` in (0, 1).
    pub coverage: f64,
    /// Δ1max covers every segment's score, not only the quantile (spec §10.4, the default;
    /// `--coverage C` asks for the quantile alone).
    pub covering: bool,
    /// The point of the front written (`--pick`, `--delta2-max`; spec §10.4).
    pub pick: pick::Pick,
    /// Length of a segment, even ones fitting the model and odd ones held out \[s\] (spec §10.4).
    pub segment_s: f64,
    /// The differentiator's half-width `M T` \[s\], rounded to whole ticks (spec §10.2).
    pub half_width_s: f64,
}

impl IdentifyOptions {
    /// The defaults, with `--coverage C` when given: the quantile of coverage `C` written as
    /// Δ1max instead of the covering bound (spec §10.4).
    pub fn asking(coverage: Option<f64>) -> Self {
        match coverage {
            Some(coverage) => Self { coverage, covering: false, ..Self::default() },
            None => Self::default(),
        }
    }

    /// These options writing the front point `pick` (spec §10.4).
    pub fn picking(self, pick: pick::Pick) -> Self {
        Self { pick, ..self }
    }
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self {
            coverage: DEFAULT_COVERAGE,
            covering: true,
            pick: pick::Pick::Conservative,
            segment_s: SEGMENT_S,
            half_width_s: HALF_WIDTH_S,
        }
    }
}

/// The identified nominal model (SI). `coulomb_n` is reported but the controller's model has
/// no friction term: it is part of Δ1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IdentifiedModel {
    /// Nominal moving mass m̃ \[kg\].
    pub mass_kg: f64,
    /// Nominal viscous damping c̃ \[N·s/m\], never below 0 (a negative fit is written as 0, spec §9.7).
    pub damping_n_s_per_m: f64,
    /// Coulomb friction `F_c` \[N\]: reported, left in Δ1.
    pub coulomb_n: f64,
    /// Nominal spring to the wall k̃ \[N/m\], never below 0 (a negative fit is written as 0).
    pub stiffness_n_per_m: f64,
}

/// The chosen bounds (rounded outwards to 1e-3, as written to a profile) and the coverage
/// split conformal guarantees for them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IdentifiedBounds {
    /// Δ1max \[m/s²\]: the largest segment score (or, with `--coverage`, the conformal
    /// quantile) plus the noise and lag terms, rounded up (spec §10.4).
    pub delta1_max: f64,
    /// The conformal quantile plus the error terms, rounded up \[m/s²\]: Δ1max with
    /// `--coverage` (in the report and the warnings; the JSON keeps its shape).
    #[serde(skip)]
    pub quantile_delta1_max: f64,
    /// Whether Δ1max covers the score of every segment of the recording.
    #[serde(skip)]
    pub covers_every_segment: bool,
    /// Δ2min (dimensionless), the low end of the mass interval, rounded down.
    pub delta2_min: f64,
    /// Δ2max (dimensionless), the high end of the mass interval, rounded up.
    pub delta2_max: f64,
    /// The coverage split conformal guarantees, `k / (n + 1)` (at least the one asked).
    pub coverage: f64,
}

/// What the identification measured beyond the JSON (the text report, the profile's comment).
#[derive(Debug, Clone, PartialEq)]
pub struct Details {
    /// The recording identified from.
    pub recording: PathBuf,
    /// Standard errors of `[m, c, F_c, k]` (the order of [`IdentifiedModel`]).
    pub std_error: [f64; 4],
    /// The least-squares fit of the model (spec §10.3), its parameters in the fit's order `[m, c, k, F_c]`.
    pub fit: Fit,
    /// The conformal quantile of the held-out segments' scores behind Δ1max.
    pub quantile: Quantile,
    /// The coverage `C` asked (`--coverage`).
    pub coverage_asked: f64,
    /// Error terms added to Δ1max [m/s²]: the differentiator's noise bound and the
    /// estimator's lag; the largest smoothing bias added to a tick's score.
    pub noise_term: f64,
    /// The estimator-lag term added to Δ1max \[m/s²\] (spec §10.2).
    pub estimator_term: f64,
    /// The largest smoothing bias added to any tick's score \[m/s²\].
    pub max_bias: f64,
    /// Fraction of the fit's own segments (not used to calibrate) inside the bounds.
    pub fit_segments_covered: f64,
    /// The differentiator's half-width `M` \[ticks\].
    pub half_width_ticks: usize,
    /// The recording's loop period `T` \[s\].
    pub period_s: f64,
    /// Ticks between a sample and the period its command acts in.
    pub delay_ticks: usize,
    /// Segments kept: those fitting the model (even) and those held out to calibrate (odd).
    pub segments: (usize, usize),
    /// Where the recorded profile came from (its path, or `embedded:NAME`).
    pub profile_source: String,
    /// The recorded profile's text, the base of `--write-profile`.
    pub profile_text: String,
    /// The name of the rig the session ran on.
    pub rig_name: String,
    /// The recorded rig file (where it came from, and its text): the encoder and DAC of the
    /// replay check.
    pub rig_source: String,
    /// The rig file's text.
    pub rig_text: String,
    /// The recording's disturbance under the identified model, for the replay check.
    pub disturbance: replay::Disturbance,
    /// The front point written instead of the data's own interval, and why (`--pick`,
    /// `--delta2-max`); `None` for the default.
    pub pick: Option<String>,
}

/// `cartlab identify --json` prints exactly this.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identification {
    /// The nominal model fitted.
    pub model: IdentifiedModel,
    /// The Δ bounds chosen, and their coverage.
    pub bounds: IdentifiedBounds,
    /// The Pareto front `Δ1max(Δ2max)` of the symmetric interval, `Δ2max = 0, 0.05, …, 0.95`.
    pub pareto: Vec<ParetoPoint>,
    /// Ticks whose residual entered the bounds.
    pub samples: usize,
    /// The segments whose score lies above the quantile's Δ1max, with their times (spec §10.4;
    /// in the JSON as the warning that names them).
    #[serde(skip)]
    pub beyond_quantile: Vec<cover::SegmentExcess>,
    /// What a reviewer should read: data the recording lost, a fit or an interval to distrust.
    pub warnings: Vec<String>,
    /// What the text report and the written profile's comment say beyond the JSON.
    #[serde(skip)]
    pub details: Details,
}

/// Identifies from the recording at `path`.
pub fn identify(path: &Path, opts: &IdentifyOptions) -> Result<Identification, IdentifyError> {
    let series = data::read(path)?;
    identify_series(path, &series, opts)
}

fn up(v: f64) -> f64 {
    (v * 1e3).ceil() / 1e3
}
fn down(v: f64) -> f64 {
    (v * 1e3).floor() / 1e3
}

/// Ticks `k` whose whole window — positions `k − M..=k + M` and the forces acting over it,
/// sent `d` ticks earlier — was recorded, armed and unsaturated.
pub(super) fn usable_ticks(s: &Series, m: usize) -> Vec<usize> {
    let ok: Vec<bool> = (0..s.len()).map(|i| s.present[i] && s.armed[i] && !s.saturated[i]).collect();
    let mut prefix = vec![0usize; ok.len() + 1];
    for (i, &b) in ok.iter().enumerate() {
        prefix[i + 1] = prefix[i] + usize::from(b);
    }
    let d = s.delay_ticks;
    (m + d..s.len().saturating_sub(m)).filter(|&k| prefix[k + m + 1] - prefix[k - m - d] == 2 * m + d + 1).collect()
}

/// One tick's terms of the law, every one averaged by the acceleration's own kernel
/// (spec §10.2): position, velocity, acceleration, force, and the Coulomb regressor
/// `sgn(ẋ)`, the velocity and its sign taken per tick from the window's velocity estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Terms {
    pub(super) pos: f64,
    pub(super) vel: f64,
    pub(super) acc: f64,
    pub(super) force: f64,
    pub(super) sgn: f64,
    /// The velocity at the tick itself (for leaving out a cart at rest).
    pub(super) vel_here: f64,
}

impl Terms {
    /// `(r, μ)` under the model `m̃ μ = ū − c̃ v̄ − k̃ x̄`: `μ` the virtual input the averaged
    /// force gives and `r = ẍ̂ − μ` (spec §10).
    pub(super) fn residual(&self, mass: f64, damping: f64, stiffness: f64) -> (f64, f64) {
        let mu = (self.force - damping * self.vel - stiffness * self.pos) / mass;
        (self.acc - mu, mu)
    }
}

/// The window's velocity estimate at every tick of `x` (NaN where the window leaves the data),
/// computed once: [`estimates`] reads it for the `2M + 2` periods of each tick's window, which
/// it had recomputed per tick — a cost of `M²` a tick, the rate cubed over a session (issue 23:
/// a 20 kHz recording ran for minutes).
pub(super) fn velocities(sg: &SavitzkyGolay, x: &[f64]) -> Vec<f64> {
    (0..x.len()).map(|j| sg.estimate(x, j).map_or(f64::NAN, |e| e.1)).collect()
}

/// The terms of tick `k` (spec §10.2), `v_hat` being [`velocities`] of `x` under `sg`.
pub(super) fn estimates(sg: &SavitzkyGolay, x: &[f64], v_hat: &[f64], u_acting: &[f64], k: usize) -> Option<Terms> {
    let m = sg.half_width;
    let (_, vel_here, acc) = sg.estimate(x, k)?;
    let (mut pos, mut sgn) = (0.0, 0.0);
    for (i, w) in sg.hold.iter().enumerate() {
        // Period k − M + i, from tick j to j + 1: its mean position and velocity.
        let j = (k + i).checked_sub(m)?;
        let v = 0.5 * (v_hat.get(j)? + v_hat.get(j + 1)?);
        pos += w * 0.5 * (x[j] + x[j + 1]);
        sgn += w * v.signum();
    }
    let vel = sg.held_velocity(x, k)?;
    let t = Terms { pos, vel, acc, force: sg.held_force(u_acting, k)?, sgn, vel_here };
    // A tick missing from the recording is a NaN position: any window that reaches one (the
    // sign term reads the velocities up to 2M + 1 ticks away) gives no estimate; a window
    // leaving the data is a NaN velocity.
    [t.pos, t.vel, t.acc, t.force, t.sgn, t.vel_here].iter().all(|v| v.is_finite()).then_some(t)
}

/// The weights on the positions `k − span ..= k + span` of the residual's position-dependent
/// part `ẍ̂ + (c̃ v̄ + k̃ x̄)/m̃` at `k` (spec §10.2), read off [`estimates`] by unit impulses (`span
/// ≥ 2M + 1`, so every window fits).
fn residual_weights(sg: &SavitzkyGolay, mass: f64, damping: f64, stiffness: f64, span: usize) -> Vec<f64> {
    let n = 2 * span + 1;
    let u = vec![0.0; n];
    (0..n)
        .map(|i| {
            let mut x = vec![0.0; n];
            x[i] = 1.0;
            estimates(sg, &x, &velocities(sg, &x), &u, span).map_or(0.0, |e| e.residual(mass, damping, stiffness).0)
        })
        .collect()
}

/// Whether the smoothed velocity `v_hat` keeps one sign, faster than [`STICK_SPEED_M_S`], at
/// both ends of every period of tick `k`'s window (`k − M − 1 ..= k + M + 1`, the velocities
/// the Coulomb regressor's signs come from): there the cart neither reverses nor sticks, so
/// `sgn(ẋ)` averaged by the kernel is `±1` exactly (spec §10.3).
pub(super) fn slides_one_way(v_hat: &[f64], k: usize, m: usize) -> bool {
    let (Some(lo), hi) = (k.checked_sub(m + 1), k + m + 1) else { return false };
    let Some(w) = v_hat.get(lo..=hi) else { return false };
    let sign = w[0].signum();
    w.iter().all(|v| v.abs() > STICK_SPEED_M_S && v.signum() == sign)
}

/// The ticks the identification works on: the usable ticks of the kept segments, with their
/// terms under the full and the half-width window (spec §10.2, §10.4).
struct Segmented {
    /// The full window's velocity estimate at every tick ([`velocities`]).
    v_hat: Vec<f64>,
    seg_ticks: usize,
    usable: usize,
    /// The kept ticks and their terms under the full window (the half window's, which only
    /// the bias needs, are computed again there: keeping both cost 48 B a tick).
    ticks: Vec<(usize, Terms)>,
    /// The half window's velocity estimate at every tick.
    v_half: Vec<f64>,
    fit_segments: usize,
    calibration_segments: usize,
    /// Calibration segments the coverage needs.
    needed: usize,
}

impl Segmented {
    /// `TooShort` for `segments` calibration segments where `needed` were wanted.
    fn too_short(&self, path: &Path, s: &Series, opts: &IdentifyOptions, segments: usize) -> IdentifyError {
        IdentifyError::TooShort {
            path: path.to_path_buf(),
            usable_s: self.usable as f64 * s.period_s,
            segments,
            segment_s: opts.segment_s,
            coverage: opts.coverage,
            needed: self.needed,
            needed_s: 2.0 * self.needed as f64 * opts.segment_s,
            disarmed_by: s.disarmed_by.clone(),
        }
    }
}

/// The model fitted on the moving ticks of the even segments (spec §10.3), with the second
/// fit's rows (ticks sliding one way over their whole window).
struct ModelFit {
    fit: Fit,
    rows: Vec<Row>,
    sliding_rows: Vec<Row>,
    mass: f64,
    /// As fitted, and as written (never below 0, spec §9.7).
    fitted_damping: f64,
    damping: f64,
    /// As fitted, and as written (never below 0: a spring to the wall pushes back).
    fitted_stiffness: f64,
    stiffness: f64,
    coulomb: f64,
    mass_se: f64,
}

/// The error terms of spec §10.2 and each scored tick's residual.
struct ErrorTerms {
    noise_term: f64,
    estimator_term: f64,
    residuals: Vec<Residual>,
    max_bias: f64,
}

impl ErrorTerms {
    /// What Δ1max carries beyond the residuals' quantile.
    fn extra(&self) -> f64 {
        self.noise_term + self.estimator_term
    }
}

/// Identifies the cart and its Δ bounds from a recording's series (spec §10): the refusal
/// gates, the segments, the model fit, the error terms, the Δ2 interval, the conformal Δ1max,
/// and the warnings a reviewer should read.
pub fn identify_series(path: &Path, s: &Series, opts: &IdentifyOptions) -> Result<Identification, IdentifyError> {
    check_gates(path, s, opts.coverage)?;
    let c = opts.coverage;
    let t = s.period_s;
    let sg = SavitzkyGolay::for_half_width_s(opts.half_width_s, t);
    let sg_half = SavitzkyGolay::new((sg.half_width / 2).max(1), t);
    let seg = segment(path, s, opts, &sg, &sg_half)?;
    let model = fit_model(path, s, &seg, &sg)?;
    let terms = error_terms(s, &seg, &model, &sg, &sg_half);

    let mut warnings = s.lost.clone();
    let (d2_min, d2_max) = mass_interval(&model, &mut warnings);
    let calibrating = |g: usize| g % 2 == 1;
    let scores = segment_scores(&terms.residuals, d2_min, d2_max, calibrating);
    let quantile = conformal_quantile(&scores, c).ok_or_else(|| seg.too_short(path, s, opts, scores.len()))?;
    let extra = terms.extra();
    let front = pareto(&terms.residuals, c, extra, calibrating, opts.covering);
    let supported = (down(d2_min), up(d2_max));
    let picked = pick::for_series(opts.pick, &front, s, &model, &terms);
    // 0 − x, not −x: a pick of 0 is written 0, not −0.
    let (d2_min, d2_max) = picked.as_ref().map_or(supported, |(x, _)| (0.0 - x, *x));
    let quantile = match picked {
        Some(_) => conformal_quantile(&segment_scores(&terms.residuals, d2_min, d2_max, calibrating), c)
            .ok_or_else(|| seg.too_short(path, s, opts, scores.len()))?,
        None => quantile,
    };
    if picked.is_some() && (d2_min > supported.0 || d2_max < supported.1) {
        warnings.push(format!(
            "the picked Δ2 ∈ [{d2_min:.3}, {d2_max:.3}] leaves out masses the data support (Δ2 ∈ [{:.3}, {:.3}]): Δ1max carries them",
            supported.0, supported.1
        ));
    }
    let seg_s = seg.seg_ticks as f64 * t;
    let span = |g: usize| (s.first_t_s + g as f64 * seg_s, s.first_t_s + (g + 1) as f64 * seg_s);
    let cover = cover::choose(&terms.residuals, (d2_min, d2_max), quantile.value, extra, opts.covering, span);
    let delta1_max = cover.delta1_max;
    warnings.extend(cover.warning(c));
    let fit_scores = segment_scores(&terms.residuals, d2_min, d2_max, |g: usize| g.is_multiple_of(2));
    let fit_segments_covered =
        fit_scores.iter().filter(|&&v| v + extra <= delta1_max).count() as f64 / fit_scores.len().max(1) as f64;
    if fit_segments_covered < c {
        warnings.push(format!(
            "the fit's own segments are inside the bounds in {:.1} % of cases, below the coverage {c}: the session may not be stationary",
            fit_segments_covered * 100.0
        ));
    }
    model_warnings(&model, &mut warnings);

    let info = &s.session;
    let fit = model.fit;
    Ok(Identification {
        model: IdentifiedModel {
            mass_kg: model.mass,
            damping_n_s_per_m: model.damping,
            coulomb_n: model.coulomb,
            stiffness_n_per_m: model.stiffness,
        },
        bounds: IdentifiedBounds {
            delta1_max,
            quantile_delta1_max: cover.quantile_delta1_max,
            covers_every_segment: cover.covers_every_segment,
            delta2_min: d2_min,
            delta2_max: d2_max,
            coverage: quantile.coverage(),
        },
        pareto: front,
        samples: terms.residuals.len(),
        beyond_quantile: cover.beyond_quantile,
        warnings,
        details: Details {
            recording: path.to_path_buf(),
            std_error: [fit.std_error[0], fit.std_error[1], fit.std_error[3], fit.std_error[2]],
            fit,
            quantile,
            coverage_asked: c,
            noise_term: terms.noise_term,
            estimator_term: terms.estimator_term,
            max_bias: terms.max_bias,
            fit_segments_covered,
            half_width_ticks: sg.half_width,
            period_s: t,
            delay_ticks: s.delay_ticks,
            segments: (seg.fit_segments, seg.calibration_segments),
            profile_source: info.profile_source.clone(),
            profile_text: info.profile_text.clone(),
            rig_name: info.rig_name.clone(),
            rig_source: info.rig_source.clone(),
            rig_text: info.rig_text.clone(),
            disturbance: replay::recorded(s, &seg, &terms, &model),
            pick: picked.map(|(_, why)| why),
        },
    })
}

/// The refusals before any arithmetic (spec §10.5): a coverage outside (0, 1), a recording
/// armed less than half the time, or saturated on too many of its armed ticks.
fn check_gates(path: &Path, s: &Series, coverage: f64) -> Result<(), IdentifyError> {
    if !(coverage.is_finite() && coverage > 0.0 && coverage < 1.0) {
        return Err(IdentifyError::Coverage(coverage));
    }
    let recorded = s.present.iter().filter(|p| **p).count();
    if (recorded as f64) < MIN_RECORDED_FRACTION * s.len() as f64 {
        return Err(IdentifyError::MostlyLost {
            path: path.to_path_buf(),
            recorded,
            span: s.len(),
            min_share: MIN_RECORDED_FRACTION,
            lost: s.lost.join("; "),
        });
    }
    let armed = (0..s.len()).filter(|&i| s.present[i] && s.armed[i]).count();
    let armed_fraction = if recorded > 0 { armed as f64 / recorded as f64 } else { 0.0 };
    if armed_fraction < MIN_ARMED_FRACTION {
        return Err(IdentifyError::MostlyDisarmed {
            path: path.to_path_buf(),
            armed_fraction,
            ticks: recorded,
            disarmed_by: s.disarmed_by.clone(),
        });
    }
    let saturated = (0..s.len()).filter(|&i| s.present[i] && s.armed[i] && s.saturated[i]).count();
    let fraction = saturated as f64 / armed as f64;
    if fraction > MAX_SATURATED_FRACTION {
        return Err(IdentifyError::Saturated {
            path: path.to_path_buf(),
            fraction,
            limit: MAX_SATURATED_FRACTION,
            disarmed_by: s.disarmed_by.clone(),
        });
    }
    Ok(())
}

/// Segments of `segment_s`; a segment counts when at least half its ticks are usable. Even
/// segments fit the model, odd ones calibrate the bound (spec §10.4); too few calibration
/// segments for the coverage is `TooShort`.
fn segment(
    path: &Path,
    s: &Series,
    opts: &IdentifyOptions,
    sg: &SavitzkyGolay,
    sg_half: &SavitzkyGolay,
) -> Result<Segmented, IdentifyError> {
    let u_acting = s.acting_force();
    let (v_full, v_half) = (velocities(sg, &s.x_m), velocities(sg_half, &s.x_m));
    let seg_ticks = ((opts.segment_s / s.period_s).round() as usize).max(1);
    let usable = usable_ticks(s, sg.half_width);
    let mut per_segment = vec![0usize; s.len() / seg_ticks + 1];
    for &k in &usable {
        per_segment[k / seg_ticks] += 1;
    }
    let kept = |seg: usize| per_segment[seg] * 2 >= seg_ticks;
    let ticks: Vec<(usize, Terms)> = usable
        .iter()
        .filter(|&&k| kept(k / seg_ticks))
        .filter(|&&k| estimates(sg_half, &s.x_m, &v_half, &u_acting, k).is_some())
        .filter_map(|&k| Some((k, estimates(sg, &s.x_m, &v_full, &u_acting, k)?)))
        .collect();
    let seg = Segmented {
        v_hat: v_full,
        v_half,
        seg_ticks,
        usable: usable.len(),
        ticks,
        fit_segments: (0..per_segment.len()).filter(|&g| g.is_multiple_of(2) && kept(g)).count(),
        calibration_segments: (0..per_segment.len()).filter(|&g| g % 2 == 1 && kept(g)).count(),
        needed: calibration_needed(opts.coverage),
    };
    if seg.calibration_segments < seg.needed {
        return Err(seg.too_short(path, s, opts, seg.calibration_segments));
    }
    Ok(seg)
}

/// The fit (spec §10.3) on the moving ticks of the even segments, refused when the cart
/// barely moved, the regressors are ill-conditioned, or the mass is lost in the noise. The
/// Coulomb regressor is exact only on a window where the cart slides one way throughout: the
/// second fit's rows, those ticks alone, measure how much stick–slip moves the mass.
fn fit_model(path: &Path, s: &Series, seg: &Segmented, sg: &SavitzkyGolay) -> Result<ModelFit, IdentifyError> {
    let path_buf = || path.to_path_buf();
    let m = sg.half_width;
    let fit_ticks: Vec<&(usize, _)> = seg.ticks.iter().filter(|(k, _)| (k / seg.seg_ticks).is_multiple_of(2)).collect();
    let v_hat = &seg.v_hat;
    let row = |e: &Terms| Row { acc_m_s2: e.acc, vel_m_s: e.vel, pos_m: e.pos, sgn: e.sgn, force_n: e.force };
    let moving: Vec<&&(usize, Terms)> = fit_ticks.iter().filter(|(_, e)| e.vel_here.abs() > STICK_SPEED_M_S).collect();
    let rows: Vec<Row> = moving.iter().map(|(_, e)| row(e)).collect();
    let sliding_rows: Vec<Row> =
        fit_ticks.iter().filter(|(k, _)| slides_one_way(v_hat, *k, m)).map(|(_, e)| row(e)).collect();
    let moving_fraction = rows.len() as f64 / fit_ticks.len().max(1) as f64;
    if moving_fraction < MIN_MOVING_FRACTION {
        return Err(IdentifyError::Unexcited {
            path: path_buf(),
            reason: format!(
                "the cart moved faster than {} mm/s in only {:.0} % of the usable ticks (at least {:.0} %)",
                STICK_SPEED_M_S * 1e3,
                moving_fraction * 100.0,
                MIN_MOVING_FRACTION * 100.0
            ),
            disarmed_by: s.disarmed_by.clone(),
        });
    }
    let batch: Vec<usize> = moving.iter().map(|(k, _)| (k / seg.seg_ticks / 2) % BATCHES).collect();
    let Some(fit) = fit::fit(&rows, &batch, BATCHES) else {
        return Err(IdentifyError::IllConditioned {
            path: path_buf(),
            condition: f64::INFINITY,
            limit: MAX_CONDITION,
            disarmed_by: s.disarmed_by.clone(),
        });
    };
    if fit.condition.is_nan() || fit.condition > MAX_CONDITION {
        return Err(IdentifyError::IllConditioned {
            path: path_buf(),
            condition: fit.condition,
            limit: MAX_CONDITION,
            disarmed_by: s.disarmed_by.clone(),
        });
    }
    let [mass, fitted_damping, fitted_stiffness, coulomb] = fit.theta;
    let mass_se = fit.std_error[0];
    if !(mass > 0.0 && mass_se / mass <= MAX_MASS_RELATIVE_SE) {
        return Err(IdentifyError::Unexcited {
            path: path_buf(),
            reason: format!(
                "the mass comes out as {mass:.4} ± {mass_se:.4} kg (a relative standard error above {:.0} %): the acceleration is lost in the differentiator's noise",
                MAX_MASS_RELATIVE_SE * 100.0
            ),
            disarmed_by: s.disarmed_by.clone(),
        });
    }
    // The sampled barrier needs c̃ ≥ 0 (spec §9.7: braking must not weaken with speed). A
    // negative fit (an apparent mass's phase, a friction the law lacks) is written as 0, and
    // every bound is computed against the model as written, so the difference lands in Δ1.
    let damping = fitted_damping.max(0.0);
    let stiffness = fitted_stiffness.max(0.0);
    Ok(ModelFit {
        fit,
        rows,
        sliding_rows,
        mass,
        fitted_damping,
        damping,
        fitted_stiffness,
        stiffness,
        coulomb,
        mass_se,
    })
}

/// Error terms (spec §10.2). The residual's dependence on the positions is linear —
/// r = ẍ̂ − (ū − c̃ v̄ − k̃ x̄)/m̃ with every term a kernel average of them — so its weights `w`
/// on the positions, read off by feeding `estimates` unit impulses, give the quantisation's
/// hard bound (q/2)·Σ|w| and, for a simulated encoder's noise, 4σ·‖w‖₂; the console's
/// velocity lag τ times the largest acceleration, through c̃ / m̃. The smoothing bias: the
/// residual with the half-width window against the full one; the part beyond both windows'
/// noise bound, scaled by M²/(M² − M_h²) (a bias growing as the width squared), is added to
/// that tick's score.
fn error_terms(
    s: &Series,
    seg: &Segmented,
    model: &ModelFit,
    sg: &SavitzkyGolay,
    sg_half: &SavitzkyGolay,
) -> ErrorTerms {
    let (mass, damping, stiffness) = (model.mass, model.damping, model.stiffness);
    let m = sg.half_width;
    let half_count = s.count_m / 2.0;
    let sigma_x = s.noise_counts_rms * s.count_m;
    let l1 = |w: &[f64]| w.iter().map(|c| c.abs()).sum::<f64>();
    let l2 = |w: &[f64]| w.iter().map(|c| c * c).sum::<f64>().sqrt();
    let span = 2 * m + 2;
    let w_full = residual_weights(sg, mass, damping, stiffness, span);
    let noise_term = half_count * l1(&w_full) + 4.0 * sigma_x * l2(&w_full);
    let max_acc = seg.ticks.iter().map(|(_, e)| e.acc.abs()).fold(0.0, f64::max);
    let max_vel = seg.ticks.iter().map(|(_, e)| e.vel.abs()).fold(0.0, f64::max);
    let estimator_term = s.velocity_lag_s * (damping.abs() * max_acc + stiffness.abs() * max_vel) / mass;

    let mh = sg_half.half_width;
    let w_half = residual_weights(sg_half, mass, damping, stiffness, span);
    let diff_weights: Vec<f64> = w_full.iter().zip(&w_half).map(|(a, b)| a - b).collect();
    let diff_noise = half_count * l1(&diff_weights) + 4.0 * sigma_x * l2(&diff_weights);
    let richardson = (m * m) as f64 / (m * m - mh * mh).max(1) as f64;
    let residual = |e: &Terms| e.residual(mass, damping, stiffness);
    let u_acting = s.acting_force();
    let residuals: Vec<Residual> = seg
        .ticks
        .iter()
        .map(|(k, e)| {
            let (r, mu) = residual(e);
            // Kept only where the half window has an estimate (`segment`).
            let rh = estimates(sg_half, &s.x_m, &seg.v_half, &u_acting, *k).map_or(r, |eh| residual(&eh).0);
            let bias = richardson * ((r - rh).abs() - diff_noise).max(0.0);
            Residual { r_m_s2: r, mu_m_s2: mu, bias_m_s2: bias, segment: k / seg.seg_ticks }
        })
        .collect();
    let max_bias = residuals.iter().map(|r| r.bias_m_s2).fold(0.0, f64::max);
    ErrorTerms { noise_term, estimator_term, residuals, max_bias }
}

/// The Δ2 interval (spec §10.4): Δ2 = m̃/m − 1 over every mass m the data support — the fit
/// of each of BATCHES contiguous stretches of the session (for a chirp, each part of the band)
/// ± MASS_SIGMAS of its standard error, the whole fit's ± MASS_SIGMAS, and the systematic
/// allowance: the fit on the ticks sliding one way over their whole window, where the
/// friction law is exact, ± MASS_SIGMAS of its own error. On a plain cart the two fits differ
/// by the Coulomb model's error near reversals (+3 % on case 1, ~100 standard errors); under
/// an unmeasured force (a shaken table) the selection itself shifts the fit, and the interval
/// spans both. Kept inside (−0.95, 0.95) (|Δ2| < 1, spec §4, with room for the rounding
/// outwards); each cap is a warning.
fn mass_interval(model: &ModelFit, warnings: &mut Vec<String>) -> (f64, f64) {
    let (mass, mass_se, rows) = (model.mass, model.mass_se, &model.rows);
    let stretch: Vec<usize> = (0..rows.len()).map(|i| i * BATCHES / rows.len()).collect();
    let (mut m_lo, mut m_hi) = (mass - MASS_SIGMAS * mass_se, mass + MASS_SIGMAS * mass_se);
    for b in 0..BATCHES {
        let part: Vec<Row> = rows.iter().zip(&stretch).filter(|(_, s)| **s == b).map(|(r, _)| *r).collect();
        if let Some(f) = fit::fit(&part, &vec![0; part.len()], 1) {
            m_lo = m_lo.min(f.theta[0] - MASS_SIGMAS * f.classical_std_error[0]);
            m_hi = m_hi.max(f.theta[0] + MASS_SIGMAS * f.classical_std_error[0]);
        }
    }
    let sliding = &model.sliding_rows;
    let sliding_mass = fit::fit(sliding, &vec![0; sliding.len()], 1).map(|f| (f.theta[0], f.classical_std_error[0]));
    if let Some((ms, se)) = sliding_mass.filter(|(ms, se)| ms.is_finite() && se.is_finite() && *ms > 0.0) {
        m_lo = m_lo.min(ms - MASS_SIGMAS * se);
        m_hi = m_hi.max(ms + MASS_SIGMAS * se);
        if (ms - mass).abs() > MASS_SIGMAS * (se + mass_se) {
            warnings.push(format!(
                "on the {} ticks where the cart slides one way over the whole window the mass is {ms:.4} ± {se:.4} kg \
                 (the fit: {mass:.4}): friction near reversals or an unmeasured force biases the fit; Δ2's interval spans both",
                sliding.len()
            ));
        }
    }
    let mut d2_min = mass / m_hi - 1.0;
    let mut d2_max = if m_lo > 0.0 { mass / m_lo - 1.0 } else { 0.95 };
    if m_lo <= 0.0 {
        warnings.push(format!(
            "the data support masses down to {m_lo:.3} kg (≤ 0): Δ2max set to 0.95, the largest allowed (spec §4)"
        ));
    } else if d2_max > 0.95 {
        warnings.push(format!("Δ2max {d2_max:.3} capped at 0.95 (|Δ2| must stay below 1, spec §4)"));
        d2_max = 0.95;
    }
    if d2_min < -0.95 {
        warnings.push(format!("Δ2min {d2_min:.3} capped at −0.95 (|Δ2| must stay below 1, spec §4)"));
        d2_min = -0.95;
    }
    (d2_min, d2_max)
}

/// What a reviewer should know about the fitted model itself: a negative damping written as
/// 0 (first: it changes what the bounds mean), a stiffness indistinguishable from 0, and the
/// Coulomb friction the controller's model lacks.
fn model_warnings(model: &ModelFit, warnings: &mut Vec<String>) {
    let (fit, stiffness, coulomb) = (&model.fit, model.stiffness, model.coulomb);
    let fitted_damping = model.fitted_damping;
    if fitted_damping < 0.0 {
        warnings.insert(
            0,
            format!(
                "the damping fits as {fitted_damping:.3} N·s/m, below zero (an apparent mass's phase or friction the law lacks): written as 0 (the sampled barrier needs c̃ ≥ 0, spec §9.7), and Δ1 carries the difference"
            ),
        );
    }
    let fitted_stiffness = model.fitted_stiffness;
    if fitted_stiffness < 0.0 {
        // Issue 23, item 3: never a negative spring in [model] (a wall that pulls the cart
        // away is no rig's); the residuals are taken against the 0 written.
        warnings.insert(
            0,
            format!(
                "the stiffness fits as {fitted_stiffness:.2} ± {:.2} N/m, below zero (no spring to the wall pulls): written as 0, and Δ1 carries the difference",
                fit.std_error[2]
            ),
        );
    } else if stiffness.abs() < 2.0 * fit.std_error[2] {
        warnings
            .push(format!("stiffness {stiffness:.2} ± {:.2} N/m is within two standard errors of 0", fit.std_error[2]));
    }
    warnings.push(format!(
        "Coulomb friction {coulomb:.3} ± {:.3} N is not in the controller's model: it is part of Δ1",
        fit.std_error[3]
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_slides_one_way_only_without_a_reversal_or_a_stop() {
        // The velocity falls 1 mm/s per tick through zero at tick 100, holds −50 mm/s from
        // tick 150, and dips to −1 mm/s (below the stick speed) at tick 300.
        let m = 5;
        let mut v: Vec<f64> = (0..400).map(|j| if j < 150 { (100.0 - j as f64) * 1e-3 } else { -0.05 }).collect();
        v[300] = -1e-3;
        // Slow (|v| ≤ 2 mm/s) from tick 98 to 102, a sign change at 100: every window touching them fails.
        for k in 0..400 {
            let touches = (k + m + 1 >= 98 && k <= 102 + m + 1) || (k + m + 1 >= 300 && k <= 300 + m + 1);
            let edge = k < m + 1 || k + m + 1 >= 400;
            assert_eq!(slides_one_way(&v, k, m), !(touches || edge), "k = {k}");
        }
    }
}
