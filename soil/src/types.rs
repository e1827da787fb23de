//! The soil's plain input and output samples: the bucket tip state in cylindrical task space
//! and the wrench the soil and the buried objects put on the bucket at its tip.

use serde::{Deserialize, Serialize};

/// The bucket tip in cylindrical task space (thesis §3.2, distal point P04).
///
/// Arrays follow the project convention `[θ, r, z, φ]`: swing angle θ (rad), radius r (m) and
/// height z (m) of the tip (z = 0 at the boom pin), absolute bucket angle φ = θ2 + θ3 + θ4 − π
/// (rad, Eq. 3.9: the direction of the chord from the tip to the wrist P03, any branch).
/// The rates are the task velocity of `henre-machine` (first row of Eq. 3.31): the swing entry
/// is the tangential speed v_θ = r·θ̇1 (m/s), not θ̇1.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TipKinematics {
    /// `[θ, r, z, φ]` (rad, m, m, rad).
    pub pose: [f64; 4],
    /// `[v_θ = r·θ̇, ṙ, ż, φ̇]` (m/s, m/s, m/s, rad/s).
    pub rate: [f64; 4],
}

impl TipKinematics {
    /// A tip state from its pose and rates.
    pub const fn new(pose: [f64; 4], rate: [f64; 4]) -> Self {
        Self { pose, rate }
    }

    /// Every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.pose.iter().chain(self.rate.iter()).all(|v| v.is_finite())
    }
}

/// A planar wrench on the bucket, applied at the tip.
///
/// Power delivered to the bucket is `f_swing·v_θ + f_r·ṙ + f_z·ż + τ_φ·φ̇`; positive τ_φ turns
/// the bucket towards larger φ. `as_array()` is the task force `[F_θ, F_r, F_z, τ_φ]` dual to
/// the task velocity of the distal cylindrical Jacobian (SPEC §2, `J_dcyl`, whose first row is
/// the tangential speed r·θ̇1), so joint torques are τ = Jᵀ·F
/// (`henre_machine::TaskJacobian::joint_torques`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force along the swing direction at the tip (N), positive towards +θ.
    pub f_swing_n: f64,
    /// Radial force (N).
    pub f_r_n: f64,
    /// Vertical force (N).
    pub f_z_n: f64,
    /// Torque about the tip on the bucket angle (N·m).
    pub tau_phi_nm: f64,
}

impl Wrench {
    /// The zero wrench.
    pub const ZERO: Wrench = Wrench { f_swing_n: 0.0, f_r_n: 0.0, f_z_n: 0.0, tau_phi_nm: 0.0 };

    /// `[f_swing, f_r, f_z, τ_φ]`, matching the rows of `J_dcyl`.
    pub const fn as_array(&self) -> [f64; 4] {
        [self.f_swing_n, self.f_r_n, self.f_z_n, self.tau_phi_nm]
    }

    /// Magnitude of the force in the swing plane, √(f_r² + f_z²) (N) — the "bucket force" of
    /// the study metrics (SPEC §7.1).
    pub fn planar_force_n(&self) -> f64 {
        self.f_r_n.hypot(self.f_z_n)
    }

    /// Power this wrench delivers to the bucket moving with `tip` (W).
    pub fn power_w(&self, tip: &TipKinematics) -> f64 {
        self.f_swing_n * tip.rate[0]
            + self.f_r_n * tip.rate[1]
            + self.f_z_n * tip.rate[2]
            + self.tau_phi_nm * tip.rate[3]
    }
}

impl core::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, o: Wrench) -> Wrench {
        Wrench {
            f_swing_n: self.f_swing_n + o.f_swing_n,
            f_r_n: self.f_r_n + o.f_r_n,
            f_z_n: self.f_z_n + o.f_z_n,
            tau_phi_nm: self.tau_phi_nm + o.tau_phi_nm,
        }
    }
}

/// What one soil step returns: the wrench on the bucket, split into soil and object parts, and
/// the contact state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SoilWrench {
    /// DiMaio soil part (damping + stiffness, Eq. 6.3–6.6).
    pub soil: Wrench,
    /// Buried-object contact part (tip and heel).
    pub object: Wrench,
    /// The tip is in the soil (a cutting pass is active).
    pub in_soil: bool,
    /// Bit i set: the bucket touches buried object i.
    pub object_contact_mask: u32,
    /// A shear-off reset (Eq. 6.7) happened this step.
    pub sheared: bool,
    /// Depth d_p of the tip below the surface it is cutting (m); 0 out of the soil.
    pub depth_m: f64,
    /// Cutting area S_p (m²).
    pub cutting_area_m2: f64,
    /// Accumulation factor λ used this step (Eq. 6.10); 1 out of the soil.
    pub lambda: f64,
    /// False when the input (tip state or step) was not finite/positive: all forces are zero
    /// and the state was left as it was.
    pub valid_input: bool,
}

impl SoilWrench {
    /// Soil plus object wrench: what acts on the bucket.
    pub fn total(&self) -> Wrench {
        self.soil + self.object
    }

    /// The bucket touches any buried object.
    pub fn object_contact(&self) -> bool {
        self.object_contact_mask != 0
    }
}
