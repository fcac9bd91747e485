//! `--write-profile`: the profile the recording was made with (its text, from the session's
//! metadata), with the identified model and bounds put in and a comment block saying where
//! they came from; validated as a profile and replayed on the recording's own disturbance
//! (module `replay`: one that crosses is refused) before the file is created, and never over
//! an existing file (spec §10.4, §10.6).

use std::path::Path;

use toml_edit::{DocumentMut, Item, Table, value};

use super::{Identification, IdentifyError, replay};
use crate::config::Profile;
use crate::control::ControllerKind;
use crate::rig::Rig;

/// What `--write-profile` writes besides the identified values.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WriteChoice {
    /// `--controller`: the written profile's controller. `None`: the robust CBF-CLF-QP, the
    /// controller that holds x_max with the bounds just identified.
    pub controller: Option<ControllerKind>,
}

/// The written profile's text and what the operator must be told about it (also in its header).
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenProfile {
    /// The profile's TOML, its comment header first.
    pub text: String,
    /// Warnings about the controller written (an explicit choice that ignores the bounds or has no barrier);
    /// the identification's own warnings are in the header only.
    pub warnings: Vec<String>,
}

/// The controller to write and the notes it needs: the recording's own when it was the robust
/// CBF-CLF-QP; else that one, saying what the recording ran; an explicit choice that ignores the
/// bounds (or holds nothing) is written with a warning.
fn controller_choice(recorded: Option<&str>, choice: WriteChoice) -> (ControllerKind, Option<String>, Option<String>) {
    let robust = ControllerKind::RobustCbfClfQp;
    let Some(kind) = choice.controller else {
        let note = (recorded != Some(robust.name())).then(|| match recorded {
            Some(r) => {
                format!("controller {} (the bounds are for it; the recording's profile said {r})", robust.name())
            }
            None => format!("controller {} (the bounds are for it)", robust.name()),
        });
        return (robust, note, None);
    };
    let warning = if !kind.is_robust() {
        Some(format!(
            "controller {}: it ignores the identified Δ bounds (only the robust controllers use them)",
            kind.name()
        ))
    } else if !kind.has_barrier() {
        Some(format!("controller {}: it uses the bounds but has no barrier, so nothing holds x_max", kind.name()))
    } else {
        None
    };
    (kind, None, warning)
}

/// A recorded name as comment text: a line break (or any control character) in a rig name
/// would end the comment and put the rest of the name into the profile as TOML.
fn comment_safe(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Significant digits of the model's values in the file.
fn sig4(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// The profile text: the recorded one with `[model]` and `[robust]` replaced, and the
/// controller that uses the bounds (or the one `choice` names).
pub fn profile_text(id: &Identification, choice: WriteChoice) -> Result<WrittenProfile, IdentifyError> {
    let d = &id.details;
    let bad = |cause: String| IdentifyError::BaseProfile { source_name: d.profile_source.clone(), cause };
    let mut doc: DocumentMut = d.profile_text.parse().map_err(|e: toml_edit::TomlError| bad(e.to_string()))?;
    let table = |doc: &mut DocumentMut, name: &str| -> Result<(), IdentifyError> {
        if !doc.contains_table(name) {
            doc.insert(name, Item::Table(Table::new()));
        }
        doc[name].as_table_mut().map(|_| ()).ok_or_else(|| bad(format!("`{name}` is not a table")))
    };
    table(&mut doc, "model")?;
    table(&mut doc, "robust")?;
    let (m, b) = (&id.model, &id.bounds);
    doc["model"]["mass"] = value(sig4(m.mass_kg));
    doc["model"]["damping"] = value(sig4(m.damping_n_s_per_m));
    doc["model"]["stiffness"] = value(sig4(m.stiffness_n_per_m));
    doc["robust"]["delta1_max"] = value(b.delta1_max);
    doc["robust"]["delta2_max"] = value(b.delta2_max);
    doc["robust"]["delta2_min"] = value(b.delta2_min);
    // A constant override would replace the mapped bounds for its condition (spec §4): the
    // identified bounds are what the controller must use.
    let recorded = doc.get("controller").and_then(|i| i.as_str()).map(str::to_string);
    let (kind, controller_note, controller_warning) = controller_choice(recorded.as_deref(), choice);
    doc["controller"] = value(kind.name());
    let mut removed = Vec::new();
    if let Some(robust) = doc["robust"].as_table_mut() {
        for key in ["clf_override", "cbf_override", "constraint_override"] {
            if robust.remove(key).is_some() {
                removed.push(format!("robust.{key}"));
            }
        }
    }
    // The bounds hold at the rate they were identified at: the hold and the estimator's lag
    // are in them (spec §9, §10.2). A profile that ran at another rate (`run --rate`) is
    // written at the recording's; a slower loop would need its own identification.
    let rate_hz = 1.0 / d.period_s;
    let profile_rate_hz =
        doc.get("loop_rate_hz").and_then(|i| i.as_float().or_else(|| i.as_integer().map(|v| v as f64)));
    let rate_note = match profile_rate_hz {
        Some(p) if (p - rate_hz).abs() <= 1e-9 * rate_hz => None,
        other => {
            doc["loop_rate_hz"] = value(sig4(rate_hz));
            Some(match other {
                Some(p) => format!("loop_rate_hz {} (the recording's; the profile said {p})", sig4(rate_hz)),
                None => format!("loop_rate_hz {} (the recording's)", sig4(rate_hz)),
            })
        }
    };
    let se = d.std_error;
    let mut header = format!(
        "# Identified by `cartlab identify` (spec §10) from {}\n\
         # (rig {}, {:.0} Hz, profile {}), {} samples:\n\
         #   mass {:.4} ± {:.4} kg, damping {:.3} ± {:.3} N·s/m, stiffness {:.2} ± {:.2} N/m (± one standard error)\n\
         #   Coulomb friction {:.3} ± {:.3} N: not in the model, counted in delta1_max\n\
         #   delta1_max {:.3} m/s², delta2 in [{:.3}, {:.3}]: {}; split conformal over {} held-out segments,\n\
         #   coverage {:.4} (asked {}), differentiator noise {:.4} and estimator lag {:.4} m/s² included;\n\
         #   delta2 is the mass's ±{} standard errors (m̃/m − 1).\n",
        comment_safe(&d.recording.display().to_string()),
        comment_safe(&d.rig_name),
        1.0 / d.period_s,
        comment_safe(&d.profile_source),
        id.samples,
        m.mass_kg,
        se[0],
        m.damping_n_s_per_m,
        se[1],
        m.stiffness_n_per_m,
        se[3],
        m.coulomb_n,
        se[2],
        b.delta1_max,
        b.delta2_min,
        b.delta2_max,
        if b.covers_every_segment {
            format!("it covers every segment of the recording (the quantile alone: {:.3})", b.quantile_delta1_max)
        } else {
            "the quantile asked (--coverage), not every segment".to_string()
        },
        d.quantile.n,
        b.coverage,
        d.coverage_asked,
        d.noise_term,
        d.estimator_term,
        super::MASS_SIGMAS,
    );
    header += &format!(
        "#   identified at {} Hz: run it at that rate (the hold and the estimator lag are in the bounds); another rate needs its own session.\n",
        sig4(rate_hz)
    );
    if let Some(pick) = &d.pick {
        header += &format!("#   picked: {}\n", comment_safe(pick));
    }
    for note in rate_note.iter().chain(&controller_note) {
        header += &format!("#   set: {}\n", comment_safe(note));
    }
    for w in id.warnings.iter().chain(&controller_warning) {
        header += &format!("#   warning: {}\n", comment_safe(w));
    }
    if !removed.is_empty() {
        header += &format!("#   removed (they would replace the identified bounds): {}\n", removed.join(", "));
    }
    Ok(WrittenProfile { text: format!("{header}\n{doc}"), warnings: controller_warning.into_iter().collect() })
}

/// Writes the profile to `out` (never over an existing file) after checking it loads; returns
/// it with the warnings the operator must see (the header carries them too).
pub fn write_profile(
    id: &Identification,
    out: &Path,
    choice: WriteChoice,
) -> Result<(Profile, Vec<String>, String), IdentifyError> {
    let WrittenProfile { text, mut warnings } = profile_text(id, choice)?;
    let profile = Profile::parse(out, &text)?;
    let replayed = replay_check(id, &profile, out, &mut warnings)?;
    // The replay's line ends the header (the leading comment block).
    let header_end = text.lines().take_while(|l| l.starts_with('#')).map(|l| l.len() + 1).sum::<usize>();
    let text =
        format!("{}#   {replayed}\n{}", &text[..header_end.min(text.len())], &text[header_end.min(text.len())..]);
    // Whole or not at all (crate::output): never over an existing file, no half profile left
    // by a failed write or a signal (it would refuse every retry as "already exists").
    crate::output::write_whole(out, text.as_bytes(), crate::output::Overwrite::Refuse).map_err(|e| match e {
        crate::output::OutputError::Exists { path } => IdentifyError::ProfileExists { path },
        crate::output::OutputError::Io { path, source } => IdentifyError::Write { path, cause: source },
        other => IdentifyError::Write { path: out.to_path_buf(), cause: std::io::Error::other(other) },
    })?;
    Ok((profile, warnings, replayed))
}

/// Whether the profile `--write-profile` would write is safe on the recording's own
/// disturbance, without writing it: for `--coverage C`, which leaves segments out, the
/// report says whether that mattered (spec §10.4). The replay's line, or why it would be
/// refused.
pub fn replay_verdict(id: &Identification, choice: WriteChoice) -> Result<String, IdentifyError> {
    let WrittenProfile { text, mut warnings } = profile_text(id, choice)?;
    let unwritten = Path::new("(not written)");
    let profile = Profile::parse(unwritten, &text)?;
    match replay_check(id, &profile, unwritten, &mut warnings) {
        Ok(line) => Ok(line),
        Err(IdentifyError::ReplayCrosses { x_max_mm, max_x1_mm, at_t_s, .. }) => Ok(format!(
            "replayed pressed against x_max under this recording's own disturbance (spec §10.4): these bounds let the cart reach {max_x1_mm:.3} mm at t = {at_t_s:.2} s against x_max {x_max_mm:.3} mm; --write-profile refuses them"
        )),
        Err(e) => Err(e),
    }
}

/// The replay check (module `replay`, spec §10.4): the profile pressed against its x_max under
/// the recording's own disturbance. A crossing refuses the write (a warning instead for a
/// controller chosen explicitly that ignores the bounds); a rig file that no longer
/// parses, or a controller that cannot be built, skips it with a warning. Returns the line
/// that says what it found.
fn replay_check(
    id: &Identification,
    profile: &Profile,
    out: &Path,
    warnings: &mut Vec<String>,
) -> Result<String, IdentifyError> {
    let d = &id.details;
    let outcome = Rig::parse(Path::new(&d.rig_source), &d.rig_text)
        .ok()
        .and_then(|rig| replay::replay(profile, &rig, d.period_s, d.delay_ticks, &d.disturbance));
    let Some(o) = outcome else {
        let why = "replay check skipped: the recorded rig file or the profile's controller could not be built";
        warnings.push(why.to_string());
        return Ok(why.to_string());
    };
    if o.crossed() && !profile.settings.kind.is_robust() {
        // An explicit choice of a controller that ignores the bounds (already warned about):
        // the replay cannot hold it to them, so it says what it saw.
        let seen = format!(
            "replayed pressed against x_max under this recording's own disturbance (spec §10.4): {} crosses, x1 up to {:.3} mm against x_max {:.3} mm at t = {:.2} s",
            profile.settings.kind.name(),
            o.max_x1_m * 1e3,
            o.x_max_m * 1e3,
            o.at_t_s
        );
        warnings.push(seen.clone());
        return Ok(seen);
    }
    if o.crossed() {
        return Err(IdentifyError::ReplayCrosses {
            path: out.to_path_buf(),
            x_max_mm: o.x_max_m * 1e3,
            max_x1_mm: o.max_x1_m * 1e3,
            at_t_s: o.at_t_s,
        });
    }
    Ok(format!(
        "replayed pressed against x_max under this recording's own disturbance (spec §10.4): x1 at most {:.3} mm against x_max {:.3} mm, {} infeasible ticks",
        o.max_x1_m * 1e3,
        o.x_max_m * 1e3,
        o.infeasible
    ))
}

#[cfg(test)]
mod tests {
    use super::sig4;

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig4(2.771234), 2.771);
        assert_eq!(sig4(-152.349), -152.3);
        assert_eq!(sig4(0.0012345), 0.001235);
        assert_eq!(sig4(0.0), 0.0);
    }
}
