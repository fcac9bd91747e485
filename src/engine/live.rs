//! The live controllers: every controller of the family built up front (so a switch costs
//! nothing at the tick), the settings and `x_max` in force, and how a live edit or a switch
//! is validated and applied. A refused change leaves everything as it was.

use crate::config::Profile;
use crate::control::{CartController, ControlError, ControllerKind, QpSettings};

use super::intent::{Param, Refusal};

pub(super) struct LiveControllers {
    controllers: Vec<CartController>,
    /// Built with settings older than those in force (re-configured on the next switch).
    stale: Vec<bool>,
    active: usize,
    settings: QpSettings,
    x_max: f64,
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
        })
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
        let sent = self.controllers[self.active].sent_forces();
        self.controllers[i].adopt_sent_forces(sent);
        self.active = i;
        self.settings.kind = kind;
        Ok(format!("{from} → {kind}"))
    }

    /// A live edit of one parameter: validated as a whole profile would be, then applied to
    /// the active controller; the others are brought up to date when selected.
    pub fn set(&mut self, param: Param, value: f64) -> Result<(), Refusal> {
        let mut s = self.settings.clone();
        let mut x_max = self.x_max;
        param.set(&mut s, &mut x_max, value)?;
        s.validate(1)?;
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
