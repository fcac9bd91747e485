//! Issue 23, item 1: an identified profile is safe on the data it came from. The finding: a
//! loaded cart pushed (+6 N for 0.2 s at 3, 5 and 7 s) during a 60 s excitation at 100 Hz; the
//! 0.99 quantile of the held-out segments dropped the pushes (all three fell in fitted
//! segments), Δ1max came out at a third of what they need, and the written profile crossed
//! x_max on that very plant. Now Δ1max covers every segment by default (spec §10.4) and the
//! report names the segments above the quantile; `--coverage C` still writes the quantile, and
//! says what it leaves out; and before any profile is written it is replayed on the recording's
//! own disturbance (`identify::replay`), and one that crosses there is not written.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use cartlab::config::Profile;
use cartlab::engine::{LoopMode, RunSummary, Script};
use cartlab::experiment::identify::EXCITE_SCRIPT_TOML;
use cartlab::identify::profile_out::{self, WriteChoice};
use cartlab::identify::{IdentifyOptions, identify};
use cartlab::rig::Rig;
use cartlab::session::{SessionConfig, run_headless};

const RATE_HZ: f64 = 100.0;

fn pushes() -> String {
    [3.0, 5.0, 7.0]
        .iter()
        .map(|t| format!("[[step]]\nat = {t}\npush = {{ cart = 1, force_n = 6.0, duration_s = 0.2 }}\n"))
        .collect()
}

fn rig(delay: u32) -> Rig {
    let mut rig = Rig::sim_case(2).expect("case 2");
    rig.sim.as_mut().expect("sim").compute_delay_ticks = delay;
    rig
}

fn session(rig: Rig, profile: Profile, script: &str, duration_s: f64, record: Option<PathBuf>) -> RunSummary {
    let cfg = SessionConfig {
        mode: LoopMode::LockStep,
        duration_s: Some(duration_s),
        script: Script::parse(Path::new("s"), script).expect("script"),
        record,
        recorder_queue: (duration_s * RATE_HZ) as usize + 4096,
        ..SessionConfig::new(rig, profile, RATE_HZ)
    };
    run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session").0
}

/// The written profile pressed against x_max (x_d = 2 cm, the profile's) under the same three
/// pushes on the same plant, armed from 0.1 s.
fn pressed(delay: u32, profile: Profile) -> RunSummary {
    session(rig(delay), profile, &format!("[[step]]\nat = 0.1\narm = true\n{}", pushes()), 9.0, None)
}

#[test]
fn a_pushed_carts_profile_covers_the_pushes_and_is_safe_on_its_own_plant_at_100_hz() {
    let dir = std::env::temp_dir().join(format!("cartlab-test-covering-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut negative_springs = 0;
    for delay in [0, 1] {
        let rec = dir.join(format!("pushed-d{delay}.mcap"));
        let excitation = format!("{EXCITE_SCRIPT_TOML}\n{}", pushes());
        let shipped = Profile::embedded_default().unwrap();
        let s = session(rig(delay), shipped, &excitation, 62.0, Some(rec.clone()));
        assert_eq!(s.violations, 0, "d = {delay}: the excitation itself stays below x_max");

        let id = identify(&rec, &IdentifyOptions::default()).expect("identifies");
        // Item 3: a physical model only: no negative damping or spring is ever written.
        let m = id.model;
        assert!(m.mass_kg > 0.0 && m.damping_n_s_per_m >= 0.0 && m.stiffness_n_per_m >= 0.0, "{m:?}");
        if id.details.fit.theta[2] < 0.0 {
            negative_springs += 1;
            assert!(id.warnings.iter().any(|w| w.starts_with("the stiffness fits as -")), "{:?}", id.warnings);
        }
        let b = id.bounds;
        assert!(b.covers_every_segment, "{b:?}");
        // 6 N on the loaded cart (about 2.8 kg) is about 2.2 m/s²; the quantile is a third of it.
        assert!(b.delta1_max >= 1.8 && b.quantile_delta1_max < 1.0, "d = {delay}: {b:?}");
        let named: Vec<f64> = id.beyond_quantile.iter().map(|e| e.t_start_s).collect();
        for push in [3.0, 5.0, 7.0] {
            assert!(
                id.beyond_quantile.iter().any(|e| e.t_start_s <= push + 0.1 && e.t_end_s > push && !e.held_out),
                "d = {delay}: the push at {push} s named as a fitted segment above the quantile: {named:?}"
            );
        }
        let w = id.warnings.iter().find(|w| w.contains("covers every segment")).expect("the report says so");
        assert!(w.contains("none of them was held out"), "{w}");
        let covering = Profile::parse(
            Path::new("covering.toml"),
            &profile_out::profile_text(&id, WriteChoice::default()).expect("text").text,
        )
        .expect("the written profile loads");
        let run = pressed(delay, covering);
        assert_eq!(run.violations, 0, "d = {delay}: the covering profile crosses on its own plant: {run:?}");
        // Written, after the replay check on the recording's own disturbance, which says so.
        let out = dir.join(format!("covering-d{delay}.toml"));
        let (_, _, replayed) = profile_out::write_profile(&id, &out, WriteChoice::default()).expect("written");
        assert!(replayed.starts_with("replayed pressed against x_max"), "{replayed}");
        let text = std::fs::read_to_string(&out).unwrap();
        let header: Vec<&str> = text.lines().take_while(|l| l.starts_with('#')).collect();
        assert!(header.last().is_some_and(|l| l.contains(&replayed)), "the header ends with it: {header:?}");

        // The quantile, asked for: written as asked, the pushes it leaves out said — and on this
        // plant it does cross (the finding), so the check above is one that can fail.
        let asked = identify(&rec, &IdentifyOptions::asking(Some(0.99))).expect("identifies");
        assert!(!asked.bounds.covers_every_segment);
        assert_eq!(asked.bounds.delta1_max, b.quantile_delta1_max);
        let w = asked.warnings.iter().find(|w| w.starts_with("--coverage 0.99 writes")).expect("said");
        assert!(w.contains(&format!("{:.3} m/s² would cover them", b.delta1_max)), "{w}");
        if delay == 0 {
            let quantile = Profile::parse(
                Path::new("quantile.toml"),
                &profile_out::profile_text(&asked, WriteChoice::default()).expect("text").text,
            )
            .expect("loads");
            let run = pressed(delay, quantile);
            assert!(run.violations > 0, "the quantile's profile was expected to cross here: {run:?}");
            // And the replay check sees it from the recording alone: not written, with why.
            let out = dir.join("quantile.toml");
            let e = profile_out::write_profile(&asked, &out, WriteChoice::default()).unwrap_err();
            match &e {
                cartlab::identify::IdentifyError::ReplayCrosses { x_max_mm, max_x1_mm, .. } => {
                    assert!(*max_x1_mm > *x_max_mm && *max_x1_mm < *x_max_mm + 1.0, "{e}");
                }
                other => panic!("{other}"),
            }
            assert!(e.to_string().contains("its bounds do not hold the data they came from"), "{e}");
            assert!(!out.exists(), "nothing written");
            // Without --write-profile the report still says whether the asked quantile matters.
            let cli = common::cartlab().arg("identify").arg(&rec).args(["--coverage", "0.99"]).output().expect("runs");
            assert!(cli.status.success());
            let said = String::from_utf8_lossy(&cli.stderr);
            assert!(
                said.contains("these bounds let the cart reach") && said.contains("--write-profile refuses them"),
                "{said}"
            );
        }
    }
    assert!(negative_springs > 0, "the pushed cart fits a negative spring: the clamp is exercised");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_cli_names_what_an_asked_coverage_leaves_out_and_refuses_one_out_of_range() {
    // `--coverage` out of (0, 1) is refused with its range; without it, the default covers.
    let out = common::cartlab().args(["identify", "missing.mcap", "--coverage", "1.5"]).output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be a number in (0, 1), got 1.5"));
    let help = common::cartlab().args(["identify", "--help"]).output().expect("runs");
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(help.contains("covers every segment"), "{help}");
}

#[test]
fn a_table_shaken_inside_the_band_keeps_the_carts_own_mass_inside_the_interval() {
    // Issue 23, item 2: a loaded cart on a table shaken at 5 Hz, 3 m/s² (inside the
    // excitation's 0.5–8 Hz band): the unmeasured base force pulls the fitted mass far off
    // (2.03 kg at 1 kHz, 2.38 at 100 Hz, for 2.77), and the plant's own Δ2 against the written
    // mass, m̃/m − 1, must still lie inside the written interval (spec §10.4: the interval spans
    // the stretches' and the sliding fit's masses).
    let dir = std::env::temp_dir().join(format!("cartlab-test-shaken5-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for rate in [1000.0, 100.0] {
        let mut rig = Rig::sim_case(3).expect("case 3");
        let sim = rig.sim.as_mut().expect("sim");
        let table = sim.disturbances.table.as_mut().expect("a shaken table");
        table.sines[0].amplitude_m_s2 = 3.0;
        table.sines[0].freq_hz = 5.0;
        let cart = &sim.plant.carts[0];
        let true_mass = cart.mass_kg + cart.load_kg;
        let rec = dir.join(format!("shaken-{rate}.mcap"));
        let cfg = SessionConfig {
            mode: LoopMode::LockStep,
            duration_s: Some(62.0),
            script: Script::parse(Path::new("excite"), EXCITE_SCRIPT_TOML).expect("script"),
            record: Some(rec.clone()),
            recorder_queue: (62.0 * rate) as usize + 4096,
            ..SessionConfig::new(rig, Profile::embedded_default().unwrap(), rate)
        };
        run_headless(&cfg, Arc::new(AtomicBool::new(false))).expect("session");
        let id = identify(&rec, &IdentifyOptions::default()).expect("identifies");
        let own = id.model.mass_kg / true_mass - 1.0;
        let b = id.bounds;
        assert!(
            b.delta2_min <= own && own <= b.delta2_max,
            "{rate} Hz: the cart's own Δ2 {own:.3} (mass {:.3} written, {true_mass} true) outside [{}, {}]",
            id.model.mass_kg,
            b.delta2_min,
            b.delta2_max
        );
        assert!(own < -0.1, "{rate} Hz: the shake does bias the fit ({own:.3}), so the check has teeth");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn each_pick_writes_its_point_of_the_front_names_it_and_holds_on_its_plant() {
    // Issue 23, item 10: `--pick balanced|tight` and `--delta2-max X` write a symmetric
    // [−X, X] with the Δ1max the front gives for it (covering every segment), the choice named
    // in the report and the profile; each is replayed before it is written and holds the
    // pushed cart pressed against x_max on its own plant.
    let dir = std::env::temp_dir().join(format!("cartlab-test-picks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let rec = dir.join("pushed.mcap");
    let excitation = format!("{EXCITE_SCRIPT_TOML}\n{}", pushes());
    session(rig(0), Profile::embedded_default().unwrap(), &excitation, 62.0, Some(rec.clone()));
    let default = identify(&rec, &IdentifyOptions::default()).expect("identifies");
    assert!(default.details.pick.is_none());
    use cartlab::identify::pick::Pick;
    for pick in [Pick::Balanced, Pick::Tight, Pick::Delta2Max(0.5)] {
        let id = identify(&rec, &IdentifyOptions::default().picking(pick)).expect("identifies");
        let b = id.bounds;
        assert_eq!(b.delta2_min, -b.delta2_max, "{pick:?}: symmetric: {b:?}");
        assert!(!b.delta2_min.is_sign_negative() || b.delta2_min != 0.0, "{pick:?}: no −0 written");
        if let Pick::Delta2Max(x) = pick {
            assert_eq!(b.delta2_max, x);
        } else {
            let on_front = id.pareto.iter().find(|p| (p.delta2_max - b.delta2_max).abs() < 1e-9);
            let p = on_front.unwrap_or_else(|| panic!("{pick:?}: Δ2max {} is a front point", b.delta2_max));
            assert!(b.delta1_max + 1e-9 >= p.delta1_max, "{pick:?}: the front's Δ1max, rounded up: {b:?} {p:?}");
        }
        let named = id.details.pick.clone().expect("the pick is named");
        assert!(id.text().contains(&format!("picked         {named}")));
        let out = dir.join(format!("{pick:?}.toml").replace(['(', ')', '.'], "_"));
        let (written, _, replayed) = profile_out::write_profile(&id, &out, WriteChoice::default()).expect("written");
        assert!(replayed.starts_with("replayed"), "{replayed}");
        assert!(std::fs::read_to_string(&out).unwrap().contains(&format!("#   picked: {named}")));
        let run = pressed(0, written);
        assert_eq!(run.violations, 0, "{pick:?}: the picked profile crosses on its own plant: {run:?}");
    }
    // Out of range, refused with it; the two ways of picking exclude each other.
    let out = common::cartlab().arg("identify").arg(&rec).args(["--delta2-max", "0.96"]).output().expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be a number in (0, 0.95], got 0.96"));
    let both = common::cartlab().arg("identify").arg(&rec).args(["--pick", "tight", "--delta2-max", "0.2"]).output();
    assert_eq!(both.expect("runs").status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
