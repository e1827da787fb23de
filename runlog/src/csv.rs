//! The documented CSV run-log format (columns with units): writer and tolerant reader.
//!
//! One row is the flattening of the shared samples of one control tick (docs/runlog.md lists
//! every column):
//!
//! | group | sample | required |
//! |---|---|---|
//! | time | `time_s` | yes |
//! | [`Group::Commands`] | [`PlantInputs`]: PVES voltages V_in1–4, relief voltage V_p, pump speed, enable | per use |
//! | [`Group::Sensors`] | [`SensorFrame`]: θ1, y2–y4, P_c/P_r, spools, P_s, P_LS, Q_pump, T, load cell | per use |
//! | [`Group::Supervisor`] | [`ValveCommand`] internals: γ, p_sd raw/MWMF, Q_cmd, v*_dc | optional |
//! | [`Group::Reference`] | [`CylinderCommand`]: y_d, v_d, mode | optional |
//! | [`Group::TaskReference`] | task-space reference (θ, r, z, φ) | optional |
//! | [`Group::Truth`] | [`PlantTruth`]: true Θ, Θ̇, bucket force, volumes, contacts | optional |
//!
//! Indices follow the thesis: 1 = swing (joint space, rad), 2 = boom, 3 = stick, 4 = bucket
//! (cylinder space, m). Every name ends in its unit (`_pa`, `_m`, `_rad_s`, `_m3s`, `_v`, `_c`,
//! `_n`, `_nm`, `_frac`); flags and codes (`enable`, `sensor_valid`, `mode2`, …) are integers.
//!
//! **Writer** ([`CsvLogWriter`]): a fixed column set chosen at creation (which optional groups);
//! numbers are written with the shortest representation that reads back bit-exactly (`ryu`),
//! NaN as `NaN`; no allocation per row beyond the csv crate's own buffer.
//!
//! **Reader** ([`read_log`], [`read_log_from`]): column order is free, unknown columns are
//! ignored (reported), missing columns are filled (NaN, or the documented default) and
//! reported, empty fields and `NaN` read as NaN, any sample rate is accepted (the median rate
//! is reported), and a time column that does not increase strictly is an error naming the row.
//! A caller states what it needs with [`RunLog::require`] (e.g. a replay needs the commands and
//! positions), which names every missing column.

use std::io::{Read, Write};
use std::path::Path;

use henre_shared_types::{
    CylinderCommand, PlantInputs, PlantTruth, SensorFrame, ValveCommand, sensor_bits, valve_limits,
};

/// Column groups of a run log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Group {
    /// `time_s`.
    Time,
    /// The machine's electrical inputs ([`PlantInputs`]).
    Commands,
    /// What the sensors read ([`SensorFrame`]).
    Sensors,
    /// Supervisor internals ([`ValveCommand`] without the voltages already in `Commands`).
    Supervisor,
    /// Per-actuator reference ([`CylinderCommand`]).
    Reference,
    /// Task-space reference (θ, r, z, φ).
    TaskReference,
    /// Ground truth of a simulated plant ([`PlantTruth`]).
    Truth,
}

impl Group {
    pub const ALL: [Group; 7] = [
        Group::Time,
        Group::Commands,
        Group::Sensors,
        Group::Supervisor,
        Group::Reference,
        Group::TaskReference,
        Group::Truth,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Group::Time => "time",
            Group::Commands => "commands",
            Group::Sensors => "sensors",
            Group::Supervisor => "supervisor",
            Group::Reference => "reference",
            Group::TaskReference => "task_reference",
            Group::Truth => "truth",
        }
    }
}

/// One row of a run log: the samples of one tick. Fields of groups a log does not carry are NaN
/// (or their default, see [`Column::default`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogRecord {
    /// Time of the tick (s) from the start of the run.
    pub time_s: f64,
    pub inputs: PlantInputs,
    pub sensors: SensorFrame,
    pub valve: ValveCommand,
    pub reference: CylinderCommand,
    /// Task-space reference `[θ (rad), r (m), z (m), φ (rad)]`.
    pub task_reference: [f64; 4],
    pub truth: PlantTruth,
}

impl Default for LogRecord {
    fn default() -> Self {
        Self {
            time_s: 0.0,
            inputs: PlantInputs::default(),
            sensors: SensorFrame::default(),
            valve: ValveCommand::default(),
            reference: CylinderCommand::default(),
            task_reference: [0.0; 4],
            truth: PlantTruth::default(),
        }
    }
}

impl LogRecord {
    /// A record with every logged value NaN (integers 0): the starting point of the reader.
    pub fn nan() -> Self {
        let mut r = Self::default();
        for c in COLUMNS {
            (c.set)(&mut r, c.default);
        }
        r
    }
}

/// Value kind of a column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Real number (NaN allowed).
    Real,
    /// Non-negative integer code or bit set (written without a decimal point).
    Integer,
}

/// One documented column.
#[derive(Clone, Copy)]
pub struct Column {
    pub name: &'static str,
    pub group: Group,
    pub kind: Kind,
    /// Unit in words (for the documentation).
    pub unit: &'static str,
    pub description: &'static str,
    /// Value used when a reader finds the column missing.
    pub default: f64,
    pub get: fn(&LogRecord) -> f64,
    pub set: fn(&mut LogRecord, f64),
}

impl std::fmt::Debug for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Column").field("name", &self.name).field("group", &self.group).finish()
    }
}

fn to_u32(v: f64) -> u32 {
    if v.is_finite() && v >= 0.0 && v <= f64::from(u32::MAX) { v as u32 } else { 0 }
}

const NAN: f64 = f64::NAN;

macro_rules! col {
    ($name:literal, $group:ident, $unit:literal, $desc:literal, $default:expr, |$r:ident| $field:expr) => {
        Column {
            name: $name,
            group: Group::$group,
            kind: Kind::Real,
            unit: $unit,
            description: $desc,
            default: $default,
            get: |$r: &LogRecord| $field,
            set: |$r: &mut LogRecord, v: f64| $field = v,
        }
    };
    (int $name:literal, $group:ident, $unit:literal, $desc:literal, $default:expr, |$r:ident| $field:expr) => {
        Column {
            name: $name,
            group: Group::$group,
            kind: Kind::Integer,
            unit: $unit,
            description: $desc,
            default: $default,
            get: |$r: &LogRecord| f64::from($field),
            set: |$r: &mut LogRecord, v: f64| $field = to_u32(v),
        }
    };
}

/// Every column of the format, in the order the writer uses.
pub static COLUMNS: &[Column] = &[
    col!("time_s", Time, "s", "time since the start of the run", NAN, |r| r.time_s),
    // --- commands: PlantInputs
    col!(
        "v_in1_v",
        Commands,
        "V",
        "PVES input voltage, swing section (ratiometric, neutral 6 V)",
        valve_limits::SPOOL_NEUTRAL_V,
        |r| r.inputs.spool_voltage[0]
    ),
    col!("v_in2_v", Commands, "V", "PVES input voltage, boom section", valve_limits::SPOOL_NEUTRAL_V, |r| r
        .inputs
        .spool_voltage[1]),
    col!("v_in3_v", Commands, "V", "PVES input voltage, stick section", valve_limits::SPOOL_NEUTRAL_V, |r| r
        .inputs
        .spool_voltage[2]),
    col!("v_in4_v", Commands, "V", "PVES input voltage, bucket section", valve_limits::SPOOL_NEUTRAL_V, |r| r
        .inputs
        .spool_voltage[3]),
    col!("v_p_v", Commands, "V", "electro-proportional relief-valve voltage V_p (0-10 V)", NAN, |r| r
        .inputs
        .relief_voltage),
    col!(
        "pump_speed_frac",
        Commands,
        "1",
        "engine/pump speed as a fraction of rated (pump flow is proportional)",
        1.0,
        |r| r.inputs.pump_speed
    ),
    col!(int "enable", Commands, "0/1", "valve-io side of the PVE supply (enable) relay", 1.0, |r| r.inputs.enable),
    // --- measurements: SensorFrame
    col!("theta1_rad", Sensors, "rad", "swing angle θ1 (rotary sensor)", NAN, |r| r.sensors.position[0]),
    col!("y2_m", Sensors, "m", "boom cylinder length y2", NAN, |r| r.sensors.position[1]),
    col!("y3_m", Sensors, "m", "stick cylinder length y3", NAN, |r| r.sensors.position[2]),
    col!("y4_m", Sensors, "m", "bucket cylinder length y4", NAN, |r| r.sensors.position[3]),
    col!("p_c1_pa", Sensors, "Pa", "swing section work port A pressure", NAN, |r| r.sensors.cap_pressure_pa[0]),
    col!("p_c2_pa", Sensors, "Pa", "boom cap-side pressure P_c", NAN, |r| r.sensors.cap_pressure_pa[1]),
    col!("p_c3_pa", Sensors, "Pa", "stick cap-side pressure P_c", NAN, |r| r.sensors.cap_pressure_pa[2]),
    col!("p_c4_pa", Sensors, "Pa", "bucket cap-side pressure P_c", NAN, |r| r.sensors.cap_pressure_pa[3]),
    col!("p_r1_pa", Sensors, "Pa", "swing section work port B pressure", NAN, |r| r.sensors.rod_pressure_pa[0]),
    col!("p_r2_pa", Sensors, "Pa", "boom rod-side pressure P_r", NAN, |r| r.sensors.rod_pressure_pa[1]),
    col!("p_r3_pa", Sensors, "Pa", "stick rod-side pressure P_r", NAN, |r| r.sensors.rod_pressure_pa[2]),
    col!("p_r4_pa", Sensors, "Pa", "bucket rod-side pressure P_r", NAN, |r| r.sensors.rod_pressure_pa[3]),
    col!("x_sp1_m", Sensors, "m", "swing main-spool position (PVES LVDT, ±7 mm)", NAN, |r| r.sensors.spool_position_m
        [0]),
    col!("x_sp2_m", Sensors, "m", "boom main-spool position", NAN, |r| r.sensors.spool_position_m[1]),
    col!("x_sp3_m", Sensors, "m", "stick main-spool position", NAN, |r| r.sensors.spool_position_m[2]),
    col!("x_sp4_m", Sensors, "m", "bucket main-spool position", NAN, |r| r.sensors.spool_position_m[3]),
    col!("p_s_pa", Sensors, "Pa", "supply (pump) pressure P_s", NAN, |r| r.sensors.supply_pressure_pa),
    col!("p_ls_pa", Sensors, "Pa", "load-sense pressure P_LS", NAN, |r| r.sensors.load_sense_pressure_pa),
    col!("q_pump_m3s", Sensors, "m^3/s", "pump flow as read by the flow meter", NAN, |r| r.sensors.pump_flow_m3s),
    col!("oil_temp_c", Sensors, "°C", "oil temperature", NAN, |r| r.sensors.oil_temperature_c),
    col!("f_pin_x_n", Sensors, "N", "load pin at C3, x axis", NAN, |r| r.sensors.load_cell_n[0]),
    col!("f_pin_y_n", Sensors, "N", "load pin at C3, y axis", NAN, |r| r.sensors.load_cell_n[1]),
    col!("f_gh_n", Sensors, "N", "axial load cell in link GH", NAN, |r| r.sensors.load_cell_n[2]),
    col!(int "sensor_valid", Sensors, "bits", "SensorFrame::valid bits (if missing: derived from the columns present)", 0.0, |r| r.sensors.valid),
    col!(int "enable_line", Sensors, "0/1", "read-back of the PVE supply relay", 1.0, |r| r.sensors.enable_line),
    // --- supervisor internals: ValveCommand
    col!("gamma", Supervisor, "1", "flow-limiter gain γ ∈ [0, 1]", NAN, |r| r.valve.gamma),
    col!("p_sd_raw_pa", Supervisor, "Pa", "desired supply pressure before the MWMF", NAN, |r| r.valve.p_sd_raw_pa),
    col!("p_sd_mwmf_pa", Supervisor, "Pa", "desired supply pressure after the MWMF", NAN, |r| r.valve.p_sd_mwmf_pa),
    col!("q_cmd1_m3s", Supervisor, "m^3/s", "commanded flow Q_cmd, swing (signed, + = +θ1)", NAN, |r| r
        .valve
        .flow_command_m3s[0]),
    col!("q_cmd2_m3s", Supervisor, "m^3/s", "commanded flow Q_cmd, boom (+ extends)", NAN, |r| r
        .valve
        .flow_command_m3s[1]),
    col!("q_cmd3_m3s", Supervisor, "m^3/s", "commanded flow Q_cmd, stick", NAN, |r| r.valve.flow_command_m3s[2]),
    col!("q_cmd4_m3s", Supervisor, "m^3/s", "commanded flow Q_cmd, bucket", NAN, |r| r.valve.flow_command_m3s[3]),
    col!("v_dc_star1_rad_s", Supervisor, "rad/s", "input dead-zone output v*_dc, swing", NAN, |r| r.valve.v_dc_star[0]),
    col!("v_dc_star2_m_s", Supervisor, "m/s", "input dead-zone output v*_dc, boom", NAN, |r| r.valve.v_dc_star[1]),
    col!("v_dc_star3_m_s", Supervisor, "m/s", "input dead-zone output v*_dc, stick", NAN, |r| r.valve.v_dc_star[2]),
    col!("v_dc_star4_m_s", Supervisor, "m/s", "input dead-zone output v*_dc, bucket", NAN, |r| r.valve.v_dc_star[3]),
    // --- references: CylinderCommand
    col!("y_d1_rad", Reference, "rad", "desired swing angle", NAN, |r| r.reference.position[0]),
    col!("y_d2_m", Reference, "m", "desired boom cylinder length", NAN, |r| r.reference.position[1]),
    col!("y_d3_m", Reference, "m", "desired stick cylinder length", NAN, |r| r.reference.position[2]),
    col!("y_d4_m", Reference, "m", "desired bucket cylinder length", NAN, |r| r.reference.position[3]),
    col!("v_d1_rad_s", Reference, "rad/s", "desired swing rate", NAN, |r| r.reference.velocity[0]),
    col!("v_d2_m_s", Reference, "m/s", "desired boom cylinder velocity", NAN, |r| r.reference.velocity[1]),
    col!("v_d3_m_s", Reference, "m/s", "desired stick cylinder velocity", NAN, |r| r.reference.velocity[2]),
    col!("v_d4_m_s", Reference, "m/s", "desired bucket cylinder velocity", NAN, |r| r.reference.velocity[3]),
    col!(int "mode1", Reference, "code", "CylinderMode, swing (0 hold, 1 position, 2 rate)", 0.0, |r| r.reference.mode[0]),
    col!(int "mode2", Reference, "code", "CylinderMode, boom", 0.0, |r| r.reference.mode[1]),
    col!(int "mode3", Reference, "code", "CylinderMode, stick", 0.0, |r| r.reference.mode[2]),
    col!(int "mode4", Reference, "code", "CylinderMode, bucket", 0.0, |r| r.reference.mode[3]),
    // --- task-space reference
    col!("ref_theta_rad", TaskReference, "rad", "task-space reference θ", NAN, |r| r.task_reference[0]),
    col!("ref_r_m", TaskReference, "m", "task-space reference r", NAN, |r| r.task_reference[1]),
    col!("ref_z_m", TaskReference, "m", "task-space reference z", NAN, |r| r.task_reference[2]),
    col!("ref_phi_rad", TaskReference, "rad", "task-space reference φ (absolute bucket angle)", NAN, |r| r
        .task_reference[3]),
    // --- ground truth: PlantTruth
    col!("true_theta1_rad", Truth, "rad", "true joint angle θ1", NAN, |r| r.truth.joint_position[0]),
    col!("true_theta2_rad", Truth, "rad", "true joint angle θ2", NAN, |r| r.truth.joint_position[1]),
    col!("true_theta3_rad", Truth, "rad", "true joint angle θ3", NAN, |r| r.truth.joint_position[2]),
    col!("true_theta4_rad", Truth, "rad", "true joint angle θ4", NAN, |r| r.truth.joint_position[3]),
    col!("true_dtheta1_rad_s", Truth, "rad/s", "true joint rate θ̇1", NAN, |r| r.truth.joint_velocity[0]),
    col!("true_dtheta2_rad_s", Truth, "rad/s", "true joint rate θ̇2", NAN, |r| r.truth.joint_velocity[1]),
    col!("true_dtheta3_rad_s", Truth, "rad/s", "true joint rate θ̇3", NAN, |r| r.truth.joint_velocity[2]),
    col!("true_dtheta4_rad_s", Truth, "rad/s", "true joint rate θ̇4", NAN, |r| r.truth.joint_velocity[3]),
    col!("true_f_r_n", Truth, "N", "true force of the bucket on the environment, r", NAN, |r| r.truth.bucket_force[0]),
    col!("true_f_z_n", Truth, "N", "true force of the bucket on the environment, z", NAN, |r| r.truth.bucket_force[1]),
    col!("true_tau_phi_nm", Truth, "N·m", "true torque of the bucket on the environment, φ", NAN, |r| r
        .truth
        .bucket_force[2]),
    col!("true_object_force_n", Truth, "N", "contact force on buried objects", NAN, |r| r.truth.object_force_n),
    col!("true_bucket_volume_m3", Truth, "m^3", "soil volume in the bucket", NAN, |r| r.truth.bucket_volume_m3),
    col!("true_removed_volume_m3", Truth, "m^3", "soil volume removed from the ground", NAN, |r| r
        .truth
        .removed_volume_m3),
    col!("true_pile_volume_m3", Truth, "m^3", "soil volume on the pile", NAN, |r| r.truth.pile_volume_m3),
    col!(int "true_soil_contact", Truth, "0/1", "bucket in soil", 0.0, |r| r.truth.soil_contact),
    col!(int "true_object_contact", Truth, "0/1", "bucket touches a buried object", 0.0, |r| r.truth.object_contact),
    col!(int "true_valves_powered", Truth, "0/1", "PVE supply powered in the plant (both relay halves closed)", 0.0, |r| r.truth.valves_powered),
    col!(int "true_ground_known", Truth, "0/1", "the plant has a ground: true_ground_z_m holds it", 0.0, |r| r.truth.ground_known),
    col!("true_ground_z_m", Truth, "m", "ground surface under the bucket tip", NAN, |r| r.truth.ground_z_under_tip_m),
];

/// The column with this name.
pub fn column(name: &str) -> Option<&'static Column> {
    COLUMNS.iter().find(|c| c.name == name)
}

/// Columns of one group, in writer order.
pub fn group_columns(group: Group) -> impl Iterator<Item = &'static Column> {
    COLUMNS.iter().filter(move |c| c.group == group)
}

/// Sensor-channel columns and the [`sensor_bits`] bit each one feeds (for deriving `valid`).
const SENSOR_BITS: &[(&str, u32)] = &[
    ("theta1_rad", sensor_bits::POSITION),
    ("y2_m", sensor_bits::POSITION),
    ("y3_m", sensor_bits::POSITION),
    ("y4_m", sensor_bits::POSITION),
    ("p_c1_pa", sensor_bits::CAP_PRESSURE),
    ("p_c2_pa", sensor_bits::CAP_PRESSURE),
    ("p_c3_pa", sensor_bits::CAP_PRESSURE),
    ("p_c4_pa", sensor_bits::CAP_PRESSURE),
    ("p_r1_pa", sensor_bits::ROD_PRESSURE),
    ("p_r2_pa", sensor_bits::ROD_PRESSURE),
    ("p_r3_pa", sensor_bits::ROD_PRESSURE),
    ("p_r4_pa", sensor_bits::ROD_PRESSURE),
    ("x_sp1_m", sensor_bits::SPOOL_POSITION),
    ("x_sp2_m", sensor_bits::SPOOL_POSITION),
    ("x_sp3_m", sensor_bits::SPOOL_POSITION),
    ("x_sp4_m", sensor_bits::SPOOL_POSITION),
    ("p_s_pa", sensor_bits::SUPPLY_PRESSURE),
    ("p_ls_pa", sensor_bits::LOAD_SENSE_PRESSURE),
    ("q_pump_m3s", sensor_bits::PUMP_FLOW),
    ("oil_temp_c", sensor_bits::OIL_TEMPERATURE),
    ("f_pin_x_n", sensor_bits::LOAD_CELL),
    ("f_pin_y_n", sensor_bits::LOAD_CELL),
    ("f_gh_n", sensor_bits::LOAD_CELL),
];

/// Errors of the CSV run log.
#[derive(Debug, thiserror::Error)]
pub enum RunLogError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("csv: {0}")]
    Csv(#[from] ::csv::Error),
    #[error("the log has no header row")]
    Empty,
    #[error("the log has no `time_s` column (columns found: {found})")]
    NoTime { found: String },
    #[error("column `{0}` appears twice in the header")]
    DuplicateColumn(String),
    #[error("row {row} (line {line}), column `{column}`: `{value}` is not a number")]
    NotANumber { row: usize, line: u64, column: String, value: String },
    #[error("row {row} (line {line}) has {found} fields, the header has {expected}")]
    FieldCount { row: usize, line: u64, found: usize, expected: usize },
    #[error("row {row} (line {line}): time_s = {time} is not finite")]
    TimeNotFinite { row: usize, line: u64, time: f64 },
    #[error("row {row} (line {line}): time_s = {time} s does not increase (previous row {previous} s)")]
    NonMonotonicTime { row: usize, line: u64, time: f64, previous: f64 },
    #[error("the log lacks columns needed here: {}", .0.join(", "))]
    Missing(Vec<&'static str>),
}

/// Writes run-log rows. The column set is fixed at creation: the time, commands and sensor
/// groups always, plus the optional groups asked for.
pub struct CsvLogWriter<W: Write> {
    out: ::csv::Writer<W>,
    columns: Vec<&'static Column>,
}

impl<W: Write> CsvLogWriter<W> {
    /// Starts a log with the mandatory groups plus `optional` (any of Supervisor, Reference,
    /// TaskReference, Truth); writes the header row.
    pub fn new(out: W, optional: &[Group]) -> Result<Self, RunLogError> {
        let columns: Vec<&'static Column> = COLUMNS
            .iter()
            .filter(|c| {
                matches!(c.group, Group::Time | Group::Commands | Group::Sensors) || optional.contains(&c.group)
            })
            .collect();
        let mut out = ::csv::WriterBuilder::new().has_headers(false).from_writer(out);
        for c in &columns {
            out.write_field(c.name)?;
        }
        out.write_record(None::<&[u8]>)?;
        Ok(Self { out, columns })
    }

    /// The names of the columns written, in order.
    pub fn column_names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.columns.iter().map(|c| c.name)
    }

    /// Appends one row. No allocation: numbers are formatted on the stack.
    pub fn write(&mut self, record: &LogRecord) -> Result<(), RunLogError> {
        let mut real = ryu::Buffer::new();
        let mut int = itoa::Buffer::new();
        for c in &self.columns {
            let v = (c.get)(record);
            match c.kind {
                Kind::Real => self.out.write_field(real.format(v))?,
                Kind::Integer => self.out.write_field(int.format(v as u64))?,
            }
        }
        self.out.write_record(None::<&[u8]>)?;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), RunLogError> {
        self.out.flush().map_err(|e| RunLogError::Io { path: "<log>".into(), source: e })
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(self) -> Result<W, RunLogError> {
        self.out.into_inner().map_err(|e| RunLogError::Io { path: "<log>".into(), source: e.into_error() })
    }
}

impl CsvLogWriter<std::io::BufWriter<std::fs::File>> {
    /// Creates (truncates) the file at `path`.
    pub fn create(path: &Path, optional: &[Group]) -> Result<Self, RunLogError> {
        let f =
            std::fs::File::create(path).map_err(|e| RunLogError::Io { path: path.display().to_string(), source: e })?;
        Self::new(std::io::BufWriter::new(f), optional)
    }
}

/// What the reader found besides the rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadReport {
    pub rows: usize,
    /// Documented columns absent from the file (filled with their default).
    pub missing: Vec<&'static str>,
    /// Columns of the file that are not part of the format (ignored).
    pub unknown: Vec<String>,
    /// Groups with at least one column present.
    pub groups_present: Vec<Group>,
    /// Median sample rate from the time column (Hz); `None` with fewer than two rows.
    pub rate_hz: Option<f64>,
    /// Largest relative deviation of a time step from the median step.
    pub max_step_jitter: f64,
    /// Number of NaN values per present column (only columns that have any).
    pub nan_counts: Vec<(&'static str, usize)>,
}

impl ReadReport {
    pub fn has_group(&self, group: Group) -> bool {
        self.groups_present.contains(&group)
    }

    /// One human-readable paragraph.
    pub fn summary(&self) -> String {
        let mut s = format!("{} rows", self.rows);
        if let Some(r) = self.rate_hz {
            s += &format!(", {r:.1} Hz");
        }
        let groups: Vec<&str> = self.groups_present.iter().map(|g| g.name()).collect();
        s += &format!(", groups: {}", groups.join(" "));
        if !self.missing.is_empty() {
            s += &format!("; missing columns: {}", self.missing.join(", "));
        }
        if !self.unknown.is_empty() {
            s += &format!("; ignored columns: {}", self.unknown.join(", "));
        }
        if !self.nan_counts.is_empty() {
            let n: Vec<String> = self.nan_counts.iter().map(|(c, n)| format!("{c}×{n}")).collect();
            s += &format!("; NaN values: {}", n.join(", "));
        }
        s
    }
}

/// A run log read into memory.
#[derive(Clone, Debug, Default)]
pub struct RunLog {
    pub records: Vec<LogRecord>,
    pub report: ReadReport,
}

impl RunLog {
    /// Checks that every column named is present in the file; the error lists all missing ones.
    pub fn require(&self, columns: &[&'static str]) -> Result<(), RunLogError> {
        let missing: Vec<&'static str> = columns.iter().copied().filter(|c| self.report.missing.contains(c)).collect();
        if missing.is_empty() { Ok(()) } else { Err(RunLogError::Missing(missing)) }
    }

    /// Checks that every column of the groups named is present.
    pub fn require_groups(&self, groups: &[Group]) -> Result<(), RunLogError> {
        let missing: Vec<&'static str> = COLUMNS
            .iter()
            .filter(|c| groups.contains(&c.group) && self.report.missing.contains(&c.name))
            .map(|c| c.name)
            .collect();
        if missing.is_empty() { Ok(()) } else { Err(RunLogError::Missing(missing)) }
    }

    /// Times of the rows (s).
    pub fn times(&self) -> Vec<f64> {
        self.records.iter().map(|r| r.time_s).collect()
    }

    /// One column as a vector (for plots and residuals).
    pub fn channel(&self, column: &Column) -> Vec<f64> {
        self.records.iter().map(|r| (column.get)(r)).collect()
    }
}

/// Commands and positions: what a replay through a plant needs.
pub const REPLAY_COLUMNS: &[&str] =
    &["time_s", "v_in1_v", "v_in2_v", "v_in3_v", "v_in4_v", "theta1_rad", "y2_m", "y3_m", "y4_m"];

/// Reads a run log from a file (see the module docs for the tolerance rules).
pub fn read_log(path: &Path) -> Result<RunLog, RunLogError> {
    let f = std::fs::File::open(path).map_err(|e| RunLogError::Io { path: path.display().to_string(), source: e })?;
    read_log_from(std::io::BufReader::new(f))
}

fn parse_value(s: &[u8]) -> Option<f64> {
    let s = std::str::from_utf8(s).ok()?.trim();
    if s.is_empty() {
        return Some(f64::NAN);
    }
    s.parse::<f64>().ok()
}

/// Reads a run log from any reader.
pub fn read_log_from<R: Read>(input: R) -> Result<RunLog, RunLogError> {
    let mut rdr =
        ::csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(::csv::Trim::All).from_reader(input);
    let mut row = ::csv::ByteRecord::new();
    if !rdr.read_byte_record(&mut row)? {
        return Err(RunLogError::Empty);
    }
    // Header: map file columns to documented ones.
    let mut mapping: Vec<Option<&'static Column>> = Vec::with_capacity(row.len());
    let mut report = ReadReport::default();
    let mut seen: Vec<&'static str> = Vec::new();
    for field in row.iter() {
        let name = String::from_utf8_lossy(field).trim().trim_start_matches('\u{feff}').to_string();
        match column(&name) {
            Some(c) => {
                if seen.contains(&c.name) {
                    return Err(RunLogError::DuplicateColumn(name));
                }
                seen.push(c.name);
                mapping.push(Some(c));
            }
            None => {
                report.unknown.push(name);
                mapping.push(None);
            }
        }
    }
    if !seen.contains(&"time_s") {
        let found: Vec<String> = row.iter().map(|f| String::from_utf8_lossy(f).into_owned()).collect();
        return Err(RunLogError::NoTime { found: found.join(",") });
    }
    report.missing = COLUMNS.iter().filter(|c| !seen.contains(&c.name)).map(|c| c.name).collect();
    for g in Group::ALL {
        if COLUMNS.iter().any(|c| c.group == g && seen.contains(&c.name)) {
            report.groups_present.push(g);
        }
    }
    let derived_valid = if seen.contains(&"sensor_valid") {
        None
    } else {
        let mut bits = 0u32;
        for (name, bit) in SENSOR_BITS {
            if seen.contains(name) {
                bits |= bit;
            }
        }
        // A channel group counts as measured only if every column feeding its bit is present.
        for (name, bit) in SENSOR_BITS {
            if !seen.contains(name) {
                bits &= !bit;
            }
        }
        Some(bits)
    };
    let template = {
        let mut r = LogRecord::nan();
        if let Some(bits) = derived_valid {
            r.sensors.valid = bits;
        }
        r
    };
    let mut nan_counts = vec![0usize; mapping.len()];
    let mut records = Vec::new();
    let mut previous = f64::NEG_INFINITY;
    let mut index = 0usize;
    while rdr.read_byte_record(&mut row)? {
        index += 1;
        let line = row.position().map_or(0, |p| p.line());
        if row.len() == 1 && row.get(0).is_some_and(|f| f.is_empty()) {
            continue; // blank line
        }
        if row.len() != mapping.len() {
            return Err(RunLogError::FieldCount { row: index, line, found: row.len(), expected: mapping.len() });
        }
        let mut rec = template;
        for (i, (field, col)) in row.iter().zip(&mapping).enumerate() {
            let Some(col) = col else { continue };
            let v = parse_value(field).ok_or_else(|| RunLogError::NotANumber {
                row: index,
                line,
                column: col.name.to_string(),
                value: String::from_utf8_lossy(field).into_owned(),
            })?;
            if v.is_nan() {
                nan_counts[i] += 1;
            }
            (col.set)(&mut rec, v);
        }
        if !rec.time_s.is_finite() {
            return Err(RunLogError::TimeNotFinite { row: index, line, time: rec.time_s });
        }
        if rec.time_s <= previous {
            return Err(RunLogError::NonMonotonicTime { row: index, line, time: rec.time_s, previous });
        }
        previous = rec.time_s;
        records.push(rec);
    }
    report.rows = records.len();
    report.nan_counts =
        mapping.iter().zip(&nan_counts).filter_map(|(c, n)| c.filter(|_| *n > 0).map(|c| (c.name, *n))).collect();
    if records.len() >= 2 {
        let mut dts: Vec<f64> = records.windows(2).map(|w| w[1].time_s - w[0].time_s).collect();
        dts.sort_by(f64::total_cmp);
        let median = dts[dts.len() / 2];
        report.rate_hz = Some(1.0 / median);
        report.max_step_jitter = dts.iter().map(|d| ((d - median) / median).abs()).fold(0.0, f64::max);
    }
    Ok(RunLog { records, report })
}

/// The documentation table of every column (Markdown), as in docs/runlog.md.
pub fn markdown_table() -> String {
    let mut s = String::from("| column | group | unit | description | if missing |\n|---|---|---|---|---|\n");
    for c in COLUMNS {
        let default = if c.name == "time_s" {
            "error".to_string()
        } else if c.default.is_nan() {
            "NaN".to_string()
        } else if c.name == "sensor_valid" {
            "derived".to_string()
        } else {
            format!("{}", c.default)
        };
        s += &format!("| `{}` | {} | {} | {} | {} |\n", c.name, c.group.name(), c.unit, c.description, default);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::{SampleHeader, ServiceId};

    fn sample(i: usize) -> LogRecord {
        let t = i as f64 * 1e-3;
        let mut r = LogRecord { time_s: t, ..LogRecord::default() };
        r.inputs = PlantInputs {
            header: SampleHeader::new(ServiceId::ValveIo),
            spool_voltage: [6.0, 6.0 + 0.3 * (t * 7.0).sin(), 5.5, 6.1],
            relief_voltage: 7.25,
            pump_speed: 0.8,
            enable: 1,
            _reserved: 0,
        };
        r.sensors.position = [0.1 * t, 0.7 + 0.01 * t, 0.8, 0.6];
        r.sensors.cap_pressure_pa = [1.0e6, 2.0e6 + t, 3.1e6, 4.2e6];
        r.sensors.rod_pressure_pa = [0.5e6, 0.25e6, 1.0 / 3.0, 0.0];
        r.sensors.spool_position_m = [0.0, 1.2e-3, -0.5e-3, 1e-9];
        r.sensors.supply_pressure_pa = 7.3e6;
        r.sensors.load_sense_pressure_pa = 6.2e6;
        r.sensors.pump_flow_m3s = 5.0e-4;
        r.sensors.oil_temperature_c = 41.5;
        r.sensors.load_cell_n = [f64::NAN; 3];
        r.sensors.valid = sensor_bits::ALL & !sensor_bits::LOAD_CELL;
        r.sensors.enable_line = 1;
        r.valve.gamma = 0.75;
        r.valve.flow_command_m3s = [0.0, 1e-4, -2e-5, 0.0];
        r.valve.v_dc_star = [0.0, 0.01, -0.002, 0.0];
        r.valve.p_sd_raw_pa = 5e6;
        r.valve.p_sd_mwmf_pa = 6e6;
        r.reference.position = [0.0, 0.7, 0.8, 0.6];
        r.reference.velocity = [0.0, 0.01, 0.0, 0.0];
        r.reference.mode = [0, 1, 1, 2];
        r.task_reference = [0.0, 1.8, 0.4, -1.0];
        r.truth.joint_position = [0.1 * t, 0.5, -1.2, -0.9];
        r.truth.joint_velocity = [0.1, 0.02, 0.0, -0.01];
        r.truth.bucket_force = [120.0, -30.0, 5.5];
        r.truth.valves_powered = 1;
        r.truth.soil_contact = 1;
        r
    }

    /// Compare two records on the columns of the given groups (NaN == NaN).
    fn same_on(a: &LogRecord, b: &LogRecord, groups: &[Group]) -> Result<(), String> {
        for c in COLUMNS.iter().filter(|c| groups.contains(&c.group)) {
            let (x, y) = ((c.get)(a), (c.get)(b));
            if !(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())) {
                return Err(format!("{}: {x} vs {y}", c.name));
            }
        }
        Ok(())
    }

    #[test]
    fn round_trip_is_bit_exact_with_all_groups() {
        let mut w = CsvLogWriter::new(Vec::new(), &Group::ALL).unwrap();
        let recs: Vec<LogRecord> = (0..50).map(sample).collect();
        for r in &recs {
            w.write(r).unwrap();
        }
        let bytes = w.into_inner().unwrap();
        let log = read_log_from(&bytes[..]).unwrap();
        assert_eq!(log.records.len(), 50);
        assert!(log.report.missing.is_empty(), "{:?}", log.report.missing);
        assert!(log.report.unknown.is_empty());
        for (a, b) in recs.iter().zip(&log.records) {
            same_on(a, b, &Group::ALL).unwrap();
        }
        let rate = log.report.rate_hz.unwrap();
        assert!((rate - 1000.0).abs() < 1e-6, "{rate}");
        assert_eq!(log.report.nan_counts, vec![("f_pin_x_n", 50), ("f_pin_y_n", 50), ("f_gh_n", 50)]);
    }

    #[test]
    fn same_records_give_same_bytes() {
        let write = || {
            let mut w = CsvLogWriter::new(Vec::new(), &[Group::Truth]).unwrap();
            for i in 0..20 {
                w.write(&sample(i)).unwrap();
            }
            w.into_inner().unwrap()
        };
        assert_eq!(write(), write());
    }

    #[test]
    fn optional_groups_are_reported_missing_and_filled_with_nan() {
        let mut w = CsvLogWriter::new(Vec::new(), &[]).unwrap();
        w.write(&sample(0)).unwrap();
        w.write(&sample(1)).unwrap();
        let bytes = w.into_inner().unwrap();
        let log = read_log_from(&bytes[..]).unwrap();
        assert!(log.report.has_group(Group::Sensors));
        assert!(!log.report.has_group(Group::Truth));
        assert!(log.report.missing.contains(&"gamma"));
        assert!(log.records[0].valve.gamma.is_nan());
        assert!(log.require(REPLAY_COLUMNS).is_ok());
        let err = log.require_groups(&[Group::Supervisor]).unwrap_err().to_string();
        assert!(err.contains("gamma") && err.contains("q_cmd2_m3s"), "{err}");
    }

    #[test]
    fn column_order_free_unknown_ignored_100hz_and_nan_fields() {
        let text = "y2_m, extra ,time_s,v_in2_v,p_s_pa\n\
                    0.70,1,0.00,6.5,NaN\n\
                    0.71,2,0.01,6.5,\n\
                    0.72,3,0.02,6.5,7e6\n";
        let log = read_log_from(text.as_bytes()).unwrap();
        assert_eq!(log.records.len(), 3);
        assert_eq!(log.report.unknown, vec!["extra".to_string()]);
        assert!((log.report.rate_hz.unwrap() - 100.0).abs() < 1e-6);
        assert_eq!(log.records[2].sensors.position[1], 0.72);
        assert_eq!(log.records[1].inputs.spool_voltage[1], 6.5);
        assert!(log.records[0].sensors.supply_pressure_pa.is_nan());
        assert!(log.records[1].sensors.supply_pressure_pa.is_nan());
        assert_eq!(log.records[2].sensors.supply_pressure_pa, 7e6);
        // defaults of missing command columns
        assert_eq!(log.records[0].inputs.spool_voltage[0], valve_limits::SPOOL_NEUTRAL_V);
        assert_eq!(log.records[0].inputs.enable, 1);
        assert_eq!(log.records[0].inputs.pump_speed, 1.0);
        // valid bits derived: only the supply-pressure channel is complete
        assert_eq!(log.records[0].sensors.valid, sensor_bits::SUPPLY_PRESSURE);
        let err = log.require(REPLAY_COLUMNS).unwrap_err().to_string();
        assert!(err.contains("theta1_rad") && err.contains("v_in1_v") && !err.contains("y2_m"), "{err}");
        assert_eq!(log.report.nan_counts, vec![("p_s_pa", 2)]);
    }

    #[test]
    fn bad_logs_are_clear_errors() {
        let e = read_log_from("time_s,y2_m\n0.0,1\n0.001,2\n0.001,3\n".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::NonMonotonicTime { row: 3, .. }), "{e}");
        assert!(e.to_string().contains("does not increase"));
        let e = read_log_from("y2_m,p_s_pa\n1,2\n".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::NoTime { .. }), "{e}");
        let e = read_log_from("time_s,y2_m\n0.0,abc\n".as_bytes()).unwrap_err();
        assert!(e.to_string().contains("`y2_m`") && e.to_string().contains("abc"), "{e}");
        let e = read_log_from("time_s,y2_m,y2_m\n".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::DuplicateColumn(_)));
        let e = read_log_from("time_s,y2_m\n0.0,1,2\n".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::FieldCount { found: 3, expected: 2, .. }), "{e}");
        let e = read_log_from("".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::Empty));
        let e = read_log_from("time_s\nNaN\n".as_bytes()).unwrap_err();
        assert!(matches!(e, RunLogError::TimeNotFinite { .. }));
    }

    #[test]
    fn column_names_are_unique_and_carry_units() {
        let mut names: Vec<&str> = COLUMNS.iter().map(|c| c.name).collect();
        names.sort();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n, "duplicate column names");
        let units = ["_s", "_v", "_frac", "_rad", "_m", "_pa", "_m3s", "_c", "_n", "_nm", "_rad_s", "_m_s", "_m3"];
        for c in COLUMNS {
            let unitless = c.kind == Kind::Integer || c.name == "gamma";
            assert!(unitless || units.iter().any(|u| c.name.ends_with(u)), "{} lacks a unit suffix", c.name);
        }
    }

    proptest::proptest! {
        /// Any values (NaN, infinities, subnormals, extremes) in any column read back
        /// bit-exactly (NaN as NaN), in any row count.
        #[test]
        fn any_values_round_trip(values in proptest::collection::vec(proptest::num::f64::ANY, COLUMNS.len()), ints in proptest::collection::vec(0u32..=u32::MAX, COLUMNS.len())) {
            let mut rec = LogRecord::nan();
            for (i, c) in COLUMNS.iter().enumerate() {
                match c.kind {
                    Kind::Real => (c.set)(&mut rec, values[i]),
                    Kind::Integer => (c.set)(&mut rec, f64::from(ints[i])),
                }
            }
            rec.time_s = values[0].abs().min(1e300);
            if !rec.time_s.is_finite() { rec.time_s = 1.0; }
            let mut w = CsvLogWriter::new(Vec::new(), &Group::ALL).unwrap();
            w.write(&rec).unwrap();
            let bytes = w.into_inner().unwrap();
            let back = read_log_from(&bytes[..]).unwrap();
            proptest::prop_assert_eq!(back.records.len(), 1);
            same_on(&rec, &back.records[0], &Group::ALL).map_err(proptest::test_runner::TestCaseError::fail)?;
        }
    }

    #[test]
    fn docs_list_every_column() {
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/runlog.md")).unwrap();
        for c in COLUMNS {
            assert!(doc.contains(&format!("`{}`", c.name)), "docs/runlog.md does not document `{}`", c.name);
        }
    }
}
