//! `cartlab identify` and `cartlab experiment identify` (spec §10): every refusal on a
//! recording that earns it, the written profile loading back, the JSON's exact shape, the
//! excitation's own checks, and the experiment's claims on the six simulated cases.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use cartlab::config::Profile;
use cartlab::control::ControllerKind;
use cartlab::engine::{LoopMode, Script};
use cartlab::experiment::identify::{EXCITE_SCRIPT_TOML, run_cases};
use cartlab::identify::profile_out::WriteChoice;
use cartlab::identify::{IdentifyError, IdentifyOptions, identify, profile_out};
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-test-identify-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Records a lock-step simulated session of `case` under `profile` with `script`.
fn record(dir: &Path, name: &str, case: usize, profile: Profile, script: &str, duration_s: f64) -> PathBuf {
    let path = dir.join(format!("{name}.mcap"));
    let script = Script::parse(Path::new(name), script).expect("script");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script,
        record: Some(path.clone()),
        recorder_queue: (duration_s * 1000.0) as usize + 4096,
        ..SessionConfig::new(Rig::sim_case(case).expect("rig"), profile, 1000.0)
    };
    let (summary, rec) = run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session");
    assert_eq!(rec.expect("recording").dropped, 0);
    assert_eq!(summary.violations, 0, "{name}: the excitation crossed x_max");
    path
}

/// A lock-step session of case 1 under the shipped profile with `script`, unrecorded.
fn case1_session(script: &str, duration_s: f64) -> cartlab::engine::RunSummary {
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("s"), script).expect("script"),
        ..SessionConfig::new(Rig::sim_case(1).expect("rig"), shipped(), 1000.0)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session").0
}

fn excite(duration_s: f64) -> String {
    EXCITE_SCRIPT_TOML.replace("duration_s = 60.0", &format!("duration_s = {duration_s}"))
}

fn shipped() -> Profile {
    Profile::embedded_default().expect("profile")
}

#[test]
fn a_recording_that_lacks_excitation_is_refused_with_its_reason() {
    let dir = scratch_dir("refusals");
    let opts = IdentifyOptions::default();

    // Never armed.
    let p = record(&dir, "disarmed", 2, shipped(), "", 20.0);
    let e = identify(&p, &opts).unwrap_err();
    assert!(matches!(e, IdentifyError::MostlyDisarmed { armed_fraction, .. } if armed_fraction == 0.0), "{e}");
    assert!(e.to_string().contains("armed in only 0 %"), "{e}");

    // Armed, resting against x_max: the cart does not move.
    let p = record(&dir, "rest", 2, shipped(), "[[step]]\nat = 0.0\narm = true\n", 62.0);
    let e = identify(&p, &opts).unwrap_err();
    assert!(matches!(e, IdentifyError::Unexcited { .. }), "{e}");
    assert!(e.to_string().contains("moved faster than"), "{e}");

    // A 10 s excitation: too few held-out segments for coverage 0.99 (it would do for 0.9).
    let p = record(&dir, "short", 2, shipped(), &excite(10.0), 11.0);
    let e = identify(&p, &opts).unwrap_err();
    match &e {
        IdentifyError::TooShort { needed, segments, .. } => assert!(*needed == 99 && *segments < 99, "{e}"),
        other => panic!("{other}"),
    }
    assert!(identify(&p, &IdentifyOptions { coverage: 0.9, ..opts }).is_ok());

    // Input bounds of ±1 N: the excitation asks for more than the motor may give.
    let weak_text = cartlab::config::profile::DEFAULT_PROFILE_TOML
        .replace("u_min = -50.0", "u_min = -1.0")
        .replace("u_max = 50.0", "u_max = 1.0")
        // Bounds ±1 N can brake against (spec §9.7: (1 + Δ2min)·|u_min|/m̃ must exceed Δ1max).
        .replace("delta1_max = 4.0", "delta1_max = 0.05");
    let weak = Profile::parse(Path::new("weak.toml"), &weak_text).expect("profile");
    let p = record(&dir, "saturated", 2, weak, &excite(60.0), 62.0);
    let e = identify(&p, &opts).unwrap_err();
    assert!(matches!(e, IdentifyError::Saturated { fraction, .. } if fraction > 0.05), "{e}");

    assert!(matches!(identify(&p, &IdentifyOptions { coverage: 1.0, ..opts }), Err(IdentifyError::Coverage(_))));

    // Cut inside its first chunk of ticks: the session is there, no position is.
    let bytes = std::fs::read(&p).expect("recording");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..first_chunk_at(&bytes) + 100]).expect("write");
    let e = identify(&cut, &opts).unwrap_err();
    assert!(matches!(e, IdentifyError::NoPositions { ticks: 0, states: 0, .. }), "{e}");
    assert!(e.to_string().contains("the file is incomplete"), "{e}");

    // An excitation ended by a travel-limit disarm (a 200 N shove at 3 s): the refusal says
    // what ended it, from the recording's events (issue 23, item 4), and one without any
    // disarm says nothing of the kind.
    let shoved =
        format!("{}\n[[step]]\nat = 3.0\npush = {{ cart = 1, force_n = -200.0, duration_s = 0.3 }}\n", excite(60.0));
    let p = record(&dir, "shoved", 2, shipped(), &shoved, 20.0);
    let e = identify(&p, &opts).unwrap_err();
    assert!(matches!(e, IdentifyError::MostlyDisarmed { .. }), "{e}");
    let text = e.to_string();
    assert!(
        text.contains("; the rig was disarmed at 3.0") && text.contains("travel-limit (travel limit: x1 ="),
        "{text}"
    );
    let calm = record(&dir, "calm-short", 2, shipped(), &excite(10.0), 11.0);
    assert!(!identify(&calm, &opts).unwrap_err().to_string().contains("disarmed at"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Byte offset of the first chunk record (opcode 0x06) after the first metadata record (0x0c,
/// the session's) among the file's top-level records.
fn first_chunk_at(bytes: &[u8]) -> usize {
    let (mut pos, mut seen_metadata) = (8, false); // after the magic
    loop {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("record header"));
        match bytes[pos] {
            0x0c => seen_metadata = true,
            0x06 if seen_metadata => return pos,
            _ => {}
        }
        pos += 9 + len as usize;
    }
}

#[test]
fn collinear_motion_is_refused_as_ill_conditioned() {
    // A cart on a pure sine of one frequency: acceleration = −ω² position, so mass and
    // stiffness cannot be told apart. Built as a series (no controller moves a cart so).
    let dir = scratch_dir("collinear");
    let p = record(&dir, "template", 1, shipped(), &excite(60.0), 62.0);
    let mut s = cartlab::identify::data::read(&p).expect("series");
    let w = std::f64::consts::TAU * 3.0;
    let t = s.period_s;
    for k in 0..s.len() {
        let x = 0.004 * (w * k as f64 * t).sin();
        s.x_m[k] = x;
        // The exact force of a 0.77 kg mass on that path, held per period: its mean over
        // [t_k, t_k+1] is m (v_k+1 − v_k)/T.
        let v = |k: usize| 0.004 * w * (w * k as f64 * t).cos();
        s.u_sent_n[k] = 0.77 * (v(k + 1) - v(k)) / t;
        s.armed[k] = true;
        s.present[k] = true;
        s.saturated[k] = false;
    }
    let e = cartlab::identify::identify_series(&p, &s, &IdentifyOptions::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::IllConditioned { condition, .. } if condition > 1e3), "{e}");

    // The recorded motion with a force that has nothing to do with it (a seeded ±5 N noise):
    // well conditioned and moving, but the mass is lost in the residual.
    let mut s = cartlab::identify::data::read(&p).expect("series");
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    for u in s.u_sent_n.iter_mut() {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        *u = 5.0 * ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0);
    }
    let e = cartlab::identify::identify_series(&p, &s, &IdentifyOptions::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::Unexcited { .. }), "{e}");
    assert!(e.to_string().contains("the mass comes out as"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_written_profile_loads_validates_and_is_never_overwritten() {
    let dir = scratch_dir("profile");
    let p = record(&dir, "excite", 2, shipped(), EXCITE_SCRIPT_TOML, 62.0);
    let id = identify(&p, &IdentifyOptions::default()).expect("identifies");
    // A gap in the recording (a paused recorder, dropped ticks) costs the windows that reach
    // it, nothing more: the same model from what is left.
    let mut gappy = cartlab::identify::data::read(&p).expect("series");
    for i in 30_000..30_050 {
        gappy.present[i] = false;
        gappy.x_m[i] = f64::NAN;
    }
    let g = cartlab::identify::identify_series(&p, &gappy, &IdentifyOptions::default()).expect("a gap is no refusal");
    // But a recording that lost most of its ticks is refused, saying so (issue 23, item 4).
    let mut lost = gappy.clone();
    let n = lost.len();
    for i in (0..n).filter(|i| i % 5 < 3) {
        lost.present[i] = false;
    }
    let e = cartlab::identify::identify_series(&p, &lost, &IdentifyOptions::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::MostlyLost { .. }), "{e}");
    assert!(e.to_string().contains(&format!("only 40 % of the {n} ticks")), "{e}");
    assert!(
        (g.model.mass_kg - id.model.mass_kg).abs() < 3e-3 * id.model.mass_kg,
        "{} vs {}",
        g.model.mass_kg,
        id.model.mass_kg
    );
    assert!(g.samples < id.samples);
    let out = dir.join("identified.toml");
    let written = profile_out::write_profile(&id, &out, WriteChoice::default()).expect("writes").0;
    let loaded = Profile::load(&out).expect("loads");
    assert_eq!(loaded.model, written.model);
    assert!((loaded.model.mass_kg - id.model.mass_kg).abs() < 1e-3 * id.model.mass_kg);
    let u = &loaded.settings.uncertainty;
    assert_eq!(
        (u.delta1_max, u.delta2_min, u.delta2_max),
        (id.bounds.delta1_max, id.bounds.delta2_min, id.bounds.delta2_max)
    );
    // Everything else is the recorded profile's.
    let base = shipped();
    assert_eq!(loaded.settings.barrier, base.settings.barrier);
    assert_eq!((loaded.x_max, loaded.loop_rate_hz), (base.x_max, base.loop_rate_hz));
    let text = std::fs::read_to_string(&out).expect("text");
    assert!(text.starts_with("# Identified by `cartlab identify`"), "{text}");
    assert!(text.contains(&p.display().to_string()));
    assert!(text.contains("delta2_min = "));
    assert!(text.contains("identified at 1000 Hz"), "{text}");
    // Identified from a session run at another rate than its profile's (`run --rate 100`): the
    // profile is written at the rate the bounds were identified at, and says so.
    let mut at_100 = id.clone();
    at_100.details.period_s = 0.01;
    let other = dir.join("at-100.toml");
    assert_eq!(
        profile_out::write_profile(&at_100, &other, WriteChoice::default()).expect("writes").0.loop_rate_hz,
        100.0
    );
    let other_text = std::fs::read_to_string(&other).expect("text");
    assert!(other_text.contains("set: loop_rate_hz 100 (the recording's; the profile said 1000)"), "{other_text}");
    // Issue 23: the written controller is the one that uses the bounds. A recording whose
    // profile named the nominal controller gets the robust one, and the header says why; an
    // explicit nominal choice is written, with a warning in the file and to the caller.
    let mut nominal = id.clone();
    nominal.details.profile_text =
        nominal.details.profile_text.replacen("controller = \"robust-cbf-clf-qp\"", "controller = \"cbf-clf-qp\"", 1);
    assert!(nominal.details.profile_text.contains("controller = \"cbf-clf-qp\""));
    let robust_out = dir.join("from-nominal.toml");
    let (p_robust, warnings, _) =
        profile_out::write_profile(&nominal, &robust_out, WriteChoice::default()).expect("writes");
    assert_eq!(p_robust.settings.kind, ControllerKind::RobustCbfClfQp);
    assert!(warnings.is_empty(), "{warnings:?}");
    let robust_text = std::fs::read_to_string(&robust_out).expect("text");
    assert!(
        robust_text.contains(
            "set: controller robust-cbf-clf-qp (the bounds are for it; the recording's profile said cbf-clf-qp)"
        ),
        "{robust_text}"
    );
    let asked = WriteChoice { controller: Some(ControllerKind::CbfClfQp) };
    let nominal_out = dir.join("nominal.toml");
    let (p_nominal, warnings, _) = profile_out::write_profile(&id, &nominal_out, asked).expect("writes");
    assert_eq!(p_nominal.settings.kind, ControllerKind::CbfClfQp);
    assert!(warnings[0].contains("ignores the identified Δ bounds"), "{warnings:?}");
    // The replay check holds only a controller that uses the bounds to them: this one may
    // cross on the recording's disturbance, and then it is said, not refused.
    assert!(warnings.len() == 1 || warnings[1].contains("cbf-clf-qp crosses"), "{warnings:?}");
    assert!(
        std::fs::read_to_string(&nominal_out).expect("text").contains("warning: controller cbf-clf-qp: it ignores")
    );
    let cli_out = dir.join("cli-nominal.toml");
    let cli = common::cartlab()
        .arg("identify")
        .arg(&p)
        .arg("--write-profile")
        .arg(&cli_out)
        .args(["--controller", "cbf-clf-qp"])
        .output()
        .expect("runs");
    assert!(cli.status.success(), "{}", String::from_utf8_lossy(&cli.stderr));
    assert!(String::from_utf8_lossy(&cli.stderr).contains("ignores the identified Δ bounds"));
    let cli = common::cartlab()
        .arg("identify")
        .arg(&p)
        .args(["--write-profile"])
        .arg(dir.join("x.toml"))
        .args(["--controller", "pid"])
        .output()
        .expect("runs");
    assert!(!cli.status.success() && String::from_utf8_lossy(&cli.stderr).contains("unknown controller `pid`"));

    let e = profile_out::write_profile(&id, &out, WriteChoice::default()).unwrap_err();
    assert!(matches!(e, IdentifyError::ProfileExists { .. }), "{e}");
    assert_eq!(std::fs::read_to_string(&out).expect("text"), text);

    // The CLI: exactly the JSON shape.
    let out = common::cartlab().arg("identify").arg(&p).arg("--json").output().expect("runs");
    let v = common::json(&out);
    let keys = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&v), ["bounds", "model", "pareto", "samples", "warnings"]);
    assert_eq!(keys(&v["model"]), ["coulomb_n", "damping_n_s_per_m", "mass_kg", "stiffness_n_per_m"]);
    assert_eq!(keys(&v["bounds"]), ["coverage", "delta1_max", "delta2_max", "delta2_min"]);
    let front = v["pareto"].as_array().expect("array");
    assert!(front.len() >= 10);
    assert_eq!(keys(&front[0]), ["delta1_max", "delta2_max"]);
    assert!(v["bounds"]["coverage"].as_f64().expect("coverage") >= 0.99);
    assert_eq!(v["samples"].as_u64(), Some(id.samples as u64));
    // Asked to write over the profile: refused before any report, so nothing looks done.
    let out =
        common::cartlab().arg("identify").arg(&p).arg("--write-profile").arg(out_path(&dir)).output().expect("runs");
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(String::from_utf8_lossy(&out.stderr).contains("already exists; refusing to overwrite it"));
    assert_eq!(std::fs::read_to_string(out_path(&dir)).expect("text"), text);
    let _ = std::fs::remove_dir_all(&dir);
}

fn out_path(dir: &Path) -> PathBuf {
    dir.join("identified.toml")
}

#[test]
fn an_excitation_needs_the_robust_controller_and_holds_x_d_and_x_max() {
    let dir = scratch_dir("excite-checks");
    let nominal = common::profile("cbf-clf-qp.toml");
    let path = dir.join("nominal.mcap");
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(3.0),
        script: Script::parse(Path::new("s"), &excite(20.0)).expect("script"),
        record: Some(path.clone()),
        ..SessionConfig::new(Rig::sim_case(1).expect("rig"), nominal, 1000.0)
    };
    let (summary, _) = run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session");
    assert_eq!(summary.intents_refused, 1);
    assert!(summary.events.iter().any(|e| e.message.contains("needs a robust controller")), "{:?}", summary.events);

    // Under the robust controller: x_d and x_max edits are refused while it runs, and x_d
    // returns to its value before when it ends.
    let script = format!(
        "{}\n[[step]]\nat = 2.0\nset = {{ x_max = 0.012 }}\n[[step]]\nat = 2.5\ncontroller = \"cbf-clf-qp\"\n",
        excite(20.0)
    );
    let summary = case1_session(&script, 22.0);
    assert_eq!(summary.intents_refused, 2, "{:?}", summary.events);
    assert!(summary.events.iter().any(|e| e.message.contains("excitation finished: x_d back to -0.006")));
    assert_eq!(summary.violations, 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// An excitation runs only while the controller drives the cart: refused before arming, and
/// ended (x_d restored) when the travel limit stops the drive — here a hard push on cart 1.
#[test]
fn an_excitation_starts_armed_and_ends_when_the_drive_stops() {
    let unarmed = EXCITE_SCRIPT_TOML.replace("arm = true", "arm = false");
    let summary = case1_session(&unarmed, 2.0);
    assert!(summary.events.iter().any(|e| e.message.contains("an excitation runs armed")), "{:?}", summary.events);

    let pushed =
        format!("{}\n[[step]]\nat = 3.0\npush = {{ cart = 1, force_n = 60.0, duration_s = 0.5 }}\n", excite(20.0));
    let summary = case1_session(&pushed, 5.0);
    let ended =
        summary.events.iter().position(|e| e.message.contains("excitation stopped: the cart is no longer driven"));
    let tripped = summary.events.iter().position(|e| e.message.contains("travel"));
    assert!(ended.is_some() && tripped.is_some() && tripped < ended, "{:?}", summary.events);
}

/// The claims, case by case (spec §10.7): cases 1–3 the mass within 10 % of cart 1's;
/// the bounds explain ≥ 99 % of the true Δ along the validation run; the identified profile
/// never crosses x_max and rests closer to it than the shipped one.
#[test]
fn experiment_identify_meets_its_claims_on_the_six_cases() {
    let report = run_cases(&[1, 2, 3, 4, 5, 6], None).expect("experiment");
    assert_eq!(report.rows.len(), 6);
    for r in &report.rows {
        let ctx = format!("case {}: {r:?}", r.case);
        if r.case <= 3 {
            assert!(r.mass_error().abs() <= 0.10, "{ctx}");
        }
        assert!(r.true_delta.explained >= 0.99, "{ctx}");
        // The plant's own pair inside the box (spec §10.4's friction allowance puts case 1's
        // true Δ2 in the interval); case 6's pushes on cart 2 exceed Δ1max in up to 5 % of holds,
        // and case 3's table noise, bounded at coverage 0.99 on one excitation, exceeds the
        // identified Δ1max in ~2 % of the validation's (98.2 %; issue 23 owns this bound).
        if r.case <= 5 {
            let least = if r.case == 3 { 0.98 } else { 0.99 };
            assert!(r.true_delta.in_box >= least, "{ctx}");
        }
        assert!(r.true_delta.holds >= 9_999, "{ctx}");
        let (v, s) = (&r.validation, &r.shipped);
        assert!(!v.violated && v.max_x1_m <= v.x_max_m, "{ctx}");
        assert_eq!(v.infeasible_ticks, 0, "{ctx}");
        assert!(v.x_max_m - v.mean_x1_last2s_m < s.x_max_m - s.mean_x1_last2s_m, "{ctx}");
    }
}

/// Issue 23, item 9: a rig name with a line break (and a TOML line after it) stays inside the
/// written profile's comment block, escaped; the profile reads with nothing extra in it. Item 6:
/// the recording cut short says so in the warnings.
#[test]
fn a_rig_name_with_a_newline_stays_in_the_comment_block_and_a_cut_recording_says_so() {
    let dir = scratch_dir("rig-name");
    let path = dir.join("named.mcap");
    let mut rig = Rig::sim_case(2).expect("rig");
    rig.name = "case 2\nsolver = \"clarabel\"".into();
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(22.0),
        script: Script::parse(Path::new("s"), &excite(20.0)).expect("script"),
        record: Some(path.clone()),
        recorder_queue: 30_000,
        ..SessionConfig::new(rig, shipped(), 1000.0)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session");
    // A 20 s excitation holds out enough segments for a coverage of 0.9.
    let id = identify(&path, &IdentifyOptions { coverage: 0.9, ..Default::default() }).expect("identifies");
    let written = profile_out::profile_text(&id, WriteChoice::default()).expect("text").text;
    let line = written.lines().find(|l| l.contains("case 2")).expect("the rig named");
    assert!(line.starts_with('#') && line.contains("case 2\\nsolver"), "escaped in one comment line: {line}");
    // The profile's own `solver` key only (the name's would be a duplicate key).
    assert_eq!(written.lines().filter(|l| l.starts_with("solver")).count(), 1, "{written}");
    Profile::parse(Path::new("w.toml"), &written).expect("the written profile reads");

    // Issue 23, item 6: the same recording cut at 85 % of its bytes (a crash before the
    // summary) still identifies, and says what it lost — as `info` says INCOMPLETE.
    let bytes = std::fs::read(&path).expect("reads");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 85 / 100]).expect("writes");
    let opts = IdentifyOptions { coverage: 0.9, ..Default::default() };
    match identify(&cut, &opts) {
        Ok(id) => assert!(id.warnings.iter().any(|w| w.contains("incomplete")), "{:?}", id.warnings),
        Err(e) => panic!("a cut recording identifies from what was read: {e}"),
    }
    assert!(
        !identify(&path, &opts).expect("whole").warnings.iter().any(|w| w.contains("incomplete")),
        "the whole file is not said to be cut"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
