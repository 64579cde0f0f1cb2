//! `modelDescription.xml` (FMI 2.0, co-simulation) written from the variable table.

use std::fmt::Write;

use crate::instance::Model;
use crate::table::{Access, Causality, guid};

/// The library's file name without extension: the FMI `modelIdentifier`.
pub const MODEL_IDENTIFIER: &str = "ddev_fmu";

/// What one export fixes besides the table: names and the default experiment.
#[derive(Debug, Clone)]
pub struct Export<Io> {
    pub model_name: String,
    pub description: String,
    /// The parameters' start values (the controller choice of the export).
    pub io: Io,
    /// The scenario's duration and the communication step (DefaultExperiment), s.
    pub stop_time_s: f64,
    pub step_s: f64,
}

/// SI base-unit exponents of each unit the table uses.
const UNITS: &[(&str, &str)] = &[
    ("m", r#"m="1""#),
    ("rad", r#"rad="1""#),
    ("s", r#"s="1""#),
    ("m/s", r#"m="1" s="-1""#),
    ("rad/s", r#"rad="1" s="-1""#),
    ("m/s2", r#"m="1" s="-2""#),
    ("N", r#"kg="1" m="1" s="-2""#),
    ("N.m", r#"kg="1" m="2" s="-2""#),
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The whole document.
pub fn model_description<M: Model>(e: &Export<M::Io>) -> String {
    let mut x = String::new();
    write_header::<M>(&mut x, e);
    write_units(&mut x);
    write_log_categories(&mut x);
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0" stopTime="{}" stepSize="{}"/>"#,
        e.stop_time_s, e.step_s
    );
    let outputs = write_variables::<M>(&mut x, e.io.clone());
    write_structure(&mut x, &outputs);
    x
}

/// The XML declaration, `fmiModelDescription` with the GUID of the model's table, and the
/// co-simulation capabilities.
fn write_header<M: Model>(x: &mut String, e: &Export<M::Io>) {
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{}" generationTool="ddev-control {}" version="{}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        escape(&e.model_name),
        guid(M::KIND, M::vars()),
        escape(&e.description),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
}

/// `UnitDefinitions`: every unit the tables use, in SI base units.
fn write_units(x: &mut String) {
    x.push_str("  <UnitDefinitions>\n");
    for (name, base) in UNITS {
        let _ = writeln!(
            x,
            r#"    <Unit name="{}"><BaseUnit {base}/></Unit>"#,
            escape(name)
        );
    }
    x.push_str("  </UnitDefinitions>\n");
}

/// `LogCategories`: those `fmi2SetDebugLogging` takes.
fn write_log_categories(x: &mut String) {
    x.push_str("  <LogCategories>\n");
    for (name, what) in crate::ffi::LOG_CATEGORIES {
        let _ = writeln!(x, r#"    <Category name="{name}" description="{what}"/>"#);
    }
    x.push_str("  </LogCategories>\n");
}

/// `ModelVariables`: one `ScalarVariable` per row of the table, value reference = index, the
/// start values of inputs and parameters read from `io`. Returns the outputs' indices (from
/// 1, as `ModelStructure` counts).
fn write_variables<M: Model>(x: &mut String, mut io: M::Io) -> Vec<usize> {
    x.push_str("  <ModelVariables>\n");
    let mut outputs = Vec::new();
    for (vr, v) in M::vars().iter().enumerate() {
        let (causality, variability) = match (v.causality, v.access) {
            (Causality::Input, Access::Real(_)) => ("input", "continuous"),
            (Causality::Input, _) => ("input", "discrete"),
            (Causality::Parameter, _) => ("parameter", "fixed"),
            (Causality::Output, _) => ("output", "discrete"),
        };
        let start = match v.causality {
            Causality::Output => {
                outputs.push(vr + 1);
                String::new()
            }
            _ => format!(r#" start="{}""#, escape(&start_of(v.access, &mut io))),
        };
        let unit = if v.unit.is_empty() {
            String::new()
        } else {
            format!(r#" unit="{}""#, escape(v.unit))
        };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{vr}" causality="{causality}" variability="{variability}" description="{}">"#,
            escape(v.name),
            escape(v.description)
        );
        let unit = if matches!(v.access, Access::Real(_)) {
            unit
        } else {
            String::new()
        };
        let _ = writeln!(x, "      <{}{unit}{start}/>", v.access.type_name());
        x.push_str("    </ScalarVariable>\n");
    }
    x.push_str("  </ModelVariables>\n");
    outputs
}

/// `ModelStructure`: every output is an output and an initial unknown.
fn write_structure(x: &mut String, outputs: &[usize]) {
    x.push_str("  <ModelStructure>\n    <Outputs>\n");
    for i in outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in outputs {
        let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
}

/// A start value as the XML writes it (f64 in the shortest form that reads back exactly).
fn start_of<Io>(access: Access<Io>, io: &mut Io) -> String {
    match access {
        Access::Real(f) => format!("{:?}", *f(io)),
        Access::Integer(f) => f(io).to_string(),
        Access::Boolean(f) => f(io).to_string(),
        Access::String(f) => f(io).clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, Io, VARS};

    #[test]
    fn every_variable_is_described_once_with_its_unit_defined() {
        let e = Export {
            model_name: "m".into(),
            description: "a <b> & c".into(),
            io: Io::default(),
            stop_time_s: 9.0,
            step_s: 0.01,
        };
        let xml = model_description::<Controller>(&e);
        assert_eq!(xml.matches("<ScalarVariable ").count(), VARS.len());
        assert!(xml.contains("a &lt;b&gt; &amp; c"));
        for v in VARS.iter().filter(|v| !v.unit.is_empty()) {
            assert!(
                UNITS.iter().any(|(u, _)| *u == v.unit),
                "{}: unit {} not defined",
                v.name,
                v.unit
            );
        }
        let n_out = VARS
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .count();
        assert_eq!(xml.matches("<Unknown ").count(), 2 * n_out);
        assert!(xml.contains(r#"stepSize="0.01""#));
    }
}
