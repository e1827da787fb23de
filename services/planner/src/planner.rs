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
//! | 8 | [`Planner::feedback`] | virtual coupling F_h = −k_h (x_h − x_b) towards the measured (default) or achievable pose, + direct force feed-forward, saturated; active constraints, SYNCED | Eq. 7.2, 7.5 |
//!
//! Stage 6: the shaped command of Eq. 7.11 is v″_dc = β v_dc with v_dc the *full* corrected
//! command including the position term. β is computed in task space from v_dc = v_b + k_p
//! (x_b − x_m) (Eq. 7.1) and F_e (the pressure estimate of stage 1, or the load cell); with
//! [`CylinderLaw::Position`] the supervisor adds the position term (Eq. 4.49), so stage 7 sends
//! y″_d = y + β (y_d − y) and v″_d = β v_d, which scales the supervisor's whole v_dc by β.
//! Stage 7b (after `to_cylinder`): the environment-port energy observer and β2 (§7.5,
//! `Planner::dampen_environment`), active with PASSIVITY + FORCE_FEEDFORWARD; β1 stays on the haptic
//! side. The direct force feed-forward (Eq. 7.5) is added
//! here in stage 8 when the command asks for it.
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

use henre_force::{BucketForceEstimator, ForceError, ForceParams, LoadCell, WrenchPoint};
use henre_haptic::passivity::{EnvironmentPort, HumanPort, PassivityObserver};
use henre_machine::{ControlPoint, GradientIk, Machine, TaskPose, wrap_angle};
use henre_shared_types::{
    CylinderCommand, CylinderMode, HapticCommand, HapticFeedback, MotionMode, SampleHeader, SensorFrame, ServiceId,
    ShapingController, constraint_bits, feedback_flags, haptic_flags, sensor_bits,
};

use crate::config::{CouplingTarget, CylinderLaw, IkMethod, PassivityPort, PlannerConfig, PlannerConfigError};
use crate::shaping::{ForceSource, shaping_factors};

/// Why a planner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Config(#[from] PlannerConfigError),
    #[error("planner: gradient IK: {0}")]
    Ik(#[from] henre_machine::GradientIkConfigError),
    #[error("planner: bucket force estimator: {0}")]
    Estimator(#[from] ForceError),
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
    /// Stage 1: filtered rod speeds `[θ̇1, ẏ2, ẏ3, ẏ4]` and the pressure-based estimate F̂_e
    /// `[F_r, F_z, τ_φ]` (zero when the pressures are not valid; see `estimate_valid`).
    pub actuator_rates: [f64; 4],
    pub force_estimate: [f64; 3],
    pub estimate_valid: bool,
    /// Stage 4: a fixture edited the target this cycle.
    pub fixture_active: bool,
    /// Stage 6: the controller in force, the force F_e it used, the corrected task velocity
    /// v_dc `[ṙ, ż, φ̇]` (Eq. 7.1) and β for (r, z) and φ.
    pub controller: u32,
    pub shaping_force: [f64; 3],
    /// τ_φ of `shaping_force` about the command's control point: what β_φ uses (N·m).
    pub shaping_torque_nm: f64,
    pub v_dc: [f64; 3],
    pub beta: [f64; 2],
    /// Stage 7b (§7.5): the environment-port controller acted on this cycle's command
    /// (PASSIVITY + FORCE_FEEDFORWARD), β2 (m/(N·s)), the observed energy W before and V_s after
    /// the damping (J), and the rod-speed reduction applied `[·, boom, stick, bucket]` (m/s).
    pub passivity_active: bool,
    pub beta2: f64,
    pub passivity_observed_j: f64,
    pub passivity_energy_j: f64,
    pub passivity_dv: [f64; 4],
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
    /// Rod-speed filter: previous measured actuators (`None` = restart).
    rate_prev: Option<[f64; 4]>,
    estimator: BucketForceEstimator,
    load_cell: LoadCell,
    faults: PlannerFaults,
    trace: PlannerTrace,
    /// Energy observer + β2 on the environment port (§7.5).
    observer: PassivityObserver,
    /// The coupling force sent last cycle (what the operator holds against), task units.
    last_coupling: [f64; 4],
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
        let params = match &config.force_params {
            Some(p) => p.clone(),
            None => ForceParams::from_machine(machine, Default::default()),
        };
        let estimator = BucketForceEstimator::new(machine, &params, &config.estimator)?;
        Ok(Self {
            machine: machine.clone(),
            config: config.clone(),
            gradient,
            engaged: None,
            x_c: [0.0; 4],
            last_actuators: None,
            rate_prev: None,
            estimator,
            load_cell: LoadCell::new(machine),
            faults: PlannerFaults::default(),
            trace: PlannerTrace { beta: [1.0, 1.0], ..PlannerTrace::default() },
            observer: PassivityObserver::new(&config.passivity.observer_config()),
            last_coupling: [0.0; 4],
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

    /// The bucket force estimator (its faults and the pieces of the last estimate).
    pub fn estimator(&self) -> &BucketForceEstimator {
        &self.estimator
    }

    /// The environment-port energy observer (V_s, its minimum, the energy dissipated by β2).
    pub fn passivity(&self) -> &PassivityObserver {
        &self.observer
    }

    /// Forget the synchronisation: the next engaged cycle starts again from the measured pose
    /// (and the energy observer from V_s(0)).
    pub fn reset(&mut self) {
        self.engaged = None;
        self.observer.reset();
        self.last_coupling = [0.0; 4];
        if let Some(g) = self.gradient.as_mut() {
            g.reset();
        }
    }

    /// One 1 kHz cycle.
    pub fn step(&mut self, sensors: &SensorFrame, haptic: &HapticCommand) -> (CylinderCommand, HapticFeedback) {
        self.trace.beta = [1.0, 1.0];
        self.trace.active_constraints = 0;
        self.trace.ik_iterations = 0;
        self.trace.fixture_active = false;
        self.trace.v_dc = [0.0; 3];
        self.trace.passivity_active = false;
        self.trace.beta2 = 0.0;
        self.trace.passivity_dv = [0.0; 4];
        // 1 — measure (+ rod speeds and the bucket force estimate)
        if !self.measure(sensors, haptic) {
            self.faults.sensor += 1;
            self.rate_prev = None;
            self.trace.force_estimate = [0.0; 3];
            self.trace.estimate_valid = false;
            return self.hold();
        }
        self.estimate(sensors);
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
        // 4 — virtual fixtures (§7.4) on a copy of x_c, v_c (x_c itself keeps following the handle)
        let mut target = self.x_c;
        let mut v_target = self.trace.commanded_velocity;
        if !self.config.fixtures.is_empty()
            && self.config.fixtures.apply(&mut target, &mut v_target, point, self.machine.dh.a4_m)
        {
            self.trace.fixture_active = true;
            self.trace.active_constraints |= constraint_bits::FIXTURE;
        }
        // 5 — constrained IK and velocity
        if !self.constrain(point, target, v_target) {
            self.faults.kinematics += 1;
            return self.hold();
        }
        // 6 — impedance shaping (Eq. 7.9–7.11)
        self.shape(haptic, true);
        // 7 — cylinder space
        let Some(mut cylinder) = self.to_cylinder() else {
            self.faults.kinematics += 1;
            return self.hold();
        };
        // 7b — environment-port passivity (§7.5): observer, β2 on the rod speeds
        self.dampen_environment(haptic, &mut cylinder);
        self.trace.state = if synced { PlannerState::Tracking } else { PlannerState::Synchronising };
        // 8 — feedback
        let fb = self.feedback(haptic, synced);
        self.last_coupling = fb.coupling_force;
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

    /// Stage 1b: rod speeds from the filtered difference of the measured actuators, and the
    /// pressure-based estimate F̂_e (Eq. 5.36–5.38) at the measured joints.
    fn estimate(&mut self, sensors: &SensorFrame) {
        let y = sensors.position;
        let dt = self.config.period_s;
        let alpha = dt / (self.config.rate_filter_s + dt);
        match self.rate_prev {
            Some(prev) => {
                for i in 0..4 {
                    let raw = (y[i] - prev[i]) / dt;
                    self.trace.actuator_rates[i] += alpha * (raw - self.trace.actuator_rates[i]);
                }
            }
            None => self.trace.actuator_rates = [0.0; 4],
        }
        self.rate_prev = Some(y);
        let q = self.trace.measured_joints;
        let w = self.estimator.estimate(sensors, &q, &self.trace.actuator_rates);
        self.trace.force_estimate = w;
        self.trace.estimate_valid = self.estimator.trace().valid;
        let cell = (self.config.shaping.force_source == ForceSource::LoadCell
            && sensors.valid & sensor_bits::LOAD_CELL != 0)
            .then_some(&sensors.load_cell_n);
        self.trace.shaping_force = self.shaping_force(cell);
    }

    /// F_e for shaping, feed-forward and the feedback's `bucket_force` from the configured
    /// source, at the estimator's `estimator.point` (default the tip). The load cell (readings in
    /// the simulated plant's stick-frame convention, [`LoadCell::stick_frame_force`]) gives
    /// F_r, F_z; τ_φ stays the pressure estimate's.
    fn shaping_force(&self, sensors_load_cell: Option<&[f64; 3]>) -> [f64; 3] {
        let est = self.trace.force_estimate;
        if let Some(cell) = sensors_load_cell
            && let Some(c) = self.load_cell.stick_frame_force(&self.trace.measured_joints, cell)
            && c.iter().all(|v| v.is_finite())
        {
            return [c[0], c[1], est[2]];
        }
        est
    }

    /// τ_φ of `f` (a wrench at the estimator's point) about the control point `point`: the
    /// moment that pairs with the φ̇ of v_dc (power τ φ̇ at a fixed control point). With the wrist
    /// as control point and the estimate at the tip, the tip force adds its lever:
    /// τ_wrist = τ_tip + a4 (F_r sin φ − F_z cos φ) (the tip is P03 − a4 (cos φ, sin φ)). Without
    /// it a bucket curl that drives the tip into an object is not seen by β_φ at all (the soil's
    /// torque about the tip is small) and the machine pushes on to the relief pressure.
    fn torque_about(&self, f: &[f64; 3], point: ControlPoint) -> f64 {
        let lever = |p: ControlPoint| match p {
            ControlPoint::Proximal => 0.0,
            ControlPoint::Distal => self.machine.dh.a4_m,
        };
        let from = match self.config.estimator.point {
            WrenchPoint::Wrist => ControlPoint::Proximal,
            WrenchPoint::Tip => ControlPoint::Distal,
        };
        let a = lever(from) - lever(point);
        if a == 0.0 {
            return f[2];
        }
        // θ2 + θ3 + θ4 = φ + π: the Jacobian's row of θ4, −a4 sin(θ234) F_r + a4 cos(θ234) F_z
        let q = &self.trace.measured_joints;
        let (s24, c24) = (q[1] + q[2] + q[3]).sin_cos();
        f[2] + a * (-s24 * f[0] + c24 * f[1])
    }

    /// Stage 6: the controller in force, v_dc = v_b + k_p (x_b − x_m) (Eq. 7.1) in (r, z, φ),
    /// and β (Eq. 7.10). `position_term`: false in rate mode (v_dc = v_b).
    fn shape(&mut self, h: &HapticCommand, position_term: bool) {
        let controller = self.config.shaping.resolve(h.controller);
        self.trace.controller = controller as u32;
        let kp = if position_term { self.config.shaping.position_gain_per_s } else { 0.0 };
        let (xb, xm, vb) = (self.trace.achievable_pose, self.trace.measured_pose, self.trace.achievable_velocity);
        let v_dc = [vb[1] + kp * (xb[1] - xm[1]), vb[2] + kp * (xb[2] - xm[2]), vb[3] + kp * wrap_angle(xb[3] - xm[3])];
        self.trace.v_dc = v_dc;
        let sf = self.trace.shaping_force;
        let f_e = [sf[0], sf[1], self.torque_about(&sf, control_point(h.flags))];
        self.trace.shaping_torque_nm = f_e[2];
        self.trace.beta = if controller == ShapingController::Off {
            [1.0, 1.0]
        } else {
            shaping_factors(&self.config.shaping, controller, &v_dc, &f_e)
        };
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
    fn constrain(&mut self, point: ControlPoint, x_t: [f64; 4], v: [f64; 4]) -> bool {
        let target = TaskPose::from_array(x_t);
        let sol = match self.gradient.as_mut() {
            Some(g) => g.solve(&self.machine, &target, point),
            None => self.machine.constrained_inverse(&target, point),
        };
        let Ok(sol) = sol else { return false };
        let v_task = [sol.pose.r * v[0], v[1], v[2], v[3]];
        // Limits that will be active at the end of this step (x_c + v_c dt) hold their joint
        // before the integration carries it past (Fig. 3.6–3.7).
        let dt = self.config.period_s;
        let ahead = TaskPose::new(x_t[0] + v[0] * dt, x_t[1] + v[1] * dt, x_t[2] + v[2] * dt, x_t[3] + v[3] * dt);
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

    /// Stage 7: desired joints and rates → cylinder command. Shaping (Eq. 7.11) scales the
    /// whole corrected command of the supervisor's law v_dc = v_d + K_p (y_d − y) (Eq. 4.49)
    /// by sending y″_d = y + β (y_d − y) and v″_d = β v_d: boom and stick with β_rz, the bucket
    /// with β_φ, the swing unshaped (β is a task-space factor; per cylinder this is exact when
    /// β_rz = β_φ, and keeps β = 0 a stall at the measured position).
    fn to_cylinder(&mut self) -> Option<CylinderCommand> {
        let q = self.trace.joints_d;
        let mut y_d = self.machine.actuators_from_joints(&q);
        let mut v_d = self.machine.actuator_rates_from_joint_rates(&q, &self.trace.joint_rates_d);
        let y = self.trace.measured_actuators;
        for i in 0..4 {
            let lim = self.config.max_actuator_speed[i];
            let b = match i {
                0 => 1.0,
                3 => self.trace.beta[1],
                _ => self.trace.beta[0],
            };
            if b != 1.0 {
                y_d[i] = y[i] + b * (y_d[i] - y[i]);
                v_d[i] *= b;
            }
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

    /// Stage 7b: the energy observer of the scaled two-port (Eq. 7.27) and the environment
    /// port's adaptive damping β2 (Eq. 7.28). Human port: v′_h = the commanded task velocity
    /// (`[r θ̇, ṙ, ż, φ̇]`) and f′_h = −(the coupling force sent last cycle), the force the
    /// operator holds against the display. Environment port per cylinder (boom, stick, bucket):
    /// ẏ (filtered) and f from [`PassivityPort`]. If the predicted energy W goes negative and
    /// the command sets PASSIVITY + FORCE_FEEDFORWARD, each rod speed command is reduced by
    /// β2 f_i; what the speed saturation cut off is booked back into V_s
    /// ([`PassivityObserver::adjust`]). Without valid pressures the observer is not stepped.
    fn dampen_environment(&mut self, h: &HapticCommand, cylinder: &mut CylinderCommand) {
        let est = *self.estimator.trace();
        if !self.trace.estimate_valid || !est.valid {
            return;
        }
        let want = haptic_flags::PASSIVITY | haptic_flags::FORCE_FEEDFORWARD;
        let active = h.flags & want == want;
        self.observer.set_enabled(active);
        let r = h.task_position[1];
        let v = h.task_velocity;
        let fc = self.last_coupling;
        let human = HumanPort { velocity: [r * v[0], v[1], v[2], v[3]], force: [-fc[0], -fc[1], -fc[2], -fc[3]] };
        let mut rates = self.trace.actuator_rates;
        rates[0] = 0.0;
        let env = match self.config.passivity.port {
            PassivityPort::Cylinder => EnvironmentPort::cylinder(
                rates,
                est.hydraulic_force_n,
                est.gravity_force_n,
                est.friction_force_n,
                self.config.passivity.friction_credit,
            ),
            PassivityPort::EndEffector => {
                let mut f = [0.0; 4];
                for i in 1..4 {
                    f[i] = est.exogenous_torque_nm[i] / est.actuator_jacobian[i];
                }
                EnvironmentPort { velocity: rates, force: f }
            }
        };
        let mut env = env;
        env.force[0] = 0.0;
        let out = self.observer.step(&human, &env, self.config.period_s);
        self.trace.passivity_active = active;
        self.trace.beta2 = out.beta2;
        self.trace.passivity_observed_j = out.observed_j;
        if out.beta2 > 0.0 {
            let mut applied = 0.0;
            let mut intended = 0.0;
            for i in 1..4 {
                let lim = self.config.max_actuator_speed[i];
                let before = cylinder.velocity[i];
                let after = (before - out.beta2 * env.force[i]).clamp(-lim, lim);
                cylinder.velocity[i] = after;
                self.trace.passivity_dv[i] = after - before;
                applied += (before - after) * env.force[i];
                intended += out.beta2 * env.force[i] * env.force[i];
            }
            self.observer.adjust_environment((applied - intended) * self.config.period_s);
        }
        self.trace.passivity_energy_j = self.observer.energy_j();
    }

    /// Stage 8: the virtual coupling towards x_b (Eq. 7.2): the measured pose or the achievable
    /// one ([`CouplingTarget`]).
    fn feedback(&self, h: &HapticCommand, synced: bool) -> HapticFeedback {
        let x_b = match self.config.coupling_target {
            CouplingTarget::Measured => self.trace.measured_pose,
            CouplingTarget::Achievable => self.trace.achievable_pose,
        };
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
        // direct force feed-forward (Eq. 7.5/7.8): the reaction of the bucket force
        let f_e = self.trace.shaping_force;
        let mut ff = [0.0; 3];
        if h.flags & haptic_flags::FORCE_FEEDFORWARD != 0 {
            for i in 0..3 {
                ff[i] = -self.config.feedforward_gain * f_e[i];
                f[i + 1] += ff[i];
            }
        }
        saturate_coupling(&mut f, self.config.coupling_force_limit_n, self.config.coupling_torque_limit_nm);
        HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            coupling_force: f,
            bucket_pose: x_b,
            bucket_force: f_e,
            feedforward_force: ff,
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
        self.trace.achievable_pose = pose.to_array();
        self.trace.achievable_velocity = cv.task_velocity;
        self.shape(h, false);
        for i in 0..4 {
            let lim = self.config.max_actuator_speed[i];
            let b = match i {
                0 => 1.0,
                3 => self.trace.beta[1],
                _ => self.trace.beta[0],
            };
            v_d[i] = (b * v_d[i]).clamp(-lim, lim);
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
            bucket_force: self.trace.shaping_force,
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
        let mut force = self.trace.shaping_force;
        if !force.iter().all(|v| v.is_finite()) {
            force = [0.0; 3];
        }
        let fb = HapticFeedback {
            header: SampleHeader::new(ServiceId::Planner),
            bucket_pose: pose,
            bucket_force: force,
            beta: [1.0, 1.0],
            ..HapticFeedback::default()
        };
        (cmd, fb)
    }
}

/// Saturate the coupling force at the device's limits: ‖[F_θ, F_r, F_z]‖ ≤ `force_limit`
/// (direction kept) and |τ_φ| ≤ `torque_limit`. Non-finite forces become zero.
#[inline]
pub fn saturate_coupling(f: &mut [f64; 4], force_limit: f64, torque_limit: f64) {
    if !f.iter().all(|v| v.is_finite()) {
        *f = [0.0; 4];
        return;
    }
    let n = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
    if n > force_limit {
        let s = force_limit / n;
        f[0] *= s;
        f[1] *= s;
        f[2] *= s;
    }
    f[3] = f[3].clamp(-torque_limit, torque_limit);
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
