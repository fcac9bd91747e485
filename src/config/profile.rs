//! Controller profiles: which controller, which solver, the nominal model, targets, gains,
//! limits and uncertainty bounds (documented key by key in `profiles/README.md`). All values
//! are SI (m, s, kg, N).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::Checker;
use super::error::{ConfigError, parse_toml};
use crate::control::{
    BarrierSpec, CartController, ConstantBound, ControlError, ControllerKind, QpSettings, SamplingSpec, SolverKind,
    Uncertainty, UpperLimit,
};
use crate::model::SpringCartModel;

/// The profile the console falls back to when none is given (embedded in the binary).
pub const DEFAULT_PROFILE_NAME: &str = "robust-cbf-clf-qp.toml";
/// The text of the default profile, `profiles/robust-cbf-clf-qp.toml`, as compiled in.
pub const DEFAULT_PROFILE_TOML: &str = include_str!("../../profiles/robust-cbf-clf-qp.toml");
/// How far above the rig's zero (the cart at rest where the encoder counts 0, where every
/// session starts) `targets.x_max` must lie \[m\]: below it the cart starts outside the safe
/// set or on its edge, and 1e-320 m is no length anyone means.
pub const X_MAX_ABOVE_START_MIN_M: f64 = 0.5e-3;
/// The text of the nominal CBF-CLF-QP profile, `profiles/cbf-clf-qp.toml`, as compiled in: the
/// robust profile's gains without the robust rows (the Fig. 7 comparison).
pub const NOMINAL_PROFILE_TOML: &str = include_str!("../../profiles/cbf-clf-qp.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    controller: String,
    #[serde(default = "default_solver")]
    solver: String,
    loop_rate_hz: f64,
    model: ModelFile,
    targets: TargetsFile,
    clf: ClfFile,
    barrier: BarrierFile,
    qp: QpFile,
    limits: LimitsFile,
    robust: RobustFile,
    #[serde(default)]
    sampling: SamplingFile,
}

/// `[sampling]`: the sampled-data form of the robust barrier (spec §9).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SamplingFile {
    #[serde(default)]
    aware: bool,
    brake_pole: Option<f64>,
    approach: Option<f64>,
    pole_period_max: Option<f64>,
    pole_period_min: Option<f64>,
}

fn default_solver() -> String {
    "clarabel".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    mass: f64,
    damping: f64,
    #[serde(default)]
    stiffness: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetsFile {
    x_d: f64,
    x_max: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClfFile {
    q_diag: Option<Vec<f64>>,
    q: Option<Vec<Vec<f64>>>,
    epsilon: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BarrierFile {
    #[serde(default = "default_form")]
    form: String,
    poles: Option<Vec<f64>>,
    lambda: Option<f64>,
    gamma: Option<f64>,
}

fn default_form() -> String {
    "exponential".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct QpFile {
    slack_weight: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsFile {
    u_min: f64,
    u_max: f64,
    a_max: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobustFile {
    delta1_max: f64,
    delta2_max: f64,
    delta2_min: Option<f64>,
    clf_override: Option<OverrideFile>,
    cbf_override: Option<OverrideFile>,
    constraint_override: Option<OverrideFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OverrideFile {
    d1_max: f64,
    d2_max: f64,
    d2_min: Option<f64>,
}

impl OverrideFile {
    fn bound(&self) -> ConstantBound {
        ConstantBound { d1_max: self.d1_max, d2_min: self.d2_min.unwrap_or(-self.d2_max), d2_max: self.d2_max }
    }
}

/// A validated profile for the cart.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Where it came from (a path, or `embedded:NAME`).
    pub source: PathBuf,
    /// The nominal model m̃, c̃, k̃ of `[model]` the controller is built on.
    pub model: SpringCartModel,
    /// `x_max` \[m\] of the barrier `h = x_max − x1`.
    pub x_max: f64,
    /// The control loop's rate \[Hz\] (1 Hz to 20 kHz): a session's unless it asks for another.
    pub loop_rate_hz: f64,
    /// The QP controller's settings: kind, solver, target, gains, slack weight, input limits, Δ bounds, sampling.
    pub settings: QpSettings,
    /// The file's text as read, for the recording (what ran, in the operator's own words).
    pub text: String,
}

impl Profile {
    /// Reads and validates a profile file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::config::read_config(path)?;
        Self::parse(path, &text)
    }

    /// The profile embedded in the binary.
    pub fn embedded_default() -> Result<Self, ConfigError> {
        Self::parse(Path::new(&format!("embedded:{DEFAULT_PROFILE_NAME}")), DEFAULT_PROFILE_TOML)
    }

    /// Parses and validates profile text; `file` names it in errors.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let raw: ProfileFile = parse_toml(file, text)?;
        let chk = Checker::new(file);
        let err = |key: &str, reason: String| chk.err(key, reason);

        let kind: ControllerKind =
            raw.controller.parse().map_err(|e: crate::control::UnknownController| err("controller", e.to_string()))?;
        let solver = match raw.solver.as_str() {
            "clarabel" => SolverKind::Clarabel,
            "exact" => SolverKind::Exact,
            other => return Err(err("solver", format!("unknown solver `{other}` (expected clarabel or exact)"))),
        };
        // Plausibility ranges (profiles/README.md): a rate of 1e-9 Hz sat inside one tick for
        // ever, 1e9 Hz ran 10⁶ ticks in no time.
        let loop_rate_hz = chk.within("loop_rate_hz", raw.loop_rate_hz, 1.0, 20_000.0, "Hz")?;
        let mass_kg = chk.positive("model.mass", raw.model.mass)?;
        let model = SpringCartModel {
            mass_kg: chk.within("model.mass", mass_kg, 1e-3, 1e3, "kg")?,
            damping_n_s_per_m: chk.within("model.damping", raw.model.damping, -1e4, 1e4, "N·s/m")?,
            stiffness_n_per_m: chk.within("model.stiffness", raw.model.stiffness, -1e6, 1e6, "N/m")?,
        };
        let x_max = chk.within("targets.x_max", raw.targets.x_max, -1.0, 1.0, "m")?;
        if x_max < X_MAX_ABOVE_START_MIN_M {
            return Err(err("targets.x_max", x_max_below_start(x_max)));
        }
        let q = clf_weight(&chk, &raw.clf)?;
        let barrier = barrier_spec(&chk, &raw.barrier)?;

        let r = &raw.robust;
        let uncertainty = Uncertainty {
            delta1_max: r.delta1_max,
            delta2_min: r.delta2_min.unwrap_or(-r.delta2_max),
            delta2_max: r.delta2_max,
            clf_override: r.clf_override.as_ref().map(OverrideFile::bound),
            cbf_override: r.cbf_override.as_ref().map(OverrideFile::bound),
            constraint_override: r.constraint_override.as_ref().map(OverrideFile::bound),
        };
        let settings = QpSettings {
            kind,
            solver,
            y_d: vec![chk.within("targets.x_d", raw.targets.x_d, -1.0, 1.0, "m")?],
            q,
            epsilon: raw.clf.epsilon,
            barrier,
            slack_weight: raw.qp.slack_weight,
            u_min: vec![raw.limits.u_min],
            u_max: vec![raw.limits.u_max],
            a_max: raw.limits.a_max,
            uncertainty,
            // The loop's period and the rig's delay are the session's (`Profile::sampled_at`);
            // until then the profile's own rate, with the command acting at once.
            sampling: SamplingSpec {
                aware: raw.sampling.aware,
                brake_pole: raw.sampling.brake_pole,
                approach: raw.sampling.approach,
                pole_period_max: raw.sampling.pole_period_max,
                pole_period_min: raw.sampling.pole_period_min,
                period_s: 1.0 / loop_rate_hz,
                ..SamplingSpec::default()
            },
            cross_check_every: 0,
        };
        settings.validate(1).map_err(|e| err(e.key, e.reason))?;
        let profile =
            Profile { source: file.to_path_buf(), model, x_max, loop_rate_hz, settings, text: text.to_string() };
        // What only the model and the settings together decide (spec §9.7: whether full braking
        // can stop the slowest cart the bounds allow) is checked here too, so a file that no
        // controller can run is refused by name, key and reason when it is read.
        match profile.controller() {
            Ok(_) => {}
            Err(ControlError::Settings(e)) => return Err(err(e.key, e.reason)),
            Err(e) => return Err(err("controller", e.to_string())),
        }
        Ok(profile)
    }

    /// Builds the cart controller this profile describes.
    pub fn controller(&self) -> Result<CartController, ControlError> {
        CartController::new(self.model, UpperLimit { output: 0, limit: self.x_max }, self.settings.clone())
    }

    /// The profile as a session runs it (spec §9): the sampled-data barrier told the loop's
    /// period, the ticks until a command acts, the estimator's velocity lag and the
    /// position's quantisation error.
    pub fn sampled_at(&self, rate_hz: f64, delay_ticks: u32, velocity_lag_s: f64, position_error_m: f64) -> Self {
        let mut p = self.clone();
        p.settings.sampling = SamplingSpec {
            period_s: 1.0 / rate_hz,
            delay_ticks,
            velocity_lag_s,
            position_error_m,
            ..self.settings.sampling
        };
        p
    }

    /// The same profile with another controller kind (same gains and bounds).
    pub fn with_kind(&self, kind: ControllerKind) -> Self {
        let mut p = self.clone();
        p.settings.kind = kind;
        p
    }

    /// The same profile with another solver.
    pub fn with_solver(&self, solver: SolverKind) -> Self {
        let mut p = self.clone();
        p.settings.solver = solver;
        p
    }
}

/// `[clf]`'s weight Q as a row-major 2×2 (`q_diag` or `q`, one of them).
fn clf_weight(chk: &Checker, clf: &ClfFile) -> Result<Vec<f64>, ConfigError> {
    let err = |key: &str, reason: String| chk.err(key, reason);
    match (&clf.q_diag, &clf.q) {
        (Some(d), None) => {
            if d.len() != 2 {
                return Err(err("clf.q_diag", format!("needs 2 values (position, velocity), got {}", d.len())));
            }
            let most = crate::control::settings_ranges::Q;
            if let Some(bad) = d.iter().find(|v| !(v.is_finite() && **v > 0.0 && **v <= most)) {
                return Err(err(
                    "clf.q_diag",
                    format!("entries must be > 0 (Q positive definite) and at most {most:e}, got {bad:e}"),
                ));
            }
            Ok(vec![d[0], 0.0, 0.0, d[1]])
        }
        (None, Some(rows)) => {
            if rows.len() != 2 || rows.iter().any(|r| r.len() != 2) {
                return Err(err("clf.q", "must be a 2×2 matrix [[a, b], [b, c]]".into()));
            }
            Ok(rows.iter().flatten().copied().collect())
        }
        (Some(_), Some(_)) => Err(err("clf.q", "give either q or q_diag, not both".into())),
        (None, None) => Err(err("clf.q_diag", "missing: give q_diag = [q1, q2] or q = [[..], [..]]".into())),
    }
}

/// `[barrier]`: the exponential CBF's poles or the reciprocal CBF's λ and γ, never a mix.
fn barrier_spec(chk: &Checker, b: &BarrierFile) -> Result<BarrierSpec, ConfigError> {
    let err = |key: &str, reason: String| chk.err(key, reason);
    match b.form.as_str() {
        "exponential" => {
            let poles = b
                .poles
                .as_ref()
                .ok_or_else(|| err("barrier.poles", "missing: the exponential CBF needs poles = [p1, p2]".into()))?;
            if poles.len() != 2 {
                return Err(err("barrier.poles", format!("needs 2 poles, got {}", poles.len())));
            }
            if b.lambda.is_some() || b.gamma.is_some() {
                return Err(err("barrier.lambda", "lambda and gamma belong to form = \"reciprocal\"".into()));
            }
            Ok(BarrierSpec::Exponential { p1: poles[0], p2: poles[1] })
        }
        "reciprocal" => {
            if b.poles.is_some() {
                return Err(err("barrier.poles", "poles belong to form = \"exponential\"".into()));
            }
            Ok(BarrierSpec::Reciprocal {
                lambda: b
                    .lambda
                    .ok_or_else(|| err("barrier.lambda", "missing: the reciprocal CBF needs lambda".into()))?,
                gamma: b.gamma.ok_or_else(|| err("barrier.gamma", "missing: the reciprocal CBF needs gamma".into()))?,
            })
        }
        other => Err(err("barrier.form", format!("unknown form `{other}` (expected exponential or reciprocal)"))),
    }
}

/// Why an `x_max` below [`X_MAX_ABOVE_START_MIN_M`] is refused (at load, and for a profile
/// built in code when its session starts).
pub fn x_max_below_start(x_max: f64) -> String {
    format!(
        "{x_max} m does not lie at least {} mm above the cart's start (x1 = 0, the rig's zero): \
         the cart would start outside the safe set or on its edge",
        X_MAX_ABOVE_START_MIN_M * 1e3
    )
}
