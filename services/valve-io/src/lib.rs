//! Valve I/O (DESIGN §1): the only process that touches actuators.
//!
//! - [`ValveIo`] is the pure component. Each cycle it takes the newest [`ValveCommand`] and the
//!   watchdog's [`SafetyState`] and decides what goes to the valves: the command if it is valid
//!   (schema, source, finite, in range), in sequence and fresh, and motion is allowed; otherwise
//!   **neutral** (spools centred at 6 V, relief valve at its minimum) by itself — on a stale
//!   command (not renewed for ≥ `stale_cycles`), an invalid one, a sequence gap, a safety hold or
//!   a stale/absent verdict (fail-safe). Every rejected sample is counted by kind.
//! - [`Backend`] is the hardware side: write spool/relief/enable, read sensors. The [`sim`]
//!   backend talks to the sim-plant process over `PLANT_INPUTS` / `PLANT_SENSORS`; other
//!   backends (SocketCAN …) come in their own issue, and [`open_backend`] refuses names not
//!   built in, naming the ones that are.
//! - [`plant_host`] is the other end of the sim backend: the process loop of a simulated plant
//!   with the independent enable relay (used by `henre-sim-plant` and test plants).

pub mod plant_host;
pub mod sim;

use henre_runtime::{Awaitable, ConfigError, Ipc, IpcError, Section, Tick, check_range};
use henre_shared_types::{
    SafetyState, SampleError, SensorFrame, ServiceId, ServiceState, ValveCommand, sensor_bits, valve_limits,
};
use henre_watchdog::SafetyView;
use serde::Deserialize;

/// `[valve-io]` section of the deployment file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ValveIoConfig {
    /// Hardware backend: `sim` in this build.
    pub backend: String,
    /// A valve command not renewed for this many cycles is stale → neutral.
    pub stale_cycles: u32,
    /// A watchdog verdict not renewed for this many cycles is stale → neutral, enable off.
    pub safety_stale_cycles: u32,
    /// Real time: how long after the period boundary to wait for the valve command (µs).
    pub command_wait_us: u32,
    /// Sensors not renewed by the backend for this many cycles: valve-io reports `Holding`.
    pub sensor_stale_cycles: u32,
    /// Engine/pump speed as a fraction of rated, sent to the plant.
    pub pump_speed: f64,
}

impl Default for ValveIoConfig {
    fn default() -> Self {
        Self {
            backend: "sim".into(),
            stale_cycles: 3,
            safety_stale_cycles: 5,
            command_wait_us: 700,
            sensor_stale_cycles: 5,
            pump_speed: 1.0,
        }
    }
}

impl Section for ValveIoConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        check_range("stale_cycles", self.stale_cycles, 1, 1000)?;
        check_range("safety_stale_cycles", self.safety_stale_cycles, 1, 1000)?;
        check_range("command_wait_us", self.command_wait_us, 0, 1000)?;
        check_range("sensor_stale_cycles", self.sensor_stale_cycles, 1, 1000)?;
        if !self.pump_speed.is_finite() || self.pump_speed <= 0.0 || self.pump_speed > 1.0 {
            return Err(ConfigError::invalid("pump_speed", self.pump_speed, "(0, 1]"));
        }
        Ok(())
    }
}

/// Why the output is neutral this cycle.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Neutral {
    /// Not neutral: the command goes out.
    No = 0,
    /// No valid command seen yet.
    NoCommand = 1,
    /// The command was not renewed for `stale_cycles`.
    Stale = 2,
    /// The newest command was rejected (invalid or out of sequence).
    Rejected = 3,
    /// The watchdog holds the machine.
    SafetyHold = 4,
    /// No fresh watchdog verdict (fail-safe).
    SafetyStale = 5,
}

/// What goes to the valves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveOutputs {
    /// PVES input voltage per section (V).
    pub spool_voltage: [f64; 4],
    /// Relief-valve voltage (V).
    pub relief_voltage: f64,
    /// valve-io's half of the PVE supply relay.
    pub enable: bool,
    pub neutral: Neutral,
}

impl ValveOutputs {
    pub const fn neutral(reason: Neutral, enable: bool) -> Self {
        Self {
            spool_voltage: [valve_limits::SPOOL_NEUTRAL_V; 4],
            relief_voltage: valve_limits::RELIEF_MIN_V,
            enable,
            neutral: reason,
        }
    }
}

/// Rejected input samples by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rejections {
    pub schema: u64,
    pub unknown_source: u64,
    pub wrong_source: u64,
    pub not_finite: u64,
    pub out_of_range: u64,
    pub invalid_code: u64,
    pub sequence_gap: u64,
    pub sequence_backwards: u64,
    pub safety_invalid: u64,
    pub sensor_frames: u64,
    pub sensor_channels: u64,
}

impl Rejections {
    /// Every rejected sample (channels of a sensor frame count once per frame).
    pub fn total(&self) -> u64 {
        self.schema
            + self.unknown_source
            + self.wrong_source
            + self.not_finite
            + self.out_of_range
            + self.invalid_code
            + self.sequence_gap
            + self.sequence_backwards
            + self.safety_invalid
            + self.sensor_frames
    }

    fn count(&mut self, e: &SampleError) {
        match e {
            SampleError::SchemaVersion { .. } => self.schema += 1,
            SampleError::UnknownSource(_) => self.unknown_source += 1,
            SampleError::NotFinite { .. } => self.not_finite += 1,
            SampleError::OutOfRange { .. } => self.out_of_range += 1,
            SampleError::InvalidCode { .. } => self.invalid_code += 1,
        }
    }
}

/// The valve-io component.
#[derive(Clone, Debug)]
pub struct ValveIo {
    stale_cycles: u32,
    safety: SafetyView,
    last_key: Option<(u64, u64)>,
    last_seq: Option<u64>,
    accepted: Option<ValveCommand>,
    age: u32,
    rejected_now: bool,
    rejections: Rejections,
    restarts: u64,
    stale_events: u64,
    neutral: Neutral,
    sensor_age: u32,
    sensor_stale_cycles: u32,
}

impl ValveIo {
    pub fn new(cfg: &ValveIoConfig) -> Self {
        Self {
            stale_cycles: cfg.stale_cycles,
            safety: SafetyView::new(cfg.safety_stale_cycles),
            last_key: None,
            last_seq: None,
            accepted: None,
            age: u32::MAX,
            rejected_now: false,
            rejections: Rejections::default(),
            restarts: 0,
            stale_events: 0,
            neutral: Neutral::NoCommand,
            sensor_age: u32::MAX,
            sensor_stale_cycles: cfg.sensor_stale_cycles,
        }
    }

    /// Offer a received command. Offer every sample that arrived since the last cycle, oldest
    /// first ([`henre_runtime::Input::for_each_new`]) so the sequence check sees the stream as
    /// it was sent; the same sample offered again is ignored. The newest offered sample decides
    /// whether this cycle's output is rejected.
    pub fn offer(&mut self, c: &ValveCommand) {
        let key = (c.header.seq, c.header.stamp_ns);
        if self.last_key != Some(key) {
            self.last_key = Some(key);
            self.accept(c);
        }
    }

    /// Decide this cycle's output from the commands offered and the newest verdict at hand.
    pub fn step(&mut self, safety: Option<&SafetyState>) -> ValveOutputs {
        let before = self.safety.invalid();
        self.safety.observe(safety);
        self.rejections.safety_invalid += self.safety.invalid() - before;
        let out = if !self.safety.fresh() {
            ValveOutputs::neutral(Neutral::SafetyStale, false)
        } else if !self.safety.motion_allowed() {
            ValveOutputs::neutral(Neutral::SafetyHold, false)
        } else if self.rejected_now {
            ValveOutputs::neutral(Neutral::Rejected, true)
        } else {
            match &self.accepted {
                None => ValveOutputs::neutral(Neutral::NoCommand, true),
                Some(_) if self.age >= self.stale_cycles => ValveOutputs::neutral(Neutral::Stale, true),
                Some(c) => ValveOutputs {
                    spool_voltage: c.spool_voltage,
                    relief_voltage: c.relief_voltage,
                    enable: true,
                    neutral: Neutral::No,
                },
            }
        };
        if out.neutral == Neutral::Stale && self.neutral != Neutral::Stale {
            self.stale_events += 1;
        }
        self.neutral = out.neutral;
        // A rejection holds for the cycle it arrived in; the age counts cycles since the last
        // accepted command.
        self.rejected_now = false;
        self.age = self.age.saturating_add(1);
        out
    }

    fn accept(&mut self, c: &ValveCommand) {
        self.rejected_now = true;
        if let Err(e) = c.validate() {
            self.rejections.count(&e);
            // The output is neutral already; the next sample starts the sequence afresh so one
            // garbled sample is counted once, not again as a gap.
            self.last_seq = None;
            return;
        }
        if c.header.source != ServiceId::Supervisor as u32 {
            self.rejections.wrong_source += 1;
            self.last_seq = None;
            return;
        }
        let seq = c.header.seq;
        match self.last_seq {
            None => {}
            Some(p) if seq == p + 1 => {}
            // A restarted publisher counts from 1 again: a new stream, not a gap.
            Some(_) if seq == 1 => self.restarts += 1,
            Some(p) if seq > p + 1 => {
                self.rejections.sequence_gap += 1;
                self.last_seq = Some(seq);
                return;
            }
            // An old sample (duplicate or reordered): ignored, the stream position is kept.
            Some(_) => {
                self.rejections.sequence_backwards += 1;
                return;
            }
        }
        self.last_seq = Some(seq);
        self.rejected_now = false;
        self.accepted = Some(*c);
        self.age = 0;
    }

    /// Convenience for one sample per cycle: [`ValveIo::offer`] then [`ValveIo::step`].
    pub fn step_with(&mut self, cmd: Option<&ValveCommand>, safety: Option<&SafetyState>) -> ValveOutputs {
        if let Some(c) = cmd {
            self.offer(c);
        }
        self.step(safety)
    }

    /// Check a sensor frame from the backend: channels flagged valid but not finite are
    /// cleared (and counted); a frame with a bad header is dropped. Call once per cycle with
    /// `None` when the backend had no new reading.
    pub fn sensors(&mut self, frame: Option<SensorFrame>) -> Option<SensorFrame> {
        self.sensor_age = self.sensor_age.saturating_add(1);
        let mut f = frame?;
        if f.header.schema_version != henre_shared_types::SCHEMA_VERSION || f.enable_line > 1 {
            self.rejections.sensor_frames += 1;
            return None;
        }
        let mut bad = 0u32;
        let mut clear = |bit: u32, values: &[f64]| {
            if f.valid & bit != 0 && !values.iter().all(|v| v.is_finite()) {
                bad |= bit;
            }
        };
        clear(sensor_bits::POSITION, &f.position);
        clear(sensor_bits::CAP_PRESSURE, &f.cap_pressure_pa);
        clear(sensor_bits::ROD_PRESSURE, &f.rod_pressure_pa);
        clear(sensor_bits::SPOOL_POSITION, &f.spool_position_m);
        clear(sensor_bits::SUPPLY_PRESSURE, &[f.supply_pressure_pa]);
        clear(sensor_bits::LOAD_SENSE_PRESSURE, &[f.load_sense_pressure_pa]);
        clear(sensor_bits::PUMP_FLOW, &[f.pump_flow_m3s]);
        clear(sensor_bits::OIL_TEMPERATURE, &[f.oil_temperature_c]);
        clear(sensor_bits::LOAD_CELL, &f.load_cell_n);
        if bad != 0 {
            f.valid &= !bad;
            self.rejections.sensor_channels += u64::from(bad.count_ones());
            self.rejections.sensor_frames += 1;
        }
        self.sensor_age = 0;
        Some(f)
    }

    /// The state for the heartbeat: `Syncing` before the first command, `Holding` while neutral
    /// because of its own inputs (stale/rejected command, stale sensors), else `Healthy` — a
    /// neutral output commanded by the watchdog is doing the job right.
    pub fn state(&self) -> ServiceState {
        if self.sensor_age >= self.sensor_stale_cycles {
            return ServiceState::Holding;
        }
        match self.neutral {
            Neutral::No | Neutral::SafetyHold | Neutral::SafetyStale => {
                if self.accepted.is_some() {
                    ServiceState::Healthy
                } else {
                    ServiceState::Syncing
                }
            }
            Neutral::NoCommand => ServiceState::Syncing,
            Neutral::Stale | Neutral::Rejected => ServiceState::Holding,
        }
    }

    pub fn rejections(&self) -> &Rejections {
        &self.rejections
    }

    /// Publisher restarts seen (sequence restarting at 1).
    pub fn publisher_restarts(&self) -> u64 {
        self.restarts
    }

    /// Transitions into the stale-command neutral.
    pub fn stale_events(&self) -> u64 {
        self.stale_events
    }

    /// The last accepted command.
    pub fn accepted(&self) -> Option<&ValveCommand> {
        self.accepted.as_ref()
    }

    pub fn neutral(&self) -> Neutral {
        self.neutral
    }
}

/// A backend failure.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    #[error("valve-io backend `{name}` is not available in this build (available: {available})")]
    Unavailable { name: String, available: String },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// The hardware side of valve-io.
pub trait Backend {
    fn name(&self) -> &'static str;
    /// A new sensor reading since the last call, if any (non-blocking).
    fn read(&mut self, tick: &Tick) -> Result<Option<SensorFrame>, BackendError>;
    /// Drive the valves and the valve-io half of the enable relay.
    fn write(&mut self, tick: &Tick, out: &ValveOutputs) -> Result<(), BackendError>;
    /// Lockstep: the input that clocks this backend (the simulated machine), if any.
    fn clock(&mut self) -> Option<&mut dyn Awaitable>;
}

/// Backends built into this binary.
pub const BACKENDS: [&str; 1] = ["sim"];

/// Open the backend named in the config; unknown names are refused with the list of available
/// ones.
pub fn open_backend(cfg: &ValveIoConfig, ipc: &Ipc, lockstep: bool) -> Result<Box<dyn Backend>, BackendError> {
    match cfg.backend.as_str() {
        "sim" => Ok(Box::new(sim::SimBackend::new(ipc, lockstep, cfg.pump_speed)?)),
        other => Err(BackendError::Unavailable { name: other.to_string(), available: BACKENDS.join(", ") }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::SampleHeader;

    fn cfg() -> ValveIoConfig {
        ValveIoConfig::default()
    }

    fn safety(seq: u64, hold: bool) -> SafetyState {
        SafetyState {
            header: SampleHeader { seq, stamp_ns: seq, ..SampleHeader::new(ServiceId::Watchdog) },
            hold: u32::from(hold),
            enable_line: u32::from(!hold),
            ..Default::default()
        }
    }

    fn cmd(seq: u64, v: f64) -> ValveCommand {
        let mut c = ValveCommand::neutral(ServiceId::Supervisor);
        c.header.seq = seq;
        c.header.stamp_ns = seq * 1000;
        c.spool_voltage = [v, 6.0, 6.0, 6.0];
        c.relief_voltage = 5.0;
        c
    }

    #[test]
    fn passes_a_valid_fresh_command_when_released() {
        let mut v = ValveIo::new(&cfg());
        let o = v.step_with(Some(&cmd(1, 7.5)), Some(&safety(1, false)));
        assert_eq!(o.neutral, Neutral::No);
        assert_eq!((o.spool_voltage[0], o.relief_voltage, o.enable), (7.5, 5.0, true));
        assert_eq!(v.state(), ServiceState::Holding, "no sensors yet");
        v.sensors(Some(SensorFrame { header: SampleHeader::new(ServiceId::SimPlant), ..Default::default() }));
        assert_eq!(v.state(), ServiceState::Healthy);
    }

    #[test]
    fn goes_neutral_on_stale_command_after_n_cycles() {
        let mut v = ValveIo::new(&cfg());
        let c = cmd(1, 8.0);
        // accepted in cycle 1, not renewed in cycles 2, 3, 4: stale (3 cycles) in cycle 4
        for s in 1..=4u64 {
            let o = v.step_with(Some(&c), Some(&safety(s, false)));
            assert_eq!(o.neutral, if s < 4 { Neutral::No } else { Neutral::Stale }, "cycle {s}");
        }
        assert_eq!(v.step_with(Some(&c), Some(&safety(5, false))).neutral, Neutral::Stale);
        assert_eq!(v.stale_events(), 1);
        assert_eq!(v.step_with(Some(&cmd(2, 8.0)), Some(&safety(6, false))).neutral, Neutral::No);
    }

    #[test]
    fn rejects_invalid_samples_and_counts_by_kind() {
        let mut v = ValveIo::new(&cfg());
        let mut s = 0;
        let mut sf = || {
            s += 1;
            safety(s, false)
        };
        assert_eq!(v.step_with(Some(&cmd(1, 7.0)), Some(&sf())).neutral, Neutral::No);
        let mut bad = cmd(2, f64::NAN);
        assert_eq!(v.step_with(Some(&bad), Some(&sf())).neutral, Neutral::Rejected);
        bad = cmd(3, 11.0);
        assert_eq!(v.step_with(Some(&bad), Some(&sf())).neutral, Neutral::Rejected);
        bad = cmd(4, 7.0);
        bad.header.schema_version = 9;
        assert_eq!(v.step_with(Some(&bad), Some(&sf())).neutral, Neutral::Rejected);
        bad = cmd(5, 7.0);
        bad.header.source = ServiceId::Planner as u32;
        assert_eq!(v.step_with(Some(&bad), Some(&sf())).neutral, Neutral::Rejected);
        // after a rejected sample the sequence restarts: the next valid one is accepted
        assert_eq!(v.step_with(Some(&cmd(2, 7.0)), Some(&sf())).neutral, Neutral::No);
        assert_eq!(v.step_with(Some(&cmd(9, 7.0)), Some(&sf())).neutral, Neutral::Rejected, "gap");
        assert_eq!(v.step_with(Some(&cmd(10, 7.0)), Some(&sf())).neutral, Neutral::No, "resynchronised");
        assert_eq!(v.step_with(Some(&cmd(4, 7.0)), Some(&sf())).neutral, Neutral::Rejected, "backwards");
        assert_eq!(v.step_with(Some(&cmd(11, 7.0)), Some(&sf())).neutral, Neutral::No, "stream position kept");
        assert_eq!(v.step_with(Some(&cmd(1, 7.0)), Some(&sf())).neutral, Neutral::No, "publisher restart");
        let r = v.rejections();
        assert_eq!(
            (r.not_finite, r.out_of_range, r.schema, r.wrong_source, r.sequence_gap, r.sequence_backwards),
            (1, 1, 1, 1, 1, 1)
        );
        assert_eq!(r.total(), 6);
        assert_eq!(v.publisher_restarts(), 1);
    }

    #[test]
    fn several_samples_in_one_cycle_are_checked_in_order() {
        let mut v = ValveIo::new(&cfg());
        v.offer(&cmd(1, 7.0));
        v.offer(&cmd(2, 7.5));
        let o = v.step(Some(&safety(1, false)));
        assert_eq!((o.neutral, o.spool_voltage[0]), (Neutral::No, 7.5));
        v.offer(&cmd(3, 8.0));
        v.offer(&cmd(3, 8.0));
        assert_eq!(v.step(Some(&safety(2, false))).spool_voltage[0], 8.0);
        assert_eq!(v.rejections().total(), 0);
        // a bad sample followed by a good one in the same cycle: the newest decides
        v.offer(&cmd(4, f64::NAN));
        v.offer(&cmd(5, 7.0));
        assert_eq!(v.step(Some(&safety(3, false))).neutral, Neutral::No);
        assert_eq!(v.rejections().not_finite, 1);
        v.offer(&cmd(6, 7.0));
        v.offer(&cmd(7, f64::NAN));
        assert_eq!(v.step(Some(&safety(4, false))).neutral, Neutral::Rejected);
    }

    #[test]
    fn safety_hold_or_stale_verdict_forces_neutral_and_drops_enable() {
        let mut v = ValveIo::new(&cfg());
        let o = v.step_with(Some(&cmd(1, 7.0)), None);
        assert_eq!((o.neutral, o.enable), (Neutral::SafetyStale, false));
        let o = v.step_with(Some(&cmd(2, 7.0)), Some(&safety(1, true)));
        assert_eq!((o.neutral, o.enable, o.spool_voltage[0], o.relief_voltage), (Neutral::SafetyHold, false, 6.0, 0.0));
        let same = safety(2, false);
        assert_eq!(v.step_with(Some(&cmd(3, 7.0)), Some(&same)).neutral, Neutral::No);
        for c in 4..8 {
            v.step_with(Some(&cmd(c, 7.0)), Some(&same));
        }
        assert_eq!(
            v.step_with(Some(&cmd(8, 7.0)), Some(&same)).neutral,
            Neutral::SafetyStale,
            "watchdog silent for 5 cycles"
        );
    }

    #[test]
    fn sensor_channels_that_are_not_finite_are_cleared() {
        let mut v = ValveIo::new(&cfg());
        let mut f = SensorFrame {
            header: SampleHeader::new(ServiceId::SimPlant),
            valid: sensor_bits::ALL,
            ..Default::default()
        };
        f.cap_pressure_pa[2] = f64::INFINITY;
        let out = v.sensors(Some(f)).expect("frame kept");
        assert_eq!(out.valid, sensor_bits::ALL & !sensor_bits::CAP_PRESSURE);
        assert_eq!(v.rejections().sensor_channels, 1);
        f.header.schema_version = 0;
        assert!(v.sensors(Some(f)).is_none());
        for _ in 0..5 {
            v.sensors(None);
        }
        assert_eq!(v.state(), ServiceState::Holding, "sensors stale for 5 cycles");
    }

    #[test]
    fn unknown_backend_is_refused_with_the_list() {
        let p = henre_runtime::ScopedPrefix::new("vio_be");
        let ipc = Ipc::new(p.as_str(), "t", None).expect("node");
        let c = ValveIoConfig { backend: "socketcan".into(), ..cfg() };
        let e = open_backend(&c, &ipc, false).err().expect("refused").to_string();
        assert!(e.contains("socketcan") && e.contains("available: sim"), "{e}");
    }
}
