//! A toy backhoe for the haptic tests: the bucket wrist follows the haptic command in task space
//! (position mode, first order with a speed limit), slowed by soil below the ground and stopped
//! by a buried box; the planner's feedback is the virtual coupling F_h = −k_h (x_h − x_b)
//! (Eq. 7.2) with the achieved pose x_b. Not the plant: just enough physics to close the loop.
#![allow(dead_code, clippy::needless_range_loop)]

use henre_shared_types::{HapticCommand, HapticFeedback, MotionMode, SampleHeader, ServiceId, haptic_flags};

pub const A4_M: f64 = 0.47;
pub const GROUND_Z_M: f64 = -0.356;

/// A buried object: a box in the (r, z) plane of the tip.
#[derive(Clone, Copy, Debug)]
pub struct Object {
    pub r_min: f64,
    pub r_max: f64,
    pub z_top: f64,
}

pub struct ToyMachine {
    pub x_b: [f64; 4],
    pub k_h: f64,
    /// Position gain of the machine's tracking (1/s) and its speed limit (m/s).
    pub gain: f64,
    pub v_max: f64,
    /// Soil: resisting force per metre of depth (N/m) and the machine's largest force (N).
    pub soil_n_per_m: f64,
    pub f_max_n: f64,
    pub object: Option<Object>,
    /// Largest tip force on the object, largest soil force (N), deepest tip (m).
    pub object_peak_n: f64,
    pub soil_peak_n: f64,
    pub deepest_tip_z: f64,
    pub f_e: [f64; 2],
    pub object_contact_s: f64,
}

impl ToyMachine {
    pub fn new(x_b: [f64; 4]) -> Self {
        Self {
            x_b,
            k_h: 80e3,
            gain: 4.0,
            v_max: 0.6,
            soil_n_per_m: 60e3,
            f_max_n: 40e3,
            object: None,
            object_peak_n: 0.0,
            soil_peak_n: 0.0,
            deepest_tip_z: f64::INFINITY,
            f_e: [0.0; 2],
            object_contact_s: 0.0,
        }
    }

    pub fn tip(&self) -> [f64; 2] {
        let (s, c) = self.x_b[3].sin_cos();
        [self.x_b[1] - A4_M * c, self.x_b[2] - A4_M * s]
    }

    fn in_object(&self, tip: [f64; 2]) -> bool {
        self.object.is_some_and(|o| tip[0] >= o.r_min && tip[0] <= o.r_max && tip[1] <= o.z_top)
    }

    /// One step of `dt` towards the command.
    pub fn step(&mut self, cmd: &HapticCommand, dt: f64) {
        if cmd.flags & haptic_flags::ENGAGED == 0 || cmd.mode == MotionMode::Hold as u32 {
            self.f_e = [0.0; 2];
            return;
        }
        let tip0 = self.tip();
        let depth = (GROUND_Z_M - tip0[1]).max(0.0);
        let mut v = [0.0; 4];
        for i in 0..4 {
            let lim = if i == 0 || i == 3 { 1.0 } else { self.v_max };
            v[i] = (cmd.task_velocity[i] + self.gain * (cmd.task_position[i] - self.x_b[i])).clamp(-lim, lim);
        }
        // soil: the force grows with depth; the machine slows as it nears its largest force
        let speed = (v[1] * v[1] + v[2] * v[2]).sqrt();
        let f_soil = if speed > 1e-4 { self.soil_n_per_m * depth } else { 0.0 };
        let slow = (1.0 - f_soil / self.f_max_n).clamp(0.0, 1.0);
        self.soil_peak_n = self.soil_peak_n.max(f_soil.min(self.f_max_n));
        self.f_e = if speed > 1e-4 { [-f_soil * v[1] / speed, -f_soil * v[2] / speed] } else { [0.0; 2] };
        let mut next = self.x_b;
        for i in 0..4 {
            let s = if i == 1 || i == 2 { slow } else { 1.0 };
            next[i] += v[i] * s * dt;
        }
        let tip_of = |x: &[f64; 4]| {
            let (s, c) = x[3].sin_cos();
            [x[1] - A4_M * c, x[2] - A4_M * s]
        };
        if self.in_object(tip_of(&next)) {
            // blocked: only the part of the motion that does not enter the object happens; the
            // force on the object is what the machine pushes with (the coupling stretch, up to
            // 1.5 × its largest force)
            let e = [cmd.task_position[1] - self.x_b[1], cmd.task_position[2] - self.x_b[2]];
            let f = (self.k_h * (e[0] * e[0] + e[1] * e[1]).sqrt()).min(self.f_max_n * 1.5);
            self.object_peak_n = self.object_peak_n.max(f);
            self.object_contact_s += dt;
            self.f_e = [-e[0] * self.k_h, -e[1] * self.k_h];
            let mut only_z = next;
            only_z[1] = self.x_b[1];
            let mut only_r = next;
            only_r[2] = self.x_b[2];
            only_r[3] = self.x_b[3];
            if !self.in_object(tip_of(&only_z)) {
                next = only_z;
            } else if !self.in_object(tip_of(&only_r)) {
                next = only_r;
            } else {
                return;
            }
        }
        let tip1 = tip_of(&next);
        self.x_b = next;
        self.deepest_tip_z = self.deepest_tip_z.min(tip1[1]);
    }

    /// The planner's feedback for a command.
    pub fn feedback(&self, cmd: &HapticCommand) -> HapticFeedback {
        let mut f = [0.0; 4];
        if cmd.flags & haptic_flags::ENGAGED != 0 && cmd.mode != MotionMode::Hold as u32 {
            let r = self.x_b[1];
            f[0] = -self.k_h * r * (cmd.task_position[0] - self.x_b[0]);
            f[1] = -self.k_h * (cmd.task_position[1] - self.x_b[1]);
            f[2] = -self.k_h * (cmd.task_position[2] - self.x_b[2]);
            f[3] = -2e3 * (cmd.task_position[3] - self.x_b[3]);
            let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            if m > 33e3 {
                for x in &mut f[..3] {
                    *x *= 33e3 / m;
                }
            }
        }
        HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            coupling_force: f,
            bucket_pose: self.x_b,
            bucket_force: [-self.f_e[0], -self.f_e[1], 0.0],
            beta: [1.0, 1.0],
            ..HapticFeedback::default()
        }
    }
}
