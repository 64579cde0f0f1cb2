//! The local frame of the run and the receiver's geodetic coordinates (WGS-84). The plane is
//! the tangent plane at the origin, x east and y north (the plant's x axis points east, its
//! heading ψ counter-clockwise from it), with the meridian and prime-vertical radii of
//! curvature at the origin: exact at the origin, off by less than a millimetre within 2 km of
//! it (the error grows with the square of the distance), which covers a test track.

/// WGS-84 semi-major axis, m, and first eccentricity squared.
const A_M: f64 = 6_378_137.0;
const E2: f64 = 6.694_379_990_14e-3;

/// Where the local frame's origin lies (`[gnss] origin_lat_deg`, `origin_lon_deg`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
}

impl Default for LocalFrame {
    /// An arbitrary mid-latitude origin (48.137 N, 11.576 E); set the track's own.
    fn default() -> Self {
        Self {
            origin_lat_deg: 48.137_154,
            origin_lon_deg: 11.576_124,
        }
    }
}

impl LocalFrame {
    /// Metres per radian of latitude (north) and of longitude (east) at the origin.
    fn radii(&self) -> (f64, f64) {
        let phi = self.origin_lat_deg.to_radians();
        let w = (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let meridian = A_M * (1.0 - E2) / (w * w * w);
        let prime_vertical = A_M / w;
        (meridian, prime_vertical * phi.cos())
    }

    /// Latitude and longitude, degrees, of the local point (x east, y north), m.
    pub fn to_geodetic(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (north, east) = self.radii();
        (
            self.origin_lat_deg + (y_m / north).to_degrees(),
            self.origin_lon_deg + (x_m / east).to_degrees(),
        )
    }

    /// The local point (x east, y north), m, of a latitude and longitude in degrees.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let (north, east) = self.radii();
        (
            (lon_deg - self.origin_lon_deg).to_radians() * east,
            (lat_deg - self.origin_lat_deg).to_radians() * north,
        )
    }
}

/// The true heading a receiver reports (degrees clockwise from north, [0, 360)) of the
/// plant's heading ψ (rad, counter-clockwise from east).
pub fn true_heading_deg(psi_rad: f64) -> f64 {
    (90.0 - psi_rad.to_degrees()).rem_euclid(360.0)
}

/// The plant's heading ψ, rad in (−π, π], of a true heading in degrees ([0, 360)).
pub fn psi_rad(true_deg: f64) -> f64 {
    let psi = (90.0 - true_deg).to_radians();
    match psi <= -std::f64::consts::PI {
        true => psi + std::f64::consts::TAU,
        false => psi,
    }
}
