//! The live controllers: every controller of the family built up front (so a switch costs
//! nothing at the tick), the settings and `x_max` in force, and how a live edit or a switch
//! is validated and applied. A refused change leaves everything as it was.

use crate::config::Profile;
use crate::control::{CartController, ControlError, ControllerKind, QpSettings};

use super::intent::{Edits, Param, Refusal};

/// Where the cart is and where it may go, for judging an edit (the engine's last estimate and
/// the rig's travel limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SafeSetGuard {
    /// The estimated x1 of the last tick \[m\] (`None` before the first sample).
    pub x1_m: Option<f64>,
    /// The software travel limit \[m\].
    pub x_hard_m: f64,
}

impl SafeSetGuard {
    /// Why `edits`, taking `x_max`/`x_d` from `old` to `new`, would leave the cart outside the
    /// safe set {x1 ≤ x_max} or the safe set outside the travel limit (spec §4: the barrier
    /// keeps a state inside the set; one put outside it gets full braking at once).
    fn judge(&self, edits: &Edits, new_x_max: f64, new_x_d: f64) -> Result<(), Refusal> {
        let cm = |m: f64| format!("{:.2} cm", m * 100.0);
        let changes = |p: Param| edits.iter().any(|(q, _)| q == p);
        if changes(Param::XMax) {
            if new_x_max >= self.x_hard_m {
                return Err(Refusal::Unsafe(format!(
                    "x_max = {} is at or beyond the travel limit x_hard_m = {}: the cart would reach the limit before the barrier",
                    cm(new_x_max),
                    cm(self.x_hard_m)
                )));
            }
            if let Some(x1) = self.x1_m
                && x1 > new_x_max
            {
                return Err(Refusal::Unsafe(format!(
                    "x_max = {} is below the cart (x1 = {}): the barrier would brake at full force at once",
                    cm(new_x_max),
                    cm(x1)
                )));
            }
        }
        if changes(Param::XD) && new_x_d.abs() >= self.x_hard_m {
            return Err(Refusal::Unsafe(format!(
                "x_d = {} is beyond the travel limit ±{}",
                cm(new_x_d),
                cm(self.x_hard_m)
            )));
        }
        Ok(())
    }
}

/// Why a hold gap does not fit the travel (spec §9.7), in the operator's units.
pub fn hold_gap_reason(x_max: f64, gap: f64, x_hard: f64) -> String {
    format!(
        "x_max = {:.2} cm: the slowest cart the bounds allow, pulled away steadily at Δ1max, can be held only {:.1} mm below it, \
         at {:.2} cm, at or beyond the travel limit −{:.2} cm (spec §9.7): raise x_max, narrow the bounds, or run faster",
        x_max * 100.0,
        gap * 1e3,
        (x_max - gap) * 100.0,
        x_hard * 100.0
    )
}

pub(super) struct LiveControllers {
    controllers: Vec<CartController>,
    /// Built with settings older than those in force (re-configured on the next switch).
    stale: Vec<bool>,
    active: usize,
    settings: QpSettings,
    x_max: f64,
    /// The profile's Δ bounds: narrowing below them while armed needs a confirmation.
    profile_bounds: crate::control::Uncertainty,
}

fn kind_index(kind: ControllerKind) -> usize {
    ControllerKind::ALL.iter().position(|k| *k == kind).unwrap_or(0)
}

impl LiveControllers {
    pub fn new(profile: &Profile) -> Result<Self, ControlError> {
        let controllers =
            ControllerKind::ALL.iter().map(|k| profile.with_kind(*k).controller()).collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            stale: vec![false; controllers.len()],
            controllers,
            active: kind_index(profile.settings.kind),
            settings: profile.settings.clone(),
            x_max: profile.x_max,
            profile_bounds: profile.settings.uncertainty,
        })
    }

    /// The profile's Δ bounds (what an unconfirmed edit may not narrow while armed).
    pub fn profile_bounds(&self) -> &crate::control::Uncertainty {
        &self.profile_bounds
    }

    pub fn active(&self) -> &CartController {
        &self.controllers[self.active]
    }

    /// Why arming now would start outside the safe set (spec §9.7, and spec §4 for the
    /// continuous rows): the cart beyond `x_max` or outside the travel window, or — for the
    /// sampled barrier — as the last sample and the commands already sent leave it, unable to
    /// stop before `x_max`. Each reason says the way out.
    pub fn arming_refusal(&self, x1_m: Option<f64>, x_hard_m: f64) -> Option<Refusal> {
        let mm = |m: f64| format!("{:.2} mm", m * 1e3);
        if let Some(x1) = x1_m {
            if x1.abs() > x_hard_m {
                return Some(Refusal::Unsafe(format!(
                    "x1 = {} is outside the travel window ±{}: move the cart back (re-home with h on the simulator)",
                    mm(x1),
                    mm(x_hard_m)
                )));
            }
            if x1 > self.x_max {
                return Some(Refusal::Unsafe(format!(
                    "x1 = {} > x_max = {}: arming would brake at full force at once; \
                     re-home (h) on the simulator, move the cart back, or raise x_max",
                    mm(x1),
                    mm(self.x_max)
                )));
            }
        }
        self.active()
            .check_stoppable(&self.settings, self.x_max)
            .err()
            .map(|why| Refusal::Unsafe(format!("{why}: wait for the cart to slow down, or raise x_max")))
    }

    pub fn active_mut(&mut self) -> &mut CartController {
        &mut self.controllers[self.active]
    }

    pub fn kind(&self) -> ControllerKind {
        ControllerKind::ALL[self.active]
    }

    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    pub fn x_d(&self) -> f64 {
        self.settings.y_d[0]
    }

    pub fn x_max(&self) -> f64 {
        self.x_max
    }

    /// Moves `x_d` for the next step without an edit's checks (an excitation, whose whole path
    /// was judged when it started, `super::excite`): the active controller's target and the
    /// settings a switch brings the others up to. No allocation.
    pub fn move_x_d(&mut self, x_d: f64) {
        if let Some(t) = self.settings.y_d.get_mut(0) {
            *t = x_d;
        }
        self.controllers[self.active].set_target(0, x_d);
    }

    /// The force the engine sent for the last step, after the safety layer and the DAC.
    pub fn commanded(&mut self, u_sent_n: f64) {
        self.controllers[self.active].commanded(u_sent_n);
    }

    /// Restarts every controller's Theorem-1 monitor (spec §6).
    pub fn reset_monitors(&mut self) {
        for c in &mut self.controllers {
            c.reset_monitor();
        }
    }

    /// Switches to `kind`, bringing it up to the settings in force first. Returns "from → to".
    pub fn select(&mut self, kind: ControllerKind) -> Result<String, Refusal> {
        let i = kind_index(kind);
        if self.stale[i] {
            let mut s = self.settings.clone();
            s.kind = kind;
            self.controllers[i].reconfigure(s)?;
            self.controllers[i].barrier_mut().limit = self.x_max;
            self.stale[i] = false;
        }
        let from = self.kind();
        // The controller switched in predicts from the forces actually sent (spec §9.2).
        let history = self.controllers[self.active].history();
        self.controllers[i].adopt_history(history);
        self.active = i;
        self.settings.kind = kind;
        Ok(format!("{from} → {kind}"))
    }

    /// A live edit of one or more parameters, all or nothing: every value applied to a copy,
    /// the copy validated as a whole profile would be and judged against the cart's state and
    /// the travel limit, then given to the active controller; the others are brought up to
    /// date when selected.
    pub fn set_many(&mut self, edits: &Edits, guard: &SafeSetGuard) -> Result<(), Refusal> {
        let mut s = self.settings.clone();
        let mut x_max = self.x_max;
        for (param, value) in edits.iter() {
            param.set(&mut s, &mut x_max, value)?;
        }
        s.validate(1)?;
        guard.judge(edits, x_max, s.y_d[0])?;
        // spec §9.7: an edit that leaves the cart, as the last sample and the commands already
        // sent leave it, outside the new stop set would make the next QP infeasible at once;
        // and one whose hold gap reaches past the travel limit would let a steady pull inside
        // the bounds drag the armed cart there.
        let active = &self.controllers[self.active];
        active.check_stoppable(&s, x_max).map_err(Refusal::Unsafe)?;
        if let Some(gap) = active.hold_gap(&s)
            && x_max - gap <= -guard.x_hard_m
        {
            return Err(Refusal::Unsafe(hold_gap_reason(x_max, gap, guard.x_hard_m)));
        }
        self.controllers[self.active].reconfigure(s.clone())?;
        self.controllers[self.active].barrier_mut().limit = x_max;
        for (i, stale) in self.stale.iter_mut().enumerate() {
            *stale = i != self.active;
        }
        self.settings = s;
        self.x_max = x_max;
        Ok(())
    }
}
