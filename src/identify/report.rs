//! The text report `cartlab identify` prints (the JSON is the [`Identification`] itself).

use super::{Identification, SEGMENT_S};

impl Identification {
    /// The report `cartlab identify` prints.
    pub fn text(&self) -> String {
        let (m, b, d) = (&self.model, &self.bounds, &self.details);
        let se = d.std_error;
        let mut s = format!(
            "recording      {} ({}, {:.0} Hz, command delay {} tick(s))\n\
             model          mass {:.4} ± {:.4} kg   damping {:.3} ± {:.3} N·s/m   Coulomb {:.3} ± {:.3} N   stiffness {:.2} ± {:.2} N/m\n\
             fit            {} moving ticks, condition number {:.1}, force residual RMS {:.3} N\n\
             bounds         Δ1max {:.3} m/s² ({})   Δ2 ∈ [{:.3}, {:.3}]   coverage {:.4} (asked {}; rank {} of {} held-out segments)\n\
             error terms    differentiator noise {:.4} m/s², estimator lag {:.4} m/s² (added); smoothing bias up to {:.4} m/s² (per tick)\n\
             check          {:.1} % of the fit's own {} segments inside the bounds\n\
             differentiator Savitzky–Golay quadratic, ±{} ticks; segments of {} ticks, {} fit / {} held out; {} samples\n\
             pareto         Δ2max → Δ1max (m/s²):",
            d.recording.display(),
            d.rig_name,
            1.0 / d.period_s,
            d.delay_ticks,
            m.mass_kg,
            se[0],
            m.damping_n_s_per_m,
            se[1],
            m.coulomb_n,
            se[2],
            m.stiffness_n_per_m,
            se[3],
            d.fit.rows,
            d.fit.condition,
            d.fit.residual_rms_n,
            b.delta1_max,
            if b.covers_every_segment {
                format!("covers every segment; the quantile alone {:.3}", b.quantile_delta1_max)
            } else {
                "the quantile asked".to_string()
            },
            b.delta2_min,
            b.delta2_max,
            b.coverage,
            d.coverage_asked,
            d.quantile.k,
            d.quantile.n,
            d.noise_term,
            d.estimator_term,
            d.max_bias,
            d.fit_segments_covered * 100.0,
            d.segments.0,
            d.half_width_ticks,
            (SEGMENT_S / d.period_s).round(),
            d.segments.0,
            d.segments.1,
            self.samples,
        );
        for p in &self.pareto {
            s += &format!(" {:.2}→{:.3}", p.delta2_max, p.delta1_max);
        }
        s.push('\n');
        if let Some(pick) = &d.pick {
            s += &format!("picked         {pick}\n");
        }
        for w in &self.warnings {
            s += &format!("warning        {w}\n");
        }
        s
    }
}
