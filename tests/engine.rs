//! The engine: scripted intents take effect at their ticks, refused intents change nothing,
//! the safety layer zeroes the command whenever it must, including on a panic.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cartlab::backend::{Actuator, Backend, BackendPacing, Command, LinkError, Sample, SampleSource};
use cartlab::clock::ManualClock;
use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{Engine, EngineOptions, Intent, LoopMode, Param, Script};
use cartlab::rig::Rig;
use cartlab::session::sim_engine;
use cartlab::vocab::ChannelTap;
use cartlab::vocab::{EventKind, IntentSource, ParamRecord, RecordMsg, SafetyState, TickRecord};

fn opts(duration_s: f64, script: &str) -> EngineOptions {
    EngineOptions {
        rate_hz: 1000.0,
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("test-script.toml"), script).expect("script parses"),
        realtime_priority: false,
    }
}

fn drain(rx: &Receiver<RecordMsg>) -> Vec<RecordMsg> {
    rx.try_iter().collect()
}

fn params(msgs: &[RecordMsg]) -> Vec<ParamRecord> {
    msgs.iter().filter_map(|m| if let RecordMsg::Param(p) = m { Some(p.clone()) } else { None }).collect()
}

fn ticks(msgs: &[RecordMsg]) -> Vec<TickRecord> {
    msgs.iter().filter_map(|m| if let RecordMsg::Tick(t) = m { Some(*t) } else { None }).collect()
}

#[test]
fn scripted_run_changes_x_max_and_controller_at_their_ticks() {
    let rig = Rig::sim_case(2).expect("case 2");
    let profile = Profile::embedded_default().expect("profile");
    let script = r#"
        [[step]]
        at = 0.5
        arm = true
        [[step]]
        at = 2.9
        set = { x_max = 0.008 }
        [[step]]
        at = 3.0
        set = { x_max = 0.012 }
        [[step]]
        at = 5.0
        controller = "cbf-clf-qp"
        set = { x_max = 0.015 }
    "#;
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(7.0, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 16);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("runs");
    let msgs = drain(&rx);
    let ticks = ticks(&msgs);
    assert_eq!(summary.ticks, 7000);
    assert_eq!(ticks.len(), 7000);

    let params = params(&msgs);
    assert_eq!(params.len(), 5, "{params:?}");
    assert!(params.iter().all(|p| p.source == IntentSource::Script));
    // The cart rests at about 9.9 mm: an x_max of 8 mm would put it outside the safe set.
    assert_eq!(params[1].intent, "set x_max = 0.008");
    assert!(
        !params[1].applied && params[1].reason.as_deref().is_some_and(|r| r.contains("below the cart")),
        "{:?}",
        params[1]
    );
    assert!(params[2].applied && params[3].applied && params[4].applied, "{params:#?}");
    assert_eq!(params[2].intent, "set x_max = 0.012");
    assert_eq!(params[2].tick, 3000);
    assert_eq!(params[3].tick, 5000);

    // Before 0.5 s nothing is driven; after, the robust controller drives.
    assert!(ticks[..500].iter().all(|t| t.dac == 0 && t.safety == SafetyState::Disarmed));
    assert!(ticks[500..].iter().any(|t| t.dac != 0));
    // x_max changes exactly at tick 3000 and the controller at tick 5000.
    assert_eq!(ticks[2999].x_max_m, 0.01);
    assert_eq!(ticks[3000].x_max_m, 0.012);
    assert_eq!(ticks[4999].report.controller, ControllerKind::RobustCbfClfQp);
    assert_eq!(ticks[5000].report.controller, ControllerKind::CbfClfQp);
    // Effect: the robust controller holds the loaded cart below the new x_max…
    let truth_max = |range: std::ops::Range<usize>| {
        ticks[range].iter().map(|t| t.truth.expect("sim truth").x_m[0]).fold(f64::MIN, f64::max)
    };
    assert!(truth_max(3000..5000) > 0.01, "the cart moves up to the new limit");
    assert!(truth_max(4000..5000) <= 0.012, "settled below the new x_max");
    // …and the nominal controller, sent on to 15 mm, crosses that on the loaded cart (case 2,
    // Fig. 7: the loaded cart turns its critically damped barrier loop into an underdamped one).
    assert!(truth_max(5000..7000) > 0.015 + 1.0 / 226_628.9, "nominal crosses x_max on the loaded cart");
}

#[test]
fn a_refused_intent_is_recorded_with_its_reason_and_the_loop_keeps_going() {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let (mut engine, handle) =
        sim_engine(&rig, &profile, opts(1.0, ""), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 14);
    engine.add_tap(Box::new(tap));
    handle.send(Intent::Set(Param::Delta2Max, 1.5), IntentSource::Test).expect("queued");
    handle.send(Intent::Set(Param::XMax, f64::NAN), IntentSource::Test).expect("queued");
    handle.send(Intent::Set(Param::Pole1, -3.0), IntentSource::Test).expect("queued");
    handle.send(Intent::Set(Param::XD, 0.015), IntentSource::Test).expect("queued");
    let summary = engine.run().expect("runs");
    assert_eq!(summary.ticks, 1000, "the loop ran to the end");
    assert_eq!((summary.intents_refused, summary.intents_applied), (3, 1));
    let msgs = drain(&rx);
    let params = params(&msgs);
    assert!(!params[0].applied);
    assert!(params[0].reason.as_deref().unwrap_or("").contains("delta2_max"), "{:?}", params[0].reason);
    assert!(!params[1].applied && !params[2].applied);
    assert_eq!(params[0].delta2_max, 0.75, "a refused intent changes nothing");
    assert!(params[3].applied && params[3].x_d_m == 0.015);
    assert!(msgs.iter().any(|m| matches!(m, RecordMsg::Event(e) if e.kind == EventKind::Refused)));
    assert!(ticks(&msgs).iter().all(|t| t.x_max_m == 0.01));
}

#[test]
fn safety_layer_disarmed_estop_latch_and_travel_limit() {
    let mut rig = Rig::sim_case(1).expect("case");
    // A hand that shoves the armed cart past the 3 cm travel limit (the barrier cannot hold
    // against 120 N: the motor gives 50).
    rig.sim.as_mut().expect("simulated").disturbances.pushes.push(cartlab::plant::Push {
        cart: 0,
        start_s: 0.8,
        duration_s: 0.1,
        force_n: 120.0,
    });
    let profile = Profile::embedded_default().expect("profile");
    let script = r#"
        [[step]]
        at = 0.2
        arm = true
        [[step]]
        at = 0.4
        estop = true
        [[step]]
        at = 0.5
        arm = true
        [[step]]
        at = 0.6
        reset = true
        [[step]]
        at = 0.7
        arm = true
    "#;
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(3.0, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 14);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("runs");
    let msgs = drain(&rx);
    let ticks = ticks(&msgs);
    assert!(ticks[..200].iter().all(|t| t.dac == 0), "disarmed ⇒ zero");
    assert!(ticks[200..400].iter().any(|t| t.dac != 0), "armed ⇒ driven");
    assert!(ticks[400..700].iter().all(|t| t.dac == 0 && t.safety == SafetyState::EStop || t.tick >= 600));
    // arm during the latched e-stop is refused; after reset it works
    let params = params(&msgs);
    let arm_in_estop = params.iter().find(|p| p.tick == 500).expect("arm at 0.5 s");
    assert!(!arm_in_estop.applied && arm_in_estop.reason.as_deref().unwrap_or("").contains("reset"));
    assert!(ticks[700..800].iter().any(|t| t.dac != 0));
    // The push takes the cart past the 3 cm travel limit: zero + disarm + event.
    let hit = summary.events.iter().find(|e| e.kind == EventKind::TravelLimit).expect("travel limit event");
    let after = ticks.iter().filter(|t| t.t_s > hit.t_s).collect::<Vec<_>>();
    assert!(after.iter().all(|t| t.dac == 0 && t.safety == SafetyState::Disarmed));
}

#[test]
fn switching_controllers_is_bumpless() {
    // At the switch tick the command is exactly what the new controller's QP asks for the
    // same estimate: no transient from the old controller.
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = "[[step]]\nat = 0.1\narm = true\n[[step]]\nat = 1.0\ncontroller = \"cbf-clf-qp\"\n";
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(1.2, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 14);
    engine.add_tap(Box::new(tap));
    engine.run().expect("runs");
    let ticks = ticks(&drain(&rx));
    let switch = &ticks[1000];
    assert_eq!(switch.report.controller, ControllerKind::CbfClfQp);
    let mut fresh = profile.with_kind(ControllerKind::CbfClfQp).controller().expect("builds");
    let r = fresh.step(&[switch.x_m[0], switch.v_m_s[0]], 1e-3);
    assert_eq!(r.u[0].to_bits(), switch.report.u[0].to_bits(), "u at the switch = the new QP's u");
}

// ---------------------------------------------------------------- a rig that misbehaves

#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<(u32, Command)>>>);

/// A rig-paced backend: `answers` samples, then silence (or a panic).
struct FlakyRig {
    log: Log,
    answers: u32,
    panic_at: Option<u32>,
    clock: ManualClock,
    n: u32,
    recvs: u32,
    /// How long each send takes on the clock (a simulator advancing its plant in `send`).
    send_cost: Duration,
    /// `recv` calls (counted from 1) that get no sample: a gap in the link.
    silent: std::ops::Range<u32>,
}

impl Backend for FlakyRig {
    fn describe(&self) -> String {
        "flaky test rig".into()
    }
}

impl SampleSource for FlakyRig {
    fn pacing(&self) -> BackendPacing {
        BackendPacing::Rig
    }
    fn recv(&mut self, _deadline: Instant) -> Result<Option<Sample>, LinkError> {
        self.recvs += 1;
        if Some(self.n) == self.panic_at {
            panic!("injected panic in the control thread");
        }
        if self.n >= self.answers || self.silent.contains(&self.recvs) {
            return Ok(None);
        }
        self.clock.advance(Duration::from_millis(1));
        self.n += 1;
        Ok(Some(Sample { seq: self.n, t_us: u64::from(self.n) * 1000, counts: [0; 3], channels: 1, status: 0 }))
    }
}

impl Actuator for FlakyRig {
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        self.log.0.lock().expect("log").push((self.recvs, *cmd));
        self.clock.advance(self.send_cost);
        Ok(())
    }
}

fn flaky_engine(answers: u32, panic_at: Option<u32>, script: &str) -> (Engine, Log) {
    flaky_engine_with(answers, panic_at, script, Duration::ZERO)
}

fn flaky_engine_n(answers: u32, script: &str, watchdog_periods: u32) -> (Engine, Log) {
    flaky_engine_on(answers, None, script, Duration::ZERO, watchdog_periods)
}

fn flaky_engine_with(answers: u32, panic_at: Option<u32>, script: &str, send_cost: Duration) -> (Engine, Log) {
    flaky_engine_on(answers, panic_at, script, send_cost, 3)
}

fn flaky_engine_on(
    answers: u32,
    panic_at: Option<u32>,
    script: &str,
    send_cost: Duration,
    watchdog_periods: u32,
) -> (Engine, Log) {
    let mut rig = Rig::sim_case(1).expect("case");
    rig.watchdog_periods = watchdog_periods;
    let profile = Profile::embedded_default().expect("profile");
    let clock = ManualClock::default();
    let log = Log::default();
    let backend =
        FlakyRig { log: log.clone(), answers, panic_at, clock: clock.clone(), n: 0, recvs: 0, send_cost, silent: 0..0 };
    let (engine, _) = cartlab::session::assemble(Box::new(backend), Box::new(clock), &rig, &profile, opts(1.0, script))
        .expect("engine");
    (engine, log)
}

/// rigs/README.md, "Arming and the watchdogs": with N = `watchdog_periods` the console rides
/// through N missing samples and trips once none has come for N + 1.5 periods. On the manual
/// clock the engine waits a period at a time, then the last half: the zero command goes out
/// on its N + 2-th wait after the last sample (N + 1 full periods and the half).
#[test]
fn a_rig_that_stops_answering_gets_a_zero_command_after_n_and_a_half_more_periods() {
    for n in [1u32, 3, 7] {
        let (engine, log) = flaky_engine_n(300, "[[step]]\nat = 0.05\narm = true\n", n);
        let summary = engine.run().expect("runs");
        let log = log.0.lock().expect("log").clone();
        let last_answer =
            log.iter().filter(|(_, c)| c.seq == 300 && c.armed).map(|(r, _)| *r).max().expect("answered 300");
        assert!(log.iter().any(|(_, c)| c.seq == 300 && c.armed && c.dac != 0), "driving before the silence");
        let (first_zero, zero) = log
            .iter()
            .find(|(r, c)| *r > last_answer && !c.armed && c.dac == 0)
            .map(|(r, c)| (*r, *c))
            .expect("a zero command");
        assert_eq!(first_zero - last_answer, n + 2, "N = {n}: the zero command came on the wrong wait");
        // It ends armed driving: it asks the rig to brake, answering the last sample.
        assert_eq!(zero, Command::stop(300), "N = {n}");
        let trip = summary.events.iter().find(|e| e.kind == EventKind::WatchdogTrip).expect("trip event");
        let want_ms = f64::from(n) + 1.5;
        assert!(
            trip.message.starts_with(&format!("no sample for {want_ms:.1} ms ({n} missing tolerated")),
            "{}",
            trip.message
        );
    }
}

/// rigs/README.md, "Arming and the watchdogs": N missing samples are ridden through armed; a
/// longer gap trips, and when samples come back the console stays disarmed until an arm — it
/// never re-arms by itself.
#[test]
fn a_gap_of_n_is_ridden_through_and_a_longer_one_leaves_the_rig_disarmed_until_re_armed() {
    let clock = ManualClock::default();
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let run = |silent: std::ops::Range<u32>, script: &str| {
        let log = Log::default();
        let backend = FlakyRig {
            log: log.clone(),
            answers: 900,
            panic_at: None,
            clock: clock.clone(),
            n: 0,
            recvs: 0,
            send_cost: Duration::ZERO,
            silent,
        };
        let (engine, _) =
            cartlab::session::assemble(Box::new(backend), Box::new(clock.clone()), &rig, &profile, opts(0.9, script))
                .expect("engine");
        let summary = engine.run().expect("runs");
        let log = log.0.lock().expect("log").clone();
        (summary, log)
    };
    let arm = "[[step]]\nat = 0.01\narm = true\n";
    // Three silent waits (N = 3) from the 200th: ridden through, still armed after.
    let (summary, log) = run(200..203, arm);
    assert!(summary.events.iter().all(|e| e.kind != EventKind::WatchdogTrip), "{:?}", summary.events);
    assert!(log.iter().any(|(r, c)| *r > 203 && c.armed), "driving after the short gap");
    // Five: a trip; samples come back; no armed command until the operator's arm at 0.6 s.
    let rearm = format!("{arm}[[step]]\nat = 0.6\narm = true\n");
    let (summary, log) = run(200..205, &rearm);
    let kinds: Vec<EventKind> = summary.events.iter().map(|e| e.kind).collect();
    assert!(kinds.contains(&EventKind::WatchdogTrip) && kinds.contains(&EventKind::WatchdogClear), "{kinds:?}");
    let back = log.iter().position(|(r, _)| *r > 205).expect("samples came back");
    let rearmed_at = summary.events.iter().filter(|e| e.kind == EventKind::Armed).nth(1).expect("re-armed").t_s;
    assert!(rearmed_at > 0.59, "armed again only by the operator's arm at 0.6 s: {rearmed_at}");
    let driving_again = log[back..].iter().position(|(_, c)| c.armed).expect("driving again") + back;
    assert!(log[back..driving_again].len() > 100, "disarmed from the return until the arm");
}

#[test]
fn a_panic_in_the_control_thread_sends_a_zero_command() {
    let (engine, log) = flaky_engine(1000, Some(200), "[[step]]\nat = 0.01\narm = true\n");
    let err = engine.run().expect_err("the panic is reported");
    assert!(err.to_string().contains("injected panic"), "{err}");
    let log = log.0.lock().expect("log").clone();
    assert!(log.iter().any(|(_, c)| c.armed && c.dac != 0), "it was driving");
    let (_, last) = log.last().expect("commands");
    assert!(!last.armed && last.dac == 0, "last command must be zero, got {last:?}");
}

#[test]
fn the_step_statistic_ends_before_the_send_and_the_latency_after_it() {
    // Each send takes 400 µs on the clock (as the simulator's integration does); the
    // control step itself takes no clock time here.
    let (engine, _log) = flaky_engine_with(300, None, "[[step]]\nat = 0.05\narm = true\n", Duration::from_micros(400));
    let summary = engine.run().expect("runs");
    assert!(summary.latency_p99_us >= 399.0, "latency {} µs", summary.latency_p99_us);
    assert!(summary.step_p99_us < 1.0, "step {} µs includes the send", summary.step_p99_us);
}

#[test]
fn the_summary_measures_x1_over_the_holds_not_at_the_ticks() {
    // At the paper's 100 Hz, case 3's nominal controller rides over x_max between ticks: the
    // summary's max x1 and violations come from the true peak over each hold.
    let rig = Rig::sim_case(3).expect("case");
    let nominal = &cartlab::experiment::fig7::profiles().expect("profiles")[0];
    let opts = EngineOptions { rate_hz: 100.0, ..opts(4.0, "[[step]]\nat = 0.0\narm = true\n") };
    let (mut engine, _h) = sim_engine(&rig, nominal, opts, Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 12);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("runs");
    let ticks = ticks(&drain(&rx));
    let truths: Vec<_> = ticks.iter().map(|t| t.truth.expect("sim truth")).collect();
    let peak = truths.iter().map(|t| t.x1_peak_m).fold(f64::MIN, f64::max);
    let at_ticks = truths.iter().map(|t| t.x_m[0]).fold(f64::MIN, f64::max);
    assert_eq!(summary.max_x1_m, Some(peak), "armed from the first tick");
    assert!(peak > at_ticks, "peak {peak} vs tick ends {at_ticks}");
    let gain = truths.iter().map(|t| t.x1_peak_m - t.x_m[0]).fold(0.0, f64::max);
    assert!(gain > 1e-4, "the largest rise within a hold above its end is only {gain} m");
    let over = |x: f64| x > summary.x_max_m + 1.0 / 226_628.9;
    assert_eq!(summary.violations, truths.iter().filter(|t| over(t.x1_peak_m)).count() as u64);
    assert!(summary.violations > truths.iter().filter(|t| over(t.x_m[0])).count() as u64);
    // The time above x_max over the holds is at most the holds' length and at least the
    // ticks' count of it.
    let above: f64 = truths.iter().map(|t| t.above_s).sum();
    let ticks_above = truths.iter().filter(|t| t.x_m[0] > summary.x_max_m).count() as f64 * 0.01;
    assert!(above > 0.0 && above <= 4.0, "{above}");
    assert!((above - ticks_above).abs() < 0.5, "{above} s vs {ticks_above} s from the tick ends");
}

#[test]
fn script_steps_out_of_time_order_are_refused_with_the_step_index() {
    let text = "[[step]]\nat = 1.0\narm = true\n[[step]]\nat = 0.5\narm = false\n";
    let err = Script::parse(std::path::Path::new("s.toml"), text).expect_err("unsorted");
    let msg = err.to_string();
    assert!(msg.contains("s.toml") && msg.contains("step[1].at") && msg.contains("time order"), "{msg}");
}

#[test]
fn script_steps_after_the_end_are_counted_in_the_summary() {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = "[[step]]\nat = 0.1\narm = true\n[[step]]\nat = 5.0\nset = { x_d = 0.005, x_max = 0.008 }\n";
    let (engine, _h) = sim_engine(&rig, &profile, opts(1.0, script), Box::new(ManualClock::default())).expect("engine");
    let summary = engine.run().expect("runs");
    assert_eq!(summary.intents_applied, 1);
    assert_eq!(summary.script_steps_not_run, 1, "the step of two sets at 5 s (one intent) never ran in a 1 s session");
}

/// Runs case 1 armed from 0.1 s with `steps` after it (lock-step); returns the parameter
/// records and the ticks.
fn edits_run(steps: &str, duration_s: f64) -> (Vec<ParamRecord>, Vec<TickRecord>) {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = format!("[[step]]\nat = 0.1\narm = true\n{steps}");
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(duration_s, &script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 16);
    engine.add_tap(Box::new(tap));
    engine.run().expect("runs");
    let msgs = drain(&rx);
    (params(&msgs), ticks(&msgs))
}

fn reason(p: &ParamRecord) -> &str {
    p.reason.as_deref().unwrap_or("")
}

/// Finding: live `set={x_max=0.05, x_d=0.04}` was applied and the cart hit x_hard_m,
/// overshooting to 35 mm. The safe set must lie inside the travel limit: refused, both keys.
#[test]
fn a_live_x_max_beyond_the_travel_limit_is_refused_whole() {
    let (params, ticks) = edits_run("[[step]]\nat = 0.5\nset = { x_max = 0.05, x_d = 0.04 }\n", 1.0);
    let p = &params[1];
    assert!(!p.applied && reason(p).contains("beyond the travel limit x_hard_m = 3.00 cm"), "{p:?}");
    assert!(ticks.iter().all(|t| t.x_max_m == 0.01 && t.x_d_m == 0.02), "nothing of the step applied");
    let x_d_only = edits_run("[[step]]\nat = 0.5\nset = { x_d = -0.04 }\n", 0.6).0;
    assert!(
        !x_d_only[1].applied && reason(&x_d_only[1]).contains("x_d = -4.00 cm is beyond the travel limit ±3.00 cm")
    );
}

/// Finding: live `set={x_max=-0.01}` (below the cart) gave −50 N at once.
#[test]
fn a_live_x_max_below_the_cart_is_refused() {
    let (params, ticks) = edits_run("[[step]]\nat = 0.5\nset = { x_max = -0.01 }\n", 1.0);
    assert!(!params[1].applied && reason(&params[1]).contains("is below the cart"), "{:?}", params[1]);
    assert!(ticks.iter().all(|t| t.u_sent_n > -49.0), "no full braking");
}

/// Finding: a multi-key `set={x_max=0.005, delta2_max=1.5}` refused Δ2max but applied x_max.
/// (The second step narrows Δ1max below the profile's while armed, so it says `force = true`.)
#[test]
fn a_multi_key_set_is_applied_all_or_nothing() {
    let (params, ticks) = edits_run(
        "[[step]]\nat = 0.5\nset = { x_max = 0.005, delta2_max = 1.5 }\n[[step]]\nat = 0.6\nset = { x_max = 0.012, delta1_max = 3.0 }\nforce = true\n",
        0.7,
    );
    assert_eq!(params[1].intent, "set {x_max = 0.005, delta2_max = 1.5}");
    assert!(!params[1].applied, "{:?}", params[1]);
    assert!(ticks.iter().filter(|t| t.t_s < 0.6).all(|t| t.x_max_m == 0.01), "x_max untouched by the refused step");
    assert!(params[2].applied && params[2].x_max_m == 0.012 && params[2].delta1_max == 3.0, "{:?}", params[2]);
}

/// Finding: a live switch to `clf-qp` went to 16.8 mm against x_max 10 mm with no warning. From
/// a script, a switch to a controller without a barrier while armed needs `force = true`.
#[test]
fn a_scripted_switch_to_a_controller_without_a_barrier_while_armed_needs_force() {
    let (params, _) = edits_run(
        "[[step]]\nat = 0.3\ncontroller = \"clf-qp\"\n[[step]]\nat = 0.4\ncontroller = \"clf-qp\"\nforce = true\n",
        0.5,
    );
    assert!(!params[1].applied && reason(&params[1]).contains("clf-qp has no barrier"), "{:?}", params[1]);
    assert!(params[2].applied && params[2].controller == ControllerKind::ClfQp, "{:?}", params[2]);
    assert_eq!(params[2].intent, "controller = clf-qp (forced)");
    // `force` without a controller is a script error naming the step.
    let err = Script::parse(std::path::Path::new("s.toml"), "[[step]]\nat = 1.0\narm = true\nforce = true\n")
        .expect_err("force alone");
    assert!(err.to_string().contains("step[0].force"), "{err}");
}

/// Re-home and push (the console's `h` and `p` keys) on the simulator: a push moves the cart,
/// re-home is refused while armed and puts it back at rest at 0 when disarmed; an applied
/// edit is confirmed in the event log with old → new.
#[test]
fn push_and_rehome_drive_the_simulated_cart_and_edits_are_confirmed() {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = r#"
        [[step]]
        at = 0.2
        push = { cart = 1, force_n = 2.0, duration_s = 0.03 }
        [[step]]
        at = 0.5
        arm = true
        [[step]]
        at = 0.6
        rehome = true
        [[step]]
        at = 0.7
        arm = false
        set = { x_max = 0.012 }
        [[step]]
        at = 0.8
        rehome = true
    "#;
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(1.0, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 14);
    engine.add_tap(Box::new(tap));
    let summary = engine.run().expect("runs");
    let msgs = drain(&rx);
    let ticks = ticks(&msgs);
    let x1 = |tick: usize| ticks[tick].truth.expect("truth").x_m[0];
    assert!(x1(150) == 0.0 && x1(450) > 0.001 && x1(450) < 0.03, "the push moved the resting cart: {}", x1(450));
    let params = params(&msgs);
    let rehome_armed = params.iter().find(|p| p.tick == 600).expect("re-home at 0.6 s");
    assert!(!rehome_armed.applied && rehome_armed.reason.as_deref() == Some("re-home moves the cart: disarm first"));
    let rehomed = params.iter().find(|p| p.tick == 800).expect("re-home at 0.8 s");
    assert!(rehomed.applied, "{rehomed:?}");
    assert!(x1(801).abs() < 1e-9 && ticks[801].truth.expect("truth").v_m_s[0].abs() < 1e-9, "at rest at 0");
    let kinds: Vec<EventKind> = summary.events.iter().map(|e| e.kind).collect();
    assert!(kinds.contains(&EventKind::Push) && kinds.contains(&EventKind::Rehomed), "{kinds:?}");
    let edited = summary.events.iter().find(|e| e.kind == EventKind::Edited).expect("edited event");
    assert_eq!(edited.message, "applied: x_max 0.01 → 0.012 m");
}

/// Issue 26: arming outside the safe set is refused with the reason and the way out, and the
/// loop runs on. A 3 N push leaves the resting cart at 10.7 mm, beyond x_max = 10 mm: the arm at
/// 0.5 s is refused (the cart stays undriven), re-homing is the way out, and the arm after it
/// is applied and drives the cart.
#[test]
fn arming_with_the_cart_beyond_x_max_is_refused_until_it_is_re_homed() {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = "[[step]]\nat = 0.2\npush = { cart = 1, force_n = 3.0, duration_s = 0.03 }\n\
                  [[step]]\nat = 0.5\narm = true\n[[step]]\nat = 0.6\nrehome = true\n[[step]]\nat = 0.7\narm = true\n";
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(0.9, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 14);
    engine.add_tap(Box::new(tap));
    engine.run().expect("runs");
    let msgs = drain(&rx);
    let (ticks, params) = (ticks(&msgs), params(&msgs));
    let x1 = |tick: usize| ticks[tick].truth.expect("truth").x_m[0];
    assert!(x1(499) > 0.0101 && x1(499) < 0.03, "the push left the cart beyond x_max: {}", x1(499));
    let refused = params.iter().find(|p| p.tick == 500).expect("arm at 0.5 s");
    let why = refused.reason.as_deref().unwrap_or_default();
    assert!(!refused.applied && why.starts_with("x1 = 10.") && why.contains("> x_max = 10.00 mm"), "{refused:?}");
    assert!(why.contains("re-home (h)"), "the way out: {why}");
    assert!(ticks[500..600].iter().all(|t| t.safety == SafetyState::Disarmed && t.dac == 0), "not driven");
    assert!(params.iter().find(|p| p.tick == 600).is_some_and(|p| p.applied), "re-homed");
    assert!(params.iter().find(|p| p.tick == 700).is_some_and(|p| p.applied), "armed once back at 0");
    assert!(ticks[701..].iter().all(|t| t.safety == SafetyState::Armed), "the loop ran on, armed");
    assert!(
        x1(899) > 0.002 && ticks[701..].iter().all(|t| t.truth.expect("truth").x1_peak_m <= 0.01),
        "driven, safely"
    );
}

/// Issue 26: restarting the scenario clock (the console's `S`, a script's
/// `restart_scenario`) starts the case's scripted pushes again from then: case 6 pushes cart 2
/// at 3, 5 and 7 s; restarted at 4.5 s the pushes not yet begun are dropped and come at 7.5 and
/// 9.5 s instead (11.5 s is past the run). The plant says so, not only the log: the run is identical to one without the
/// restart until the dropped push at 5 s would have begun.
#[test]
fn a_scenario_restart_starts_the_cases_scripted_pushes_again_from_then() {
    let rig = Rig::sim_case(6).expect("case 6");
    let profile = Profile::embedded_default().expect("profile");
    let run = |script: &str| {
        let (mut engine, _h) =
            sim_engine(&rig, &profile, opts(10.0, script), Box::new(ManualClock::default())).expect("engine");
        let (tap, rx, _) = ChannelTap::new(1 << 15);
        engine.add_tap(Box::new(tap));
        let summary = engine.run().expect("runs");
        let x2: Vec<f64> = ticks(&drain(&rx)).iter().map(|t| t.truth.expect("truth").x_m[1]).collect();
        (summary, x2)
    };
    let (restarted, x2) = run("[[step]]\nat = 4.5\nrestart_scenario = true\n");
    let (plain, x2_plain) = run("");
    let pushes = |s: &cartlab::engine::RunSummary| -> Vec<f64> {
        s.events
            .iter()
            .filter(|e| e.message.starts_with("scripted disturbance: cart 2 pushed"))
            .map(|e| e.t_s)
            .collect()
    };
    let near = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
    // Case 6's schedule: each push at 3, 5 and 7 s and its return 0.1 s later.
    let schedule = pushes(&plain);
    assert!(near(&schedule, &[3.0, 3.1, 5.0, 5.1, 7.0, 7.1]), "{schedule:?}");
    let expected: Vec<f64> = schedule
        .iter()
        .copied()
        .filter(|&t| t <= 4.5)
        .chain(schedule.iter().map(|t| t + 4.5).filter(|&t| t < 10.0))
        .collect();
    assert!(near(&pushes(&restarted), &expected), "{:?} vs {expected:?}", pushes(&restarted));
    assert!(restarted.events.iter().any(|e| e.kind == EventKind::ScenarioRestarted && (e.t_s - 4.5).abs() < 1e-6));
    assert_eq!(x2[..5000], x2_plain[..5000], "the same plant until the dropped push would begin");
    assert!((5000..7500).any(|k| (x2[k] - x2_plain[k]).abs() > 1e-4), "the push at 5 s was dropped");
}

/// A push the simulator cannot give is refused with its typed reason, and nothing moves.
#[test]
fn a_push_on_no_cart_or_past_the_limits_is_refused_with_the_reason() {
    let rig = Rig::sim_case(1).expect("case");
    let profile = Profile::embedded_default().expect("profile");
    let script = "[[step]]\nat = 0.1\npush = { cart = 3, force_n = 3.0, duration_s = 0.03 }\n\
                  [[step]]\nat = 0.2\npush = { cart = 1, force_n = 5000.0, duration_s = 0.03 }\n\
                  [[step]]\nat = 0.3\npush = { cart = 1, force_n = 3.0, duration_s = 100.0 }\n";
    let (mut engine, _h) =
        sim_engine(&rig, &profile, opts(0.5, script), Box::new(ManualClock::default())).expect("engine");
    let (tap, rx, _) = ChannelTap::new(1 << 12);
    engine.add_tap(Box::new(tap));
    engine.run().expect("runs");
    let msgs = drain(&rx);
    let reasons: Vec<String> = params(&msgs).iter().map(|p| p.reason.clone().unwrap_or_default()).collect();
    assert!(reasons[0] == "there is no cart 3 (this rig has 1)", "{reasons:?}");
    assert!(reasons[1].starts_with("a push of 5000 N: at most ±"), "{reasons:?}");
    assert!(reasons[2].starts_with("a push of 100 s: more than 0 and at most"), "{reasons:?}");
    assert!(ticks(&msgs).iter().all(|t| t.truth.expect("truth").x_m[0] == 0.0), "nothing moved");
}

#[test]
fn push_and_rehome_are_refused_on_a_real_rig() {
    let (engine, _log) = flaky_engine(
        300,
        None,
        "[[step]]\nat = 0.05\nrehome = true\npush = { cart = 1, force_n = 5.0, duration_s = 0.1 }\n",
    );
    let summary = engine.run().expect("runs");
    let refused: Vec<&str> =
        summary.events.iter().filter(|e| e.kind == EventKind::Refused).map(|e| e.message.as_str()).collect();
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert!(refused[0].contains("re-home is for the simulator") && refused[1].contains("a push is for the simulator"));
}

/// Finding: Δ2max 0.1 on the loaded cart was applied without a word (and the cart then
/// crossed). Narrower uncertainty bounds stay allowed, but the edit's event says what the
/// robust rows now cover; widening them says nothing more.
#[test]
fn narrowing_the_uncertainty_bounds_is_applied_with_a_warning() {
    let rig = Rig::sim_case(2).expect("case 2");
    let profile = Profile::embedded_default().expect("profile");
    let script = "[[step]]\nat = 0.1\nset = { delta2_max = 0.1 }\n[[step]]\nat = 0.2\nset = { delta2_max = 0.6 }\n";
    let (engine, _h) = sim_engine(&rig, &profile, opts(0.3, script), Box::new(ManualClock::default())).expect("engine");
    let summary = engine.run().expect("runs");
    let edits: Vec<&str> =
        summary.events.iter().filter(|e| e.kind == EventKind::Edited).map(|e| e.message.as_str()).collect();
    assert_eq!(edits.len(), 2, "{edits:?}");
    assert!(edits[0].contains("narrower uncertainty") && edits[0].contains("Δ2 ∈ [-0.1, 0.1]"), "{edits:?}");
    assert!(!edits[1].contains("narrower"), "widening is not a warning: {edits:?}");
}

/// Review finding: after an e-stop, a rig that went silent made the loop trip its watchdog
/// again on every pass with a zero deadline (the e-stop stays latched, so the state never
/// read "watchdog"): a flat-out spin of zero commands and events. One trip, then one zero
/// command a period; the e-stop stays latched when samples come back.
#[test]
fn an_e_stopped_rig_that_goes_silent_trips_once_and_does_not_spin() {
    let (engine, log) = flaky_engine(300, None, "[[step]]\nat = 0.05\narm = true\n[[step]]\nat = 0.1\nestop = true\n");
    let summary = engine.run().expect("runs (a spin on the manual clock would never end)");
    let trips = summary.events.iter().filter(|e| e.kind == EventKind::WatchdogTrip).count();
    assert_eq!(trips, 1, "{:?}", summary.events);
    let log = log.0.lock().expect("log").clone();
    let after = log.iter().filter(|(_, c)| c.seq == 300 && !c.armed).count();
    assert!((600..=720).contains(&after), "one zero command a period over the 0.7 s of silence, got {after}");
    assert!(
        log.iter().skip_while(|(_, c)| c.seq != 100 || c.armed).all(|(_, c)| !c.armed),
        "never driven after the e-stop"
    );
}
