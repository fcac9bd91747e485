//! The recording's well-known channels (`record::wellknown`), read back by Python's `mcap` and
//! decoded from the file's own schemas (`tests/support/read_scene.py`: the protobuf classes
//! come from the descriptor sets in the schema records, not from cartlab or the Foxglove SDK):
//! `/events/log` (`foxglove.Log`) says every event of `/events` again; `/scene`
//! (`foxglove.SceneUpdate`) and `/tf` (`foxglove.FrameTransforms`) draw the rig at 50 Hz, each
//! cart where the simulator says it is, the barrier and the set point where the tick says, and
//! the table's acceleration as the truth gives it. The live view serves the same bytes
//! (tests/foxglove_live.rs, the npm client).

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartlab-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Case 5 (two carts, the table shaken), lock-step for 3 s: armed at 0.5 s, x_max edited to
/// 12 mm at 1 s and x_d to 5 mm at 2 s; the scene's report.
fn recorded_scene(dir: &std::path::Path) -> Value {
    let script = dir.join("s.toml");
    std::fs::write(
        &script,
        "[[step]]\nat = 0.5\narm = true\n[[step]]\nat = 1.0\nset = { x_max = 0.012 }\n\
         [[step]]\nat = 2.0\nset = { x_d = 0.005 }\n",
    )
    .unwrap();
    let rec = dir.join("r.mcap");
    let out = common::cartlab()
        .args(["run", "--sim", "--case", "5", "--headless", "--lock-step", "--duration", "3", "--script"])
        .arg(&script)
        .arg("--record")
        .arg(&rec)
        .output()
        .expect("run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read = std::process::Command::new(common::python())
        .arg(common::repo_path("tests/support/read_scene.py"))
        .arg(&rec)
        .output()
        .expect("python");
    assert!(read.status.success(), "{}", String::from_utf8_lossy(&read.stderr));
    serde_json::from_slice(&read.stdout).expect("report")
}

fn entity<'a>(scene: &'a Value, id: &str) -> &'a Value {
    scene["entities"].as_array().unwrap().iter().find(|e| e["id"] == id).unwrap_or_else(|| panic!("{id}: {scene}"))
}

fn ns(t: &Value) -> u64 {
    t.as_str().unwrap().parse().unwrap()
}

#[test]
fn the_scene_draws_each_cart_where_the_simulator_has_it_and_the_bounds_where_the_tick_has_them() {
    let dir = scratch("scene");
    let r = recorded_scene(&dir);
    for (topic, name, encoding) in [
        ("/scene", "foxglove.SceneUpdate", "protobuf"),
        ("/tf", "foxglove.FrameTransforms", "protobuf"),
        ("/events/log", "foxglove.Log", "jsonschema"),
    ] {
        let c = &r["channels"][topic];
        assert_eq!((c["schema_name"].as_str(), c["schema_encoding"].as_str()), (Some(name), Some(encoding)), "{c}");
    }
    let scenes = r["scene"].as_array().unwrap();
    let tfs = r["tf"].as_array().unwrap();
    // 50 Hz of a 3 s session: the first tick of every 20 ms, 150 of them, 20 ms apart.
    assert_eq!((scenes.len(), tfs.len()), (150, 150));
    let times: Vec<u64> = scenes.iter().map(|s| ns(&s["t"])).collect();
    assert!(times.windows(2).all(|w| w[1] - w[0] == 20_000_000), "20 ms apart");
    let (mut shaken_both_ways, mut carts_checked) = ((false, false), 0);
    for (scene, tf) in scenes.iter().zip(tfs) {
        assert_eq!(scene["t"], tf["t"]);
        let truth = &r["truth"][scene["t"].as_str().unwrap()];
        let tick = &r["tick"][scene["t"].as_str().unwrap()];
        assert!(truth.is_object() && tick.is_object(), "a scene at a tick's own log time");
        // Each cart's frame at its rest position on the rail plus its true position, exactly.
        let frames = tf["frames"].as_array().unwrap();
        assert_eq!(frames.len(), 2, "two carts in case 5");
        for (i, f) in frames.iter().enumerate() {
            assert_eq!((f[0].as_str(), f[1].as_str()), (Some("rail"), Some(format!("cart{}", i + 1).as_str())));
            let want = i as f64 * cartlab::record::wellknown::scene::CART_SPACING_M + truth["x_m"][i].as_f64().unwrap();
            assert_eq!(f[2].as_f64().unwrap(), want, "cart {} at {}", i + 1, scene["t"]);
            let cart = entity(scene, &format!("cart{}", i + 1));
            assert_eq!((cart["frame"].as_str(), cart["frame_locked"].as_bool()), (f[1].as_str(), Some(true)));
            carts_checked += 1;
        }
        assert_eq!(entity(scene, "x_max")["cube_x"], tick["x_max_m"], "the plane at the tick's x_max");
        assert_eq!(entity(scene, "x_d")["cube_x"], tick["x_d_m"], "the marker at the tick's x_d");
        // Cart 1 is coloured armed (blue) exactly while the tick says so.
        let armed = entity(scene, "cart1")["cube_color"][2].as_f64().unwrap() > 0.9;
        assert_eq!(armed, tick["safety"] == "armed", "{}", tick["safety"]);
        // The table arrow: 5 mm per m/s², pointing the way the table accelerates.
        let a = truth["table_accel_m_s2"].as_f64().expect("the truth carries the table's acceleration");
        let arrow = entity(scene, "table");
        assert!((arrow["arrow_length"].as_f64().unwrap() - (a.abs() * 0.005).max(1e-4)).abs() < 1e-12);
        assert_eq!(arrow["arrow_sign"].as_i64().unwrap(), if a < 0.0 { -1 } else { 1 });
        shaken_both_ways.0 |= a > 1.0;
        shaken_both_ways.1 |= a < -1.0;
    }
    assert_eq!(carts_checked, 300);
    assert_eq!(shaken_both_ways, (true, true), "a 2 m/s² table drawn both ways");
    // The edits reach the scene: the plane at 10 then 12 mm, the marker moved to 5 mm.
    let planes: Vec<f64> = scenes.iter().map(|s| entity(s, "x_max")["cube_x"].as_f64().unwrap()).collect();
    assert_eq!((planes[0], planes[149]), (0.01, 0.012));
    assert_eq!(entity(&scenes[149], "x_d")["cube_x"].as_f64(), Some(0.005));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn every_event_is_recorded_again_as_foxglove_log_at_its_own_time() {
    let dir = scratch("events-log");
    let r = recorded_scene(&dir);
    let events = r["events"].as_array().unwrap();
    let logs = r["log"].as_array().unwrap();
    assert!(events.len() >= 4, "the disturbance, the arm, two edits, the end: {events:?}");
    assert_eq!(logs.len(), events.len());
    let by_time: BTreeMap<u64, &Value> = logs.iter().map(|l| (ns(&l["t"]), &l["msg"])).collect();
    for e in events {
        let t = ns(&e["t"]);
        let log = by_time.get(&t).unwrap_or_else(|| panic!("no foxglove.Log at {t}: {e}"));
        assert_eq!(log["message"], e["msg"]["message"]);
        assert_eq!(log["name"].as_str().unwrap(), format!("cartlab/{}", e["msg"]["kind"].as_str().unwrap()));
        // The log's own timestamp is its log time, to the nanosecond.
        let stamp =
            log["timestamp"]["sec"].as_u64().unwrap() * 1_000_000_000 + log["timestamp"]["nsec"].as_u64().unwrap();
        assert_eq!(stamp, t);
        assert!((1..=5).contains(&log["level"].as_u64().unwrap()));
    }
    let _ = std::fs::remove_dir_all(dir);
}
