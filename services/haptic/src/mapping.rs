//! Device workspace ↔ backhoe task space (§7.1): the handle position maps to the control point
//! (wrist or tip) with the velocity scale s_v = 25 (a 1 cm handle motion moves the bucket
//! 25 cm), the handle roll to the absolute bucket angle φ, offsets chosen by the configuration
//! or by re-homing at engagement (clutch: re-engage without a jump); forces go back divided by
//! the force scale s_f (≈ 10 000, §7.1: "the force scale … would need to be on the order of
//! 10,000").
//!
//! Position mode (coordinated, the x_h, v_h of Eq. 7.1):
//! ```text
//! θ = θ0 + k_θ d_θ        r = r0 + s_v d_r        z = z0 + s_v d_z        φ = φ0 + k_φ d_roll
//! ```
//! with d the handle displacement from the device origin along the configured axes and k_θ the
//! swing gain (rad per m of handle; ≈ s_v / r at a typical radius). Resolved rate mode: the
//! task velocity is a gain times the displacement from the centre (where the handle was at
//! engagement) beyond a dead zone, and a centring spring is displayed (the k_spr of Eq. 7.3).
//! Swing in rate mode (§7.3.7) applies the rate law to θ only.
//!
//! Velocities at the task side are `[θ̇ (rad/s), ṙ, ż, φ̇]` (the planner's interface); task
//! forces `[F_θ (tangential, N), F_r, F_z, τ_φ]` map to the device axes divided by s_f. The
//! Omni has no torque on the roll (§7.3.7), so τ_φ is not displayed.

use serde::{Deserialize, Serialize};

/// A signed device axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeviceAxis {
    #[serde(rename = "+x")]
    PlusX,
    #[serde(rename = "-x")]
    MinusX,
    #[serde(rename = "+y")]
    PlusY,
    #[serde(rename = "-y")]
    MinusY,
    #[serde(rename = "+z")]
    PlusZ,
    #[serde(rename = "-z")]
    MinusZ,
}

impl DeviceAxis {
    /// (index into `[x, y, z]`, sign).
    #[inline]
    pub const fn parts(self) -> (usize, f64) {
        match self {
            DeviceAxis::PlusX => (0, 1.0),
            DeviceAxis::MinusX => (0, -1.0),
            DeviceAxis::PlusY => (1, 1.0),
            DeviceAxis::MinusY => (1, -1.0),
            DeviceAxis::PlusZ => (2, 1.0),
            DeviceAxis::MinusZ => (2, -1.0),
        }
    }
}

/// The mapping's configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingConfig {
    /// s_v: bucket metres per handle metre (§7.1: 25). Range (0, 1000].
    pub velocity_scale: f64,
    /// s_f: bucket newtons per handle newton (§7.1: ≈ 10 000). Range (0, 1e6].
    pub force_scale: f64,
    /// k_θ: swing radians per handle metre in position mode. Default 25 / 1.8 m (s_v at a
    /// typical 1.8 m radius). Range (0, 1000].
    pub swing_gain_rad_per_m: f64,
    /// k_φ: bucket-angle radians per handle-roll radian. Range (0, 10].
    pub phi_gain: f64,
    /// Device axes of the task axes `[swing, r, z]`; must be three different device axes.
    /// Default `["+x", "-z", "+y"]`: right swings, pushing away reaches out, up is up.
    pub axes: [DeviceAxis; 3],
    /// Device pose `[x, y, z, roll]` that maps to `task_origin` (until re-homed).
    pub device_origin: [f64; 4],
    /// Task pose `[θ, r, z, φ]` of the device origin.
    pub task_origin: [f64; 4],
    /// Re-home at every engagement: the handle's pose then maps to the bucket's pose, so
    /// engaging never makes a jump (the clutch / indexing of a mouse).
    pub rehome_on_engage: bool,
    /// Rate-mode gains `[θ (rad/s per m), r, z (m/s per m), φ (rad/s per rad)]`. Ranges [0, 1000].
    pub rate_gain: [f64; 4],
    /// Rate-mode dead zone on the displacement `[m, m, m, rad]`. Ranges [0, 0.1].
    pub rate_dead_zone: [f64; 4],
    /// Centring spring displayed in rate mode and on the swing axis in swing-rate mode (N/m).
    /// Range [0, 2000].
    pub centering_stiffness_n_per_m: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            velocity_scale: 25.0,
            force_scale: 10_000.0,
            swing_gain_rad_per_m: 25.0 / 1.8,
            phi_gain: 1.0,
            axes: [DeviceAxis::PlusX, DeviceAxis::MinusZ, DeviceAxis::PlusY],
            device_origin: [0.0; 4],
            task_origin: [0.0, 1.8, 0.0, 1.0],
            rehome_on_engage: true,
            // 4 cm of handle → 0.5 m/s of bucket; 0.5 rad of roll → 1 rad/s
            rate_gain: [10.0, 12.5, 12.5, 2.0],
            rate_dead_zone: [0.002, 0.002, 0.002, 0.05],
            centering_stiffness_n_per_m: 150.0,
        }
    }
}

/// The live mapping: configuration plus the current origins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mapping {
    cfg: MappingConfig,
    device_origin: [f64; 4],
    task_origin: [f64; 4],
}

#[inline]
fn dead_zone(x: f64, w: f64) -> f64 {
    if x > w {
        x - w
    } else if x < -w {
        x + w
    } else {
        0.0
    }
}

impl Mapping {
    pub fn new(cfg: &MappingConfig) -> Self {
        Self { cfg: *cfg, device_origin: cfg.device_origin, task_origin: cfg.task_origin }
    }

    pub fn config(&self) -> &MappingConfig {
        &self.cfg
    }

    /// Current `(device_origin, task_origin)`.
    pub fn origins(&self) -> ([f64; 4], [f64; 4]) {
        (self.device_origin, self.task_origin)
    }

    /// Scale per task axis `[k_θ, s_v, s_v, k_φ]`.
    #[inline]
    fn gains(&self) -> [f64; 4] {
        [self.cfg.swing_gain_rad_per_m, self.cfg.velocity_scale, self.cfg.velocity_scale, self.cfg.phi_gain]
    }

    /// Displacement `[d_θ, d_r, d_z, d_roll]` of a device pose (or velocity when `origin` is
    /// zero) along the task axes.
    #[inline]
    pub fn along_task_axes(&self, device: &[f64; 4], origin: &[f64; 4]) -> [f64; 4] {
        let mut d = [0.0; 4];
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            d[k] = s * (device[i] - origin[i]);
        }
        d[3] = device[3] - origin[3];
        d
    }

    /// Position mode: task pose of a device pose.
    #[inline]
    pub fn task_from_device(&self, device: &[f64; 4]) -> [f64; 4] {
        let d = self.along_task_axes(device, &self.device_origin);
        let g = self.gains();
        core::array::from_fn(|k| self.task_origin[k] + g[k] * d[k])
    }

    /// Inverse of [`task_from_device`](Self::task_from_device).
    pub fn device_from_task(&self, task: &[f64; 4]) -> [f64; 4] {
        let g = self.gains();
        let mut p = self.device_origin;
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            p[i] = self.device_origin[i] + s * (task[k] - self.task_origin[k]) / g[k];
        }
        p[3] = self.device_origin[3] + (task[3] - self.task_origin[3]) / g[3];
        p
    }

    /// Task velocity `[θ̇, ṙ, ż, φ̇]` of a device velocity.
    #[inline]
    pub fn task_velocity(&self, device_velocity: &[f64; 4]) -> [f64; 4] {
        let d = self.along_task_axes(device_velocity, &[0.0; 4]);
        let g = self.gains();
        core::array::from_fn(|k| g[k] * d[k])
    }

    /// Device velocity that produces a task velocity `[θ̇, ṙ, ż, φ̇]`.
    pub fn device_velocity(&self, task_velocity: &[f64; 4]) -> [f64; 4] {
        let g = self.gains();
        let mut v = [0.0; 4];
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            v[i] = s * task_velocity[k] / g[k];
        }
        v[3] = task_velocity[3] / g[3];
        v
    }

    /// Device force `[F_x, F_y, F_z]` (N) of a task force `[F_θ, F_r, F_z, τ_φ]`: each
    /// translational component divided by s_f along its axis; τ_φ is not displayed.
    #[inline]
    pub fn device_force(&self, task_force: &[f64; 4]) -> [f64; 3] {
        let mut f = [0.0; 3];
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            f[i] += s * task_force[k] / self.cfg.force_scale;
        }
        f
    }

    /// Task force `[F_θ, F_r, F_z, 0]` of a device force (inverse of
    /// [`device_force`](Self::device_force) on the translational part).
    pub fn task_force(&self, device_force: &[f64; 3]) -> [f64; 4] {
        let mut t = [0.0; 4];
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            t[k] = s * device_force[i] * self.cfg.force_scale;
        }
        t
    }

    /// Device force of a force given per task axis in device units `[f_θ, f_r, f_z]` (N).
    #[inline]
    pub fn device_force_from_axes(&self, f_axes: &[f64; 3]) -> [f64; 3] {
        let mut f = [0.0; 3];
        for k in 0..3 {
            let (i, s) = self.cfg.axes[k].parts();
            f[i] += s * f_axes[k];
        }
        f
    }

    /// Make `device` map to `task` (re-home): engaging then makes no jump.
    pub fn rehome(&mut self, device: &[f64; 4], task: &[f64; 4]) {
        self.device_origin = *device;
        self.task_origin = *task;
    }

    /// Back to the configured origins.
    pub fn reset_origins(&mut self) {
        self.device_origin = self.cfg.device_origin;
        self.task_origin = self.cfg.task_origin;
    }

    /// Rate mode: task velocity `[θ̇, ṙ, ż, φ̇]` from the displacement from `centre`, with the
    /// dead zone.
    #[inline]
    pub fn rate_velocity(&self, device: &[f64; 4], centre: &[f64; 4]) -> [f64; 4] {
        let d = self.along_task_axes(device, centre);
        core::array::from_fn(|k| self.cfg.rate_gain[k] * dead_zone(d[k], self.cfg.rate_dead_zone[k]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_centimetre_moves_the_bucket_25_cm_and_force_scales_back() {
        let m = Mapping::new(&MappingConfig::default());
        let o = m.task_from_device(&[0.0; 4]);
        let x = m.task_from_device(&[0.0, 0.01, -0.01, 0.0]); // up 1 cm, away 1 cm
        assert!((x[1] - o[1] - 0.25).abs() < 1e-12 && (x[2] - o[2] - 0.25).abs() < 1e-12);
        let f = m.device_force(&[0.0, 10_000.0, -5_000.0, 800.0]);
        // +r is −z on the device, +z is +y; τ_φ is dropped
        assert!((f[2] + 1.0).abs() < 1e-12 && (f[1] + 0.5).abs() < 1e-12 && f[0] == 0.0);
        let back = m.task_force(&f);
        assert!((back[1] - 10_000.0).abs() < 1e-9 && (back[2] + 5_000.0).abs() < 1e-9 && back[3] == 0.0);
    }

    #[test]
    fn rate_mode_dead_zone() {
        let m = Mapping::new(&MappingConfig::default());
        let c = [0.0; 4];
        assert_eq!(m.rate_velocity(&[0.001, 0.0015, -0.001, 0.01], &c), [0.0; 4]);
        let v = m.rate_velocity(&[0.0, 0.0, -0.042, 0.0], &c);
        assert!((v[1] - 12.5 * 0.04).abs() < 1e-12);
    }
}
