//! The online pressure-based bucket force estimate (Eq. 5.36–5.38):
//!
//! ```text
//! τ̂_e = τ_hydr − τ̂_f − Ĝ(Θ)            τ_hydr,i = J_i (A_c P_c − A_r P_r)_i,  τ̂_f,i = J_i F̂_f,i(ẏ_i)
//! F̂_e = J^{−T} τ̂_e                     [F_r, F_z, τ_φ] of the bucket on the environment
//! ```
//!
//! The dynamic terms M Θ̈ + V are ignored (as in the thesis), so what is estimated is the
//! exogenous force plus the dynamic forces. J is the cylindrical task Jacobian of the wrist or
//! the tip ([`WrenchPoint`]); F_r and F_z do not depend on that choice, τ_φ is the moment about
//! the chosen point. J^{−T} is the closed form of the (r, z, φ) block (three `sin_cos`, no
//! matrix inverse), checked against `henre_machine::TaskJacobian::task_force` in the tests.
//!
//! [`BucketForceEstimator::estimate`] allocates nothing and never panics: a frame without valid
//! pressures, a non-finite joint or rate, or a singular Jacobian gives the zero wrench, a counted
//! fault and `trace().valid = false`.

use henre_machine::{DhParameters, Machine};
use henre_shared_types::{SensorFrame, sensor_bits};
use serde::{Deserialize, Serialize};

use crate::ForceError;
use crate::params::ForceParams;

/// Point of the bucket the wrench is reported at (its moment τ_φ is about this point).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WrenchPoint {
    /// The wrist P03 = bucket pin C3 (where the load cell measures, Eq. 5.41).
    Wrist,
    /// The tip P04 (where the soil model applies its wrench).
    #[default]
    Tip,
}

/// Estimator settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Point of the reported wrench.
    pub point: WrenchPoint,
    /// Fraction of the identified friction that is removed, in [0, 1]. 1 = the model of
    /// Eq. 5.37; less when the estimate feeds a passivity observer (§7.5: never over-estimate
    /// friction).
    pub friction_credit: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self { point: WrenchPoint::Tip, friction_credit: 1.0 }
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), ForceError> {
        if !(0.0..=1.0).contains(&self.friction_credit) {
            return Err(ForceError::OutOfRange {
                field: "friction_credit",
                value: self.friction_credit,
                range: "[0, 1]",
            });
        }
        Ok(())
    }
}

/// Faults counted since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EstimatorFaults {
    /// Frames without valid, finite pressures.
    pub pressure: u64,
    /// Non-finite joint angles or rates.
    pub state: u64,
    /// Singular Jacobian (θ3 = 0, ±π) or a bucket linkage that cannot assemble.
    pub kinematics: u64,
}

impl EstimatorFaults {
    pub fn total(&self) -> u64 {
        self.pressure + self.state + self.kinematics
    }
}

/// The pieces of the last estimate (arrays of four `[swing, boom, stick, bucket]`; the swing
/// entries are 0: the swing is not part of the estimate).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimatorTrace {
    pub valid: bool,
    /// F_hydr = A_c P_c − A_r P_r per cylinder (N).
    pub hydraulic_force_n: [f64; 4],
    /// F̂_f per cylinder, after `friction_credit` (N).
    pub friction_force_n: [f64; 4],
    /// Ĝ(Θ) as cylinder forces Ĝ_i / J_i (N).
    pub gravity_force_n: [f64; 4],
    /// J = ∂y/∂θ (m/rad).
    pub actuator_jacobian: [f64; 4],
    /// τ̂_e (N·m).
    pub exogenous_torque_nm: [f64; 4],
    /// F̂_e `[F_r, F_z, τ_φ]`.
    pub wrench: [f64; 3],
}

/// Pressure-based bucket force estimator (Eq. 5.36–5.38). Built once (allocates), then
/// [`estimate`](Self::estimate) at 1 kHz.
#[derive(Clone, Debug)]
pub struct BucketForceEstimator {
    machine: Machine,
    dh: DhParameters,
    areas: [[f64; 2]; 4],
    params: ForceParams,
    config: EstimatorConfig,
    faults: EstimatorFaults,
    trace: EstimatorTrace,
}

/// |det| of the (r, z, φ) block below this fraction of a2 a3 counts as singular.
const SINGULAR_REL: f64 = 1e-6;

impl BucketForceEstimator {
    pub fn new(machine: &Machine, params: &ForceParams, config: &EstimatorConfig) -> Result<Self, ForceError> {
        params.validate()?;
        config.validate()?;
        use henre_machine::CylinderId as C;
        let area = |id| {
            let c = machine.cylinder(id);
            [c.cap_area_m2, c.rod_area_m2]
        };
        Ok(Self {
            machine: machine.clone(),
            dh: machine.dh,
            areas: [[0.0; 2], area(C::Boom), area(C::Stick), area(C::Bucket)],
            params: params.clone(),
            config: *config,
            faults: EstimatorFaults::default(),
            trace: EstimatorTrace::default(),
        })
    }

    pub fn params(&self) -> &ForceParams {
        &self.params
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    pub fn faults(&self) -> EstimatorFaults {
        self.faults
    }

    /// The pieces of the last estimate.
    pub fn trace(&self) -> &EstimatorTrace {
        &self.trace
    }

    /// F̂_e `[F_r, F_z, τ_φ]` from the measured pressures of `sensors`, the joint angles Θ and
    /// the rod speeds `[θ̇1, ẏ2, ẏ3, ẏ4]` (the caller's state filter). The zero wrench and a
    /// counted fault when the pressures are not valid.
    pub fn estimate(&mut self, sensors: &SensorFrame, joints: &[f64; 4], actuator_rates: &[f64; 4]) -> [f64; 3] {
        let need = sensor_bits::CAP_PRESSURE | sensor_bits::ROD_PRESSURE;
        let finite = sensors.cap_pressure_pa[1..].iter().chain(&sensors.rod_pressure_pa[1..]).all(|p| p.is_finite());
        if sensors.valid & need != need || !finite {
            self.faults.pressure += 1;
            return self.invalid();
        }
        let mut f = [0.0; 4];
        for i in 1..4 {
            f[i] = self.areas[i][0] * sensors.cap_pressure_pa[i] - self.areas[i][1] * sensors.rod_pressure_pa[i];
        }
        self.estimate_from_forces(&f, joints, actuator_rates)
    }

    /// The same from cylinder forces F_hydr `[·, F2, F3, F4]` (N) already computed.
    pub fn estimate_from_forces(
        &mut self,
        hydraulic_force_n: &[f64; 4],
        joints: &[f64; 4],
        actuator_rates: &[f64; 4],
    ) -> [f64; 3] {
        if !hydraulic_force_n[1..].iter().all(|v| v.is_finite()) {
            self.faults.pressure += 1;
            return self.invalid();
        }
        if !joints.iter().chain(&actuator_rates[1..]).all(|v| v.is_finite()) {
            self.faults.state += 1;
            return self.invalid();
        }
        let jac = self.machine.actuator_jacobian(joints);
        if !jac.iter().all(|v| v.is_finite() && v.abs() > 1e-9) {
            self.faults.kinematics += 1;
            return self.invalid();
        }
        let g = self.params.gravity_torques(joints);
        let ff = self.params.friction_forces(actuator_rates);
        let credit = self.config.friction_credit;
        let mut tau_e = [0.0; 4];
        let mut tr = EstimatorTrace { valid: true, actuator_jacobian: jac, ..EstimatorTrace::default() };
        for i in 1..4 {
            tr.hydraulic_force_n[i] = hydraulic_force_n[i];
            tr.friction_force_n[i] = credit * ff[i];
            tr.gravity_force_n[i] = g[i] / jac[i];
            tau_e[i] = jac[i] * (hydraulic_force_n[i] - credit * ff[i]) - g[i];
        }
        let Some(w) = self.task_wrench(joints, &tau_e) else {
            self.faults.kinematics += 1;
            return self.invalid();
        };
        tr.exogenous_torque_nm = tau_e;
        tr.wrench = w;
        self.trace = tr;
        w
    }

    /// F = J^{−T} τ for the (r, z, φ) block at the configured point (Eq. 5.38); `None` at a
    /// singularity. Closed form: τ2 − τ3 = −a_s2 F_r + a_c2 F_z, τ3 − τ4 = −a_s3 F_r + a_c3 F_z,
    /// τ4 = −a_s4 F_r + a_c4 F_z + τ_φ.
    #[inline]
    pub fn task_wrench(&self, joints: &[f64; 4], torques: &[f64; 4]) -> Option<[f64; 3]> {
        let a4 = match self.config.point {
            WrenchPoint::Wrist => 0.0,
            WrenchPoint::Tip => self.dh.a4_m,
        };
        let (s2, c2) = joints[1].sin_cos();
        let (s23, c23) = (joints[1] + joints[2]).sin_cos();
        let (s24, c24) = (joints[1] + joints[2] + joints[3]).sin_cos();
        let (ac2, as2) = (self.dh.a2_m * c2, self.dh.a2_m * s2);
        let (ac3, as3) = (self.dh.a3_m * c23, self.dh.a3_m * s23);
        let (ac4, as4) = (a4 * c24, a4 * s24);
        let det = ac2 * as3 - as2 * ac3;
        if !(det.abs() > SINGULAR_REL * self.dh.a2_m * self.dh.a3_m) {
            return None;
        }
        let d1 = torques[1] - torques[2];
        let d2 = torques[2] - torques[3];
        let fr = (d1 * ac3 - ac2 * d2) / det;
        let fz = (as3 * d1 - as2 * d2) / det;
        let tp = torques[3] + as4 * fr - ac4 * fz;
        Some([fr, fz, tp])
    }

    fn invalid(&mut self) -> [f64; 3] {
        self.trace = EstimatorTrace::default();
        [0.0; 3]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::FrictionParams;
    use henre_machine::ControlPoint;
    use henre_shared_types::SampleHeader;

    fn friction() -> FrictionParams {
        FrictionParams {
            bv_extend_ns_m: 2500.0,
            bv_retract_ns_m: 3500.0,
            bq_extend_ns2_m2: 1.5e4,
            bq_retract_ns2_m2: 2e4,
        }
    }

    #[test]
    fn closed_form_inverse_transpose_matches_the_machine() {
        let m = Machine::jd47();
        for (point, cp) in [(WrenchPoint::Wrist, ControlPoint::Proximal), (WrenchPoint::Tip, ControlPoint::Distal)] {
            let cfg = EstimatorConfig { point, ..EstimatorConfig::default() };
            let e = BucketForceEstimator::new(&m, &ForceParams::default(), &cfg).unwrap();
            for q in [[0.0, 0.6, -1.2, -0.9], [0.2, 0.1, -0.4, -2.0], [0.0, 1.1, -2.3, 0.1]] {
                let tau = [0.0, 3000.0, -1200.0, 400.0];
                let mine = e.task_wrench(&q, &tau).unwrap();
                let theirs = m.jacobian(&q, cp).task_force(&tau).unwrap();
                for k in 0..3 {
                    assert!(
                        (mine[k] - theirs[k + 1]).abs() < 1e-6 * (1.0 + theirs[k + 1].abs()),
                        "{mine:?} {theirs:?}"
                    );
                }
            }
        }
    }

    /// Pressures that hold the arm against gravity, friction and an external wrench give that
    /// wrench back exactly.
    #[test]
    fn recovers_an_exogenous_wrench_from_consistent_pressures() {
        let m = Machine::jd47();
        let p = ForceParams::from_machine(&m, [friction(); 3]);
        let mut e = BucketForceEstimator::new(&m, &p, &EstimatorConfig::default()).unwrap();
        let q = [0.0, 0.5, -1.5, -1.2];
        let rates = [0.0, 0.03, -0.05, 0.02];
        let fe = [1500.0, -2500.0, 300.0];
        let jac = m.jacobian(&q, ControlPoint::Distal);
        let tau_e = jac.joint_torques(&[0.0, fe[0], fe[1], fe[2]]);
        let g = m.gravity_torques(&q);
        let jy = m.actuator_jacobian(&q);
        let ff = p.friction_forces(&rates);
        let mut frame = SensorFrame {
            header: SampleHeader::new(henre_shared_types::ServiceId::ValveIo),
            valid: sensor_bits::ALL,
            ..SensorFrame::default()
        };
        use henre_machine::CylinderId as C;
        for (i, id) in [(1, C::Boom), (2, C::Stick), (3, C::Bucket)] {
            let c = m.cylinder(id);
            let f = (g[i] + tau_e[i]) / jy[i] + ff[i];
            // put it all on the cap side with a 2 MPa rod side
            frame.rod_pressure_pa[i] = 2.0e6;
            frame.cap_pressure_pa[i] = (f + c.rod_area_m2 * 2.0e6) / c.cap_area_m2;
        }
        let w = e.estimate(&frame, &q, &rates);
        for k in 0..3 {
            assert!((w[k] - fe[k]).abs() < 1e-6 * 3000.0, "{w:?} vs {fe:?}");
        }
        assert!(e.trace().valid);
        // without friction removed, the estimate is off by the friction's wrench
        let cfg = EstimatorConfig { friction_credit: 0.0, ..EstimatorConfig::default() };
        let mut e0 = BucketForceEstimator::new(&m, &p, &cfg).unwrap();
        let w0 = e0.estimate(&frame, &q, &rates);
        assert!((w0[0] - fe[0]).abs() + (w0[1] - fe[1]).abs() > 10.0);
    }

    #[test]
    fn bad_input_gives_zero_and_a_fault() {
        let m = Machine::jd47();
        let mut e =
            BucketForceEstimator::new(&m, &ForceParams::from_machine(&m, [friction(); 3]), &EstimatorConfig::default())
                .unwrap();
        let q = [0.0, 0.5, -1.5, -1.2];
        let mut frame = SensorFrame { valid: sensor_bits::ALL & !sensor_bits::ROD_PRESSURE, ..SensorFrame::default() };
        assert_eq!(e.estimate(&frame, &q, &[0.0; 4]), [0.0; 3]);
        frame.valid = sensor_bits::ALL;
        frame.cap_pressure_pa[2] = f64::NAN;
        assert_eq!(e.estimate(&frame, &q, &[0.0; 4]), [0.0; 3]);
        frame.cap_pressure_pa[2] = 1e6;
        assert_eq!(e.estimate(&frame, &[0.0, f64::NAN, 0.0, 0.0], &[0.0; 4]), [0.0; 3]);
        // θ3 = 0: the arm stretched out is singular
        assert_eq!(e.estimate(&frame, &[0.0, 0.5, 0.0, -1.0], &[0.0; 4]), [0.0; 3]);
        let f = e.faults();
        assert_eq!((f.pressure, f.state, f.kinematics), (2, 1, 1));
        assert!(!e.trace().valid);
        let bad = EstimatorConfig { friction_credit: 1.5, ..EstimatorConfig::default() };
        assert!(
            BucketForceEstimator::new(&m, &ForceParams::default(), &bad)
                .unwrap_err()
                .to_string()
                .contains("friction_credit")
        );
    }
}
