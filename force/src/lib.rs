//! Bucket force from pressures (thesis Ch. 5, SPEC §5): identification of gravity and
//! direction-dependent friction from identification runs, the online estimate
//! F̂_e = J^{−T} τ̂_e, and the load-cell measurement it is compared with.
//!
//! | module | what | thesis |
//! |---|---|---|
//! | [`params`] | [`ForceParams`]: Φ2, Φ3, Φ4 (gravity + friction F_f = b_v ẏ + b_q \|ẏ\| ẏ, ± direction), TOML | Eq. 5.3, 5.15, 5.22, 5.29 |
//! | [`regressor`] | [`IdentSample`] and the regressor rows g cos ψ, −g sin ψ, J ẏ±, J \|ẏ±\| ẏ± | Eq. 5.6–5.32 |
//! | [`lls`] | [`identify`]: sequential (bucket → stick → boom) and concurrent (stacked) LLS, MSE per DOF, parameter table | Eq. 5.12–5.35, Tables 5.1–5.2 |
//! | [`ident`] | identification-run generator (one joint at a time at constant speed, varied speed and pose) as cylinder-space references, and the segmentation of logs into constant-speed windows | §5.1 |
//! | [`estimator`] | [`BucketForceEstimator`]: τ̂_e = τ_hydr − τ̂_f − Ĝ(Θ), F̂_e = J^{−T} τ̂_e, allocation-free | Eq. 5.36–5.38 |
//! | [`loadcell`] | load pin at C3 + axial link GH → (F_r, F_z, τ_φ), its inverse (a synthetic sensor), and the bucket-only dynamics LLS for J4, m4 l4 cos γ4, m4 l4 sin γ4, m4, b | Eq. 5.39–5.61 |
//!
//! Units are SI (N, N·m, m, rad, Pa); arrays of four are `[swing, boom, stick, bucket]`, arrays
//! of three `[boom, stick, bucket]` ([`ArmJoint`]). Forces F_e are those the bucket exerts on
//! the environment (the sign convention of Eq. 7.10), task wrenches `[F_r, F_z, τ_φ]`.
//!
//! ```
//! use henre_force::{ArmJoint, ForceParams, FrictionParams, IdentSample, LlsMethod, identify};
//! use henre_machine::Machine;
//! let m = Machine::jd47();
//! let truth = ForceParams::from_machine(&m, [FrictionParams { bv_extend_ns_m: 2e3, ..Default::default() }; 3]);
//! // synthetic constant-speed samples, exact: J F_hydr = G + J F_f
//! let mut samples = Vec::new();
//! for joint in ArmJoint::ALL {
//!     for k in 0..40 {
//!         let mut q = [0.0, 0.5, -1.4, -1.0];
//!         q[joint.actuator()] += 0.02 * k as f64;
//!         let mut rates = [0.0; 4];
//!         rates[joint.actuator()] = if k % 2 == 0 { 0.05 } else { -0.03 - 0.001 * k as f64 };
//!         let jac = m.actuator_jacobian(&q);
//!         let mut f = [0.0; 4];
//!         let a = joint.actuator();
//!         f[a] = truth.gravity_torques(&q)[a] / jac[a] + truth.joint(joint).friction().force_n(rates[a]);
//!         samples.push(IdentSample::new(&m, joint, q, rates, f));
//!     }
//! }
//! let id = identify(&samples, LlsMethod::Concurrent).unwrap();
//! assert!((id.params.boom.gravity_cos_kgm - truth.boom.gravity_cos_kgm).abs() < 1e-6);
//! ```

pub mod estimator;
pub mod ident;
pub mod lls;
pub mod loadcell;
pub mod params;
pub mod regressor;

pub use estimator::{BucketForceEstimator, EstimatorConfig, EstimatorFaults, EstimatorTrace, WrenchPoint};
pub use ident::{
    IdentPlan, IdentPlanConfig, IdentReference, IdentSegment, IdentTick, SegmentConfig, SegmentKind, Window,
    samples_from_windows, segment_windows,
};
pub use lls::{Identification, LlsMethod, ParameterRow, identify, mse_per_dof, parameter_table, torque_sse};
pub use loadcell::{BucketDynamics, BucketDynamicsSample, LoadCell, fit_bucket_dynamics};
pub use params::{ArmJoint, ForceParams, FrictionParams, JointParams};
pub use regressor::IdentSample;

/// Errors of the identification, the parameter files and the estimator's construction.
#[derive(Debug, thiserror::Error)]
pub enum ForceError {
    #[error("force parameters: {0}")]
    Parse(String),
    #[error("force parameter `{joint}.{field}` = {value} is not finite or beyond ±{limit}")]
    InvalidParameter { joint: &'static str, field: &'static str, value: f64, limit: f64 },
    #[error("identification: {found} usable samples for the {joint}, at least {needed} needed")]
    TooFewSamples { joint: &'static str, found: usize, needed: usize },
    #[error("identification: the data excite no parameter")]
    NoExcitation,
    #[error("identification: least squares failed: {0}")]
    Solver(String),
    #[error("`{field}` = {value} is outside {range}")]
    OutOfRange { field: &'static str, value: f64, range: &'static str },
}
