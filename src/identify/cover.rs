//! The written Δ1max against the data it came from (spec §10.4, "Covering"): by default it
//! covers the score of every segment, fitted and held out, so a profile is never written that
//! the data it came from already leaves; a quantile is the operator's explicit choice
//! (`--coverage C`), and then what it leaves out is said, segment by segment. Either way the
//! segments above the quantile are named by time and size, and when none of them was held
//! out (events such as pushes that only the fit's half saw, which split conformal cannot
//! see), the report says so.

use serde::Serialize;

use super::bounds::{Residual, scores_by_segment};

/// At most this many segments are named in a warning (all are in the JSON).
const NAMED: usize = 5;

/// A segment whose score lies above the quantile's Δ1max.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SegmentExcess {
    /// Session time the segment starts \[s\].
    pub t_start_s: f64,
    /// Session time it ends \[s\].
    pub t_end_s: f64,
    /// The Δ1max this segment needs: its score plus the error terms \[m/s²\].
    pub delta1_m_s2: f64,
    /// Whether it was a held-out (calibration) segment; otherwise it fitted the model.
    pub held_out: bool,
}

/// The bound chosen, and what the quantile alone would leave out.
#[derive(Debug, Clone, PartialEq)]
pub struct Cover {
    /// The Δ1max written \[m/s²\] (rounded up to 1e-3).
    pub delta1_max: f64,
    /// The quantile of the held-out segments plus the error terms, rounded up \[m/s²\].
    pub quantile_delta1_max: f64,
    /// The largest score of any segment plus the error terms, rounded up \[m/s²\].
    pub covering_delta1_max: f64,
    /// Whether the written bound covers every segment.
    pub covers_every_segment: bool,
    /// The segments above the quantile's bound, in time order.
    pub beyond_quantile: Vec<SegmentExcess>,
}

fn up(v: f64) -> f64 {
    (v * 1e3).ceil() / 1e3
}

/// Chooses Δ1max from the residuals against the written interval `d2` (spec §10.4): the
/// quantile's `quantile + extra`, or with `covering` at least every segment's score plus
/// `extra`. `span(g)` is segment `g`'s session time span; odd segments are held out.
pub fn choose(
    res: &[Residual],
    d2: (f64, f64),
    quantile: f64,
    extra: f64,
    covering: bool,
    span: impl Fn(usize) -> (f64, f64),
) -> Cover {
    let scores = scores_by_segment(res, d2.0, d2.1, |_| true);
    let quantile_delta1_max = up(quantile + extra);
    let covering_delta1_max = up(scores.iter().map(|&(_, s)| s).fold(quantile, f64::max) + extra);
    let beyond_quantile = scores
        .iter()
        .filter(|&&(_, s)| s + extra > quantile_delta1_max)
        .map(|&(g, s)| {
            let (t_start_s, t_end_s) = span(g);
            SegmentExcess { t_start_s, t_end_s, delta1_m_s2: s + extra, held_out: g % 2 == 1 }
        })
        .collect();
    let delta1_max = if covering { covering_delta1_max } else { quantile_delta1_max };
    Cover {
        delta1_max,
        quantile_delta1_max,
        covering_delta1_max,
        covers_every_segment: delta1_max >= covering_delta1_max,
        beyond_quantile,
    }
}

impl Cover {
    /// What the report and the written profile say when the quantile leaves segments out:
    /// which, and which bound was written (`coverage` is the quantile's `C`).
    pub fn warning(&self, coverage: f64) -> Option<String> {
        let n = self.beyond_quantile.len();
        if n == 0 {
            return None;
        }
        let mut named: Vec<String> = self
            .beyond_quantile
            .iter()
            .take(NAMED)
            .map(|e| {
                let half = if e.held_out { "held out" } else { "fitted" };
                format!("t = {:.2}–{:.2} s ({:.3} m/s², {half})", e.t_start_s, e.t_end_s, e.delta1_m_s2)
            })
            .collect();
        if n > NAMED {
            named.push(format!("and {} more", n - NAMED));
        }
        let events = if self.beyond_quantile.iter().all(|e| !e.held_out) {
            "; none of them was held out: events (pushes?) the held-out half does not contain, which a quantile cannot see"
        } else {
            ""
        };
        let segments = if n == 1 { "segment lies" } else { "segments lie" };
        Some(if self.covers_every_segment {
            format!(
                "Δ1max {:.3} m/s² covers every segment; the {coverage} quantile of the held-out ones gave {:.3} m/s², and {n} {segments} above it: {}{events}. `--coverage {coverage}` writes the quantile instead",
                self.delta1_max,
                self.quantile_delta1_max,
                named.join(", ")
            )
        } else {
            format!(
                "--coverage {coverage} writes Δ1max {:.3} m/s², and {n} {segments} of this very recording above it: {}{events}. Δ1max {:.3} m/s² would cover them (the default without --coverage)",
                self.delta1_max,
                named.join(", "),
                self.covering_delta1_max
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(segment: usize, r: f64) -> Residual {
        Residual { r_m_s2: r, mu_m_s2: 1.0, bias_m_s2: 0.0, segment }
    }

    #[test]
    fn the_covering_bound_is_the_largest_segment_and_the_quantile_names_what_it_leaves() {
        // Ten segments of residual 0.125, a push of 2.0 in fitted segment 4; Δ2 ∈ ±0.0625
        // takes 0.0625 off each score (μ = 1); numbers exact in binary.
        let mut res: Vec<Residual> = (0..10).map(|g| residual(g, 0.125)).collect();
        res[4] = residual(4, 2.0);
        let span = |g: usize| (g as f64 * 0.25, (g + 1) as f64 * 0.25);
        let c = choose(&res, (-0.0625, 0.0625), 0.0625, 0.0, true, span);
        assert_eq!((c.delta1_max, c.quantile_delta1_max, c.covering_delta1_max), (1.938, 0.063, 1.938));
        assert!(c.covers_every_segment);
        let push = SegmentExcess { t_start_s: 1.0, t_end_s: 1.25, delta1_m_s2: 1.9375, held_out: false };
        assert_eq!(c.beyond_quantile, vec![push]);
        let w = c.warning(0.99).unwrap();
        assert!(w.contains("t = 1.00–1.25 s (1.938 m/s², fitted)") && w.contains("none of them was held out"), "{w}");
        // The quantile asked for: written as asked, the push said.
        let q = choose(&res, (-0.0625, 0.0625), 0.0625, 0.0, false, span);
        assert_eq!(q.delta1_max, 0.063);
        assert!(!q.covers_every_segment);
        let w = q.warning(0.99).unwrap();
        assert!(
            w.starts_with("--coverage 0.99 writes Δ1max 0.063") && w.contains("1.938 m/s² would cover them"),
            "{w}"
        );
        // A held-out push is not called an event the held-out half lacks.
        res[5] = residual(5, 1.5);
        let w = choose(&res, (-0.0625, 0.0625), 0.0625, 0.0, true, span).warning(0.99).unwrap();
        assert!(!w.contains("none of them was held out") && w.contains("held out)"), "{w}");
        // Nothing above the quantile: nothing to say.
        let calm: Vec<Residual> = (0..10).map(|g| residual(g, 0.125)).collect();
        assert_eq!(choose(&calm, (-0.0625, 0.0625), 0.0625, 0.0, true, span).warning(0.99), None);
    }
}
