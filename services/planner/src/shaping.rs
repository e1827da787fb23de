//! Impedance shaping (thesis §7.2, Eq. 7.9–7.11): make the closed-centre, pressure-compensated
//! machine yield to load like an open-centre one by scaling the corrected velocity command
//! v_dc with a factor β ∈ [0, 1] that falls as the bucket force F_e rises against the motion.
//!
//! ```text
//! F_stall = F_max √(‖v_dc‖ / V_max)                                         (7.9)
//! β = 1 − ‖F_e‖/F_stall   if v_dc·F_e > 0 and ‖F_e‖ < F_stall
//!     0                   if v_dc·F_e > 0 and ‖F_e‖ ≥ F_stall               (7.10)
//!     1                   otherwise
//! v″_dc = β v_dc                                                            (7.11)
//! ```
//!
//! ‖v_dc‖ enters Eq. 7.9 up to V_max ([`stall_force`]): F_stall ≤ F_max.
//!
//! F_e is the force the bucket exerts on the environment (positive v_dc·F_e: the backhoe does
//! work on the soil). β is computed once for (r, z) jointly, so the direction of the command
//! is kept, and once for φ with the bucket torque τ_φ and a stall torque of the same form
//! (T_max = F_max · `torque_lever_m`, Ω_max). The controllers of the study are "full"
//! (F_max = 5 kN), "half" (2.5 kN) and "off" (β = 1); the controller comes with every
//! [`HapticCommand`](henre_shared_types::HapticCommand) (selectable at run time) unless
//! [`ShapingConfig::controller`] pins it.
//!
//! V_max = 0.5 m/s is read off the axes of Fig. 7.2 (|v_dc| ≤ 0.5 m/s over F_e ≤ 5 kN); the
//! rotational values (Ω_max = 1 rad/s, lever 0.47 m = a4, the bucket length) are estimates.

use henre_shared_types::ShapingController;
use serde::{Deserialize, Serialize};

/// Which controller the planner uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerChoice {
    /// The one each `HapticCommand::controller` asks for (run-time selection).
    #[default]
    FromCommand,
    Off,
    Half,
    Full,
}

/// Where F_e comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ForceSource {
    /// The pressure-based estimate F̂_e (Eq. 5.36–5.38), computed every cycle.
    #[default]
    Pressure,
    /// The bucket load cell for F_r, F_z (the simulated plant's stick-frame readings), τ_φ from the
    /// estimate; the estimate alone when the frame does not flag the load cell valid.
    LoadCell,
}

/// Impedance-shaping settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShapingConfig {
    pub controller: ControllerChoice,
    pub force_source: ForceSource,
    /// F_max of the "full" controller (N). Thesis 5 kN. Range (0, 1e6].
    pub full_force_n: f64,
    /// F_max of the "half" controller (N). Thesis 2.5 kN. Range (0, 1e6].
    pub half_force_n: f64,
    /// V_max of Eq. 7.9 (m/s). Range (0, 10].
    pub max_speed_m_s: f64,
    /// Ω_max of the φ stall curve (rad/s). Range (0, 10].
    pub max_rate_rad_s: f64,
    /// T_max = F_max · lever (m). Range (0, 10].
    pub torque_lever_m: f64,
    /// Task-space position gain used to form v_dc = v_b + k_p (x_b − x_m) (Eq. 7.1) for β (1/s);
    /// keep equal to the supervisor's `k_p`. Range [0, 100].
    pub position_gain_per_s: f64,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self {
            controller: ControllerChoice::FromCommand,
            force_source: ForceSource::Pressure,
            full_force_n: 5000.0,
            half_force_n: 2500.0,
            max_speed_m_s: 0.5,
            max_rate_rad_s: 1.0,
            torque_lever_m: 0.4699,
            position_gain_per_s: 5.0,
        }
    }
}

impl ShapingConfig {
    /// F_max for a controller (`None` = off).
    pub fn max_force_n(&self, controller: ShapingController) -> Option<f64> {
        match controller {
            ShapingController::Off => None,
            ShapingController::Half => Some(self.half_force_n),
            ShapingController::Full => Some(self.full_force_n),
        }
    }

    /// The controller in force for a command's raw code (an unknown code was rejected earlier).
    pub fn resolve(&self, command_code: u32) -> ShapingController {
        match self.controller {
            ControllerChoice::FromCommand => {
                ShapingController::from_u32(command_code).unwrap_or(ShapingController::Off)
            }
            ControllerChoice::Off => ShapingController::Off,
            ControllerChoice::Half => ShapingController::Half,
            ControllerChoice::Full => ShapingController::Full,
        }
    }
}

/// F_stall = F_max √(‖v_dc‖ / V_max) (Eq. 7.9), with ‖v_dc‖ taken up to V_max: F_max is the
/// stall force of the open-centre machine at full command (its pump's maximum pressure), so the
/// curve ends there. v_dc includes the position term k_p (x_b − x_m), which grows without bound
/// while the bucket is held by an object and the handle is pushed on; without the cap a harder
/// push would raise the stall force (at 1.2 m/s, 1.55 F_max) and "full" would not limit the force
/// on an object near its 5 kN.
#[inline]
pub fn stall_force(max_force: f64, speed: f64, max_speed: f64) -> f64 {
    max_force * (speed.abs() / max_speed).min(1.0).sqrt()
}

/// β of Eq. 7.10 for a velocity command `v` and a force `f` (same space, any dimension ≤ 2),
/// with the stall curve of Eq. 7.9. Non-finite input gives β = 0 (stop, the safe side).
#[inline]
pub fn beta(v: &[f64], f: &[f64], max_force: f64, max_speed: f64) -> f64 {
    let mut dot = 0.0;
    let mut vv = 0.0;
    let mut ff = 0.0;
    for (a, b) in v.iter().zip(f) {
        dot += a * b;
        vv += a * a;
        ff += b * b;
    }
    if !(dot.is_finite() && vv.is_finite() && ff.is_finite()) {
        return 0.0;
    }
    if dot <= 0.0 {
        return 1.0;
    }
    let f_stall = stall_force(max_force, vv.sqrt(), max_speed);
    let f_norm = ff.sqrt();
    if f_norm >= f_stall { 0.0 } else { 1.0 - f_norm / f_stall }
}

/// β for (r, z) and for φ: `v_dc = [ṙ, ż, φ̇]`, `f_e = [F_r, F_z, τ_φ]`.
#[inline]
pub fn shaping_factors(
    config: &ShapingConfig,
    controller: ShapingController,
    v_dc: &[f64; 3],
    f_e: &[f64; 3],
) -> [f64; 2] {
    let Some(f_max) = config.max_force_n(controller) else { return [1.0, 1.0] };
    let b_rz = beta(&v_dc[..2], &f_e[..2], f_max, config.max_speed_m_s);
    let b_phi = beta(&v_dc[2..], &f_e[2..], f_max * config.torque_lever_m, config.max_rate_rad_s);
    [b_rz, b_phi]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_follows_eq_7_10() {
        // pushing into a 1 kN load at V_max: F_stall = F_max, β = 1 − 1/5
        assert!((beta(&[0.5, 0.0], &[1000.0, 0.0], 5000.0, 0.5) - 0.8).abs() < 1e-12);
        // a quarter of V_max: F_stall = F_max / 2
        assert!((beta(&[0.0, -0.125], &[0.0, -1000.0], 5000.0, 0.5) - 0.6).abs() < 1e-12);
        // at or beyond the stall force: stop
        assert_eq!(beta(&[0.125, 0.0], &[2500.0, 0.0], 5000.0, 0.5), 0.0);
        assert_eq!(beta(&[0.01, 0.0], &[1e4, 0.0], 5000.0, 0.5), 0.0);
        // moving away from the load (or no load): unchanged
        assert_eq!(beta(&[-0.5, 0.0], &[1000.0, 0.0], 5000.0, 0.5), 1.0);
        assert_eq!(beta(&[0.3, 0.1], &[0.0, 0.0], 5000.0, 0.5), 1.0);
        assert_eq!(beta(&[0.0, 0.0], &[1000.0, 0.0], 5000.0, 0.5), 1.0);
        // NaN → stop
        assert_eq!(beta(&[f64::NAN, 0.0], &[1.0, 0.0], 5000.0, 0.5), 0.0);
        // beyond V_max the stall force stays F_max: a harder push (a larger position error in
        // v_dc) does not buy more force
        assert_eq!(stall_force(5000.0, 1.5, 0.5), 5000.0);
        assert_eq!(beta(&[-2.0, 0.0], &[-5000.0, 0.0], 5000.0, 0.5), 0.0);
        assert!((beta(&[-2.0, 0.0], &[-2500.0, 0.0], 5000.0, 0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn half_yields_more_than_full_and_off_not_at_all() {
        let c = ShapingConfig::default();
        let v = [0.2, -0.1, 0.3];
        let f = [1500.0, -800.0, 400.0];
        let full = shaping_factors(&c, ShapingController::Full, &v, &f);
        let half = shaping_factors(&c, ShapingController::Half, &v, &f);
        let off = shaping_factors(&c, ShapingController::Off, &v, &f);
        assert_eq!(off, [1.0, 1.0]);
        for i in 0..2 {
            assert!(half[i] < full[i] && full[i] < 1.0, "{half:?} {full:?}");
        }
        // the shaped speed β‖v‖ at a given force is monotone in ‖v‖ (the stall curve is a
        // yield, not a chatter): Fig. 7.2's cross sections
        let mut last = 0.0;
        for k in 1..100 {
            let s = 0.005 * k as f64;
            let b = beta(&[s, 0.0], &[1000.0, 0.0], 5000.0, 0.5);
            assert!(b * s >= last - 1e-12);
            last = b * s;
        }
    }

    #[test]
    fn controller_resolution() {
        let c = ShapingConfig::default();
        assert_eq!(c.resolve(ShapingController::Half as u32), ShapingController::Half);
        let pinned = ShapingConfig { controller: ControllerChoice::Full, ..c };
        assert_eq!(pinned.resolve(ShapingController::Off as u32), ShapingController::Full);
    }
}
