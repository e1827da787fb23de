//! Fixed-size IPC samples exchanged between the HEnRE services over iceoryx2, and the topic
//! names (DESIGN §1–2).
//!
//! Every sample is `#[repr(C)]`, `Copy`, pointer-free and [`ZeroCopySend`], begins with a
//! [`SampleHeader`] (schema version, sequence number, tick and timestamps) and has its size and
//! alignment pinned by compile-time asserts, so a layout change cannot slip through unnoticed
//! (bump [`SCHEMA_VERSION`] when one is intended). Serde is not used on the 1 kHz path; the
//! `validate` methods are allocation-free and return a [`SampleError`] naming the offending field.
//!
//! Index conventions shared by every array of four: `[swing, boom, stick, bucket]`. Swing entries
//! are in joint space (θ1, rad); boom, stick and bucket entries are in cylinder space (y2–y4, m).
//! Task-space arrays of four are cylindrical `[θ (rad), r (m), z (m), φ (rad)]`.

use iceoryx2::prelude::ZeroCopySend;

/// Version of the sample layouts below. A subscriber rejects samples of another version.
pub const SCHEMA_VERSION: u32 = 2;

/// Nominal control rate of the whole chain.
pub const CONTROL_RATE_HZ: u32 = 1000;

/// Nominal control period in nanoseconds.
pub const CONTROL_PERIOD_NS: u64 = 1_000_000_000 / CONTROL_RATE_HZ as u64;

/// Number of valve sections / degrees of freedom: swing, boom, stick, bucket.
pub const DOF: usize = 4;

/// Topic (iceoryx2 service) names — the one place they are spelled.
pub mod topic {
    /// [`super::HapticCommand`]: haptic → planner.
    pub const HAPTIC_COMMAND: &str = "henre/haptic/command";
    /// [`super::HapticFeedback`]: planner → haptic.
    pub const HAPTIC_FEEDBACK: &str = "henre/haptic/feedback";
    /// [`super::CylinderCommand`]: planner → supervisor.
    pub const CYLINDER_COMMAND: &str = "henre/planner/cylinder_command";
    /// [`super::ValveCommand`]: supervisor → valve-io.
    pub const VALVE_COMMAND: &str = "henre/supervisor/valve_command";
    /// [`super::SensorFrame`]: valve-io → everyone.
    pub const SENSOR_FRAME: &str = "henre/valve_io/sensor_frame";
    /// [`super::Heartbeat`]: every service → watchdog (many publishers).
    pub const HEARTBEAT: &str = "henre/heartbeat";
    /// [`super::SafetyState`]: watchdog → valve-io, sim-plant (enable relay) and everyone.
    pub const SAFETY_STATE: &str = "henre/watchdog/safety_state";
    /// [`super::PlantInputs`]: valve-io (sim backend) → sim-plant. The machine's electrical inputs.
    pub const PLANT_INPUTS: &str = "henre/plant/inputs";
    /// [`super::SensorFrame`]: sim-plant → valve-io (sim backend). What the machine's sensors read.
    pub const PLANT_SENSORS: &str = "henre/plant/sensors";
    /// [`super::PlantTruth`]: sim-plant → recorder/studies. Ground truth no real machine gives.
    pub const PLANT_TRUTH: &str = "henre/plant/truth";

    /// Every topic with its sample type name, for the recorder and tools.
    pub const ALL: [(&str, &str); 10] = [
        (HAPTIC_COMMAND, "HapticCommand"),
        (HAPTIC_FEEDBACK, "HapticFeedback"),
        (CYLINDER_COMMAND, "CylinderCommand"),
        (VALVE_COMMAND, "ValveCommand"),
        (SENSOR_FRAME, "SensorFrame"),
        (HEARTBEAT, "Heartbeat"),
        (SAFETY_STATE, "SafetyState"),
        (PLANT_INPUTS, "PlantInputs"),
        (PLANT_SENSORS, "SensorFrame"),
        (PLANT_TRUTH, "PlantTruth"),
    ];
}

/// Which process published a sample (also the bit index in watchdog masks).
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ServiceId {
    Haptic = 0,
    Planner = 1,
    Supervisor = 2,
    ValveIo = 3,
    Watchdog = 4,
    SimPlant = 5,
    Recorder = 6,
    Launcher = 7,
}

impl ServiceId {
    /// All services in id order.
    pub const ALL: [ServiceId; 8] = [
        ServiceId::Haptic,
        ServiceId::Planner,
        ServiceId::Supervisor,
        ServiceId::ValveIo,
        ServiceId::Watchdog,
        ServiceId::SimPlant,
        ServiceId::Recorder,
        ServiceId::Launcher,
    ];

    /// Decode a raw id from a sample.
    pub fn from_u32(raw: u32) -> Option<Self> {
        Self::ALL.get(raw as usize).copied()
    }

    /// Bit of this service in a `u32` mask.
    pub const fn bit(self) -> u32 {
        1 << (self as u32)
    }

    /// The short name used for executables (`henre-<name>`), config sections and logs.
    pub const fn name(self) -> &'static str {
        match self {
            ServiceId::Haptic => "haptic",
            ServiceId::Planner => "planner",
            ServiceId::Supervisor => "supervisor",
            ServiceId::ValveIo => "valve-io",
            ServiceId::Watchdog => "watchdog",
            ServiceId::SimPlant => "sim-plant",
            ServiceId::Recorder => "recorder",
            ServiceId::Launcher => "launcher",
        }
    }
}

/// Common header of every sample.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::SampleHeader")]
pub struct SampleHeader {
    /// [`SCHEMA_VERSION`] of the publisher.
    pub schema_version: u32,
    /// [`ServiceId`] of the publisher, as `u32`.
    pub source: u32,
    /// Per-publisher sequence number: starts at 1 and increases by exactly 1 per sample; a gap
    /// means a lost sample, a restart of the publisher starts again at 1.
    pub seq: u64,
    /// Control tick k (1 kHz) this sample belongs to. In lockstep the plant's tick drives it.
    pub tick: u64,
    /// Time of this sample on the deployment clock: simulated time in lockstep, `CLOCK_MONOTONIC`
    /// in real time (ns).
    pub stamp_ns: u64,
    /// `stamp_ns` of the [`SensorFrame`] this sample was computed from (0 if none): the chain
    /// latency is `stamp_ns − origin_ns` of the resulting valve command.
    pub origin_ns: u64,
}

impl SampleHeader {
    /// A header for `source` with everything else zero but the schema version.
    pub const fn new(source: ServiceId) -> Self {
        Self { schema_version: SCHEMA_VERSION, source: source as u32, seq: 0, tick: 0, stamp_ns: 0, origin_ns: 0 }
    }
}

/// Fills the header of each outgoing sample of one publisher: sequence numbers starting at 1,
/// the tick, the clock stamp and the origin stamp. The process runtime and the in-process closed
/// loop use the same stamper so logs from both are alike.
#[derive(Clone, Copy, Debug)]
pub struct Stamper {
    source: ServiceId,
    seq: u64,
}

impl Stamper {
    pub const fn new(source: ServiceId) -> Self {
        Self { source, seq: 0 }
    }

    /// Stamp `header` as the next sample of this publisher.
    pub fn stamp(&mut self, header: &mut SampleHeader, tick: u64, stamp_ns: u64, origin_ns: u64) {
        self.seq += 1;
        *header = SampleHeader {
            schema_version: SCHEMA_VERSION,
            source: self.source as u32,
            seq: self.seq,
            tick,
            stamp_ns,
            origin_ns,
        };
    }

    /// Sequence number of the last stamped sample (0 before the first).
    pub const fn last_seq(&self) -> u64 {
        self.seq
    }
}

/// Why a sample was rejected. Names the field; carries no heap data.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum SampleError {
    #[error("schema version {found} (expected {SCHEMA_VERSION})")]
    SchemaVersion { found: u32 },
    #[error("unknown source service id {0}")]
    UnknownSource(u32),
    #[error("field `{field}` is not finite")]
    NotFinite { field: &'static str },
    #[error("field `{field}` = {value} is outside [{min}, {max}]")]
    OutOfRange { field: &'static str, value: f64, min: f64, max: f64 },
    #[error("field `{field}` has an invalid code {value}")]
    InvalidCode { field: &'static str, value: u32 },
}

fn check_header(h: &SampleHeader) -> Result<(), SampleError> {
    if h.schema_version != SCHEMA_VERSION {
        return Err(SampleError::SchemaVersion { found: h.schema_version });
    }
    if ServiceId::from_u32(h.source).is_none() {
        return Err(SampleError::UnknownSource(h.source));
    }
    Ok(())
}

fn check_finite(field: &'static str, values: &[f64]) -> Result<(), SampleError> {
    if values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(SampleError::NotFinite { field }) }
}

fn check_range(field: &'static str, values: &[f64], min: f64, max: f64) -> Result<(), SampleError> {
    for &value in values {
        if !value.is_finite() {
            return Err(SampleError::NotFinite { field });
        }
        if value < min || value > max {
            return Err(SampleError::OutOfRange { field, value, min, max });
        }
    }
    Ok(())
}

fn check_code(field: &'static str, value: u32, max_inclusive: u32) -> Result<(), SampleError> {
    if value <= max_inclusive { Ok(()) } else { Err(SampleError::InvalidCode { field, value }) }
}

/// How the operator's command is to be interpreted.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionMode {
    /// No motion requested: hold the current pose (spools neutral once settled).
    Hold = 0,
    /// Coordinated position mode (Eq. 7.1): handle position → bucket position.
    Position = 1,
    /// Resolved rate mode: handle displacement → bucket velocity.
    Rate = 2,
}

impl MotionMode {
    pub fn from_u32(raw: u32) -> Option<Self> {
        match raw {
            0 => Some(Self::Hold),
            1 => Some(Self::Position),
            2 => Some(Self::Rate),
            _ => None,
        }
    }
}

/// Impedance-shaping controller of the human-factors study (§7.3): F_max of Eq. 7.9.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapingController {
    Off = 0,
    /// F_max = 2.5 kN.
    Half = 1,
    /// F_max = 5 kN.
    Full = 2,
}

impl ShapingController {
    pub fn from_u32(raw: u32) -> Option<Self> {
        match raw {
            0 => Some(Self::Off),
            1 => Some(Self::Half),
            2 => Some(Self::Full),
            _ => None,
        }
    }
}

/// Bits of [`HapticCommand::flags`].
pub mod haptic_flags {
    /// The operator holds the handle engaged (dead-man / clutch closed).
    pub const ENGAGED: u32 = 1 << 0;
    /// Swing is commanded in rate mode while (r, z, φ) follow the handle (§7.3.7).
    pub const SWING_RATE: u32 = 1 << 1;
    /// Control the bucket tip (distal) instead of the wrist (proximal).
    pub const DISTAL: u32 = 1 << 2;
    /// Direct force feed-forward term (Eq. 7.5/7.8) requested.
    pub const FORCE_FEEDFORWARD: u32 = 1 << 3;
    /// Time-domain passivity controller enabled (§7.5).
    pub const PASSIVITY: u32 = 1 << 4;
}

/// The operator's command in backhoe task space (haptic → planner), already mapped from the
/// device workspace (velocity scale, offsets).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::HapticCommand")]
pub struct HapticCommand {
    pub header: SampleHeader,
    /// Desired task-space pose x_h `[θ, r, z, φ]` (rad, m, m, rad).
    pub task_position: [f64; 4],
    /// Desired task-space velocity v_h (rad/s, m/s, m/s, rad/s).
    pub task_velocity: [f64; 4],
    /// Raw device handle position (m, device frame) and rotation (rad), for logs.
    pub device_pose: [f64; 4],
    /// [`MotionMode`] as `u32`.
    pub mode: u32,
    /// [`ShapingController`] as `u32`.
    pub controller: u32,
    /// [`haptic_flags`] bits.
    pub flags: u32,
    pub _reserved: u32,
}

impl HapticCommand {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_finite("task_position", &self.task_position)?;
        check_finite("task_velocity", &self.task_velocity)?;
        check_finite("device_pose", &self.device_pose)?;
        check_code("mode", self.mode, MotionMode::Rate as u32)?;
        check_code("controller", self.controller, ShapingController::Full as u32)?;
        Ok(())
    }
}

/// Bits of [`HapticFeedback::active_constraints`] (constrained IK, §3.2.4).
pub mod constraint_bits {
    pub const BOOM_MIN: u32 = 1 << 0;
    pub const BOOM_MAX: u32 = 1 << 1;
    pub const STICK_MIN: u32 = 1 << 2;
    pub const STICK_MAX: u32 = 1 << 3;
    pub const BUCKET_MIN: u32 = 1 << 4;
    pub const BUCKET_MAX: u32 = 1 << 5;
    pub const R_MIN: u32 = 1 << 6;
    pub const SWING_MIN: u32 = 1 << 7;
    pub const SWING_MAX: u32 = 1 << 8;
    /// A virtual fixture (trench depth/grade, known object) limited the command.
    pub const FIXTURE: u32 = 1 << 9;
}

/// Bits of [`HapticFeedback::flags`].
pub mod feedback_flags {
    /// The planner is synchronised to the measured pose and tracking.
    pub const SYNCED: u32 = 1 << 0;
    /// The watchdog holds the machine: no motion will follow the handle.
    pub const SAFETY_HOLD: u32 = 1 << 1;
}

/// What the operator should feel (planner → haptic), in task space.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::HapticFeedback")]
pub struct HapticFeedback {
    pub header: SampleHeader,
    /// Virtual-coupling force F_h = −k_h (x_h − x_b) (Eq. 7.2) in task space (N, N, N, N·m
    /// for `[θ·r tangential, r, z, φ]`), before the device's force scale and saturation.
    pub coupling_force: [f64; 4],
    /// x_b: the bucket pose the coupling pulls towards (the constrained, achievable pose).
    pub bucket_pose: [f64; 4],
    /// Estimated force of the bucket on the environment F̂_e `[F_r (N), F_z (N), τ_φ (N·m)]`.
    pub bucket_force: [f64; 3],
    /// Direct force feed-forward part of `coupling_force` (Eq. 7.5), zero when off.
    pub feedforward_force: [f64; 3],
    /// Impedance-shaping factors β for (r, z) and for φ (Eq. 7.10).
    pub beta: [f64; 2],
    /// [`constraint_bits`] active in this cycle.
    pub active_constraints: u32,
    /// [`feedback_flags`] bits.
    pub flags: u32,
}

impl HapticFeedback {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_finite("coupling_force", &self.coupling_force)?;
        check_finite("bucket_pose", &self.bucket_pose)?;
        check_finite("bucket_force", &self.bucket_force)?;
        check_finite("feedforward_force", &self.feedforward_force)?;
        check_range("beta", &self.beta, 0.0, 1.0)?;
        Ok(())
    }
}

/// Per-cylinder control mode of [`CylinderCommand::mode`].
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CylinderMode {
    /// Spool neutral, controller reset (no motion).
    Hold = 0,
    /// Position law v_dc = v_d + K_p (y_d − y) (Eq. 4.49).
    Position = 1,
    /// Rate mode: v_dc = v_d (K_p = 0).
    Rate = 2,
}

impl CylinderMode {
    pub fn from_u32(raw: u32) -> Option<Self> {
        match raw {
            0 => Some(Self::Hold),
            1 => Some(Self::Position),
            2 => Some(Self::Rate),
            _ => None,
        }
    }
}

/// Desired motion per actuator (planner → supervisor): `[θ1, y2, y3, y4]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::CylinderCommand")]
pub struct CylinderCommand {
    pub header: SampleHeader,
    /// Desired position y_d: θ1 (rad), y2–y4 (m).
    pub position: [f64; 4],
    /// Desired velocity v_d: θ̇1 (rad/s), ẏ2–ẏ4 (m/s), after impedance shaping.
    pub velocity: [f64; 4],
    /// [`CylinderMode`] per actuator as `u32`.
    pub mode: [u32; 4],
}

impl CylinderCommand {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_finite("position", &self.position)?;
        check_finite("velocity", &self.velocity)?;
        for &m in &self.mode {
            check_code("mode", m, CylinderMode::Rate as u32)?;
        }
        Ok(())
    }
}

/// Electrical limits of a valve command, checked by valve-io (PVES ratiometric input with
/// U_DC = 12 V: neutral 6 V, full stroke 3 V / 9 V; Danfoss fault window 15–85 % = 1.8–10.2 V).
pub mod valve_limits {
    /// Lowest PVES input voltage accepted (full stroke one way).
    pub const SPOOL_MIN_V: f64 = 3.0;
    /// Highest PVES input voltage accepted (full stroke the other way).
    pub const SPOOL_MAX_V: f64 = 9.0;
    /// Neutral PVES input voltage (50 % of U_DC = 12 V).
    pub const SPOOL_NEUTRAL_V: f64 = 6.0;
    /// Relief-valve voltage range (Sun RPEC-8WN amplifier input).
    pub const RELIEF_MIN_V: f64 = 0.0;
    pub const RELIEF_MAX_V: f64 = 10.0;
}

/// Spool and relief-valve commands (supervisor → valve-io), with the supervisor's internals for
/// logs and the gap diagnosis.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::ValveCommand")]
pub struct ValveCommand {
    pub header: SampleHeader,
    /// PVES input voltage per section `[swing, boom, stick, bucket]` (V).
    pub spool_voltage: [f64; 4],
    /// Electro-proportional relief voltage V_p (V); ignored under hydro-mechanical LS.
    pub relief_voltage: f64,
    /// Flow-limiter gain γ ∈ [0, 1] (§4.3.3).
    pub gamma: f64,
    /// Desired supply pressure before and after the MWMF (Pa) (Fig. 4.21).
    pub p_sd_raw_pa: f64,
    pub p_sd_mwmf_pa: f64,
    /// Commanded flow per section Q_cmd (m³/s, signed: + extends / + θ1).
    pub flow_command_m3s: [f64; 4],
    /// Output v*_dc of the input dead-zone per section (m/s, rad/s for swing).
    pub v_dc_star: [f64; 4],
}

impl ValveCommand {
    /// A command that centres every spool and sets the relief valve to its minimum.
    pub const fn neutral(source: ServiceId) -> Self {
        Self {
            header: SampleHeader::new(source),
            spool_voltage: [valve_limits::SPOOL_NEUTRAL_V; 4],
            relief_voltage: valve_limits::RELIEF_MIN_V,
            gamma: 0.0,
            p_sd_raw_pa: 0.0,
            p_sd_mwmf_pa: 0.0,
            flow_command_m3s: [0.0; 4],
            v_dc_star: [0.0; 4],
        }
    }

    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_range("spool_voltage", &self.spool_voltage, valve_limits::SPOOL_MIN_V, valve_limits::SPOOL_MAX_V)?;
        check_range("relief_voltage", &[self.relief_voltage], valve_limits::RELIEF_MIN_V, valve_limits::RELIEF_MAX_V)?;
        check_range("gamma", &[self.gamma], 0.0, 1.0)?;
        check_finite("p_sd_raw_pa", &[self.p_sd_raw_pa])?;
        check_finite("p_sd_mwmf_pa", &[self.p_sd_mwmf_pa])?;
        check_finite("flow_command_m3s", &self.flow_command_m3s)?;
        check_finite("v_dc_star", &self.v_dc_star)?;
        Ok(())
    }
}

/// Bits of [`SensorFrame::valid`]: which channels the machine measures and are fresh.
pub mod sensor_bits {
    pub const POSITION: u32 = 1 << 0;
    pub const CAP_PRESSURE: u32 = 1 << 1;
    pub const ROD_PRESSURE: u32 = 1 << 2;
    pub const SUPPLY_PRESSURE: u32 = 1 << 3;
    pub const LOAD_SENSE_PRESSURE: u32 = 1 << 4;
    pub const PUMP_FLOW: u32 = 1 << 5;
    pub const OIL_TEMPERATURE: u32 = 1 << 6;
    pub const SPOOL_POSITION: u32 = 1 << 7;
    pub const LOAD_CELL: u32 = 1 << 8;
    pub const ALL: u32 = (1 << 9) - 1;
}

/// What the machine's sensors read (valve-io → everyone; sim-plant → valve-io on the bench).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::SensorFrame")]
pub struct SensorFrame {
    pub header: SampleHeader,
    /// θ1 (rad, rotary sensor) and cylinder lengths y2–y4 (m).
    pub position: [f64; 4],
    /// Cap-side pressure P_c per actuator (Pa). Swing: work port A of its section.
    pub cap_pressure_pa: [f64; 4],
    /// Rod-side pressure P_r per actuator (Pa). Swing: work port B of its section.
    pub rod_pressure_pa: [f64; 4],
    /// Spool position per section (m, ±7 mm), from the PVES position output.
    pub spool_position_m: [f64; 4],
    /// Supply pressure P_s (Pa).
    pub supply_pressure_pa: f64,
    /// Load-sense pressure P_LS (Pa).
    pub load_sense_pressure_pa: f64,
    /// Pump flow from the flow meter (m³/s).
    pub pump_flow_m3s: f64,
    /// Oil temperature (°C).
    pub oil_temperature_c: f64,
    /// Load cell: 2-axis load pin at C3 `[F_x, F_y]` and the axial link GH force (N) (Eq. 5.39).
    pub load_cell_n: [f64; 3],
    /// [`sensor_bits`] of the channels that are measured and valid in this frame.
    pub valid: u32,
    /// Read-back of the PVE supply (enable) relay: 1 closed (valves powered), 0 open.
    pub enable_line: u32,
}

impl SensorFrame {
    /// Checks header and that every channel flagged valid is finite. Channels not flagged valid
    /// are ignored (a machine without a load cell sends NaN there).
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        let v = self.valid;
        let checks: [(u32, &'static str, &[f64]); 9] = [
            (sensor_bits::POSITION, "position", &self.position),
            (sensor_bits::CAP_PRESSURE, "cap_pressure_pa", &self.cap_pressure_pa),
            (sensor_bits::ROD_PRESSURE, "rod_pressure_pa", &self.rod_pressure_pa),
            (sensor_bits::SPOOL_POSITION, "spool_position_m", &self.spool_position_m),
            (sensor_bits::SUPPLY_PRESSURE, "supply_pressure_pa", core::slice::from_ref(&self.supply_pressure_pa)),
            (sensor_bits::LOAD_SENSE_PRESSURE, "load_sense_pressure_pa", core::slice::from_ref(&self.load_sense_pressure_pa)),
            (sensor_bits::PUMP_FLOW, "pump_flow_m3s", core::slice::from_ref(&self.pump_flow_m3s)),
            (sensor_bits::OIL_TEMPERATURE, "oil_temperature_c", core::slice::from_ref(&self.oil_temperature_c)),
            (sensor_bits::LOAD_CELL, "load_cell_n", &self.load_cell_n),
        ];
        for (bit, field, values) in checks {
            if v & bit != 0 {
                check_finite(field, values)?;
            }
        }
        check_code("enable_line", self.enable_line, 1)?;
        Ok(())
    }
}

/// Life-cycle state of a service, reported in its [`Heartbeat`].
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServiceState {
    /// Process up, ports being created.
    Starting = 0,
    /// Running but not yet re-synchronised (e.g. planner waiting for a measured pose).
    Syncing = 1,
    /// Running and producing valid output.
    Healthy = 2,
    /// Running but holding its output safe (e.g. valve-io neutral on stale input).
    Holding = 3,
    /// Shutting down cleanly.
    Stopping = 4,
}

impl ServiceState {
    pub fn from_u32(raw: u32) -> Option<Self> {
        match raw {
            0 => Some(Self::Starting),
            1 => Some(Self::Syncing),
            2 => Some(Self::Healthy),
            3 => Some(Self::Holding),
            4 => Some(Self::Stopping),
            _ => None,
        }
    }
}

/// Liveness of one service (every service → watchdog).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::Heartbeat")]
pub struct Heartbeat {
    pub header: SampleHeader,
    /// [`ServiceState`] as `u32`.
    pub state: u32,
    /// OS process id of the publisher.
    pub pid: u32,
    /// Cycles run since start.
    pub cycles: u64,
    /// Cycles that overran their deadline since start.
    pub deadline_misses: u64,
    /// Input samples rejected (invalid, stale, sequence gaps) since start.
    pub input_faults: u64,
}

impl Heartbeat {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_code("state", self.state, ServiceState::Stopping as u32)?;
        Ok(())
    }
}

/// Bits of [`SafetyState::reason`].
pub mod safety_reason {
    /// A heartbeat of a required service is late: the service bits are in `late_services`.
    pub const HEARTBEAT_MISSED: u32 = 1 << 0;
    /// A required output (valve command, sensor frame) is stale.
    pub const OUTPUT_STALE: u32 = 1 << 1;
    /// A required service reports it is not healthy (syncing after a restart, holding).
    pub const NOT_HEALTHY: u32 = 1 << 2;
    /// Operator or launcher requested a hold.
    pub const REQUESTED: u32 = 1 << 3;
    /// Startup: not every required service has been seen healthy yet.
    pub const STARTUP: u32 = 1 << 4;
}

/// The watchdog's verdict (watchdog → valve-io, sim-plant enable relay, everyone).
///
/// The enable relay is fail-safe: a consumer that sees no fresh `SafetyState` within its own
/// deadline treats the relay as open (valves unpowered, spools spring to neutral).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::SafetyState")]
pub struct SafetyState {
    pub header: SampleHeader,
    /// 1 while the machine is held safe (spools centred, relief minimum), else 0.
    pub hold: u32,
    /// 1 if the PVE supply (enable) relay may be closed, 0 to drop it.
    pub enable_line: u32,
    /// [`safety_reason`] bits of the current hold (0 when released).
    pub reason: u32,
    /// [`ServiceId::bit`] mask of the services whose heartbeat or output is late or unhealthy.
    pub late_services: u32,
    /// Number of holds entered since the watchdog started.
    pub hold_events: u64,
}

impl SafetyState {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_code("hold", self.hold, 1)?;
        check_code("enable_line", self.enable_line, 1)?;
        Ok(())
    }
}

/// The machine's electrical inputs (valve-io sim backend → sim-plant).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::PlantInputs")]
pub struct PlantInputs {
    pub header: SampleHeader,
    /// PVES input voltage per section (V).
    pub spool_voltage: [f64; 4],
    /// Relief-valve voltage V_p (V).
    pub relief_voltage: f64,
    /// Engine/pump speed as a fraction of rated (0..1]: pump flow ∝ speed.
    pub pump_speed: f64,
    /// The valve-io side of the enable relay (1 = valve-io wants power on the PVEs). The plant
    /// powers the valves only if this AND a fresh watchdog `SafetyState::enable_line` are 1.
    pub enable: u32,
    pub _reserved: u32,
}

impl PlantInputs {
    pub fn validate(&self) -> Result<(), SampleError> {
        check_header(&self.header)?;
        check_range("spool_voltage", &self.spool_voltage, 0.0, 12.0)?;
        check_range("relief_voltage", &[self.relief_voltage], valve_limits::RELIEF_MIN_V, valve_limits::RELIEF_MAX_V)?;
        check_range("pump_speed", &[self.pump_speed], 0.0, 1.0)?;
        check_code("enable", self.enable, 1)?;
        Ok(())
    }
}

/// Ground truth of the simulated plant (sim-plant → recorder, studies). No real machine has it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("henre::PlantTruth")]
pub struct PlantTruth {
    pub header: SampleHeader,
    /// True joint positions Θ (rad) and velocities Θ̇ (rad/s).
    pub joint_position: [f64; 4],
    pub joint_velocity: [f64; 4],
    /// True force of the bucket on the environment `[F_r, F_z, τ_φ]` (N, N, N·m): soil + objects.
    pub bucket_force: [f64; 3],
    /// Magnitude of the contact force on buried objects (N).
    pub object_force_n: f64,
    /// Soil volumes (m³): in the bucket, removed from the ground, on the pile.
    pub bucket_volume_m3: f64,
    pub removed_volume_m3: f64,
    pub pile_volume_m3: f64,
    /// 1 while the bucket is in soil / touches an object.
    pub soil_contact: u32,
    pub object_contact: u32,
    /// 1 while the PVE supply is powered in the plant (both relay halves closed).
    pub valves_powered: u32,
    /// 1 when `ground_z_under_tip_m` holds the ground (the environment has a ground surface).
    pub ground_known: u32,
    /// Height of the ground surface under the bucket tip (m, the machine's z; what the
    /// simulator's display shows, §6.3). Meaningful only while `ground_known == 1`.
    pub ground_z_under_tip_m: f64,
}

// Compile-time layout pins. A failing assert means the wire format changed: bump SCHEMA_VERSION.
const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<SampleHeader>() == 40 && align_of::<SampleHeader>() == 8);
    assert!(size_of::<HapticCommand>() == 40 + 96 + 16);
    assert!(size_of::<HapticFeedback>() == 40 + 64 + 48 + 16 + 8);
    assert!(size_of::<CylinderCommand>() == 40 + 64 + 16);
    assert!(size_of::<ValveCommand>() == 40 + 32 + 32 + 64);
    assert!(size_of::<SensorFrame>() == 40 + 128 + 32 + 24 + 8);
    assert!(size_of::<Heartbeat>() == 40 + 8 + 24);
    assert!(size_of::<SafetyState>() == 40 + 16 + 8);
    assert!(size_of::<PlantInputs>() == 40 + 32 + 16 + 8);
    assert!(size_of::<PlantTruth>() == 40 + 64 + 24 + 32 + 16 + 8);
    assert!(align_of::<SensorFrame>() == 8 && align_of::<ValveCommand>() == 8);
};

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> SampleHeader {
        SampleHeader { seq: 1, ..SampleHeader::new(ServiceId::Supervisor) }
    }

    #[test]
    fn neutral_valve_command_is_valid() {
        assert_eq!(ValveCommand::neutral(ServiceId::Supervisor).validate(), Ok(()));
    }

    #[test]
    fn valve_command_rejects_nan_and_out_of_range() {
        let mut c = ValveCommand { header: header(), ..ValveCommand::neutral(ServiceId::Supervisor) };
        c.spool_voltage[1] = f64::NAN;
        assert_eq!(c.validate(), Err(SampleError::NotFinite { field: "spool_voltage" }));
        c.spool_voltage[1] = 9.5;
        assert!(matches!(c.validate(), Err(SampleError::OutOfRange { field: "spool_voltage", .. })));
        c.spool_voltage[1] = 6.0;
        c.relief_voltage = -1.0;
        assert!(matches!(c.validate(), Err(SampleError::OutOfRange { field: "relief_voltage", .. })));
    }

    #[test]
    fn wrong_schema_and_source_are_rejected() {
        let mut c = ValveCommand::neutral(ServiceId::Supervisor);
        c.header.schema_version = 99;
        assert_eq!(c.validate(), Err(SampleError::SchemaVersion { found: 99 }));
        c.header.schema_version = SCHEMA_VERSION;
        c.header.source = 42;
        assert_eq!(c.validate(), Err(SampleError::UnknownSource(42)));
    }

    #[test]
    fn sensor_frame_ignores_channels_not_flagged_valid() {
        let mut f = SensorFrame { header: header(), valid: sensor_bits::ALL & !sensor_bits::LOAD_CELL, ..Default::default() };
        f.load_cell_n = [f64::NAN; 3];
        assert_eq!(f.validate(), Ok(()));
        f.valid |= sensor_bits::LOAD_CELL;
        assert_eq!(f.validate(), Err(SampleError::NotFinite { field: "load_cell_n" }));
    }

    #[test]
    fn codes_are_checked() {
        let mut c = CylinderCommand { header: header(), ..Default::default() };
        c.mode[2] = 7;
        assert_eq!(c.validate(), Err(SampleError::InvalidCode { field: "mode", value: 7 }));
        let mut h = HapticCommand { header: header(), ..Default::default() };
        h.controller = 3;
        assert_eq!(h.validate(), Err(SampleError::InvalidCode { field: "controller", value: 3 }));
    }

    #[test]
    fn stamper_counts_from_one() {
        let mut st = Stamper::new(ServiceId::Planner);
        let mut h = SampleHeader::default();
        st.stamp(&mut h, 7, 7_000_000, 6_999_000);
        assert_eq!((h.seq, h.tick, h.source, h.schema_version), (1, 7, ServiceId::Planner as u32, SCHEMA_VERSION));
        st.stamp(&mut h, 8, 8_000_000, 0);
        assert_eq!(h.seq, 2);
        assert_eq!(st.last_seq(), 2);
    }

    #[test]
    fn service_ids_round_trip() {
        for s in ServiceId::ALL {
            assert_eq!(ServiceId::from_u32(s as u32), Some(s));
        }
        assert_eq!(ServiceId::from_u32(8), None);
    }
}
