//! The environment interface of the plant: whatever touches the bucket (soil, buried objects,
//! a wall in a test) is an [`Environment`] that turns the bucket-tip state into a wrench on the
//! bucket. Both plant levels accept it; the soil crate's model is connected through it.
//!
//! Conventions (as the soil crate's `TipKinematics`/`Wrench` and `henre-machine`'s task
//! velocity): cylindrical task space of the distal point P04 (SPEC §2): pose `[θ, r, z, φ]`,
//! φ = θ2 + θ3 + θ4 − π (Eq. 3.9); rates `[v_θ = r θ̇1, ṙ, ż, φ̇]` (the swing entry is the
//! tangential speed in m/s, the first row of Eq. 3.31). The wrench is
//! the force/torque of the environment **on** the bucket at the tip; the plant maps it to joint
//! torques with the distal Jacobian, τ = J_dcylᵀ [f_swing, f_r, f_z, τ_φ] (first row of J_dcyl
//! is the tangential speed r θ̇1). `PlantTruth::bucket_force` reports the opposite (the force of
//! the bucket on the environment).

use henre_shared_types::PlantTruth;

/// State of the bucket tip (distal point) in cylindrical task space.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TipState {
    /// `[θ (rad), r (m), z (m), φ (rad)]`.
    pub pose: [f64; 4],
    /// `[v_θ = r θ̇1 (m/s), ṙ (m/s), ż (m/s), φ̇ (rad/s)]`.
    pub rate: [f64; 4],
}

/// Wrench of the environment on the bucket, applied at the tip.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BucketWrench {
    /// Tangential (swing-direction) force at the tip (N), positive towards +θ.
    pub f_swing_n: f64,
    /// Radial force F_r (N).
    pub f_r_n: f64,
    /// Vertical force F_z (N).
    pub f_z_n: f64,
    /// Torque τ_φ on the bucket angle (N·m).
    pub tau_phi_nm: f64,
}

impl BucketWrench {
    pub const ZERO: BucketWrench = BucketWrench { f_swing_n: 0.0, f_r_n: 0.0, f_z_n: 0.0, tau_phi_nm: 0.0 };

    /// `[f_swing, f_r, f_z, τ_φ]`, matching the rows of J_dcyl.
    pub const fn as_array(&self) -> [f64; 4] {
        [self.f_swing_n, self.f_r_n, self.f_z_n, self.tau_phi_nm]
    }

    pub fn is_finite(&self) -> bool {
        self.as_array().iter().all(|v| v.is_finite())
    }
}

/// Anything that pushes on the bucket.
pub trait Environment {
    /// The wrench on the bucket for this tip state. Called once per integration step of the
    /// plant with that step's length: once per 1 ms tick by the reduced (kinematic) structure,
    /// once per sub-step when `oil_compliance` is on. A non-finite wrench is treated as zero and
    /// counted as a fault by the plant.
    fn wrench(&mut self, tip: &TipState, dt_s: f64) -> BucketWrench;

    /// Whether the environment can produce a non-zero wrench at all; `false` lets the plant
    /// skip the tip kinematics. Default `true`.
    fn is_active(&self) -> bool {
        true
    }

    /// Fills the environment's part of the ground truth (object force, soil volumes, contact
    /// flags). Default: leaves them as they are (zero).
    fn fill_truth(&self, _truth: &mut PlantTruth) {}
}

/// Free air: no wrench.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoEnvironment;

impl Environment for NoEnvironment {
    fn wrench(&mut self, _tip: &TipState, _dt_s: f64) -> BucketWrench {
        BucketWrench::ZERO
    }
    fn is_active(&self) -> bool {
        false
    }
}

/// A test environment: a stiff, damped vertical wall at radius `r_wall_m` (pushes the tip back
/// when r exceeds it) and/or a floor at height `z_floor_m` (pushes up when z is below it). The
/// contact force only pushes (never pulls). The default stiffness is the thesis's measured
/// stiffness of the backhoe against a concrete floor (120 000 N/m, §6.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffWall {
    pub r_wall_m: Option<f64>,
    pub z_floor_m: Option<f64>,
    pub stiffness_n_m: f64,
    pub damping_ns_m: f64,
    /// Largest force seen (N), for tests.
    pub peak_force_n: f64,
    in_contact: bool,
}

impl StiffWall {
    pub fn wall(r_wall_m: f64) -> Self {
        Self {
            r_wall_m: Some(r_wall_m),
            z_floor_m: None,
            stiffness_n_m: 1.2e5,
            damping_ns_m: 2.0e3,
            peak_force_n: 0.0,
            in_contact: false,
        }
    }

    pub fn floor(z_floor_m: f64) -> Self {
        Self { r_wall_m: None, z_floor_m: Some(z_floor_m), ..Self::wall(0.0) }
    }

    fn push(penetration: f64, rate_in: f64, k: f64, b: f64) -> f64 {
        if penetration <= 0.0 {
            return 0.0;
        }
        (k * penetration + b * rate_in).max(0.0)
    }
}

impl Environment for StiffWall {
    fn wrench(&mut self, tip: &TipState, _dt_s: f64) -> BucketWrench {
        let mut w = BucketWrench::ZERO;
        if let Some(rw) = self.r_wall_m {
            w.f_r_n = -Self::push(tip.pose[1] - rw, tip.rate[1], self.stiffness_n_m, self.damping_ns_m);
        }
        if let Some(zf) = self.z_floor_m {
            w.f_z_n = Self::push(zf - tip.pose[2], -tip.rate[2], self.stiffness_n_m, self.damping_ns_m);
        }
        let f = w.f_r_n.hypot(w.f_z_n);
        self.in_contact = f > 0.0;
        self.peak_force_n = self.peak_force_n.max(f);
        w
    }

    fn fill_truth(&self, truth: &mut PlantTruth) {
        truth.object_contact = u32::from(self.in_contact);
        truth.object_force_n = truth.bucket_force[0].hypot(truth.bucket_force[1]);
    }
}

/// The soil crate's model (DiMaio soil, trench, bucket fill, buried objects) as the plant's
/// environment: the soil and object wrench act on the bucket; the truth gets the object force,
/// the volumes and the contact flags.
impl Environment for henre_soil::Soil {
    fn wrench(&mut self, tip: &TipState, dt_s: f64) -> BucketWrench {
        let w = self.step(&henre_soil::TipKinematics::new(tip.pose, tip.rate), dt_s).total();
        BucketWrench { f_swing_n: w.f_swing_n, f_r_n: w.f_r_n, f_z_n: w.f_z_n, tau_phi_nm: w.tau_phi_nm }
    }

    fn fill_truth(&self, truth: &mut PlantTruth) {
        let last = self.last();
        truth.object_force_n = last.object.planar_force_n();
        truth.bucket_volume_m3 = self.bucket_m3();
        truth.removed_volume_m3 = self.removed_m3();
        truth.pile_volume_m3 = self.pile_m3();
        truth.soil_contact = u32::from(last.in_soil);
        truth.object_contact = u32::from(last.object_contact());
        if let Some(ground_z) = self.ground_under_last_tip_m() {
            truth.ground_known = 1;
            truth.ground_z_under_tip_m = ground_z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_pushes_back_only_when_penetrated() {
        let mut w = StiffWall::wall(2.0);
        let mut tip = TipState { pose: [0.0, 1.9, 0.0, 0.0], rate: [0.0; 4] };
        assert_eq!(w.wrench(&tip, 1e-3), BucketWrench::ZERO);
        tip.pose[1] = 2.01;
        let f = w.wrench(&tip, 1e-3);
        assert!((f.f_r_n + 1200.0).abs() < 1e-9, "{f:?}");
        // moving out fast: damping may cancel the spring but never pulls
        tip.rate[1] = -10.0;
        assert_eq!(w.wrench(&tip, 1e-3).f_r_n, 0.0);
        let mut fl = StiffWall::floor(0.0);
        let f = fl.wrench(&TipState { pose: [0.0, 1.5, -0.01, 0.0], rate: [0.0; 4] }, 1e-3);
        assert!(f.f_z_n > 0.0 && f.f_r_n == 0.0);
    }
}
