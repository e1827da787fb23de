//! [`PlannerConfig`]: every tunable of the planner core, TOML via serde with
//! `deny_unknown_fields`, then [`PlannerConfig::validate`] naming the field and the allowed range.
//!
//! Defaults: the weighted gradient constrained IK of §3.2.4 (Eq. 3.47, W_r = W_z = 1 m⁻²,
//! W_φ = 0.01 rad⁻², 8 iterations per cycle, warm-started from the better of the closed form and
//! the previous cycle), cylinder position mode (Eq. 4.49 in the supervisor), a synchronisation
//! speed of 5 cm/s (the catch-up of the commanded pose after engagement), and a virtual-coupling
//! stiffness k_h (Eq. 7.2) of 80 kN/m — with the thesis's velocity scale 25 and force scale
//! 10 000 that is 80e3 · 25 / 10 000 = 200 N/m at the handle, a PHANToM Omni's comfortable
//! stiffness. The numbers the thesis does not give are estimates, documented per field.

use henre_force::{EstimatorConfig, ForceParams};
use henre_machine::GradientIkConfig;
use serde::{Deserialize, Serialize};

use crate::fixtures::FixtureConfig;
use crate::shaping::ShapingConfig;

/// Which constrained inverse kinematics runs in the loop (§3.2.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum IkMethod {
    /// Closed form (graphical, Fig. 3.4–3.5): nearest point of the workspace, position before φ.
    ClosedForm,
    /// Weighted optimisation (Eq. 3.47–3.65) at a fixed iteration budget, warm-started.
    #[default]
    Gradient,
}

/// How the cylinder command is to be followed by the supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CylinderLaw {
    /// `CylinderMode::Position`: v_dc = v_d + K_p (y_d − y) (Eq. 4.49).
    #[default]
    Position,
    /// `CylinderMode::Rate`: v_dc = v_d (K_p = 0); the operator closes the position loop.
    Rate,
}

/// What the virtual coupling F_h = −k_h (x_h − x_b) (Eq. 7.2) pulls the handle towards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CouplingTarget {
    /// The measured bucket pose x_m (§7.1: the spring "couples the motion of the haptic display
    /// to the motion of the bucket"): workspace limits, flow limits, stall and impedance shaping
    /// are all felt. Reported as `HapticFeedback::bucket_pose`.
    #[default]
    Measured,
    /// The achievable pose of the constrained IK this cycle: only the workspace (and fixtures)
    /// are felt, as a pure geometric virtual fixture (Fig. 7.15); the machine's lag is not.
    Achievable,
}

/// Which power the planner's energy observer takes for the environment port (§7.5). Both are
/// expressed per cylinder (boom, stick, bucket; the swing is not observed), so β2 acts as a rod
/// speed reduction −β2 f per cylinder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PassivityPort {
    /// Cylinder power (Eq. 7.29, V_scyl): ẏ · (F_hydr − Ĝ/J − credit · F̂_f), friction credited
    /// only where it opposes the motion (`henre_haptic::passivity::EnvironmentPort::cylinder`).
    #[default]
    Cylinder,
    /// End-effector power (Eq. 7.30, V_se): v_e · F̂_e = Θ̇ · τ̂_e, taken per cylinder as
    /// ẏ · τ̂_e / J (the estimator's exogenous part, its own friction model subtracted).
    EndEffector,
}

/// The environment-port passivity controller of the planner (§7.5): an energy observer on the
/// scaled two-port (human port from the handle velocity and the coupling force the planner
/// sent; environment port per [`PassivityPort`]) and the adaptive damping β2, applied as a
/// reduction of the cylinder velocity command. The controller acts only while the command sets
/// both `haptic_flags::PASSIVITY` and `haptic_flags::FORCE_FEEDFORWARD`; the observer runs in
/// every position-mode cycle. β1 stays the haptic side's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvPassivityConfig {
    pub port: PassivityPort,
    /// V_s(0) (J). Range [0, 1e4].
    pub initial_energy_j: f64,
    /// Largest β2 (m/(N·s)). Range [0, 1].
    pub beta2_max: f64,
    /// Below this |f| (N) the environment port cannot dissipate. Range [0, 1e4].
    pub min_force_n: f64,
    /// Share of the friction estimate credited by the cylinder port. Range [0, 1]; default 0
    /// (conservative: all friction counted as power into the environment).
    pub friction_credit: f64,
    /// α: the share of a deficit the haptic side dissipates with β1 (its own
    /// `passivity.human_share`); the planner applies β2 for the rest, 1 − α, and books the α
    /// part as dissipated by the handle. Range [0, 1]; default 0.5, the haptic side's default:
    /// one α for both sides (a test checks the two defaults agree).
    pub human_share: f64,
}

impl Default for EnvPassivityConfig {
    fn default() -> Self {
        Self {
            port: PassivityPort::Cylinder,
            initial_energy_j: 0.0,
            beta2_max: 1e-3,
            min_force_n: 1.0,
            friction_credit: 0.0,
            human_share: 0.5,
        }
    }
}

impl EnvPassivityConfig {
    /// The observer's settings: (1 − α) of a deficit at the environment port; the α part is
    /// booked as the haptic side's β1 (computed, never applied here).
    pub fn observer_config(&self) -> henre_haptic::passivity::PassivityConfig {
        henre_haptic::passivity::PassivityConfig {
            enabled: false,
            initial_energy_j: self.initial_energy_j,
            human_share: self.human_share,
            beta1_max: if self.human_share > 0.0 { 1e7 } else { 0.0 },
            beta2_max: self.beta2_max,
            min_velocity_m_s: 1e-4,
            min_force_n: self.min_force_n,
            human_port_applied: false,
            environment_port_applied: true,
        }
    }
}

/// Weights and budget of the gradient IK (Eq. 3.47).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GradientConfig {
    /// W_r (1/m²). Range (0, 1e6].
    pub w_r: f64,
    /// W_z (1/m²). Range (0, 1e6].
    pub w_z: f64,
    /// W_φ (1/rad²). Range (0, 1e6].
    pub w_phi: f64,
    /// Descent iterations per cycle. Range [1, 100].
    pub iterations: u32,
    /// Warm start from the better of the closed form and the previous cycle (the thesis's
    /// scheme); false: from the previous cycle only.
    pub warm_start_closed_form: bool,
}

impl Default for GradientConfig {
    fn default() -> Self {
        let d = GradientIkConfig::default();
        Self {
            w_r: d.w_r,
            w_z: d.w_z,
            w_phi: d.w_phi,
            iterations: d.iterations,
            warm_start_closed_form: d.warm_start_closed_form,
        }
    }
}

impl GradientConfig {
    pub fn to_machine(&self) -> GradientIkConfig {
        GradientIkConfig {
            w_r: self.w_r,
            w_z: self.w_z,
            w_phi: self.w_phi,
            iterations: self.iterations,
            warm_start_closed_form: self.warm_start_closed_form,
        }
    }
}

/// Every tunable of the planner core.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Control period (s). Default 1 ms. Range [1e-4, 0.01].
    pub period_s: f64,
    pub ik: IkMethod,
    pub gradient: GradientConfig,
    pub cylinder_law: CylinderLaw,
    /// Largest catch-up speed of the commanded pose towards the handle after engagement
    /// `[θ (rad/s), r (m/s), z (m/s), φ (rad/s)]` (bumpless synchronisation). Estimate: 0.1 rad/s,
    /// 5 cm/s, 5 cm/s, 0.2 rad/s — slow enough that the position law never sees a step.
    /// Ranges (0, 10].
    pub sync_speed: [f64; 4],
    /// What the coupling pulls towards (and what `bucket_pose` reports).
    pub coupling_target: CouplingTarget,
    /// Virtual-coupling stiffness k_h of Eq. 7.2 `[tangential (N/m), r (N/m), z (N/m), φ (N·m/rad)]`.
    /// Ranges [0, 1e7].
    pub coupling_stiffness: [f64; 4],
    /// Largest |v_h| accepted `[θ (rad/s), r, z (m/s), φ (rad/s)]`: a faster command is invalid
    /// (Hold + fault). Ranges (0, 100].
    pub max_task_speed: [f64; 4],
    /// |v_d| per actuator is saturated here `[swing (rad/s), boom, stick, bucket (m/s)]`; keep it
    /// ≤ the supervisor's `max_speed` (which rejects faster commands). Ranges (0, 10].
    pub max_actuator_speed: [f64; 4],
    /// Saturation of the coupling force at the device's force limit (Eq. 7.2): the magnitude of
    /// `[F_θ, F_r, F_z]` is limited to this, keeping its direction (N, task space). Default
    /// 33 kN = the Omni's 3.3 N peak × the force scale 10 000. Range (0, 1e7].
    pub coupling_force_limit_n: f64,
    /// The same for τ_φ (N·m). Default 3.3 kN·m (the Omni displays no roll torque; the haptic
    /// side may drop it). Range (0, 1e7].
    pub coupling_torque_limit_nm: f64,
    /// Gain of the direct force feed-forward term (Eq. 7.5/7.8) added to the coupling force when
    /// the command sets `haptic_flags::FORCE_FEEDFORWARD`: F_ff = −gain · F̂_e (the reaction of
    /// the bucket force, in task space, before the device's force scale). Range [0, 1].
    pub feedforward_gain: f64,
    /// Impedance shaping (Eq. 7.9–7.11).
    pub shaping: ShapingConfig,
    /// Virtual fixtures (§7.4).
    pub fixtures: FixtureConfig,
    /// Environment-port passivity (§7.5, β2).
    pub passivity: EnvPassivityConfig,
    /// The pressure-based bucket force estimate (Eq. 5.36–5.38).
    pub estimator: EstimatorConfig,
    /// Identified gravity and friction parameters (Eq. 5.3, `henre identify` writes them);
    /// absent = the machine file's true mass properties and no friction.
    pub force_params: Option<ForceParams>,
    /// Time constant of the first-order filter on the differentiated rod positions that gives
    /// the estimator its rod speeds ẏ (s). Range [0, 1] (0 = raw difference).
    pub rate_filter_s: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            period_s: 1e-3,
            ik: IkMethod::Gradient,
            gradient: GradientConfig::default(),
            cylinder_law: CylinderLaw::Position,
            sync_speed: [0.1, 0.05, 0.05, 0.2],
            coupling_target: CouplingTarget::Measured,
            coupling_stiffness: [80e3, 80e3, 80e3, 2e3],
            max_task_speed: [2.0, 2.0, 2.0, 4.0],
            max_actuator_speed: [2.0, 1.0, 1.0, 1.0],
            coupling_force_limit_n: 33e3,
            coupling_torque_limit_nm: 3.3e3,
            feedforward_gain: 1.0,
            shaping: ShapingConfig::default(),
            fixtures: FixtureConfig::default(),
            passivity: EnvPassivityConfig::default(),
            estimator: EstimatorConfig::default(),
            force_params: None,
            rate_filter_s: 0.02,
        }
    }
}

/// A configuration value outside its allowed range, or an unreadable file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerConfigError {
    #[error("planner config: `{field}` = {value} is outside {range}")]
    OutOfRange { field: &'static str, value: f64, range: &'static str },
    #[error("planner config TOML: {0}")]
    Toml(String),
    #[error("planner config `force_params`: {0}")]
    ForceParams(String),
}

fn check(field: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), PlannerConfigError> {
    if value.is_finite() && ok { Ok(()) } else { Err(PlannerConfigError::OutOfRange { field, value, range }) }
}

fn check4(
    names: [&'static str; 4],
    values: [f64; 4],
    ok: impl Fn(f64) -> bool,
    range: &'static str,
) -> Result<(), PlannerConfigError> {
    for (n, v) in names.into_iter().zip(values) {
        check(n, v, ok(v), range)?;
    }
    Ok(())
}

impl PlannerConfig {
    /// Parse and validate.
    pub fn from_toml_str(s: &str) -> Result<Self, PlannerConfigError> {
        let c: Self = toml::from_str(s).map_err(|e| PlannerConfigError::Toml(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_toml_string(&self) -> Result<String, PlannerConfigError> {
        toml::to_string(self).map_err(|e| PlannerConfigError::Toml(e.to_string()))
    }

    /// Every field against its range; the first violation is returned with its name.
    pub fn validate(&self) -> Result<(), PlannerConfigError> {
        check("period_s", self.period_s, (1e-4..=0.01).contains(&self.period_s), "[1e-4, 0.01] s")?;
        let g = &self.gradient;
        let w = |v: f64| v > 0.0 && v <= 1e6;
        check("gradient.w_r", g.w_r, w(g.w_r), "(0, 1e6]")?;
        check("gradient.w_z", g.w_z, w(g.w_z), "(0, 1e6]")?;
        check("gradient.w_phi", g.w_phi, w(g.w_phi), "(0, 1e6]")?;
        let it = f64::from(g.iterations);
        check("gradient.iterations", it, (1.0..=100.0).contains(&it), "[1, 100]")?;
        check4(
            ["sync_speed[0]", "sync_speed[1]", "sync_speed[2]", "sync_speed[3]"],
            self.sync_speed,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        check4(
            ["coupling_stiffness[0]", "coupling_stiffness[1]", "coupling_stiffness[2]", "coupling_stiffness[3]"],
            self.coupling_stiffness,
            |v| (0.0..=1e7).contains(&v),
            "[0, 1e7]",
        )?;
        check4(
            ["max_task_speed[0]", "max_task_speed[1]", "max_task_speed[2]", "max_task_speed[3]"],
            self.max_task_speed,
            |v| v > 0.0 && v <= 100.0,
            "(0, 100]",
        )?;
        check4(
            ["max_actuator_speed[0]", "max_actuator_speed[1]", "max_actuator_speed[2]", "max_actuator_speed[3]"],
            self.max_actuator_speed,
            |v| v > 0.0 && v <= 10.0,
            "(0, 10]",
        )?;
        let lim = |v: f64| v > 0.0 && v <= 1e7;
        check("coupling_force_limit_n", self.coupling_force_limit_n, lim(self.coupling_force_limit_n), "(0, 1e7] N")?;
        check(
            "coupling_torque_limit_nm",
            self.coupling_torque_limit_nm,
            lim(self.coupling_torque_limit_nm),
            "(0, 1e7] N·m",
        )?;
        check("feedforward_gain", self.feedforward_gain, (0.0..=1.0).contains(&self.feedforward_gain), "[0, 1]")?;
        check("rate_filter_s", self.rate_filter_s, (0.0..=1.0).contains(&self.rate_filter_s), "[0, 1] s")?;
        let sh = &self.shaping;
        let pos = |v: f64, hi: f64| v > 0.0 && v <= hi;
        check("shaping.full_force_n", sh.full_force_n, pos(sh.full_force_n, 1e6), "(0, 1e6] N")?;
        check("shaping.half_force_n", sh.half_force_n, pos(sh.half_force_n, 1e6), "(0, 1e6] N")?;
        check("shaping.max_speed_m_s", sh.max_speed_m_s, pos(sh.max_speed_m_s, 10.0), "(0, 10] m/s")?;
        check("shaping.max_rate_rad_s", sh.max_rate_rad_s, pos(sh.max_rate_rad_s, 10.0), "(0, 10] rad/s")?;
        check("shaping.torque_lever_m", sh.torque_lever_m, pos(sh.torque_lever_m, 10.0), "(0, 10] m")?;
        check(
            "shaping.position_gain_per_s",
            sh.position_gain_per_s,
            (0.0..=100.0).contains(&sh.position_gain_per_s),
            "[0, 100] 1/s",
        )?;
        self.fixtures.validate().map_err(|(field, value, range)| PlannerConfigError::OutOfRange {
            field,
            value,
            range,
        })?;
        if !(0.0..=1.0).contains(&self.estimator.friction_credit) {
            return Err(PlannerConfigError::OutOfRange {
                field: "estimator.friction_credit",
                value: self.estimator.friction_credit,
                range: "[0, 1]",
            });
        }
        let pc = &self.passivity;
        self.passivity.observer_config().validate().map_err(|(field, value, range)| {
            PlannerConfigError::OutOfRange {
                field: match field {
                    "initial_energy_j" => "passivity.initial_energy_j",
                    "beta2_max" => "passivity.beta2_max",
                    "min_force_n" => "passivity.min_force_n",
                    "human_share" => "passivity.human_share",
                    _ => "passivity",
                },
                value,
                range,
            }
        })?;
        check("passivity.friction_credit", pc.friction_credit, (0.0..=1.0).contains(&pc.friction_credit), "[0, 1]")?;
        if let Some(p) = &self.force_params {
            p.validate().map_err(|e| PlannerConfigError::ForceParams(e.to_string()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = PlannerConfig::default();
        c.validate().unwrap();
        let s = c.to_toml_string().unwrap();
        assert_eq!(PlannerConfig::from_toml_str(&s).unwrap(), c);
        let p = PlannerConfig::from_toml_str("ik = \"closed-form\"\n[gradient]\niterations = 3\n").unwrap();
        assert_eq!((p.ik, p.gradient.iterations, p.gradient.w_r), (IkMethod::ClosedForm, 3, 1.0));
    }

    #[test]
    fn unknown_fields_and_bad_values_are_named() {
        let e = PlannerConfig::from_toml_str("sync_sped = [1.0, 1.0, 1.0, 1.0]\n").unwrap_err();
        assert!(e.to_string().contains("sync_sped"), "{e}");
        let e = PlannerConfig::from_toml_str("[gradient]\niterations = 0\n").unwrap_err();
        assert!(e.to_string().contains("gradient.iterations"), "{e}");
        let c = PlannerConfig { sync_speed: [0.1, f64::NAN, 0.1, 0.1], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("sync_speed[1]"));
        let c = PlannerConfig { coupling_stiffness: [1.0, 1.0, -1.0, 1.0], ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("coupling_stiffness[2]"));
        let e = PlannerConfig::from_toml_str("[passivity]\nbeta2_max = 2.0\n").unwrap_err();
        assert!(e.to_string().contains("passivity.beta2_max"), "{e}");
        let e = PlannerConfig::from_toml_str("[passivity]\nport = \"handle\"\n").unwrap_err();
        assert!(e.to_string().contains("port"), "{e}");
        let mut c = PlannerConfig::default();
        c.passivity.friction_credit = f64::NAN;
        assert!(c.validate().unwrap_err().to_string().contains("passivity.friction_credit"));
        let p = PlannerConfig::from_toml_str("[passivity]\nport = \"end-effector\"\n").unwrap();
        assert_eq!(p.passivity.port, PassivityPort::EndEffector);
    }
}
