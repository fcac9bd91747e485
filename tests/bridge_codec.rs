//! The bridge wire codec (`cartlab::bridge`): round trips through the stream decoder and the
//! datagram decoder, resynchronisation, detection of every single corrupted byte, counters,
//! the sequence rules, and the exact bytes of the layouts documented in `rigs/README.md`.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use cartlab::backend;
use cartlab::bridge::protocol::cobs;
use cartlab::bridge::protocol::{
    CRC_LEN, CodecError, CommandMsg, DecoderStats, ErrorKind, ErrorMsg, FailsafeMsg, FrameDecoder, HelloMsg,
    MAX_FRAME_LEN, MAX_PAYLOAD_LEN, Message, PingMsg, PongMsg, SampleMsg, SeqClass, SeqTracker, command_is_current,
    crc32, decode_datagram, encode_frame, error_code, msg_type, status,
};
use proptest::prelude::*;
use proptest::sample::Index;

// ---- a per-thread allocation counter (proptest and the harness allocate on other threads) ----

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards the caller's arguments unchanged to the system allocator, whose
// contract the caller upholds; the bookkeeping beside it never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: forwarded unchanged; see the impl.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

// ---- helpers ---------------------------------------------------------------------------------

fn frame(msg: &Message) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut buf).expect("a valid message encodes");
    buf[..n].to_vec()
}

fn payload(msg: &Message) -> Vec<u8> {
    let mut buf = [0u8; MAX_PAYLOAD_LEN];
    let n = msg.encode(&mut buf).expect("a valid message encodes");
    buf[..n].to_vec()
}

/// COBS(data) ‖ 0x00, for hand-made frames.
fn cobs_frame(data: &[u8]) -> Vec<u8> {
    let mut buf = vec![0u8; cobs::max_encoded_len(data.len()) + 1];
    let n = cobs::encode(data, &mut buf).unwrap();
    buf.truncate(n);
    buf.push(0);
    buf
}

/// A frame around an arbitrary payload with its correct CRC (`crc_xor` = 0) or a wrong one.
fn frame_raw(payload: &[u8], crc_xor: u32) -> Vec<u8> {
    let mut data = payload.to_vec();
    data.extend_from_slice(&(crc32(payload) ^ crc_xor).to_le_bytes());
    cobs_frame(&data)
}

fn decode_stream(dec: &mut FrameDecoder, bytes: &[u8]) -> Vec<Result<Message, CodecError>> {
    let mut out = Vec::new();
    dec.push(bytes, |r| out.push(r));
    out
}

fn oks(results: &[Result<Message, CodecError>]) -> Vec<Message> {
    results.iter().filter_map(|r| r.ok()).collect()
}

fn sample(seq: u32, t_us: u64, status: u8, counts: &[i32]) -> Message {
    let mut c = [0; 3];
    c[..counts.len()].copy_from_slice(counts);
    Message::Sample(SampleMsg { seq, t_us, status, channels: counts.len() as u8, counts: c })
}

/// One message of each type and channel count, with extreme values.
fn fixed_messages() -> Vec<Message> {
    vec![
        Message::Hello(HelloMsg {
            bridge_id: 0xCA57,
            sample_rate_hz: 1000,
            channels: 2,
            dac_bits: 16,
            watchdog_us: 3000,
        }),
        Message::Hello(HelloMsg {
            bridge_id: u32::MAX,
            sample_rate_hz: u32::MAX,
            channels: 3,
            dac_bits: 32,
            watchdog_us: u32::MAX,
        }),
        sample(1000, 1_000_000, status::ARMED, &[2266, -1]),
        sample(0, 0, 0, &[0]),
        sample(u32::MAX, u64::MAX, 0x0F, &[i32::MIN, i32::MAX, -1]),
        Message::Command(CommandMsg { seq: 1000, dac: -1234, armed: true, brake: false }),
        Message::Command(CommandMsg { seq: 0, dac: 0, armed: false, brake: false }),
        Message::Command(CommandMsg { seq: 7, dac: 0, armed: false, brake: true }),
        Message::Ping(PingMsg { nonce: 7, console_t_us: 123_456_789 }),
        Message::Pong(PongMsg { nonce: 7, console_t_us: 123_456_789, bridge_t_us: u64::MAX }),
        Message::Error(ErrorMsg { code: error_code::STALE_COMMAND, detail: 999 }),
        Message::Failsafe(WORKED_FAILSAFE),
        Message::FailsafeAck(FailsafeMsg {
            brake_gain_q16: i32::MIN,
            brake_limit_dac: u32::MAX,
            v_stop_counts_per_s: 0,
            brake_max_us: 1,
        }),
    ]
}

/// The worked Failsafe of rigs/README.md: b = 385 N·s/m, 50 N, 5 mm/s, 0.5 s on the ECP-210
/// serial rig (16-bit DAC, ±10 V, 5.5 N/V, 226 628.9 counts/m).
const WORKED_FAILSAFE: FailsafeMsg =
    FailsafeMsg { brake_gain_q16: 66_330, brake_limit_dac: 29_789, v_stop_counts_per_s: 1133, brake_max_us: 500_000 };

// ---- strategies ------------------------------------------------------------------------------

fn arb_message() -> impl Strategy<Value = Message> {
    prop_oneof![
        (any::<u32>(), 1..=u32::MAX, 1u8..=3, 2u8..=32, 1..=u32::MAX).prop_map(
            |(bridge_id, sample_rate_hz, channels, dac_bits, watchdog_us)| {
                Message::Hello(HelloMsg { bridge_id, sample_rate_hz, channels, dac_bits, watchdog_us })
            }
        ),
        (any::<u32>(), any::<u64>(), 0u8..64, 1u8..=3, any::<[i32; 3]>()).prop_map(
            |(seq, t_us, status, channels, mut counts)| {
                counts[channels as usize..].fill(0);
                Message::Sample(SampleMsg { seq, t_us, status, channels, counts })
            }
        ),
        (any::<u32>(), any::<i32>(), any::<bool>(), any::<bool>()).prop_map(|(seq, dac, armed, brake)| {
            Message::Command(CommandMsg { seq, dac, armed, brake: brake && !armed })
        }),
        (any::<bool>(), any::<i32>(), any::<u32>(), any::<u32>(), any::<u32>()).prop_map(
            |(ack, gain, brake_limit_dac, v_stop_counts_per_s, brake_max_us)| {
                let f = FailsafeMsg { brake_gain_q16: gain, brake_limit_dac, v_stop_counts_per_s, brake_max_us };
                if ack { Message::FailsafeAck(f) } else { Message::Failsafe(f) }
            }
        ),
        (any::<u32>(), any::<u64>()).prop_map(|(nonce, console_t_us)| Message::Ping(PingMsg { nonce, console_t_us })),
        (any::<u32>(), any::<u64>(), any::<u64>()).prop_map(|(nonce, console_t_us, bridge_t_us)| {
            Message::Pong(PongMsg { nonce, console_t_us, bridge_t_us })
        }),
        (any::<u16>(), any::<u32>()).prop_map(|(code, detail)| Message::Error(ErrorMsg { code, detail })),
    ]
}

/// Byte streams that look like the wire: pieces of real frames, zeros, and noise.
fn arb_wire_stream() -> impl Strategy<Value = Vec<u8>> {
    let piece = prop_oneof![
        arb_message().prop_map(|m| frame(&m)),
        (arb_message(), any::<Index>(), any::<Index>()).prop_map(|(m, a, b)| {
            let f = frame(&m);
            let (a, b) = (a.index(f.len()), b.index(f.len()));
            f[a.min(b)..=a.max(b)].to_vec()
        }),
        prop::collection::vec(any::<u8>(), 0..40),
        Just(vec![0u8]),
    ];
    prop::collection::vec(piece, 0..30).prop_map(|v| v.concat())
}

/// A run injected into a stream, with the counter it must land in.
#[derive(Debug, Clone)]
enum Injected {
    Good(Message),
    BadCrc(Vec<u8>),
    Framing(Vec<u8>),
    Layout(Vec<u8>),
    Overlong(Vec<u8>),
    Empty(usize),
}

fn arb_injected() -> impl Strategy<Value = Injected> {
    prop_oneof![
        3 => arb_message().prop_map(Injected::Good),
        1 => (arb_message(), 1..=u32::MAX).prop_map(|(m, x)| Injected::BadCrc(frame_raw(&payload(&m), x))),
        // A code byte that runs past the end of the run.
        1 => prop::collection::vec(1u8..=255, 1..=32).prop_flat_map(|body| {
            let len = body.len();
            ((len as u8 + 1)..=255).prop_map(move |code| {
                let mut run = body.clone();
                run[0] = code;
                run.push(0);
                run
            })
        }).prop_map(Injected::Framing),
        // Too short to hold a CRC.
        1 => prop::collection::vec(any::<u8>(), 0..CRC_LEN).prop_map(|d| Injected::Framing(cobs_frame(&d))),
        // Intact frames around invalid payloads.
        1 => (arb_message(), 0usize..4, any::<u8>()).prop_map(|(m, how, x)| {
            let mut p = payload(&m);
            match how {
                0 => p[1] = if x == 1 { 2 } else { x },              // another version
                1 => p[0] = [0x00, 0x09, 0x42, 0xFF][x as usize % 4], // unknown type
                // one byte too long (a frame over MAX_FRAME_LEN would be overlong instead)
                2 if p.len() < MAX_PAYLOAD_LEN => p.push(x),
                _ => { p.pop(); }                                    // one byte too short
            }
            Injected::Layout(frame_raw(&p, 0))
        }),
        1 => prop::collection::vec(1u8..=255, MAX_FRAME_LEN..200).prop_map(|mut run| {
            run.push(0);
            Injected::Overlong(run)
        }),
        1 => (1usize..4).prop_map(Injected::Empty),
    ]
}

// ---- properties ------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn every_message_round_trips_through_the_stream_decoder(msgs in prop::collection::vec(arb_message(), 1..20)) {
        let mut stream = Vec::new();
        for m in &msgs {
            let f = frame(m);
            prop_assert_eq!(f.len(), m.frame_len());
            prop_assert!(f.len() <= MAX_FRAME_LEN);
            prop_assert_eq!(f.iter().position(|&b| b == 0), Some(f.len() - 1), "one 0x00, at the end");
            stream.extend_from_slice(&f);
        }
        let mut dec = FrameDecoder::new();
        let out = decode_stream(&mut dec, &stream);
        let expected: Vec<_> = msgs.iter().map(|m| Ok(*m)).collect();
        prop_assert_eq!(out, expected);
        prop_assert_eq!(*dec.stats(), DecoderStats { frames_ok: msgs.len() as u64, ..DecoderStats::default() });
        prop_assert_eq!(dec.pending(), 0);
    }

    #[test]
    fn every_message_round_trips_through_a_datagram_and_its_payload(m in arb_message()) {
        prop_assert_eq!(decode_datagram(&frame(&m)), Ok(m));
        let p = payload(&m);
        prop_assert_eq!(p.len(), m.payload_len());
        prop_assert_eq!(p[0], m.msg_type());
        prop_assert_eq!(p[1], 1);
        prop_assert_eq!(Message::decode(&p), Ok(m));
    }

    #[test]
    fn a_frame_split_across_many_pushes_decodes_the_same(
        msgs in prop::collection::vec(arb_message(), 1..8),
        cuts in prop::collection::vec(any::<Index>(), 0..60),
    ) {
        let stream: Vec<u8> = msgs.iter().flat_map(frame).collect();
        let mut whole = FrameDecoder::new();
        let expected = decode_stream(&mut whole, &stream);
        let mut at: Vec<usize> = cuts.iter().map(|c| c.index(stream.len() + 1)).collect();
        at.push(0);
        at.push(stream.len());
        at.sort_unstable();
        let mut pieces = FrameDecoder::new();
        let mut got = Vec::new();
        for w in at.windows(2) {
            pieces.push(&stream[w[0]..w[1]], |r| got.push(r));
        }
        prop_assert_eq!(&got, &expected);
        prop_assert_eq!(pieces.stats(), whole.stats());
        // and byte by byte with `feed`
        let mut bytewise = FrameDecoder::new();
        let fed: Vec<_> = stream.iter().filter_map(|&b| bytewise.feed(b)).collect();
        prop_assert_eq!(fed, expected);
    }

    #[test]
    fn random_bytes_never_panic_and_every_byte_is_accounted_for(
        bytes in prop_oneof![prop::collection::vec(any::<u8>(), 0..600), arb_wire_stream()],
    ) {
        let mut dec = FrameDecoder::new();
        let out = decode_stream(&mut dec, &bytes);
        let s = *dec.stats();
        prop_assert_eq!(s.frames_ok + s.errors(), out.len() as u64);
        let mut ok_bytes = 0u64;
        for r in &out {
            match r {
                Ok(m) => ok_bytes += (m.frame_len() - 1) as u64,
                Err(e) => prop_assert_ne!(e.kind(), ErrorKind::Buffer),
            }
        }
        let zeros = bytes.iter().filter(|&&b| b == 0).count() as u64;
        prop_assert_eq!(bytes.len() as u64, zeros + ok_bytes + s.bytes_discarded + dec.pending() as u64);
        // every message the decoder accepts is the canonical encoding of itself
        for m in oks(&out) {
            prop_assert_eq!(decode_datagram(&frame(&m)), Ok(m));
        }
        let _ = decode_datagram(&bytes);
        let _ = Message::decode(&bytes);
    }

    #[test]
    fn after_garbage_and_a_delimiter_the_next_frame_decodes(
        garbage in prop_oneof![prop::collection::vec(any::<u8>(), 0..300), arb_wire_stream()],
        m in arb_message(),
    ) {
        let mut dec = FrameDecoder::new();
        let _ = decode_stream(&mut dec, &garbage);
        let _ = decode_stream(&mut dec, &[0]);
        prop_assert_eq!(dec.pending(), 0);
        let before = *dec.stats();
        prop_assert_eq!(decode_stream(&mut dec, &frame(&m)), vec![Ok(m)]);
        prop_assert_eq!(dec.stats().frames_ok, before.frames_ok + 1);
    }

    #[test]
    fn any_single_corrupted_byte_is_detected(
        m1 in arb_message(), m2 in arb_message(), m3 in arb_message(),
        pos in any::<Index>(), xor in 1u8..=255,
    ) {
        check_corruption(&m1, &m2, &m3, pos.index(m1.frame_len()), xor)?;
    }

    #[test]
    fn counters_agree_with_injected_faults(plan in prop::collection::vec(arb_injected(), 1..40)) {
        let mut stream = Vec::new();
        let mut want = DecoderStats::default();
        let mut good = Vec::new();
        for item in &plan {
            match item {
                Injected::Good(m) => {
                    stream.extend(frame(m));
                    want.frames_ok += 1;
                    good.push(*m);
                }
                Injected::BadCrc(run) | Injected::Framing(run) | Injected::Layout(run) | Injected::Overlong(run) => {
                    stream.extend_from_slice(run);
                    want.bytes_discarded += run.len() as u64 - 1;
                    match item {
                        Injected::BadCrc(_) => want.crc_errors += 1,
                        Injected::Framing(_) => want.framing_errors += 1,
                        Injected::Layout(_) => want.decode_errors += 1,
                        _ => want.overlong += 1,
                    }
                }
                Injected::Empty(n) => stream.extend(std::iter::repeat_n(0, *n)),
            }
        }
        let mut dec = FrameDecoder::new();
        let out = decode_stream(&mut dec, &stream);
        prop_assert_eq!(*dec.stats(), want);
        prop_assert_eq!(oks(&out), good);
        for r in &out {
            if let Err(CodecError::Overlong { len }) = r {
                prop_assert!(*len >= MAX_FRAME_LEN);
            }
        }
    }

    #[test]
    fn accepted_payloads_and_cobs_frames_are_canonical(
        ty in 0u8..8, version in prop_oneof![Just(1u8), any::<u8>()],
        rest in prop::collection::vec(any::<u8>(), 0..30),
        body in prop::collection::vec(1u8..=255, 0..40),
    ) {
        // A payload the decoder accepts is exactly what the encoder makes of its message.
        let mut p = vec![ty, version];
        p.extend_from_slice(&rest);
        if let Ok(m) = Message::decode(&p) {
            prop_assert_eq!(payload(&m), p);
        }
        // A zero-free run that COBS-decodes is exactly the encoding of what it decodes to.
        let mut plain = vec![0u8; body.len()];
        if let Ok(n) = cobs::decode(&body, &mut plain) {
            let mut again = vec![0u8; cobs::max_encoded_len(n)];
            let k = cobs::encode(&plain[..n], &mut again).unwrap();
            if body.is_empty() {
                prop_assert_eq!(n, 0);
            } else {
                prop_assert_eq!(&again[..k], &body[..]);
            }
        }
    }

    #[test]
    fn seq_classes_follow_wrapping_distance(last in any::<u32>(), d in any::<u32>()) {
        let seq = last.wrapping_add(d);
        let want = match d {
            0 => SeqClass::Duplicate,
            1 => SeqClass::New,
            d if d < 1 << 31 => SeqClass::Gap(d - 1),
            _ => SeqClass::Stale,
        };
        prop_assert_eq!(SeqClass::of(last, seq), want);
        let mut t = SeqTracker::new();
        prop_assert_eq!(t.accept(last), SeqClass::New);
        prop_assert_eq!(t.accept(seq), want);
        prop_assert_eq!(t.last(), Some(if want.is_accepted() { seq } else { last }));
        prop_assert_eq!(command_is_current(seq, seq.wrapping_sub(d)), d <= 1);
    }
}

/// `m1`'s frame with byte `pos` XORed by `xor`, followed by intact frames of `m2` and `m3`:
/// the corrupted frame never decodes as a message, and the two after it decode (only `m3` if
/// the corruption hit `m1`'s delimiter and merged it with `m2`).
fn check_corruption(m1: &Message, m2: &Message, m3: &Message, pos: usize, xor: u8) -> Result<(), TestCaseError> {
    let mut f1 = frame(m1);
    let delimiter = pos == f1.len() - 1;
    f1[pos] ^= xor;
    let mut stream = f1.clone();
    stream.extend(frame(m2));
    stream.extend(frame(m3));
    let mut dec = FrameDecoder::new();
    let out = decode_stream(&mut dec, &stream);
    let want = if delimiter { vec![*m3] } else { vec![*m2, *m3] };
    prop_assert_eq!(oks(&out), want, "{:?} byte {} ^ {:02X}: {:?}", m1, pos, xor, out);
    prop_assert!(dec.stats().errors() >= 1);
    prop_assert!(out.iter().position(|r| r.is_ok()).unwrap() >= 1, "an error comes first");
    // as a datagram, the corrupted frame is rejected
    prop_assert!(decode_datagram(&f1).is_err());
    Ok(())
}

// ---- exhaustive and fixed cases --------------------------------------------------------------

#[test]
fn every_single_byte_corruption_of_fixed_frames_is_detected() {
    let after =
        [Message::Command(CommandMsg { seq: 5, dac: 77, armed: true, brake: false }), sample(6, 6000, 0, &[1, 2, 3])];
    let mut cases = 0;
    for m in fixed_messages() {
        for pos in 0..m.frame_len() {
            for xor in 1..=255u8 {
                check_corruption(&m, &after[0], &after[1], pos, xor).unwrap();
                cases += 1;
            }
        }
    }
    assert!(cases > 50_000, "{cases}");
}

/// The worked examples of `rigs/README.md`, byte by byte.
#[test]
fn wire_bytes_of_a_sample() {
    let m = sample(1000, 1_000_000, status::ARMED, &[2266, -1]);
    #[rustfmt::skip]
    let payload_bytes: [u8; 24] = [
        0x02, 0x01,                                     // type Sample, version 1
        0xE8, 0x03, 0x00, 0x00,                         // seq 1000
        0x40, 0x42, 0x0F, 0x00, 0x00, 0x00, 0x00, 0x00, // t_us 1 000 000
        0x08,                                           // status: armed
        0x02,                                           // 2 channels
        0xDA, 0x08, 0x00, 0x00,                         // counts[0] = 2266
        0xFF, 0xFF, 0xFF, 0xFF,                         // counts[1] = -1
    ];
    assert_eq!(payload(&m), payload_bytes);
    assert_eq!(crc32(&payload_bytes), 0xD45D_3698);
    #[rustfmt::skip]
    let wire: [u8; 30] = [
        0x05, 0x02, 0x01, 0xE8, 0x03,
        0x01,
        0x04, 0x40, 0x42, 0x0F,
        0x01, 0x01, 0x01, 0x01,
        0x05, 0x08, 0x02, 0xDA, 0x08,
        0x01,
        0x09, 0xFF, 0xFF, 0xFF, 0xFF, 0x98, 0x36, 0x5D, 0xD4,
        0x00,
    ];
    assert_eq!(frame(&m), wire);
    assert_eq!(decode_datagram(&wire), Ok(m));
    let back: backend::Sample = match m {
        Message::Sample(s) => s.into(),
        _ => unreachable!(),
    };
    assert_eq!(back, backend::Sample { seq: 1000, t_us: 1_000_000, counts: [2266, -1, 0], channels: 2, status: 0x08 });
    assert_eq!(Message::from(back), m);
}

#[test]
fn wire_bytes_of_a_command() {
    let cmd = backend::Command { seq: 1000, dac: -1234, armed: true, brake: false };
    let m = Message::from(cmd);
    #[rustfmt::skip]
    let payload_bytes: [u8; 11] = [
        0x03, 0x01,             // type Command, version 1
        0xE8, 0x03, 0x00, 0x00, // seq 1000
        0x2E, 0xFB, 0xFF, 0xFF, // dac -1234
        0x01,                   // flags: armed
    ];
    assert_eq!(payload(&m), payload_bytes);
    assert_eq!(crc32(&payload_bytes), 0x67EB_6109);
    let wire: [u8; 17] =
        [0x05, 0x03, 0x01, 0xE8, 0x03, 0x01, 0x0A, 0x2E, 0xFB, 0xFF, 0xFF, 0x01, 0x09, 0x61, 0xEB, 0x67, 0x00];
    assert_eq!(frame(&m), wire);
    match decode_datagram(&wire) {
        Ok(Message::Command(c)) => assert_eq!(backend::Command::from(c), cmd),
        other => panic!("{other:?}"),
    }
}

#[test]
fn wire_bytes_of_a_hello() {
    let m = Message::Hello(HelloMsg {
        bridge_id: 0xCA57,
        sample_rate_hz: 1000,
        channels: 2,
        dac_bits: 16,
        watchdog_us: 3000,
    });
    let wire: [u8; 22] = [
        0x05, 0x01, 0x01, 0x57, 0xCA, 0x01, 0x03, 0xE8, 0x03, 0x01, 0x05, 0x02, 0x10, 0xB8, 0x0B, 0x01, 0x05, 0xB6,
        0x7C, 0x55, 0x7A, 0x00,
    ];
    assert_eq!(frame(&m), wire);
}

/// The worked Failsafe of rigs/README.md, byte for byte, and what the console computes for the
/// shipped serial rig with the shipped profile (the default gain 0.5·m̃/T = 385 N·s/m at 1 kHz).
#[test]
fn the_worked_failsafe_frame_is_pinned_and_is_what_the_console_sends_for_the_shipped_rig() {
    let wire: [u8; 24] = [
        0x06, 0x07, 0x01, 0x1A, 0x03, 0x01, 0x03, 0x5D, 0x74, 0x01, 0x03, 0x6D, 0x04, 0x01, 0x04, 0x20, 0xA1, 0x07,
        0x05, 0x93, 0xE4, 0x32, 0xFB, 0x00,
    ];
    assert_eq!(frame(&Message::Failsafe(WORKED_FAILSAFE)), wire);
    assert_eq!(crc32(&payload(&Message::Failsafe(WORKED_FAILSAFE))), 0xFB32_E493);
    let rig = cartlab::rig::Rig::load(&common::repo_path("rigs/ecp210-serial.toml")).expect("shipped rig");
    let profile = common::profile("robust-cbf-clf-qp.toml");
    let spec = rig.failsafe.expect("a bridge rig brakes by default");
    let sent = cartlab::bridge::failsafe::failsafe_msg(&spec, &rig.conv, 1000, profile.model.mass_kg).expect("valid");
    assert_eq!(sent, WORKED_FAILSAFE);
}

#[test]
fn payload_lengths_are_pinned() {
    let lens: Vec<(u8, usize)> = fixed_messages().iter().map(|m| (m.msg_type(), m.payload_len())).collect();
    assert_eq!(
        lens,
        [
            (1, 16),
            (1, 16),
            (2, 24),
            (2, 20),
            (2, 28),
            (3, 11),
            (3, 11),
            (3, 11),
            (4, 14),
            (5, 22),
            (6, 8),
            (7, 18),
            (8, 18)
        ]
    );
    assert_eq!(MAX_PAYLOAD_LEN, 28);
    assert_eq!(MAX_FRAME_LEN, 34);
}

#[test]
fn decode_rejects_what_is_not_a_message() {
    use CodecError::*;
    let cmd = payload(&Message::Command(CommandMsg { seq: 1, dac: 2, armed: true, brake: false }));
    assert_eq!(Message::decode(&[]), Err(TooShort { len: 0 }));
    assert_eq!(Message::decode(&[3]), Err(TooShort { len: 1 }));
    let mut p = cmd.clone();
    p[0] = 0x09;
    assert_eq!(Message::decode(&p), Err(UnknownType(0x09)));
    p[0] = 0x00;
    assert_eq!(Message::decode(&p), Err(UnknownType(0x00)));
    let mut p = cmd.clone();
    p[1] = 2;
    assert_eq!(Message::decode(&p), Err(Version { msg_type: msg_type::COMMAND, got: 2 }));
    p[1] = 0;
    assert_eq!(Message::decode(&p), Err(Version { msg_type: msg_type::COMMAND, got: 0 }));
    let mut p = cmd.clone();
    // Armed and brake together, and a reserved flag bit.
    p[10] = 0x03;
    assert!(matches!(Message::decode(&p), Err(Field { field: "flags", value: 3, .. })));
    p[10] = 0x04;
    assert!(matches!(Message::decode(&p), Err(Field { field: "flags", value: 4, .. })));
    // A Failsafe with a zero gain, limit or time limit still decodes: the bridge judges it
    // and answers Error 0x0006 (rigs/README.md, "Failsafe braking").
    let fs = payload(&Message::Failsafe(WORKED_FAILSAFE));
    for at in [2, 6, 14] {
        let mut p = fs.clone();
        p[at..at + 4].fill(0);
        assert!(matches!(Message::decode(&p), Ok(Message::Failsafe(_))), "offset {at}");
    }
    // Status bits 6 and 7 stay reserved; 4 and 5 (1.1) decode.
    let s = payload(&sample(1, 1, status::FAILSAFE_READY | status::BRAKING, &[5]));
    assert!(Message::decode(&s).is_ok());
    let mut bad = s.clone();
    bad[14] = 0x40;
    assert!(matches!(Message::decode(&bad), Err(Field { field: "status", .. })));
    // every type, one byte short and one byte long
    for m in fixed_messages() {
        let p = payload(&m);
        let expected = p.len();
        for len in [expected - 1, expected + 1] {
            let mut q = p.clone();
            q.resize(len, 0x55);
            match Message::decode(&q) {
                Err(Length { msg_type, got, expected: e }) => {
                    assert_eq!((msg_type, got, e), (m.msg_type(), len, expected), "{m:?}");
                }
                other => panic!("{m:?} at {len} bytes: {other:?}"),
            }
        }
    }
    // a Sample too short to hold its channel byte
    assert_eq!(Message::decode(&[2, 1, 0, 0, 0, 0]), Err(Length { msg_type: msg_type::SAMPLE, got: 6, expected: 20 }));
    // channels out of range, in a Sample and in a Hello
    let s = payload(&sample(1, 2, 0, &[1, 2, 3]));
    for ch in [0u8, 4, 255] {
        let mut q = s.clone();
        q[15] = ch;
        assert!(matches!(Message::decode(&q), Err(Field { field: "channels", .. })), "{ch}");
    }
    let h = payload(&fixed_messages()[0]);
    for ch in [0u8, 4] {
        let mut q = h.clone();
        q[10] = ch;
        assert!(matches!(Message::decode(&q), Err(Field { field: "channels", .. })), "{ch}");
    }
    for bits in [0u8, 1, 33, 255] {
        let mut q = h.clone();
        q[11] = bits;
        assert!(matches!(Message::decode(&q), Err(Field { field: "dac_bits", .. })), "{bits}");
    }
    let mut q = h.clone();
    q[6..10].fill(0);
    assert!(matches!(Message::decode(&q), Err(Field { field: "sample_rate_hz", .. })));
    let mut q = h.clone();
    q[12..16].fill(0);
    assert!(matches!(Message::decode(&q), Err(Field { field: "watchdog_us", .. })));
    // reserved status bits (4 and 5 are protocol 1.1's)
    for bit in 6..8 {
        let mut q = s.clone();
        q[14] = 1 << bit;
        assert!(matches!(Message::decode(&q), Err(Field { field: "status", .. })), "{bit}");
    }
    // and all of them count as layout errors
    assert_eq!(UnknownType(9).kind(), ErrorKind::Layout);
    assert_eq!(Version { msg_type: 1, got: 2 }.kind(), ErrorKind::Layout);
}

#[test]
fn encode_refuses_invalid_messages_and_short_buffers() {
    let bad = [
        Message::Hello(HelloMsg { bridge_id: 1, sample_rate_hz: 1000, channels: 0, dac_bits: 16, watchdog_us: 1 }),
        Message::Hello(HelloMsg { bridge_id: 1, sample_rate_hz: 1000, channels: 1, dac_bits: 33, watchdog_us: 1 }),
        Message::Hello(HelloMsg { bridge_id: 1, sample_rate_hz: 0, channels: 1, dac_bits: 16, watchdog_us: 1 }),
        Message::Hello(HelloMsg { bridge_id: 1, sample_rate_hz: 1, channels: 1, dac_bits: 16, watchdog_us: 0 }),
        Message::Sample(SampleMsg { seq: 0, t_us: 0, status: 0, channels: 4, counts: [0; 3] }),
        Message::Sample(SampleMsg { seq: 0, t_us: 0, status: 0x40, channels: 1, counts: [0; 3] }),
        Message::Command(CommandMsg { seq: 0, dac: 0, armed: true, brake: true }),
    ];
    let mut buf = [0u8; MAX_FRAME_LEN];
    for m in bad {
        assert_eq!(m.encode(&mut buf).unwrap_err().kind(), ErrorKind::Layout, "{m:?}");
        assert_eq!(encode_frame(&m, &mut buf).unwrap_err().kind(), ErrorKind::Layout, "{m:?}");
        assert_eq!(encode_frame(&m, &mut buf[..3]).unwrap_err().kind(), ErrorKind::Layout, "{m:?}");
    }
    let m = fixed_messages()[4]; // 3-channel sample: the longest frame
    assert_eq!(m.frame_len(), MAX_FRAME_LEN);
    assert_eq!(encode_frame(&m, &mut buf[..33]), Err(CodecError::BufferTooSmall { need: 34, got: 33 }));
    assert_eq!(m.encode(&mut buf[..27]), Err(CodecError::BufferTooSmall { need: 28, got: 27 }));
    assert_eq!(encode_frame(&m, &mut buf), Ok(34));
}

#[test]
fn datagrams_carry_exactly_one_frame() {
    use CodecError::*;
    let a = frame(&fixed_messages()[5]);
    let b = frame(&fixed_messages()[7]);
    assert_eq!(decode_datagram(&a), Ok(fixed_messages()[5]));
    assert_eq!(decode_datagram(&[]), Err(NoDelimiter));
    assert_eq!(decode_datagram(&a[..a.len() - 1]), Err(NoDelimiter));
    let mut two = a.clone();
    two.extend_from_slice(&b);
    assert_eq!(decode_datagram(&two), Err(ZeroInFrame { at: a.len() - 1 }));
    let mut trailing = a.clone();
    trailing.push(0);
    assert_eq!(decode_datagram(&trailing), Err(ZeroInFrame { at: a.len() - 1 }));
    let mut leading = vec![0];
    leading.extend_from_slice(&a);
    assert_eq!(decode_datagram(&leading), Err(ZeroInFrame { at: 0 }));
    assert_eq!(decode_datagram(&[0]), Err(ShortFrame { len: 0 }));
    assert_eq!(decode_datagram(&[0x03, 0x11, 0x22, 0x00]), Err(ShortFrame { len: 2 }));
    let mut long = vec![0x11; 40];
    long.push(0);
    assert_eq!(decode_datagram(&long), Err(Overlong { len: 40 }));
    // Over-long is checked first: without a final 0x00 too (rigs/README.md, "Counters").
    assert_eq!(decode_datagram(&[0x11; 40]), Err(Overlong { len: 40 }));
    assert_eq!(decode_datagram(&[0x11; 34]), Err(NoDelimiter));
    assert_eq!(NoDelimiter.kind(), ErrorKind::Framing);
}

#[test]
fn an_overlong_run_is_reported_once_when_it_ends() {
    let m = fixed_messages()[2];
    let mut dec = FrameDecoder::new();
    // 33 bytes fit the buffer: decoded (and rejected) as a frame, not overlong
    let out = decode_stream(&mut dec, &[[0x11u8; 33].as_slice(), &[0]].concat());
    assert_eq!(out.len(), 1);
    assert_ne!(out[0].unwrap_err().kind(), ErrorKind::Overlong);
    // 34 do not; nothing is reported until the delimiter, however long the run
    assert!(decode_stream(&mut dec, &[0x22u8; 5000]).is_empty());
    assert_eq!(dec.pending(), 5000);
    assert_eq!(decode_stream(&mut dec, &[0]), vec![Err(CodecError::Overlong { len: 5000 })]);
    assert_eq!(decode_stream(&mut dec, &frame(&m)), vec![Ok(m)]);
    let s = *dec.stats();
    assert_eq!((s.overlong, s.frames_ok, s.errors(), s.bytes_discarded), (1, 1, 2, 5033));
    // reset drops the unfinished run into bytes_discarded
    let _ = decode_stream(&mut dec, &[1, 2, 3]);
    dec.reset();
    assert_eq!(dec.pending(), 0);
    assert_eq!(dec.stats().bytes_discarded, 5036);
    assert_eq!(dec.stats().errors(), 2);
    // empty runs are no frames
    assert!(decode_stream(&mut dec, &[0, 0, 0]).is_empty());
    assert_eq!(decode_stream(&mut dec, &frame(&m)), vec![Ok(m)]);
    assert_eq!(dec.stats().to_string(), "2 frames ok, 0 crc, 1 framing, 0 decode, 1 overlong, 5036 bytes discarded");
}

#[test]
fn seq_tracker_cases() {
    let mut t = SeqTracker::new();
    assert_eq!(t.classify(17), SeqClass::New);
    assert_eq!(t.accept(17), SeqClass::New);
    assert_eq!(t.accept(18), SeqClass::New);
    assert_eq!(t.accept(18), SeqClass::Duplicate);
    assert_eq!(t.accept(17), SeqClass::Stale);
    assert_eq!(t.accept(21), SeqClass::Gap(2));
    assert_eq!(t.accept(19), SeqClass::Stale);
    assert_eq!(t.last(), Some(21));
    // wrap-around
    let mut t = SeqTracker::new();
    assert_eq!(t.accept(u32::MAX - 1), SeqClass::New);
    assert_eq!(t.accept(u32::MAX), SeqClass::New);
    assert_eq!(t.accept(0), SeqClass::New);
    assert_eq!(t.accept(u32::MAX), SeqClass::Stale);
    assert_eq!(t.accept(3), SeqClass::Gap(2));
    assert_eq!(t.accept(3), SeqClass::Duplicate);
    assert_eq!((t.accepted, t.missed, t.duplicates, t.stale), (4, 2, 1, 1));
    // the 2^31 boundary: 2^31 − 1 ahead is newer, 2^31 ahead is older
    assert_eq!(SeqClass::of(5, 5u32.wrapping_add((1 << 31) - 1)), SeqClass::Gap((1 << 31) - 2));
    assert_eq!(SeqClass::of(5, 5u32.wrapping_add(1 << 31)), SeqClass::Stale);
    assert_eq!(SeqClass::of(0, u32::MAX), SeqClass::Stale);
    // a restarted bridge: stale until the tracker is reset (on its Hello)
    assert_eq!(t.accept(0), SeqClass::Stale);
    t.reset();
    assert_eq!(t.accept(0), SeqClass::New);
    assert_eq!(t.accept(1), SeqClass::New);
    // the bridge applies commands for the latest sample or the one before
    assert!(command_is_current(10, 10));
    assert!(command_is_current(10, 9));
    assert!(!command_is_current(10, 8));
    assert!(!command_is_current(10, 11));
    assert!(command_is_current(0, u32::MAX));
    assert!(command_is_current(0, 0));
    assert!(!command_is_current(0, 1));
}

#[test]
fn sample_conversions_zero_the_unsent_channels() {
    let s = backend::Sample { seq: 9, t_us: 10, counts: [1, 2, 3], channels: 1, status: status::AMP_FAULT };
    let m = Message::from(s);
    let back = match decode_datagram(&frame(&m)) {
        Ok(Message::Sample(s)) => backend::Sample::from(s),
        other => panic!("{other:?}"),
    };
    assert_eq!(back, backend::Sample { counts: [1, 0, 0], ..s });
}

#[test]
fn encoding_and_stream_decoding_do_not_allocate() {
    let msgs = fixed_messages();
    let mut wire = [0u8; 64 * MAX_FRAME_LEN];
    let mut dec = FrameDecoder::new();
    let before = allocations();
    let mut n = 0;
    for m in msgs.iter().cycle().take(60) {
        n += encode_frame(m, &mut wire[n..]).unwrap();
    }
    let mut got = 0usize;
    let mut failed = 0usize;
    for _ in 0..10 {
        dec.push(&wire[..n], |r| match r {
            Ok(_) => got += 1,
            Err(_) => failed += 1,
        });
        // garbage and an overlong run too
        dec.push(&[0x13; 100], |_| failed += 1);
        dec.push(&[0x00, 0x05, 0x01, 0x00], |_| failed += 1);
        let _ = decode_datagram(&wire[..msgs[0].frame_len()]);
    }
    let after = allocations();
    assert_eq!((got, failed), (600, 20));
    assert_eq!(after - before, 0, "allocations while encoding and decoding");
}

#[test]
fn udp_datagrams_that_are_not_frames_are_counted_as_documented_on_loopback() {
    // rigs/README.md, "Counters": longer than 34 bytes → overlong whatever the last byte;
    // otherwise no final 0x00 → framing; bytes_discarded counts every byte of a dropped
    // datagram but a final 0x00.
    use cartlab::bridge::transport::{DatagramTransport, Transport};
    use std::net::UdpSocket;
    use std::time::{Duration, Instant};
    let console = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let bridge = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let mut link =
        DatagramTransport::new(console.try_clone().expect("clone"), bridge.local_addr().expect("addr")).expect("udp");
    let to = console.local_addr().expect("addr");
    let good = frame(&fixed_messages()[5]);
    let mut long_delimited = vec![0x11; 40];
    long_delimited.push(0);
    for d in [vec![0x11; 40], long_delimited, vec![0x11; 10], good.clone()] {
        bridge.send_to(&d, to).expect("send");
    }
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut got = 0;
    while got < 4 && Instant::now() < deadline {
        if link.recv(Instant::now() + Duration::from_millis(100)).expect("recv").is_some() {
            got += 1;
        }
    }
    let s = link.decoder_stats();
    assert_eq!((s.overlong, s.framing_errors, s.frames_ok), (2, 1, 1), "{s:?}");
    assert_eq!(s.bytes_discarded, 40 + 40 + 10, "{s:?}");
}
