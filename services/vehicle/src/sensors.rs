//! What the vehicle's sensors report in one control tick: the readings the sensor model of
//! the simulation produces (ddev-plant) and the state estimator fuses (ddev-estimator).
//! Units and frames as on the wire (ISO 8855, SI, FL FR RL RR).

/// The inertial measurement unit at the CG: body-frame accelerations and yaw rate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuReading {
    pub ax_mps2: f64,
    pub ay_mps2: f64,
    pub yaw_rate_radps: f64,
}

/// The four wheel-speed sensors (ABS tone wheels), rad/s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelSpeedReading {
    pub omega_radps: [f64; 4],
}

/// The steering-angle sensor, as a front road-wheel angle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SteeringReading {
    pub delta_rad: f64,
}

/// The simulated time's zero as a wall-clock instant, s since the Unix epoch:
/// 2026-01-01T00:00:00Z. A lockstep run's candump stamps and the NMEA sentences' UTC are
/// this plus the simulated time.
pub const SIM_EPOCH_UNIX_S: u64 = 1_767_225_600;

/// A GNSS fix (dual antenna: position, heading and speed over ground). It describes the
/// vehicle at `measured_s`, which is earlier than the tick that delivers it (the receiver's
/// latency).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GnssReading {
    pub measured_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// Every reading that arrived in one tick; `None`: nothing new from that sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFrame {
    pub t_s: f64,
    pub imu: Option<ImuReading>,
    pub wheels: Option<WheelSpeedReading>,
    pub steering: Option<SteeringReading>,
    pub gnss: Option<GnssReading>,
    /// Hub-motor torques from the inverters' CAN feedback (the bridge's last valid frames).
    pub torque_nm: Option<[f64; 4]>,
}

/// Which parts of a state estimate may be used (the `validity` bits of `VehicleState`), and
/// what each controller needs. The plant's ground truth has every bit set.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[repr(transparent)]
pub struct Validity(pub u8);

impl Validity {
    /// v_x (and the distance travelled).
    pub const SPEED: u8 = 1;
    /// v_y, β, β̇ and the yaw rate.
    pub const LATERAL: u8 = 2;
    /// Yaw angle.
    pub const YAW: u8 = 4;
    /// x, y.
    pub const POSITION: u8 = 8;
    pub const ALL: Validity = Validity(15);

    pub fn has(self, bits: u8) -> bool {
        self.0 & bits == bits
    }
    /// AMPC steers while v_x, yaw and position are valid (its v_y and r may then be the
    /// model's prediction); otherwise it holds δ (status `invalid_input`).
    pub fn steering_ok(self) -> bool {
        self.has(Self::SPEED | Self::YAW | Self::POSITION)
    }
    /// The DYC's yaw moment (eq. 19 reads β, β̇, φ̇) needs the lateral state and v_x;
    /// without them M_z = 0 and the intervention is off.
    pub fn yaw_control_ok(self) -> bool {
        self.has(Self::SPEED | Self::LATERAL)
    }
    /// The speed controller needs v_x; without it F_x = 0 (the car coasts).
    pub fn speed_ok(self) -> bool {
        self.has(Self::SPEED)
    }
}

/// How the sensors' readings reach the estimator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorLink {
    /// As on the vehicle: the IMU's and the steering-angle sensor's frames and the inverters'
    /// wheel speeds cross the CAN bus (the DBC's steps, ranges and status), the bridge's
    /// gateway decodes them.
    #[default]
    Bus,
    /// The readings as the sensor model makes them, unquantised (the plant publishes the
    /// sensor topics itself): the estimator's figures without the bus encoding.
    Direct,
}

impl SensorLink {
    pub fn name(self) -> &'static str {
        match self {
            SensorLink::Bus => "bus",
            SensorLink::Direct => "direct",
        }
    }
}

/// Where the controllers' vehicle state comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StateSource {
    /// The plant's ground truth (controller studies).
    #[default]
    Plant,
    /// The state estimator on the simulated sensors (as on the vehicle).
    Estimator,
}

impl StateSource {
    pub fn name(self) -> &'static str {
        match self {
            StateSource::Plant => "plant",
            StateSource::Estimator => "estimator",
        }
    }
}
