//! The identified model of Chapter 5: per arm joint the two gravity parameters and the four
//! direction-dependent friction coefficients of Eq. 5.3 (the parameter vectors Φ4, Φ3, Φ2 of
//! Eq. 5.15, 5.22, 5.29), serialisable as TOML so the planner can load what `henre identify
//! friction` wrote.
//!
//! ```toml
//! description = "concurrent LLS, hifi plant, seed 1"
//! [boom]                      # Φ2 (Eq. 5.29)
//! gravity_cos_kgm = 115.0     # m2 l2 cos γ2 + (m3 + m4) a2
//! gravity_sin_kgm = 3.9       # m2 l2 sin γ2
//! bv_extend_ns_m = 2500.0     # b_v⁺ (N·s/m)
//! bv_retract_ns_m = 3500.0    # b_v⁻
//! bq_extend_ns2_m2 = 15000.0  # b_q⁺ (N·s²/m²)
//! bq_retract_ns2_m2 = 20000.0 # b_q⁻
//! [stick]                     # Φ3 (Eq. 5.22): m3 l3 cos γ3 + m4 a3, m3 l3 sin γ3, …
//! # …
//! [bucket]                    # Φ4 (Eq. 5.15): m4 l4 cos γ4, m4 l4 sin γ4, …
//! # …
//! ```

use henre_machine::{GRAVITY_M_S2, Machine};
use serde::{Deserialize, Serialize};

use crate::ForceError;

/// The three arm joints whose gravity and friction Chapter 5 identifies (the swing has no
/// gravity load and is not part of the estimate).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmJoint {
    Boom,
    Stick,
    Bucket,
}

impl ArmJoint {
    /// Proximal to distal.
    pub const ALL: [ArmJoint; 3] = [ArmJoint::Boom, ArmJoint::Stick, ArmJoint::Bucket];
    /// The order of the sequential LLS (§5.1.2): bucket → stick → boom.
    pub const SEQUENTIAL_ORDER: [ArmJoint; 3] = [ArmJoint::Bucket, ArmJoint::Stick, ArmJoint::Boom];

    /// Index in arrays of three `[boom, stick, bucket]`.
    #[inline]
    pub const fn index(self) -> usize {
        match self {
            ArmJoint::Boom => 0,
            ArmJoint::Stick => 1,
            ArmJoint::Bucket => 2,
        }
    }

    /// Index in the project's arrays of four `[swing, boom, stick, bucket]` (thesis joint i − 1).
    #[inline]
    pub const fn actuator(self) -> usize {
        self.index() + 1
    }

    pub const fn name(self) -> &'static str {
        match self {
            ArmJoint::Boom => "boom",
            ArmJoint::Stick => "stick",
            ArmJoint::Bucket => "bucket",
        }
    }

    pub fn from_index(i: usize) -> Option<ArmJoint> {
        ArmJoint::ALL.get(i).copied()
    }
}

/// Cylinder friction of Eq. 5.3, F_f = b_v ẏ + b_q |ẏ| ẏ, with separate coefficients for
/// extending (ẏ > 0, "+") and retracting (ẏ < 0, "−"). No Coulomb term (§5.1.1: it is not
/// orthogonal enough to gravity). The force opposes the motion when the coefficients are ≥ 0.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct FrictionParams {
    /// b_v⁺ (N·s/m).
    pub bv_extend_ns_m: f64,
    /// b_v⁻ (N·s/m).
    pub bv_retract_ns_m: f64,
    /// b_q⁺ (N·s²/m²).
    pub bq_extend_ns2_m2: f64,
    /// b_q⁻ (N·s²/m²).
    pub bq_retract_ns2_m2: f64,
}

impl FrictionParams {
    /// Friction force at rod speed `rate_m_s` (N), positive when it resists extension.
    #[inline]
    pub fn force_n(&self, rate_m_s: f64) -> f64 {
        let q = rate_m_s.abs() * rate_m_s;
        if rate_m_s > 0.0 {
            self.bv_extend_ns_m * rate_m_s + self.bq_extend_ns2_m2 * q
        } else {
            self.bv_retract_ns_m * rate_m_s + self.bq_retract_ns2_m2 * q
        }
    }

    /// The same model with every coefficient multiplied by `factor`.
    pub fn scaled(&self, factor: f64) -> FrictionParams {
        FrictionParams {
            bv_extend_ns_m: self.bv_extend_ns_m * factor,
            bv_retract_ns_m: self.bv_retract_ns_m * factor,
            bq_extend_ns2_m2: self.bq_extend_ns2_m2 * factor,
            bq_retract_ns2_m2: self.bq_retract_ns2_m2 * factor,
        }
    }
}

/// Φ_i of one joint (Eq. 5.15, 5.22, 5.29): two gravity parameters and four friction
/// coefficients. The cosine parameter includes the distal masses times the link length
/// (stick: + m4 a3; boom: + (m3 + m4) a2).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointParams {
    /// m l cos γ [+ distal masses × a] (kg·m).
    pub gravity_cos_kgm: f64,
    /// m l sin γ (kg·m).
    pub gravity_sin_kgm: f64,
    /// b_v⁺ (N·s/m).
    pub bv_extend_ns_m: f64,
    /// b_v⁻ (N·s/m).
    pub bv_retract_ns_m: f64,
    /// b_q⁺ (N·s²/m²).
    pub bq_extend_ns2_m2: f64,
    /// b_q⁻ (N·s²/m²).
    pub bq_retract_ns2_m2: f64,
}

/// Names of the six entries of Φ_i in regressor order (Eq. 5.12).
pub const PARAM_NAMES: [&str; 6] = [
    "gravity_cos_kgm",
    "gravity_sin_kgm",
    "bv_extend_ns_m",
    "bv_retract_ns_m",
    "bq_extend_ns2_m2",
    "bq_retract_ns2_m2",
];

impl JointParams {
    /// Φ_i in regressor order `[cos, sin, b_v⁺, b_v⁻, b_q⁺, b_q⁻]`.
    pub const fn to_vector(&self) -> [f64; 6] {
        [
            self.gravity_cos_kgm,
            self.gravity_sin_kgm,
            self.bv_extend_ns_m,
            self.bv_retract_ns_m,
            self.bq_extend_ns2_m2,
            self.bq_retract_ns2_m2,
        ]
    }

    pub const fn from_vector(v: [f64; 6]) -> Self {
        Self {
            gravity_cos_kgm: v[0],
            gravity_sin_kgm: v[1],
            bv_extend_ns_m: v[2],
            bv_retract_ns_m: v[3],
            bq_extend_ns2_m2: v[4],
            bq_retract_ns2_m2: v[5],
        }
    }

    pub const fn friction(&self) -> FrictionParams {
        FrictionParams {
            bv_extend_ns_m: self.bv_extend_ns_m,
            bv_retract_ns_m: self.bv_retract_ns_m,
            bq_extend_ns2_m2: self.bq_extend_ns2_m2,
            bq_retract_ns2_m2: self.bq_retract_ns2_m2,
        }
    }

    /// This joint's own gravity torque term g (p_c cos ψ − p_s sin ψ) at the absolute link
    /// angle ψ (θ2, θ2 + θ3 or θ2 + θ3 + θ4) (N·m).
    #[inline]
    pub fn gravity_term_nm(&self, link_angle_rad: f64) -> f64 {
        let (s, c) = link_angle_rad.sin_cos();
        GRAVITY_M_S2 * (self.gravity_cos_kgm * c - self.gravity_sin_kgm * s)
    }
}

/// The whole Chapter 5 model: Φ2, Φ3, Φ4.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceParams {
    /// Where these values come from (method, data), free text.
    #[serde(default)]
    pub description: String,
    /// Φ2 (Eq. 5.29).
    pub boom: JointParams,
    /// Φ3 (Eq. 5.22).
    pub stick: JointParams,
    /// Φ4 (Eq. 5.15).
    pub bucket: JointParams,
}

/// Largest magnitude a parameter may have when loaded (anything beyond is a broken file).
const PARAM_LIMIT: f64 = 1.0e8;

impl ForceParams {
    pub fn joint(&self, j: ArmJoint) -> &JointParams {
        match j {
            ArmJoint::Boom => &self.boom,
            ArmJoint::Stick => &self.stick,
            ArmJoint::Bucket => &self.bucket,
        }
    }

    pub fn joint_mut(&mut self, j: ArmJoint) -> &mut JointParams {
        match j {
            ArmJoint::Boom => &mut self.boom,
            ArmJoint::Stick => &mut self.stick,
            ArmJoint::Bucket => &mut self.bucket,
        }
    }

    /// The true parameters of a machine file (its link masses and centroids, Appendix B) with
    /// the given friction per joint `[boom, stick, bucket]` — what an identification on a
    /// simulated plant should recover.
    pub fn from_machine(machine: &Machine, friction: [FrictionParams; 3]) -> Self {
        let g = machine.gravity_parameters();
        let j = |gr: [f64; 2], f: FrictionParams| JointParams {
            gravity_cos_kgm: gr[0],
            gravity_sin_kgm: gr[1],
            bv_extend_ns_m: f.bv_extend_ns_m,
            bv_retract_ns_m: f.bv_retract_ns_m,
            bq_extend_ns2_m2: f.bq_extend_ns2_m2,
            bq_retract_ns2_m2: f.bq_retract_ns2_m2,
        };
        Self {
            description: format!("machine file `{}` (true mass properties)", machine.name),
            boom: j(g.boom, friction[0]),
            stick: j(g.stick, friction[1]),
            bucket: j(g.bucket, friction[2]),
        }
    }

    /// Gravity torques Ĝ(Θ) = `[0, G2, G3, G4]` (N·m) of this model (Eq. B.43–B.46 with the
    /// lumped parameters): G4 = g(Φ4c c24 − Φ4s s24), G3 = G4 + g(Φ3c c23 − Φ3s s23),
    /// G2 = G3 + g(Φ2c c2 − Φ2s s2).
    #[inline]
    pub fn gravity_torques(&self, joints: &[f64; 4]) -> [f64; 4] {
        let t2 = joints[1];
        let t23 = t2 + joints[2];
        let t24 = t23 + joints[3];
        let g4 = self.bucket.gravity_term_nm(t24);
        let g3 = g4 + self.stick.gravity_term_nm(t23);
        let g2 = g3 + self.boom.gravity_term_nm(t2);
        [0.0, g2, g3, g4]
    }

    /// Friction force per actuator `[0, F_f2, F_f3, F_f4]` (N) at rod speeds `[·, ẏ2, ẏ3, ẏ4]`.
    #[inline]
    pub fn friction_forces(&self, actuator_rates: &[f64; 4]) -> [f64; 4] {
        [
            0.0,
            self.boom.friction().force_n(actuator_rates[1]),
            self.stick.friction().force_n(actuator_rates[2]),
            self.bucket.friction().force_n(actuator_rates[3]),
        ]
    }

    /// Every parameter finite and of a sane magnitude.
    pub fn validate(&self) -> Result<(), ForceError> {
        for j in ArmJoint::ALL {
            for (name, v) in PARAM_NAMES.iter().zip(self.joint(j).to_vector()) {
                if !(v.is_finite() && v.abs() <= PARAM_LIMIT) {
                    return Err(ForceError::InvalidParameter {
                        joint: j.name(),
                        field: name,
                        value: v,
                        limit: PARAM_LIMIT,
                    });
                }
            }
        }
        Ok(())
    }

    /// Parse TOML and validate.
    pub fn from_toml_str(text: &str) -> Result<Self, ForceError> {
        let p: ForceParams = toml::from_str(text).map_err(|e| ForceError::Parse(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// The TOML text of this model.
    pub fn to_toml_string(&self) -> Result<String, ForceError> {
        toml::to_string(self).map_err(|e| ForceError::Parse(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_is_direction_dependent_and_zero_at_rest() {
        let f = FrictionParams {
            bv_extend_ns_m: 1000.0,
            bv_retract_ns_m: 2000.0,
            bq_extend_ns2_m2: 1.0e4,
            bq_retract_ns2_m2: 3.0e4,
        };
        assert_eq!(f.force_n(0.0), 0.0);
        assert!((f.force_n(0.1) - (100.0 + 100.0)).abs() < 1e-9);
        assert!((f.force_n(-0.1) - (-200.0 - 300.0)).abs() < 1e-9);
    }

    #[test]
    fn machine_truth_gravity_matches_the_machine_gravity_torques() {
        let m = Machine::jd47();
        let p = ForceParams::from_machine(&m, [FrictionParams::default(); 3]);
        for q in [[0.0, 0.6, -1.2, -0.9], [0.3, 0.1, -0.5, -1.8], [0.0, 1.0, -2.0, 0.2]] {
            let a = p.gravity_torques(&q);
            let b = m.gravity_torques(&q);
            for i in 1..4 {
                assert!((a[i] - b[i]).abs() < 1e-9 * (1.0 + b[i].abs()), "{i}: {a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn toml_round_trip_and_validation_names_the_field() {
        let m = Machine::jd47();
        let mut p = ForceParams::from_machine(
            &m,
            [FrictionParams {
                bv_extend_ns_m: 2500.0,
                bv_retract_ns_m: 3500.0,
                bq_extend_ns2_m2: 1.5e4,
                bq_retract_ns2_m2: 2e4,
            }; 3],
        );
        let text = p.to_toml_string().unwrap();
        assert_eq!(ForceParams::from_toml_str(&text).unwrap(), p);
        p.stick.bq_retract_ns2_m2 = f64::INFINITY;
        let err = p.validate().unwrap_err().to_string();
        assert!(err.contains("stick") && err.contains("bq_retract_ns2_m2"), "{err}");
        let err = ForceParams::from_toml_str("[boom]\ngravity_cos_kgm = 1.0\nwrong = 2.0\n").unwrap_err().to_string();
        assert!(err.contains("wrong") || err.contains("unknown"), "{err}");
    }
}
