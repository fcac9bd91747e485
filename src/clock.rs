//! Time for the loop and its backends: the real monotonic clock, or a clock tests advance by
//! hand. The engine, the bridge backend and its transports all take their time from a
//! [`Clock`], so logic tests run on a [`ManualClock`] and only real-time tests use wall time.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Monotonic time and waiting until a deadline.
pub trait Clock: Send {
    /// The clock's current instant: the host's monotonic time, or a test clock's origin plus its advances.
    fn now(&self) -> Instant;
    /// Returns at or after `deadline`.
    fn sleep_until(&self, deadline: Instant);
    /// The same clock, for another owner (a transport reopened by its link).
    fn clone_box(&self) -> Box<dyn Clock>;
}

/// The host's monotonic clock. Sleeps in the kernel until `SPIN_MARGIN` before the
/// deadline, then spins: kernel wake-ups are tens of µs late, a spin is not, and the margin
/// keeps the spinning to a few percent of a core at 1 kHz.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealClock;

const SPIN_MARGIN: Duration = Duration::from_micros(80);

impl Clock for RealClock {
    fn now(&self) -> Instant {
        Instant::now()
    }
    fn sleep_until(&self, deadline: Instant) {
        let now = Instant::now();
        if deadline > now + SPIN_MARGIN {
            std::thread::sleep(deadline - now - SPIN_MARGIN);
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
    }
    fn clone_box(&self) -> Box<dyn Clock> {
        Box::new(*self)
    }
}

/// A clock that only moves when told to (or, in `sleep_until`, jumps to the deadline).
#[derive(Debug, Clone)]
pub struct ManualClock {
    origin: Instant,
    offset_ns: Arc<AtomicU64>,
}

impl Default for ManualClock {
    fn default() -> Self {
        Self { origin: Instant::now(), offset_ns: Arc::new(AtomicU64::new(0)) }
    }
}

impl ManualClock {
    /// Moves this clock, and every clone sharing it, forward by `d` (a test's time passing).
    pub fn advance(&self, d: Duration) {
        self.offset_ns.fetch_add(d.as_nanos() as u64, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Instant {
        self.origin + Duration::from_nanos(self.offset_ns.load(Ordering::SeqCst))
    }
    fn sleep_until(&self, deadline: Instant) {
        let now = self.now();
        if deadline > now {
            self.advance(deadline - now);
        }
    }
    fn clone_box(&self) -> Box<dyn Clock> {
        Box::new(self.clone())
    }
}
