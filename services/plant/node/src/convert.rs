//! Plant outputs ↔ wire (the recorder of `ddev run` reads the state back).

use ddev_plant::PlantOutputs;
use ddev_types::{Header, VehicleState};

/// The ground truth of tick `k` as it goes on the wire.
pub fn to_wire(k: u64, o: &PlantOutputs, mu: f64) -> VehicleState {
    let header = Header::new(k, (o.state.t_s * 1e9).round() as u64);
    VehicleState::new(header, o.ground_truth(mu))
}

/// What the wire carries of the outputs back (the wheels' forces and slips stay in the
/// plant).
pub fn from_wire(s: &VehicleState) -> PlantOutputs {
    PlantOutputs {
        state: s.state,
        ..Default::default()
    }
}
