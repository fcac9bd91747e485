//! The messages' JSON schemas in the subset Foxglove and Lichtblick parse. Both viewers turn a
//! `jsonschema` channel into message datatypes with the same walk (their `parseJsonSchema`),
//! and drop a topic whose schema it cannot walk ("Error in topic…"). The walk asks, of every
//! object schema, `"type": "object"` and a `properties` map, and of every property one
//! `type` of `boolean`, `string`, `number`, `integer`, `object` (walked the same way) or
//! `array` whose `items` has one of those types but `array`; a property with `oneOf` must list
//! numeric constants. It resolves no `$ref` and reads no `anyOf`, `allOf`, type arrays or
//! `"null"`.
//!
//! `schemars` writes all of those for Rust types: an `Option` as `anyOf` with `{"type":
//! "null"}` or `"type": [T, "null"]`, a nested struct as a `$ref` into `$defs`, a documented
//! enum as `oneOf` of string constants. [`for_viewers`] rewrites a schema into the subset,
//! keeping what it says of the values the recorder writes:
//!
//! - `$ref` is inlined (the site's own description kept);
//! - `"null"` leaves a type array, and an alternative `{"type": "null"}` leaves `anyOf`/`oneOf`:
//!   the recorder writes no `null` scalar — a field with no value this tick (an optional one,
//!   a non-finite float) is absent, and never `required` (module `types`);
//! - alternatives that are all strings become one `string` with their `enum` of values;
//!   alternatives that are all objects become one object with every alternative's properties
//!   (same-named string properties merge their values); any other mix keeps its first
//!   alternative;
//! - a map (`additionalProperties` only) gets an empty `properties`;
//! - a property the walk cannot take even so (an array of arrays) is left out of `properties`,
//!   so the viewers show the rest; the message still carries it.
//!
//! One exception is written down rather than rewritten: JSON has no NaN, so a non-finite
//! element of a per-channel vector (a NaN state) is written `null`, inside an array whose
//! items the schema gives as `number`. The viewers plot it as a gap.

use serde_json::{Map, Value};

/// How deep `$ref`s are followed: the recorded types are not recursive, so this only stops a
/// schema that would be.
const MAX_DEPTH: usize = 32;

/// `schema` (a `schemars` root schema as JSON) in the subset the viewers parse, with
/// `"type": "object"` at the top and no `$defs`.
pub fn for_viewers(schema: &Value) -> Value {
    let defs = schema.get("$defs").or_else(|| schema.get("definitions")).cloned().unwrap_or(Value::Null);
    let mut out = rewrite(schema, &defs, 0);
    if let Value::Object(m) = &mut out {
        for key in ["$schema", "$defs", "definitions"] {
            m.remove(key);
        }
        m.insert("type".into(), "object".into());
        m.entry("properties").or_insert_with(|| Value::Object(Map::new()));
    }
    out
}

fn is_null_schema(s: &Value) -> bool {
    s.get("type").and_then(Value::as_str) == Some("null")
}

/// One schema of any kind, rewritten.
fn rewrite(s: &Value, defs: &Value, depth: usize) -> Value {
    let Value::Object(m) = s else { return s.clone() };
    if depth > MAX_DEPTH {
        return Value::Object(Map::new());
    }
    if let Some(target) = m.get("$ref").and_then(Value::as_str).and_then(|r| r.rsplit('/').next()) {
        let mut out = defs.get(target).map_or(Value::Object(Map::new()), |t| rewrite(t, defs, depth + 1));
        keep_description(m, &mut out);
        return out;
    }
    for key in ["anyOf", "oneOf", "allOf"] {
        if let Some(Value::Array(alts)) = m.get(key) {
            let alts: Vec<Value> =
                alts.iter().filter(|a| !is_null_schema(a)).map(|a| rewrite(a, defs, depth + 1)).collect();
            let mut out = merge(alts);
            keep_description(m, &mut out);
            return out;
        }
    }
    let mut out = Map::new();
    for (k, v) in m {
        match k.as_str() {
            "$schema" | "$defs" | "definitions" => {}
            "type" => {
                out.insert(k.clone(), one_type(v));
            }
            "properties" => {
                let props = v.as_object().map(|p| properties(p, defs, depth)).unwrap_or_default();
                out.insert(k.clone(), Value::Object(props));
            }
            "items" => {
                let items = match v {
                    // A tuple: its first element's schema stands for every element.
                    Value::Array(tuple) => tuple.first().cloned().unwrap_or(Value::Object(Map::new())),
                    other => other.clone(),
                };
                out.insert(k.clone(), rewrite(&items, defs, depth + 1));
            }
            "additionalProperties" if v.is_object() => {
                out.insert(k.clone(), rewrite(v, defs, depth + 1));
            }
            _ => {
                out.insert(k.clone(), v.clone());
            }
        }
    }
    if !out.contains_key("type")
        && let Some(t) = out.get("const").or_else(|| out.get("enum").and_then(|e| e.get(0))).and_then(json_type)
    {
        out.insert("type".into(), t.into());
    }
    if let Some(Value::String(c)) = out.remove("const") {
        out.insert("enum".into(), Value::Array(vec![Value::String(c)]));
    }
    if out.get("type").and_then(Value::as_str) == Some("object") {
        out.entry("properties").or_insert_with(|| Value::Object(Map::new()));
    }
    // Only the properties that remain can be required.
    if let (Some(Value::Array(req)), Some(Value::Object(props))) = (out.get("required"), out.get("properties")) {
        let kept: Vec<Value> =
            req.iter().filter(|r| r.as_str().is_some_and(|r| props.contains_key(r))).cloned().collect();
        out.insert("required".into(), Value::Array(kept));
    }
    Value::Object(out)
}

/// An object's properties, rewritten; those the viewers' walk cannot take are left out.
fn properties(p: &Map<String, Value>, defs: &Value, depth: usize) -> Map<String, Value> {
    p.iter().map(|(name, s)| (name.clone(), rewrite(s, defs, depth + 1))).filter(|(_, s)| walkable(s)).collect()
}

/// Whether the viewers' walk takes a property with this (rewritten) schema.
fn walkable(s: &Value) -> bool {
    match s.get("type").and_then(Value::as_str) {
        Some("boolean" | "string" | "number" | "integer" | "object") => true,
        Some("array") => {
            matches!(
                s.pointer("/items/type").and_then(Value::as_str),
                Some("boolean" | "string" | "number" | "integer" | "object")
            )
        }
        _ => false,
    }
}

/// One type for a `type` that may be an array: `"null"` dropped, `integer` with `number` read
/// as `number`, else the first.
fn one_type(t: &Value) -> Value {
    let Value::Array(ts) = t else { return t.clone() };
    let kinds: Vec<&str> = ts.iter().filter_map(Value::as_str).filter(|k| *k != "null").collect();
    let pick = if kinds.contains(&"number") { "number" } else { kinds.first().copied().unwrap_or("null") };
    pick.into()
}

/// The JSON type of a constant.
fn json_type(v: &Value) -> Option<&'static str> {
    match v {
        Value::String(_) => Some("string"),
        Value::Bool(_) => Some("boolean"),
        Value::Number(_) => Some("number"),
        Value::Object(_) => Some("object"),
        Value::Array(_) => Some("array"),
        Value::Null => None,
    }
}

/// Alternatives (already rewritten, none of them `null`) as one schema.
fn merge(alts: Vec<Value>) -> Value {
    let kind = |a: &Value| a.get("type").and_then(Value::as_str).map(str::to_owned);
    let kinds: Vec<Option<String>> = alts.iter().map(kind).collect();
    if alts.len() == 1 {
        return alts.into_iter().next().unwrap_or_default();
    }
    if !alts.is_empty() && kinds.iter().all(|k| k.as_deref() == Some("string")) {
        let mut values: Vec<Value> = Vec::new();
        for a in &alts {
            for v in a.get("enum").and_then(Value::as_array).into_iter().flatten() {
                if !values.contains(v) {
                    values.push(v.clone());
                }
            }
        }
        let mut out = Map::new();
        out.insert("type".into(), "string".into());
        if !values.is_empty() {
            out.insert("enum".into(), Value::Array(values));
        }
        return Value::Object(out);
    }
    if !alts.is_empty() && kinds.iter().all(|k| k.as_deref() == Some("object")) {
        let mut props = Map::new();
        for a in &alts {
            for (name, s) in a.get("properties").and_then(Value::as_object).into_iter().flatten() {
                match props.get_mut(name) {
                    None => {
                        props.insert(name.clone(), s.clone());
                    }
                    Some(existing) => merge_enum(existing, s),
                }
            }
        }
        let mut out = Map::new();
        out.insert("type".into(), "object".into());
        out.insert("properties".into(), Value::Object(props));
        return Value::Object(out);
    }
    if kinds.iter().all(|k| matches!(k.as_deref(), Some("number" | "integer"))) && !alts.is_empty() {
        let mut out = Map::new();
        out.insert("type".into(), "number".into());
        return Value::Object(out);
    }
    alts.into_iter().next().unwrap_or_default()
}

/// Two alternatives' schemas of one property: string values merged, else the first kept.
fn merge_enum(existing: &mut Value, other: &Value) {
    let Some(more) = other.get("enum").and_then(Value::as_array) else { return };
    if let Some(Value::Array(values)) = existing.get_mut("enum") {
        for v in more {
            if !values.contains(v) {
                values.push(v.clone());
            }
        }
    }
}

/// The site's own description (`/// …` on the field) wins over the referenced type's.
fn keep_description(site: &Map<String, Value>, out: &mut Value) {
    if let (Some(d), Value::Object(o)) = (site.get("description"), out) {
        o.insert("description".into(), d.clone());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn refs_nulls_and_string_alternatives_become_the_viewers_subset() {
        let s = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "type": "object",
            "properties": {
                "v": {"type": ["number", "null"], "description": "V"},
                "kind": {"$ref": "#/$defs/Kind", "description": "the kind"},
                "bound": {"anyOf": [{"$ref": "#/$defs/Bound"}, {"type": "null"}]},
                "grid": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
                "map": {"type": "object", "additionalProperties": {"type": "integer"}}
            },
            "required": ["v", "grid"],
            "$defs": {
                "Kind": {"oneOf": [{"type": "string", "const": "a"}, {"type": "string", "const": "b"}]},
                "Bound": {"type": "object", "properties": {"d1": {"type": "number"}}}
            }
        });
        let out = for_viewers(&s);
        assert_eq!(out["properties"]["v"], json!({"type": "number", "description": "V"}));
        assert_eq!(out["properties"]["kind"], json!({"type": "string", "enum": ["a", "b"], "description": "the kind"}));
        assert_eq!(out["properties"]["bound"]["properties"]["d1"]["type"], "number");
        assert!(out["properties"].get("grid").is_none(), "an array of arrays is left out");
        assert_eq!(out["properties"]["map"]["properties"], json!({}));
        assert_eq!(out["required"], json!(["v"]));
        assert!(out.get("$defs").is_none() && out.get("$schema").is_none());
    }

    #[test]
    fn object_alternatives_merge_their_properties() {
        let s = json!({"type": "object", "properties": {"form": {"oneOf": [
            {"type": "object", "properties": {"form": {"type": "string", "const": "exponential"}, "p1": {"type": "number"}}},
            {"type": "object", "properties": {"form": {"type": "string", "const": "reciprocal"}, "gamma": {"type": "number"}}}
        ]}}});
        let out = for_viewers(&s);
        let p = &out["properties"]["form"]["properties"];
        assert_eq!(p["form"]["enum"], json!(["exponential", "reciprocal"]));
        assert_eq!(p["p1"]["type"], "number");
        assert_eq!(p["gamma"]["type"], "number");
    }
}
