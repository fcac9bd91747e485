//! `--script FILE`: a TOML list of timed intents for headless runs.
//!
//! ```toml
//! [[step]]
//! at = 0.5
//! arm = true
//!
//! [[step]]
//! at = 3.0
//! set = { x_max = 0.008 }
//!
//! [[step]]
//! at = 5.0
//! controller = "cbf-clf-qp"
//! ```
//!
//! Each step has a time `at` [s of session time] and one or more of: `arm` (true arms, false
//! disarms), `estop = true`, `reset = true`, `rehome = true` (simulator),
//! `restart_scenario = true` (simulator: the case's scripted pushes again from then), `push = { cart = 1,
//! force_n = 20.0, duration_s = 0.2 }` (simulator, cart from 1), `controller = "name"` (with `force = true` to
//! switch to a controller without a barrier while armed), `set = { param = value, … }` (every
//! value of one step applied together or none of them; with `force = true` it may narrow the Δ
//! bounds below the profile's while armed, which otherwise is refused), `excite = { signal = "multisine",
//! center_m = 0.0, amplitude_m = 0.006, f_min_hz = 0.5, f_max_hz = 8.0, duration_s = 120.0,
//! tones = 8 }` (an identification session, `super::excite`; `signal` multisine or chirp,
//! `tones` for a multisine only, default 8).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::excite::{Excitation, MAX_TONES, SignalKind};
use super::intent::{Edits, Intent, Param, UnknownParam};
use crate::config::{ConfigError, parse_toml};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptFile {
    #[serde(default)]
    step: Vec<StepFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StepFile {
    at: f64,
    arm: Option<bool>,
    estop: Option<bool>,
    reset: Option<bool>,
    rehome: Option<bool>,
    restart_scenario: Option<bool>,
    push: Option<PushFile>,
    controller: Option<String>,
    /// With `controller`: switch even to one without a barrier while armed.
    force: Option<bool>,
    set: Option<BTreeMap<String, f64>>,
    excite: Option<ExciteFile>,
}

/// An excitation (`super::excite::Excitation`), every value SI.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExciteFile {
    signal: String,
    center_m: f64,
    amplitude_m: f64,
    f_min_hz: f64,
    f_max_hz: f64,
    duration_s: f64,
    tones: Option<u8>,
}

/// Tones of a multisine when a step does not say.
const DEFAULT_TONES: u8 = 8;

/// A push on a simulated cart (carts counted from 1, as on screen).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PushFile {
    cart: u8,
    force_n: f64,
    duration_s: f64,
}

/// Timed intents, sorted by time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Script {
    /// Each step's session time \[s\] and intent, in time order.
    pub steps: Vec<(f64, Intent)>,
}

impl Script {
    /// The script without its arming steps, and their times: the console asks the operator
    /// at each instead of arming by itself (a headless run keeps them all).
    pub fn without_arms(&self) -> (Script, Vec<f64>) {
        let (arms, rest): (Vec<_>, Vec<_>) = self.steps.iter().partition(|(_, i)| *i == Intent::Arm);
        (Script { steps: rest }, arms.into_iter().map(|(t, _)| t).collect())
    }

    /// Reads and parses the script file at `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::config::read_config(path)?;
        Self::parse(path, &text)
    }

    /// Parses a script's TOML `text` (`file` names it in errors); refuses a step out of time order,
    /// without an intent, or with a value it cannot take.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let raw: ScriptFile = parse_toml(file, text)?;
        let mut steps = Vec::new();
        for (i, s) in raw.step.iter().enumerate() {
            let key = |k: &str| format!("step[{i}].{k}");
            if !(s.at.is_finite() && s.at >= 0.0) {
                return Err(ConfigError::invalid(file, key("at"), format!("must be a time ≥ 0 s, got {}", s.at)));
            }
            // A script reads top to bottom as it runs: a step out of order is more likely a
            // typo than an intent, so it is refused rather than silently sorted.
            if let Some(prev) = i.checked_sub(1).map(|j| raw.step[j].at)
                && s.at < prev
            {
                return Err(ConfigError::invalid(
                    file,
                    key("at"),
                    format!("{} s is earlier than step[{}] at {prev} s: steps must be in time order", s.at, i - 1),
                ));
            }
            let before = steps.len();
            match s.arm {
                Some(true) => steps.push((s.at, Intent::Arm)),
                Some(false) => steps.push((s.at, Intent::Disarm)),
                None => {}
            }
            if s.estop == Some(true) {
                steps.push((s.at, Intent::EStop));
            }
            if s.reset == Some(true) {
                steps.push((s.at, Intent::Reset));
            }
            if s.rehome == Some(true) {
                steps.push((s.at, Intent::Rehome));
            }
            if s.restart_scenario == Some(true) {
                steps.push((s.at, Intent::RestartScenario));
            }
            if let Some(p) = &s.push {
                if p.cart == 0 {
                    return Err(ConfigError::invalid(file, key("push.cart"), "carts are counted from 1"));
                }
                steps.push((s.at, Intent::Push { cart: p.cart - 1, force_n: p.force_n, duration_s: p.duration_s }));
            }
            if let Some(name) = &s.controller {
                let kind = name.parse().map_err(|e: crate::control::UnknownController| {
                    ConfigError::invalid(file, key("controller"), e.to_string())
                })?;
                steps.push((s.at, Intent::SelectController { kind, force: s.force == Some(true) }));
            } else if s.force.is_some() && s.set.is_none() {
                return Err(ConfigError::invalid(
                    file,
                    key("force"),
                    "applies to a `controller` switch or a `set` only",
                ));
            }
            if let Some(set) = &s.set
                && let Some(intent) = set_intent(file, i, set, s.force == Some(true))?
            {
                steps.push((s.at, intent));
            }
            if let Some(x) = &s.excite {
                let signal = match x.signal.as_str() {
                    "multisine" => SignalKind::Multisine,
                    "chirp" => SignalKind::Chirp,
                    other => {
                        return Err(ConfigError::invalid(
                            file,
                            key("excite.signal"),
                            format!("unknown signal `{other}` (expected multisine or chirp)"),
                        ));
                    }
                };
                if signal == SignalKind::Chirp && x.tones.is_some() {
                    return Err(ConfigError::invalid(file, key("excite.tones"), "applies to a multisine only"));
                }
                let tones = x.tones.unwrap_or(DEFAULT_TONES);
                if !(1..=MAX_TONES as u8).contains(&tones) {
                    return Err(ConfigError::invalid(
                        file,
                        key("excite.tones"),
                        format!("must be 1 to {MAX_TONES}, got {tones}"),
                    ));
                }
                steps.push((
                    s.at,
                    Intent::Excite(Excitation {
                        signal,
                        center_m: x.center_m,
                        amplitude_m: x.amplitude_m,
                        f_min_hz: x.f_min_hz,
                        f_max_hz: x.f_max_hz,
                        duration_s: x.duration_s,
                        tones,
                    }),
                ));
            }
            if steps.len() == before {
                return Err(ConfigError::invalid(
                    file,
                    format!("step[{i}]"),
                    "has no intent (arm, estop, reset, rehome, restart_scenario, push, controller, set or excite)",
                ));
            }
        }
        Ok(Script { steps })
    }
}

/// A step's `set` table as one intent: a plain edit for one key (it reads so in the
/// recording), one all-or-nothing intent for several, confirmed with `force = true` (which may
/// then narrow the Δ bounds below the profile's while armed); `None` for an empty table.
fn set_intent(file: &Path, i: usize, set: &BTreeMap<String, f64>, forced: bool) -> Result<Option<Intent>, ConfigError> {
    let mut edits = Edits::default();
    for (name, &value) in set {
        let p: Param = name
            .parse()
            .map_err(|e: UnknownParam| ConfigError::invalid(file, format!("step[{i}].set.{name}"), e.to_string()))?;
        edits = edits.with(p, value);
    }
    Ok(match edits.iter().collect::<Vec<_>>().as_slice() {
        [] => None,
        _ if forced => Some(Intent::SetForced(edits)),
        [(p, v)] => Some(Intent::Set(*p, *v)),
        _ => Some(Intent::SetMany(edits)),
    })
}
