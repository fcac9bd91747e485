//! CSV export of a recording (complete or truncated): one file per topic, or one file at
//! tick rate joining `/control/tick`, `/cart/state` and `/sim/truth` on `tick`.
//!
//! Columns are the message's fields in declaration order, arrays flattened as `x_m_0`,
//! `x_m_1`, …, each column named with its unit (`h_m`, `dac_code`, `w_monitor_unitless`:
//! module `units`; the recorded fields keep their names); floats are written with Rust's
//! shortest round-trip formatting (`{:?}`: parsing a cell gives back the recorded `f64`
//! exactly; `NaN` for a non-finite value), `None` as an empty cell, enums by their serde
//! names. The recording is decoded a few chunks at a time, so memory stays bounded on long
//! recordings. No file is ever overwritten.

use std::collections::{HashMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::error::{FlattenError, MessageError, RecordError};
use super::flatten::flatten_into;
use super::reader::{Index, Recovery, TopicFilter};
use super::topic::{Topic, log_time_ns};
use super::types::topics::{SampleMsg, StateMsg, TickMsg, TruthMsg};
use super::units::{csv_column, merged_column};
use crate::output::{OutputError, Overwrite, WholeFile};
use crate::vocab::{EventRecord, ParamRecord, StatsRecord};

/// Files written and their data rows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    /// Each file written, with its number of data rows.
    pub files: Vec<(PathBuf, u64)>,
    /// The recovery note of the recording read.
    pub recovery_note: String,
    /// Chunks of the exported topics skipped as damaged (their rows are missing; every other
    /// chunk's are written), the session time and the messages they held.
    pub damaged_chunks: u64,
    /// Session time those damaged chunks covered \[s\].
    pub damaged_s: f64,
    /// Messages those damaged chunks held (from their message indexes).
    pub damaged_messages: u64,
    /// Whether the recording has its summary and footer (else it was cut short).
    pub complete: bool,
}

impl ExportSummary {
    fn new(files: Vec<(PathBuf, u64)>, recovery: Recovery) -> Self {
        ExportSummary {
            files,
            recovery_note: recovery.note,
            damaged_chunks: recovery.damaged_chunks,
            damaged_s: recovery.damaged_s,
            damaged_messages: recovery.damaged_messages,
            complete: recovery.complete,
        }
    }

    /// What a user must be told of rows the export could not write (for stderr), or `None`
    /// when every message of the exported topics was written: `"…: damaged: 1 chunk, 1.00 s
    /// lost (1000 messages); their rows are missing from the export; skipped a damaged chunk
    /// at byte …"`.
    pub fn warning(&self) -> Option<String> {
        if self.damaged_chunks == 0 {
            return None;
        }
        Some(format!(
            "damaged: {} chunk{}, {:.2} s lost ({} messages); their rows are missing from the export ({})",
            self.damaged_chunks,
            if self.damaged_chunks == 1 { "" } else { "s" },
            self.damaged_s,
            self.damaged_messages,
            self.recovery_note
        ))
    }
}

/// Exports `topics` (all seven when empty) of the recording at `path`.
///
/// `merged = false`: `out` is a directory (created if missing) receiving
/// `<topic with / replaced by _>.csv` per topic. `merged = true`: `out` is one CSV with a row
/// per `/control/tick` message joined with `/cart/state` (columns `state_…`) and
/// `/sim/truth` (`truth_…`) of the same tick; `topics` may then name a subset of those three.
/// An existing output file is an error naming it, raised before anything is written.
///
/// A damaged chunk loses only its own rows: it is skipped and reported in the summary
/// ([`ExportSummary::warning`]); a message that does not decode in an intact chunk is an error.
pub fn export_csv(path: &Path, out: &Path, topics: &[String], merged: bool) -> Result<ExportSummary, RecordError> {
    export_csv_reporting(path, out, topics, merged, &|_, _| {})
}

/// [`export_csv`], telling `progress` after each batch of chunks how many of the chunks to
/// read are done, of how many (for a progress line on a terminal: an hour's export takes
/// half a minute).
pub fn export_csv_reporting(
    path: &Path,
    out: &Path,
    topics: &[String],
    merged: bool,
    progress: Progress<'_>,
) -> Result<ExportSummary, RecordError> {
    // An unknown topic is named before the file is opened.
    for t in topics {
        t.parse::<Topic>()?;
    }
    let bytes = super::mmap::FileBytes::open(path)?;
    // The mapped pages go back to the kernel once read (the index walk, each batch): the
    // export's memory follows a batch of chunks, not the file (issue 30).
    export_streaming(path, bytes.as_slice(), out, topics, merged, &|range| bytes.release(range), progress)
}

/// [`export_csv`] of a recording already in memory; `path` only names it.
pub fn export_csv_bytes(
    path: &Path,
    bytes: &[u8],
    out: &Path,
    topics: &[String],
    merged: bool,
) -> Result<ExportSummary, RecordError> {
    export_streaming(path, bytes, out, topics, merged, &|_| {}, &|_, _| {})
}

/// Gives a range of the recording's bytes back once read (a mapping's pages), or nothing.
type Release<'r> = &'r dyn Fn(std::ops::Range<usize>);

/// Told (chunks done, chunks to read) after each batch.
pub type Progress<'r> = &'r dyn Fn(usize, usize);

fn export_streaming(
    path: &Path,
    bytes: &[u8],
    out: &Path,
    topics: &[String],
    merged: bool,
    release: Release<'_>,
    progress: Progress<'_>,
) -> Result<ExportSummary, RecordError> {
    let requested: Vec<Topic> = topics.iter().map(|t| t.parse()).collect::<Result<_, _>>()?;
    let index = Index::build_releasing(path, bytes, release)?;
    release(0..bytes.len());
    if merged {
        let joinable = [Topic::Tick, Topic::State, Topic::Truth];
        if let Some(t) = requested.iter().find(|t| !joinable.contains(t)) {
            return Err(RecordError::Export {
                path: out.to_path_buf(),
                reason: format!(
                    "a merged export joins /control/tick, /cart/state and /sim/truth; {t} is not one of them"
                ),
            });
        }
        let with_state = requested.is_empty() || requested.contains(&Topic::State);
        let with_truth = requested.is_empty() || requested.contains(&Topic::Truth);
        export_merged(&index, out, with_state, with_truth, release, progress)
    } else {
        let topics = if requested.is_empty() { Topic::ALL.to_vec() } else { requested };
        export_per_topic(&index, out, &topics, release, progress)
    }
}

/// How many units are decoded (in parallel) before their rows are written.
const UNITS_PER_BATCH: usize = 16;

/// The CSV's temporary beside `path` (`crate::output`): nothing is under `path` until the
/// export is complete.
fn create_new(path: &Path) -> Result<WholeFile, RecordError> {
    WholeFile::create(path, Overwrite::Refuse).map_err(RecordError::from_output)
}

/// Between batches: a shutdown signal ends the export with its files discarded.
fn check_interrupted(path: &Path) -> Result<(), RecordError> {
    if crate::host::interrupted() {
        Err(RecordError::from_output(OutputError::Interrupted { path: path.to_path_buf() }))
    } else {
        Ok(())
    }
}

/// One decoded message of any topic.
enum Msg {
    Sample(SampleMsg),
    State(StateMsg),
    Truth(TruthMsg),
    Tick(TickMsg),
    Params(ParamRecord),
    Events(EventRecord),
    Stats(StatsRecord),
}

fn decode_msg(topic: Topic, json: &[u8]) -> Result<Msg, MessageError> {
    use serde_json::from_slice as j;
    Ok(match topic {
        Topic::Sample => Msg::Sample(j(json)?),
        Topic::State => Msg::State(j(json)?),
        Topic::Truth => Msg::Truth(j(json)?),
        Topic::Tick => Msg::Tick(j(json)?),
        Topic::Params => Msg::Params(j(json)?),
        Topic::Events => Msg::Events(j(json)?),
        Topic::Stats => Msg::Stats(j(json)?),
    })
}

impl Msg {
    fn flatten(&self, prefix: &str, out: &mut Vec<(String, String)>) -> Result<(), FlattenError> {
        match self {
            Msg::Sample(m) => flatten_into(m, prefix, out),
            Msg::State(m) => flatten_into(m, prefix, out),
            Msg::Truth(m) => flatten_into(m, prefix, out),
            Msg::Tick(m) => flatten_into(m, prefix, out),
            Msg::Params(m) => flatten_into(m, prefix, out),
            Msg::Events(m) => flatten_into(m, prefix, out),
            Msg::Stats(m) => flatten_into(m, prefix, out),
        }
    }
}

/// Per-unit accumulator: messages in file order, with their log times.
#[derive(Default)]
struct Batch {
    msgs: Vec<(Topic, u64, Msg)>,
}

/// A row's columns as other tools read them (issue 28): `active_rows` as text, `b` and its
/// bits (as a number a CSV reader drops the leading zeros: row 0 inactive looked like row 1's),
/// and after `t_s` the message's absolute time, `log_time_ns` (Unix time \[ns\], exact in a
/// 64-bit integer column).
fn for_tools(fields: &mut Vec<(String, String)>, log_time_ns: u64) {
    for (name, value) in fields.iter_mut() {
        if name == "active_rows" {
            value.insert(0, 'b');
        }
    }
    let at = fields.iter().position(|(n, _)| n == "t_s").map_or(0, |i| i + 1);
    fields.insert(at, ("log_time_ns".into(), log_time_ns.to_string()));
}

/// Whose fields a CSV's columns are, for the units in its header (module `units`).
#[derive(Clone, Copy)]
enum Naming {
    /// One topic's fields.
    Topic(Topic),
    /// The merged export's: the tick's, then `state_…` and `truth_…`.
    Merged,
}

impl Naming {
    fn column(self, field: &str) -> std::borrow::Cow<'_, str> {
        match self {
            Naming::Topic(t) => csv_column(t, field),
            Naming::Merged => merged_column(field),
        }
    }
}

/// One CSV being written. The header is taken from the first row, each field under its
/// column name with its unit; a later row with other fields (an array that grew) is mapped by
/// field name, new fields being an error because a CSV header cannot grow.
struct CsvOut {
    path: PathBuf,
    w: WholeFile,
    naming: Naming,
    columns: Option<HashMap<String, usize>>,
    width: usize,
    rows: u64,
    line: String,
    cells: Vec<Option<String>>,
}

impl CsvOut {
    fn new(path: PathBuf, naming: Naming) -> Result<Self, RecordError> {
        let w = create_new(&path)?;
        Ok(CsvOut { path, w, naming, columns: None, width: 0, rows: 0, line: String::new(), cells: Vec::new() })
    }

    fn io(&self, e: std::io::Error) -> RecordError {
        RecordError::io(&self.path, e)
    }

    fn row(&mut self, fields: &[(String, String)]) -> Result<(), RecordError> {
        if self.columns.is_none() {
            self.line.clear();
            for (i, (name, _)) in fields.iter().enumerate() {
                if i > 0 {
                    self.line.push(',');
                }
                push_cell(&mut self.line, &self.naming.column(name));
            }
            self.line.push('\n');
            self.w.write_all(self.line.as_bytes()).map_err(|e| self.io(e))?;
            self.width = fields.len();
            self.columns = Some(fields.iter().enumerate().map(|(i, (n, _))| (n.clone(), i)).collect());
        }
        self.line.clear();
        let same_layout = fields.len() == self.width
            && self.columns.as_ref().is_some_and(|c| fields.iter().enumerate().all(|(i, (n, _))| c.get(n) == Some(&i)));
        if same_layout {
            for (i, (_, v)) in fields.iter().enumerate() {
                if i > 0 {
                    self.line.push(',');
                }
                push_cell(&mut self.line, v);
            }
        } else {
            self.cells.clear();
            self.cells.resize(self.width, None);
            for (n, v) in fields {
                let Some(&i) = self.columns.as_ref().and_then(|c| c.get(n)) else {
                    return Err(RecordError::Export {
                        path: self.path.clone(),
                        reason: format!("row {} has a column {n:?} the first row did not have", self.rows + 1),
                    });
                };
                self.cells[i] = Some(v.clone());
            }
            for (i, c) in self.cells.iter().enumerate() {
                if i > 0 {
                    self.line.push(',');
                }
                if let Some(v) = c {
                    push_cell(&mut self.line, v);
                }
            }
        }
        self.line.push('\n');
        self.w.write_all(self.line.as_bytes()).map_err(|e| self.io(e))?;
        self.rows += 1;
        Ok(())
    }

    /// Puts the CSV in place, whole.
    fn finish(self) -> Result<(PathBuf, u64), RecordError> {
        self.w.finish().map_err(RecordError::from_output)?;
        Ok((self.path, self.rows))
    }
}

/// RFC 4180 quoting, only where needed.
fn push_cell(line: &mut String, v: &str) {
    if v.contains([',', '"', '\n', '\r']) {
        line.push('"');
        line.push_str(&v.replace('"', "\"\""));
        line.push('"');
    } else {
        line.push_str(v);
    }
}

fn export_per_topic(
    index: &Index<'_>,
    dir: &Path,
    topics: &[Topic],
    release: Release<'_>,
    progress: Progress<'_>,
) -> Result<ExportSummary, RecordError> {
    std::fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
    let paths: Vec<PathBuf> = topics.iter().map(|t| dir.join(t.csv_file_name())).collect();
    // Each CSV's temporary refuses an existing target (a dangling link too) before any
    // decoding; an earlier one's temporary is removed with it.
    let mut outs: Vec<Option<CsvOut>> = vec![None, None, None, None, None, None, None];
    for (t, p) in topics.iter().zip(paths) {
        outs[t.index()] = Some(CsvOut::new(p, Naming::Topic(*t))?);
    }
    let filter = TopicFilter::only(topics);
    let units = index.units_with(&filter);
    let mut notes = Vec::new();
    let mut fields = Vec::new();
    for (k, batch) in units.chunks(UNITS_PER_BATCH).enumerate() {
        progress(k * UNITS_PER_BATCH, units.len());
        check_interrupted(dir)?;
        let (parts, mut n) = index.decode_units(batch, &filter, |acc: &mut Batch, topic, log_time, json| {
            acc.msgs.push((topic, log_time, decode_msg(topic, json)?));
            Ok(())
        })?;
        notes.append(&mut n);
        batch.iter().filter_map(|&i| index.unit_range(i)).for_each(release);
        for part in parts {
            for (topic, log_time, msg) in part.msgs {
                if let Some(out) = outs[topic.index()].as_mut() {
                    fields.clear();
                    msg.flatten("", &mut fields)
                        .map_err(|cause| RecordError::Flatten { path: out.path.clone(), cause })?;
                    for_tools(&mut fields, log_time);
                    out.row(&fields)?;
                }
            }
        }
    }
    progress(units.len(), units.len());
    let mut files = Vec::new();
    for t in topics {
        if let Some(out) = outs[t.index()].take() {
            files.push(out.finish()?);
        }
    }
    Ok(ExportSummary::new(files, index.recovery(&notes)))
}

/// Streams in tick order, joined as they arrive; a tick row waits until each joined stream
/// has reached its tick (or ended).
struct Join {
    ticks: VecDeque<TickMsg>,
    states: VecDeque<StateMsg>,
    truth: VecDeque<TruthMsg>,
    with_state: bool,
    with_truth: bool,
}

impl Join {
    /// Rows ready now; `done` when every stream has ended.
    fn ready(
        &mut self,
        done: bool,
        mut emit: impl FnMut(TickMsg, Option<StateMsg>, Option<TruthMsg>) -> Result<(), RecordError>,
    ) -> Result<(), RecordError> {
        while let Some(front) = self.ticks.front() {
            let tick = front.tick;
            while self.states.front().is_some_and(|s| s.tick < tick) {
                self.states.pop_front();
            }
            while self.truth.front().is_some_and(|s| s.tick < tick) {
                self.truth.pop_front();
            }
            let state_known = !self.with_state || done || !self.states.is_empty();
            let truth_known = !self.with_truth || done || !self.truth.is_empty();
            if !(state_known && truth_known) {
                return Ok(());
            }
            let state =
                if self.states.front().is_some_and(|s| s.tick == tick) { self.states.pop_front() } else { None };
            let truth = if self.truth.front().is_some_and(|s| s.tick == tick) { self.truth.pop_front() } else { None };
            let Some(t) = self.ticks.pop_front() else { break };
            emit(t, state, truth)?;
        }
        Ok(())
    }
}

fn export_merged(
    index: &Index<'_>,
    out: &Path,
    with_state: bool,
    with_truth: bool,
    release: Release<'_>,
    progress: Progress<'_>,
) -> Result<ExportSummary, RecordError> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| RecordError::io(parent, e))?;
    }
    let mut filter = TopicFilter::only(&[Topic::Tick]);
    if with_state {
        filter = filter.with(Topic::State);
    }
    if with_truth {
        filter = filter.with(Topic::Truth);
    }
    // Columns for a stream absent from the recording would stay empty: leave them out.
    let has = |t: Topic| index.topic_counts().iter().any(|c| c.topic == t.name() && c.messages > 0);
    let (with_state, with_truth) = (with_state && has(Topic::State), with_truth && has(Topic::Truth));
    let mut csv = CsvOut::new(out.to_path_buf(), Naming::Merged)?;
    let mut join =
        Join { ticks: VecDeque::new(), states: VecDeque::new(), truth: VecDeque::new(), with_state, with_truth };
    // The columns of the joined parts, from the first message of each, so a tick without its
    // state still gets the right (empty) cells.
    let mut state_cols = if with_state { first_columns(index, Topic::State, "state_")? } else { None };
    let mut truth_cols = if with_truth { first_columns(index, Topic::Truth, "truth_")? } else { None };
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut part_fields: Vec<(String, String)> = Vec::new();
    let origin = index.time_origin();
    let mut emit = |t: TickMsg, s: Option<StateMsg>, u: Option<TruthMsg>| -> Result<(), RecordError> {
        let bad = |cause| RecordError::Flatten { path: out.to_path_buf(), cause };
        fields.clear();
        flatten_into(&t, "", &mut fields).map_err(bad)?;
        // The tick's log time, as the recorder stamped it (start + t_s).
        for_tools(&mut fields, log_time_ns(origin, t.t_s));
        for (on, part, cols, prefix) in [
            (with_state, s.map(Msg::State), &mut state_cols, "state_"),
            (with_truth, u.map(Msg::Truth), &mut truth_cols, "truth_"),
        ] {
            if !on {
                continue;
            }
            part_fields.clear();
            if let Some(m) = part {
                m.flatten(prefix, &mut part_fields).map_err(bad)?;
                // tick and t_s are the row's already.
                part_fields.retain(|(n, _)| n != &format!("{prefix}tick") && n != &format!("{prefix}t_s"));
                if cols.is_none() {
                    *cols = Some(part_fields.iter().map(|(n, _)| n.clone()).collect());
                }
                fields.append(&mut part_fields);
            } else if let Some(names) = cols.as_ref() {
                fields.extend(names.iter().map(|n| (n.clone(), String::new())));
            }
        }
        csv.row(&fields)
    };
    let units = index.units_with(&filter);
    let mut notes = Vec::new();
    for (k, batch) in units.chunks(UNITS_PER_BATCH).enumerate() {
        progress(k * UNITS_PER_BATCH, units.len());
        check_interrupted(out)?;
        let (parts, mut n) = index.decode_units(batch, &filter, |acc: &mut Batch, topic, log_time, json| {
            acc.msgs.push((topic, log_time, decode_msg(topic, json)?));
            Ok(())
        })?;
        notes.append(&mut n);
        batch.iter().filter_map(|&i| index.unit_range(i)).for_each(release);
        for part in parts {
            for (_, _, msg) in part.msgs {
                match msg {
                    Msg::Tick(m) => join.ticks.push_back(m),
                    Msg::State(m) => join.states.push_back(m),
                    Msg::Truth(m) => join.truth.push_back(m),
                    _ => {}
                }
            }
        }
        join.ready(false, &mut emit)?;
    }
    join.ready(true, &mut emit)?;
    progress(units.len(), units.len());
    let file = csv.finish()?;
    Ok(ExportSummary::new(vec![file], index.recovery(&notes)))
}

/// The joined columns of `topic` (without its `tick` and `t_s`), from its first message in a
/// chunk that is not damaged.
fn first_columns(index: &Index<'_>, topic: Topic, prefix: &str) -> Result<Option<Vec<String>>, RecordError> {
    let filter = TopicFilter::only(&[topic]);
    let mut first = None;
    for unit in index.units_with(&filter) {
        let (parts, _) = index.decode_units(&[unit], &filter, |acc: &mut Batch, t, log_time, json| {
            if acc.msgs.is_empty() {
                acc.msgs.push((t, log_time, decode_msg(t, json)?));
            }
            Ok(())
        })?;
        first = parts.into_iter().flat_map(|p| p.msgs).next();
        if first.is_some() {
            break;
        }
    }
    let Some((_, _, msg)) = first else { return Ok(None) };
    let mut fields = Vec::new();
    msg.flatten(prefix, &mut fields).map_err(|cause| RecordError::Flatten { path: index_path(index), cause })?;
    Ok(Some(
        fields
            .into_iter()
            .map(|(n, _)| n)
            .filter(|n| n != &format!("{prefix}tick") && n != &format!("{prefix}t_s"))
            .collect(),
    ))
}

fn index_path(index: &Index<'_>) -> PathBuf {
    index.path().to_path_buf()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_with_a_comma_or_a_quote_is_quoted() {
        let mut line = String::new();
        push_cell(&mut line, "a,\"b\"");
        assert_eq!(line, "\"a,\"\"b\"\"\"");
    }
}
