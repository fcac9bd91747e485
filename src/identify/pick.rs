//! A point of the Pareto front chosen for the written profile (spec §10.4, "A choice on the
//! front"): by default the `Δ2` interval every mass the data support (`conservative`), or a
//! symmetric `[−X, X]` with the `Δ1max` that interval needs on the same data — named
//! (`--pick balanced|tight`) or given (`--delta2-max X`). What the robust rows pay for the
//! uncertainty at a virtual input `μ` is `Δ1max + Δ2max |μ|` (spec §4), so a pick is the front
//! point that makes that least at the `μ` it is named for:
//!
//! - `balanced`: at the input bound, `|μ| = u_max/m̃`: the stop row's guaranteed braking
//!   `(1 − Δ2max) u_max/m̃ − Δ1max` (spec §9.7) is then the largest the data allow;
//! - `tight`: at the 95th percentile of the recording's `|μ|`, what the controller typically
//!   asks: the smallest margin in ordinary motion.

use std::str::FromStr;

use super::bounds::ParetoPoint;
use super::data::Series;
use super::{ErrorTerms, ModelFit};

/// The largest `Δ2max` of a pick (the front's last point; `|Δ2| < 1`, spec §4).
pub const DELTA2_MAX_LIMIT: f64 = 0.95;

/// Which point of the front the written profile takes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Pick {
    /// The interval of every mass the data support (the default).
    #[default]
    Conservative,
    /// The front point with the most guaranteed braking at the input bound.
    Balanced,
    /// The front point with the least uncertainty at the recording's typical `|μ|`.
    Tight,
    /// A symmetric interval `[−X, X]` of the operator's (`--delta2-max X`).
    Delta2Max(f64),
}

/// A `--pick` name that is not one of the three.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown pick `{0}`: conservative, balanced or tight")]
pub struct UnknownPick(pub String);

impl FromStr for Pick {
    type Err = UnknownPick;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "conservative" => Ok(Pick::Conservative),
            "balanced" => Ok(Pick::Balanced),
            "tight" => Ok(Pick::Tight),
            other => Err(UnknownPick(other.to_string())),
        }
    }
}

impl Pick {
    /// The symmetric `Δ2max` the pick takes from `front` and why, or `None` for the data's own
    /// interval: `u_bound_mu` is `u_max/m̃`, `typical_mu` the 95th percentile of `|μ|` \[m/s²\].
    pub fn delta2_max(self, front: &[ParetoPoint], u_bound_mu: f64, typical_mu: f64) -> Option<(f64, String)> {
        let least_at = |mu: f64| {
            front
                .iter()
                .min_by(|a, b| (a.delta1_max + a.delta2_max * mu).total_cmp(&(b.delta1_max + b.delta2_max * mu)))
                .map(|p| p.delta2_max)
        };
        match self {
            Pick::Conservative => None,
            Pick::Balanced => least_at(u_bound_mu).map(|x| {
                (x, format!("balanced: the front point with the most guaranteed braking at the input bound (|μ| = u_max/m̃ = {u_bound_mu:.2} m/s²)"))
            }),
            Pick::Tight => least_at(typical_mu).map(|x| {
                (x, format!("tight: the front point with the least uncertainty at the recording's typical |μ| (95th percentile {typical_mu:.2} m/s²)"))
            }),
            Pick::Delta2Max(x) => Some((x, format!("--delta2-max {x}"))),
        }
    }
}

/// The symmetric Δ2max `pick` takes from the front ([`Pick::delta2_max`]), with why; `None` for the
/// data's own interval. `|μ|` at the input bound is `u_max/m̃`, the typical one the 95th
/// percentile of the scored ticks'.
pub(super) fn for_series(
    pick: Pick,
    front: &[ParetoPoint],
    s: &Series,
    model: &ModelFit,
    terms: &ErrorTerms,
) -> Option<(f64, String)> {
    let mut mu: Vec<f64> = terms.residuals.iter().map(|r| r.mu_m_s2.abs()).collect();
    mu.sort_by(f64::total_cmp);
    let typical = mu.get(mu.len() * 95 / 100).copied().unwrap_or(0.0);
    pick.delta2_max(front, s.u_max_n.abs() / model.mass, typical)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_pick_is_the_front_point_least_at_its_mu() {
        // Δ1max falls by 0.2 per 0.05 of Δ2max, then flattens: 2.0, 1.8, 1.6, 1.55, 1.5.
        let front: Vec<ParetoPoint> = [(0.0, 2.0), (0.05, 1.8), (0.10, 1.6), (0.15, 1.55), (0.20, 1.5)]
            .iter()
            .map(|&(delta2_max, delta1_max)| ParetoPoint { delta2_max, delta1_max })
            .collect();
        // At |μ| = 2: 2.0, 1.9, 1.8, 1.85, 1.9 → 0.10. At |μ| = 0.5: the flat end, 0.20. At 10: 0.
        assert_eq!(Pick::Tight.delta2_max(&front, 10.0, 2.0).unwrap().0, 0.10);
        assert_eq!(Pick::Tight.delta2_max(&front, 10.0, 0.5).unwrap().0, 0.20);
        assert_eq!(Pick::Balanced.delta2_max(&front, 10.0, 0.5).unwrap().0, 0.0);
        assert_eq!(Pick::Conservative.delta2_max(&front, 10.0, 0.5), None);
        assert_eq!(Pick::Delta2Max(0.3).delta2_max(&front, 10.0, 0.5).unwrap().0, 0.3);
        assert_eq!("tight".parse::<Pick>(), Ok(Pick::Tight));
        assert!("loose".parse::<Pick>().unwrap_err().to_string().contains("conservative, balanced or tight"));
    }
}
