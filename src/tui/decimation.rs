//! Min/max decimation per screen column: a 60 s × 1 kHz window is 60 000 samples, a plot is
//! ~150 columns wide; drawing two points per column (the column's min and max) keeps every
//! peak visible — an x_max crossing of one tick still shows — at a fraction of the cost.
//!
//! Reading the whole window every frame still costs more than the rest of the frame, so the
//! columns sit on a time [`Grid`] and [`Decimation`] keeps each column's min/max between
//! frames. Live, the grid is anchored at t = 0 and the window starts on a whole column, so a
//! column that is wholly in the past keeps its meaning as the window scrolls; per frame only
//! the columns whose points changed (normally just the newest) are read again.

use std::collections::VecDeque;

use crate::control::ControllerKind;

/// One plotted instant (SI). Defined here, with what reads it, so the plots depend on
/// nothing of the console's state; `app` re-exports it as the series it keeps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// Session time of the tick \[s\].
    pub t_s: f64,
    /// Cart 1's position \[m\]: the true one where the simulator gives it, else the estimate (review: NaN if neither).
    pub x1: f64,
    /// Cart 2's position \[m\] where there is a second cart (review: only where the simulator's truth was recorded).
    pub x2: Option<f64>,
    /// The barrier's limit x_max in force at this tick \[m\].
    pub x_max: f64,
    /// The set point x_d of cart 1 in force at this tick \[m\].
    pub x_d: f64,
    /// The QP's CLF slack δ at this tick (δ > 0: the CLF condition was relaxed).
    pub delta: f64,
    /// The force the sent DAC code stands for \[N\] (0 when the safety layer sent a zero command).
    pub u: f64,
    /// The lower input bound u_min in force \[N\].
    pub u_min: f64,
    /// The upper input bound u_max in force \[N\].
    pub u_max: f64,
    /// The CLF value V(η).
    pub v: f64,
    /// The barrier h = x_max − x1 \[m\].
    pub h: f64,
    /// The Theorem 1 monitor w(t) = ∫ max(δ, 0)/V dt: while it stays bounded, V's exponential bound survives.
    pub w: f64,
    /// The engine's tick number (from 0, one per sample answered).
    pub tick: u64,
    /// The controller whose QP solved this tick (`None`: not known).
    pub controller: Option<ControllerKind>,
    /// The controller drove this tick (safety state armed): crossings and the worst x1
    /// count only here (issue 26).
    pub armed: bool,
    /// `x1` is the true position (the simulator's), not the estimate.
    pub x1_true: bool,
    /// v1 \[m/s\]: the true velocity where known, else the estimate (NaN: not recorded).
    pub v1: f64,
    /// The QP's status and solve time at this tick (numbers pane, live and at the cursor).
    pub status: Option<crate::control::QpStatus>,
    /// Wall time of the QP solve \[µs\].
    pub solve_us: f64,
}

/// Decimated `(t, value)` pairs, two per non-empty column, in time order; and the value range.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decimated {
    /// The `(t, value)` pairs: t \[s\] at the column's centre, the value scaled to its display unit (cm for positions).
    pub points: Vec<(f64, f64)>,
    /// Smallest value drawn, scaled (+∞ when nothing is drawn).
    pub min: f64,
    /// Largest value drawn, scaled (−∞ when nothing is drawn).
    pub max: f64,
}

/// The index range of `series` with `t0 ≤ t ≤ t1` (the series is time-ordered).
pub fn window(series: &VecDeque<Point>, t0: f64, t1: f64) -> (usize, usize) {
    let lo = series.partition_point(|p| p.t_s < t0);
    let hi = series.partition_point(|p| p.t_s <= t1);
    (lo, hi.max(lo))
}

/// The plotted quantities of a [`Point`], in the order [`Plot::channels`] holds them.
pub const CHANNELS: usize = 12;

/// x1, x2, x_max, x_d, δ, u, u_min, u_max, V, h, w, and x1 where it exceeds x_max while
/// armed (the crossing marks: a disarmed cart past x_max is no verdict on the controller).
fn values(p: &Point) -> [f64; CHANNELS] {
    let crossing = if p.armed && p.x1 > p.x_max { p.x1 } else { f64::NAN };
    [p.x1, p.x2.unwrap_or(f64::NAN), p.x_max, p.x_d, p.delta, p.u, p.u_min, p.u_max, p.v, p.h, p.w, crossing]
}

/// The columns of a plot window. Column `k` (a global index) covers
/// `[origin + k·width, origin + (k+1)·width)`; the window is the `columns` columns from
/// `first`, and its last column ends at `t1` inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Where global column 0 starts \[s\]: t = 0 live, the window's start in review.
    pub origin: f64,
    /// Width of one column \[s\].
    pub width: f64,
    /// Global index of the window's first column.
    pub first: i64,
    /// Number of columns in the window.
    pub columns: usize,
    /// End of the window \[s\], inclusive (live: the edge after the column holding the newest tick).
    pub t1: f64,
}

impl Grid {
    /// The live window: the `columns` columns of `window_s / columns` up to the one holding
    /// `t_end` (the first `window_s` seconds are shown as `[0, window_s]`). Anchored at t = 0
    /// so that the same instant falls in the same column from frame to frame: the window's
    /// right edge leads `t_end` by less than one column.
    pub fn live(t_end: f64, window_s: f64, columns: usize) -> Self {
        let width = window_s / columns as f64;
        let mut grid = Self { origin: 0.0, width, first: 0, columns, t1: window_s };
        if !grid.is_usable() || !t_end.is_finite() {
            return grid;
        }
        // The column holding t_end, by the same edge arithmetic the decimation uses (the
        // division alone can land one column off at an edge).
        let mut k = (t_end / width).floor() as i64;
        if grid.edge(k + 1) <= t_end {
            k += 1;
        }
        if grid.edge(k) > t_end {
            k -= 1;
        }
        grid.first = (k + 1 - columns as i64).max(0);
        grid.t1 = grid.edge(grid.first + columns as i64);
        grid
    }

    /// A window of exactly `[t0, t0 + window_s]`, columns counted from `t0` (review).
    pub fn anchored(t0: f64, window_s: f64, columns: usize) -> Self {
        Self { origin: t0, width: window_s / columns as f64, first: 0, columns, t1: t0 + window_s }
    }

    /// Where global column `k` starts.
    pub fn edge(&self, k: i64) -> f64 {
        self.origin + k as f64 * self.width
    }

    /// Start of the window \[s\]: where its first column starts.
    pub fn t0(&self) -> f64 {
        self.edge(self.first)
    }

    /// Where the window's column `c` ends, and whether that end is inclusive (the last one).
    pub fn end(&self, c: usize) -> (f64, bool) {
        if c + 1 == self.columns { (self.t1, true) } else { (self.edge(self.first + c as i64 + 1), false) }
    }

    /// The time a column's min and max are drawn at.
    pub fn centre(&self, c: usize) -> f64 {
        self.origin + ((self.first + c as i64) as f64 + 0.5) * self.width
    }

    fn is_usable(&self) -> bool {
        self.columns > 0 && self.width > 0.0 && self.width.is_finite() && self.origin.is_finite()
    }
}

/// The decimated window: every channel, and the δ > 0 share's counts.
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    /// One decimated series per plotted quantity, in this order: x1, x2, x_max, x_d, δ, u, u_min, u_max, V, h, w,
    /// and the x_max crossings while armed.
    pub channels: [Decimated; CHANNELS],
    /// Points in the window, and how many of them have δ > 0.
    pub points: usize,
    /// Of those points, how many have δ > 0 (the CLF condition relaxed).
    pub positive: usize,
}

/// A point's identity: its time and tick.
fn ident(p: &Point) -> (u64, u64) {
    (p.t_s.to_bits(), p.tick)
}

/// One column's raw (unscaled) min and max per channel, and what it was read from.
#[derive(Debug, Clone, PartialEq)]
struct Column {
    lo: [f64; CHANNELS],
    hi: [f64; CHANNELS],
    points: usize,
    positive: usize,
    /// Identity of its last point.
    last: (u64, u64),
}

fn beyond(t: f64, end: f64, inclusive: bool) -> bool {
    if inclusive { t > end } else { t >= end }
}

impl Column {
    fn empty() -> Self {
        Self { lo: [f64::INFINITY; CHANNELS], hi: [f64::NEG_INFINITY; CHANNELS], points: 0, positive: 0, last: (0, 0) }
    }

    /// Reads the column starting at `series[i]` (the first point at or after its start).
    fn read(series: &VecDeque<Point>, i: usize, end: f64, inclusive: bool) -> Self {
        let mut col = Self::empty();
        for p in series.range(i.min(series.len())..) {
            if beyond(p.t_s, end, inclusive) {
                break;
            }
            col.add(p);
        }
        col
    }

    fn add(&mut self, p: &Point) {
        self.last = ident(p);
        self.points += 1;
        self.positive += usize::from(p.delta > 0.0);
        // A comparison with NaN is false, so a missing x2 (NaN) leaves its column empty. (The
        // comparisons, unlike f64::min/max, compile to one instruction per channel, which
        // matters when a whole window is read: a new window length, a resize, review.)
        for (ch, v) in values(p).into_iter().enumerate() {
            self.lo[ch] = if v < self.lo[ch] { v } else { self.lo[ch] };
            self.hi[ch] = if v > self.hi[ch] { v } else { self.hi[ch] };
        }
    }

    /// Whether reading the column starting at `series[i]` (its first point) again would give
    /// this one. The series only grows at the back and loses points at the front, so the
    /// points of a time range are a contiguous run of its history, and a run is known by its
    /// last point and its length. `series[i..i + points]` is still the column's whole run if
    /// its last point is inside the column and the point after it is beyond — which also
    /// covers a column whose end moved (the window's last column ends at `t1`, inclusive)
    /// without passing a point.
    fn still_holds(&self, series: &VecDeque<Point>, i: usize, end: f64, inclusive: bool) -> bool {
        let next_is_beyond = series.get(i + self.points).is_none_or(|p| beyond(p.t_s, end, inclusive));
        if self.points == 0 {
            return next_is_beyond;
        }
        match series.get(i + self.points - 1) {
            Some(b) => ident(b) == self.last && !beyond(b.t_s, end, inclusive) && next_is_beyond,
            None => false,
        }
    }
}

/// The per-column min/max of the last drawn window, kept between frames. It checks every
/// column against the series before reusing it, so nothing that changes the series, the
/// window or the size has to invalidate it: a different column width or anchor (window
/// length, terminal size, review's moving cursor) simply starts it afresh.
#[derive(Clone, Default)]
pub struct Decimation {
    origin: u64,
    width: u64,
    /// Global index of `columns[0]`.
    first: i64,
    columns: VecDeque<Column>,
    /// Columns read from the series by the last [`Decimation::decimate`] (the rest were reused).
    reread: usize,
}

impl std::fmt::Debug for Decimation {
    // The columns' numbers would bury the App's Debug output.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decimation")
            .field("first", &self.first)
            .field("columns", &self.columns.len())
            .field("reread", &self.reread)
            .finish()
    }
}

impl Decimation {
    /// Decimates `grid`'s window of `series` (time-ordered), reusing the columns that have not
    /// changed since the last call. `scale[i]` multiplies channel `i` (cm on screen for
    /// positions). The result is what a fresh `Decimation` would return.
    pub fn decimate(&mut self, series: &VecDeque<Point>, grid: &Grid, scale: [f64; CHANNELS]) -> Plot {
        self.update(series, grid);
        self.plot(grid, scale)
    }

    fn update(&mut self, series: &VecDeque<Point>, grid: &Grid) {
        self.reread = 0;
        if !grid.is_usable() {
            self.columns.clear();
            return;
        }
        let key = (grid.origin.to_bits(), grid.width.to_bits());
        // Another grid's columns are other time ranges (a new window length or terminal
        // width, review's moving cursor), and only a replaced series moves the window back:
        // nothing to keep. Not needed for correctness — `still_holds` compares points, not
        // positions — but it spares checks that would fail.
        if key != (self.origin, self.width) || grid.first < self.first {
            self.columns.clear();
            (self.origin, self.width) = key;
        }
        // The columns that scrolled out on the left.
        let gone = usize::try_from(grid.first - self.first).unwrap_or(usize::MAX).min(self.columns.len());
        self.columns.drain(..gone);
        self.first = grid.first;
        self.columns.truncate(grid.columns);
        let mut i = series.partition_point(|p| p.t_s < grid.t0());
        for c in 0..grid.columns {
            let (end, inclusive) = grid.end(c);
            match self.columns.get(c) {
                Some(col) if col.still_holds(series, i, end, inclusive) => i += col.points,
                _ => {
                    let col = Column::read(series, i, end, inclusive);
                    i += col.points;
                    self.reread += 1;
                    match self.columns.get_mut(c) {
                        Some(slot) => *slot = col,
                        None => self.columns.push_back(col),
                    }
                }
            }
        }
    }

    fn plot(&self, grid: &Grid, scale: [f64; CHANNELS]) -> Plot {
        let mut out = Plot {
            channels: std::array::from_fn(|_| Decimated {
                points: Vec::with_capacity(2 * self.columns.len()),
                min: f64::INFINITY,
                max: f64::NEG_INFINITY,
            }),
            points: 0,
            positive: 0,
        };
        for (c, col) in self.columns.iter().enumerate() {
            out.points += col.points;
            out.positive += col.positive;
            let t = grid.centre(c);
            for (ch, d) in out.channels.iter_mut().enumerate() {
                if col.lo[ch] <= col.hi[ch] {
                    let (a, b) = (col.lo[ch] * scale[ch], col.hi[ch] * scale[ch]);
                    let (a, b) = if a <= b { (a, b) } else { (b, a) };
                    d.points.push((t, a));
                    if b > a {
                        d.points.push((t, b));
                    }
                    d.min = d.min.min(a);
                    d.max = d.max.max(b);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(n: usize, f: impl Fn(usize) -> f64) -> VecDeque<Point> {
        (0..n)
            .map(|i| Point {
                t_s: i as f64 * 1e-3,
                x1: f(i),
                x_max: 0.01,
                tick: i as u64,
                armed: true,
                ..Point::default()
            })
            .collect()
    }

    #[test]
    fn one_tick_spike_survives_decimation() {
        let s = series(60_000, |i| if i == 31_337 { 0.02 } else { 0.005 });
        let d = Decimation::default().decimate(&s, &Grid::anchored(0.0, 60.0, 150), [1.0; CHANNELS]);
        assert_eq!(d.channels[0].max, 0.02);
        assert!(d.channels[0].points.len() <= 300);
        let crossings = &d.channels[CHANNELS - 1].points;
        assert_eq!(crossings.len(), 1, "one column holds the one crossing tick");
        assert!((crossings[0].0 - 31.337).abs() < 60.0 / 150.0);
        assert!(d.channels[1].points.is_empty(), "no x2 in this series: its NaNs draw nothing");
        assert_eq!(d.points, 60_000);
        // The same spike while disarmed is drawn, but not marked as a crossing.
        let disarmed: VecDeque<Point> = s.iter().map(|p| Point { armed: false, ..*p }).collect();
        let d = Decimation::default().decimate(&disarmed, &Grid::anchored(0.0, 60.0, 150), [1.0; CHANNELS]);
        assert_eq!(d.channels[0].max, 0.02);
        assert!(d.channels[CHANNELS - 1].points.is_empty());
    }

    #[test]
    fn window_selects_the_time_range() {
        let s = series(10_000, |i| i as f64);
        let (lo, hi) = window(&s, 2.0, 3.0);
        assert_eq!((lo, hi), (2000, 3001));
        let d = Decimation::default().decimate(&s, &Grid::anchored(2.0, 1.0, 10), [1.0; CHANNELS]);
        assert_eq!((d.channels[0].min, d.channels[0].max), (2000.0, 3000.0));
        assert_eq!(d.points, 1001, "the window's end is inclusive");
    }

    #[test]
    fn live_window_ends_on_the_column_holding_the_newest_point() {
        let g = Grid::live(12.3, 10.0, 40);
        assert_eq!(g.width, 0.25);
        assert_eq!((g.t0(), g.t1), (2.5, 12.5));
        // On an edge, the point opens the next column.
        assert_eq!(Grid::live(12.5, 10.0, 40).t1, 12.75);
        // The first window_s seconds.
        assert_eq!((Grid::live(3.0, 10.0, 40).t0(), Grid::live(3.0, 10.0, 40).t1), (0.0, 10.0));
    }

    /// Decimation by definition, independent of `Decimation`'s walk: every point is put in
    /// the column whose range holds it.
    fn by_definition(series: &VecDeque<Point>, grid: &Grid, scale: [f64; CHANNELS]) -> Plot {
        let columns = (0..grid.columns)
            .map(|c| {
                let start = grid.edge(grid.first + c as i64);
                let (end, inclusive) = grid.end(c);
                let mut col = Column::empty();
                for p in series.iter().filter(|p| p.t_s >= start && !beyond(p.t_s, end, inclusive)) {
                    col.add(p);
                }
                col
            })
            .collect();
        Decimation { columns, ..Decimation::default() }.plot(grid, scale)
    }

    /// The cache against a from-scratch decimation and against the definition, over a live
    /// session: points pushed a frame at a time (sometimes none: frozen), the oldest dropped
    /// (a buffer shorter than the window, so cached columns lose points at the front; later
    /// shorter than a column, so one column gains and loses points at once), the window
    /// length and the terminal width changed, a detour through review windows, and ticks
    /// that fall exactly on column edges and on the window's end. `w` is the tick number, so
    /// each column's w-range says exactly which points it holds.
    #[test]
    fn cached_decimation_equals_a_fresh_one() {
        // Ticks exact in binary, so they land exactly on the 0.25 s column edges.
        let dt = 1.0 / 256.0;
        let scale = [100.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0, -1.0, 100.0];
        let mut rng = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut s = VecDeque::new();
        let mut tick = 0_u64;
        let mut cache = Decimation::default();
        let mut steady_frames = 0;
        for frame in 0..400 {
            // 7.8 s of ticks under a 10 s window; then fewer than a column's 64.
            let capacity = if (300..340).contains(&frame) { 30 } else { 2_000 };
            let pushes = match frame % 17 {
                _ if (270..280).contains(&frame) => 0,
                0 => 0,
                5 => 400,
                _ => (next() % 40) as usize,
            };
            for _ in 0..pushes {
                let r = next();
                let x1 = ((r % 1000) as f64 - 500.0) * 1e-5;
                s.push_back(Point {
                    t_s: tick as f64 * dt,
                    x1,
                    x2: (r % 3 != 0).then_some(x1 * 0.5),
                    x_max: 0.004,
                    delta: if r % 5 == 0 { ((r >> 8) % 100) as f64 } else { 0.0 },
                    u: ((r >> 16) % 200) as f64 - 100.0,
                    v: ((r >> 24) & 0xff) as f64,
                    w: tick as f64,
                    tick,
                    ..Point::default()
                });
                tick += 1;
            }
            while s.len() > capacity {
                s.pop_front();
            }
            let (window_s, columns) = match frame {
                0..100 => (10.0, 40),
                100..150 => (20.0, 80), // same column width: the columns carry over
                150..200 => (15.0, 37),
                _ => (10.0, 40),
            };
            let t_end = s.back().map(|p| p.t_s).unwrap_or(0.0);
            let grid = if (250..270).contains(&frame) {
                // Review-like windows; every 4th one ends exactly on a tick.
                let t0 = t_end - 12.0 + (frame % 4) as f64 * 0.01;
                Grid::anchored(t0, 10.0, 40)
            } else if (270..280).contains(&frame) {
                // Review at a still cursor, the window widened every other frame to the same
                // column width: the old last column held the tick on its inclusive end, which
                // now belongs to the next column.
                let t0 = ((t_end - 6.0) * 256.0).floor() / 256.0;
                if frame % 2 == 0 { Grid::anchored(t0, 5.0, 20) } else { Grid::anchored(t0, 10.0, 40) }
            } else {
                Grid::live(t_end, window_s, columns)
            };
            let reused = cache.columns.len();
            let cached = cache.decimate(&s, &grid, scale);
            let fresh = Decimation::default().decimate(&s, &grid, scale);
            assert_eq!(cached, fresh, "frame {frame}: cached ≠ fresh");
            assert_eq!(cached, by_definition(&s, &grid, scale), "frame {frame}: ≠ the definition");
            if (1..100).contains(&frame) && frame % 17 != 5 && reused == grid.columns {
                // Fewer than 40 new ticks (< 0.16 s) and as many dropped: the newest column
                // and the oldest, each with its neighbour when the ticks straddle an edge.
                assert!(cache.reread <= 4, "frame {frame}: {} columns reread", cache.reread);
                steady_frames += 1;
            }
        }
        assert!(steady_frames > 50, "the steady state was exercised ({steady_frames} frames)");
    }
}
