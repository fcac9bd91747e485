//! The lines of the console's event log: events and applied edits merged in time order,
//! filtered by the state's `LogFilter` (`l` cycles it), and runs of alike entries coalesced
//! into one. A function of the state (`App::log_lines`), so the live pane and the review draw
//! the same lines.

use super::app::{App, COALESCE_GAP_S};
use crate::vocab::EventKind;

impl App {
    /// The event log as shown: events and applied edits merged in time order, filtered, and
    /// runs of the same kind and message pattern coalesced. The lists themselves are kept
    /// whole.
    pub fn log_lines(&self) -> Vec<LogLine> {
        let edits = self.params.iter().filter(|p| p.applied && p.intent.starts_with("set ")).map(|p| LogLine {
            t_s: p.t_s,
            t_last: p.t_s,
            kind: None,
            count: 1,
            message: p.intent.clone(),
        });
        let events = self.events.iter().map(|e| LogLine {
            t_s: e.t_s,
            t_last: e.t_s,
            kind: Some(e.kind),
            count: 1,
            message: e.message.clone(),
        });
        let mut all: Vec<LogLine> = events.chain(edits).filter(|l| self.log_filter.admits(l.kind)).collect();
        // Stable: an edit and an event at the same instant keep their order (events first).
        all.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let mut out: Vec<LogLine> = Vec::with_capacity(all.len());
        for l in all {
            if let Some(prev) = out.last_mut()
                && prev.kind == l.kind
                && l.t_s - prev.t_last <= COALESCE_GAP_S
                && pattern(&prev.message) == pattern(&l.message)
            {
                prev.count += 1;
                prev.t_last = l.t_s;
                prev.message = l.message;
                continue;
            }
            out.push(l);
        }
        out
    }
}

/// One line of the log as shown: one entry, or a run of `count` alike ones from `t_s` to
/// `t_last` (the message is the last one's).
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// Session time of the entry, or of a run's first \[s\].
    pub t_s: f64,
    /// Session time of a run's last entry (`t_s` for a single one) \[s\].
    pub t_last: f64,
    /// `None`: an applied edit (from `/control/params`).
    pub kind: Option<EventKind>,
    /// Entries the line stands for (1: a single one).
    pub count: usize,
    /// The entry's message (a run's: the last one's).
    pub message: String,
}

impl LogLine {
    /// `watchdog-trip`, or `edit` for an applied edit.
    pub fn kind_name(&self) -> String {
        self.kind.map(kind_name).unwrap_or_else(|| "edit".into())
    }

    /// The line's text after its time: `kind: message`, or for a run
    /// `kind ×37 in 10.2 s: last message`.
    pub fn text(&self) -> String {
        if self.count > 1 {
            format!("{} ×{} in {:.1} s: {}", self.kind_name(), self.count, self.t_last - self.t_s, self.message)
        } else {
            format!("{}: {}", self.kind_name(), self.message)
        }
    }
}

/// An event kind as the log writes it: kebab-case (`WatchdogTrip` → `watchdog-trip`).
pub fn kind_name(k: EventKind) -> String {
    let mut out = String::new();
    for (i, c) in format!("{k:?}").chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                out.push('-');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// A message with its numbers blanked: two messages alike but for their numbers are one
/// pattern.
fn pattern(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len());
    let mut in_number = false;
    for c in msg.chars() {
        let numeric = c.is_ascii_digit() || (in_number && matches!(c, '.' | 'e'));
        if numeric {
            if !in_number {
                out.push('#');
            }
        } else {
            out.push(c);
        }
        in_number = numeric;
    }
    out
}
