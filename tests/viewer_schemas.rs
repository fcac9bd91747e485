//! What Foxglove and Lichtblick need of the schemas cartlab records and serves live, checked
//! against the rules of their own parser (`parseJsonSchema` of their `mcap-support` package,
//! written down below as the walk it does), and every message path of the shipped layout
//! (`rigs/foxglove-layout.json`) resolved against the schemas the viewers accept. A recording's
//! messages are validated against those same schemas, and its chunk indexes checked for the
//! viewers' timeline start, by the independent Python reader (`tests/record_mcap.rs`).

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use cartlab::live::{LOG_TOPIC, LogMsg};
use cartlab::record::Topic;
use serde_json::Value;

/// The viewers' walk: an object schema has `"type": "object"` and a `properties` map; a
/// property with `oneOf` lists numeric constants; otherwise it has one `type` of `boolean`,
/// `string` (without a `contentEncoding` but base64), `number`, `integer`, `object` (walked
/// the same way) or `array`, whose `items` has one of those types but `array` (objects walked).
/// `$ref`, `anyOf`, `allOf`, type arrays and `"null"` are not read, so a property that needs
/// them is rejected. Returns what would be rejected, by path.
fn viewer_walk(schema: &Value, path: &str, out: &mut Vec<String>) {
    if schema["type"] != "object" {
        out.push(format!("{path}: type {}, the viewers need \"object\"", schema["type"]));
        return;
    }
    let Some(props) = schema["properties"].as_object() else {
        out.push(format!("{path}: no properties"));
        return;
    };
    for (name, field) in props {
        let p = format!("{path}.{name}");
        for key in ["$ref", "anyOf", "allOf"] {
            if field.get(key).is_some() {
                out.push(format!("{p}: {key}"));
            }
        }
        if let Some(alts) = field["oneOf"].as_array() {
            if !alts.iter().all(|a| a["const"].is_number()) {
                out.push(format!("{p}: oneOf of other than numeric constants"));
            }
            continue;
        }
        match field["type"].as_str() {
            Some("boolean" | "number" | "integer") => {}
            Some("string") => {
                if !matches!(field.get("contentEncoding").and_then(Value::as_str), None | Some("base64")) {
                    out.push(format!("{p}: contentEncoding {}", field["contentEncoding"]));
                }
            }
            Some("object") => viewer_walk(field, &p, out),
            Some("array") => match field["items"]["type"].as_str() {
                Some("boolean" | "string" | "number" | "integer") => {}
                Some("object") => viewer_walk(&field["items"], &p, out),
                other => out.push(format!("{p}: array items of type {other:?}")),
            },
            _ => out.push(format!("{p}: type {}", field["type"])),
        }
    }
}

/// Every schema cartlab emits, by topic: the recorded topics (recorded and live alike) and the
/// live view's `foxglove.Log`.
fn schemas() -> Vec<(String, Value)> {
    let mut all: Vec<(String, Value)> = Topic::ALL
        .iter()
        .map(|t| (t.name().to_string(), serde_json::from_slice(&t.schema_json().expect("schema")).expect("JSON")))
        .collect();
    all.push((LOG_TOPIC.to_string(), serde_json::from_slice(&LogMsg::schema_json().expect("schema")).expect("JSON")));
    all
}

#[test]
fn every_schema_walks_as_the_viewers_parser_walks_it() {
    for (topic, schema) in schemas() {
        let mut rejected = Vec::new();
        viewer_walk(&schema, &topic, &mut rejected);
        assert!(rejected.is_empty(), "{topic}: the viewers would drop the topic: {rejected:#?}");
        // Nothing the walk does not read is left to mislead another reader either.
        let text = schema.to_string();
        for word in ["\"$ref\"", "\"anyOf\"", "\"allOf\"", "\"null\"", "\"$defs\""] {
            assert!(!text.contains(word), "{topic}: {word} left in {text}");
        }
    }
}

#[test]
fn the_walk_rejects_what_schemars_writes_unrewritten() {
    // The rules bite: the tick message's schema as schemars writes it (before `for_viewers`)
    // is rejected for its type arrays with "null", which is what the viewers did with it.
    let raw = serde_json::to_value(schemars::schema_for!(cartlab::record::topics::TickMsg)).unwrap();
    let mut rejected = Vec::new();
    viewer_walk(&raw, "/control/tick", &mut rejected);
    assert!(rejected.iter().any(|r| r.contains("[\"number\",\"null\"]")), "{rejected:#?}");
    let rewritten = cartlab::record::schema::for_viewers(&raw);
    let mut rejected = Vec::new();
    viewer_walk(&rewritten, "/control/tick", &mut rejected);
    assert!(rejected.is_empty(), "{rejected:#?}");
}

/// `schema`'s field at a message path's field part (`x_m[0]`, `report.h`), or why not.
fn resolve<'a>(schema: &'a Value, fields: &str) -> Result<&'a Value, String> {
    let mut at = schema;
    for part in fields.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, Some(rest.trim_end_matches(']'))),
            None => (part, None),
        };
        at = at["properties"].get(name).ok_or_else(|| format!("no field `{name}`"))?;
        if index.is_some() {
            if at["type"] != "array" {
                return Err(format!("`{name}` is indexed but is not an array"));
            }
            at = &at["items"];
        }
    }
    Ok(at)
}

/// Every string in the layout that starts with a topic: its message paths.
fn layout_paths(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(s) if s.starts_with('/') => out.push(s.clone()),
        Value::Array(a) => a.iter().for_each(|x| layout_paths(x, out)),
        Value::Object(m) => m.values().for_each(|x| layout_paths(x, out)),
        _ => {}
    }
}

#[test]
fn every_path_of_the_shipped_layout_resolves_to_a_field_the_viewers_accept() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("rigs/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let mut paths = Vec::new();
    layout_paths(&layout, &mut paths);
    assert!(paths.len() >= 8, "the layout's paths: {paths:?}");
    let schemas = schemas();
    for path in &paths {
        // The longest topic that prefixes the path (`/events/log` before `/events`).
        let (topic, schema) = schemas
            .iter()
            .filter(|(t, _)| path == t || path.starts_with(&format!("{t}.")))
            .max_by_key(|(t, _)| t.len())
            .unwrap_or_else(|| panic!("{path}: no such topic"));
        if path == topic {
            continue;
        }
        let field = resolve(schema, &path[topic.len() + 1..]).unwrap_or_else(|e| panic!("{path}: {e}"));
        assert!(
            matches!(field["type"].as_str(), Some("number" | "integer" | "boolean" | "string")),
            "{path}: a plotted path must end on a scalar, got {field}"
        );
    }
}
