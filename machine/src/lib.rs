//! The backhoe: machine file, task/joint/cylinder-space kinematics, constrained inverse
//! kinematics, link mass properties and nominal hydraulics (thesis Ch. 3, App. A–B; SPEC §1–2).
//!
//! One [`Machine`] (from `deploy/machines/jd47.toml`, embedded: [`Machine::jd47`]) is shared by
//! every process. It maps between
//! - **task space** — cylindrical `(θ, r, z, φ)` of the wrist P03 ([`ControlPoint::Proximal`])
//!   or the tip P04 ([`ControlPoint::Distal`]), module [`kinematics`] (Eq. 3.1–3.46);
//! - **joint space** — `[θ1, θ2, θ3, θ4]`, with software limits ([`JointLimits`]) and the
//!   constrained inverse kinematics of §3.2.4, module [`constrained`] (Eq. 3.47–3.65);
//! - **cylinder space** — the actuator array `[θ1, y2, y3, y4]` (θ1 is measured; the two swing
//!   cylinders are given from it, [`Machine::swing_cylinders`]), module [`linkage`]
//!   (Eq. 3.66–3.122, Appendix A).
//!
//! Units are SI (m, rad, kg, Pa, m³/s). Arrays of four are `[swing, boom, stick, bucket]`.
//! Task velocities are `[v_θ, ṙ, ż, φ̇]` with **v_θ = r θ̇1 the tangential speed in m/s** (the
//! first row of the thesis Jacobian, Eq. 3.31), task forces `[F_θ, F_r, F_z, τ_φ]`.
//!
//! The pin geometry, strokes, limits and mass properties are our design (the thesis does not
//! give them); the reasoning and the checks are in [`geometry`].
//!
//! ```
//! use henre_machine::{ControlPoint, Machine, TaskPose};
//! let m = Machine::jd47();
//! let joints = [0.0, 0.6, -1.2, -0.9];
//! let pose = m.forward(&joints, ControlPoint::Proximal);
//! let back = m.inverse(&pose, ControlPoint::Proximal).unwrap();
//! assert!((back[2] - joints[2]).abs() < 1e-9);
//! let sol = m.constrained_inverse(&TaskPose::new(0.0, 3.0, 0.0, 1.5), ControlPoint::Proximal).unwrap();
//! assert_eq!(sol.region.name(), "R0+"); // beyond full reach: stick at its maximum
//! ```

// Index loops mirror the thesis' matrix notation; `!(x > 0.0)` deliberately routes NaN to the
// error branch.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

pub mod constrained;
mod error;
mod file;
pub mod hydraulics;
pub mod inertia;
pub mod kinematics;
pub mod linkage;
mod machine;

/// Design notes: how the pin geometry, strokes, limits and masses were chosen, and what they
/// reproduce.
#[doc = include_str!("../docs/geometry.md")]
pub mod geometry {}

pub use constrained::{
    ConstrainedVelocity, GradientIk, GradientIkConfig, GradientIkConfigError, IkSolution, LimitState, Region,
    constraint_bits,
};
pub use error::{IkError, MachineError};
pub use hydraulics::{Hydraulics, PvesDynamics, ValveSection};
pub use inertia::{GRAVITY_M_S2, GravityParameters, LinkInertia};
pub use kinematics::{CartesianPose, ControlPoint, DhParameters, TaskJacobian, TaskPose, wrap_angle};
pub use linkage::{
    BucketFourBar, CylinderId, CylinderSpec, FourBarPins, PinTriangle, SwingCylinderGeometry, SwingCylinders,
};
pub use machine::{BucketGeometry, BucketPins, JD47_TOML, JointLimits, Machine};
