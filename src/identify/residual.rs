//! The residuals of a recording against the nominal model its own session ran (spec §10):
//! per armed, unsaturated tick, r = ÿ − μ with ÿ from the smoothing differentiator and μ the
//! virtual input the force sent gives under the recorded model, averaged alike (spec §10.2).
//! What review's scatter draws against the Δ bounds in force (`tui::view::scatter`): how
//! much margin the session's bounds left, without identifying anything.

use std::path::Path;

use super::data::read_window;
use super::differentiator::SavitzkyGolay;
use super::error::IdentifyError;
use super::{HALF_WIDTH_S, estimates, usable_ticks};
use crate::record::RecordingIndex;
use crate::vocab::ParamRecord;

/// Per tick, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Residuals {
    /// Session time of each tick \[s\].
    pub t_s: Vec<f64>,
    /// μ \[m/s²\].
    pub mu: Vec<f64>,
    /// r = ÿ − μ \[m/s²\].
    pub r: Vec<f64>,
}

/// The residuals of the ticks of an open recording inside `window_s` (session time) under
/// the model its session recorded, decoding only the chunks that hold them; `params` are the
/// recording's parameter records (the input bounds in force come from every edit before).
pub fn window_residuals(
    index: &RecordingIndex<'_>,
    path: &Path,
    window_s: (f64, f64),
    params: &[ParamRecord],
) -> Result<Residuals, IdentifyError> {
    let (s, ticks) = read_window(index, path, window_s, params)?;
    let bad = |cause: &str| IdentifyError::Settings { path: path.to_path_buf(), cause: cause.to_string() };
    let model: serde_json::Value = serde_json::from_str(&s.session.model).map_err(|e| bad(&e.to_string()))?;
    let get =
        |key: &str| model.get(key).and_then(serde_json::Value::as_f64).ok_or_else(|| bad(&format!("no model.{key}")));
    let (mass, damping, stiffness) = (get("mass_kg")?, get("damping_n_s_per_m")?, get("stiffness_n_per_m")?);
    let sg = SavitzkyGolay::for_half_width_s(HALF_WIDTH_S, s.period_s);
    let u_acting = s.acting_force();
    let v_hat = super::velocities(&sg, &s.x_m);
    // Each tick's own time, on the series' grid (from the first recorded tick).
    let first = ticks.iter().map(|t| t.0).min().unwrap_or(0);
    let mut t_s = vec![f64::NAN; s.len()];
    for &(tick, at) in &ticks {
        if let Some(slot) = usize::try_from(tick - first).ok().and_then(|i| t_s.get_mut(i)) {
            *slot = at;
        }
    }
    let mut out = Residuals::default();
    for k in usable_ticks(&s, sg.half_width) {
        let Some(e) = estimates(&sg, &s.x_m, &v_hat, &u_acting, k) else { continue };
        let (r, mu) = e.residual(mass, damping, stiffness);
        out.t_s.push(t_s[k]);
        out.mu.push(mu);
        out.r.push(r);
    }
    Ok(out)
}
