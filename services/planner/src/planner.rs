//! The planner core: one 1 kHz [`Planner::step`] from the measured [`SensorFrame`] and the
//! operator's [`HapticCommand`] to the supervisor's [`CylinderCommand`] and the operator's
//! [`HapticFeedback`]. Headers are left for the caller to stamp.
//!
//! The step is a pipeline of named stages; each one reads and writes a [`PlannerTrace`]
//! (kept for logs and tests), so a later stage can be added without touching the others:
//!
//! | # | stage | what | thesis |
//! |---|---|---|---|
//! | 1 | [`Planner::measure`] | measured joints Θ = f⁻¹(y) and task pose x_m | Eq. 3.73–3.107, 3.5–3.9 |
//! | 2 | [`Planner::interpret`] | validate the command; engaged + valid → track, else Hold | — |
//! | 3 | [`Planner::synchronise`] | commanded pose x_c: starts at x_m, catches up with the handle x_h at ≤ `sync_speed` (bumpless) | DESIGN §1 |
//! | 4 | *virtual fixtures* | **extension point (issue 7, §7.4)**: trench depth/grade, known objects; edit x_c, v_c and set `constraint_bits::FIXTURE` | Fig. 7.15 |
//! | 5 | [`Planner::constrain`] | constrained IK of x_c → Θ_d, achievable x_b, active limits; constrained velocity mapping of v_c | §3.2.4, Eq. 3.47–3.65, Fig. 3.6–3.7 |
//! | 6 | *impedance shaping* | **extension point (issue 7)**: β (Eq. 7.9–7.11) on v_dc from the bucket-force estimate (Ch. 5, Eq. 5.36–5.38); today β = 1 | Eq. 7.9–7.11 |
//! | 7 | [`Planner::to_cylinder`] | y_d = f(Θ_d), v_d = (∂y/∂θ) Θ̇_d, saturated; position (Eq. 4.49) or rate mode | Eq. 3.76–3.122, 4.49 |
//! | 8 | [`Planner::feedback`] | virtual coupling F_h = −k_h (x_h − x_b), active constraints, SYNCED | Eq. 7.2 |
//!
//! Stage 6 note: the shaped command of Eq. 7.11 is v″_dc = β v_dc with v_dc the *full*
//! cylinder command including the position term. With [`CylinderLaw::Position`] the position
//! term is added by the supervisor (Eq. 4.49), so shaping there means scaling `v_d` and the
//! supervisor's K_p (or sending rate mode with v_dc computed here from the measured y, which
//! [`PlannerTrace::measured_actuators`] makes available). Passivity (§7.5) and the direct
//! force feed-forward (Eq. 7.5) act on the haptic side and fill `feedforward_force` in stage 8.
//!
//! Task velocities at the interface (`HapticCommand::task_velocity`) are `[θ̇ (rad/s), ṙ, ż, φ̇]`;
//! inside, the machine's convention `[v_θ = r θ̇ (m/s), ṙ, ż, φ̇]` is used for the velocity
//! mapping. Coupling forces are `[F_θ tangential (N), F_r, F_z (N), τ_φ (N·m)]`.
//!
//! Safety: an invalid sensor frame or command (schema, NaN, unknown mode or controller, a task
//! speed beyond `max_task_speed`), a pose the linkage cannot assemble or an IK failure yields
//! `CylinderMode::Hold` on every actuator (spools neutral in the supervisor) at the measured (or
//! last valid) positions, a counted fault and a re-synchronisation from the measured pose. A
//! handle that is not engaged, or `MotionMode::Hold`, gives Hold without a fault. `step` never
//! panics and never allocates.

use henre_machine::{ControlPoint, GradientIk, Machine, TaskPose, wrap_angle};
use henre_shared_types::{
    CylinderCommand, CylinderMode, HapticCommand, HapticFeedback, MotionMode, SampleHeader, SensorFrame, ServiceId,
    feedback_flags, haptic_flags, sensor_bits,
};

use crate::config::{CylinderLaw, IkMethod, PlannerConfig, PlannerConfigError};

/// Why a planner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Config(#[from] PlannerConfigError),
    #[error("planner: gradient IK: {0}")]
    Ik(#[from] henre_machine::GradientIkConfigError),
}

/// Faults counted since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlannerFaults {
    /// Sensor frames rejected (schema, position not valid or not finite, linkage cannot assemble).
    pub sensor: u64,
    /// Haptic commands rejected (schema, NaN, codes, task speed out of range).
    pub command: u64,
    /// Cycles where the IK or the cylinder maps gave no finite answer.
    pub kinematics: u64,
}

impl PlannerFaults {
    pub fn total(&self) -> u64 {
        self.sensor + self.command + self.kinematics
    }
}

/// What the planner is doing this cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlannerState {
    /// Holding: no (valid, engaged) command, or a fault.
    #[default]
    Hold,
    /// Engaged in position mode, commanded pose still catching up with the handle.
    Synchronising,
    /// Engaged, the commanded pose is the handle's (SYNCED).
    Tracking,
    /// Engaged in resolved rate mode.
    Rate,
}

/// Internals of the last cycle, per stage (task arrays `[θ, r, z, φ]`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlannerTrace {
    pub state: PlannerState,
    /// Stage 1: measured actuators `[θ1, y2, y3, y4]`, joints Θ and task pose x_m.
    pub measured_actuators: [f64; 4],
    pub measured_joints: [f64; 4],
    pub measured_pose: [f64; 4],
    /// Stage 3: commanded pose x_c and velocity v_c (θ̇ in rad/s).
    pub commanded_pose: [f64; 4],
    pub commanded_velocity: [f64; 4],
    /// Stage 5: desired joints Θ_d, achievable pose x_b, achievable task velocity
    /// `[v_θ (m/s), ṙ, ż, φ̇]`, joint rates Θ̇_d.
    pub joints_d: [f64; 4],
    pub achievable_pose: [f64; 4],
    pub achievable_velocity: [f64; 4],
    pub joint_rates_d: [f64; 4],
    /// Active constraint bits (IK ∪ velocity mapping ∪ fixtures).
    pub active_constraints: u32,
    /// IK iterations used (0 for the closed form).
    pub ik_iterations: u32,
    /// Stage 6: β for (r, z) and φ.
    pub beta: [f64; 2],
}

/// The planner. See the module docs.
pub struct Planner {
    machine: Machine,
    config: PlannerConfig,
    gradient: Option<GradientIk>,
    /// Engaged in position mode with this control point; `None` = not synchronised.
    engaged: Option<ControlPoint>,
    x_c: [f64; 4],
    last_actuators: Option<[f64; 4]>,
    faults: PlannerFaults,
    trace: PlannerTrace,
}

/// Outcome of stage 2.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Intent {
    Hold,
    Invalid,
    Position(ControlPoint),
    Rate(ControlPoint),
}

impl Planner {
    /// Build from a validated config and the machine description. May allocate; `step` won't.
    pub fn new(config: &PlannerConfig, machine: &Machine) -> Result<Self, PlannerError> {
        config.validate()?;
        let gradient = match config.ik {
            IkMethod::Gradient => Some(GradientIk::new(config.gradient.to_machine())?),
            IkMethod::ClosedForm => None,
        };
        Ok(Self {
            machine: machine.clone(),
            config: config.clone(),
            gradient,
            engaged: None,
            x_c: [0.0; 4],
            last_actuators: None,
            faults: PlannerFaults::default(),
            trace: PlannerTrace { beta: [1.0, 1.0], ..PlannerTrace::default() },
        })
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    pub fn machine(&self) -> &Machine {
        &self.machine
    }

    pub fn faults(&self) -> PlannerFaults {
        self.faults
    }

    /// Internals of the last cycle.
    pub fn trace(&self) -> &PlannerTrace {
        &self.trace
    }

    /// Forget the synchronisation: the next engaged cycle starts again from the measured pose.
    pub fn reset(&mut self) {
        self.engaged = None;
        if let Some(g) = self.gradient.as_mut() {
            g.reset();
        }
    }

    /// One 1 kHz cycle.
    pub fn step(&mut self, sensors: &SensorFrame, haptic: &HapticCommand) -> (CylinderCommand, HapticFeedback) {
        self.trace.beta = [1.0, 1.0];
        self.trace.active_constraints = 0;
        self.trace.ik_iterations = 0;
        // 1 — measure
        if !self.measure(sensors, haptic) {
            self.faults.sensor += 1;
            return self.hold();
        }
        // 2 — interpret
        let point = match self.interpret(haptic) {
            Intent::Hold => return self.hold(),
            Intent::Invalid => {
                self.faults.command += 1;
                return self.hold();
            }
            Intent::Rate(point) => return self.rate(haptic, point),
            Intent::Position(point) => point,
        };
        // 3 — synchronise
        let synced = self.synchronise(haptic, point);
        // 4 — virtual fixtures (issue 7, §7.4): no fixture yet; x_c / v_c pass unchanged.
        // 5 — constrained IK and velocity
        if !self.constrain(point) {
            self.faults.kinematics += 1;
            return self.hold();
        }
        // 6 — impedance shaping (issue 7, Eq. 7.9–7.11): β = 1.
        // 7 — cylinder space
        let Some(cylinder) = self.to_cylinder() else {
            self.faults.kinematics += 1;
            return self.hold();
        };
        self.trace.state = if synced { PlannerState::Tracking } else { PlannerState::Synchronising };
        // 8 — feedback
        let fb = self.feedback(haptic, synced);
        (cylinder, fb)
    }

    /// Stage 1: measured actuators → joints → task pose of the point the command asks for.
    /// `false` if the frame is invalid (fault).
    fn measure(&mut self, sensors: &SensorFrame, haptic: &HapticCommand) -> bool {
        if sensors.validate().is_err() || sensors.valid & sensor_bits::POSITION == 0 {
            return false;
        }
        let Ok(joints) = self.machine.joints_from_actuators(&sensors.position) else { return false };
        let point = control_point(haptic.flags);
        let pose = self.machine.forward(&joints, point);
        self.trace.measured_actuators = sensors.position;
        self.trace.measured_joints = joints;
        self.trace.measured_pose = pose.to_array();
        self.last_actuators = Some(sensors.position);
        true
    }

    /// Stage 2: what the command asks for.
    fn interpret(&self, h: &HapticCommand) -> Intent {
        if h.validate().is_err() {
            return Intent::Invalid;
        }
        let fast = (0..4).any(|i| h.task_velocity[i].abs() > self.config.max_task_speed[i]);
        if fast {
            return Intent::Invalid;
        }
        if h.flags & haptic_flags::ENGAGED == 0 {
            return Intent::Hold;
        }
        let point = control_point(h.flags);
        match MotionMode::from_u32(h.mode) {
            Some(MotionMode::Position) => Intent::Position(point),
            Some(MotionMode::Rate) => Intent::Rate(point),
            Some(MotionMode::Hold) => Intent::Hold,
            None => Intent::Invalid,
        }
    }

    /// Stage 3: the commanded pose x_c. On engagement (or a change of control point) it starts
    /// at the measured pose; each cycle it moves with the handle's velocity plus a catch-up
    /// towards the handle's pose bounded by `sync_speed`, so it reaches x_h without a step and
    /// then equals it. Returns whether x_c = x_h (SYNCED).
    fn synchronise(&mut self, h: &HapticCommand, point: ControlPoint) -> bool {
        let dt = self.config.period_s;
        // on engagement x_c is the measured pose *now*: no velocity advance in this cycle
        let mut advance = dt;
        if self.engaged != Some(point) {
            advance = 0.0;
            self.x_c = self.trace.measured_pose;
            self.engaged = Some(point);
            if let Some(g) = self.gradient.as_mut() {
                g.set_previous(self.trace.measured_joints);
            }
        }
        let mut synced = true;
        let mut v_c = [0.0; 4];
        for i in 0..4 {
            let predicted = self.x_c[i] + h.task_velocity[i] * advance;
            let mut e = h.task_position[i] - predicted;
            if i == 0 || i == 3 {
                e = wrap_angle(e);
            }
            let lim = self.config.sync_speed[i] * dt;
            let step = e.clamp(-lim, lim);
            if step != e {
                synced = false;
            }
            // exactly x_h once within reach (no residual from the wrap)
            self.x_c[i] = if step == e { h.task_position[i] } else { predicted + step };
            v_c[i] = h.task_velocity[i] + step / dt;
        }
        self.trace.commanded_pose = self.x_c;
        self.trace.commanded_velocity = v_c;
        synced
    }

    /// Stage 5: constrained IK of x_c and the constrained velocity mapping of v_c at Θ_d.
    /// `false` if no finite answer.
    fn constrain(&mut self, point: ControlPoint) -> bool {
        let target = TaskPose::from_array(self.x_c);
        let sol = match self.gradient.as_mut() {
            Some(g) => g.solve(&self.machine, &target, point),
            None => self.machine.constrained_inverse(&target, point),
        };
        let Ok(sol) = sol else { return false };
        let v = self.trace.commanded_velocity;
        let v_task = [sol.pose.r * v[0], v[1], v[2], v[3]];
        // Limits that will be active at the end of this step (x_c + v_c dt) hold their joint
        // before the integration carries it past (Fig. 3.6–3.7).
        let dt = self.config.period_s;
        let ahead = TaskPose::new(
            self.x_c[0] + v[0] * dt,
            self.x_c[1] + v[1] * dt,
            self.x_c[2] + v[2] * dt,
            self.x_c[3] + v[3] * dt,
        );
        let hint = self.machine.constrained_inverse(&ahead, point).map(|s| s.active).unwrap_or(sol.active);
        let cv = self.machine.constrained_joint_velocity(&sol.joints, &v_task, point, hint);
        let finite = sol.joints.iter().chain(cv.joint_velocity.iter()).all(|x| x.is_finite());
        if !finite {
            return false;
        }
        self.trace.joints_d = sol.joints;
        self.trace.achievable_pose = sol.pose.to_array();
        self.trace.achievable_velocity = cv.task_velocity;
        self.trace.joint_rates_d = cv.joint_velocity;
        self.trace.active_constraints |= sol.active | cv.active;
        self.trace.ik_iterations = sol.iterations;
        true
    }

    /// Stage 7: desired joints and rates → cylinder command.
    fn to_cylinder(&mut self) -> Option<CylinderCommand> {
        let q = self.trace.joints_d;
        let y_d = self.machine.actuators_from_joints(&q);
        let mut v_d = self.machine.actuator_rates_from_joint_rates(&q, &self.trace.joint_rates_d);
        for i in 0..4 {
            let lim = self.config.max_actuator_speed[i];
            v_d[i] = v_d[i] * self.trace.beta[if i == 3 { 1 } else { 0 }];
            v_d[i] = v_d[i].clamp(-lim, lim);
        }
        if !y_d.iter().chain(v_d.iter()).all(|x| x.is_finite()) {
            return None;
        }
        let mode = match self.config.cylinder_law {
            CylinderLaw::Position => CylinderMode::Position,
            CylinderLaw::Rate => CylinderMode::Rate,
        } as u32;
        Some(CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position: y_d,
            velocity: v_d,
            mode: [mode; 4],
        })
    }

    /// Stage 8: the virtual coupling towards the achievable pose x_b (Eq. 7.2).
    fn feedback(&self, h: &HapticCommand, synced: bool) -> HapticFeedback {
        let x_b = self.trace.achievable_pose;
        let k = self.config.coupling_stiffness;
        let e = [
            x_b[1] * wrap_angle(h.task_position[0] - x_b[0]),
            h.task_position[1] - x_b[1],
            h.task_position[2] - x_b[2],
            wrap_angle(h.task_position[3] - x_b[3]),
        ];
        let mut f = [0.0; 4];
        for i in 0..4 {
            f[i] = -k[i] * e[i];
        }
        HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            coupling_force: f,
            bucket_pose: x_b,
            bucket_force: [0.0; 3],
            feedforward_force: [0.0; 3],
            beta: self.trace.beta,
            active_constraints: self.trace.active_constraints,
            flags: if synced { feedback_flags::SYNCED } else { 0 },
        }
    }

    /// Resolved rate mode: v_h mapped through the constrained Jacobian at the measured pose;
    /// the cylinders get rate mode (v_dc = v_d); x_b is the measured pose, no coupling force.
    fn rate(&mut self, h: &HapticCommand, point: ControlPoint) -> (CylinderCommand, HapticFeedback) {
        self.engaged = None; // position mode re-synchronises when it returns
        let q = self.trace.measured_joints;
        let pose = self.machine.forward(&q, point);
        let v = h.task_velocity;
        let v_task = [pose.r * v[0], v[1], v[2], v[3]];
        let cv = self.machine.constrained_joint_velocity(&q, &v_task, point, 0);
        let mut v_d = self.machine.actuator_rates_from_joint_rates(&q, &cv.joint_velocity);
        for i in 0..4 {
            let lim = self.config.max_actuator_speed[i];
            v_d[i] = v_d[i].clamp(-lim, lim);
        }
        if !v_d.iter().all(|x| x.is_finite()) {
            self.faults.kinematics += 1;
            return self.hold();
        }
        self.trace.state = PlannerState::Rate;
        self.trace.commanded_pose = pose.to_array();
        self.trace.commanded_velocity = v;
        self.trace.joints_d = q;
        self.trace.achievable_pose = pose.to_array();
        self.trace.achievable_velocity = cv.task_velocity;
        self.trace.joint_rates_d = cv.joint_velocity;
        self.trace.active_constraints = cv.active;
        let cmd = CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position: self.trace.measured_actuators,
            velocity: v_d,
            mode: [CylinderMode::Rate as u32; 4],
        };
        let fb = HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            bucket_pose: pose.to_array(),
            beta: self.trace.beta,
            active_constraints: cv.active,
            flags: feedback_flags::SYNCED,
            ..HapticFeedback::default()
        };
        (cmd, fb)
    }

    /// Hold every actuator at the measured (or last valid) position and forget the
    /// synchronisation (after a fault or a disengagement the next engagement starts from the
    /// measured pose again).
    fn hold(&mut self) -> (CylinderCommand, HapticFeedback) {
        self.reset();
        self.trace.state = PlannerState::Hold;
        let position = self.last_actuators.unwrap_or([0.0; 4]);
        let cmd = CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position,
            velocity: [0.0; 4],
            mode: [CylinderMode::Hold as u32; 4],
        };
        let mut pose = self.trace.measured_pose;
        if !pose.iter().all(|v| v.is_finite()) {
            pose = [0.0; 4];
        }
        let fb = HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            bucket_pose: pose,
            beta: [1.0, 1.0],
            ..HapticFeedback::default()
        };
        (cmd, fb)
    }
}

#[inline]
fn control_point(flags: u32) -> ControlPoint {
    if flags & haptic_flags::DISTAL != 0 { ControlPoint::Distal } else { ControlPoint::Proximal }
}

/// Wrap a task pose's angles (θ, φ) to (−π, π].
#[inline]
pub fn wrap_task_angles(x: [f64; 4]) -> [f64; 4] {
    [wrap_angle(x[0]), x[1], x[2], wrap_angle(x[3])]
}
