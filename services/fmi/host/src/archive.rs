//! An FMU archive opened for use: unpacked into a private folder, its
//! `modelDescription.xml` read (FMI 2.0, co-simulation) into the variables by name.

use std::collections::HashMap;
#[cfg(unix)]
use std::io::Read;
#[cfg(unix)]
use std::path::{Path, PathBuf};

#[cfg(unix)]
use super::HostError;

/// One `ScalarVariable`.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub value_reference: u32,
    /// "Real", "Integer", "Boolean", "String" or "Enumeration".
    pub kind: String,
    pub causality: String,
}

/// What the host needs of `modelDescription.xml`.
#[derive(Debug, Clone)]
pub struct Description {
    pub guid: String,
    pub model_identifier: String,
    pub variables: HashMap<String, Variable>,
}

/// The unpacked archive; removed when dropped (the host side only, Unix only as it is).
#[cfg(unix)]
#[derive(Debug)]
pub struct Unpacked {
    pub dir: PathBuf,
    pub description: Description,
}

#[cfg(unix)]
impl Drop for Unpacked {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Largest size of one archive entry, and of all (a zip bomb is refused, not unpacked).
#[cfg(unix)]
const MAX_ENTRY_BYTES: u64 = 1 << 30;
#[cfg(unix)]
const MAX_TOTAL_BYTES: u64 = 4 << 30;

/// Unpack `fmu` into a fresh folder under the temporary directory and read its description.
#[cfg(unix)]
pub fn unpack(fmu: &Path) -> Result<Unpacked, HostError> {
    let bad = |why: String| HostError::Archive {
        fmu: fmu.to_path_buf(),
        why,
    };
    let file = std::fs::File::open(fmu).map_err(|e| bad(format!("cannot open: {e}")))?;
    let mut zip = zip::ZipArchive::new(file).map_err(|e| bad(format!("not a zip archive: {e}")))?;
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("ddev-fmu-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| bad(format!("{}: {e}", dir.display())))?;
    let mut unpacked = Unpacked {
        dir,
        description: Description {
            guid: String::new(),
            model_identifier: String::new(),
            variables: HashMap::new(),
        },
    };
    let mut total = 0;
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| bad(e.to_string()))?;
        // entries that would land outside the folder (`../`, absolute) are refused
        let Some(rel) = entry.enclosed_name() else {
            return Err(bad(format!(
                "entry {:?} leaves the archive's folder",
                entry.name()
            )));
        };
        let to = unpacked.dir.join(&rel);
        if entry.is_dir() {
            std::fs::create_dir_all(&to).map_err(|e| bad(e.to_string()))?;
            continue;
        }
        total += entry.size();
        if entry.size() > MAX_ENTRY_BYTES || total > MAX_TOTAL_BYTES {
            return Err(bad("larger than 1 GiB an entry or 4 GiB in all".into()));
        }
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent).map_err(|e| bad(e.to_string()))?;
        }
        let mut bytes = Vec::new();
        entry
            .by_ref()
            .take(MAX_ENTRY_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| bad(format!("{}: {e}", rel.display())))?;
        std::fs::write(&to, bytes).map_err(|e| bad(format!("{}: {e}", to.display())))?;
    }
    let xml = std::fs::read_to_string(unpacked.dir.join("modelDescription.xml"))
        .map_err(|_| bad("no modelDescription.xml".into()))?;
    unpacked.description = parse(&xml).map_err(bad)?;
    Ok(unpacked)
}

/// Read an FMI 2.0 co-simulation model description.
pub fn parse(xml: &str) -> Result<Description, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("modelDescription.xml: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "fmiModelDescription" {
        return Err("modelDescription.xml: the root is not fmiModelDescription".into());
    }
    match root.attribute("fmiVersion") {
        Some("2.0") => {}
        Some(v) => {
            return Err(format!(
                "FMI version {v}: ddev loads FMI 2.0 co-simulation FMUs"
            ));
        }
        None => return Err("modelDescription.xml: no fmiVersion".into()),
    }
    let guid = root
        .attribute("guid")
        .ok_or("modelDescription.xml: no guid")?;
    let cs = root
        .children()
        .find(|n| n.has_tag_name("CoSimulation"))
        .ok_or("not a co-simulation FMU (no <CoSimulation>): ddev steps the FMU itself")?;
    let model_identifier = cs
        .attribute("modelIdentifier")
        .ok_or("<CoSimulation> has no modelIdentifier")?;
    // it names the binary: a C identifier, never a path
    if model_identifier.is_empty()
        || !model_identifier
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_')
    {
        return Err(format!(
            "modelIdentifier {model_identifier:?}: not a C identifier"
        ));
    }
    let mut variables = HashMap::new();
    let vars = root.children().find(|n| n.has_tag_name("ModelVariables"));
    for v in vars
        .iter()
        .flat_map(|n| n.children())
        .filter(|n| n.has_tag_name("ScalarVariable"))
    {
        let name = v
            .attribute("name")
            .ok_or("a ScalarVariable without a name")?;
        let vr = v
            .attribute("valueReference")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format!("{name}: no valid valueReference"))?;
        let kind = v
            .children()
            .find(|n| n.is_element())
            .map(|n| n.tag_name().name().to_string())
            .ok_or_else(|| format!("{name}: no type element"))?;
        variables.insert(
            name.to_string(),
            Variable {
                value_reference: vr,
                kind,
                causality: v.attribute("causality").unwrap_or("local").to_string(),
            },
        );
    }
    Ok(Description {
        guid: guid.to_string(),
        model_identifier: model_identifier.to_string(),
        variables,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(version: &str, cs: &str) -> String {
        format!(
            r#"<fmiModelDescription fmiVersion="{version}" modelName="m" guid="{{g}}">{cs}
            <ModelVariables>
              <ScalarVariable name="x_m" valueReference="7" causality="output"><Real/></ScalarVariable>
              <ScalarVariable name="u" valueReference="1" causality="input"><Real start="0"/></ScalarVariable>
            </ModelVariables></fmiModelDescription>"#
        )
    }

    #[test]
    fn a_co_simulation_description_is_read_and_every_other_kind_refused_with_its_reason() {
        let d = parse(&doc("2.0", r#"<CoSimulation modelIdentifier="veh_1"/>"#)).unwrap();
        assert_eq!(
            (d.guid.as_str(), d.model_identifier.as_str()),
            ("{g}", "veh_1")
        );
        assert_eq!(d.variables["x_m"].value_reference, 7);
        assert_eq!(d.variables["u"].causality, "input");
        for (xml, why) in [
            (
                doc("3.0", r#"<CoSimulation modelIdentifier="v"/>"#),
                "FMI version 3.0",
            ),
            (
                doc("2.0", r#"<ModelExchange modelIdentifier="v"/>"#),
                "not a co-simulation FMU",
            ),
            (
                doc("2.0", r#"<CoSimulation modelIdentifier="../../evil"/>"#),
                "not a C identifier",
            ),
            ("<notxml".to_string(), "modelDescription.xml"),
        ] {
            let e = parse(&xml).unwrap_err();
            assert!(e.contains(why), "{e}");
        }
    }
}
