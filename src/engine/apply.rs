//! How an intent takes effect: script steps and the operator's intents applied between
//! ticks, each validated first (a refusal changes nothing and is recorded with its reason);
//! arming against the safe set (spec §9.7), live edits against it and the travel, and the
//! excitation session's lifecycle (spec §10.1: started, moved every tick, ended).

use super::Engine;
use super::controllers::SafeSetGuard;
use super::excite::{Excitation, ExcitationSignal, RunningExcitation};
use super::intent::{Edits, Intent, IntentMsg, Param, Refusal, narrowed_bounds};
use crate::vocab::{EventKind, IntentSource, Notice, ParamRecord, RecordMsg, SafetyState};

impl Engine {
    /// An excitation's set point for this tick (a sum of sines, no allocation), and its end.
    pub(super) fn move_excitation(&mut self) {
        let Some(run) = self.excitation else { return };
        match run.x_d_at(self.t_s) {
            Some(x_d) => self.live.move_x_d(x_d),
            None => self.end_excitation("finished"),
        }
    }

    pub(super) fn end_excitation(&mut self, why: &str) {
        if let Some(run) = self.excitation.take() {
            self.live.move_x_d(run.x_d_before_m);
            self.event(EventKind::Edited, format!("excitation {why}: x_d back to {} m", run.x_d_before_m));
        }
    }

    /// Starts an excitation (spec §10.1) after the checks that make it safe by construction.
    fn start_excitation(&mut self, e: Excitation) -> Result<Option<Notice>, Refusal> {
        let kind = self.live.kind();
        if !(kind.is_robust() && kind.has_barrier()) {
            return Err(Refusal::Excitation(format!(
                "an excitation needs a robust controller with a barrier in charge, not {kind}"
            )));
        }
        if self.excitation.is_some() {
            return Err(Refusal::Excitation("an excitation is already running".into()));
        }
        if self.safety.state() != SafetyState::Armed {
            return Err(Refusal::Excitation(format!("an excitation runs armed, not {:?}", self.safety.state())));
        }
        if let Some(why) = e.check(self.opts.rate_hz, self.live.x_max(), self.rig.x_hard_m) {
            return Err(Refusal::Excitation(why));
        }
        self.excitation =
            Some(RunningExcitation { signal: ExcitationSignal::new(e), t0_s: self.t_s, x_d_before_m: self.live.x_d() });
        Ok(Some(Notice::new(EventKind::Edited, format!("{e}: started"))))
    }

    /// While an excitation runs, `x_max`, `x_d` and the controller stay what it was judged
    /// against.
    fn guard_excitation(&self, intent: &Intent) -> Result<(), Refusal> {
        if self.excitation.is_some() && intent.would_move_what_an_excitation_holds() {
            return Err(Refusal::Excitation(format!(
                "{intent}: an excitation is running (it ends by itself, or at a disarm or an e-stop)"
            )));
        }
        Ok(())
    }

    pub(super) fn apply_pending_intents(&mut self) {
        while let Some(&(at, intent)) = self.opts.script.steps.get(self.script_pos) {
            if at > self.t_s + 0.5 / self.opts.rate_hz {
                break;
            }
            self.script_pos += 1;
            self.apply(IntentMsg { intent, source: IntentSource::Script });
        }
        while let Ok(msg) = self.intents.try_recv() {
            self.apply(msg);
        }
    }

    /// Validates and applies one intent at the tick boundary; records it either way.
    fn apply(&mut self, msg: IntentMsg) {
        let (applied, reason) = match self.try_apply(msg.intent) {
            Ok(Some(Notice { kind, message })) => {
                self.event(kind, message);
                (true, None)
            }
            Ok(None) => (true, None),
            Err(refusal) => {
                self.event(EventKind::Refused, format!("{}: {refusal}", msg.intent));
                (false, Some(refusal.to_string()))
            }
        };
        self.monitor.intent(applied);
        let s = self.live.settings();
        let record = ParamRecord {
            tick: self.tick,
            t_s: self.t_s,
            source: msg.source,
            intent: msg.intent.to_string(),
            applied,
            reason,
            controller: self.live.kind(),
            x_d_m: self.live.x_d(),
            x_max_m: self.live.x_max(),
            delta1_max: s.uncertainty.delta1_max,
            delta2_max: s.uncertainty.delta2_max,
            // An intent is rare: the copy is not a per-tick allocation.
            settings: Some(s.clone()),
        };
        self.emit(RecordMsg::Param(record));
    }

    fn try_apply(&mut self, intent: Intent) -> Result<Option<Notice>, Refusal> {
        self.guard_excitation(&intent)?;
        match intent {
            Intent::Arm | Intent::Disarm | Intent::EStop | Intent::Reset => {
                if intent == Intent::Arm && self.safety.state() == SafetyState::Disarmed {
                    if let Some(why) = self.backend.diagnostics().and_then(|d| d.arm_blocker()) {
                        return Err(Refusal::Link(why));
                    }
                    if let Some(refusal) = self.live.arming_refusal(self.x1_est_m, self.rig.x_hard_m) {
                        return Err(refusal);
                    }
                }
                let out = self.safety.request(intent)?;
                if matches!(intent, Intent::Disarm | Intent::EStop) {
                    self.end_excitation("stopped");
                }
                if intent == Intent::Reset {
                    self.live.reset_monitors();
                }
                Ok(out)
            }
            Intent::SelectController { kind, force } => {
                // Without a barrier nothing holds x_max: armed, that takes a confirmation.
                if !kind.has_barrier() && !force && self.safety.state() == SafetyState::Armed {
                    return Err(Refusal::NoBarrierWhileArmed { kind });
                }
                Ok(Some(Notice::new(EventKind::ControllerChanged, self.live.select(kind)?)))
            }
            Intent::Set(param, value) => self.set_many(&Edits::default().with(param, value), false),
            Intent::SetMany(edits) => self.set_many(&edits, false),
            Intent::SetForced(edits) => self.set_many(&edits, true),
            Intent::Rehome => {
                self.safety.request(intent)?;
                let sim = self.backend.sim_controls().ok_or(Refusal::NotSimulated("re-home"))?;
                sim.rehome();
                // The estimate and the controller's memory of forces sent start afresh.
                self.estimator.reset();
                self.x1_est_m = Some(0.0);
                Ok(Some(Notice::new(EventKind::Rehomed, "re-homed: the simulated carts are at rest at 0, disarmed")))
            }
            Intent::Push { cart, force_n, duration_s } => {
                let sim = self.backend.sim_controls().ok_or(Refusal::NotSimulated("a push"))?;
                sim.push(usize::from(cart), force_n, duration_s).map_err(Refusal::Push)?;
                Ok(Some(Notice::new(EventKind::Push, intent.to_string())))
            }
            Intent::RestartScenario => {
                let sim = self.backend.sim_controls().ok_or(Refusal::NotSimulated("a scenario restart"))?;
                sim.restart_scenario();
                self.disturbances.restart(self.t_s);
                Ok(Some(Notice::new(
                    EventKind::ScenarioRestarted,
                    format!("scenario restarted at {:.3} s: the case's scripted pushes again from now", self.t_s),
                )))
            }
            Intent::Excite(e) => self.start_excitation(e),
        }
    }
    /// A live edit; an applied one is confirmed in the event log with each value it changed
    /// ("x_max 0.01 → 0.012 m"), so the log alone tells what was in force when.
    fn set_many(&mut self, edits: &Edits, confirmed: bool) -> Result<Option<Notice>, Refusal> {
        if !confirmed
            && self.safety.state() == SafetyState::Armed
            && let Some(why) =
                narrowed_bounds(self.live.profile_bounds(), self.live.settings(), self.live.x_max(), edits)
        {
            return Err(Refusal::NarrowsBounds(why));
        }
        let guard = SafeSetGuard { x1_m: self.x1_est_m, x_hard_m: self.rig.x_hard_m };
        let old_bounds = self.live.settings().uncertainty;
        let before: Vec<(Param, Option<f64>)> =
            edits.iter().map(|(p, _)| (p, p.get(self.live.settings(), self.live.x_max()))).collect();
        self.live.set_many(edits, &guard)?;
        let changes: Vec<String> = before
            .into_iter()
            .map(|(p, old)| {
                let new = p.get(self.live.settings(), self.live.x_max());
                let show = |v: Option<f64>| v.map_or("—".to_string(), |v| v.to_string());
                let unit = if p.unit().is_empty() { String::new() } else { format!(" {}", p.unit()) };
                format!("{p} {} → {}{unit}", show(old), show(new))
            })
            .collect();
        // Narrower uncertainty bounds are allowed but said: the robust guarantee (spec §4)
        // then covers fewer carts, and a loaded one may cross (Δ2max 0.1 on case 2 did).
        let new_bounds = self.live.settings().uncertainty;
        let narrower = new_bounds.delta1_max < old_bounds.delta1_max
            || new_bounds.delta2_max < old_bounds.delta2_max
            || new_bounds.delta2_min > old_bounds.delta2_min;
        let warning = if narrower && self.live.kind().is_robust() {
            format!(
                "; narrower uncertainty: the robust rows now hold only for |Δ1| ≤ {} m/s² and Δ2 ∈ [{}, {}] (m̃/m1 − 1), a cart outside them may cross x_max",
                new_bounds.delta1_max, new_bounds.delta2_min, new_bounds.delta2_max
            )
        } else {
            String::new()
        };
        Ok(Some(Notice::new(EventKind::Edited, format!("applied: {}{warning}", changes.join(", ")))))
    }
}
