//! The identification equations of §5.1.2 as linear regressions W Φ = B (Eq. 5.8–5.35).
//!
//! During an identification run one joint moves at constant speed (Θ̈ = 0, and the Coriolis and
//! centrifugal terms of that joint vanish when the others are still), the bucket is in free
//! air (τ_e = 0), so Eq. 5.4 reduces to G_i = J_i (F_hydr,i − F_f,i) (Eq. 5.6–5.7) with
//! J_i = ∂y_i/∂θ_i. Moving the friction to the right, in joint-torque units (N·m):
//!
//! ```text
//! J_i F_hydr,i = g c_i Φ_i,c − g s_i Φ_i,s + J_i ẏ⁺ b_v⁺ + J_i ẏ⁻ b_v⁻ + J_i|ẏ⁺|ẏ⁺ b_q⁺ + J_i|ẏ⁻|ẏ⁻ b_q⁻
//!                 + (gravity of the distal links)
//! ```
//!
//! with c_i, s_i the cosine and sine of the absolute link angle (boom θ2, stick θ2 + θ3,
//! bucket θ2 + θ3 + θ4; Eq. 5.13–5.14, 5.20–5.21, 5.27–5.28), ẏ⁺ = max(ẏ, 0), ẏ⁻ = min(ẏ, 0)
//! (Eq. 5.10–5.11). The distal gravity is what the sequential LLS subtracts from B
//! (Eq. 5.25, 5.32) and what the concurrent LLS keeps as extra columns (Eq. 5.33).

use henre_machine::{GRAVITY_M_S2, Machine};

use crate::params::ArmJoint;

/// Number of parameters per joint (Φ_i of Eq. 5.15).
pub const PARAMS_PER_JOINT: usize = 6;

/// One sample of an identification run: the moving joint (which equation it belongs to) and
/// what the sensors give at that instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentSample {
    /// The joint that moves at constant speed in this sample: the row belongs to its equation.
    pub joint: ArmJoint,
    /// Joint angles Θ (rad) `[θ1, θ2, θ3, θ4]`.
    pub joints: [f64; 4],
    /// Rod speeds `[θ̇1, ẏ2, ẏ3, ẏ4]` (rad/s, m/s).
    pub actuator_rates: [f64; 4],
    /// F_hydr = A_c P_c − A_r P_r per actuator (N; swing entry unused).
    pub hydraulic_force_n: [f64; 4],
    /// J = ∂y/∂θ per actuator `[1, ∂y2/∂θ2, ∂y3/∂θ3, ∂y4/∂θ4]` (m/rad).
    pub actuator_jacobian: [f64; 4],
}

impl IdentSample {
    /// A sample with the Jacobian taken from the machine at `joints`.
    pub fn new(
        machine: &Machine,
        joint: ArmJoint,
        joints: [f64; 4],
        actuator_rates: [f64; 4],
        hydraulic_force_n: [f64; 4],
    ) -> Self {
        Self { joint, joints, actuator_rates, hydraulic_force_n, actuator_jacobian: machine.actuator_jacobian(&joints) }
    }

    /// J_i F_hydr,i of the moving joint (N·m): B of Eq. 5.18 before any subtraction.
    #[inline]
    pub fn hydraulic_torque_nm(&self) -> f64 {
        let a = self.joint.actuator();
        self.actuator_jacobian[a] * self.hydraulic_force_n[a]
    }

    /// Every entry finite and the Jacobian of the moving joint non-zero.
    pub fn is_usable(&self) -> bool {
        let a = self.joint.actuator();
        self.joints
            .iter()
            .chain(&self.actuator_rates)
            .chain(&self.hydraulic_force_n)
            .chain(&self.actuator_jacobian)
            .all(|v| v.is_finite())
            && self.actuator_jacobian[a].abs() > 1e-9
    }
}

/// Absolute angle of a link from the horizontal: θ2, θ2 + θ3, θ2 + θ3 + θ4.
#[inline]
pub fn link_angle(joint: ArmJoint, joints: &[f64; 4]) -> f64 {
    match joint {
        ArmJoint::Boom => joints[1],
        ArmJoint::Stick => joints[1] + joints[2],
        ArmJoint::Bucket => joints[1] + joints[2] + joints[3],
    }
}

/// The gravity columns of a link, `[g cos ψ, −g sin ψ]` (m/s²).
#[inline]
pub fn gravity_columns(link: ArmJoint, joints: &[f64; 4]) -> [f64; 2] {
    let (s, c) = link_angle(link, joints).sin_cos();
    [GRAVITY_M_S2 * c, -GRAVITY_M_S2 * s]
}

/// The friction columns `[J ẏ⁺, J ẏ⁻, J|ẏ⁺|ẏ⁺, J|ẏ⁻|ẏ⁻]` (Eq. 5.10–5.12).
#[inline]
pub fn friction_columns(jacobian: f64, rate: f64) -> [f64; 4] {
    let (p, n) = if rate > 0.0 { (rate, 0.0) } else { (0.0, rate) };
    [jacobian * p, jacobian * n, jacobian * p.abs() * p, jacobian * n.abs() * n]
}

/// W_i row of the moving joint's own parameters (Eq. 5.12, 5.19, 5.26).
#[inline]
pub fn own_row(sample: &IdentSample) -> [f64; PARAMS_PER_JOINT] {
    let a = sample.joint.actuator();
    let g = gravity_columns(sample.joint, &sample.joints);
    let f = friction_columns(sample.actuator_jacobian[a], sample.actuator_rates[a]);
    [g[0], g[1], f[0], f[1], f[2], f[3]]
}

/// Links distal to `joint` whose gravity enters its equation (stick: bucket; boom: stick, bucket).
pub fn distal_links(joint: ArmJoint) -> &'static [ArmJoint] {
    match joint {
        ArmJoint::Bucket => &[],
        ArmJoint::Stick => &[ArmJoint::Bucket],
        ArmJoint::Boom => &[ArmJoint::Stick, ArmJoint::Bucket],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{ForceParams, FrictionParams};

    #[test]
    fn rows_reproduce_the_model_torque() {
        // With Φ from the machine truth, own_row·Φ_i + distal gravity = G_i + J F_f.
        let m = Machine::jd47();
        let fr =
            FrictionParams { bv_extend_ns_m: 2e3, bv_retract_ns_m: 3e3, bq_extend_ns2_m2: 1e4, bq_retract_ns2_m2: 2e4 };
        let p = ForceParams::from_machine(&m, [fr; 3]);
        let q = [0.1, 0.7, -1.3, -1.1];
        for joint in ArmJoint::ALL {
            for rate in [-0.07, 0.04] {
                let mut rates = [0.0; 4];
                rates[joint.actuator()] = rate;
                let s = IdentSample::new(&m, joint, q, rates, [0.0; 4]);
                let row = own_row(&s);
                let phi = p.joint(joint).to_vector();
                let mut lhs: f64 = row.iter().zip(phi).map(|(w, f)| w * f).sum();
                for &d in distal_links(joint) {
                    lhs += p.joint(d).gravity_term_nm(link_angle(d, &q));
                }
                let a = joint.actuator();
                let rhs = m.gravity_torques(&q)[a] + s.actuator_jacobian[a] * fr.force_n(rate);
                assert!((lhs - rhs).abs() < 1e-9 * (1.0 + rhs.abs()), "{joint:?} {rate}: {lhs} vs {rhs}");
            }
        }
    }
}
