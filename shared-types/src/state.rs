//! The wire form of the one vehicle state ([`ddev_vehicle::State`]) and back: the only place
//! where a state is copied field by field.

use ddev_vehicle::{State, Validity};

use crate::{Header, VehicleState};

impl VehicleState {
    /// `s` as it goes on the wire under `header` (its time travels as `time_s`).
    pub fn from_state(header: Header, s: &State) -> Self {
        Self {
            header,
            x_m: s.x_m,
            y_m: s.y_m,
            yaw_rad: s.yaw_rad,
            vx_mps: s.vx_mps,
            vy_mps: s.vy_mps,
            yaw_rate_radps: s.yaw_rate_radps,
            beta_rad: s.beta_rad,
            beta_rate_radps: s.beta_rate_radps,
            ax_mps2: s.ax_mps2,
            ay_mps2: s.ay_mps2,
            delta_rad: s.delta_rad,
            wheel_speed_radps: s.wheel_speed_radps,
            wheel_load_n: s.wheel_load_n,
            mu: s.mu,
            distance_m: s.distance_m,
            time_s: s.t_s,
            validity: s.validity.0,
            sensors_lost: s.sensors_lost,
            _pad: [0; 6],
            vx_std_mps: s.vx_std_mps,
            beta_std_rad: s.beta_std_rad,
            yaw_std_rad: s.yaw_std_rad,
            position_std_m: s.position_std_m,
        }
    }

    /// The state as the controllers and the recorder read it (the plant's, or an estimate).
    pub fn state(&self) -> State {
        State {
            t_s: self.time_s,
            x_m: self.x_m,
            y_m: self.y_m,
            yaw_rad: self.yaw_rad,
            vx_mps: self.vx_mps,
            vy_mps: self.vy_mps,
            yaw_rate_radps: self.yaw_rate_radps,
            beta_rad: self.beta_rad,
            beta_rate_radps: self.beta_rate_radps,
            ax_mps2: self.ax_mps2,
            ay_mps2: self.ay_mps2,
            delta_rad: self.delta_rad,
            wheel_speed_radps: self.wheel_speed_radps,
            wheel_load_n: self.wheel_load_n,
            mu: self.mu,
            distance_m: self.distance_m,
            validity: Validity(self.validity),
            sensors_lost: self.sensors_lost,
            vx_std_mps: self.vx_std_mps,
            beta_std_rad: self.beta_std_rad,
            yaw_std_rad: self.yaw_std_rad,
            position_std_m: self.position_std_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_survives_the_wire_bit_for_bit() {
        // every field a different value, so a swapped pair of fields would show
        let mut s = State::at(1.5, -2.25, 0.125, 20.0, -0.5, 0.0625);
        s.t_s = 3.0;
        s.beta_rad = -0.02;
        s.beta_rate_radps = 0.03;
        s.ax_mps2 = 0.4;
        s.ay_mps2 = -0.6;
        s.delta_rad = 0.07;
        s.wheel_speed_radps = [60.0, 61.0, 62.0, 63.0];
        s.wheel_load_n = [4000.0, 4100.0, 4200.0, 4300.0];
        s.mu = 0.85;
        s.distance_m = 42.0;
        s.validity = Validity(Validity::SPEED | Validity::YAW);
        s.sensors_lost = 0b1001;
        s.vx_std_mps = 0.1;
        s.beta_std_rad = 0.2;
        s.yaw_std_rad = 0.3;
        s.position_std_m = 0.4;
        let w = VehicleState::from_state(Header::new(7, 3_000_000_000), &s);
        assert_eq!(w.header.seq, 7);
        assert_eq!(w.time_s, 3.0);
        assert_eq!(w.state(), s);
    }
}
