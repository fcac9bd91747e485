//! The house's JSON as other tools read it. A nanosecond time since 1970 is about 1.8·10¹⁸,
//! above 2⁵³: JavaScript (and any reader that parses JSON numbers as doubles) reads it wrong by
//! up to ~100 ns. So every report a command prints with `--json` writes each `…_ns` number as
//! a decimal string, exact for every reader, and beside it the same time in seconds as a number
//! (`…_s`, a double: to the microsecond), for tools that compute with it.

use serde_json::{Map, Value};

/// Rewrites, through the whole value, every object key `NAME_ns` holding an integer into the
/// string of that integer, with `NAME_s` beside it in seconds (unless the object already has a
/// `NAME_s`).
pub fn ns_for_tools(v: &mut Value) {
    match v {
        Value::Array(items) => items.iter_mut().for_each(ns_for_tools),
        Value::Object(m) => {
            let mut seconds = Map::new();
            for (k, x) in m.iter_mut() {
                if let (Some(stem), Some(ns)) = (k.strip_suffix("_ns"), x.as_u64()) {
                    *x = Value::String(ns.to_string());
                    seconds.insert(format!("{stem}_s"), Value::from(ns as f64 / 1e9));
                } else {
                    ns_for_tools(x);
                }
            }
            for (k, s) in seconds {
                m.entry(k).or_insert(s);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn nanosecond_times_become_exact_text_with_seconds_beside() {
        let mut v = json!({"start_unix_ns": 1798064219094917761u64, "recovery": {"last_log_time_ns": 1798064220593917761u64,
            "bytes_total": 3}, "topics": [{"first_log_time_ns": 5u64, "first_log_time_s": 0.0}], "t_s": 1.5});
        ns_for_tools(&mut v);
        assert_eq!(v["start_unix_ns"], "1798064219094917761");
        assert!((v["start_unix_s"].as_f64().unwrap() - 1_798_064_219.094_917_8).abs() < 1e-6);
        assert_eq!(v["recovery"]["last_log_time_ns"], "1798064220593917761");
        assert_eq!(v["recovery"]["bytes_total"], 3);
        // An existing seconds field is the report's own and stays.
        assert_eq!(v["topics"][0]["first_log_time_ns"], "5");
        assert_eq!(v["topics"][0]["first_log_time_s"], 0.0);
        assert_eq!(v["t_s"], 1.5);
    }
}
