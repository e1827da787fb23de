//! Command sources: what stands at the operator's end of the loop. A [`CommandSource`] is asked
//! once per tick for a [`SourceCommand`]: a task-space [`HapticCommand`] that goes through the
//! planner (scripted paths here, the dig script of the soil work and the simulated operator of
//! the haptic work later), or a cylinder-space [`CylinderCommand`] that bypasses the planner
//! (single-cylinder tests: boom sine, direction change, ramps).
//!
//! Paths (SPEC §4, §4.4.4, Fig. 4.35): the Elbow and the Arc, θ = 0 and φ constant at
//! [`PATH_PHI_RAD`]. Their legs ([`Leg`], minimum jerk, or at rest) and geometry have one
//! definition, in `henre_haptic::paths` (the scripted device plays the same paths);
//! [`TaskPath`] adds the closed loop's side: a name, hold legs, θ and φ held constant, position
//! or rate mode, and the path clock of [`crate::time_scaling`].

use henre_shared_types::{
    CylinderCommand, CylinderMode, HapticCommand, HapticFeedback, MotionMode, SampleHeader, SensorFrame, ServiceId,
    ValveCommand, haptic_flags,
};

/// Absolute bucket angle held along the Elbow and Arc paths (rad), and the legs of a path:
/// the one definition in `henre_haptic::paths`.
pub use henre_haptic::paths::{Leg, Legs, MAX_LEGS, PATH_PHI_RAD};
use henre_haptic::paths::{plane_pose, spec};

/// One tick's command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SourceCommand {
    /// Task space, through the planner (header stamped by the loop as the haptic service).
    Task(HapticCommand),
    /// Cylinder space, bypassing the planner (header stamped as the planner).
    Cylinder(CylinderCommand),
}

/// The operator's end of the loop.
pub trait CommandSource {
    /// A short name for logs and plot titles.
    fn name(&self) -> &str;
    /// Natural length of the run (s).
    fn duration_s(&self) -> f64;
    /// The command of the tick at `t_s`, given the sensor frame of this tick and the planner's
    /// feedback of the previous tick (default feedback on the first tick / without planner).
    /// Called once per tick; must not allocate.
    fn command(&mut self, t_s: f64, sensors: &SensorFrame, feedback: &HapticFeedback) -> SourceCommand;
    /// Whether the reference is at rest at `t_s` (for the at-rest metrics of Fig. 4.34).
    fn at_rest(&self, _t_s: f64) -> bool {
        false
    }
    /// The supervisor's valve command of the tick just run (its γ, for a source that slows its
    /// path under the flow limiter: [`crate::time_scaling`]). Called once per tick after the
    /// supervisor; must not allocate.
    fn observe_valve(&mut self, _valve: &ValveCommand) {}
    /// The path clock at real time `t_s` of a scripted task path (σ = 1, τ = t for a plain
    /// one); `None` for sources without a path clock.
    fn time_scale(&self, _t_s: f64) -> Option<TimeScaleState> {
        None
    }
    /// Whether the script has been played to its end at `t_s`; a time-scaled path may need
    /// longer than [`CommandSource::duration_s`] and the runner extends the run until it is.
    fn complete(&self, _t_s: f64) -> bool {
        true
    }
}

/// The clock of a scripted path: dτ = σ dt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeScaleState {
    /// σ = dτ/dt now.
    pub scale: f64,
    /// Path time τ (s).
    pub path_time_s: f64,
    /// Smallest σ so far.
    pub min_scale: f64,
}

/// Minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and ds/dτ: the one the haptic service's
/// scripted paths use.
pub use henre_haptic::paths::min_jerk;

/// A scripted task-space path of the bucket wrist (proximal control point), θ and φ constant,
/// sent in coordinated position mode with the handle engaged.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskPath {
    name: &'static str,
    legs: Legs,
    pub theta_rad: f64,
    pub phi_rad: f64,
    /// How the path is sent: coordinated position mode (default: pose + velocity, the planner
    /// closes the task-space loop) or resolved rate mode (velocity only, as a joystick or a rate-
    /// mode handle would; the machine's pose is not pulled back to the path when it lags).
    pub mode: MotionMode,
}

impl TaskPath {
    /// A path from legs (at most [`MAX_LEGS`]; extra legs are ignored) in the r–z plane: their θ
    /// and φ are held at `theta_rad`, `phi_rad` ([`Leg::in_plane`]).
    pub fn new(name: &'static str, legs: &[Leg], theta_rad: f64, phi_rad: f64) -> Self {
        let legs = Legs::new(legs).in_plane(theta_rad, phi_rad);
        Self { name, legs, theta_rad, phi_rad, mode: MotionMode::Position }
    }

    /// The same path sent in resolved rate mode (see [`TaskPath::mode`]).
    pub fn in_rate_mode(mut self) -> Self {
        self.mode = MotionMode::Rate;
        self
    }

    /// SPEC §4 Elbow: (210, 60) → (210, 20) → (140, 20) cm, 5 s per leg, then `hold_s` at rest.
    pub fn elbow(hold_s: f64) -> Self {
        Self::elbow_timed("elbow", spec::LEG_S, spec::LEG_S, hold_s)
    }

    /// The Elbow with its own leg durations (down, in).
    pub fn elbow_timed(name: &'static str, down_s: f64, in_s: f64, hold_s: f64) -> Self {
        let [down, inn] = spec::elbow(down_s, in_s);
        let hold = Leg::Hold { at: plane_pose(spec::ELBOW_RZ_M[2]), duration_s: hold_s };
        Self::new(name, &[down, inn, hold], 0.0, PATH_PHI_RAD)
    }

    /// SPEC §4 Arc: quarter circle r = 40 cm about (170, 20) cm from (210, 20) to (170, 60) cm in
    /// 5 s, then `hold_s` at rest.
    pub fn arc(hold_s: f64) -> Self {
        let hold = Leg::Hold { at: plane_pose(spec::ARC_END_RZ_M), duration_s: hold_s };
        Self::new("arc", &[spec::arc(spec::LEG_S), hold], 0.0, PATH_PHI_RAD)
    }

    /// Wrist position (r, z) and velocity (ṙ, ż) at `t` (clamped to the path's ends).
    pub fn at(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        let (p, v) = self.legs.at(t);
        ([p[1], p[2]], [v[1], v[2]])
    }

    /// The start (r, z) of the path.
    pub fn start(&self) -> [f64; 2] {
        self.at(0.0).0
    }
}

impl CommandSource for TaskPath {
    fn name(&self) -> &str {
        self.name
    }
    fn duration_s(&self) -> f64 {
        self.legs.duration_s()
    }
    fn command(&mut self, t_s: f64, _sensors: &SensorFrame, _feedback: &HapticFeedback) -> SourceCommand {
        let (p, v) = self.at(t_s);
        SourceCommand::Task(HapticCommand {
            header: SampleHeader::new(ServiceId::Haptic),
            task_position: [self.theta_rad, p[0], p[1], self.phi_rad],
            task_velocity: [0.0, v[0], v[1], 0.0],
            device_pose: [0.0; 4],
            mode: self.mode as u32,
            controller: 0,
            flags: haptic_flags::ENGAGED,
            _reserved: 0,
        })
    }
    fn at_rest(&self, t_s: f64) -> bool {
        let (_, v) = self.at(t_s);
        v[0] == 0.0 && v[1] == 0.0
    }
    fn time_scale(&self, t_s: f64) -> Option<TimeScaleState> {
        Some(TimeScaleState { scale: 1.0, path_time_s: t_s, min_scale: 1.0 })
    }
}

/// Shape of a single-cylinder reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CylinderProfile {
    /// y = y0 + A sin(2π f t) after `start_s` (Fig. 4.11).
    Sine { amplitude_m: f64, frequency_hz: f64, start_s: f64 },
    /// Direction change (Fig. 4.34): minimum-jerk move by `first_m` in `first_s`, then by
    /// `second_m` in `second_s`, then at rest; moves start at `start_s`.
    DirectionChange { start_s: f64, first_m: f64, first_s: f64, second_m: f64, second_s: f64 },
    /// Triangle at constant speed (Fig. 4.33): ±`speed_m_s` legs of `leg_s`, first leg
    /// towards +y, starting at `start_s` (the start of each leg is smoothed over `blend_s`).
    Ramp { speed_m_s: f64, leg_s: f64, legs: u32, start_s: f64, blend_s: f64 },
}

/// A cylinder-space source: one actuator follows a [`CylinderProfile`] about the position it
/// has on the first tick (position mode, Eq. 4.49); the others are held (`CylinderMode::Hold`,
/// spools neutral) — single-DOF tests as in Fig. 4.11, 4.33, 4.34.
#[derive(Clone, Debug, PartialEq)]
pub struct CylinderSource {
    name: &'static str,
    pub actuator: usize,
    pub profile: CylinderProfile,
    duration_s: f64,
    y0: Option<f64>,
    hold: [f64; 4],
}

impl CylinderSource {
    pub fn new(name: &'static str, actuator: usize, profile: CylinderProfile, duration_s: f64) -> Self {
        Self { name, actuator: actuator.min(3), profile, duration_s, y0: None, hold: [0.0; 4] }
    }

    /// Offset from the first-tick position and its rate at `t`.
    pub fn offset(&self, t: f64) -> (f64, f64) {
        match self.profile {
            CylinderProfile::Sine { amplitude_m, frequency_hz, start_s } => {
                if t < start_s {
                    return (0.0, 0.0);
                }
                let w = 2.0 * std::f64::consts::PI * frequency_hz;
                let (s, c) = (w * (t - start_s)).sin_cos();
                (amplitude_m * s, amplitude_m * w * c)
            }
            CylinderProfile::DirectionChange { start_s, first_m, first_s, second_m, second_s } => {
                let t1 = t - start_s;
                if t1 < 0.0 {
                    return (0.0, 0.0);
                }
                if t1 < first_s {
                    let (s, ds) = min_jerk(t1 / first_s);
                    return (first_m * s, first_m * ds / first_s);
                }
                let t2 = t1 - first_s;
                let (s, ds) = min_jerk(t2 / second_s);
                let rate = if t2 < second_s { second_m * ds / second_s } else { 0.0 };
                (first_m + second_m * s, rate)
            }
            CylinderProfile::Ramp { speed_m_s, leg_s, legs, start_s, blend_s } => {
                // integrate a velocity profile that changes sign every leg, blended with
                // minimum-jerk transitions of length blend_s (closed form per leg)
                let t1 = t - start_s;
                if t1 <= 0.0 {
                    return (0.0, 0.0);
                }
                let total = leg_s * f64::from(legs);
                let tc = t1.min(total);
                let k = ((tc / leg_s).floor() as u32).min(legs.saturating_sub(1));
                let sign = |j: u32| if j.is_multiple_of(2) { 1.0 } else { -1.0 };
                // velocity in leg j: ramps from sign(j−1)·v (0 for j = 0) to sign(j)·v over blend
                let vel_int = |j: u32, tau: f64| -> (f64, f64) {
                    let v_from = if j == 0 { 0.0 } else { sign(j - 1) * speed_m_s };
                    let v_to = sign(j) * speed_m_s;
                    if tau < blend_s {
                        let (s, _) = min_jerk(tau / blend_s);
                        // ∫ s dτ for the minimum-jerk s: blend·(2.5τ⁴ − 3τ⁵ + τ⁶) with τ normalised
                        let u = tau / blend_s;
                        let int_s = blend_s * u.powi(4) * (2.5 - 3.0 * u + u * u);
                        (v_from * tau + (v_to - v_from) * int_s, v_from + (v_to - v_from) * s)
                    } else {
                        let u = 1.0;
                        let int_b = blend_s * u * (2.5 - 3.0 + 1.0);
                        (v_from * blend_s + (v_to - v_from) * int_b + v_to * (tau - blend_s), v_to)
                    }
                };
                let mut y = 0.0;
                for j in 0..k {
                    y += vel_int(j, leg_s).0;
                }
                let (dy, v) = vel_int(k, tc - f64::from(k) * leg_s);
                if t1 > total { (y + dy, 0.0) } else { (y + dy, v) }
            }
        }
    }
}

impl CommandSource for CylinderSource {
    fn name(&self) -> &str {
        self.name
    }
    fn duration_s(&self) -> f64 {
        self.duration_s
    }
    fn command(&mut self, t_s: f64, sensors: &SensorFrame, _feedback: &HapticFeedback) -> SourceCommand {
        let i = self.actuator;
        let y0 = match self.y0 {
            Some(y) => y,
            None => {
                self.hold = sensors.position;
                self.y0 = Some(sensors.position[i]);
                sensors.position[i]
            }
        };
        let (dy, v) = self.offset(t_s);
        let mut c = CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position: self.hold,
            velocity: [0.0; 4],
            mode: [CylinderMode::Hold as u32; 4],
        };
        c.position[i] = y0 + dy;
        c.velocity[i] = v;
        c.mode[i] = CylinderMode::Position as u32;
        SourceCommand::Cylinder(c)
    }
    fn at_rest(&self, t_s: f64) -> bool {
        match self.profile {
            CylinderProfile::DirectionChange { start_s, first_s, second_s, .. } => t_s >= start_s + first_s + second_s,
            CylinderProfile::Ramp { leg_s, legs, start_s, .. } => t_s >= start_s + leg_s * f64::from(legs),
            CylinderProfile::Sine { start_s, .. } => t_s < start_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_ends_at_rest() {
        assert_eq!(min_jerk(0.0), (0.0, 0.0));
        let (s, ds) = min_jerk(1.0);
        assert!((s - 1.0).abs() < 1e-15 && ds.abs() < 1e-15);
        assert!((min_jerk(0.5).1 - 1.875).abs() < 1e-12, "peak rate 15/8");
    }

    #[test]
    fn paths_follow_spec_section_4() {
        let e = TaskPath::elbow(1.0);
        assert_eq!(e.duration_s(), 11.0);
        assert_eq!(e.start(), [2.10, 0.60]);
        let (p, _) = e.at(5.0);
        assert!((p[0] - 2.10).abs() < 1e-12 && (p[1] - 0.20).abs() < 1e-12);
        let (p, v) = e.at(10.5);
        assert!((p[0] - 1.40).abs() < 1e-12 && v == [0.0; 2]);
        let a = TaskPath::arc(1.0);
        for k in 0..=50 {
            let (p, _) = a.at(k as f64 * 0.1);
            assert!(((p[0] - 1.70).hypot(p[1] - 0.20) - 0.40).abs() < 1e-12, "on the circle");
        }
        let (p, _) = a.at(5.0);
        assert!((p[0] - 1.70).abs() < 1e-12 && (p[1] - 0.60).abs() < 1e-12);
    }

    #[test]
    fn elbow_and_arc_are_the_scripted_devices() {
        use henre_haptic::paths::ScriptedPath;
        // the same legs: closed-loop's paths (with their hold) and the haptic service's scripted
        // paths (with their lead-in) give the same pose and velocity along the SPEC legs
        for (ours, scripted) in
            [(TaskPath::elbow(1.0), ScriptedPath::elbow(0.0)), (TaskPath::arc(1.0), ScriptedPath::arc(0.0))]
        {
            let mut t = 0.0005;
            while t < scripted.duration_s() {
                let ((p, v), (q, w)) = (ours.at(t), scripted.at(t));
                assert_eq!((p, v), ([q[1], q[2]], [w[1], w[2]]), "{} at {t}", ours.name());
                assert_eq!([ours.theta_rad, ours.phi_rad], [q[0], q[3]]);
                t += 0.0137;
            }
        }
    }

    #[test]
    fn velocities_are_derivatives_of_positions() {
        let paths = [TaskPath::elbow(1.0), TaskPath::arc(1.0)];
        for path in &paths {
            let h = 1e-6;
            let mut t = 0.01;
            while t < path.duration_s() - 0.01 {
                let (p0, _) = path.at(t - h);
                let (p1, _) = path.at(t + h);
                let (_, v) = path.at(t);
                for i in 0..2 {
                    let fd = (p1[i] - p0[i]) / (2.0 * h);
                    assert!((fd - v[i]).abs() < 1e-5, "{} t {t} i {i}: {fd} vs {}", path.name(), v[i]);
                }
                t += 0.0731;
            }
        }
        let profiles = [
            CylinderProfile::Sine { amplitude_m: 0.05, frequency_hz: 0.3, start_s: 0.5 },
            CylinderProfile::DirectionChange {
                start_s: 0.5,
                first_m: -0.02,
                first_s: 1.0,
                second_m: 0.01,
                second_s: 0.6,
            },
            CylinderProfile::Ramp { speed_m_s: 0.03, leg_s: 3.0, legs: 3, start_s: 0.5, blend_s: 0.3 },
        ];
        for prof in profiles {
            let s = CylinderSource::new("t", 1, prof, 12.0);
            let h = 1e-6;
            let mut t = 0.013;
            while t < 11.0 {
                let fd = (s.offset(t + h).0 - s.offset(t - h).0) / (2.0 * h);
                assert!((fd - s.offset(t).1).abs() < 1e-5, "{prof:?} t {t}: {fd} vs {}", s.offset(t).1);
                t += 0.0917;
            }
        }
    }
}
