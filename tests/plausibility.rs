//! Physical plausibility: values that passed validation and then drove the cart wrongly, or
//! hung the console inside one tick, are refused with the file, the key and the range — one
//! test per finding. And the files the console reads must be regular files.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use cartlab::config::Profile;
use cartlab::config::profile::DEFAULT_PROFILE_TOML;
use cartlab::rig::Rig;
use cartlab::session::SessionConfig;

const SERIAL_RIG: &str = include_str!("../rigs/ecp210-serial.toml");
const CASE6: &str = include_str!("../rigs/sim-case6.toml");

fn with(base: &str, old: &str, new: &str) -> String {
    assert_eq!(base.matches(old).count(), 1, "`{old}` must occur once");
    base.replacen(old, new, 1)
}

fn profile_error(old: &str, new: &str) -> String {
    let err = Profile::parse(Path::new("p.toml"), &with(DEFAULT_PROFILE_TOML, old, new)).expect_err("refused");
    err.to_string()
}

fn rig_error(base: &str, old: &str, new: &str) -> String {
    Rig::parse(Path::new("r.toml"), &with(base, old, new)).expect_err("refused").to_string()
}

fn assert_names(err: &str, file: &str, key: &str, fragment: &str) {
    assert!(err.starts_with(&format!("{file}: `{key}`:")), "wrong file or key: {err}");
    assert!(err.contains(fragment), "no `{fragment}` in: {err}");
}

#[test]
fn profile_force_bounds_of_1e308_are_refused() {
    let e = profile_error("u_max = 50.0", "u_max = 1e308");
    assert_names(&e, "p.toml", "limits.u_max", "within ±1e3 N");
    let e = profile_error("u_min = -50.0", "u_min = -1e308");
    assert_names(&e, "p.toml", "limits.u_min", "within ±1e3 N");
}

#[test]
fn profile_poles_of_1e6_are_refused() {
    let e = profile_error("poles = [90.0, 150.0]", "poles = [1e6, 1e6]");
    assert_names(&e, "p.toml", "barrier.poles", "at most 1e4 1/s");
}

#[test]
fn profile_q_diag_of_1e308_names_the_file_and_key() {
    let e = profile_error("q_diag = [1.0e4, 1.0e4]", "q_diag = [1e308, 1e308]");
    assert_names(&e, "p.toml", "clf.q_diag", "at most 1e12");
}

#[test]
fn profile_loop_rates_that_never_end_a_tick_or_run_a_million_in_none_are_refused() {
    for rate in ["1e-9", "1e9"] {
        let e = profile_error("loop_rate_hz = 1000.0", &format!("loop_rate_hz = {rate}"));
        assert_names(&e, "p.toml", "loop_rate_hz", "from 1 to 20000 Hz");
    }
}

#[test]
fn a_profile_x_max_beyond_the_rigs_travel_limit_refuses_the_session() {
    let profile = Profile::parse(Path::new("p.toml"), &with(DEFAULT_PROFILE_TOML, "x_max = 0.01", "x_max = 0.05"))
        .expect("a valid profile on its own");
    let cfg = SessionConfig::new(Rig::sim_case(1).expect("case"), profile, 1000.0);
    let e = cfg.build(None).err().expect("refused").to_string();
    assert_names(&e, "p.toml", "targets.x_max", "5.00 cm is at or beyond the travel limit x_hard_m = 3.00 cm");
}

/// Issue 26: an x_max below the cart's start (x1 = 0), on its edge, or no plausible length is
/// refused at load naming the key; one built in code is refused when its session starts; the
/// least accepted value loads.
#[test]
fn a_profile_x_max_not_above_the_start_is_refused_at_load_and_at_the_start() {
    for bad in ["-0.01", "0.0", "1e-320", "0.0004"] {
        let e = profile_error("x_max = 0.01", &format!("x_max = {bad}"));
        assert_names(&e, "p.toml", "targets.x_max", "does not lie at least 0.5 mm above the cart's start");
    }
    assert!(Profile::parse(Path::new("p.toml"), &with(DEFAULT_PROFILE_TOML, "x_max = 0.01", "x_max = 0.0005")).is_ok());
    let mut profile = Profile::embedded_default().expect("profile");
    profile.x_max = -0.01;
    let e = SessionConfig::new(Rig::sim_case(1).expect("case"), profile, 1000.0).build(None).err().expect("refused");
    assert!(e.to_string().contains("targets.x_max") && e.to_string().contains("above the cart's start"), "{e}");
}

#[test]
fn rig_counts_per_m_of_1e_300_are_refused() {
    let e = rig_error(SERIAL_RIG, "counts_per_m = [226628.9]", "counts_per_m = [1e-300]");
    assert_names(&e, "r.toml", "encoder.counts_per_m", "1e2 to 1e9 counts/m");
}

#[test]
fn a_serial_rig_at_1200_baud_for_1khz_is_refused() {
    let e = rig_error(SERIAL_RIG, "baud = 921600", "baud = 1200");
    assert_names(
        &e,
        "r.toml",
        "serial.baud",
        "1200 baud cannot carry 26-byte Samples at 1000 Hz: needs at least 325000",
    );
    // 460 800 baud carries 1 kHz (rigs/README.md's table).
    Rig::parse(Path::new("r.toml"), &with(SERIAL_RIG, "baud = 921600", "baud = 460800")).expect("460800 is enough");
}

#[test]
fn rig_substeps_of_1e12_hz_are_refused() {
    let e = rig_error(CASE6, "substep_hz = 10000.0", "substep_hz = 1e12");
    assert_names(&e, "r.toml", "sim.plant", "at most 1e6 Hz");
}

#[test]
fn random_pushes_every_picosecond_are_refused() {
    let pushes = "\n[sim.disturbances.random_pushes]\ncart = 1\nmean_interval_s = 1e-12\nmax_force_n = 5.0\nduration_s = 0.05\nseed = 3\n";
    let e = Rig::parse(Path::new("r.toml"), &format!("{CASE6}{pushes}")).expect_err("refused").to_string();
    assert_names(&e, "r.toml", "sim.disturbances", "at least 1e-3 s");
    let fine = pushes.replace("1e-12", "0.5");
    Rig::parse(Path::new("r.toml"), &format!("{CASE6}{fine}")).expect("two pushes a second is fine");
}

/// A FIFO given as a profile blocked the console for ever; so would one given as a rig, a
/// script or a recording. Each is refused at once, naming the file.
#[test]
fn a_fifo_given_for_any_file_is_refused_at_once() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plausibility-fifo");
    std::fs::create_dir_all(&dir).expect("dir");
    let fifo = dir.join("fifo");
    let _ = std::fs::remove_file(&fifo);
    let c = std::ffi::CString::new(fifo.to_str().expect("utf-8 path")).expect("path");
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    let f = fifo.to_str().expect("path");
    for args in [
        vec!["run", "--profile", f, "--headless", "--duration", "0.1", "--lock-step"],
        vec!["run", "--rig", f, "--headless", "--duration", "0.1", "--lock-step"],
        vec!["run", "--script", f, "--headless", "--duration", "0.1", "--lock-step"],
        vec!["info", f],
        vec!["export", f, "--csv", "/dev/null"],
    ] {
        let t0 = Instant::now();
        let mut child =
            common::cartlab().args(&args).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("spawn");
        let status = loop {
            if let Some(s) = child.try_wait().expect("wait") {
                break s;
            }
            if t0.elapsed() > Duration::from_secs(10) {
                let _ = child.kill();
                panic!("{args:?} blocked on the FIFO");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().expect("stderr"), &mut err).expect("stderr");
        assert!(!status.success(), "{args:?}");
        assert!(err.contains(f) && err.contains("regular file"), "{args:?}: {err}");
    }
}

/// Invalid UTF-8 reported its OS text twice and no line; a duplicate key named the line but not
/// the key.
#[test]
fn invalid_utf8_names_its_line_once_and_a_duplicate_key_names_the_key() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plausibility-text");
    std::fs::create_dir_all(&dir).expect("dir");
    let bad = dir.join("bad-utf8.toml");
    std::fs::write(&bad, b"controller = \"robust-cbf-clf-qp\"\nsolver = \"\xff\"\n").expect("write");
    let e = Profile::load(&bad).expect_err("refused").to_string();
    assert!(e.ends_with("`line 2`: is not valid UTF-8 (a bad byte at column 11)"), "{e}");
    let out = common::cartlab()
        .args(["run", "--headless", "--duration", "0.1", "--lock-step", "--profile"])
        .arg(&bad)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.matches("UTF-8").count(), 1, "once: {stderr}");
    let dup = with(DEFAULT_PROFILE_TOML, "solver = \"clarabel\"", "solver = \"clarabel\"\nsolver = \"exact\"");
    let e = Profile::parse(Path::new("p.toml"), &dup).expect_err("duplicate").to_string();
    assert!(e.contains("duplicate key `solver`") && e.contains("line "), "{e}");
}
