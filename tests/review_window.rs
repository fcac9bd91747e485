//! Review at any length (issue 30): the review decodes only the chunks around the visible
//! window, yet shows exactly what a full decode of the recording shows — every tick of the
//! window with its truth or estimate and the input bounds in force, the jump marks of every
//! x_max crossing, the worst x1 — on a complete recording and on one cut before its last
//! flush (no whole preview: one is built by streaming). Paging back to a window seen before
//! decodes nothing again. Zoomed out past a minute, the review is an overview drawn from the
//! preview with real ticks at the cursor.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cartlab::record::RecordingFile;
use cartlab::record::reader::{Recording, TopicFilter, read_recording};
use cartlab::tui::app::{App, Point};
use cartlab::tui::review::Reviewer;
use cartlab::tui::view;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// Case 3 (the shaken table) for `duration_s` at 1 kHz: armed under the robust controller,
/// then twice set to a goal past x_max under the CLF-QP (no barrier), so x1 crosses x_max,
/// and an edit of u_min on the way. The recording's path.
fn record(name: &str, duration_s: f64) -> PathBuf {
    let script = "[[step]]\nat = 0.1\narm = true\n\
                  [[step]]\nat = 5.0\ncontroller = \"clf-qp\"\nforce = true\n\
                  [[step]]\nat = 9.0\nset = { u_min = -30.0 }\n\
                  [[step]]\nat = 12.0\nset = { x_d = 0.0 }\n\
                  [[step]]\nat = 24.0\nset = { x_d = 0.02 }\n\
                  [[step]]\nat = 30.0\nset = { x_d = 0.0 }\n";
    record_with(name, duration_s, script)
}

/// [`record`] with its own script.
fn record_with(name: &str, duration_s: f64, script: &str) -> PathBuf {
    common::record_lock_step("review-window", name, 3, script, duration_s)
}

/// The points of a full decode, joined here from the recorded messages alone: x1 (and v1)
/// from the truth where recorded, else the estimate; the input bounds from the session's
/// start values and every applied edit of them up to the tick.
fn reference(rec: &Recording) -> Vec<Point> {
    let truth: HashMap<u64, _> = rec.truth.iter().map(|t| (t.tick, t)).collect();
    let state: HashMap<u64, _> = rec.states.iter().map(|s| (s.tick, s)).collect();
    let (mut u_min, mut u_max) = rec.session.as_ref().and_then(|s| s.input_bounds_n()).expect("bounds");
    let mut out = Vec::new();
    for t in &rec.ticks {
        for p in rec.params.iter().filter(|p| p.applied && p.tick == t.tick) {
            if let Some(v) = p.intent.strip_prefix("set u_min = ") {
                u_min = v.parse().unwrap();
            }
            if let Some(v) = p.intent.strip_prefix("set u_max = ") {
                u_max = v.parse().unwrap();
            }
        }
        let tr = truth.get(&t.tick);
        let st = state.get(&t.tick);
        out.push(Point {
            t_s: t.t_s,
            x1: tr.map(|m| m.x_m[0]).or_else(|| st.map(|s| s.x_m[0])).unwrap_or(f64::NAN),
            x2: tr.and_then(|m| m.x_m.get(1).copied()),
            x_max: t.x_max_m,
            x_d: t.x_d_m,
            delta: t.delta_slack,
            u: t.u_sent_n,
            u_min,
            u_max,
            v: t.v,
            h: t.h,
            w: t.w_monitor,
            tick: t.tick,
            controller: Some(t.controller),
            armed: t.safety == cartlab::vocab::SafetyState::Armed,
            x1_true: tr.is_some(),
            v1: tr.map(|m| m.v_m_s[0]).or_else(|| st.map(|s| s.v_m_s[0])).unwrap_or(f64::NAN),
            status: Some(t.status),
            solve_us: t.solve_time_us,
        });
    }
    out
}

/// Same values, NaN equal to NaN.
fn same(a: &Point, b: &Point) -> bool {
    let f = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
    f(a.t_s, b.t_s)
        && f(a.x1, b.x1)
        && a.x2.zip(b.x2).is_none_or(|(x, y)| f(x, y))
        && a.x2.is_some() == b.x2.is_some()
        && f(a.x_max, b.x_max)
        && f(a.x_d, b.x_d)
        && f(a.delta, b.delta)
        && f(a.u, b.u)
        && f(a.u_min, b.u_min)
        && f(a.u_max, b.u_max)
        && f(a.v, b.v)
        && f(a.h, b.h)
        && f(a.w, b.w)
        && a.tick == b.tick
        && a.controller == b.controller
        && a.armed == b.armed
        && a.x1_true == b.x1_true
        && f(a.v1, b.v1)
        && a.status == b.status
}

/// The visible window's points in the app are the reference's, every one of them.
fn check_window(app: &App, by_tick: &HashMap<u64, &Point>, all: &[Point], at: &str) {
    let (t0, t1) = view::time_window(app);
    let shown: Vec<&Point> = app.series.iter().filter(|p| p.t_s >= t0 && p.t_s <= t1).collect();
    let expected = all.iter().filter(|p| p.t_s >= t0 && p.t_s <= t1).count();
    assert_eq!(shown.len(), expected, "{at}: ticks in the window [{t0}, {t1}]");
    assert!(expected > 0, "{at}: an empty window tests nothing");
    for p in &app.series {
        let r = by_tick.get(&p.tick).unwrap_or_else(|| panic!("{at}: tick {} is not in the recording", p.tick));
        assert!(same(p, r), "{at}: tick {}:\n review    {p:?}\n reference {r:?}", p.tick);
    }
    let ticks: Vec<u64> = app.series.iter().map(|p| p.tick).collect();
    assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{at}: the series is in tick order, without repeats");
}

/// The up-crossings of x_max in the reference: x1 above x_max at a tick, at or below at the one before.
fn crossings(all: &[Point]) -> Vec<f64> {
    all.windows(2).filter(|w| w[0].x1 <= w[0].x_max && w[1].x1 > w[1].x_max).map(|w| w[1].t_s).collect()
}

/// Reviews `path` as the console does, walking the cursor over the recording, and checks every
/// window, the marks and the worst x1 against the full decode.
fn review_matches_full_decode(path: &Path) -> usize {
    let rec = read_recording(path, &TopicFilter::all()).expect("full decode");
    let all = reference(&rec);
    let by_tick: HashMap<u64, &Point> = all.iter().map(|p| (p.tick, p)).collect();
    let file = RecordingFile::open(path).expect("open");
    let index = file.index().expect("index");
    let (mut reviewer, mut app) = Reviewer::open(&index, path).expect("review");
    let (first, last) = app.review.as_ref().expect("review").span_s;
    assert_eq!((first, last), (all[0].t_s, all[all.len() - 1].t_s), "the cursor's range is the recording's");
    check_window(&app, &by_tick, &all, "first screen");

    // The marks: every crossing the preview kept is a true up-crossing at its own tick, and
    // no crossing of the full decode is more than one preview bucket (0.1 s) from a mark.
    let truth = crossings(&all);
    assert!(!truth.is_empty(), "the script makes x1 cross x_max: {truth:?}");
    let marks: Vec<f64> =
        app.marks().into_iter().filter(|(_, what)| what.contains("crosses x_max")).map(|(t, _)| t).collect();
    for t in &marks {
        assert!(truth.contains(t), "mark at {t} s is no up-crossing of the full decode ({truth:?})");
    }
    for t in &truth {
        assert!(marks.iter().any(|m| (m - t).abs() <= 0.1 + 1e-9), "the crossing at {t} s has no mark near it");
    }
    // The edits are marks too, from the recorded params.
    assert!(app.marks().iter().any(|(_, what)| what.contains("set u_min = -30")), "{:?}", app.marks());

    // The worst x1 over the armed ticks, exactly the full decode's.
    let worst = all
        .iter()
        .filter(|p| p.armed && (p.x_max - p.x1).is_finite())
        .min_by(|a, b| (a.x_max - a.x1).total_cmp(&(b.x_max - b.x1)))
        .expect("armed ticks");
    let shown = app.worst.expect("a worst x1");
    assert_eq!((shown.t_s, shown.x1, shown.x_max), (worst.t_s, worst.x1, worst.x_max));

    // A walk: the middle, each mark, the end, back to the start; every window exact.
    let mut at = vec![(first + last) / 2.0];
    at.extend(marks.iter().copied());
    at.extend([last, first + 7.0, first]);
    for t in at {
        app.set_cursor_s(t);
        reviewer.refresh(&mut app).expect("refresh");
        check_window(&app, &by_tick, &all, &format!("cursor at {t} s"));
    }
    // The window edited (the u_min edit at 9 s inside it): its bounds are the recording's.
    app.set_cursor_s(9.0);
    reviewer.refresh(&mut app).expect("refresh");
    assert!(app.series.iter().any(|p| p.u_min == -30.0) && app.series.iter().any(|p| p.u_min != -30.0));
    marks.len()
}

#[test]
fn every_window_of_a_review_is_the_full_decode_of_it() {
    let path = record("complete", 36.0);
    assert!(review_matches_full_decode(&path) >= 2, "both goals past x_max are marked");

    // Paging back to windows seen before decodes no chunk again; the cache holds at most its
    // bound beyond the span on screen.
    let file = RecordingFile::open(&path).expect("open");
    let index = file.index().expect("index");
    let (mut reviewer, mut app) = Reviewer::open(&index, &path).expect("review");
    for t in [5.0, 20.0, 33.0] {
        app.set_cursor_s(t);
        reviewer.refresh(&mut app).expect("refresh");
    }
    let decoded = reviewer.chunks_decoded;
    assert!(decoded > 3, "{decoded} chunks for three windows of a 36 s recording");
    for t in [33.0, 20.0, 5.0, 20.0] {
        app.set_cursor_s(t);
        reviewer.refresh(&mut app).expect("refresh");
    }
    assert_eq!(reviewer.chunks_decoded, decoded, "windows seen before come from the cache");
    // A cache bound of 2 000 ticks beyond the span: after three windows only the last span's
    // chunks and about that many more stay, and the first window is decoded again.
    reviewer.set_cache_ticks(2000);
    let all = reference(&read_recording(&path, &TopicFilter::all()).expect("full decode"));
    let by_tick: HashMap<u64, &Point> = all.iter().map(|p| (p.tick, p)).collect();
    for t in [5.0, 20.0, 33.0] {
        app.set_cursor_s(t);
        reviewer.refresh(&mut app).expect("refresh");
        check_window(&app, &by_tick, &all, &format!("small cache, cursor at {t} s"));
    }
    let span_ticks = app.series.len();
    // Chunks are whole: the bound may be passed by the ticks of one chunk per topic.
    assert!(
        reviewer.cached_ticks() <= span_ticks + 2000 + 3 * 3000,
        "{} cached, span {span_ticks}",
        reviewer.cached_ticks()
    );
    let before = reviewer.chunks_decoded;
    app.set_cursor_s(5.0);
    reviewer.refresh(&mut app).expect("refresh");
    assert!(reviewer.chunks_decoded > before, "the evicted first window is decoded again");
    drop(index);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_recording_cut_before_its_last_flush_is_reviewed_as_far_as_it_reads() {
    let path = record("whole", 30.0);
    let bytes = std::fs::read(&path).expect("read");
    let cut = path.with_file_name("cut.mcap");
    // Cut in the last third: the preview records before the cut cover less than the ticks
    // the file still holds, so review builds its own by streaming.
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write the cut file");
    let file = RecordingFile::open(&cut).expect("open");
    assert!(file.index().expect("index").preview().is_none(), "the cut file has no whole preview");
    review_matches_full_decode(&cut);
    let app = cartlab::tui::review_app(&cut).expect("review");
    assert!(app.header.recording.unwrap_or_default().contains("(truncated:"), "the header says so");
    let _ = (std::fs::remove_file(&path), std::fs::remove_file(&cut));
}

#[test]
fn export_tells_its_progress_to_the_end() {
    let path = record("progress", 12.0);
    let out = path.with_file_name("progress-csv");
    let _ = std::fs::remove_dir_all(&out);
    let seen = std::sync::Mutex::new(Vec::new());
    let summary = cartlab::record::export::export_csv_reporting(&path, &out, &[], false, &|done, total| {
        seen.lock().unwrap().push((done, total))
    })
    .expect("export");
    let seen = seen.into_inner().unwrap();
    let total = seen[0].1;
    assert!(total > 16, "{total} chunks: more than one batch, so there is a middle to report");
    assert!(seen.iter().all(|&(_, t)| t == total), "{seen:?}");
    assert!(seen.windows(2).all(|w| w[0].0 < w[1].0), "each report further on: {seen:?}");
    assert_eq!(seen.first(), Some(&(0, total)));
    assert_eq!(seen.last(), Some(&(total, total)), "the last report is the whole");
    assert_eq!(summary.files.iter().find(|f| f.0.ends_with("_control_tick.csv")).map(|f| f.1), Some(12_000));
    let _ = (std::fs::remove_file(&path), std::fs::remove_dir_all(&out));
}

#[test]
fn the_console_checks_every_chunk_beside_the_screen_and_says_what_was_lost() {
    // The real binary in tmux: the header names the damaged chunk that no window decoded,
    // once the check beside the screen has read it.
    // 40 s: the first screen loads [0, 20 s]; the damage is in the last tenth, which only the
    // check reads.
    let path = record("flipped", 40.0);
    let mut bytes = std::fs::read(&path).expect("read");
    // A chunk near the end, by a walk of the top-level records (opcode u8, length u64 LE, body):
    // a byte in the middle of its body is in its compressed records.
    let mut chunks = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == 0x06 {
            chunks.push(pos + 9..pos + 9 + len);
        }
        pos += 9 + len;
    }
    let hit = chunks[chunks.len() * 19 / 20].clone();
    bytes[(hit.start + hit.end) / 2] ^= 0x5A;
    let bad = path.with_file_name("flipped-bad.mcap");
    std::fs::write(&bad, &bytes).expect("write");
    let socket = format!("cartlab-review-window-{}", std::process::id());
    let tmux = |args: &[&str]| {
        let out = std::process::Command::new("tmux").arg("-L").arg(&socket).args(args).output().expect("tmux");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let command = format!("{} review {}; echo exited=$?; sleep 30", env!("CARGO_BIN_EXE_cartlab"), bad.display());
    tmux(&["new-session", "-d", "-x", "160", "-y", "48", &command]);
    let started = std::time::Instant::now();
    let mut header = String::new();
    while started.elapsed() < std::time::Duration::from_secs(20) {
        header = tmux(&["capture-pane", "-p"]).lines().take(3).collect::<Vec<_>>().join("\n");
        if header.contains("damaged: 1 chunk") && !header.contains("checking every chunk") {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // `q` ends it at once (the check beside it stops with the screen).
    tmux(&["send-keys", "q"]);
    let quit = std::time::Instant::now();
    while !tmux(&["capture-pane", "-p"]).contains("exited=0") {
        assert!(quit.elapsed() < std::time::Duration::from_secs(5), "review did not exit on q");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    tmux(&["kill-server"]);
    assert!(header.contains("damaged: 1 chunk") && header.contains("s lost"), "{header}");
    assert!(!header.contains("checking every chunk"), "the check has ended: {header}");
    let _ = (std::fs::remove_file(&path), std::fs::remove_file(&bad));
}

#[test]
fn zoomed_out_past_a_minute_the_review_is_an_overview_from_the_preview_with_ticks_at_the_cursor() {
    let path = record("long", 100.0);
    let rec = read_recording(&path, &TopicFilter::all()).expect("full decode");
    let all = reference(&rec);
    let by_tick: HashMap<u64, &Point> = all.iter().map(|p| (p.tick, p)).collect();
    let file = RecordingFile::open(&path).expect("open");
    let index = file.index().expect("index");
    let (mut reviewer, mut app) = Reviewer::open(&index, &path).expect("review");
    let press = |app: &mut App, c: char| {
        cartlab::tui::input::handle_key(app, KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE))
    };
    // `-` zooms out to the whole recording, no further.
    for _ in 0..12 {
        press(&mut app, '-');
    }
    app.set_cursor_s(50.0);
    reviewer.refresh(&mut app).expect("refresh");
    let span = app.review.as_ref().unwrap().span_s;
    assert!((app.window_s - (span.1 - span.0)).abs() < 1e-9, "window {} s", app.window_s);
    assert!(app.is_overview());
    let screen = render(&app);
    assert!(screen.contains("overview: min/max per 0.1 s"), "{screen}");
    // Every quantity's extremes over the recording are the full decode's (the preview keeps
    // them as f32), from about two points per 100 ms instead of a point per tick.
    assert!(app.series.len() < all.len() / 20, "{} points for {} ticks", app.series.len(), all.len());
    let extremes = |pts: &mut dyn Iterator<Item = f64>| {
        pts.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    };
    type Get = fn(&Point) -> f64;
    let quantities: [(&str, Get); 5] =
        [("x1", |p| p.x1), ("u", |p| p.u), ("delta", |p| p.delta), ("h", |p| p.h), ("w", |p| p.w)];
    for (name, get) in quantities {
        let (lo, hi) = extremes(&mut app.series.iter().map(get));
        let (rlo, rhi) = extremes(&mut all.iter().map(get));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1e-3);
        assert!(close(lo, rlo) && close(hi, rhi), "{name}: overview [{lo}, {hi}], full decode [{rlo}, {rhi}]");
    }
    // In time order (`,` `.` and the cursor's point rely on it), with the recording's input
    // bounds: u_min −30 N from the edit at 9 s on, the session's −50 N before.
    assert!(app.series.iter().zip(app.series.iter().skip(1)).all(|(a, b)| a.t_s <= b.t_s), "time order");
    assert!(app.series.iter().filter(|p| p.t_s < 8.9).all(|p| p.u_min == -50.0));
    assert!(app.series.iter().filter(|p| p.t_s > 9.1).all(|p| p.u_min == -30.0));
    // At the cursor: real ticks, exactly the full decode's.
    let at = app.shown_point().expect("a point at the cursor");
    assert!(same(&at, by_tick[&at.tick]), "{at:?}");
    assert!((at.t_s - 50.0).abs() < 2e-3, "the tick at the cursor: {}", at.t_s);
    // `]` jumps to the first crossing, and the ticks there are real: x1 above x_max.
    app.set_cursor_s(0.0);
    reviewer.refresh(&mut app).expect("refresh");
    // (The controller switch at 5 s comes first: an edit.)
    while !app.status.as_deref().unwrap_or_default().contains("crosses x_max") {
        assert!(app.cursor_s() < 20.0, "no crossing mark: {:?}", app.status);
        press(&mut app, ']');
    }
    reviewer.refresh(&mut app).expect("refresh");
    let at = app.shown_point().expect("point");
    assert!(at.x1 > at.x_max && same(&at, by_tick[&at.tick]), "the crossing's tick: {at:?}");
    // No CSV and no residual scatter of preview points: each says why.
    let refused = cartlab::tui::export_window(&app, &path).expect_err("the overview is not ticks");
    assert!(refused.to_string().contains("zoom to 60 s or less"), "{refused}");
    press(&mut app, 's');
    reviewer.refresh(&mut app).expect("refresh");
    assert!(!app.review.as_ref().unwrap().scatter);
    assert!(app.status.as_deref().unwrap_or_default().contains("full rate"), "{:?}", app.status);
    // `+` back to a minute or less: full rate again, every tick of the window.
    while app.is_overview() {
        press(&mut app, '+');
    }
    app.set_cursor_s(70.0);
    reviewer.refresh(&mut app).expect("refresh");
    check_window(&app, &by_tick, &all, "zoomed back in");
    drop(index);
    let _ = std::fs::remove_file(&path);
}

fn render(app: &App) -> String {
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(160, 48)).expect("terminal");
    t.draw(|f| view::draw(f, app)).expect("draw");
    let buf = t.backend().buffer().clone();
    (0..buf.area.height)
        .map(|y| (0..buf.area.width).map(|x| buf[(x, y)].symbol().to_string()).collect::<String>() + "\n")
        .collect()
}

#[test]
fn export_on_a_terminal_shows_its_progress_line_and_in_a_pipe_does_not() {
    let path = record("progress-tty", 12.0);
    let (tty_out, pipe_out) = (path.with_file_name("tty-csv"), path.with_file_name("pipe-csv"));
    let socket = format!("cartlab-review-window-export-{}", std::process::id());
    let tmux = |args: &[&str]| {
        let out = std::process::Command::new("tmux").arg("-L").arg(&socket).args(args).output().expect("tmux");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let command = format!(
        "{} export {} --csv {} > /dev/null; echo exit=$?; sleep 30",
        env!("CARGO_BIN_EXE_cartlab"),
        path.display(),
        tty_out.display()
    );
    tmux(&["new-session", "-d", "-x", "200", "-y", "10", &command]);
    let started = std::time::Instant::now();
    let mut pane = String::new();
    while started.elapsed() < std::time::Duration::from_secs(30) && !pane.contains("exit=") {
        std::thread::sleep(std::time::Duration::from_millis(50));
        pane = tmux(&["capture-pane", "-p"]);
    }
    tmux(&["kill-server"]);
    assert!(pane.contains("exit=0"), "{pane}");
    assert!(pane.contains(&format!("exporting {}: 100 %", path.display())), "{pane}");
    // In a pipe: the JSON summary on stdout and nothing on stderr.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cartlab"))
        .arg("export")
        .arg(&path)
        .arg("--csv")
        .arg(&pipe_out)
        .output()
        .expect("export");
    assert!(out.status.success() && out.stderr.is_empty(), "{out:?}");
    let _ = (std::fs::remove_file(&path), std::fs::remove_dir_all(&tty_out), std::fs::remove_dir_all(&pipe_out));
}

#[test]
fn the_scatter_of_a_window_takes_the_input_bounds_edited_before_it() {
    // u_min goes to −8 N at 9 s; at 12 s the goal drops to −1 cm and the controller, holding
    // the loaded cart on the shaken table, pulls at that bound now and then. A window from 10 s
    // must leave out the ticks at −8 N (saturated, their force says nothing of the plant), which
    // it would keep under the start bound −50 N (the DAC sends −7.9996 N for −8: a code).
    // (Under the CLF-QP: the robust controller refuses bounds no state is safe under.)
    let script = "[[step]]\nat = 0.1\narm = true\n\
                  [[step]]\nat = 1.0\nset = { x_d = 0.0 }\n\
                  [[step]]\nat = 5.0\ncontroller = \"clf-qp\"\nforce = true\n\
                  [[step]]\nat = 9.0\nset = { u_min = -8.0 }\n\
                  [[step]]\nat = 12.0\nset = { x_d = -0.01 }\n";
    let path = record_with("bounds", 16.0, script);
    let rec = read_recording(&path, &TopicFilter::all()).expect("full decode");
    assert!(rec.params.iter().any(|p| p.applied && p.intent == "set u_min = -8"), "{:?}", rec.params);
    let at_bound: Vec<f64> =
        rec.ticks.iter().filter(|t| t.t_s > 10.5 && t.u_sent_n <= -8.0 + 0.01).map(|t| t.t_s).collect();
    assert!(at_bound.len() > 5, "the pull at 12 s saturates at the edited bound: {at_bound:?}");
    let file = RecordingFile::open(&path).expect("open");
    let index = file.index().expect("index");
    let res =
        cartlab::identify::residual::window_residuals(&index, &path, (10.0, 16.0), &rec.params).expect("residuals");
    assert!(!res.t_s.is_empty(), "armed, unsaturated ticks in the window");
    for t in &at_bound {
        assert!(!res.t_s.iter().any(|r| (r - t).abs() < 1e-9), "the tick at {t} s sat at u_min = −8 N");
    }
    // Without the edit (the start bounds only), those ticks would count as unsaturated.
    let none = cartlab::identify::residual::window_residuals(&index, &path, (10.0, 16.0), &[]).expect("residuals");
    assert!(at_bound.iter().any(|t| none.t_s.iter().any(|r| (r - t).abs() < 1e-9)), "the test can tell");
    drop(index);
    let _ = std::fs::remove_file(&path);
}
