//! The simulator's scripted disturbances as events: a case's pushes when each begins, its
//! table shaking and its random pushes once at the start, so the event log (and a review)
//! says what hit the cart and when, not only what the controller did about it. On the
//! session's clock, which is the simulated plant's (a re-home moves the carts, not the clock).

use crate::rig::SimSpec;

/// The scripted disturbances still to be announced, in time order.
#[derive(Debug, Clone, Default)]
pub(super) struct DisturbanceLog {
    due: Vec<(f64, String)>,
    next: usize,
    /// The case's scripted pushes from t = 0, to announce again after a scenario restart.
    pushes: Vec<(f64, String)>,
}

impl DisturbanceLog {
    /// The schedule of `sim` (none for a bridge rig). Texts are made here, not at the tick.
    pub fn of(sim: Option<&SimSpec>) -> Self {
        let Some(sim) = sim else { return Self::default() };
        let d = &sim.disturbances;
        let mut due = Vec::new();
        if let Some(t) = &d.table {
            due.push((
                0.0,
                format!(
                    "scripted disturbance: the table shakes throughout ({} sine(s), noise {} m/s² rms)",
                    t.sines.len(),
                    t.noise_rms_m_s2
                ),
            ));
        }
        if let Some(r) = &d.random_pushes {
            due.push((
                0.0,
                format!(
                    "scripted disturbance: random pushes on cart {}, every {} s on average, up to ±{} N for {} s",
                    r.cart + 1,
                    r.mean_interval_s,
                    r.max_force_n,
                    r.duration_s
                ),
            ));
        }
        let mut pushes: Vec<(f64, String)> = d
            .pushes
            .iter()
            .map(|p| {
                let text = format!(
                    "scripted disturbance: cart {} pushed {:+} N for {} s",
                    p.cart + 1,
                    p.force_n,
                    p.duration_s
                );
                (p.start_s, text)
            })
            .collect();
        pushes.sort_by(|a, b| a.0.total_cmp(&b.0));
        due.extend(pushes.iter().cloned());
        due.sort_by(|a, b| a.0.total_cmp(&b.0));
        DisturbanceLog { due, next: 0, pushes }
    }

    /// The scenario restarted at `now_s`: the pushes not yet announced are dropped (the plant
    /// dropped them) and the case's pushes are announced again at their times after now.
    pub fn restart(&mut self, now_s: f64) {
        self.due.truncate(self.next);
        self.due.extend(self.pushes.iter().map(|(t, text)| (now_s + t, text.clone())));
    }

    /// The next announcement due by session time `t_s` (half a period early, as script steps
    /// are), taken once.
    pub fn take_due(&mut self, t_s: f64, half_period_s: f64) -> Option<String> {
        let (at, text) = self.due.get_mut(self.next)?;
        if *at > t_s + half_period_s {
            return None;
        }
        self.next += 1;
        Some(std::mem::take(text))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;

    #[test]
    fn case_6s_pushes_are_announced_once_each_when_they_begin() {
        let rig = Rig::sim_case(6).expect("case 6");
        let mut log = DisturbanceLog::of(rig.sim.as_ref());
        let mut said = Vec::new();
        for k in 0..8000 {
            let t = k as f64 * 1e-3;
            while let Some(text) = log.take_due(t, 0.5e-3) {
                said.push((t, text));
            }
        }
        let pushes: Vec<_> = said.iter().filter(|(_, s)| s.contains("pushed")).collect();
        assert!(pushes.len() >= 3, "{said:?}");
        assert!(pushes.iter().any(|(t, s)| (t - 3.0).abs() < 1e-9 && s.contains("cart 2")), "{said:?}");
        assert!(said.windows(2).all(|w| w[0].0 <= w[1].0));
        assert!(DisturbanceLog::of(None).take_due(1e9, 0.0).is_none(), "a bridge rig announces nothing");

        // Restarted at 8 s: the pushes come again 3 s, 5 s, … after it, each once.
        log.restart(8.0);
        let mut again = Vec::new();
        for k in 8000..16000 {
            let t = k as f64 * 1e-3;
            while let Some(text) = log.take_due(t, 0.5e-3) {
                again.push((t, text));
            }
        }
        assert_eq!(again.len(), pushes.len(), "{again:?}");
        assert!(again.iter().any(|(t, s)| (t - 11.0).abs() < 1e-9 && s.contains("cart 2")), "{again:?}");
    }
}
