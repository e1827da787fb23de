//! Link inertial parameters and the gravity terms of the rigid-body model (Appendix B,
//! Eq. B.43–B.46; SPEC §8), and the lumped gravity parameters identified in Chapter 5
//! (Eq. 5.12–5.32, Table 5.2).

use crate::kinematics::DhParameters;

/// Standard gravity (m/s²).
pub const GRAVITY_M_S2: f64 = 9.80665;

/// Mass properties of one link, `[swing, boom, stick, bucket]` in [`crate::Machine::links`].
///
/// For the boom, stick and bucket the centroid is at distance `centroid_l_m` from the link's
/// proximal joint, at angle `centroid_gamma_rad` from the link line (γ > 0 rotates towards +z
/// when the link points along +r; PE uses sin(θ_2i + γ_i)); the inertia is about the centroid,
/// axis normal to the r–z plane. For the swing casting the inertia is about the swing axis and
/// l, γ are unused (0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkInertia {
    pub mass_kg: f64,
    pub centroid_l_m: f64,
    pub centroid_gamma_rad: f64,
    pub inertia_kgm2: f64,
}

/// The six gravity parameters of Table 5.2 (kg·m): per joint the cosine and sine parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravityParameters {
    /// m4 l4 cos γ4, m4 l4 sin γ4
    pub bucket: [f64; 2],
    /// m3 l3 cos γ3 + m4 a3, m3 l3 sin γ3
    pub stick: [f64; 2],
    /// m2 l2 cos γ2 + (m3 + m4) a2, m2 l2 sin γ2
    pub boom: [f64; 2],
}

pub(crate) fn gravity_parameters(dh: &DhParameters, links: &[LinkInertia; 4]) -> GravityParameters {
    let ml = |l: &LinkInertia| {
        let (s, c) = l.centroid_gamma_rad.sin_cos();
        (l.mass_kg * l.centroid_l_m * c, l.mass_kg * l.centroid_l_m * s)
    };
    let (b4c, b4s) = ml(&links[3]);
    let (b3c, b3s) = ml(&links[2]);
    let (b2c, b2s) = ml(&links[1]);
    GravityParameters {
        bucket: [b4c, b4s],
        stick: [b3c + links[3].mass_kg * dh.a3_m, b3s],
        boom: [b2c + (links[2].mass_kg + links[3].mass_kg) * dh.a2_m, b2s],
    }
}

/// Gravity torques G(Θ) = ∂PE/∂Θ (Eq. B.43–B.46) (N·m): the joint torque that holds the arm.
pub(crate) fn gravity_torques(dh: &DhParameters, links: &[LinkInertia; 4], joints: &[f64; 4]) -> [f64; 4] {
    let g = GRAVITY_M_S2;
    let [_, t2, t3, t4] = *joints;
    let (m2, m3, m4) = (links[1].mass_kg, links[2].mass_kg, links[3].mass_kg);
    let c2g2 = (t2 + links[1].centroid_gamma_rad).cos();
    let c2g3 = (t2 + t3 + links[2].centroid_gamma_rad).cos();
    let c2g4 = (t2 + t3 + t4 + links[3].centroid_gamma_rad).cos();
    let ac2 = dh.a2_m * t2.cos();
    let ac3 = dh.a3_m * (t2 + t3).cos();
    let (l2, l3, l4) = (links[1].centroid_l_m, links[2].centroid_l_m, links[3].centroid_l_m);
    let g4 = m4 * g * l4 * c2g4;
    let g3 = m3 * g * l3 * c2g3 + m4 * g * (ac3 + l4 * c2g4);
    let g2 = m2 * g * l2 * c2g2 + m3 * g * (ac2 + l3 * c2g3) + m4 * g * (ac2 + ac3 + l4 * c2g4);
    [0.0, g2, g3, g4]
}
