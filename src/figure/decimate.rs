//! Min/max decimation per pixel column, for figures: a one-hour 1 kHz recording is 3.6 M
//! points and a figure ~1200 columns wide, so each column keeps only its smallest and its
//! largest value (in the order they occurred, at their own times) — every peak survives, an
//! x_max crossing of one tick included, and the backends draw ~2400 points instead of
//! millions.
//!
//! Why not `tui::decimation::Decimation`: that one is a cache kept between console frames over a
//! `VecDeque` of the console's `Point` (twelve fixed channels, a live grid that scrolls). A
//! figure is drawn once from plain slices, one quantity at a time, and needs none of the
//! cache's bookkeeping; the idea is the same, the code is this one stateless pass.

use std::ops::Range;

/// The columns of a figure's time axis: `columns` equal columns over `[t0, t1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Columns {
    /// Start of the time axis, the left edge of the first column \[s\].
    pub t0: f64,
    /// End of the time axis, the right edge of the last column \[s\].
    pub t1: f64,
    /// How many columns (usually one per pixel of the panel's width); 0 decimates to nothing.
    pub columns: usize,
}

impl Columns {
    /// The column holding `t` (clamped: `t1` itself is in the last column).
    fn of(&self, t: f64) -> usize {
        let w = (self.t1 - self.t0) / self.columns as f64;
        let c = ((t - self.t0) / w).floor();
        if c <= 0.0 { 0 } else { (c as usize).min(self.columns - 1) }
    }

    fn is_usable(&self) -> bool {
        self.columns > 0 && self.t0.is_finite() && self.t1.is_finite() && self.t1 > self.t0
    }
}

/// The index range of the time-ordered `t` with `t0 ≤ t ≤ t1`.
pub fn window(t: &[f64], t0: f64, t1: f64) -> Range<usize> {
    let lo = t.partition_point(|&x| x < t0);
    let hi = t.partition_point(|&x| x <= t1);
    lo..hi.max(lo)
}

/// `(t, v)` pairs of `t[range]`, `v[range]` decimated to at most two per column: the
/// column's minimum and maximum in the order they occurred. NaN values are skipped (a
/// quantity not recorded at that tick draws nothing). `t` is time-ordered.
pub fn min_max(t: &[f64], v: &[f64], range: Range<usize>, grid: &Columns) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    if !grid.is_usable() {
        return out;
    }
    let range = range.start.min(t.len()).min(v.len())..range.end.min(t.len()).min(v.len());
    out.reserve(2 * grid.columns.min(range.len()));
    // The current column's extremes as indices, so their own times can be drawn.
    let mut col = usize::MAX;
    let (mut lo, mut hi) = (usize::MAX, usize::MAX);
    let flush = |out: &mut Vec<(f64, f64)>, lo: usize, hi: usize| {
        if lo == usize::MAX {
            return;
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push((t[a], v[a]));
        if b != a {
            out.push((t[b], v[b]));
        }
    };
    for i in range {
        let x = v[i];
        if x.is_nan() {
            continue;
        }
        let c = grid.of(t[i]);
        if c != col {
            flush(&mut out, lo, hi);
            col = c;
            lo = i;
            hi = i;
            continue;
        }
        if x < v[lo] {
            lo = i;
        }
        if x > v[hi] {
            hi = i;
        }
    }
    flush(&mut out, lo, hi);
    out
}

/// Where `v` goes above `level(i)` inside `t[range]` — the ticks at which it was at or
/// below its level and then above — at most one per column (a cart resting on the boundary
/// crosses it at every tick; a mark per column already says so): `(t, v)` of each.
pub fn up_crossings(
    t: &[f64],
    v: &[f64],
    level: impl Fn(usize) -> f64,
    range: Range<usize>,
    grid: &Columns,
) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    if !grid.is_usable() {
        return out;
    }
    let end = range.end.min(t.len()).min(v.len());
    let mut last_col = usize::MAX;
    for i in (range.start + 1).max(1)..end {
        // NaN compares false: a missing value neither starts nor ends an excursion.
        if v[i - 1] <= level(i - 1) && v[i] > level(i) {
            let c = grid.of(t[i]);
            if c != last_col {
                out.push((t[i], v[i]));
                last_col = c;
            }
        }
    }
    out
}

/// Every column in which `v` lies above `level(i)` at some tick of `t[range]` (NaN levels
/// never count): `(t, level, highest v)` at the column's first such tick, so a figure can draw
/// the whole excursion, column by column, not only where it began.
pub fn above_columns(
    t: &[f64],
    v: &[f64],
    level: impl Fn(usize) -> f64,
    range: Range<usize>,
    grid: &Columns,
) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    if !grid.is_usable() {
        return out;
    }
    let end = range.end.min(t.len()).min(v.len());
    let mut last_col = usize::MAX;
    for i in range.start..end {
        let l = level(i);
        // NaN on either side is not above.
        if v[i].partial_cmp(&l) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        let c = grid.of(t[i]);
        match out.last_mut() {
            Some(last) if c == last_col => last.2 = last.2.max(v[i]),
            _ => {
                out.push((t[i], l, v[i]));
                last_col = c;
            }
        }
    }
    out
}

/// The time-ordered `points`, at most one per column (the first in each).
pub fn one_per_column(points: impl Iterator<Item = (f64, f64)>, grid: &Columns) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    if !grid.is_usable() {
        return out;
    }
    let mut last_col = usize::MAX;
    for (t, v) in points {
        let c = grid.of(t);
        if c != last_col {
            out.push((t, v));
            last_col = c;
        }
    }
    out
}

/// The runs of equal consecutive keys: `(key, index range)`, in order.
pub fn runs<K: PartialEq + Copy>(keys: &[K]) -> Vec<(K, Range<usize>)> {
    let mut out: Vec<(K, Range<usize>)> = Vec::new();
    for (i, &k) in keys.iter().enumerate() {
        match out.last_mut() {
            Some((last, r)) if *last == k => r.end = i + 1,
            _ => out.push((k, i..i + 1)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_tick_spike_survives_and_order_is_kept() {
        let t: Vec<f64> = (0..60_000).map(|i| i as f64 * 1e-3).collect();
        let v: Vec<f64> = (0..60_000).map(|i| if i == 31_337 { 2.0 } else { (i % 7) as f64 * 0.1 }).collect();
        let grid = Columns { t0: 0.0, t1: 60.0, columns: 150 };
        let d = min_max(&t, &v, 0..t.len(), &grid);
        assert!(d.len() <= 300);
        assert!(d.iter().any(|&(tt, x)| x == 2.0 && (tt - 31.337).abs() < 1e-9));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0), "time order");
    }

    #[test]
    fn every_column_above_the_level_is_kept_with_its_peak() {
        // 100 ticks over 10 columns; above the level from tick 25 to 64 (peak 3 at tick 40),
        // and a NaN level that must not count.
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let v: Vec<f64> =
            (0..100).map(|i| if (25..65).contains(&i) { 1.0 + f64::from(i == 40) * 2.0 } else { 0.0 }).collect();
        let grid = Columns { t0: 0.0, t1: 9.9, columns: 10 };
        let cols = above_columns(&t, &v, |i| if i == 70 { f64::NAN } else { 0.5 }, 0..100, &grid);
        let starts: Vec<f64> = cols.iter().map(|c| (c.0 * 10.0).round() / 10.0).collect();
        assert_eq!(starts, vec![2.5, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(cols[2].2, 3.0);
        assert!(cols.iter().all(|c| c.1 == 0.5 && c.2 >= 1.0));
    }

    #[test]
    fn nan_draws_nothing_and_runs_split_on_change() {
        let t = [0.0, 1.0, 2.0, 3.0];
        let v = [f64::NAN, 1.0, f64::NAN, 3.0];
        let d = min_max(&t, &v, 0..4, &Columns { t0: 0.0, t1: 3.0, columns: 3 });
        assert_eq!(d, vec![(1.0, 1.0), (3.0, 3.0)]);
        assert_eq!(runs(&[1, 1, 2, 2, 2, 1]), vec![(1, 0..2), (2, 2..5), (1, 5..6)]);
        assert_eq!(window(&t, 0.5, 2.0), 1..3);
        let up = up_crossings(&t, &[0.0, 2.0, 0.0, 3.0], |_| 1.0, 0..4, &Columns { t0: 0.0, t1: 3.0, columns: 3 });
        assert_eq!(up, vec![(1.0, 2.0), (3.0, 3.0)]);
    }
}
