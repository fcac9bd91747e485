//! Min/max decimation per screen column: a 60 s × 1 kHz window is 60 000 samples, a plot is
//! ~150 columns wide; drawing two points per column (the column's min and max) keeps every
//! peak visible — an x_max crossing of one tick still shows — at a fraction of the cost.

use std::collections::VecDeque;

use super::app::Point;

/// Decimated `(t, value)` pairs, two per non-empty column, in time order; and the value range.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decimated {
    pub points: Vec<(f64, f64)>,
    pub min: f64,
    pub max: f64,
}

/// The index range of `series` with `t0 ≤ t ≤ t1` (the series is time-ordered).
pub fn window(series: &VecDeque<Point>, t0: f64, t1: f64) -> (usize, usize) {
    let lo = series.partition_point(|p| p.t_s < t0);
    let hi = series.partition_point(|p| p.t_s <= t1);
    (lo, hi.max(lo))
}

/// The plotted quantities of a [`Point`], in the order [`decimate_many`] returns them.
pub const CHANNELS: usize = 12;

/// One pass over the window for every plotted quantity at once (x1, x2, x_max, x_d, δ, u,
/// u_min, u_max, V, h, w, and x1 where it exceeds x_max — the crossing marks): the full 60 s × 1 kHz window is read once per frame, not once per
/// curve. `scale[i]` multiplies channel `i` (cm on screen for positions).
pub fn decimate_many(
    series: &VecDeque<Point>,
    range: (usize, usize),
    t0: f64,
    t1: f64,
    columns: usize,
    scale: [f64; CHANNELS],
) -> [Decimated; CHANNELS] {
    let mut out: [Decimated; CHANNELS] = std::array::from_fn(|_| Decimated {
        points: Vec::with_capacity(2 * columns),
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    });
    if columns == 0 || t1 <= t0 {
        return out;
    }
    let width = (t1 - t0) / columns as f64;
    let values = |p: &Point| -> [f64; CHANNELS] {
        let crossing = if p.x1 > p.x_max { p.x1 } else { f64::NAN };
        [p.x1, p.x2.unwrap_or(f64::NAN), p.x_max, p.x_d, p.delta, p.u, p.u_min, p.u_max, p.v, p.h, p.w, crossing]
    };
    let mut col = usize::MAX;
    let mut lo = [f64::INFINITY; CHANNELS];
    let mut hi = [f64::NEG_INFINITY; CHANNELS];
    let flush = |col: usize, lo: &[f64; CHANNELS], hi: &[f64; CHANNELS], out: &mut [Decimated; CHANNELS]| {
        if col == usize::MAX {
            return;
        }
        let t = t0 + (col as f64 + 0.5) * width;
        for i in 0..CHANNELS {
            if lo[i] <= hi[i] {
                let (a, b) = (lo[i] * scale[i], hi[i] * scale[i]);
                let (a, b) = if a <= b { (a, b) } else { (b, a) };
                out[i].points.push((t, a));
                if b > a {
                    out[i].points.push((t, b));
                }
                out[i].min = out[i].min.min(a);
                out[i].max = out[i].max.max(b);
            }
        }
    };
    let inv_width = 1.0 / width;
    // Points are time-ordered: a column ends where the next begins, so the column boundary is
    // tracked instead of divided out for every point.
    let mut next_edge = f64::NEG_INFINITY;
    for p in series.range(range.0..range.1) {
        if p.t_s >= next_edge {
            let c = (((p.t_s - t0) * inv_width) as usize).min(columns - 1);
            if c != col {
                flush(col, &lo, &hi, &mut out);
                col = c;
                lo = [f64::INFINITY; CHANNELS];
                hi = [f64::NEG_INFINITY; CHANNELS];
            }
            next_edge = if c + 1 >= columns { f64::INFINITY } else { t0 + (c + 1) as f64 * width };
        }
        let v = values(p);
        // f64::min/max ignore a NaN operand, so a missing x2 (NaN) leaves its column empty.
        for i in 0..CHANNELS {
            lo[i] = lo[i].min(v[i]);
            hi[i] = hi[i].max(v[i]);
        }
    }
    flush(col, &lo, &hi, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(n: usize, f: impl Fn(usize) -> f64) -> VecDeque<Point> {
        (0..n).map(|i| Point { t_s: i as f64 * 1e-3, x1: f(i), x_max: 0.01, ..Point::default() }).collect()
    }

    #[test]
    fn one_tick_spike_survives_decimation() {
        let s = series(60_000, |i| if i == 31_337 { 0.02 } else { 0.005 });
        let r = window(&s, 0.0, 60.0);
        let d = decimate_many(&s, r, 0.0, 60.0, 150, [1.0; CHANNELS]);
        assert_eq!(d[0].max, 0.02);
        assert!(d[0].points.len() <= 300);
        let crossings = &d[CHANNELS - 1].points;
        assert_eq!(crossings.len(), 1, "one column holds the one crossing tick");
        assert!((crossings[0].0 - 31.337).abs() < 60.0 / 150.0);
        assert!(d[1].points.is_empty(), "no x2 in this series: its NaNs draw nothing");
    }

    #[test]
    fn window_selects_the_time_range() {
        let s = series(10_000, |i| i as f64);
        let (lo, hi) = window(&s, 2.0, 3.0);
        assert_eq!((lo, hi), (2000, 3001));
        let d = decimate_many(&s, (lo, hi), 2.0, 3.0, 10, [1.0; CHANNELS]);
        assert_eq!((d[0].min, d[0].max), (2000.0, 3000.0));
    }
}
