//! The u8 codes of the wire messages described for a viewer: a JSON Schema `oneOf` of their
//! `const` numbers, each named by its `title`, the form in which the viewers' schema parser
//! takes an enumeration (Foxglove shows the name beside the number). Each is used as
//! `#[schemars(schema_with = "…")]` on the field that carries the code.

use schemars::{Schema, SchemaGenerator, json_schema};

use crate::{NodeState, SolverStatus};

/// An integer field that takes one of `codes` (number, name).
fn u8_codes(codes: impl IntoIterator<Item = (u8, &'static str)>) -> Schema {
    let alternatives: Vec<Schema> = codes
        .into_iter()
        .map(|(code, name)| json_schema!({ "const": code, "title": name }))
        .collect();
    json_schema!({ "type": "integer", "format": "uint8", "oneOf": alternatives })
}

/// [`NodeState`].
pub fn node_state(_: &mut SchemaGenerator) -> Schema {
    u8_codes(NodeState::ALL.map(|s| (s as u8, s.name())))
}

/// [`SolverStatus`].
pub fn solver_status(_: &mut SchemaGenerator) -> Schema {
    u8_codes(SolverStatus::ALL.map(|s| (s as u8, s.name())))
}

/// What the AMPC applied: its solution of this tick, the next move of its previous plan, or
/// the steering angle held.
pub const FALLBACKS: [(u8, &str); 3] = [(0, "solution"), (1, "previous_plan"), (2, "delta_held")];

/// [`FALLBACKS`].
pub fn fallback(_: &mut SchemaGenerator) -> Schema {
    u8_codes(FALLBACKS)
}

/// The steering ECU's flags in `ActuatorStatus`: a fault reported (bit 0), silent (bit 1).
pub fn steering_flags(_: &mut SchemaGenerator) -> Schema {
    u8_codes([
        (0, "ok"),
        (1, "fault"),
        (2, "silent"),
        (3, "fault_and_silent"),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_is_listed_once_with_its_name() {
        let s = node_state(&mut SchemaGenerator::default());
        let alts = s.get("oneOf").and_then(|a| a.as_array()).unwrap();
        assert_eq!(alts.len(), 4);
        assert_eq!(alts[2]["const"], 2);
        assert_eq!(alts[2]["title"], "safe_state");
        let s = solver_status(&mut SchemaGenerator::default());
        let alts = s.get("oneOf").and_then(|a| a.as_array()).unwrap();
        for (i, a) in alts.iter().enumerate() {
            let code = a["const"].as_u64().unwrap() as u8;
            assert_eq!(code as usize, i);
            assert_eq!(
                a["title"],
                SolverStatus::from_u8(code).unwrap().name(),
                "{a}"
            );
        }
    }
}
