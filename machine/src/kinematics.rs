//! Joint space ↔ task space (thesis §3.2, SPEC §2): forward kinematics in cylindrical and
//! Cartesian coordinates (Eq. 3.1–3.9), the cylindrical Jacobians with θ decoupled (Eq. 3.31,
//! 3.36) and their closed-form inverses (cf. Eq. 3.32, 3.37), and the unconstrained closed-form
//! inverse kinematics (Eq. 3.38–3.46).
//!
//! Conventions:
//! - joint arrays are `[θ1, θ2, θ3, θ4]` (rad); task poses are cylindrical `(θ, r, z, φ)` about
//!   the swing axis, origin O0 at the height of the boom pin O1;
//! - φ = θ2 + θ3 + θ4 − π (Eq. 3.9), reported wrapped to (−π, π]. It is the direction of the
//!   vector from the bucket tip O4 to the wrist O3, so the wrist is P03 = P04 + a4 (cos φ, sin φ);
//! - task velocities are `[v_θ, ṙ, ż, φ̇]` where **v_θ = r θ̇1 is the tangential speed (m/s)** of
//!   the control point, the first row of Eq. 3.31; task forces dual to them are
//!   `[F_θ, F_r, F_z, τ_φ]` (N, N, N, N·m) so that F·Ẋ = τ·Θ̇.
//!
//! Derivation notes (the extracted thesis text is unreliable here, SPEC §2):
//! - The 3×3 (r, z, φ) block of the Jacobian has determinant a2 a3 sin θ3 for both the proximal
//!   and the distal point (the thesis' d_d = −a2 a3 sin θ3). Its inverse is computed through the
//!   absolute link rates u2 = θ̇2, u3 = θ̇2 + θ̇3, u4 = φ̇: u4 = φ̇, then a 2×2 solve for (u2, u3)
//!   with the tip terms moved to the right-hand side. The resulting column ∂Θ/∂r equals the
//!   thesis' (1/d_d)(−a_c3, a_c23, −a_c2) (Eq. 3.63–3.65).
//! - Eq. 3.38 prints r3 = r − a4 cos φ; with Eq. 3.9 as the forward map the consistent wrist is
//!   r3 = r + a4 cos φ, z3 = z + a4 sin φ (the property tests check FK∘IK = identity).
//!
//! Position, Jacobian and inverse together cost three `sin_cos` calls (θ2, θ2 + θ3,
//! θ2 + θ3 + θ4); the Cartesian form adds θ1 — the "eight trigonometric evaluations" of §3.2.2.

use std::f64::consts::PI;

use nalgebra::Matrix4;

use crate::error::IkError;

/// Denavit–Hartenberg link lengths (Table 3.1); all α and z offsets are those of the table
/// (α1 = 90°, the rest 0), so only the lengths are parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhParameters {
    /// Swing axis O0 to boom pin O1 (m).
    pub a1_m: f64,
    /// Boom O1–O2 (m).
    pub a2_m: f64,
    /// Stick O2–O3 (m).
    pub a3_m: f64,
    /// Bucket pin O3 to bucket tip O4 (m).
    pub a4_m: f64,
}

/// Which point of the bucket is controlled: the wrist P03 (proximal) or the tip P04 (distal).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum ControlPoint {
    #[default]
    Proximal,
    Distal,
}

impl ControlPoint {
    /// The bucket length that enters the formulas: 0 for the wrist, a4 for the tip.
    #[inline]
    pub fn a4(self, dh: &DhParameters) -> f64 {
        match self {
            ControlPoint::Proximal => 0.0,
            ControlPoint::Distal => dh.a4_m,
        }
    }
}

/// A task-space pose in cylindrical coordinates about the swing axis: θ (rad), r (m), z (m),
/// bucket angle φ (rad, Eq. 3.9).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TaskPose {
    pub theta: f64,
    pub r: f64,
    pub z: f64,
    pub phi: f64,
}

/// The same pose in Cartesian coordinates (Eq. 3.2): x = r cos θ, y = r sin θ.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct CartesianPose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub phi: f64,
}

impl TaskPose {
    pub const fn new(theta: f64, r: f64, z: f64, phi: f64) -> Self {
        Self { theta, r, z, phi }
    }
    /// From a task array `[θ, r, z, φ]`.
    pub const fn from_array(a: [f64; 4]) -> Self {
        Self { theta: a[0], r: a[1], z: a[2], phi: a[3] }
    }
    /// As a task array `[θ, r, z, φ]`.
    pub const fn to_array(&self) -> [f64; 4] {
        [self.theta, self.r, self.z, self.phi]
    }
    /// Cartesian coordinates (Eq. 3.2).
    pub fn cartesian(&self) -> CartesianPose {
        let (s, c) = self.theta.sin_cos();
        CartesianPose { x: self.r * c, y: self.r * s, z: self.z, phi: self.phi }
    }
    /// From Cartesian coordinates (Eq. 3.1): r = √(x² + y²), θ = atan2(y, x).
    pub fn from_cartesian(p: &CartesianPose) -> Self {
        Self { theta: p.y.atan2(p.x), r: p.x.hypot(p.y), z: p.z, phi: p.phi }
    }
    /// The first component that is NaN or infinite, by name.
    pub fn first_non_finite(&self) -> Option<(&'static str, f64)> {
        [("theta", self.theta), ("r", self.r), ("z", self.z), ("phi", self.phi)]
            .into_iter()
            .find(|(_, v)| !v.is_finite())
    }
}

impl From<[f64; 4]> for TaskPose {
    fn from(a: [f64; 4]) -> Self {
        Self::from_array(a)
    }
}

impl From<TaskPose> for [f64; 4] {
    fn from(p: TaskPose) -> Self {
        p.to_array()
    }
}

/// Wrap an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let w = a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor();
    // `w` is in [−π, π); move −π to π.
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// The trigonometric values of Eq. 3.3 (without θ1: the cylindrical form does not need it) and
/// the link projections of Eq. 3.4.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Terms {
    /// a2 c2, a3 c23, a4 c24 (a4 = 0 for the wrist)
    pub ac2: f64,
    pub ac3: f64,
    pub ac4: f64,
    pub as2: f64,
    pub as3: f64,
    pub as4: f64,
}

impl Terms {
    #[inline]
    pub fn new(dh: &DhParameters, joints: &[f64; 4], a4: f64) -> Self {
        let (s2, c2) = joints[1].sin_cos();
        let (s23, c23) = (joints[1] + joints[2]).sin_cos();
        let (s24, c24) = (joints[1] + joints[2] + joints[3]).sin_cos();
        Self {
            ac2: dh.a2_m * c2,
            ac3: dh.a3_m * c23,
            ac4: a4 * c24,
            as2: dh.a2_m * s2,
            as3: dh.a3_m * s23,
            as4: a4 * s24,
        }
    }
    /// r of the control point, a_c14 (or a_c13 for the wrist).
    #[inline]
    pub fn r(&self, dh: &DhParameters) -> f64 {
        dh.a1_m + self.ac2 + self.ac3 + self.ac4
    }
    /// z of the control point, a_s24 (or a_s23).
    #[inline]
    pub fn z(&self) -> f64 {
        self.as2 + self.as3 + self.as4
    }
}

/// Forward kinematics (Eq. 3.5–3.9) of the wrist or the tip.
pub fn forward(dh: &DhParameters, joints: &[f64; 4], point: ControlPoint) -> TaskPose {
    let t = Terms::new(dh, joints, point.a4(dh));
    TaskPose { theta: joints[0], r: t.r(dh), z: t.z(), phi: wrap_angle(joints[1] + joints[2] + joints[3] - PI) }
}

/// The cylindrical task Jacobian Ẋ = J Θ̇ (Eq. 3.31 distal, Eq. 3.36 proximal) at one pose:
///
/// ```text
/// J = [ r      0        0       0    ]     r = a_c14 (a_c13)
///     [ 0   −a_s24   −a_s34   −a_s4  ]
///     [ 0    a_c24    a_c34    a_c4  ]
///     [ 0      1        1       1    ]
/// ```
/// Row 1 maps θ̇1 to the tangential speed v_θ = r θ̇1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskJacobian {
    /// Radius of the control point (the (1,1) entry).
    pub radius_m: f64,
    ac2: f64,
    ac3: f64,
    ac4: f64,
    as2: f64,
    as3: f64,
    as4: f64,
}

/// Below this |det|/(a2 a3) or r/(a2 + a3) the Jacobian is treated as singular.
const SINGULAR_REL: f64 = 1e-9;

impl TaskJacobian {
    pub(crate) fn from_terms(dh: &DhParameters, t: &Terms) -> Self {
        Self { radius_m: t.r(dh), ac2: t.ac2, ac3: t.ac3, ac4: t.ac4, as2: t.as2, as3: t.as3, as4: t.as4 }
    }

    /// The 4×4 matrix.
    pub fn matrix(&self) -> Matrix4<f64> {
        let b = self.block();
        Matrix4::new(
            self.radius_m,
            0.0,
            0.0,
            0.0, //
            0.0,
            b[0][0],
            b[0][1],
            b[0][2], //
            0.0,
            b[1][0],
            b[1][1],
            b[1][2], //
            0.0,
            b[2][0],
            b[2][1],
            b[2][2],
        )
    }

    /// The (r, z, φ) × (θ2, θ3, θ4) block.
    pub fn block(&self) -> [[f64; 3]; 3] {
        let s24 = self.as2 + self.as3 + self.as4;
        let s34 = self.as3 + self.as4;
        let c24 = self.ac2 + self.ac3 + self.ac4;
        let c34 = self.ac3 + self.ac4;
        [[-s24, -s34, -self.as4], [c24, c34, self.ac4], [1.0, 1.0, 1.0]]
    }

    /// det of the (r, z, φ) block = a2 a3 sin θ3 (= −d_d of Eq. 3.24).
    #[inline]
    pub fn block_determinant(&self) -> f64 {
        self.as3 * self.ac2 - self.as2 * self.ac3
    }

    #[inline]
    fn regular(&self) -> bool {
        let scale2 = self.ac2.hypot(self.as2) * self.ac3.hypot(self.as3);
        let scale1 = self.ac2.hypot(self.as2) + self.ac3.hypot(self.as3);
        self.block_determinant().abs() > SINGULAR_REL * scale2 && self.radius_m.abs() > SINGULAR_REL * scale1
    }

    /// Ẋ = J Θ̇: joint rates to `[v_θ, ṙ, ż, φ̇]`.
    #[inline]
    pub fn task_velocity(&self, joint_rates: &[f64; 4]) -> [f64; 4] {
        let [w1, w2, w3, w4] = *joint_rates;
        let u2 = w2;
        let u3 = w2 + w3;
        let u4 = w2 + w3 + w4;
        [
            self.radius_m * w1,
            -(self.as2 * u2 + self.as3 * u3 + self.as4 * u4),
            self.ac2 * u2 + self.ac3 * u3 + self.ac4 * u4,
            u4,
        ]
    }

    /// Θ̇ = J⁻¹ Ẋ in closed form, `None` at a singularity (r = 0 or θ3 = 0, ±π).
    #[inline]
    pub fn joint_velocity(&self, task_velocity: &[f64; 4]) -> Option<[f64; 4]> {
        if !self.regular() {
            return None;
        }
        let [vt, rd, zd, pd] = *task_velocity;
        let det = self.block_determinant();
        // absolute link rates: u4 = φ̇, then [−a_s2 −a_s3; a_c2 a_c3][u2; u3] = [p; q]
        let p = rd + self.as4 * pd;
        let q = zd - self.ac4 * pd;
        let u2 = (self.ac3 * p + self.as3 * q) / det;
        let u3 = -(self.ac2 * p + self.as2 * q) / det;
        Some([vt / self.radius_m, u2, u3 - u2, pd - u3])
    }

    /// The closed-form inverse as a matrix, `None` at a singularity.
    pub fn inverse(&self) -> Option<Matrix4<f64>> {
        if !self.regular() {
            return None;
        }
        let mut m = Matrix4::zeros();
        for k in 0..4 {
            let mut e = [0.0; 4];
            e[k] = 1.0;
            let col = self.joint_velocity(&e)?;
            for (i, v) in col.iter().enumerate() {
                m[(i, k)] = *v;
            }
        }
        Some(m)
    }

    /// T = Jᵀ F (Eq. 3.11): task force `[F_θ, F_r, F_z, τ_φ]` to joint torques.
    #[inline]
    pub fn joint_torques(&self, task_force: &[f64; 4]) -> [f64; 4] {
        let [ft, fr, fz, tp] = *task_force;
        // columns of J dotted with F
        let s24 = self.as2 + self.as3 + self.as4;
        let s34 = self.as3 + self.as4;
        let c24 = self.ac2 + self.ac3 + self.ac4;
        let c34 = self.ac3 + self.ac4;
        [self.radius_m * ft, -s24 * fr + c24 * fz + tp, -s34 * fr + c34 * fz + tp, -self.as4 * fr + self.ac4 * fz + tp]
    }

    /// F = J⁻ᵀ T (Eq. 5.38): joint torques to the task force, `None` at a singularity.
    pub fn task_force(&self, joint_torques: &[f64; 4]) -> Option<[f64; 4]> {
        let inv = self.inverse()?;
        let t = nalgebra::Vector4::from_column_slice(joint_torques);
        let f = inv.transpose() * t;
        Some([f[0], f[1], f[2], f[3]])
    }
}

/// The Jacobian at `joints` for `point` (Eq. 3.31 / 3.36).
pub fn jacobian(dh: &DhParameters, joints: &[f64; 4], point: ControlPoint) -> TaskJacobian {
    let t = Terms::new(dh, joints, point.a4(dh));
    TaskJacobian::from_terms(dh, &t)
}

/// Forward kinematics and Jacobian sharing the four `sin_cos` evaluations.
pub fn forward_and_jacobian(dh: &DhParameters, joints: &[f64; 4], point: ControlPoint) -> (TaskPose, TaskJacobian) {
    let t = Terms::new(dh, joints, point.a4(dh));
    let pose =
        TaskPose { theta: joints[0], r: t.r(dh), z: t.z(), phi: wrap_angle(joints[1] + joints[2] + joints[3] - PI) };
    (pose, TaskJacobian::from_terms(dh, &t))
}

/// The wrist P03 (r3, z3) for a commanded pose: the pose itself for proximal control, and
/// P04 + a4 (cos φ, sin φ) for distal control (Eq. 3.38–3.39, sign per Eq. 3.9).
#[inline]
pub fn wrist_target(dh: &DhParameters, pose: &TaskPose, point: ControlPoint) -> (f64, f64) {
    match point {
        ControlPoint::Proximal => (pose.r, pose.z),
        ControlPoint::Distal => {
            let (s, c) = pose.phi.sin_cos();
            (pose.r + dh.a4_m * c, pose.z + dh.a4_m * s)
        }
    }
}

/// Boom and stick angles that put the wrist at (r3, z3) (Eq. 3.40–3.45, stick folded down,
/// θ3 ∈ (−π, 0)); `None` if d is outside [|a2 − a3|, a2 + a3].
#[inline]
pub(crate) fn boom_stick_for_wrist(dh: &DhParameters, r3: f64, z3: f64) -> Option<(f64, f64)> {
    let (a2, a3) = (dh.a2_m, dh.a3_m);
    let x = r3 - dh.a1_m;
    let d2 = x * x + z3 * z3;
    let d = d2.sqrt();
    let tol = 1e-12 * (a2 + a3);
    if d < (a2 - a3).abs() - tol || d > a2 + a3 + tol || d == 0.0 {
        return None;
    }
    let beta = z3.atan2(x);
    let c312 = ((a2 * a2 + d2 - a3 * a3) / (2.0 * a2 * d)).clamp(-1.0, 1.0);
    let c123 = ((a2 * a2 + a3 * a3 - d2) / (2.0 * a2 * a3)).clamp(-1.0, 1.0);
    Some((wrap_angle(c312.acos() + beta), c123.acos() - PI))
}

/// Unconstrained closed-form inverse kinematics (Eq. 3.38–3.46). θ1 = θ; θ2 and θ4 are wrapped
/// to (−π, π]; θ3 ∈ [−π, 0]. No joint limits are applied (see [`crate::constrained`]).
pub fn inverse(dh: &DhParameters, pose: &TaskPose, point: ControlPoint) -> Result<[f64; 4], IkError> {
    if let Some((field, value)) = pose.first_non_finite() {
        return Err(IkError::NonFinite { field, value });
    }
    let (r3, z3) = wrist_target(dh, pose, point);
    let Some((t2, t3)) = boom_stick_for_wrist(dh, r3, z3) else {
        return Err(IkError::Unreachable {
            d_m: (r3 - dh.a1_m).hypot(z3),
            min_m: (dh.a2_m - dh.a3_m).abs(),
            max_m: dh.a2_m + dh.a3_m,
        });
    };
    Ok([pose.theta, t2, t3, wrap_angle(PI + pose.phi - t2 - t3)])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dh() -> DhParameters {
        DhParameters { a1_m: 0.2159, a2_m: 1.2192, a3_m: 0.98298, a4_m: 0.4699 }
    }

    #[test]
    fn wrap_angle_range() {
        for &(a, w) in &[(0.0, 0.0), (PI, PI), (-PI, PI), (3.0 * PI, PI), (-2.5 * PI, -0.5 * PI), (7.0, 7.0 - 2.0 * PI)]
        {
            assert!((wrap_angle(a) - w).abs() < 1e-12, "{a} -> {} not {w}", wrap_angle(a));
        }
    }

    #[test]
    fn jacobian_inverse_is_inverse() {
        let j = jacobian(&dh(), &[0.3, 0.4, -1.2, -0.7], ControlPoint::Distal);
        let m = j.matrix() * j.inverse().unwrap();
        assert!((m - Matrix4::identity()).abs().max() < 1e-12, "{m}");
        // the thesis' ∂Θ/∂r column (Eq. 3.63): (1/d_d)(−a_c3, a_c23, −a_c2), d_d = −det
        let d_d = -j.block_determinant();
        let col = j.joint_velocity(&[0.0, 1.0, 0.0, 0.0]).unwrap();
        assert!((col[1] - (-j.ac3 / d_d)).abs() < 1e-12);
        assert!((col[2] - ((j.ac2 + j.ac3) / d_d)).abs() < 1e-12);
        assert!((col[3] - (-j.ac2 / d_d)).abs() < 1e-12);
    }

    #[test]
    fn singular_jacobian_has_no_inverse() {
        // stick straight (θ3 = 0) and the swing axis (r = 0)
        assert!(jacobian(&dh(), &[0.0, 0.3, 0.0, -1.0], ControlPoint::Proximal).inverse().is_none());
        let d = dh();
        let j = TaskJacobian { radius_m: 0.0, ..jacobian(&d, &[0.0, 0.3, -1.0, -1.0], ControlPoint::Proximal) };
        assert!(j.joint_velocity(&[1.0, 0.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn ik_rejects_non_finite_and_unreachable() {
        let d = dh();
        assert!(matches!(
            inverse(&d, &TaskPose::new(0.0, f64::NAN, 0.0, 0.0), ControlPoint::Proximal),
            Err(IkError::NonFinite { field: "r", .. })
        ));
        assert!(matches!(
            inverse(&d, &TaskPose::new(0.0, 5.0, 0.0, 0.0), ControlPoint::Proximal),
            Err(IkError::Unreachable { .. })
        ));
    }
}
