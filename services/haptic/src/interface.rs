//! [`HapticInterface`]: the 1 kHz component of the haptic service. Each cycle it takes the
//! device's [`DeviceSample`] and the planner's latest [`HapticFeedback`] and returns
//!
//! - the [`HapticCommand`] (task pose x_h and velocity v_h, §7.1 / Eq. 7.1's inputs; mode,
//!   controller and flags), and
//! - the [`DeviceDisplay`]: the virtual-coupling force F_h (Eq. 7.2, computed by the planner in
//!   task space) mapped to the device and divided by the force scale s_f, plus in rate mode the
//!   centring spring, plus the passivity damping −β1 v′_h (§7.5), the whole vector scaled down
//!   to the device's force limit (direction kept).
//!
//! Engagement: the handle drives the machine while the sample is valid and the ENGAGE button is
//! held. On each engagement the mapping is re-homed (`mapping.rehome_on_engage`): the handle's
//! pose then maps to the bucket pose the planner reports, so engaging (the clutch) never makes a
//! jump; the energy observer restarts from V_s(0). Position mode: x_h = mapping(handle). Rate
//! mode: v_h = gain × (handle − centre), x_h integrates v_h from the bucket pose at engagement.
//! Swing-rate mode (§7.3.7): the rate law for θ only. A scripted device reports task poses
//! directly (no mapping).
//!
//! Bad input: an invalid or non-finite sample disengages (a counted fault) and displays no
//! force; a feedback sample that fails validation is ignored (counted) and the last good one is
//! kept for at most `FEEDBACK_STALE_S`, after which no coupling force is displayed. Nothing here
//! allocates, formats or panics.

use henre_shared_types::{
    HapticCommand, HapticFeedback, MotionMode, SampleHeader, ServiceId, ShapingController, haptic_flags,
};

use crate::config::{HapticConfig, HapticConfigError, ModeName, PointName};
use crate::device::{DeviceDisplay, DeviceSample, buttons};
use crate::mapping::Mapping;
use crate::passivity::{EnvironmentPort, HumanPort, PassivityObserver, PassivityOutput};

/// Feedback older than this is not displayed (s).
pub const FEEDBACK_STALE_S: f64 = 0.05;

/// Counters of the interface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InterfaceStats {
    pub cycles: u64,
    /// Samples that were invalid or not finite.
    pub invalid_samples: u64,
    /// Feedback samples rejected by validation.
    pub invalid_feedback: u64,
    /// Cycles in which the displayed force was limited.
    pub saturated_cycles: u64,
    /// Engagements (rising edges).
    pub engagements: u64,
    /// Rising edges of the DETECT button (the operator reports a buried object).
    pub detections: u64,
    /// Cycles in which the passivity controller damped (β1 > 0).
    pub damped_cycles: u64,
}

/// Everything one cycle produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InterfaceOutput {
    pub command: HapticCommand,
    pub display: DeviceDisplay,
    pub passivity: PassivityOutput,
}

/// The haptic interface (see the module docs).
#[derive(Clone, Debug)]
pub struct HapticInterface {
    cfg: HapticConfig,
    mapping: Mapping,
    observer: PassivityObserver,
    controller: ShapingController,
    engaged: bool,
    detect_prev: bool,
    first_detection_s: Option<f64>,
    /// Rate mode: handle pose at engagement.
    centre: [f64; 4],
    /// Rate mode: the integrated task pose.
    rate_pose: [f64; 4],
    /// Differentiated handle velocity (device frame).
    prev_pose: Option<[f64; 4]>,
    vel: [f64; 4],
    prev_t: f64,
    feedback: Option<HapticFeedback>,
    feedback_t: f64,
    prev_bucket: Option<[f64; 4]>,
    bucket_vel: [f64; 4],
    last_display_force: [f64; 3],
    stats: InterfaceStats,
}

#[inline]
fn finite4(a: &[f64; 4]) -> bool {
    a.iter().all(|v| v.is_finite())
}

impl HapticInterface {
    pub fn new(cfg: &HapticConfig) -> Result<Self, HapticConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg: cfg.clone(),
            mapping: Mapping::new(&cfg.mapping),
            observer: PassivityObserver::new(&cfg.passivity),
            controller: cfg.controller.shaping(),
            engaged: false,
            detect_prev: false,
            first_detection_s: None,
            centre: [0.0; 4],
            rate_pose: cfg.mapping.task_origin,
            prev_pose: None,
            vel: [0.0; 4],
            prev_t: f64::NAN,
            feedback: None,
            feedback_t: f64::NEG_INFINITY,
            prev_bucket: None,
            bucket_vel: [0.0; 4],
            last_display_force: [0.0; 3],
            stats: InterfaceStats::default(),
        })
    }

    pub fn config(&self) -> &HapticConfig {
        &self.cfg
    }

    pub fn mapping(&self) -> &Mapping {
        &self.mapping
    }

    pub fn observer(&self) -> &PassivityObserver {
        &self.observer
    }

    pub fn stats(&self) -> &InterfaceStats {
        &self.stats
    }

    pub fn is_engaged(&self) -> bool {
        self.engaged
    }

    /// Time of the first DETECT press, if any (s).
    pub fn first_detection_s(&self) -> Option<f64> {
        self.first_detection_s
    }

    /// Select the impedance-shaping controller at run time (sent to the planner).
    pub fn set_controller(&mut self, c: ShapingController) {
        self.controller = c;
    }

    pub fn controller(&self) -> ShapingController {
        self.controller
    }

    /// Switch the passivity controller at run time.
    pub fn set_passivity(&mut self, on: bool) {
        self.cfg.passivity.enabled = on;
        self.observer.set_enabled(on);
    }

    /// Switch the direct force feed-forward request at run time.
    pub fn set_force_feedforward(&mut self, on: bool) {
        self.cfg.force_feedforward = on;
    }

    fn flags(&self) -> u32 {
        let mut f = 0;
        if self.engaged {
            f |= haptic_flags::ENGAGED;
        }
        if self.cfg.swing_rate && self.cfg.mode == ModeName::Position {
            f |= haptic_flags::SWING_RATE;
        }
        if self.cfg.control_point == PointName::Tip {
            f |= haptic_flags::DISTAL;
        }
        if self.cfg.force_feedforward {
            f |= haptic_flags::FORCE_FEEDFORWARD;
        }
        if self.cfg.passivity.enabled {
            f |= haptic_flags::PASSIVITY;
        }
        f
    }

    /// The bucket pose of the last fresh feedback.
    fn fresh_feedback(&self, t_s: f64) -> Option<&HapticFeedback> {
        self.feedback.as_ref().filter(|_| t_s - self.feedback_t <= FEEDBACK_STALE_S)
    }

    /// Offer a feedback sample received at `t_s` (invalid ones are counted and ignored).
    pub fn offer_feedback(&mut self, fb: &HapticFeedback, t_s: f64) {
        if fb.validate().is_err() || !finite4(&fb.bucket_pose) {
            self.stats.invalid_feedback += 1;
            return;
        }
        if let Some(prev) = self.prev_bucket {
            let dt = t_s - self.feedback_t;
            if dt > 0.0 && dt <= FEEDBACK_STALE_S {
                let a = (dt * 2.0 * std::f64::consts::PI * self.cfg.display.velocity_filter_hz).min(1.0);
                for i in 0..4 {
                    let v = (fb.bucket_pose[i] - prev[i]) / dt;
                    self.bucket_vel[i] += a * (v - self.bucket_vel[i]);
                }
            }
        }
        self.prev_bucket = Some(fb.bucket_pose);
        self.feedback = Some(*fb);
        self.feedback_t = t_s;
    }

    /// One cycle at `t_s` (s): the device sample in, command and display out. Call
    /// [`offer_feedback`](Self::offer_feedback) first with whatever arrived.
    pub fn step(&mut self, sample: &DeviceSample, t_s: f64) -> InterfaceOutput {
        self.stats.cycles += 1;
        let dt = if (t_s - self.prev_t) > 0.0 { t_s - self.prev_t } else { self.cfg.period_s };
        self.prev_t = t_s;
        let ok = sample.valid && finite4(&sample.pose) && sample.velocity.iter().all(|v| !v.is_infinite());
        if !ok {
            self.stats.invalid_samples += 1;
            return self.disengaged(t_s, &[0.0; 4]);
        }
        // handle velocity: measured, or the low-passed difference
        let mut vel = [0.0; 4];
        let alpha = (dt * 2.0 * std::f64::consts::PI * self.cfg.display.velocity_filter_hz).min(1.0);
        for i in 0..4 {
            let raw = match self.prev_pose {
                Some(p) => (sample.pose[i] - p[i]) / dt,
                None => 0.0,
            };
            self.vel[i] += alpha * (raw - self.vel[i]);
            vel[i] = if sample.velocity[i].is_nan() { self.vel[i] } else { sample.velocity[i] };
        }
        self.prev_pose = Some(sample.pose);
        // detection button (rising edge)
        let detect = sample.buttons & buttons::DETECT != 0;
        if detect && !self.detect_prev {
            self.stats.detections += 1;
            self.first_detection_s.get_or_insert(t_s);
        }
        self.detect_prev = detect;
        let want = sample.buttons & buttons::ENGAGE != 0;
        if !want {
            return self.disengaged(t_s, &sample.pose);
        }
        let bucket = self.fresh_feedback(t_s).map(|f| f.bucket_pose);
        if !self.engaged {
            self.engaged = true;
            self.stats.engagements += 1;
            self.observer.reset();
            if !sample.task_space {
                let home = bucket.unwrap_or(self.cfg.mapping.task_origin);
                if self.cfg.mapping.rehome_on_engage {
                    self.mapping.rehome(&sample.pose, &home);
                }
                self.centre = sample.pose;
                self.rate_pose = home;
            }
        }
        // ---- task command
        let (x_h, v_h) = if sample.task_space {
            (sample.pose, vel)
        } else {
            let pos = self.mapping.task_from_device(&sample.pose);
            let pos_v = self.mapping.task_velocity(&vel);
            let rate_v = self.mapping.rate_velocity(&sample.pose, &self.centre);
            let mut x = pos;
            let mut v = pos_v;
            match self.cfg.mode {
                ModeName::Rate => {
                    for i in 0..4 {
                        self.rate_pose[i] += rate_v[i] * dt;
                    }
                    x = self.rate_pose;
                    v = rate_v;
                }
                ModeName::Position if self.cfg.swing_rate => {
                    let v0 =
                        self.cfg.swing_rate_gain_rad_s_per_m * (rate_v[0] / self.cfg.mapping.rate_gain[0].max(1e-12));
                    let v0 = if self.cfg.mapping.rate_gain[0] > 0.0 { v0 } else { 0.0 };
                    self.rate_pose[0] += v0 * dt;
                    x[0] = self.rate_pose[0];
                    v[0] = v0;
                }
                ModeName::Position => {}
            }
            (x, v)
        };
        let command = self.command(&x_h, &v_h, &sample.pose);
        // ---- display
        let fb = self.fresh_feedback(t_s).copied();
        let mut task_force = fb.map_or([0.0; 4], |f| f.coupling_force);
        if !self.cfg.display.swing_force || (self.cfg.swing_rate && self.cfg.mode == ModeName::Position) {
            task_force[0] = 0.0;
        }
        // the device frame of the mapping's axes, divided by s_f (a scripted device records it)
        let mut f = self.mapping.device_force(&task_force);
        if !sample.task_space {
            // centring spring in rate mode (all axes) or on the swing axis in swing-rate mode
            let k = self.cfg.mapping.centering_stiffness_n_per_m;
            let d = self.mapping.along_task_axes(&sample.pose, &self.centre);
            let spring_axes = match self.cfg.mode {
                ModeName::Rate => 3,
                ModeName::Position if self.cfg.swing_rate => 1,
                ModeName::Position => 0,
            };
            let mut axes = [0.0; 3];
            for (i, a) in axes.iter_mut().enumerate().take(spring_axes) {
                *a = -k * d[i];
            }
            let s = self.mapping.device_force_from_axes(&axes);
            for i in 0..3 {
                f[i] += s[i];
            }
        }
        // ---- passivity at the human port (§7.5): P′_h from the handle velocity and the force
        // the operator holds against the display (−f), P′_e from the bucket motion and F̂_e
        let (s_v, s_f) = (self.cfg.mapping.velocity_scale, self.cfg.mapping.force_scale);
        let dev_v = [vel[0], vel[1], vel[2]];
        let human = if sample.task_space {
            HumanPort::default()
        } else {
            HumanPort::scaled(&dev_v, &[-f[0], -f[1], -f[2]], s_v, s_f)
        };
        let env = match (fb, self.prev_bucket) {
            (Some(fb), Some(_)) => {
                let r = fb.bucket_pose[1];
                let v = [self.bucket_vel[0] * r, self.bucket_vel[1], self.bucket_vel[2], self.bucket_vel[3]];
                let fe = [0.0, fb.bucket_force[0], fb.bucket_force[1], fb.bucket_force[2]];
                EnvironmentPort::end_effector(v, fe)
            }
            _ => EnvironmentPort::default(),
        };
        let pas = self.observer.step(&human, &env, dt);
        if pas.beta1 > 0.0 {
            self.stats.damped_cycles += 1;
            // −β1 v′_h in backhoe units, on the device: /s_f
            for i in 0..3 {
                f[i] -= pas.beta1 * s_v * dev_v[i] / s_f;
            }
        }
        let (f, saturated) = self.saturate(f);
        if saturated && !sample.task_space {
            // the observer assumed the undamped force plus the full damping; the device shows
            // less: correct V_s by the difference of the human-port energy actually exchanged
            let p_actual = HumanPort::scaled(&dev_v, &[-f[0], -f[1], -f[2]], s_v, s_f).power_w();
            let damping = pas.beta1 * s_v * s_v * (dev_v[0] * dev_v[0] + dev_v[1] * dev_v[1] + dev_v[2] * dev_v[2]);
            self.observer.adjust_human((p_actual - human.power_w() - damping) * dt);
        }
        self.last_display_force = f;
        let display = DeviceDisplay {
            force_n: f,
            saturated,
            engaged: true,
            bucket_pose: bucket.unwrap_or(x_h),
            distal: self.cfg.control_point == PointName::Tip,
        };
        InterfaceOutput { command, display, passivity: pas }
    }

    fn saturate(&mut self, f: [f64; 3]) -> ([f64; 3], bool) {
        let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        let lim = self.cfg.display.force_limit_n;
        if !m.is_finite() {
            return ([0.0; 3], true);
        }
        if m > lim {
            self.stats.saturated_cycles += 1;
            let s = lim / m;
            ([f[0] * s, f[1] * s, f[2] * s], true)
        } else {
            (f, false)
        }
    }

    fn command(&self, x_h: &[f64; 4], v_h: &[f64; 4], device_pose: &[f64; 4]) -> HapticCommand {
        HapticCommand {
            header: SampleHeader::new(ServiceId::Haptic),
            task_position: *x_h,
            task_velocity: *v_h,
            device_pose: *device_pose,
            mode: self.cfg.mode.motion_mode() as u32,
            controller: self.controller as u32,
            flags: self.flags(),
            _reserved: 0,
        }
    }

    /// Not engaged: hold at the bucket pose, no force (the handle floats).
    fn disengaged(&mut self, t_s: f64, device_pose: &[f64; 4]) -> InterfaceOutput {
        self.engaged = false;
        let bucket = self.fresh_feedback(t_s).map(|f| f.bucket_pose).unwrap_or(self.rate_pose);
        let pose = if finite4(device_pose) { *device_pose } else { [0.0; 4] };
        let mut command = self.command(&bucket, &[0.0; 4], &pose);
        command.mode = MotionMode::Hold as u32;
        self.last_display_force = [0.0; 3];
        let display = DeviceDisplay {
            force_n: [0.0; 3],
            saturated: false,
            engaged: false,
            bucket_pose: bucket,
            distal: self.cfg.control_point == PointName::Tip,
        };
        InterfaceOutput { command, display, passivity: PassivityOutput::default() }
    }
}
