//! Rig loading: every invalid rig file is rejected with the offending key and a reason (one
//! fixture per defect under `tests/fixtures/rigs/`, each a copy of `rigs/sim-case4.toml` — two
//! carts — with exactly one defect), the six shipped rig files load and agree with the embedded
//! cases, and an unknown case number is an error that names it.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use cartlab::rig::{BackendKind, LinkSpec, Rig};

/// The base of every fixture.
const CASE4: &str = include_str!("../rigs/sim-case4.toml");

fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn fixture(name: &str) -> PathBuf {
    repo_path("tests/fixtures/rigs").join(name)
}

/// One invalid fixture: the key the error must name and a fragment of the reason it must give.
/// The plant's own validation (`PlantParams::validate`, `Disturbances::validate`) is reported
/// under `sim.plant` / `sim.disturbances`, its text naming the field; for those the fragment
/// is that field.
struct Case {
    file: &'static str,
    key: &'static str,
    reason: &'static str,
}

const fn case(file: &'static str, key: &'static str, reason: &'static str) -> Case {
    Case { file, key, reason }
}

const CASES: &[Case] = &[
    // Structure: unknown, missing and mistyped keys, TOML syntax.
    case("unknown-key-top.toml", "colour", "unknown field `colour`"),
    case("unknown-key-dac.toml", "dac.offset_v", "unknown field `offset_v`"),
    case("unknown-key-cart.toml", "sim.plant.carts[1].friction_n", "unknown field `friction_n`"),
    case("missing-key.toml", "dac.full_scale_v", "missing field"),
    case("missing-key-cart.toml", "sim.plant.carts[1].damping_n_s_per_m", "missing field"),
    case("wrong-type.toml", "dac.bits", "invalid type"),
    case("syntax-error.toml", "line 22", "must be quoted"),
    // Backend.
    case("unknown-backend.toml", "backend", "unknown backend `ethercat`"),
    case("sim-missing.toml", "sim", "needs a [sim] table"),
    case("sim-on-serial.toml", "sim", "only a backend = \"sim\" rig has a [sim] table"),
    // Encoder channels.
    case("counts-per-m-negative.toml", "encoder.counts_per_m", "> 0"),
    case("sign-two.toml", "encoder.sign", "must be 1 or -1, got 2"),
    case("sign-count.toml", "encoder.sign", "one sign per channel (2), got 1"),
    case("channels-vs-carts.toml", "encoder.counts_per_m", "one encoder channel per cart (2), got 1"),
    // DAC, estimator, safety.
    case("dac-bits-40.toml", "dac.bits", "got 40"),
    case("n-per-volt-zero.toml", "dac.n_per_volt", "> 0, got 0"),
    case("velocity-cutoff-nan.toml", "estimator.velocity_cutoff_hz", "finite"),
    case("x-hard-negative.toml", "safety.x_hard_m", "> 0, got -0.03"),
    case("watchdog-zero.toml", "safety.watchdog_periods", "must be 1 to 1000 periods, got 0"),
    case("watchdog-too-long.toml", "safety.watchdog_periods", "must be 1 to 1000 periods, got 5000"),
    // [failsafe] (bridge rigs only).
    case(
        "failsafe-force-above-limit.toml",
        "failsafe.brake_force_n",
        "must not exceed dac.force_limit_n = 50 N, got 80",
    ),
    case("failsafe-brake-max-zero.toml", "failsafe.brake_max_s", "must be 0.001 to 60 s, got 0"),
    case("failsafe-on-sim.toml", "failsafe", "only a bridge rig (serial or udp) has a [failsafe] table"),
    // [sim] scalars.
    case("compute-delay-two.toml", "sim.compute_delay_ticks", "must be 0 or 1, got 2"),
    case("encoder-noise-negative.toml", "sim.encoder_noise_counts_rms", "≥ 0"),
    case("end-stop-inside-limit.toml", "sim.plant.end_stop_m", "beyond the software travel limit"),
    // The plant's own validation.
    case("cart-mass-zero.toml", "sim.plant", "carts[0].mass_kg"),
    case("substep-1khz.toml", "sim.plant", "substep_hz"),
    case("coupling-count.toml", "sim.plant", "coupling_n_per_m"),
    case("push-no-such-cart.toml", "sim.disturbances", "pushes[0].cart"),
];

/// Loads one fixture and returns what is wrong with the error it gives, if anything.
fn check(c: &Case) -> Result<String, String> {
    let path = fixture(c.file);
    let err = match Rig::load(&path) {
        Ok(_) => return Err("loaded without error".into()),
        Err(e) => e,
    };
    let shown = err.to_string();
    let mut problems = Vec::new();
    if err.key() != Some(c.key) {
        problems.push(format!("key {:?}, expected {:?}", err.key(), c.key));
    }
    if !shown.contains(c.file) {
        problems.push("message does not name the file".into());
    }
    let reason = err.key().and_then(|k| shown.split_once(&format!("`{k}`: "))).map_or("", |(_, r)| r);
    if reason.trim().is_empty() {
        problems.push("message gives no reason".into());
    }
    if !reason.contains(c.reason) {
        problems.push(format!("reason does not mention {:?}", c.reason));
    }
    if problems.is_empty() { Ok(shown) } else { Err(format!("{}\n      got: {shown}", problems.join("; "))) }
}

#[test]
fn every_invalid_fixture_is_rejected_with_its_key_and_a_reason() {
    let mut failures = Vec::new();
    for c in CASES {
        match check(c) {
            Ok(shown) => println!("ok   {:<28} {shown}", c.file),
            Err(why) => failures.push(format!("  {}: {why}", c.file)),
        }
    }
    assert!(failures.is_empty(), "{} of {} fixtures failed:\n{}", failures.len(), CASES.len(), failures.join("\n"));
}

#[test]
fn every_fixture_file_is_in_the_table() {
    let listed: BTreeSet<&str> = CASES.iter().map(|c| c.file).collect();
    assert_eq!(listed.len(), CASES.len(), "a fixture is listed twice");
    let on_disk: BTreeSet<String> = std::fs::read_dir(repo_path("tests/fixtures/rigs"))
        .expect("fixture directory")
        .map(|e| e.expect("dir entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    let unlisted: Vec<&String> = on_disk.iter().filter(|n| !listed.contains(n.as_str())).collect();
    let missing: Vec<&&str> = listed.iter().filter(|n| !on_disk.contains(**n)).collect();
    assert!(unlisted.is_empty() && missing.is_empty(), "not in CASES: {unlisted:?}; no such file: {missing:?}");
}

#[test]
fn every_fixture_is_the_base_rig_with_one_defect() {
    // Without the defect each fixture would load: the base itself must.
    let base = Rig::load(&repo_path("rigs/sim-case4.toml")).expect("rigs/sim-case4.toml loads");
    assert_eq!(base.sim.as_ref().map(|s| s.plant.carts.len()), Some(2));
    for c in CASES {
        let text = std::fs::read_to_string(fixture(c.file)).expect("fixture readable");
        assert!(text.starts_with("# INVALID test fixture"), "{}: no header saying what is wrong", c.file);
    }
}

#[test]
fn a_missing_file_names_the_file() {
    let path = fixture("no-such-rig.toml");
    let err = Rig::load(&path).unwrap_err();
    assert_eq!(err.key(), None);
    let shown = err.to_string();
    assert!(shown.contains("no-such-rig.toml") && shown.contains("cannot read"), "{shown}");
}

#[test]
fn shipped_rig_files_load_and_equal_the_embedded_cases() {
    let mut failures = Vec::new();
    for n in 1..=6 {
        let name = format!("sim-case{n}.toml");
        let path = repo_path("rigs").join(&name);
        let loaded = match Rig::load(&path) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{name}: {e}"));
                continue;
            }
        };
        let embedded = match Rig::sim_case(n) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("sim_case({n}): {e}"));
                continue;
            }
        };
        if loaded.source != path {
            failures.push(format!("{name}: source {:?}, expected {path:?}", loaded.source));
        }
        if embedded.source != Path::new(&format!("embedded:{name}")) {
            failures.push(format!("sim_case({n}): source {:?}", embedded.source));
        }
        if loaded.backend != BackendKind::Sim || loaded.sim.is_none() {
            failures.push(format!("{name}: not a simulated rig"));
        }
        let same_source = Rig { source: embedded.source.clone(), ..loaded };
        if same_source != embedded {
            failures
                .push(format!("{name} differs from sim_case({n}):\n  file: {same_source:?}\n  embedded: {embedded:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn sim_case_out_of_range_names_the_case() {
    for n in [0usize, 7] {
        let err = match Rig::sim_case(n) {
            Ok(r) => panic!("sim_case({n}) loaded {:?}", r.name),
            Err(e) => e,
        };
        let shown = err.to_string();
        assert_eq!(err.key(), Some("case"), "{shown}");
        assert!(shown.contains(&format!("case {n}")), "sim_case({n}) does not name the case: {shown}");
        assert!(shown.contains("1 to 6"), "sim_case({n}) does not give the valid range: {shown}");
    }
}

/// `CASE4` with `old` (which must occur exactly once) replaced by `new`.
fn case4_with(old: &str, new: &str) -> String {
    assert_eq!(CASE4.matches(old).count(), 1, "`{old}` must occur once in rigs/sim-case4.toml");
    CASE4.replacen(old, new, 1)
}

fn parse(text: &str) -> Result<Rig, cartlab::config::ConfigError> {
    Rig::parse(Path::new("inline.toml"), text)
}

#[test]
fn optional_keys_take_the_documented_defaults() {
    // rigs/README.md: sign +1 per channel, watchdog_periods 3, compute_delay_ticks 0,
    // encoder_noise_counts_rms 0, encoder_seed 0, no disturbances, end stops at ±5 cm, static
    // friction 1.5 × coulomb_n.
    let mut text = CASE4.to_string();
    for line in [
        "sign = [1, 1]\n",
        "watchdog_periods = 3\n",
        "compute_delay_ticks = 0\n",
        "encoder_noise_counts_rms = 0.0\n",
        "encoder_seed = 1\n",
        "end_stop_m = 0.05           # hard stops at ±5 cm, beyond the 3 cm software limit\n",
    ] {
        assert_eq!(text.matches(line).count(), 1, "{line:?}");
        text = text.replacen(line, "", 1);
    }
    let static_line = "static_n = 0.45             # breakaway friction, 1.5 × coulomb_n\n";
    assert_eq!(text.matches(static_line).count(), 2, "one per cart");
    text = text.replace(static_line, "");
    let r = parse(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.conv.sign, [1.0; 3]);
    assert_eq!(r.watchdog_periods, 3);
    let sim = r.sim.expect("simulated");
    assert_eq!((sim.compute_delay_ticks, sim.encoder_noise_counts_rms, sim.encoder_seed), (0, 0.0, 0));
    assert_eq!(sim.disturbances, cartlab::plant::Disturbances::default());
    assert_eq!(sim.plant.end_stop_m, cartlab::plant::DEFAULT_END_STOP_M);
    assert!(sim.plant.carts.iter().all(|c| c.static_n.is_none() && c.static_friction_n() == 1.5 * c.coulomb_n));
}

#[test]
fn a_bridge_rig_loads_without_a_sim_table() {
    let cut = CASE4.find("\n[sim]\n").expect("[sim] in case 4");
    let tables = [
        ("serial", BackendKind::Serial, "[serial]\nport = \"/dev/ttyUSB0\"\nbaud = 460800\nsample_rate_hz = 500\n"),
        (
            "udp",
            BackendKind::Udp,
            "[udp]\nbind = \"0.0.0.0:50001\"\npeer = \"10.0.0.2:50000\"\nsample_rate_hz = 2000\n",
        ),
    ];
    for (backend, kind, table) in tables {
        let text = CASE4[..cut + 1].replacen("backend = \"sim\"", &format!("backend = \"{backend}\""), 1) + table;
        let r = parse(&text).unwrap_or_else(|e| panic!("{backend}: {e}"));
        assert_eq!((r.backend, r.sim.is_none(), r.conv.channels), (kind, true, 2), "{backend}");
        let link = r.link.expect("a bridge rig has a link");
        assert_eq!(link.sample_rate_hz(), if backend == "serial" { 500 } else { 2000 });
    }
}

#[test]
fn the_shipped_bridge_rigs_load_with_their_links() {
    let serial = Rig::load(&repo_path("rigs/ecp210-serial.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        serial.link,
        Some(LinkSpec::Serial { port: Some("/dev/ttyACM0".into()), baud: 921_600, sample_rate_hz: 1000 })
    );
    let daq = Rig::load(&repo_path("rigs/ecp210-daq.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        daq.link,
        Some(LinkSpec::Udp {
            bind: "0.0.0.0:50001".parse().expect("addr"),
            peer: "192.168.1.50:50000".parse().expect("addr"),
            sample_rate_hz: 1000
        })
    );
    // Both describe the same hardware as the simulated cases, so the emulator's integers
    // mean the same thing to the console.
    let sim = Rig::sim_case(2).expect("case 2");
    assert_eq!(serial.conv, sim.conv);
    assert_eq!(daq.conv, sim.conv);
}

#[test]
fn bridge_link_errors_name_the_key() {
    let serial = std::fs::read_to_string(repo_path("rigs/ecp210-serial.toml")).expect("readable");
    let daq = std::fs::read_to_string(repo_path("rigs/ecp210-daq.toml")).expect("readable");
    let cases: [(String, &str, &str); 6] = [
        (serial.replacen("baud = 921600", "baud = 300", 1), "serial.baud", "1200 to 12000000, got 300"),
        (serial.replacen("sample_rate_hz = 1000", "sample_rate_hz = 0", 1), "serial.sample_rate_hz", "got 0"),
        (serial.replacen("[serial]", "[serial_port]", 1), "serial_port", "unknown field"),
        (
            daq.replacen("peer = \"192.168.1.50:50000\"", "peer = \"daq.local\"", 1),
            "udp.peer",
            "`daq.local` is not an IP address with a port",
        ),
        (daq.replacen("backend = \"udp\"", "backend = \"serial\"", 1), "serial", "needs a [serial] table"),
        (serial.replacen("backend = \"serial\"", "backend = \"sim\"", 1), "sim", "needs a [sim] table"),
    ];
    for (text, key, reason) in cases {
        let e = parse(&text).expect_err(key).to_string();
        assert!(e.contains(&format!("`{key}`")) && e.contains(reason), "{key}: {e}");
    }
}

#[test]
fn the_ends_of_the_dac_bits_range_load_and_convert() {
    // rigs/README.md documents dac.bits as 2 to 32, which is what the loader accepts; a rig
    // the loader accepts must not panic when the console converts a force.
    for bits in [2u32, 32] {
        let r = parse(&case4_with("bits = 16", &format!("bits = {bits}"))).unwrap_or_else(|e| panic!("{bits}: {e}"));
        let c = r.conv;
        let (lo, hi) = std::panic::catch_unwind(|| (c.force_to_dac(-1e12), c.force_to_dac(1e12)))
            .unwrap_or_else(|_| panic!("dac.bits = {bits}: force_to_dac panicked"));
        let half = 1i64 << (bits - 1);
        // force_limit_n (50 N) is below the DAC's full scale (55 N): the code is the largest
        // within the limit, never one past it (at 2 bits the nearest code to 50 N is 55 N).
        let at_limit = (50.0 / c.n_per_volt * c.dac_counts_per_volt()).floor() as i64;
        assert!(c.dac_to_force(hi).abs() <= 50.0 && c.dac_to_force(lo).abs() <= 50.0, "dac.bits = {bits}");
        let expected = ((-at_limit).clamp(-half, half - 1), at_limit.clamp(-half, half - 1));
        assert_eq!((i64::from(lo), i64::from(hi)), expected, "dac.bits = {bits}");
    }
}
