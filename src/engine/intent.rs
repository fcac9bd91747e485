//! Operator intents: what can change between ticks, how a change is validated, and how it
//! reads in a recording.

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use crate::control::{BarrierSpec, ControlError, ControllerKind, QpSettings, SettingsError};
use crate::vocab::IntentSource;

/// Why an intent was refused. A refusal changes nothing; its text is what the operator
/// reads in the event log and what `/control/params` records as the reason.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Refusal {
    /// Arming while the e-stop is latched: a reset must come first.
    #[error("e-stop is latched: reset first")]
    EStopLatched,
    /// Arming while the watchdog holds: the rig is sending no samples.
    #[error("no samples from the rig (watchdog): cannot arm")]
    NoSamples,
    /// The backend says arming must wait (a bridge without the failsafe its rig requires).
    #[error("{0}")]
    Link(String),
    /// An edit of a barrier parameter the barrier in force does not have (`p1`, `p2` are the
    /// exponential form's, `lambda`, `gamma` the reciprocal's).
    #[error("{param} applies to the {form} barrier only")]
    WrongBarrier {
        /// The parameter edited.
        param: Param,
        /// The barrier form it belongs to: `exponential` or `reciprocal`.
        form: &'static str,
    },
    /// A non-finite value for a parameter checked as it is set (`x_max`).
    #[error("{param} must be a finite number, got {value}")]
    NotFinite {
        /// The parameter edited.
        param: Param,
        /// The value given (NaN or infinite).
        value: f64,
    },
    /// The edited settings fail the check a profile's would (named by the profile key).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// A controller could not be switched to or reconfigured with the settings (the
    /// `ControlError`'s text).
    #[error("{0}")]
    Control(String),
    /// A switch to a controller without a barrier while armed, unconfirmed.
    #[error(
        "{kind} has no barrier: x_max would not be enforced while armed (confirm in the console, or `force = true` in a script step)"
    )]
    NoBarrierWhileArmed {
        /// The controller asked for.
        kind: ControllerKind,
    },
    /// An edit that would put the cart outside the safe set, or the safe set outside the travel
    /// limit.
    #[error("{0}")]
    Unsafe(String),
    /// A simulator-only intent (named: "re-home", "a push", …) on a backend that is not the
    /// simulator.
    #[error("{0} is for the simulator: a real cart is moved by hand")]
    NotSimulated(&'static str),
    /// A re-home while armed.
    #[error("re-home moves the cart: disarm first")]
    RehomeArmed,
    /// The simulator refused a push: no such cart, or a force or duration beyond its limits.
    #[error(transparent)]
    Push(#[from] crate::backend::PushError),
    /// An edit that narrows the Δ bounds below the profile's while armed, unconfirmed.
    #[error("{0} (confirm in the console, or `force = true` in a script step)")]
    NarrowsBounds(String),
    /// An excitation that cannot start, or an edit that would change what a running one was
    /// judged against (`super::excite`).
    #[error("{0}")]
    Excitation(String),
}

impl From<ControlError> for Refusal {
    fn from(e: ControlError) -> Self {
        // ControlError wraps solver construction errors that are not `Clone`; the refusal
        // keeps their text (it is recorded, never matched on).
        Refusal::Control(e.to_string())
    }
}

/// Why `edits`, applied to `settings`, narrow the Δ bounds below `profile`'s and further than
/// they are now (the robust rows then hold for fewer carts: spec §4), or `None`. An edit
/// that does not apply (refused later, with its own reason) narrows nothing.
pub fn narrowed_bounds(
    profile: &crate::control::Uncertainty,
    settings: &QpSettings,
    x_max: f64,
    edits: &Edits,
) -> Option<String> {
    let (mut s, mut x) = (settings.clone(), x_max);
    for (p, v) in edits.iter() {
        p.set(&mut s, &mut x, v).ok()?;
    }
    let (now, new) = (&settings.uncertainty, &s.uncertainty);
    let mut said = Vec::new();
    // `-0` reads as a typo: printed as 0.
    let n = |v: f64| v + 0.0;
    if new.delta1_max < profile.delta1_max && new.delta1_max < now.delta1_max {
        said.push(format!("Δ1max {} → {} m/s²", n(now.delta1_max), n(new.delta1_max)));
    }
    if new.delta2_max < profile.delta2_max && new.delta2_max < now.delta2_max {
        said.push(format!("Δ2max {} → {}", n(now.delta2_max), n(new.delta2_max)));
    }
    if new.delta2_min > profile.delta2_min && new.delta2_min > now.delta2_min {
        said.push(format!("Δ2min {} → {}", n(now.delta2_min), n(new.delta2_min)));
    }
    (!said.is_empty()).then(|| {
        format!(
            "{} narrows the bounds below the profile's (|Δ1| ≤ {} m/s², Δ2 ∈ [{}, {}]) while armed: the robust rows then hold for fewer carts, and one outside them may cross x_max",
            said.join(", "),
            profile.delta1_max,
            profile.delta2_min,
            profile.delta2_max
        )
    })
}

/// A parameter name that is not one of [`Param::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown parameter `{name}` (expected one of: {expected})")]
pub struct UnknownParam {
    /// The name given.
    pub name: String,
    /// Every valid name, comma-separated, in `Param::ALL` order.
    pub expected: String,
}

/// A live-editable parameter (names as in scripts and on screen; values SI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// `x_d`, the cart's position target \[m\].
    XD,
    /// `x_max`, the safe set's upper limit on x1 \[m\].
    XMax,
    /// `delta1_max`, Δ1max: the bound on the additive uncertainty |Δ1| \[m/s²\].
    Delta1Max,
    /// `delta2_max`, Δ2max: the upper end of the multiplicative uncertainty Δ2 (dimensionless); on a
    /// symmetric interval it moves Δ2min to −Δ2max too, on an asymmetric one it leaves Δ2min.
    Delta2Max,
    /// Δ2min, the lower end of Δ2 (its own key; see [`Param::Delta2Max`] for the rule when
    /// only the upper end is set).
    Delta2Min,
    /// `p1`, the exponential barrier's first pole \[1/s\].
    Pole1,
    /// `p2`, the exponential barrier's second pole \[1/s\].
    Pole2,
    /// `lambda`, λ of the reciprocal barrier, the shift in h1 = ḣ + λ h \[1/s\].
    Lambda,
    /// `gamma`, γ of the reciprocal barrier, its gain on h1³ \[s/m²\].
    Gamma,
    /// `epsilon`, the RES-CLF's ε: the CLF converges at the rate c3/ε.
    Epsilon,
    /// `slack_weight`, p: the weight of the QP slack δ in the cost μᵀμ + p δ².
    SlackWeight,
    /// `u_min`, the lower bound on the input force \[N\].
    UMin,
    /// `u_max`, the upper bound on the input force \[N\].
    UMax,
    /// `a_max`, the limit on the cart's true acceleration |ẍ1| \[m/s²\] (constrained controllers).
    AMax,
    /// `q1`, the CLF weight on the position error: Q's (1,1) entry.
    Q1,
    /// `q2`, the CLF weight on the velocity: Q's (2,2) entry.
    Q2,
}

impl Param {
    /// In the order a multi-key set applies them: `delta2_min` after `delta2_max`, so that
    /// setting both gives exactly both.
    pub const ALL: [Param; 16] = [
        Param::XD,
        Param::XMax,
        Param::Delta1Max,
        Param::Delta2Max,
        Param::Delta2Min,
        Param::Pole1,
        Param::Pole2,
        Param::Lambda,
        Param::Gamma,
        Param::Epsilon,
        Param::SlackWeight,
        Param::UMin,
        Param::UMax,
        Param::AMax,
        Param::Q1,
        Param::Q2,
    ];

    /// The parameter's name in scripts, on screen and in recordings (`x_d`, `delta1_max`, `p1`, …).
    pub fn name(self) -> &'static str {
        match self {
            Param::XD => "x_d",
            Param::XMax => "x_max",
            Param::Delta1Max => "delta1_max",
            Param::Delta2Max => "delta2_max",
            Param::Delta2Min => "delta2_min",
            Param::Pole1 => "p1",
            Param::Pole2 => "p2",
            Param::Lambda => "lambda",
            Param::Gamma => "gamma",
            Param::Epsilon => "epsilon",
            Param::SlackWeight => "slack_weight",
            Param::UMin => "u_min",
            Param::UMax => "u_max",
            Param::AMax => "a_max",
            Param::Q1 => "q1",
            Param::Q2 => "q2",
        }
    }

    /// SI unit, for messages.
    pub fn unit(self) -> &'static str {
        match self {
            Param::XD | Param::XMax => "m",
            Param::Delta1Max | Param::AMax => "m/s²",
            Param::Pole1 | Param::Pole2 | Param::Lambda => "1/s",
            Param::UMin | Param::UMax => "N",
            _ => "",
        }
    }

    /// Current value, if the parameter applies to these settings.
    pub fn get(self, s: &QpSettings, x_max: f64) -> Option<f64> {
        let q = |i: usize| s.q.get(i).copied();
        Some(match self {
            Param::XD => s.y_d[0],
            Param::XMax => x_max,
            Param::Delta1Max => s.uncertainty.delta1_max,
            Param::Delta2Max => s.uncertainty.delta2_max,
            Param::Delta2Min => s.uncertainty.delta2_min,
            Param::Pole1 => match s.barrier {
                BarrierSpec::Exponential { p1, .. } => p1,
                BarrierSpec::Reciprocal { .. } => return None,
            },
            Param::Pole2 => match s.barrier {
                BarrierSpec::Exponential { p2, .. } => p2,
                BarrierSpec::Reciprocal { .. } => return None,
            },
            Param::Lambda => match s.barrier {
                BarrierSpec::Reciprocal { lambda, .. } => lambda,
                BarrierSpec::Exponential { .. } => return None,
            },
            Param::Gamma => match s.barrier {
                BarrierSpec::Reciprocal { gamma, .. } => gamma,
                BarrierSpec::Exponential { .. } => return None,
            },
            Param::Epsilon => s.epsilon,
            Param::SlackWeight => s.slack_weight,
            Param::UMin => s.u_min[0],
            Param::UMax => s.u_max[0],
            Param::AMax => s.a_max,
            Param::Q1 => q(0)?,
            Param::Q2 => q(3)?,
        })
    }

    /// Writes `v` into a copy of the settings; the caller validates the result.
    pub fn set(self, s: &mut QpSettings, x_max: &mut f64, v: f64) -> Result<(), Refusal> {
        let wrong_form = |form: &'static str| Err(Refusal::WrongBarrier { param: self, form });
        match self {
            Param::XD => s.y_d[0] = v,
            Param::XMax => {
                if !v.is_finite() {
                    return Err(Refusal::NotFinite { param: self, value: v });
                }
                *x_max = v
            }
            Param::Delta1Max => s.uncertainty.delta1_max = v,
            Param::Delta2Max => {
                // profiles/README.md, "Live edits": a symmetric interval moves both ends; an
                // asymmetric one keeps its lower end (set `delta2_min` for that one).
                if s.uncertainty.delta2_min == -s.uncertainty.delta2_max {
                    s.uncertainty.delta2_min = -v;
                }
                s.uncertainty.delta2_max = v
            }
            Param::Delta2Min => s.uncertainty.delta2_min = v,
            Param::Pole1 | Param::Pole2 => match &mut s.barrier {
                BarrierSpec::Exponential { p1, p2 } => *(if self == Param::Pole1 { p1 } else { p2 }) = v,
                BarrierSpec::Reciprocal { .. } => return wrong_form("exponential"),
            },
            Param::Lambda | Param::Gamma => match &mut s.barrier {
                BarrierSpec::Reciprocal { lambda, gamma } => *(if self == Param::Lambda { lambda } else { gamma }) = v,
                BarrierSpec::Exponential { .. } => return wrong_form("reciprocal"),
            },
            Param::Epsilon => s.epsilon = v,
            Param::SlackWeight => s.slack_weight = v,
            Param::UMin => s.u_min[0] = v,
            Param::UMax => s.u_max[0] = v,
            Param::AMax => s.a_max = v,
            Param::Q1 => s.q[0] = v,
            Param::Q2 => s.q[3] = v,
        }
        Ok(())
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Param {
    type Err = UnknownParam;
    fn from_str(s: &str) -> Result<Self, UnknownParam> {
        Param::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownParam { name: s.to_string(), expected: Param::ALL.map(|p| p.name()).join(", ") })
    }
}

/// What an operator, a script or a test can ask of the engine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Intent {
    /// Drive the cart: the controller's force is sent from the next tick (refused while the
    /// e-stop is latched, under the watchdog, or from outside the safe set).
    Arm,
    /// Stop driving: zero commands from the next tick, the first with the brake flag; ends an
    /// excitation.
    Disarm,
    /// Latches until `Reset`.
    EStop,
    /// Clears an e-stop (the rig stays disarmed) and restarts the Theorem-1 monitor.
    Reset,
    /// `force`: switch even to a controller without a barrier while armed (the operator
    /// confirmed it, or a script step says `force = true`).
    SelectController {
        /// The controller to put in charge.
        kind: ControllerKind,
        /// Switch even to a controller without a barrier while armed.
        force: bool,
    },
    /// One parameter to a value (SI), validated as a profile would be.
    Set(Param, f64),
    /// Several parameters at once, applied all or nothing (a script step's `set` table).
    SetMany(Edits),
    /// [`Intent::SetMany`] confirmed: Δ bounds narrowed below the profile's while armed (the
    /// operator said yes, or a script step says `force = true`).
    SetForced(Edits),
    /// Simulator only, not while armed: every cart back at rest at 0 (after a drift past the
    /// travel limit, an e-stop).
    Rehome,
    /// Simulator only: the experimenter's hand, `force_n` on cart `cart` (0-based) for
    /// `duration_s`, as the paper's experimenter pushed the real cart.
    Push {
        /// The cart pushed, counted from 0.
        cart: u8,
        /// The push's force \[N\].
        force_n: f64,
        /// How long the push lasts \[s\].
        duration_s: f64,
    },
    /// Simulator only: the case's scripted pushes again from now (the scenario clock
    /// restarted), armed or not — a disturbance is what the controller is there to meet.
    RestartScenario,
    /// Moves `x_d` along a multisine or a chirp below `x_max` for an identification session
    /// (spec §10.1); ends by itself, or at a disarm or an e-stop.
    Excite(super::excite::Excitation),
}

/// Up to one value per parameter, applied together ([`Intent::SetMany`]): a value per
/// [`Param::ALL`] slot and a bit per slot saying whether it is set (compact, so an intent stays
/// a small `Copy` value on the engine's channel).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Edits {
    values: [f64; Param::ALL.len()],
    set: u16,
}

const _: () = assert!(Param::ALL.len() <= 16, "one bit of Edits::set per parameter");

/// Edits of these (parameter, value) pairs, a later value for a parameter replacing an earlier.
impl FromIterator<(Param, f64)> for Edits {
    fn from_iter<I: IntoIterator<Item = (Param, f64)>>(pairs: I) -> Self {
        pairs.into_iter().fold(Edits::default(), |e, (p, v)| e.with(p, v))
    }
}

impl Edits {
    /// Sets `param` (a later value for the same parameter replaces the earlier one).
    pub fn with(mut self, param: Param, value: f64) -> Self {
        if let Some(i) = Param::ALL.iter().position(|p| *p == param) {
            self.values[i] = value;
            self.set |= 1 << i;
        }
        self
    }

    /// The edits, in [`Param::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Param, f64)> + '_ {
        (0..Param::ALL.len()).filter(|i| self.set & (1 << i) != 0).map(|i| (Param::ALL[i], self.values[i]))
    }

    /// How many parameters are set.
    pub fn len(&self) -> usize {
        self.set.count_ones() as usize
    }

    /// Whether no parameter is set.
    pub fn is_empty(&self) -> bool {
        self.set == 0
    }
}

impl Intent {
    /// Whether this intent would change what a running excitation was judged against (spec
    /// §10.1): `x_max`, `x_d` or the controller.
    pub fn would_move_what_an_excitation_holds(&self) -> bool {
        // The Δ bounds too: the excitation's amplitude was judged safe against them, and
        // identify reads the session's bounds as the ones in force (spec §10.1).
        let touches =
            |p: Param| matches!(p, Param::XD | Param::XMax | Param::Delta1Max | Param::Delta2Max | Param::Delta2Min);
        match self {
            Intent::SelectController { .. } => true,
            Intent::Set(p, _) => touches(*p),
            Intent::SetMany(edits) | Intent::SetForced(edits) => edits.iter().any(|(p, _)| touches(p)),
            _ => false,
        }
    }
}

impl fmt::Display for Intent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Intent::Arm => f.write_str("arm"),
            Intent::Disarm => f.write_str("disarm"),
            Intent::EStop => f.write_str("e-stop"),
            Intent::Reset => f.write_str("reset"),
            Intent::SelectController { kind, force: false } => write!(f, "controller = {kind}"),
            Intent::SelectController { kind, force: true } => write!(f, "controller = {kind} (forced)"),
            Intent::Set(p, v) => write!(f, "set {p} = {v}"),
            // A confirmed edit reads as any other in the recording (`/control/params` intents
            // are parsed back by the console and by readers of recordings): the confirmation
            // is the absence of a refusal before it, and its event carries the warning.
            Intent::SetMany(edits) | Intent::SetForced(edits) => {
                let list: Vec<String> = edits.iter().map(|(p, v)| format!("{p} = {v}")).collect();
                write!(f, "set {{{}}}", list.join(", "))
            }
            Intent::Rehome => f.write_str("re-home"),
            Intent::Push { cart, force_n, duration_s } => {
                write!(f, "push cart {} {force_n:+} N for {duration_s} s", u32::from(*cart) + 1)
            }
            Intent::RestartScenario => f.write_str("restart the scenario"),
            Intent::Excite(e) => write!(f, "{e}"),
        }
    }
}

/// An intent in flight to the engine, with where it came from.
#[derive(Debug, Clone, Copy)]
pub struct IntentMsg {
    /// What is asked.
    pub intent: Intent,
    /// Who asked: a script, the operator, the command line, the engine or a test.
    pub source: IntentSource,
}
