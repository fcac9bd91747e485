//! Profile loading: every invalid profile is rejected with the offending key and a reason
//! (one fixture per failure class under `tests/fixtures/profiles/`, each a copy of
//! `profiles/robust-cbf-clf-qp.toml` with exactly one defect), and the shipped profiles, the
//! embedded default and every controller name load.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use cartlab::config::Profile;
use cartlab::config::profile::DEFAULT_PROFILE_TOML;
use cartlab::control::{BarrierSpec, ConstantBound, ControllerKind, SolverKind};

fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn fixture(name: &str) -> PathBuf {
    repo_path("tests/fixtures/profiles").join(name)
}

fn shipped(name: &str) -> PathBuf {
    repo_path("profiles").join(name)
}

/// The default profile's text with `old` (which must occur exactly once) replaced by `new`.
fn default_with(old: &str, new: &str) -> String {
    assert_eq!(DEFAULT_PROFILE_TOML.matches(old).count(), 1, "`{old}` must occur once in the default profile");
    DEFAULT_PROFILE_TOML.replacen(old, new, 1)
}

fn parse(text: &str) -> Result<Profile, cartlab::config::ConfigError> {
    Profile::parse(Path::new("inline.toml"), text)
}

/// One invalid fixture: the key the error must name and a fragment of the reason it must give.
struct Case {
    file: &'static str,
    key: &'static str,
    reason: &'static str,
}

const fn case(file: &'static str, key: &'static str, reason: &'static str) -> Case {
    Case { file, key, reason }
}

const CASES: &[Case] = &[
    // Uncertainty bounds (spec §4).
    case("delta2-max-one.toml", "robust.delta2_max", "must be < 1"),
    case("delta2-max-above-one.toml", "robust.delta2_max", "must be < 1"),
    case("delta2-max-negative.toml", "robust.delta2_max", "≥ 0"),
    case("delta2-min-minus-one.toml", "robust.delta2_min", "must be > −1"),
    case("delta1-max-negative.toml", "robust.delta1_max", "must be ≥ 0"),
    case("cbf-override-d2-max-one.toml", "robust.cbf_override.d2_max", "must be < 1"),
    case("inf-delta1-max.toml", "robust.delta1_max", "finite"),
    // CLF weight Q.
    case("q-diag-negative.toml", "clf.q_diag", "positive definite"),
    case("q-diag-zero.toml", "clf.q_diag", "positive definite"),
    case("q-diag-wrong-length.toml", "clf.q_diag", "needs 2 values"),
    case("q-indefinite.toml", "clf.q", "positive definite"),
    case("q-not-symmetric.toml", "clf.q", "symmetric"),
    case("q-and-q-diag.toml", "clf.q", "not both"),
    case("q-missing.toml", "clf.q_diag", "missing"),
    // RES-CLF, barrier, QP, limits, model, loop.
    case("epsilon-zero.toml", "clf.epsilon", "> 0"),
    case("epsilon-negative.toml", "clf.epsilon", "> 0"),
    case("nan-epsilon.toml", "clf.epsilon", "finite"),
    case("pole-zero.toml", "barrier.poles", "> 0"),
    case("pole-negative.toml", "barrier.poles", "> 0"),
    case("unknown-barrier-form.toml", "barrier.form", "unknown form `quadratic`"),
    case("reciprocal-missing-gamma.toml", "barrier.gamma", "missing"),
    case("slack-weight-zero.toml", "qp.slack_weight", "> 0"),
    case("slack-weight-negative.toml", "qp.slack_weight", "> 0"),
    case("u-min-above-u-max.toml", "limits.u_min", "must be below u_max"),
    case("u-min-equals-u-max.toml", "limits.u_min", "must be below u_max"),
    case("inf-u-max.toml", "limits.u_max", "finite"),
    case("mass-zero.toml", "model.mass", "> 0"),
    case("mass-negative.toml", "model.mass", "> 0"),
    case("nan-damping.toml", "model.damping", "finite"),
    case("loop-rate-zero.toml", "loop_rate_hz", "from 1 to 20000 Hz, got 0"),
    // Names.
    case("unknown-controller.toml", "controller", "unknown controller `robust-cbf-qp`"),
    case("unknown-solver.toml", "solver", "unknown solver `osqp`"),
    // Structure: unknown, missing and mistyped keys, TOML syntax.
    case("unknown-key-top.toml", "gain", "unknown field"),
    case("unknown-key-table.toml", "clf.r_diag", "unknown field"),
    case("unknown-key-override.toml", "robust.clf_override.d3_max", "unknown field"),
    case("missing-key-table.toml", "clf.epsilon", "missing"),
    case("missing-key-top.toml", "loop_rate_hz", "missing"),
    case("missing-table.toml", "qp", "missing"),
    case("wrong-type.toml", "targets.x_max", "invalid type"),
    case("wrong-type-in-array.toml", "barrier.poles[1]", "invalid type"),
    case("syntax-error.toml", "line 16", "must be quoted"),
    case("syntax-error-header.toml", "line 29", "unclosed table"),
    case("duplicate-key.toml", "line 13: mass", "duplicate key `mass`"),
];

/// Loads one fixture and returns what is wrong with the error it gives, if anything.
fn check(c: &Case) -> Result<String, String> {
    let path = fixture(c.file);
    let err = match Profile::load(&path) {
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
            Ok(shown) => println!("ok   {:<32} {shown}", c.file),
            Err(why) => failures.push(format!("  {}: {why}", c.file)),
        }
    }
    assert!(failures.is_empty(), "{} of {} fixtures failed:\n{}", failures.len(), CASES.len(), failures.join("\n"));
}

#[test]
fn every_fixture_file_is_in_the_table() {
    let listed: BTreeSet<&str> = CASES.iter().map(|c| c.file).collect();
    assert_eq!(listed.len(), CASES.len(), "a fixture is listed twice");
    let on_disk: BTreeSet<String> = std::fs::read_dir(repo_path("tests/fixtures/profiles"))
        .expect("fixture directory")
        .map(|e| e.expect("dir entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    let unlisted: Vec<&String> = on_disk.iter().filter(|n| !listed.contains(n.as_str())).collect();
    let missing: Vec<&&str> = listed.iter().filter(|n| !on_disk.contains(**n)).collect();
    assert!(unlisted.is_empty() && missing.is_empty(), "not in CASES: {unlisted:?}; no such file: {missing:?}");
}

#[test]
fn delta2_max_of_one_explains_the_control_direction() {
    let err = Profile::load(&fixture("delta2-max-one.toml")).unwrap_err();
    assert_eq!(err.key(), Some("robust.delta2_max"));
    let shown = err.to_string();
    assert!(shown.contains("delta2-max-one.toml"), "{shown}");
    assert!(shown.contains("got 1"), "{shown}");
    assert!(shown.contains("control direction"), "{shown}");
}

#[test]
fn unknown_controller_lists_the_seven_names() {
    let shown = Profile::load(&fixture("unknown-controller.toml")).unwrap_err().to_string();
    for kind in ControllerKind::ALL {
        assert!(shown.contains(kind.name()), "`{}` not listed in: {shown}", kind.name());
    }
}

#[test]
fn a_missing_file_names_the_file() {
    let path = fixture("no-such-profile.toml");
    let err = Profile::load(&path).unwrap_err();
    assert_eq!(err.key(), None);
    let shown = err.to_string();
    assert!(shown.contains("no-such-profile.toml") && shown.contains("cannot read"), "{shown}");
}

#[test]
fn shipped_profiles_load_and_build_a_controller() {
    for (name, kind) in
        [("robust-cbf-clf-qp.toml", ControllerKind::RobustCbfClfQp), ("cbf-clf-qp.toml", ControllerKind::CbfClfQp)]
    {
        let path = shipped(name);
        let p = Profile::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(p.source, path);
        assert_eq!(p.settings.kind, kind, "{name}");
        assert_eq!(p.settings.solver, SolverKind::Clarabel, "{name}");
        p.controller().unwrap_or_else(|e| panic!("{name}: controller: {e}"));
    }
}

#[test]
fn shipped_numbers_are_the_documented_ones() {
    // profiles/README.md quotes these (spec §8); keep the two in step.
    let p = Profile::load(&shipped("robust-cbf-clf-qp.toml")).unwrap();
    let s = &p.settings;
    assert_eq!(p.loop_rate_hz, 1000.0);
    assert_eq!((p.model.mass_kg, p.model.damping_n_s_per_m, p.model.stiffness_n_per_m), (0.77, 2.1, 0.0));
    assert_eq!((s.y_d[0], p.x_max), (0.02, 0.01));
    assert_eq!(s.q, vec![1.0e4, 0.0, 0.0, 1.0e4]);
    assert_eq!(s.epsilon, 0.2);
    assert_eq!(s.barrier, BarrierSpec::Exponential { p1: 90.0, p2: 150.0 });
    assert_eq!(s.slack_weight, 1.0);
    assert_eq!((s.u_min[0], s.u_max[0], s.a_max), (-50.0, 50.0, 60.0));
    let u = &s.uncertainty;
    assert_eq!((u.delta1_max, u.delta2_min, u.delta2_max), (4.0, -0.75, 0.75));
    assert_eq!((u.clf_override, u.cbf_override, u.constraint_override), (None, None, None));
    // Standing margin of the continuous robust ECBF at rest: Δ1max / k0 ≈ 0.3 mm.
    let margin = u.delta1_max / (90.0 * 150.0);
    assert!((margin - 0.3e-3).abs() < 0.01e-3, "{margin}");
    // The sampled-data barrier (spec §9), with its braking pole and approach cap.
    let t = &s.sampling;
    assert!(t.aware);
    assert_eq!((t.brake_pole, t.approach, t.pole_period_max), (Some(1000.0), None, Some(0.25)));
    assert_eq!(t.pole_period_min, Some(3.0));
}

#[test]
fn a_sampled_pole_rule_out_of_range_is_refused_by_its_key() {
    for bad in ["0.0", "-1.0", "11.0"] {
        let text = default_with("pole_period_min = 3.0", &format!("pole_period_min = {bad}"));
        let e = parse(&text).expect_err(bad).to_string();
        assert!(e.contains("sampling.pole_period_min"), "{bad}: {e}");
    }
    // Without it the sampled rows keep λ as given.
    let p = parse(&default_with("pole_period_min = 3.0", "")).unwrap();
    assert_eq!(p.settings.sampling.pole_period_min, None);
}

#[test]
fn embedded_default_equals_the_shipped_file() {
    let path = shipped("robust-cbf-clf-qp.toml");
    let from_file = Profile::load(&path).unwrap();
    let mut embedded = Profile::embedded_default().unwrap();
    assert_eq!(embedded.source, PathBuf::from("embedded:robust-cbf-clf-qp.toml"));
    embedded.source = from_file.source.clone();
    assert_eq!(embedded, from_file);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), DEFAULT_PROFILE_TOML);
}

#[test]
fn each_of_the_seven_controller_names_parses_and_builds() {
    let names = [
        "clf-qp",
        "clf-qp-constrained",
        "cbf-clf-qp",
        "cbf-clf-qp-constrained",
        "robust-clf-qp",
        "robust-cbf-clf-qp",
        "robust-cbf-clf-qp-robust-constraints",
    ];
    assert_eq!(names.len(), ControllerKind::ALL.len());
    for (name, kind) in names.into_iter().zip(ControllerKind::ALL) {
        assert_eq!(name.parse::<ControllerKind>(), Ok(kind), "{name}");
        assert_eq!(kind.name(), name);
        let text = default_with("controller = \"robust-cbf-clf-qp\"", &format!("controller = \"{name}\""));
        let p = parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(p.settings.kind, kind, "{name}");
        p.controller().unwrap_or_else(|e| panic!("{name}: controller: {e}"));
    }
}

#[test]
fn both_solvers_parse_and_clarabel_is_the_default() {
    let exact = parse(&default_with("solver = \"clarabel\"", "solver = \"exact\"")).unwrap();
    assert_eq!(exact.settings.solver, SolverKind::Exact);
    exact.controller().unwrap();
    let defaulted = parse(&default_with("solver = \"clarabel\"\n", "")).unwrap();
    assert_eq!(defaulted.settings.solver, SolverKind::Clarabel);
}

#[test]
fn optional_keys_documented_in_the_readme_are_accepted() {
    // Full Q matrix instead of q_diag.
    let p = parse(&default_with("q_diag = [1.0e4, 1.0e4]", "q = [[1.0e4, 10.0], [10.0, 1.0e4]]")).unwrap();
    assert_eq!(p.settings.q, vec![1.0e4, 10.0, 10.0, 1.0e4]);
    // Reciprocal barrier.
    let p = parse(&default_with(
        "form = \"exponential\"\npoles = [90.0, 150.0]   # 1/s: λ = 90, decay p2 = 150; k0 = 13500, k1 = 240 (the continuous rows)",
        "form = \"reciprocal\"\nlambda = 10.0\ngamma = 1.0e5",
    ))
    .unwrap();
    assert_eq!(p.settings.barrier, BarrierSpec::Reciprocal { lambda: 10.0, gamma: 1.0e5 });
    p.controller().unwrap();
    // Barrier form defaults to exponential; model stiffness defaults to 0.
    let p = parse(&default_with("form = \"exponential\"\n", "")).unwrap();
    assert_eq!(p.settings.barrier, BarrierSpec::Exponential { p1: 90.0, p2: 150.0 });
    let p = parse(&default_with("stiffness = 0.0    # N/m\n", "")).unwrap();
    assert_eq!(p.model.stiffness_n_per_m, 0.0);
    // Asymmetric Δ2 interval and the three constant-bound overrides (d2_min defaults to −d2_max).
    let robust = "[robust]\ndelta1_max = 4.0\ndelta2_max = 0.1\ndelta2_min = -0.75\n\
                  [robust.clf_override]\nd1_max = 50.0\nd2_max = 0.75\n\
                  [robust.cbf_override]\nd1_max = 4.0\nd2_max = 0.5\nd2_min = -0.75\n\
                  [robust.constraint_override]\nd1_max = 4.0\nd2_max = 0.75\n";
    assert_eq!(DEFAULT_PROFILE_TOML.matches("[robust]").count(), 1);
    let text = DEFAULT_PROFILE_TOML[..DEFAULT_PROFILE_TOML.find("[robust]").unwrap()].to_string() + robust;
    let p = parse(&text).unwrap_or_else(|e| panic!("{e}"));
    let u = &p.settings.uncertainty;
    assert_eq!((u.delta2_min, u.delta2_max), (-0.75, 0.1));
    assert_eq!(u.clf_override, Some(ConstantBound { d1_max: 50.0, d2_min: -0.75, d2_max: 0.75 }));
    assert_eq!(u.cbf_override, Some(ConstantBound { d1_max: 4.0, d2_min: -0.75, d2_max: 0.5 }));
    assert_eq!(u.constraint_override, Some(ConstantBound { d1_max: 4.0, d2_min: -0.75, d2_max: 0.75 }));
    p.with_kind(ControllerKind::RobustCbfClfQpRobustConstraints).controller().unwrap();
    // With an explicit delta2_min only the lower end must stay above −1.
    let p = parse(&default_with("delta2_max = 0.75", "delta2_max = 1.5\ndelta2_min = -0.5")).unwrap();
    assert_eq!((p.settings.uncertainty.delta2_min, p.settings.uncertainty.delta2_max), (-0.5, 1.5));
    p.controller().unwrap();
    // Integers are accepted where a number is expected.
    let p = parse(&default_with("loop_rate_hz = 1000.0", "loop_rate_hz = 1000")).unwrap();
    assert_eq!(p.loop_rate_hz, 1000.0);
}

#[test]
fn bounds_the_rigs_forces_cannot_hold_are_refused_naming_the_key_and_the_limit() {
    // spec §9.7: the sampled barrier's guarantee needs full braking to outdo Δ1max on the
    // slowest cart the bounds allow, and the push to hold that cart against a steady Δ1max pull.
    let e = parse(&default_with("u_min = -50.0", "u_min = -10.0")).expect_err("braking too weak").to_string();
    assert!(e.contains("inline.toml") && e.contains("robust.delta1_max") && e.contains("no state is safe"), "{e}");
    assert!(e.contains("3.25 m/s²") && e.contains("Δ1max = 4"), "names the limit: {e}");
    let e = parse(&default_with("u_max = 50.0", "u_max = 10.0")).expect_err("holding push too weak").to_string();
    assert!(e.contains("limits.u_max") && e.contains("steady pull"), "{e}");
    let e = parse(&default_with("damping = 2.1 ", "damping = -0.5 ")).expect_err("negative damping").to_string();
    assert!(e.contains("model.damping") && e.contains("non-negative"), "{e}");
    // The same bounds with the continuous rows (aware = false) make no such promise: accepted.
    let text = default_with("u_min = -50.0", "u_min = -10.0").replace("aware = true", "aware = false");
    assert!(parse(&text).is_ok());
}
