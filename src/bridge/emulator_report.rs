//! What an emulated bridge did and injected over a run (`cartlab emulate` prints it when it
//! stops; the link tests compare the console's counters with it).

use serde::Serialize;

/// What the emulator did and injected (printed by `cartlab emulate` when it stops).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EmulatorReport {
    /// Plant time run \[s\]: sampling instants served times the period.
    pub duration_s: f64,
    /// Sampling instants at which the encoders were latched, one Sample each, sent or not.
    pub samples_latched: u64,
    /// Sample frames written to the link (after drops).
    pub samples_sent: u64,
    /// Samples the `drop` fault kept from being sent.
    pub samples_dropped: u64,
    /// Samples with one byte changed by the `corrupt` fault.
    pub samples_corrupted: u64,
    /// Hellos, Pongs and Errors dropped or corrupted.
    pub other_dropped: u64,
    /// Frames other than Samples with one byte changed by the `corrupt` fault.
    pub other_corrupted: u64,
    /// Garbage after a frame, by the `garbage` fault: a run ended by a 0x00 (serial) or a datagram (UDP).
    pub garbage_runs: u64,
    /// Samples not sent because the link was cut.
    pub samples_while_disconnected: u64,
    /// Hellos queued (the `drop` fault may still drop some): while unarmed, once a second and after each Pong.
    pub hellos: u64,
    /// Pongs queued in answer to Pings (the `drop` fault may still drop some).
    pub pongs: u64,
    /// Commands applied: armed ones current and not older than the last applied, unarmed ones whatever their seq.
    pub commands_applied: u64,
    /// Commands dropped as not current (rigs/README.md, "Sequence numbers").
    pub commands_stale: u64,
    /// Frames from the console that did not decode, or were not for a bridge.
    pub bad_frames_received: u64,
    /// Trips of the bridge's watchdog (`watchdog_us` with no Command applied); a trip latches, so counts once.
    pub watchdog_trips: u64,
    /// Sampling instants the emulator was late for by more than a period (host preemption).
    pub overruns: u64,
    /// Sample written → its Command received \[µs\]: the loop's full round trip.
    pub rtt_p50_us: f64,
    /// 99th percentile of that round trip \[µs\].
    pub rtt_p99_us: f64,
    /// Longest round trip measured \[µs\].
    pub rtt_max_us: f64,
    /// Round trips measured: one per Sample sent whose first answering Command was applied within 16 Samples.
    pub rtt_count: u64,
    /// Link cuts injected (`Faults::disconnect_after_s`).
    pub disconnects: u64,
    /// Links restored after a cut (`Faults::reconnect_after_s`).
    pub reconnects: u64,
    /// Frames the line could not take at once (nobody reading the console's end).
    pub tx_dropped: u64,
    /// Plant time of the last watchdog trip \[s\].
    pub last_trip_s: Option<f64>,
    /// Protocol 1.1: the console's Failsafe is held.
    pub failsafe_configured: bool,
    /// Braking episodes (a trip or a brake Command with a Failsafe held).
    pub failsafe_trips: u64,
    /// Restarts injected (`Faults::restart_after_s`).
    pub restarts: u64,
    /// Unarmed Commands with the brake flag that came while no Failsafe was held: a console
    /// that sends them believes in braking the bridge cannot do.
    pub brake_flags_unconfigured: u64,
    /// True x1 at the last trip or brake Command that began braking or coasting \[m\].
    pub x1_at_trip_m: Option<f64>,
    /// True ẋ1 then \[m/s\].
    pub v1_at_trip_m_s: Option<f64>,
    /// The highest true x1 from then to the end \[m\].
    pub max_x1_after_trip_m: Option<f64>,
    /// |x1 when the cart first stopped (|ẋ1| below the stop speed) − x1 at the trip| \[m\];
    /// `None` if it was still moving at the end.
    pub stop_distance_m: Option<f64>,
}
