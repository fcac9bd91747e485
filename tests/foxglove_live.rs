//! The live view (`cartlab run --foxglove`), through the binary and real sockets, watched by a
//! Foxglove client written in Python from the protocol's public description
//! (`tests/support/foxglove_client.py`): what it advertises and sends validates against the
//! schemas it advertised and is byte for byte the recording's; a client that stops reading is
//! disconnected while another keeps receiving; with no client a session runs exactly as one
//! without; and (`#[ignore]`d) what two watching clients cost the loop's period error.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The recorded topics, and the live view's log topic.
const RECORDED: [&str; 7] =
    ["/cart/sample", "/cart/state", "/sim/truth", "/control/tick", "/control/params", "/events", "/loop/stats"];
const LOG_TOPIC: &str = "/events/log";

/// A `cartlab run` serving its live view, killed if the test fails before it ends.
struct Serving {
    child: Option<Child>,
    url: String,
    stderr: mpsc::Receiver<String>,
}

impl Serving {
    /// Starts `cartlab run ARGS --foxglove 127.0.0.1:0` and waits for the address it serves.
    fn start(args: &[&str]) -> Serving {
        let mut child = common::cartlab()
            .args(["run"])
            .args(args)
            .args(["--foxglove", "127.0.0.1:0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn cartlab");
        let stderr = child.stderr.take().expect("stderr");
        let (url_tx, url_rx) = mpsc::channel();
        let (rest_tx, rest_rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut rest = String::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(url) = line.split_whitespace().find(|w| w.starts_with("ws://")) {
                    let _ = url_tx.send(url.to_string());
                }
                rest += &line;
                rest += "\n";
            }
            let _ = rest_tx.send(rest);
        });
        let mut serving = Serving { child: Some(child), url: String::new(), stderr: rest_rx };
        match url_rx.recv_timeout(Duration::from_secs(60)) {
            Ok(url) => serving.url = url,
            Err(_) => {
                let out = serving.finish();
                panic!("no live view address on stderr: {}", String::from_utf8_lossy(&out.stderr));
            }
        }
        serving
    }

    /// Waits for the session to end: its output, stderr included.
    fn finish(&mut self) -> Output {
        let child = self.child.take().expect("running");
        let mut out = child.wait_with_output().expect("wait");
        out.stderr = self.stderr.recv_timeout(Duration::from_secs(10)).unwrap_or_default().into_bytes();
        out
    }
}

impl Drop for Serving {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn client(args: &[&str]) -> Child {
    Command::new(common::python())
        .arg(common::repo_path("tests/support/foxglove_client.py"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python client")
}

/// The client's report (its last stdout line), or a panic with what it printed.
fn report(child: Child) -> Value {
    let out = child.wait_with_output().expect("client");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "client failed: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(text.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("client report: {e}: {text}"))
}

fn u64_of(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not an integer: {v}"))
}

/// Arms at 3 s, edits x_max at 4 s, disarms at 5 s: three events while the clients watch.
fn events_script(dir: &Path) -> PathBuf {
    let script = dir.join("events.toml");
    std::fs::write(
        &script,
        "[[step]]\nat = 3.0\narm = true\n[[step]]\nat = 4.0\nset = { x_max = 0.012 }\n[[step]]\nat = 5.0\narm = false\n",
    )
    .expect("script");
    script
}

#[test]
fn a_client_gets_the_recordings_messages_live_and_a_client_that_stops_reading_is_dropped() {
    let dir = scratch("foxglove-live");
    let script = events_script(&dir);
    let rec = dir.join("live.mcap");
    let mut serving = Serving::start(&[
        "--sim",
        "--headless",
        "--duration",
        "10",
        "--json",
        "--script",
        script.to_str().expect("utf-8"),
        "--record",
        rec.to_str().expect("utf-8"),
    ]);
    let watcher = client(&["watch", &serving.url, "7", "/control/tick", "/events", LOG_TOPIC]);
    let staller = client(&["stall", &serving.url, "4", "/control/tick"]);
    let a = report(watcher);
    let b = report(staller);
    let out = serving.finish();
    let summary = common::json(&out);

    // The handshake: the subprotocol, no capability (read-only), the recording's channels.
    assert_eq!(a["subprotocol"], "foxglove.sdk.v1", "{}", a["subprotocol"]);
    assert_eq!(a["server"]["capabilities"], serde_json::json!([]), "read-only: nothing a client could send in");
    for topic in RECORDED.iter().chain([&LOG_TOPIC]) {
        let c = &a["advertised"][topic];
        assert_eq!(
            (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
            (Some("json"), Some("jsonschema")),
            "{topic}"
        );
    }
    assert_eq!(a["advertised"]["/control/tick"]["schemaName"], "cartlab.TickMsg");
    assert_eq!(a["advertised"][LOG_TOPIC]["schemaName"], "foxglove.Log");
    assert_eq!(a["errors"], serde_json::json!([]), "every validated message matches its advertised schema");

    // Every tick, in order, timed like the recording (log time = start + t_s).
    let ticks = &a["topics"]["/control/tick"];
    let (first, last, count) = (u64_of(&ticks["first_tick"]), u64_of(&ticks["last_tick"]), u64_of(&ticks["count"]));
    assert!(count >= 2000 && u64_of(&ticks["validated"]) >= 200, "{ticks}");
    assert_eq!(ticks["increasing"], true);
    assert!(u64_of(&ticks["offset_spread_ns"]) <= 1, "one session start for every message: {ticks}");
    // And it is the recording's: the loop's own start, written into the recording's session
    // metadata once the loop began (module `vocab::origin`).
    let info = common::json(&common::cartlab().arg("info").arg(&rec).arg("--json").output().expect("info"));
    let recorded_start: u64 = info["session"]["start_unix_ns"].as_str().expect("ns as text").parse().expect("ns");
    assert!(
        u64_of(&ticks["offset_ns"]).abs_diff(recorded_start) <= 1,
        "live {} recorded {recorded_start}",
        ticks["offset_ns"]
    );
    // The watcher kept receiving through the other client's stall: at most a second missing
    // anywhere, most ticks received, and messages after the staller came back.
    assert!(u64_of(&ticks["max_gap_ticks"]) < 1000, "{ticks}");
    assert!(count * 10 >= (last - first + 1) * 8, "{count} of ticks {first}..={last}");
    assert!(u64_of(&ticks["last_log_time"]) > u64_of(&b["resumed_at_ns"]), "the watcher outlived the stall");

    // The three scripted events, on /events and again as foxglove.Log at the same log times.
    let events = &a["topics"]["/events"];
    let kinds: Vec<&str> =
        events["samples"].as_array().expect("samples").iter().filter_map(|e| e["kind"].as_str()).collect();
    for kind in ["armed", "edited", "disarmed"] {
        assert!(kinds.contains(&kind), "{kind} in {kinds:?}");
    }
    assert_eq!(events["validated"], events["count"]);
    let logs = &a["topics"][LOG_TOPIC];
    assert_eq!(logs["count"], events["count"], "one log message per event");
    let times = |t: &Value| -> Vec<u64> { t["raw"].as_array().expect("raw").iter().map(|m| u64_of(&m[0])).collect() };
    assert_eq!(times(logs), times(events));
    for (raw, sample) in logs["raw"].as_array().expect("raw").iter().zip(logs["samples"].as_array().expect("s")) {
        let ts = &sample["timestamp"];
        assert_eq!(u64_of(&ts["sec"]) * 1_000_000_000 + u64_of(&ts["nsec"]), u64_of(&raw[0]), "{sample}");
        assert_eq!(sample["level"], 2, "arming, edits and disarming are info: {sample}");
        assert!(sample["name"].as_str().is_some_and(|n| n.starts_with("cartlab/")), "{sample}");
    }

    // The client that never read was cut off: its connection ended without a close, nothing
    // reached it in the last second of its stall, and the server counted it.
    assert!(b["closed"].is_string(), "the stalled client's connection ended: {}", b["closed"]);
    let b_ticks = &b["topics"]["/control/tick"];
    assert!(u64_of(&b_ticks["count"]) < count, "{b_ticks}");
    assert!(u64_of(&b_ticks["last_log_time"]) + 1_000_000_000 < u64_of(&b["resumed_at_ns"]), "{b}");
    assert_eq!(summary["live_view"]["clients"], 2, "{}", summary["live_view"]);
    assert_eq!(summary["live_view"]["clients_stalled"], 1, "{}", summary["live_view"]);
    assert_eq!(summary["ticks"], 10_000);
    assert_eq!(summary["intents_applied"], 3);
    assert!(summary["live_dropped"].is_u64(), "{summary}");

    // Live and recorded are the same schemas and the same bytes at the same log times.
    let report_file = dir.join("watch.json");
    std::fs::write(&report_file, a.to_string()).expect("report");
    let cmp = Command::new(common::python())
        .arg(common::repo_path("tests/support/foxglove_client.py"))
        .arg("compare")
        .arg(&report_file)
        .arg(&rec)
        .output()
        .expect("compare");
    assert!(cmp.status.success(), "compare: {}", String::from_utf8_lossy(&cmp.stderr));
    let cmp: Value = serde_json::from_slice(&cmp.stdout).expect("compare report");
    assert_eq!(cmp["mismatches"], serde_json::json!([]), "{cmp}");
    assert!(u64_of(&cmp["compared"]) >= 20 + 3, "ticks and events compared: {cmp}");
    // The seven topics and /events/log (the scene's protobuf is compared in its own test).
    assert_eq!(cmp["recorded_topics"].as_array().map(Vec::len), Some(8), "{cmp}");
}

/// Keys of a run summary that measure time, not behaviour.
const TIMING: [&str; 10] = [
    "period_error_p50_us",
    "period_error_p99_us",
    "period_error_max_us",
    "missed_deadlines",
    "step_p50_us",
    "step_p99_us",
    "solve_p99_us",
    "latency_p99_us",
    "cpu_percent",
    "live_view",
];

#[test]
fn a_session_with_the_live_view_and_no_client_runs_as_one_without() {
    let dir = scratch("foxglove-idle");
    let script = events_script(&dir);
    let args = ["run", "--sim", "--case", "2", "--headless", "--duration", "6", "--lock-step", "--json", "--script"];
    let run = |extra: &[&str]| {
        let out = common::cartlab().args(args).arg(&script).args(extra).output().expect("runs");
        common::json(&out)
    };
    let without = run(&[]);
    let with = run(&["--foxglove", "127.0.0.1:0"]);
    assert_eq!(with["live_view"]["clients"], 0, "{}", with["live_view"]);
    assert_eq!(with["live_dropped"], 0, "nothing is queued, so nothing dropped, while nobody watches");
    let strip = |mut v: Value| {
        for k in TIMING {
            v.as_object_mut().expect("object").remove(k);
        }
        v
    };
    let (with, without) = (strip(with), strip(without));
    assert_eq!(with, without, "the same session, live view or not");
    assert_eq!(with["ticks"], 6000);
    assert_eq!(with["intents_applied"], 3, "{with}");
}

#[test]
fn a_taken_address_is_refused_before_the_session_starts() {
    let dir = scratch("foxglove-taken");
    let rec = dir.join("never.mcap");
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = taken.local_addr().expect("addr").to_string();
    let out = common::cartlab()
        .args(["run", "--sim", "--headless", "--duration", "1", "--lock-step", "--foxglove", &addr, "--record"])
        .arg(&rec)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("live view: cannot listen on {addr}")), "{err}");
    assert!(out.stdout.is_empty(), "no session ran: {}", String::from_utf8_lossy(&out.stdout));
    assert!(!rec.exists(), "no recording is begun for a session that cannot start");
}

#[test]
fn the_rig_file_turns_the_live_view_on_and_its_address_is_checked() {
    let case1 = std::fs::read_to_string(common::repo_path("rigs/sim-case1.toml")).expect("case 1");
    let file = Path::new("rigs/watched.toml");
    let rig =
        cartlab::rig::Rig::parse(file, &format!("{case1}\n[live]\nfoxglove = \"0.0.0.0:9000\"\n")).expect("valid");
    assert_eq!(rig.foxglove, Some("0.0.0.0:9000".parse().expect("addr")));
    assert_eq!(cartlab::rig::Rig::parse(file, &case1).expect("valid").foxglove, None);
    let err = cartlab::rig::Rig::parse(file, &format!("{case1}\n[live]\nfoxglove = \"lab-pc:8765\"\n"))
        .expect_err("a host name is not an address")
        .to_string();
    assert!(err.starts_with("rigs/watched.toml: `live.foxglove`: `lab-pc:8765` is not an IP address"), "{err}");
    let err = cartlab::rig::Rig::parse(file, &format!("{case1}\n[live]\nport = 8765\n")).expect_err("unknown key");
    assert!(err.to_string().contains("live.port") || err.to_string().contains("unknown field `port`"), "{err}");

    // On the binary: the rig's live view runs; `--no-foxglove` turns it off for one run.
    let dir = scratch("foxglove-rig");
    let watched = dir.join("watched.toml");
    std::fs::write(&watched, format!("{case1}\n[live]\nfoxglove = \"127.0.0.1:0\"\n")).expect("rig");
    let run = |extra: &[&str]| {
        let args = ["run", "--headless", "--duration", "0.5", "--lock-step", "--json", "--rig"];
        common::json(&common::cartlab().args(args).arg(&watched).args(extra).output().expect("runs"))
    };
    assert_eq!(run(&[])["live_view"]["clients"], 0, "the rig's live view served");
    assert!(run(&["--no-foxglove"])["live_view"].is_null(), "and --no-foxglove turns it off");
}

/// The shipped layout (rigs/foxglove-layout.json) plots fields the live view serves: every
/// plotted path's topic is served and its field is in the topic's schema; the log panel reads
/// the log topic; every panel is placed.
#[test]
fn the_shipped_layout_plots_what_the_live_view_serves() {
    let text = std::fs::read_to_string(common::repo_path("rigs/foxglove-layout.json")).expect("layout");
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let schema_of = |topic: &str| -> Value {
        let json = match cartlab::record::Topic::from_name(topic) {
            Some(t) => t.schema_json().expect("schema"),
            None if topic == LOG_TOPIC => cartlab::live::LogMsg::schema_json().expect("schema"),
            None => panic!("the layout reads {topic}, which the live view does not serve"),
        };
        serde_json::from_slice(&json).expect("schema JSON")
    };
    let panels = layout["configById"].as_object().expect("configById");
    let mut plotted = Vec::new();
    for (id, config) in panels {
        for path in config["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().expect("path");
            let (topic, field) = value.split_once('.').expect("topic.field");
            let field = field.split('[').next().expect("field");
            assert!(schema_of(topic)["properties"].get(field).is_some(), "{id}: {value}: no field {field} in {topic}");
            plotted.push(value);
        }
        for key in ["topicToRender", "topicPath"] {
            if let Some(topic) = config[key].as_str() {
                schema_of(topic);
            }
        }
        assert!(text.matches(&format!("\"{id}\"")).count() == 2, "{id} is configured once and placed once");
    }
    for want in ["/control/tick.x_max_m", "/control/tick.delta_slack", "/control/tick.u_n", "/sim/truth.x_m[0]"] {
        assert!(plotted.contains(&want), "{want} in {plotted:?}");
    }
    assert_eq!(
        panels.iter().find(|(id, _)| id.starts_with("RosOut!")).map(|(_, c)| &c["topicToRender"]),
        Some(&Value::from(LOG_TOPIC))
    );
}

/// Lateness of a bare `clock_nanosleep(TIMER_ABSTIME)` loop at 1 kHz for `seconds`, at the
/// loop thread's priority (SCHED_FIFO if the host grants it, as it does the loop's): the
/// host's own wake-up lateness, sorted [µs], and whether it ran SCHED_FIFO.
fn host_lateness_us(seconds: f64) -> (Vec<f64>, bool) {
    std::thread::spawn(move || {
        let realtime = cartlab::host::try_realtime_priority();
        let period_ns: i64 = 1_000_000;
        let mut next = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `next` is a valid timespec for the call to fill.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut next) };
        let n = (seconds * 1e3) as usize;
        let mut late = Vec::with_capacity(n);
        for _ in 0..n {
            next.tv_nsec += period_ns;
            if next.tv_nsec >= 1_000_000_000 {
                next.tv_nsec -= 1_000_000_000;
                next.tv_sec += 1;
            }
            let mut now = libc::timespec { tv_sec: 0, tv_nsec: 0 };
            // SAFETY: both timespecs are valid; a null remainder is allowed with TIMER_ABSTIME.
            unsafe {
                libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &next, std::ptr::null_mut());
                libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now);
            }
            let ns = (now.tv_sec - next.tv_sec) as f64 * 1e9 + (now.tv_nsec - next.tv_nsec) as f64;
            late.push(ns.max(0.0) / 1e3);
        }
        late.sort_by(f64::total_cmp);
        (late, realtime)
    })
    .join()
    .expect("baseline thread")
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    quantile(&v, 0.5)
}

/// A measurement, not a check: `cargo test --release --test foxglove_live period_error --
/// --ignored --nocapture` runs, three rounds over, three real-time 1 kHz sessions of 10 s on
/// the simulator (no live view; the live view and no client; the live view and two clients
/// subscribed to every topic), each right after 5 s of the bare `clock_nanosleep` baseline, and
/// prints each session's period error p50/p99 beside its baseline's, their ratios, and per
/// configuration the median ratio over the rounds.
#[test]
#[ignore = "measurement: run in release with --ignored --nocapture"]
fn period_error_with_and_without_two_watching_clients_and_400_idle_sockets() {
    const ROUNDS: usize = 3;
    // (label, live view, watching clients, idle sockets that never send a handshake)
    let configs = [
        ("no live view", false, 0, 0),
        ("live view, no client", true, 0, 0),
        ("live view, 2 clients", true, 2, 0),
        ("2 clients + 400 idle", true, 2, 400),
    ];
    let all: Vec<&str> = RECORDED.iter().copied().chain([LOG_TOPIC]).collect();
    let mut ratios: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); configs.len()];
    for round in 1..=ROUNDS {
        for (i, &(label, live, clients, idle)) in configs.iter().enumerate() {
            let (base, base_rt) = host_lateness_us(5.0);
            let (b50, b99) = (quantile(&base, 0.5), quantile(&base, 0.99));
            let args = ["--sim", "--case", "2", "--headless", "--duration", "10", "--json"];
            let summary = if live {
                let mut serving = Serving::start(&args);
                let addr = serving.url.trim_start_matches("ws://").trim_end_matches('/').to_string();
                // Held open for the whole run (issue 27: idle sockets must not cost the loop).
                let _idle: Vec<std::net::TcpStream> =
                    (0..idle).filter_map(|_| std::net::TcpStream::connect(&addr).ok()).collect();
                let mut watching = Vec::new();
                for _ in 0..clients {
                    let mut topics = vec!["watch", &serving.url, "9"];
                    topics.extend(&all);
                    watching.push(client(&topics));
                }
                for r in watching.into_iter().map(report) {
                    assert_eq!(r["errors"], serde_json::json!([]), "{}", r["errors"]);
                    let n = u64_of(&r["topics"]["/control/tick"]["count"]);
                    assert!(n > 5_000, "a watching client received {n} ticks");
                }
                common::json(&serving.finish())
            } else {
                common::json(&common::cartlab().arg("run").args(args).output().expect("runs"))
            };
            let p50 = summary["period_error_p50_us"].as_f64().unwrap_or(f64::NAN);
            let p99 = summary["period_error_p99_us"].as_f64().unwrap_or(f64::NAN);
            ratios[i].0.push(p50 / b50);
            ratios[i].1.push(p99 / b99);
            eprintln!(
                "round {round} {label:<22} loop p50 {p50:6.1} µs p99 {p99:6.1} µs (SCHED_FIFO {}) | host nanosleep p50 \
                 {b50:6.1} µs p99 {b99:6.1} µs (SCHED_FIFO {base_rt}) | ratio p50 {:.3} p99 {:.2} | live_dropped {}",
                summary["realtime_scheduling"],
                p50 / b50,
                p99 / b99,
                summary["live_dropped"],
            );
        }
    }
    for ((label, ..), (r50, r99)) in configs.iter().zip(ratios) {
        eprintln!("{label:<22} median over {ROUNDS} rounds: ratio p50 {:.3} p99 {:.2}", median(r50), median(r99));
    }
}

/// The cartlab process's resident memory [kB] (`VmRSS` of /proc/PID/status).
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS")
}

/// Finding (issue 27): connections that never complete the WebSocket handshake were never
/// timed out; 400 of them made every later viewer fail, 3000 raised the RSS from 22 to 114 MB.
/// Now the oldest waiting one is evicted by a newer one and each is closed after the handshake
/// limit: a viewer connecting after 400 idle sockets (all still open on our side) gets the
/// stream, and the server's memory does not grow with them.
#[test]
fn four_hundred_idle_connections_neither_keep_a_viewer_out_nor_grow_the_server() {
    let mut serving = Serving::start(&["--sim", "--headless", "--duration", "12", "--json"]);
    let pid = serving.child.as_ref().expect("running").id();
    let addr = serving.url.trim_start_matches("ws://").trim_end_matches('/').to_string();
    std::thread::sleep(Duration::from_millis(500));
    let before_kb = rss_kb(pid);
    let idle: Vec<std::net::TcpStream> = (0..400)
        .map(|i| std::net::TcpStream::connect(&addr).unwrap_or_else(|e| panic!("connection {i}: {e}")))
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let with_idle_kb = rss_kb(pid);
    let a = report(client(&["watch", &serving.url, "3", "/control/tick"]));
    let ticks = &a["topics"]["/control/tick"];
    assert!(u64_of(&ticks["count"]) >= 1000, "the viewer after 400 idle sockets got the stream: {ticks}");
    assert_eq!(a["errors"], serde_json::json!([]));
    drop(idle);
    let out = serving.finish();
    let summary = common::json(&out);
    let live = &summary["live_view"];
    // Only the viewer is a client: the 400 never completed a handshake (issue 28: the count
    // once included them).
    assert_eq!(u64_of(&live["clients"]), 1, "{live}");
    assert!(u64_of(&live["handshakes_dropped"]) >= 400 - 16, "each idle one evicted or timed out: {live}");
    // Measured +1.7 MB; before the handshake limit each idle connection held ~31 kB (3000:
    // +92 MB), so 400 were +12 MB.
    assert!(
        with_idle_kb < before_kb + 6 * 1024,
        "RSS {before_kb} kB before, {with_idle_kb} kB with 400 idle connections"
    );
    eprintln!("RSS {before_kb} kB before, {with_idle_kb} kB with 400 idle connections; {live}");
}

#[test]
fn the_official_npm_client_connects_offering_only_its_own_subprotocol() {
    // `@foxglove/ws-protocol`'s FoxgloveClient over `ws`, offering only
    // FoxgloveClient.SUPPORTED_SUBPROTOCOL ("foxglove.websocket.v1"), as Lichtblick and the
    // client's own users connect. The SDK alone answered it HTTP 400; the relay renames the
    // protocol in the handshake (module `live::subprotocol`), so the client connects, sees its
    // own protocol named back, and gets the session's channels and messages. A client offering
    // the SDK's name is the other tests' (`foxglove.sdk.v1`, negotiated as it is).
    let script = common::foxglove_npm_client();
    let mut serving = Serving::start(&["--sim", "--headless", "--duration", "8"]);
    let out = Command::new("node")
        .arg(script)
        .args([serving.url.as_str(), "/control/tick", "200"])
        .output()
        .expect("node runs the npm client");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "the npm client failed: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    let r: Value = serde_json::from_str(text.lines().last().unwrap_or("")).expect("the client's report");
    assert_eq!(r["subprotocol"], "foxglove.websocket.v1", "{r}");
    assert!(r["serverName"].as_str().is_some_and(|n| n.starts_with("cartlab")), "{r}");
    let channels = r["channels"].as_array().expect("channels");
    for topic in ["/control/tick", "/cart/state", "/events", "/events/log"] {
        let c = channels.iter().find(|c| c["topic"] == topic).unwrap_or_else(|| panic!("{topic} advertised: {r}"));
        assert_eq!((c["encoding"].as_str(), c["schemaEncoding"].as_str()), (Some("json"), Some("jsonschema")), "{c}");
    }
    assert_eq!(u64_of(&r["received"]), 200, "{r}");
    // Messages decoded as the ticks they are, their log times a millisecond apart at 1 kHz.
    let first = &r["firstMessage"];
    assert!(first["tick"].is_u64() && first["x_max_m"].is_f64() && first["controller"].is_string(), "{first}");
    let times: Vec<u64> =
        r["logTimesNs"].as_array().unwrap().iter().map(|t| t.as_str().unwrap().parse().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[1] > w[0]), "log times increase");
    let span_ms = (times[times.len() - 1] - times[0]) as f64 / 1e6;
    assert!((150.0..=250.0).contains(&span_ms), "200 ticks over {span_ms} ms");
    let done = serving.finish();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
}

#[test]
fn a_viewer_that_joins_after_the_edits_gets_the_params_in_force_and_the_events_it_missed() {
    // The npm client joins at 6 s, after the script's arm (3 s), x_max edit (4 s) and disarm
    // (5 s): it is sent, on subscribing and to it alone, the last /control/params record (the
    // edit's: x_max 12 mm) and the events so far on /events and /events/log, each at the log
    // time it was published with; before, a late viewer saw no parameters and no earlier event.
    let dir = scratch("foxglove-late");
    let script = events_script(&dir);
    let mut serving =
        Serving::start(&["--sim", "--headless", "--duration", "10", "--script", script.to_str().unwrap()]);
    std::thread::sleep(Duration::from_secs(6));
    let npm = common::foxglove_npm_client();
    let join = |topic: &str, count: &str| -> Value {
        let out = Command::new("node")
            .arg(npm.as_os_str())
            .args([serving.url.as_str(), topic, count])
            .output()
            .expect("node");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{topic}: {text}\n{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_str(text.lines().last().unwrap_or("")).expect("the client's report")
    };
    let params = join("/control/params", "1");
    let p = &params["messages"][0];
    assert_eq!(p["x_max_m"].as_f64(), Some(0.012), "the params in force: the edit's ({p})");
    let events = join("/events", "3");
    let kinds: Vec<&str> = events["messages"].as_array().unwrap().iter().filter_map(|e| e["kind"].as_str()).collect();
    for kind in ["armed", "edited", "disarmed"] {
        assert!(kinds.contains(&kind), "{kind} among the events sent to the late viewer: {kinds:?}");
    }
    let logs = join("/events/log", "3");
    let texts: Vec<&str> = logs["messages"].as_array().unwrap().iter().filter_map(|l| l["message"].as_str()).collect();
    assert!(texts.iter().any(|t| t.contains("x_max")), "the edit among the foxglove.Log messages: {texts:?}");
    let done = serving.finish();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    // Sent at the times they were published with, in session order, the script's steps a
    // second apart.
    let times: Vec<u64> =
        events["logTimesNs"].as_array().unwrap().iter().map(|t| t.as_str().unwrap().parse().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[1] >= w[0]), "in session order: {times:?}");
    let armed_at = kinds.iter().position(|k| *k == "armed").unwrap();
    let disarmed_at = kinds.iter().position(|k| *k == "disarmed").unwrap();
    let apart_s = (times[disarmed_at] - times[armed_at]) as f64 / 1e9;
    assert!((apart_s - 2.0).abs() < 0.01, "armed at 3 s, disarmed at 5 s: {apart_s} s apart");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_live_scene_is_the_recordings_byte_for_byte() {
    // `/scene` (foxglove.SceneUpdate, protobuf) through the npm client, against the same
    // session's recording: every message the viewer got is the recorded one at its log time.
    let dir = scratch("foxglove-scene");
    let rec = dir.join("r.mcap");
    let mut serving =
        Serving::start(&["--sim", "--case", "5", "--headless", "--duration", "6", "--record", rec.to_str().unwrap()]);
    let out = Command::new("node")
        .arg(common::foxglove_npm_client())
        .args([serving.url.as_str(), "/scene", "40"])
        .output()
        .expect("node runs the npm client");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "the npm client failed: {text}\n{}", String::from_utf8_lossy(&out.stderr));
    let r: Value = serde_json::from_str(text.lines().last().unwrap_or("")).expect("the client's report");
    let c = r["channels"].as_array().unwrap().iter().find(|c| c["topic"] == "/scene").expect("/scene advertised");
    assert_eq!((c["encoding"].as_str(), c["schemaName"].as_str()), (Some("protobuf"), Some("foxglove.SceneUpdate")));
    let done = serving.finish();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let bytes = std::fs::read(&rec).expect("recording");
    let recorded: std::collections::BTreeMap<u64, Vec<u8>> = mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == "/scene")
        .map(|m| (m.log_time, m.data.into_owned()))
        .collect();
    let hex = |s: &str| -> Vec<u8> {
        (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
    };
    let times = r["logTimesNs"].as_array().unwrap();
    assert_eq!(times.len(), 40);
    for (t, m) in times.iter().zip(r["messages"].as_array().unwrap()) {
        let t: u64 = t.as_str().unwrap().parse().unwrap();
        let got = hex(m["hex"].as_str().expect("protobuf bytes, not decoded"));
        assert_eq!(
            recorded.get(&t),
            Some(&got),
            "the live /scene message at {t} is the recorded one (recorded from {:?})",
            recorded.keys().take(3).collect::<Vec<_>>()
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}
