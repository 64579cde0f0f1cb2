//! JSON Schemas in the form the viewers' own parser takes.
//!
//! Foxglove Studio and Lichtblick do not read a `jsonschema` channel with a JSON-Schema
//! library: they turn its schema into message definitions with their own parser
//! (`packages/mcap-support/src/parseJsonSchema.ts` in foxglove/studio, the same code in
//! lichtblick-suite; docs/recording-and-viewing.md names the version the rules below are
//! written from). It knows no `$ref`/`$defs`, no list of types (`["number", "null"]`),
//! no `anyOf`; an object must list its `properties`; an enumeration is a `oneOf` whose every
//! alternative has a number `const` (and its name as `title`). A channel whose schema breaks
//! one rule is dropped whole, so [`flatten`] rewrites what `schemars` derives into that form
//! (references inlined, `null` taken out of type lists and unions) and [`check`] holds a
//! schema to the parser's rules, naming the first field it would refuse.

use serde_json::{Map, Value};

/// Deeper than any wire type nests: a reference cycle ends here with an error instead of
/// recursing without end.
const MAX_DEPTH: usize = 32;

/// `schema` with every `$ref` replaced by its definition, `$defs` removed, `null` taken out of
/// type lists and of `anyOf`/`oneOf` unions (an `Option<T>` becomes `T`: the viewer shows a
/// missing value as empty either way), a one-element `allOf` merged, and `properties` added to
/// an object that has none.
pub fn flatten(mut schema: Value) -> Result<Value, String> {
    let defs = match schema.as_object_mut() {
        Some(root) => {
            let mut defs = root.remove("$defs").unwrap_or(Value::Null);
            if let Some(Value::Object(more)) = root.remove("definitions") {
                if let Value::Object(d) = &mut defs {
                    d.extend(more);
                } else {
                    defs = Value::Object(more);
                }
            }
            defs
        }
        None => return Err("the schema is not an object".into()),
    };
    inline(schema, &defs, 0)
}

fn inline(node: Value, defs: &Value, depth: usize) -> Result<Value, String> {
    if depth > MAX_DEPTH {
        return Err(format!(
            "nested deeper than {MAX_DEPTH} levels (a reference cycle?)"
        ));
    }
    let Value::Object(mut obj) = node else {
        return match node {
            Value::Array(items) => items
                .into_iter()
                .map(|v| inline(v, defs, depth + 1))
                .collect::<Result<Vec<_>, _>>()
                .map(Value::Array),
            other => Ok(other),
        };
    };
    if let Some(Value::String(r)) = obj.remove("$ref") {
        let name = r
            .strip_prefix("#/$defs/")
            .or_else(|| r.strip_prefix("#/definitions/"))
            .ok_or_else(|| format!("$ref {r}: not a local definition"))?;
        let target = defs
            .get(name)
            .cloned()
            .ok_or_else(|| format!("$ref {r}: no such definition"))?;
        // the referring node's own keys (its description) win over the definition's
        obj = merged(inline(target, defs, depth + 1)?, obj);
    }
    if let Some(Value::Array(all)) = obj.get("allOf")
        && all.len() == 1
        && let Some(Value::Array(mut all)) = obj.remove("allOf")
    {
        let only = inline(all.remove(0), defs, depth + 1)?;
        obj = merged(only, obj);
    }
    for union in ["anyOf", "oneOf"] {
        if let Some(Value::Array(alts)) = obj.get(union)
            && alts.iter().any(is_null)
        {
            let kept: Vec<Value> = alts.iter().filter(|a| !is_null(a)).cloned().collect();
            obj.remove(union);
            match <[Value; 1]>::try_from(kept) {
                Ok([one]) => obj = merged(inline(one, defs, depth + 1)?, obj),
                Err(kept) => {
                    obj.insert(union.into(), Value::Array(kept));
                }
            }
        }
    }
    if let Some(Value::Array(types)) = obj.get("type") {
        let kept: Vec<Value> = types.iter().filter(|t| *t != "null").cloned().collect();
        if let Ok([one]) = <[Value; 1]>::try_from(kept) {
            obj.insert("type".into(), one);
        }
    }
    if obj.get("type").is_some_and(|t| t == "object") && !obj.contains_key("properties") {
        obj.insert("properties".into(), Value::Object(Map::new()));
    }
    let mut out = Map::new();
    for (k, v) in obj {
        let v = match k.as_str() {
            // literal values, not schemas
            "const" | "enum" | "default" | "examples" | "required" => v,
            _ => inline(v, defs, depth + 1)?,
        };
        out.insert(k, v);
    }
    Ok(Value::Object(out))
}

/// `base` (a definition) with `over`'s keys on top.
fn merged(base: Value, over: Map<String, Value>) -> Map<String, Value> {
    let mut m = match base {
        Value::Object(m) => m,
        _ => Map::new(),
    };
    m.extend(over);
    m
}

fn is_null(v: &Value) -> bool {
    v.get("type").is_some_and(|t| t == "null") || v.get("const").is_some_and(Value::is_null)
}

/// Whether the viewers' parser takes `schema` as a message definition: `Err` names the
/// field it would refuse and why, as the parser's own error would.
pub fn check(schema: &Value) -> Result<(), String> {
    check_object(schema, "")
}

fn check_object(schema: &Value, path: &str) -> Result<(), String> {
    if schema.get("type").is_none_or(|t| t != "object") {
        return Err(format!(
            "{}: expected \"type\": \"object\", got {}",
            shown(path),
            schema.get("type").unwrap_or(&Value::Null)
        ));
    }
    let Some(Value::Object(props)) = schema.get("properties") else {
        return Err(format!("{}: an object without \"properties\"", shown(path)));
    };
    for (name, field) in props {
        let at = if path.is_empty() {
            name.clone()
        } else {
            format!("{path}.{name}")
        };
        if let Some(alts) = field.get("oneOf") {
            check_enum(alts, &at)?;
            continue;
        }
        match field.get("type").and_then(Value::as_str) {
            Some("boolean" | "number" | "integer") => {}
            Some("string") => match field.get("contentEncoding") {
                None => {}
                Some(e) if e == "base64" => {}
                Some(e) => return Err(format!("{at}: unsupported contentEncoding {e}")),
            },
            Some("object") => check_object(field, &at)?,
            Some("array") => check_items(field.get("items"), &at)?,
            _ => {
                return Err(format!(
                    "{at}: unsupported type {}",
                    field.get("type").unwrap_or(&Value::Null)
                ));
            }
        }
    }
    Ok(())
}

fn check_enum(alts: &Value, at: &str) -> Result<(), String> {
    let Some(alts) = alts.as_array() else {
        return Err(format!("{at}: oneOf is not a list"));
    };
    for a in alts {
        if !a.get("const").is_some_and(Value::is_number) {
            return Err(format!("{at}: oneOf alternatives must have number values"));
        }
        // the parser names each constant by its title; without one the name is empty
        if !a.get("title").is_some_and(Value::is_string) {
            return Err(format!("{at}: a oneOf alternative without a title"));
        }
    }
    Ok(())
}

fn check_items(items: Option<&Value>, at: &str) -> Result<(), String> {
    let Some(items) = items.filter(|i| i.is_object()) else {
        return Err(format!("{at}: an array without one \"items\" schema"));
    };
    match items.get("type").and_then(Value::as_str) {
        Some("boolean" | "number" | "integer") => Ok(()),
        Some("string") if items.get("contentEncoding").is_none() => Ok(()),
        Some("object") => check_object(items, at),
        _ => Err(format!(
            "{at}: unsupported type {} for array item",
            items.get("type").unwrap_or(&Value::Null)
        )),
    }
}

fn shown(path: &str) -> &str {
    if path.is_empty() { "the message" } else { path }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn references_and_nulls_are_flattened_into_what_the_parser_takes() {
        let derived = json!({
            "type": "object",
            "properties": {
                "header": {"$ref": "#/$defs/Header", "description": "the header"},
                "fix": {"type": ["number", "null"]},
                "inner": {"anyOf": [{"$ref": "#/$defs/Header"}, {"type": "null"}]},
                "list": {"type": "array", "items": {"$ref": "#/$defs/Header"}}
            },
            "$defs": {"Header": {"type": "object", "properties": {"seq": {"type": "integer"}}}}
        });
        assert!(check(&derived).is_err(), "the derived form is refused");
        let flat = flatten(derived).unwrap();
        assert_eq!(check(&flat), Ok(()));
        assert!(flat.get("$defs").is_none());
        assert_eq!(flat["properties"]["header"]["description"], "the header");
        assert_eq!(
            flat["properties"]["header"]["properties"]["seq"]["type"],
            "integer"
        );
        assert_eq!(flat["properties"]["fix"]["type"], "number");
        assert_eq!(flat["properties"]["inner"]["type"], "object");
        assert_eq!(flat["properties"]["list"]["items"]["type"], "object");
    }

    #[test]
    fn the_checker_refuses_what_the_parser_refuses() {
        let refused = [
            (json!({"type": "array"}), "expected \"type\": \"object\""),
            (json!({"type": "object"}), "without \"properties\""),
            (
                json!({"type": "object", "properties": {"a": {"$ref": "#/$defs/A"}}}),
                "a: unsupported type",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": ["number", "null"]}}}),
                "a: unsupported type",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": "null"}}}),
                "a: unsupported type",
            ),
            (
                json!({"type": "object", "properties": {"a": {"oneOf": [{"const": "x", "title": "X"}]}}}),
                "number values",
            ),
            (
                json!({"type": "object", "properties": {"a": {"oneOf": [{"const": 1}]}}}),
                "without a title",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": "string", "contentEncoding": "hex"}}}),
                "contentEncoding",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": "array", "items": [{"type": "number"}]}}}),
                "one \"items\"",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": "array", "items": {"type": "array"}}}}),
                "array item",
            ),
            (
                json!({"type": "object", "properties": {"a": {"type": "object", "properties": {"b": {}}}}}),
                "a.b: unsupported type",
            ),
        ];
        for (schema, why) in refused {
            let e = check(&schema).unwrap_err();
            assert!(e.contains(why), "{schema}: {e}");
        }
        let taken = json!({"type": "object", "properties": {
            "b": {"type": "boolean"}, "n": {"type": "number"}, "i": {"type": "integer"},
            "s": {"type": "string"}, "raw": {"type": "string", "contentEncoding": "base64"},
            "e": {"type": "integer", "oneOf": [{"const": 0, "title": "Off"}, {"const": 1, "title": "On"}]},
            "v": {"type": "array", "items": {"type": "number"}},
            "o": {"type": "array", "items": {"type": "object", "properties": {}}}
        }});
        assert_eq!(check(&taken), Ok(()));
    }

    struct SchemaOf;
    impl ddev_types::PayloadVisitor for SchemaOf {
        type Out = Vec<u8>;
        fn visit<T: ddev_types::Message>(self, _: ddev_types::Topic<T>) -> Vec<u8> {
            crate::mcap_out::schema_json::<T>()
        }
    }

    /// Every schema a recording or the live view writes: each topic's payload, the derived
    /// channels and the deadline log's.
    #[test]
    fn every_written_schema_passes_the_viewers_parser() {
        let mut schemas: Vec<(String, Vec<u8>)> = ddev_types::all_topics()
            .map(|t| {
                let s = ddev_types::visit_payload(t, SchemaOf).unwrap();
                (t.name.to_string(), s)
            })
            .collect();
        schemas.push((
            "TickLatency".into(),
            crate::mcap_out::schema_json::<crate::derived::TickLatency>(),
        ));
        schemas.push((
            "Tracking".into(),
            crate::mcap_out::schema_json::<crate::derived::Tracking>(),
        ));
        schemas.push((
            "DeadlineMiss".into(),
            crate::mcap_out::schema_json::<ddev_runtime::monitor::DeadlineMiss>(),
        ));
        assert!(schemas.len() > 10);
        for (name, bytes) in &schemas {
            let v: Value = serde_json::from_slice(bytes).unwrap();
            assert_eq!(check(&v), Ok(()), "{name}: {v}");
        }
        let health = ddev_types::all_topics()
            .find(|t| t.name.starts_with("ddev/health/"))
            .unwrap();
        let v: Value =
            serde_json::from_slice(&ddev_types::visit_payload(health, SchemaOf).unwrap()).unwrap();
        let states = v["properties"]["state"]["oneOf"].as_array().unwrap();
        assert!(
            states
                .iter()
                .any(|a| a["title"] == "safe_state" && a["const"] == 2),
            "{v}"
        );
    }

    #[test]
    fn a_reference_cycle_is_an_error_not_a_hang() {
        let cyclic = json!({
            "type": "object",
            "properties": {"a": {"$ref": "#/$defs/A"}},
            "$defs": {"A": {"type": "object", "properties": {"a": {"$ref": "#/$defs/A"}}}}
        });
        assert!(flatten(cyclic).unwrap_err().contains("deeper"));
    }
}
