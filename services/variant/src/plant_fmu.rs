//! The plant FMU a scenario's `[plant] fmu` names.

use anyhow::Context;
use ddev_fmi_host::FmuPlant;

/// The scenario's `[plant] fmu`, opened and initialised (None: our two-track plant); what
/// it lacks of our outputs is said once.
pub fn plant_fmu(scenario: &ddev_plant::Scenario) -> anyhow::Result<Option<FmuPlant>> {
    let Some(fmu) = &scenario.plant.fmu else {
        return Ok(None);
    };
    let plant = FmuPlant::open(fmu, &scenario.plant.variables)
        .with_context(|| format!("[plant] fmu = {}", fmu.display()))?;
    if !plant.absent.is_empty() {
        ddev_runtime::errln!(
            "note: the plant FMU has no {}: held at 0 (a motor torque: the command)",
            plant.absent.join(", ")
        );
    }
    Ok(Some(plant))
}
