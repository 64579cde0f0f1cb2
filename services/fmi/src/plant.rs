//! Our two-track plant as an FMU model: the decoded commands held over each communication
//! step (zero-order hold, as `ddev sim` holds them), integrated at the plant's own fixed step;
//! the outputs after a step are the plant's outputs with the commands it held.

use std::path::Path;

use ddev_plant::{Commands, Plant, Scenario};
use ddev_types::{Limits, ValidationError};
use ddev_vehicle::VehicleParams;

use crate::instance::{FmuError, Model, Stepped, resource};
use crate::table::Var;

pub use ddev_fmi_host::plant::{Io, Params, RESOURCE_FILES, VARS};

/// The plant, built at initialisation.
pub struct PlantModel {
    plant: Plant,
}

impl Model for PlantModel {
    type Io = Io;
    const KIND: &'static str = "ddev plant fmu";

    fn vars() -> &'static [Var<Io>] {
        VARS
    }

    fn build(io: &mut Io, resources: &Path) -> Result<Self, FmuError> {
        let params: VehicleParams =
            ddev_config::load_toml(&resource(resources, &io.params.vehicle_file))?;
        let scenario: Scenario =
            ddev_config::load_toml(&resource(resources, &io.params.scenario_file))?;
        let plant = Plant::for_scenario(&params, &scenario);
        io.out = plant.outputs(&io.u);
        Ok(Self { plant })
    }

    fn step(&mut self, io: &mut Io, _t_s: f64, h_s: f64) -> Result<Stepped, FmuError> {
        let dt = self.plant.dt();
        let steps = (h_s / dt).round();
        if !((1.0..=1e6).contains(&steps) && (steps * dt - h_s).abs() <= 1e-9 * h_s) {
            return Err(FmuError::Step {
                h: h_s,
                rule: format!("the plant integrates at {dt} s: a positive multiple of it"),
            });
        }
        let (u, done) = match checked(&io.u) {
            Ok(()) => (io.u, Stepped::Done),
            Err(why) => {
                // as the ECUs do with a command they cannot use: no torque, the angle held
                io.rejected = io.rejected.saturating_add(1);
                let hold = Commands {
                    torque_nm: [0.0; 4],
                    delta_rad: io.out.state.delta_rad,
                };
                (hold, Stepped::InputRejected(why))
            }
        };
        self.plant.advance(&u, steps as usize);
        io.out = self.plant.outputs(&u);
        Ok(done)
    }
}

/// Commands a hub motor and the steering actuator could take.
fn checked(u: &Commands) -> Result<(), ValidationError> {
    for t in u.torque_nm {
        ddev_types::validate::sym("torque_cmd_nm", t, Limits::WHEEL_TORQUE_NM)?;
    }
    ddev_types::validate::sym("delta_cmd_rad", u.delta_rad, Limits::STEER_RAD)
}
