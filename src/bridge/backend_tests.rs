//! Tests of the console's bridge backend (`backend.rs`) on scripted links and a manual
//! clock: Hello matching and revocation, sequence classes, late samples, the failsafe
//! negotiation, status-bit alarms and braking, clock faults, the round trip.

use std::collections::VecDeque;

use super::*;
use crate::bridge::protocol::{CodecError, CommandMsg, DecoderStats, ErrorMsg, PongMsg, SampleMsg};
use crate::bridge::transport::Received;
use crate::clock::ManualClock;

/// A transport that plays a script: each `recv` returns the next item (`Err` = the link
/// failing), then nothing.
struct Scripted {
    items: VecDeque<Result<Received, ()>>,
    up: bool,
    sent: std::sync::Arc<std::sync::Mutex<Vec<Message>>>,
}

impl Transport for Scripted {
    fn recv(&mut self, _deadline: Instant) -> Result<Received, TransportError> {
        match self.items.pop_front() {
            Some(Ok(r)) => {
                self.up = true;
                Ok(r)
            }
            Some(Err(())) => {
                self.up = false;
                Err(TransportError::Down("scripted".into()))
            }
            None => Ok(None),
        }
    }
    fn send_bytes(&mut self, _bytes: &[u8]) -> Result<(), TransportError> {
        Ok(())
    }
    fn send(&mut self, msg: &Message) -> Result<(), TransportError> {
        self.sent.lock().map_err(|_| TransportError::Down("poisoned".into()))?.push(*msg);
        Ok(())
    }
    fn decoder_stats(&self) -> DecoderStats {
        DecoderStats::default()
    }
    fn is_up(&self) -> bool {
        self.up
    }
    fn describe(&self) -> String {
        "scripted".into()
    }
}

const EXPECT: BridgeExpectations = BridgeExpectations {
    channels: 1,
    dac_bits: 16,
    sample_rate_hz: 1000,
    watchdog_periods: 3,
    m_per_count: 1e-5,
    failsafe: None,
    failsafe_required: true,
};

fn hello(channels: u8) -> Result<Received, ()> {
    Ok(Some(Ok(Message::Hello(HelloMsg {
        bridge_id: 7,
        sample_rate_hz: 1000,
        channels,
        dac_bits: 16,
        watchdog_us: 3000,
    }))))
}

fn sample(seq: u32) -> Result<Received, ()> {
    Ok(Some(Ok(Message::Sample(SampleMsg {
        seq,
        t_us: u64::from(seq) * 1000,
        status: 0,
        channels: 1,
        counts: [seq as i32, 0, 0],
    }))))
}

/// The backend on a manual clock: its logic is tested without the host's timing.
fn backend_on(items: Vec<Result<Received, ()>>, clock: &ManualClock) -> BridgeBackend {
    let link = Scripted { items: items.into(), up: true, sent: Default::default() };
    BridgeBackend::with_clock(Box::new(link), EXPECT, Box::new(clock.clone()))
}

fn backend(items: Vec<Result<Received, ()>>) -> BridgeBackend {
    backend_on(items, &ManualClock::default())
}

/// Every sample `recv` hands the engine, until the script runs dry (the deadline is far
/// enough for a script; a real link would wait for it).
fn samples(b: &mut BridgeBackend) -> Vec<u32> {
    let mut out = Vec::new();
    for _ in 0..64 {
        match b.recv(Instant::now() + Duration::from_secs(5)) {
            Ok(Some(s)) => out.push(s.seq),
            Ok(None) => break,
            Err(_) => {}
        }
    }
    out
}

fn events(b: &mut BridgeBackend) -> Vec<(EventKind, String)> {
    std::iter::from_fn(|| b.take_event()).map(|n| (n.kind, n.message)).collect()
}

#[test]
fn samples_count_only_after_a_matching_hello_and_stale_ones_are_dropped() {
    let mut b = backend(vec![sample(1), hello(1), sample(5), sample(6), sample(6), sample(4), sample(9)]);
    assert_eq!(samples(&mut b), vec![5, 6, 9]);
    let h = b.link_health();
    assert_eq!(
        (h.samples_before_hello, h.duplicate_samples, h.stale_samples, h.missed_samples, h.samples),
        (1, 1, 1, 2, 3)
    );
    let ev = events(&mut b);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert!(ev[0].1.contains("1000 Hz, 1 channel(s), 16-bit DAC"), "{ev:?}");
}

#[test]
fn a_bridge_restarted_with_the_same_hello_is_followed_but_repeats_do_not_hide_gaps() {
    // Running at 100.., a repeated Hello, a gap (103 lost); then a restart from 0 with the
    // same Hello: accepted at once rather than dropped as 2^32 − 104 behind.
    let script = vec![hello(1), sample(100), sample(101), sample(102), hello(1), sample(104), hello(1), sample(0)];
    let mut b = backend(script.into_iter().chain([sample(1), sample(1)]).collect());
    assert_eq!(samples(&mut b), vec![100, 101, 102, 104, 0, 1]);
    let h = b.link_health();
    assert_eq!(
        (h.missed_samples, h.duplicate_samples, h.stale_samples),
        (1, 1, 0),
        "the gap across a repeated Hello, the duplicate 1"
    );
}

#[test]
fn a_sample_more_than_one_and_a_half_periods_after_the_last_is_late() {
    // On the manual clock: 1.0 and 1.5 periods are on time, 1.6 is late (rigs/README.md).
    let clock = ManualClock::default();
    let mut b = backend_on(vec![hello(1), sample(1), sample(2), sample(3), sample(4)], &clock);
    let far = |c: &ManualClock| c.now() + Duration::from_secs(5);
    assert_eq!(b.recv(far(&clock)).ok().flatten().map(|s| s.seq), Some(1));
    for (gap_us, seq) in [(1000, 2), (1500, 3), (1600, 4)] {
        clock.advance(Duration::from_micros(gap_us));
        assert_eq!(b.recv(far(&clock)).ok().flatten().map(|s| s.seq), Some(seq));
    }
    assert_eq!(b.link_health().late_samples, 1);
}

#[test]
fn a_flood_of_bad_frames_does_not_hold_recv_past_its_deadline() {
    let bad = || Ok(Some(Err(CodecError::Crc { received: 1, computed: 2 })));
    let clock = ManualClock::default();
    let mut b = backend_on((0..1000).map(|_| bad()).collect(), &clock);
    // A deadline that is now on the backend's own clock.
    assert!(matches!(b.recv(clock.now()), Ok(None)));
    // One frame taken, not the thousand: the engine gets its turn at once.
    let mut rest = 0;
    while let Ok(Some(Err(_))) = b.link.recv(Instant::now()) {
        rest += 1;
    }
    assert_eq!(rest, 999);
}

#[test]
fn a_hello_that_does_not_match_the_rig_is_refused_with_its_reason_once() {
    let mut b = backend(vec![hello(2), sample(1), hello(2), sample(2)]);
    assert!(samples(&mut b).is_empty());
    let ev = events(&mut b);
    assert_eq!(ev.len(), 1, "logged once, not at every repeat: {ev:?}");
    assert!(ev[0].1.contains("2 encoder channels; the rig file has 1"), "{ev:?}");
    assert!(!b.link_health().hello);
}

#[test]
fn a_hello_of_another_version_names_both_versions() {
    let v2 = Ok(Some(Err(CodecError::Version { msg_type: msg_type::HELLO, got: 2 })));
    let mut b = backend(vec![v2, sample(1)]);
    assert!(samples(&mut b).is_empty());
    let ev = events(&mut b);
    assert!(ev.iter().any(|(_, m)| m == "Hello of protocol version 2; this console speaks version 1"), "{ev:?}");
}

#[test]
fn a_link_that_drops_is_reported_once_and_needs_a_new_hello_when_back() {
    let mut b = backend(vec![hello(1), sample(1), Err(()), Err(()), sample(2), hello(1), sample(3)]);
    assert_eq!(samples(&mut b), vec![1, 3], "sample 2 came before the new Hello");
    let kinds: Vec<EventKind> = events(&mut b).into_iter().map(|(k, _)| k).collect();
    assert_eq!(kinds, vec![EventKind::BridgeHello, EventKind::LinkDown, EventKind::LinkUp, EventKind::BridgeHello]);
    let h = b.link_health();
    assert_eq!(h.disconnects, 1);
}

#[test]
fn pongs_give_the_round_trip_and_each_command_echoes_its_sample() {
    let sent = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let script = vec![hello(1), sample(41)];
    let mut b = BridgeBackend::new(Box::new(Scripted { items: script.into(), up: true, sent: sent.clone() }), EXPECT);
    assert_eq!(samples(&mut b), vec![41]);
    std::thread::sleep(Duration::from_millis(2));
    let t = b.now_us();
    let pong = Message::Pong(PongMsg { nonce: 1, console_t_us: t - 1500, bridge_t_us: 0 });
    b.link = Box::new(Scripted { items: vec![Ok(Some(Ok(pong)))].into(), up: true, sent: sent.clone() });
    let _ = samples(&mut b);
    let h = b.link_health();
    assert_eq!(h.pongs, 1);
    assert!((1500.0..1700.0).contains(&h.rtt_p50_us), "rtt {}", h.rtt_p50_us);
    b.send(&Command { seq: 41, dac: -7, armed: true, brake: false }).expect("send");
    let sent = sent.lock().expect("lock");
    // A Ping went out first (the console pings as soon as it reads), then the Command.
    assert!(matches!(sent.first(), Some(Message::Ping(_))), "{sent:?}");
    assert_eq!(sent.last(), Some(&Message::Command(CommandMsg { seq: 41, dac: -7, armed: true, brake: false })));
}

fn sample_with(seq: u32, status: u8, channels: u8, count: i32) -> Result<Received, ()> {
    Ok(Some(Ok(Message::Sample(SampleMsg {
        seq,
        t_us: u64::from(seq) * 1000,
        status,
        channels,
        counts: [count, 0, 0],
    }))))
}

const FAILSAFE: FailsafeMsg =
    FailsafeMsg { brake_gain_q16: 224_000, brake_limit_dac: 29_789, v_stop_counts_per_s: 1133, brake_max_us: 500_000 };

fn with_failsafe(items: Vec<Result<Received, ()>>) -> (BridgeBackend, std::sync::Arc<std::sync::Mutex<Vec<Message>>>) {
    let sent = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let link = Scripted { items: items.into(), up: true, sent: sent.clone() };
    let expect = EXPECT.with_failsafe(Some(FAILSAFE));
    (BridgeBackend::with_clock(Box::new(link), expect, Box::new(ManualClock::default())), sent)
}

fn failsafes_sent(sent: &std::sync::Mutex<Vec<Message>>) -> usize {
    sent.lock().expect("lock").iter().filter(|m| matches!(m, Message::Failsafe(f) if *f == FAILSAFE)).count()
}

#[test]
fn the_failsafe_is_offered_at_each_hello_until_echoed_and_only_then_does_a_stop_brake() {
    let ack = Ok(Some(Ok(Message::FailsafeAck(FAILSAFE))));
    let (mut b, sent) = with_failsafe(vec![hello(1), sample(1), hello(1), sample(2)]);
    assert_eq!(samples(&mut b), vec![1, 2]);
    assert_eq!(failsafes_sent(&sent), 2, "one per Hello while unconfirmed");
    // Not confirmed: the brake flag is dropped (a 1.0 bridge would reject the Command).
    b.send(&Command::stop(2)).expect("send");
    assert_eq!(
        sent.lock().expect("lock").last(),
        Some(&Message::Command(CommandMsg { seq: 2, dac: 0, armed: false, brake: false }))
    );
    // The echo, then a Hello: confirmed, no more offers, and the stop brakes.
    b.link = Box::new(Scripted {
        items: vec![ack, hello(1), sample_with(3, status::FAILSAFE_READY, 1, 0)].into(),
        up: true,
        sent: sent.clone(),
    });
    assert_eq!(samples(&mut b), vec![3]);
    assert_eq!(failsafes_sent(&sent), 2);
    assert!(b.link_health().failsafe_ready);
    b.send(&Command::stop(3)).expect("send");
    assert_eq!(
        sent.lock().expect("lock").last(),
        Some(&Message::Command(CommandMsg { seq: 3, dac: 0, armed: false, brake: true }))
    );
    let ev = events(&mut b);
    assert!(ev.iter().any(|(k, m)| *k == EventKind::Failsafe && m.starts_with("failsafe braking confirmed")), "{ev:?}");
    // Bit 4 falls (the bridge restarted): offered again at once.
    b.link = Box::new(Scripted { items: vec![sample_with(4, 0, 1, 0)].into(), up: true, sent: sent.clone() });
    assert_eq!(samples(&mut b), vec![4]);
    assert_eq!(failsafes_sent(&sent), 3);
    assert!(!b.link_health().failsafe_ready);
}

#[test]
fn a_bridge_that_never_echoes_is_reported_once_as_without_failsafe() {
    let mut script = Vec::new();
    for seq in 0..6 {
        script.push(hello(1));
        script.push(sample(seq));
    }
    let (mut b, sent) = with_failsafe(script);
    assert_eq!(samples(&mut b).len(), 6);
    // Three offers per link-up, then no more: a 1.0 bridge is not asked at every Hello forever.
    assert_eq!(failsafes_sent(&sent), 3, "asked three times");
    let missing: Vec<_> = events(&mut b).into_iter().filter(|(k, _)| *k == EventKind::Failsafe).collect();
    assert_eq!(missing.len(), 1, "{missing:?}");
    assert!(missing[0].1.contains("a 1.0 bridge?"), "{missing:?}");
}

#[test]
fn a_bridge_that_refuses_the_failsafe_is_reported_as_refusing_and_not_asked_again() {
    let refusal = Ok(Some(Ok(Message::Error(ErrorMsg { code: error_code::FAILSAFE_REFUSED, detail: 6 }))));
    let (mut b, sent) = with_failsafe(vec![hello(1), refusal, sample(1), hello(1), sample(2), hello(1), sample(3)]);
    assert_eq!(samples(&mut b).len(), 3);
    assert_eq!(failsafes_sent(&sent), 1, "not asked again after a refusal");
    let ev: Vec<_> = events(&mut b).into_iter().filter(|(k, _)| *k == EventKind::Failsafe).map(|(_, m)| m).collect();
    assert!(ev.iter().any(|m| m.contains("refused the Failsafe (its field at offset 6)")), "{ev:?}");
    assert!(ev.iter().all(|m| !m.contains("1.0 bridge")), "a refusal is not a 1.0 bridge: {ev:?}");
}

#[test]
fn an_echo_that_differs_is_reported_field_by_field_not_as_a_debug_struct() {
    let other = FailsafeMsg { brake_gain_q16: 1, ..FAILSAFE };
    let (mut b, _) = with_failsafe(vec![hello(1), Ok(Some(Ok(Message::FailsafeAck(other)))), sample(1)]);
    samples(&mut b);
    let ev: Vec<_> = events(&mut b).into_iter().filter(|(k, _)| *k == EventKind::Failsafe).map(|(_, m)| m).collect();
    let m = ev.iter().find(|m| m.contains("echoed")).expect("reported");
    assert!(m.contains("gain 1 (Q16.16)") && m.contains("gain 224000") && !m.contains("FailsafeMsg"), "{m}");
}

#[test]
fn status_bits_rising_give_alarms_and_braking_gives_its_stop_distance() {
    let (w, l, a, br) = (status::WATCHDOG, status::LIMIT_SWITCH, status::AMP_FAULT, status::BRAKING);
    let watchdog_error = Ok(Some(Ok(Message::Error(ErrorMsg { code: error_code::WATCHDOG, detail: 5123 }))));
    let script = vec![
        hello(1),
        sample_with(1, 0, 1, 100),
        watchdog_error,
        sample_with(2, w | br, 1, 120),
        sample_with(3, w | br, 1, 150),
        sample_with(4, w, 1, 160),
        sample_with(5, w | l | a, 1, 160),
        sample_with(6, w | l | a, 1, 160),
    ];
    let mut idle = backend(script.clone());
    assert_eq!(samples(&mut idle).len(), 6);
    let idle_alarms: Vec<_> = events(&mut idle).into_iter().filter(|(k, _)| *k == EventKind::BridgeAlarm).collect();
    assert_eq!(idle_alarms.len(), 2, "a trip while not driving is no alarm, the faults are: {idle_alarms:?}");
    let mut b = backend(script);
    b.send(&Command { seq: 1, dac: 100, armed: true, brake: false }).expect("driving");
    assert_eq!(samples(&mut b).len(), 6);
    let ev: Vec<_> = events(&mut b).into_iter().filter(|(k, _)| *k != EventKind::BridgeHello).collect();
    let text: Vec<&str> = ev.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(
        text,
        vec![
            "bridge watchdog tripped (5123 µs without a command)",
            "bridge alarm: its watchdog tripped (5123 µs without a command)",
            "bridge braking: x1 = 1.20 mm at its first braking Sample, 1.00 mm at the one before",
            "bridge stopped the cart at x1 = 1.60 mm: stop distance at most 0.60 mm (at least 0.40 mm)",
            "bridge alarm: amplifier fault (status bit 0)",
            "bridge alarm: limit switch (status bit 1)",
        ],
        "each rise once, not at every Sample"
    );
    assert_eq!(ev.iter().filter(|(k, _)| *k == EventKind::BridgeAlarm).count(), 3);
}

#[test]
fn samples_of_another_channel_count_are_dropped_and_counted_and_a_short_bridge_watchdog_is_warned_of() {
    let mut b = backend(vec![hello(1), sample_with(1, 0, 2, 5), sample(2)]);
    assert_eq!(samples(&mut b), vec![2]);
    assert_eq!(b.link_health().wrong_channels, 1);
    let ev = events(&mut b);
    // 3000 µs at 1 kHz against N = 3: (3 + 2) periods = 5000 µs needed.
    assert!(ev[0].1.contains("shorter than the 5000 µs that 3 missing samples need"), "{ev:?}");
}

#[test]
fn a_later_hello_that_does_not_match_revokes_the_link() {
    let mut b = backend(vec![hello(1), sample(1), hello(2), sample(2), sample(3), hello(1), sample(4)]);
    assert_eq!(samples(&mut b), vec![1, 4]);
    assert_eq!(b.link_health().samples_before_hello, 2);
}

/// Finding: a bridge `t_us` going backwards or frozen was not flagged.
#[test]
fn a_bridge_clock_that_freezes_or_goes_back_is_an_alarm_once_per_episode() {
    let at = |seq: u32, t_us: u64| {
        Ok(Some(Ok(Message::Sample(SampleMsg { seq, t_us, status: 0, channels: 1, counts: [0; 3] }))))
    };
    let script = vec![hello(1), at(1, 1000), at(2, 2000), at(3, 2000), at(4, 1500), at(5, 3000), at(6, 2500)];
    let mut b = backend(script);
    assert_eq!(samples(&mut b), vec![1, 2, 3, 4, 5, 6], "used, with the nominal period");
    assert_eq!(b.link_health().clock_faults, 3);
    let alarms: Vec<String> =
        events(&mut b).into_iter().filter(|(k, _)| *k == EventKind::BridgeAlarm).map(|(_, m)| m).collect();
    assert_eq!(alarms.len(), 2, "one per episode: {alarms:?}");
    assert!(alarms[0].contains("t_us did not advance (sample 3, t_us 2000 after 2000)"), "{alarms:?}");
    assert!(alarms[1].contains("t_us went back 500 µs (sample 6"), "{alarms:?}");
}

/// Review finding: a bridge that restarted within the console's watchdog while armed was
/// driven on. Its Hello (a bridge says Hello only when not armed) after armed Samples, under
/// armed commands, is an alarm, which disarms.
#[test]
fn a_hello_from_a_bridge_that_was_armed_while_driving_is_an_alarm() {
    let armed = |seq: u32| sample_with(seq, status::ARMED, 1, 0);
    let mut b = backend(vec![hello(1), armed(1), armed(2), hello(1), sample(0)]);
    b.send(&Command { seq: 0, dac: 100, armed: true, brake: false }).expect("driving");
    assert_eq!(samples(&mut b), vec![1, 2, 0]);
    let alarms: Vec<String> =
        events(&mut b).into_iter().filter(|(k, _)| *k == EventKind::BridgeAlarm).map(|(_, m)| m).collect();
    assert_eq!(alarms.len(), 1, "{alarms:?}");
    assert!(alarms[0].contains("a Hello from bridge 0x00000007 while driving"), "{alarms:?}");
    // Not driving (disarmed): a Hello is only a Hello.
    let mut idle = backend(vec![hello(1), armed(1), hello(1), sample(0)]);
    assert_eq!(samples(&mut idle).len(), 2);
    assert!(events(&mut idle).iter().all(|(k, _)| *k != EventKind::BridgeAlarm));
}

/// Review finding: a confirmed failsafe survived a revoked link, so brake-flagged commands
/// went to whatever answered next (a 1.0 bridge rejects them, the session-end stop included).
#[test]
fn a_revoked_link_forgets_the_failsafe_and_the_stop_goes_without_the_brake_flag() {
    let ack = Ok(Some(Ok(Message::FailsafeAck(FAILSAFE))));
    let (mut b, sent) = with_failsafe(vec![hello(1), ack, sample_with(1, status::FAILSAFE_READY, 1, 0), hello(2)]);
    assert_eq!(samples(&mut b), vec![1]);
    assert!(!b.link_health().failsafe_ready, "revoked with the link");
    b.send(&Command::stop(1)).expect("send");
    let last = *sent.lock().expect("lock").last().expect("sent");
    assert_eq!(last, Message::Command(CommandMsg { seq: 1, dac: 0, armed: false, brake: false }));
}

/// Review finding: Samples dropped before the Hello, of the wrong channel count or stale kept
/// `recv` past its deadline, so a flood of them starved the engine's watchdog.
#[test]
fn a_flood_of_dropped_samples_does_not_hold_recv_past_its_deadline() {
    let clock = ManualClock::default();
    let mut b = backend_on((0..1000).map(sample).collect(), &clock);
    assert!(matches!(b.recv(clock.now()), Ok(None)), "returns at the deadline");
    assert_eq!(b.link_health().samples_before_hello, 1, "one Sample taken, not the thousand");
}

#[test]
fn a_short_restart_while_armed_clears_the_failsafe_sends_it_again_and_holds_back_the_brake_flag() {
    // The finding: after a restart under armed commands the console raised the alarm but kept
    // `failsafe_ready`, never sent the Failsafe again, and sent brake-flagged commands to a
    // bridge with no configuration.
    let ack = Ok(Some(Ok(Message::FailsafeAck(FAILSAFE))));
    let armed_status = status::FAILSAFE_READY | status::ARMED;
    let (mut b, sent) = with_failsafe(vec![hello(1), ack, sample_with(1, status::FAILSAFE_READY, 1, 0)]);
    assert_eq!(samples(&mut b), vec![1]);
    assert!(b.link_health().failsafe_ready);
    let offers = failsafes_sent(&sent);
    b.send(&Command { seq: 1, dac: 100, armed: true, brake: false }).expect("send");
    // Armed; then the bridge restarts with the same settings: its Hello, then Samples from 0
    // without bit 4.
    b.link = Box::new(Scripted {
        items: vec![sample_with(2, armed_status, 1, 0), hello(1), sample_with(0, 0, 1, 0), sample_with(1, 0, 1, 0)]
            .into(),
        up: true,
        sent: sent.clone(),
    });
    let got = samples(&mut b);
    assert!(got.ends_with(&[0, 1]), "{got:?}");
    assert!(!b.link_health().failsafe_ready, "not confirmed after the restart");
    assert!(failsafes_sent(&sent) > offers, "sent again");
    let ev = events(&mut b);
    assert!(ev.iter().any(|(k, m)| *k == EventKind::BridgeAlarm && m.contains("restarted")), "{ev:?}");
    assert!(ev.iter().any(|(k, m)| *k == EventKind::Failsafe && m.contains("not confirmed, sent again")), "{ev:?}");
    // Re-arming waits for the new echo (the rig requires the failsafe), and the stop after the
    // alarm goes without the brake flag: the bridge has nothing to brake with.
    assert!(b.arm_blocker().is_some_and(|why| why.contains("FailsafeAck")));
    b.send(&Command::stop(1)).expect("send");
    assert_eq!(
        sent.lock().expect("lock").last(),
        Some(&Message::Command(CommandMsg { seq: 1, dac: 0, armed: false, brake: false }))
    );
    // Its echo confirms it again.
    b.link = Box::new(Scripted {
        items: vec![Ok(Some(Ok(Message::FailsafeAck(FAILSAFE)))), sample_with(2, status::FAILSAFE_READY, 1, 0)].into(),
        up: true,
        sent: sent.clone(),
    });
    samples(&mut b);
    assert!(b.link_health().failsafe_ready);
    assert_eq!(b.arm_blocker(), None);
}

#[test]
fn a_repeated_hello_from_a_bridge_that_keeps_its_failsafe_changes_nothing() {
    // Unarmed bridges repeat their Hello once a second; one that still sets bit 4 keeps the
    // confirmation, and is not sent the Failsafe again.
    let ack = Ok(Some(Ok(Message::FailsafeAck(FAILSAFE))));
    let ready = status::FAILSAFE_READY;
    let (mut b, sent) =
        with_failsafe(vec![hello(1), ack, sample_with(1, ready, 1, 0), hello(1), sample_with(2, ready, 1, 0)]);
    assert_eq!(samples(&mut b), vec![1, 2]);
    assert!(b.link_health().failsafe_ready);
    assert_eq!(failsafes_sent(&sent), 1);
}
