//! The estimator's covariance algebra on its own matrices: the velocity filter
//! (`ddev_estimator::lateral`, 4 states [v_x, v_y, r, b_ay]) driven by the sensor frames of
//! the 72 km/h double lane change, each tick's covariance recorded.
//!
//! - the prediction P ← F P Fᵀ + Q (F the IMU-driven transition with the model's yaw row);
//! - a scalar update (the lateral acceleration's: P hᵀ, the innovation variance, the gain,
//!   P ← P − k (P hᵀ)ᵀ, symmetrised).
//!
//! The filter does both on nalgebra's fixed-size 4×4 types; faer has only dynamically sized
//! matrices, used here through its in-place products. The recorded F and h are checked to
//! give back the filter's own covariance before the comparison.

use ddev_benches::closed_loop_setup;
use ddev_estimator::lateral::{BIAS, LateralFilter, M4, R, Update, V4, VX, VY};
use ddev_estimator::model::{ModelInput, VehicleModel};
use ddev_sim::Simulation;
use faer::linalg::matmul::matmul;
use faer::{Accum, Col, Mat, Par};
use nalgebra::SMatrix;

use crate::compare::{Impl, Row, check, compare};

type Row4 = SMatrix<f64, 1, 4>;

/// The filter's finite-difference step of its model Jacobians.
const FD_STEP: f64 = 1e-4;
/// The control tick, s.
const DT: f64 = 0.01;

struct PredictCase {
    f: M4,
    p: M4,
    q: V4,
}

struct UpdateCase {
    p: M4,
    h: Row4,
    var: f64,
}

pub fn bench(crit: &mut criterion::Criterion, rows: &mut Vec<Row>) -> Result<(), String> {
    let (predicts, updates) = recorded()?;
    compare(
        crit,
        rows,
        "estimator_predict_cov",
        "4x4",
        predicts.len(),
        &mut [
            ("nalgebra", &mut PredictNalgebra::new(&predicts)),
            ("faer", &mut PredictFaer::new(&predicts)),
        ],
    )?;
    compare(
        crit,
        rows,
        "estimator_update_cov",
        "4x4",
        updates.len(),
        &mut [
            ("nalgebra", &mut UpdateNalgebra::new(&updates)),
            ("faer", &mut UpdateFaer::new(&updates)),
        ],
    )
}

/// The model's [a_x, a_y, ṙ] Jacobian with respect to (v_x, v_y, r) at z, as the filter
/// forms it.
fn jacobian(m: &VehicleModel, z: &V4, u: &ModelInput) -> [[f64; 3]; 3] {
    let (vx, vy, r) = (z[VX], z[VY], z[R]);
    let f0 = m.forces(vx, vy, r, u);
    let base = [f0.ax_mps2, f0.ay_mps2, f0.yaw_accel_radps2];
    let mut jac = [[0.0; 3]; 3];
    for (k, (dvx, dvy, dr)) in [
        (FD_STEP, 0.0, 0.0),
        (0.0, FD_STEP, 0.0),
        (0.0, 0.0, FD_STEP),
    ]
    .into_iter()
    .enumerate()
    {
        let f = m.forces(vx + dvx, vy + dvy, r + dr, u);
        let d = [f.ax_mps2, f.ay_mps2, f.yaw_accel_radps2];
        for (row, (di, bi)) in jac.iter_mut().zip(d.iter().zip(base)) {
            row[k] = (di - bi) / FD_STEP;
        }
    }
    jac
}

/// Drive the velocity filter over the run's sensor frames (IMU, steering, torques, wheels),
/// recording each prediction's (F, P, Q) and each accepted lateral-acceleration update's
/// (P, h, variance), each checked against the filter's own result.
fn recorded() -> Result<(Vec<PredictCase>, Vec<UpdateCase>), String> {
    let setup = closed_loop_setup("dlc_72kmh.toml").map_err(|e| e.to_string())?;
    let mut sim = Simulation::new(setup.clone()).map_err(|e| e.to_string())?;
    let mut run = Vec::new();
    sim.run(|r| run.push(*r));
    let mut sensors = setup.scenario.sensor_model(DT);
    let model = VehicleModel::new(&setup.params);
    let cfg = setup.estimator;
    let pc = cfg.process;
    let mut lat = LateralFilter::new(model, cfg, DT);
    let (mut started, mut delta, mut accel) = (false, 0.0, (0.0, 0.0));
    let (mut predicts, mut updates) = (Vec::new(), Vec::new());
    for row in &run {
        let frame = sensors.sample(&row.plant);
        if let Some(s) = frame.steering {
            delta = s.delta_rad;
        }
        let torque = row.plant.wheels.motor_torque_nm;
        let u = ModelInput {
            delta_rad: delta,
            torque_nm: torque,
            wheel_load_n: model.loads.loads_n(accel.0, accel.1, 0.0),
            mu: 0.6,
        };
        let (Some(imu), Some(wheels)) = (frame.imu, frame.wheels) else {
            continue;
        };
        if !started {
            let (vx, _) = lat.speed_from_wheels(&wheels.omega_radps, &u);
            lat.start(vx, imu.yaw_rate_radps);
            started = true;
            continue;
        }
        let (z, p) = (lat.z, lat.p);
        let jac = jacobian(&model, &z, &u);
        let mut f = M4::identity();
        f[(VX, VY)] = DT * z[R];
        f[(VX, R)] = DT * z[VY];
        f[(VY, VX)] = -DT * z[R];
        f[(VY, R)] = -DT * z[VX];
        f[(VY, BIAS)] = -DT;
        for k in 0..3 {
            f[(R, k)] += DT * jac[2][k];
        }
        let q = V4::new(
            pc.vx_mps2.powi(2) * DT,
            pc.vy_mps2.powi(2) * DT,
            pc.yaw_accel_radps2.powi(2) * DT,
            pc.ay_bias_mps2.powi(2) * DT,
        );
        lat.predict(DT, Some((imu.ax_mps2, imu.ay_mps2)), &u, true);
        let case = PredictCase { f, p, q };
        let mut mine = PredictNalgebra::new(std::slice::from_ref(&case));
        mine.run(0);
        check("the recorded prediction", lat.p.as_slice(), &mine.result())?;
        predicts.push(case);

        let _ = lat.update_gyro(imu.yaw_rate_radps);
        let p = lat.p;
        let jac = jacobian(&model, &lat.z, &u);
        let h = Row4::new(jac[1][0], jac[1][1], jac[1][2], 1.0);
        let var = cfg.noise.accel_mps2.powi(2) + pc.model_ay_mps2.powi(2);
        if lat.update_ay(imu.ay_mps2, &u) == Update::Accepted {
            let case = UpdateCase { p, h, var };
            let mut mine = UpdateNalgebra::new(std::slice::from_ref(&case));
            mine.run(0);
            check("the recorded update", lat.p.as_slice(), &mine.result())?;
            updates.push(case);
        }
        accel = (imu.ax_mps2, imu.ay_mps2 - lat.z[BIAS]);
        for i in 0..4 {
            let _ = lat.update_wheel(i, wheels.omega_radps[i], &u);
        }
    }
    Ok((predicts, updates))
}

/// The filter's prediction of P on its fixed-size types.
struct PredictNalgebra<'a> {
    cases: &'a [PredictCase],
    p: M4,
}

impl<'a> PredictNalgebra<'a> {
    fn new(cases: &'a [PredictCase]) -> Self {
        Self {
            cases,
            p: M4::zeros(),
        }
    }
}

impl Impl for PredictNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let c = &self.cases[i];
        self.p = c.f * c.p * c.f.transpose() + M4::from_diagonal(&c.q);
    }

    fn result(&self) -> Vec<f64> {
        self.p.as_slice().to_vec()
    }
}

/// The same on faer's matrices, the two products into preallocated buffers.
struct PredictFaer {
    cases: Vec<(Mat<f64>, Mat<f64>, Col<f64>)>,
    fp: Mat<f64>,
    p: Mat<f64>,
}

impl PredictFaer {
    fn new(cases: &[PredictCase]) -> Self {
        Self {
            cases: cases
                .iter()
                .map(|c| {
                    (
                        Mat::from_fn(4, 4, |i, j| c.f[(i, j)]),
                        Mat::from_fn(4, 4, |i, j| c.p[(i, j)]),
                        Col::from_fn(4, |i| c.q[i]),
                    )
                })
                .collect(),
            fp: Mat::zeros(4, 4),
            p: Mat::zeros(4, 4),
        }
    }
}

impl Impl for PredictFaer {
    fn run(&mut self, i: usize) {
        let (f, p, q) = &self.cases[i];
        matmul(
            self.fp.as_mut(),
            Accum::Replace,
            f.as_ref(),
            p.as_ref(),
            1.0,
            Par::Seq,
        );
        matmul(
            self.p.as_mut(),
            Accum::Replace,
            self.fp.as_ref(),
            f.transpose(),
            1.0,
            Par::Seq,
        );
        for k in 0..4 {
            self.p[(k, k)] += q[k];
        }
    }

    fn result(&self) -> Vec<f64> {
        // column-major, as nalgebra's slice
        (0..4)
            .flat_map(|c| (0..4).map(move |r| (r, c)))
            .map(|(r, c)| self.p[(r, c)])
            .collect()
    }
}

/// The filter's scalar update of P on its fixed-size types.
struct UpdateNalgebra<'a> {
    cases: &'a [UpdateCase],
    p: M4,
}

impl<'a> UpdateNalgebra<'a> {
    fn new(cases: &'a [UpdateCase]) -> Self {
        Self {
            cases,
            p: M4::zeros(),
        }
    }
}

impl Impl for UpdateNalgebra<'_> {
    fn run(&mut self, i: usize) {
        let c = &self.cases[i];
        let ph = c.p * c.h.transpose();
        let s = (c.h * ph)[0] + c.var;
        let k = ph / s;
        self.p = c.p;
        self.p -= k * ph.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
    }

    fn result(&self) -> Vec<f64> {
        self.p.as_slice().to_vec()
    }
}

/// The same on faer's matrices, in place.
struct UpdateFaer {
    cases: Vec<(Mat<f64>, Mat<f64>, f64)>,
    ph: Mat<f64>,
    k: Mat<f64>,
    p: Mat<f64>,
}

impl UpdateFaer {
    fn new(cases: &[UpdateCase]) -> Self {
        Self {
            cases: cases
                .iter()
                .map(|c| {
                    (
                        Mat::from_fn(4, 4, |i, j| c.p[(i, j)]),
                        Mat::from_fn(1, 4, |_, j| c.h[j]),
                        c.var,
                    )
                })
                .collect(),
            ph: Mat::zeros(4, 1),
            k: Mat::zeros(4, 1),
            p: Mat::zeros(4, 4),
        }
    }
}

impl Impl for UpdateFaer {
    fn run(&mut self, i: usize) {
        let (p, h, var) = &self.cases[i];
        matmul(
            self.ph.as_mut(),
            Accum::Replace,
            p.as_ref(),
            h.transpose(),
            1.0,
            Par::Seq,
        );
        let s = h.row(0) * self.ph.col(0) + var;
        for r in 0..4 {
            self.k[(r, 0)] = self.ph[(r, 0)] / s;
        }
        self.p.as_mut().copy_from(p.as_ref());
        matmul(
            self.p.as_mut(),
            Accum::Add,
            self.k.as_ref(),
            self.ph.transpose(),
            -1.0,
            Par::Seq,
        );
        for r in 0..4 {
            for c in r + 1..4 {
                let v = (self.p[(r, c)] + self.p[(c, r)]) * 0.5;
                self.p[(r, c)] = v;
                self.p[(c, r)] = v;
            }
        }
    }

    fn result(&self) -> Vec<f64> {
        (0..4)
            .flat_map(|c| (0..4).map(move |r| (r, c)))
            .map(|(r, c)| self.p[(r, c)])
            .collect()
    }
}
