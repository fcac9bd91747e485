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

/// Min/max of `value` per column over `[t0, t1]` split into `columns` columns.
pub fn decimate(
    series: &VecDeque<Point>,
    range: (usize, usize),
    t0: f64,
    t1: f64,
    columns: usize,
    value: impl Fn(&Point) -> Option<f64>,
) -> Decimated {
    let mut out = Decimated { points: Vec::with_capacity(2 * columns), min: f64::INFINITY, max: f64::NEG_INFINITY };
    if columns == 0 || t1 <= t0 {
        return out;
    }
    let width = (t1 - t0) / columns as f64;
    let mut col = usize::MAX;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let flush = |col: usize, lo: f64, hi: f64, out: &mut Decimated| {
        if col != usize::MAX && lo <= hi {
            let t = t0 + (col as f64 + 0.5) * width;
            out.points.push((t, lo));
            if hi > lo {
                out.points.push((t, hi));
            }
            out.min = out.min.min(lo);
            out.max = out.max.max(hi);
        }
    };
    for p in series.range(range.0..range.1) {
        let Some(v) = value(p).filter(|v| v.is_finite()) else { continue };
        let c = (((p.t_s - t0) / width) as usize).min(columns - 1);
        if c != col {
            flush(col, lo, hi, &mut out);
            col = c;
            lo = f64::INFINITY;
            hi = f64::NEG_INFINITY;
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    flush(col, lo, hi, &mut out);
    out
}

/// Columns where x1 exceeded x_max (for the red crossing marks): `(t, x1 max)` per column.
pub fn crossings(series: &VecDeque<Point>, range: (usize, usize), t0: f64, t1: f64, columns: usize) -> Vec<(f64, f64)> {
    let d = decimate(series, range, t0, t1, columns, |p| (p.x1 > p.x_max).then_some(p.x1));
    d.points
}

/// The plotted quantities of a [`Point`], in the order [`decimate_many`] returns them.
pub const CHANNELS: usize = 11;

/// One pass over the window for every plotted quantity at once (x1, x2, x_max, x_d, δ, u,
/// u_min, u_max, V, h, w): the full 60 s × 1 kHz window is read once per frame, not once per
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
        [p.x1, p.x2.unwrap_or(f64::NAN), p.x_max, p.x_d, p.delta, p.u, p.u_min, p.u_max, p.v, p.h, p.w]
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
    for p in series.range(range.0..range.1) {
        let c = (((p.t_s - t0) / width) as usize).min(columns - 1);
        if c != col {
            flush(col, &lo, &hi, &mut out);
            col = c;
            lo = [f64::INFINITY; CHANNELS];
            hi = [f64::NEG_INFINITY; CHANNELS];
        }
        let v = values(p);
        for i in 0..CHANNELS {
            if v[i].is_finite() {
                lo[i] = lo[i].min(v[i]);
                hi[i] = hi[i].max(v[i]);
            }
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
        let d = decimate(&s, r, 0.0, 60.0, 150, |p| Some(p.x1));
        assert_eq!(d.max, 0.02);
        assert!(d.points.len() <= 300);
        let c = crossings(&s, r, 0.0, 60.0, 150);
        assert_eq!(c.len(), 1);
        assert!((c[0].0 - 31.337).abs() < 60.0 / 150.0);
    }

    #[test]
    fn window_selects_the_time_range() {
        let s = series(10_000, |i| i as f64);
        let (lo, hi) = window(&s, 2.0, 3.0);
        assert_eq!((lo, hi), (2000, 3001));
        let d = decimate(&s, (lo, hi), 2.0, 3.0, 10, |p| Some(p.x1));
        assert_eq!((d.min, d.max), (2000.0, 3000.0));
    }
}
