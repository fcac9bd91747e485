//! The Δ bounds from residuals (spec §10.4): the score of a tick against an interval
//! `[Δ2min, Δ2max]`, the split-conformal quantile of per-segment scores, and the Pareto front
//! `Δ1max(Δ2max)` of the symmetric interval.

use serde::Serialize;

/// The smallest `|r − Δ2 μ|` over `Δ2 ∈ [d2_min, d2_max]`: the distance from `r` to the
/// segment between `d2_min μ` and `d2_max μ` (spec §10). For a symmetric interval it is
/// `max(0, |r| − Δ2max |μ|)`.
pub fn score(r: f64, mu: f64, d2_min: f64, d2_max: f64) -> f64 {
    let (a, b) = (d2_min * mu, d2_max * mu);
    let (lo, hi) = (a.min(b), a.max(b));
    (r - hi).max(lo - r).max(0.0)
}

/// A residual of one tick: `r = ẍ − μ`, `μ`, the smoothing bias added to its score, and the
/// segment it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// The residual `r = ẍ̂ − μ` \[m/s²\].
    pub r_m_s2: f64,
    /// The virtual input `μ` the averaged force gives under the nominal model \[m/s²\].
    pub mu_m_s2: f64,
    /// The smoothing bias added to this tick's score \[m/s²\] (spec §10.2).
    pub bias_m_s2: f64,
    /// Index of the segment the tick falls in: even ones fit the model, odd ones calibrate.
    pub segment: usize,
}

/// The per-segment scores (the largest tick score of each segment, bias included) of the
/// residuals whose segment `keep` accepts.
pub fn segment_scores(res: &[Residual], d2_min: f64, d2_max: f64, keep: impl Fn(usize) -> bool) -> Vec<f64> {
    scores_by_segment(res, d2_min, d2_max, keep).into_iter().map(|(_, s)| s).collect()
}

/// [`segment_scores`] with each score's segment index, in the residuals' order.
pub fn scores_by_segment(
    res: &[Residual],
    d2_min: f64,
    d2_max: f64,
    keep: impl Fn(usize) -> bool,
) -> Vec<(usize, f64)> {
    let mut out: Vec<(usize, f64)> = Vec::new();
    for r in res.iter().filter(|r| keep(r.segment)) {
        let s = score(r.r_m_s2, r.mu_m_s2, d2_min, d2_max) + r.bias_m_s2;
        match out.last_mut() {
            Some((seg, best)) if *seg == r.segment => *best = best.max(s),
            _ => out.push((r.segment, s)),
        }
    }
    out
}

/// Split conformal (spec §10): the `⌈(n + 1) C⌉`-th smallest of `n` calibration scores, a
/// bound that a new exchangeable segment respects with probability at least `k / (n + 1) ≥ C`
/// (`conformal_quantile` gives none when `n` is too small for `C`, `k > n`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantile {
    /// The `k`-th smallest calibration score: Δ1max before the error terms \[m/s²\].
    pub value: f64,
    /// The rank taken, `⌈(n + 1) C⌉`.
    pub k: usize,
    /// The number `n` of calibration scores.
    pub n: usize,
}

impl Quantile {
    /// The guaranteed coverage `k / (n + 1)`.
    pub fn coverage(&self) -> f64 {
        self.k as f64 / (self.n + 1) as f64
    }
}

/// The split-conformal quantile of `scores` for coverage `C`; `None` when there are none, or too few for `C`.
pub fn conformal_quantile(scores: &[f64], coverage: f64) -> Option<Quantile> {
    let n = scores.len();
    let k = ((n + 1) as f64 * coverage).ceil() as usize;
    if n == 0 || k > n || k == 0 {
        return None;
    }
    let mut sorted = scores.to_vec();
    sorted.sort_by(f64::total_cmp);
    Some(Quantile { value: sorted[k - 1], k, n })
}

/// The fewest calibration scores for which coverage `C` is attainable: `⌈C / (1 − C)⌉`.
pub fn calibration_needed(coverage: f64) -> usize {
    (coverage / (1.0 - coverage)).ceil() as usize
}

/// A point of the Pareto front of the symmetric interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ParetoPoint {
    /// Δ2max of the symmetric interval `[−Δ2max, Δ2max]` (dimensionless).
    pub delta2_max: f64,
    /// The Δ1max that interval needs at the coverage asked, error terms included \[m/s²\].
    pub delta1_max: f64,
}

/// `Δ1max(Δ2max)` on a grid of `Δ2max` from 0 to 0.95, each the conformal quantile of the
/// calibration segments' scores plus `extra` (the error terms), in m/s²; with `covering`, at
/// least the largest score of every segment (spec §10.4, as the written bound is chosen).
pub fn pareto(
    res: &[Residual],
    coverage: f64,
    extra: f64,
    calibration: impl Fn(usize) -> bool + Copy,
    covering: bool,
) -> Vec<ParetoPoint> {
    (0..=19)
        .filter_map(|i| {
            let d2 = 0.05 * i as f64;
            let q = conformal_quantile(&segment_scores(res, -d2, d2, calibration), coverage)?;
            let all =
                if covering { segment_scores(res, -d2, d2, |_| true).into_iter().fold(0.0, f64::max) } else { 0.0 };
            Some(ParetoPoint { delta2_max: d2, delta1_max: q.value.max(all) + extra })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::rng::Rng;

    #[test]
    fn score_is_the_distance_to_the_segment() {
        assert_eq!(score(1.0, 2.0, -0.1, 0.2), 0.6);
        assert_eq!(score(0.3, 2.0, -0.1, 0.2), 0.0);
        assert!((score(-0.5, 2.0, -0.1, 0.2) - 0.3).abs() < 1e-15);
        // μ < 0 flips the segment.
        assert!((score(-0.5, -2.0, -0.1, 0.2) - 0.1).abs() < 1e-15);
        // Symmetric: max(0, |r| − Δ2max |μ|).
        for (r, mu) in [(0.7, -1.5), (-2.0, 3.0), (0.1, 4.0)] {
            assert!((score(r, mu, -0.3, 0.3) - (f64::abs(r) - 0.3 * f64::abs(mu)).max(0.0)).abs() < 1e-15);
        }
    }

    #[test]
    fn pareto_front_is_non_increasing_and_covers_the_data() {
        let mut rng = Rng::seed_from_u64(3);
        let res: Vec<Residual> = (0..4000)
            .map(|k| {
                let mu = 10.0 * rng.symmetric_unit();
                Residual { r_m_s2: 0.2 * mu + 0.5 * rng.symmetric_unit(), mu_m_s2: mu, bias_m_s2: 0.0, segment: k / 20 }
            })
            .collect();
        let front = pareto(&res, 0.5, 0.0, |s| s % 2 == 1, false);
        for w in front.windows(2) {
            assert!(w[1].delta1_max <= w[0].delta1_max + 1e-15);
        }
        // At Δ2max = 0.2 (the true gain error) only the additive part remains: at most 0.5.
        let at = front.iter().find(|p| (p.delta2_max - 0.2).abs() < 1e-9).unwrap();
        assert!(at.delta1_max <= 0.5 && at.delta1_max > 0.4, "{at:?}");
        assert!(front[0].delta1_max > 2.0);
    }

    #[test]
    fn conformal_coverage_holds_on_fresh_segments_over_many_draws() {
        // Exchangeable segments of heavy-tailed residuals: the bound from 199 calibration
        // segments must hold for a fresh one with probability ≥ C, over many draws.
        let mut rng = Rng::seed_from_u64(11);
        for coverage in [0.9, 0.99] {
            let (draws, mut covered) = (4000, 0usize);
            let seg_max = |rng: &mut Rng| {
                (0..25).map(|_| (rng.standard_normal() * (1.0 + rng.exponential(1.0))).abs()).fold(0.0, f64::max)
            };
            for _ in 0..draws {
                let cal: Vec<f64> = (0..199).map(|_| seg_max(&mut rng)).collect();
                let q = conformal_quantile(&cal, coverage).unwrap();
                assert!(q.coverage() >= coverage);
                covered += usize::from(seg_max(&mut rng) <= q.value);
            }
            let empirical = covered as f64 / draws as f64;
            // The guarantee is ≥ C in expectation; allow three binomial standard errors below.
            let se = (coverage * (1.0 - coverage) / draws as f64).sqrt();
            assert!(empirical >= coverage - 3.0 * se, "C = {coverage}: {empirical}");
            // And split conformal is not grossly conservative: at most k/(n+1) + 1/(n+1) + 3 se.
            assert!(empirical <= coverage + 1.0 / 200.0 + 3.0 * se + 0.005, "C = {coverage}: {empirical}");
        }
    }

    #[test]
    fn coverage_needs_enough_segments() {
        assert_eq!(calibration_needed(0.99), 99);
        assert!(conformal_quantile(&[1.0; 98], 0.99).is_none());
        let q = conformal_quantile(&(0..99).map(f64::from).collect::<Vec<_>>(), 0.99).unwrap();
        assert_eq!((q.k, q.n, q.value), (99, 99, 98.0));
    }
}
