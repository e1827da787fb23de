//! The in-process chain: command source → [`Planner`] → [`Supervisor`] → valve-io gate
//! ([`ValveIo`]) → [`Plant`] (with an [`Environment`]) → [`SensorFrame`], one tick per 1 ms,
//! stamping every sample with the [`Stamper`] of the process that would publish it, in the order
//! and with the clock of a lockstep multi-process run (DESIGN §2):
//!
//! 1. the plant (clock source) steps tick k with the valve-io inputs of tick k−1 (neutral and
//!    relay open before the first) and the watchdog verdict of tick k−1 through the plant's
//!    enable relay ([`EnableRelay`]); its frame is stamped `SimPlant`, tick k, k·T;
//! 2. valve-io checks the frame ([`ValveIo::sensors`]) and re-publishes it (`ValveIo`, origin =
//!    the plant's stamp);
//! 3. the watchdog's verdict of tick k (released: the in-process loop has no deadlines to miss);
//! 4. the source's command (`Haptic`; a cylinder source stands in for the planner);
//! 5. the planner: `CylinderCommand` and `HapticFeedback` (`Planner`, origin = the frame's stamp);
//! 6. the supervisor: `ValveCommand` (`Supervisor`, origin = the frame's stamp);
//! 7. the valve-io gate ([`ValveIo::offer`], [`ValveIo::step`]) → `PlantInputs` (`ValveIo`), applied in tick k+1.
//!
//! [`ClosedLoop::step`] allocates nothing (the plant, planner, supervisor and gate don't).

use henre_machine::Machine;
use henre_planner::{Planner, PlannerConfig, PlannerError};
use henre_shared_types::{
    CylinderCommand, HapticCommand, HapticFeedback, PlantInputs, PlantTruth, SafetyState, SampleHeader, SensorFrame,
    ServiceId, Stamper, ValveCommand,
};
use henre_sim_plant::{Environment, Plant, PlantConfig, PlantError};
use henre_supervisor::{Supervisor, SupervisorConfig, SupervisorError};
use henre_valve_io::plant_host::{EnableRelay, NEUTRAL_INPUTS};
use henre_valve_io::{ValveIo, ValveIoConfig};

use crate::source::{CommandSource, SourceCommand};

/// Control period (ns).
pub const PERIOD_NS: u64 = henre_shared_types::CONTROL_PERIOD_NS;
/// Control period (s).
pub const PERIOD_S: f64 = PERIOD_NS as f64 * 1e-9;

/// Everything a closed-loop run is built from.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopConfig {
    pub plant: PlantConfig,
    pub supervisor: SupervisorConfig,
    pub planner: PlannerConfig,
    /// The gate's settings; `pump_speed` is the engine speed sent to the plant.
    pub valve_io: ValveIoConfig,
    /// Cycles a watchdog verdict stays fresh at the plant's relay.
    pub relay_stale_cycles: u32,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            plant: PlantConfig::default(),
            supervisor: SupervisorConfig::default(),
            planner: PlannerConfig::default(),
            valve_io: ValveIoConfig::default(),
            relay_stale_cycles: 5,
        }
    }
}

/// Why a loop could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error(transparent)]
    Supervisor(#[from] SupervisorError),
    #[error(transparent)]
    Planner(#[from] PlannerError),
    #[error("valve-io config: {0}")]
    ValveIo(String),
}

/// Every sample of one tick (k ≥ 1, time k·T).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickSamples {
    pub tick: u64,
    pub time_s: f64,
    /// The inputs the plant stepped with during this tick (published by valve-io at k−1).
    pub applied: PlantInputs,
    /// What the sensors read at the end of the tick, as valve-io publishes it.
    pub sensors: SensorFrame,
    pub truth: PlantTruth,
    /// The source's command of this tick (task sources; default for cylinder sources).
    pub haptic: HapticCommand,
    /// Whether the command went through the planner.
    pub through_planner: bool,
    pub cylinder: CylinderCommand,
    pub feedback: HapticFeedback,
    pub valve: ValveCommand,
    /// What valve-io sends to the plant for the next tick.
    pub inputs: PlantInputs,
}

/// Fault counts of every component since the start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LoopFaults {
    pub planner: u64,
    pub supervisor: u64,
    pub valve_io_rejections: u64,
    pub valve_io_neutral_ticks: u64,
    pub plant_invalid_input_ticks: u64,
    pub plant_pves_faults: u64,
    pub plant_numeric_resets: u64,
}

/// The chain of components (see the module docs).
pub struct ClosedLoop {
    pub machine: Machine,
    pub planner: Planner,
    pub supervisor: Supervisor,
    pub gate: ValveIo,
    pub plant: Plant,
    relay: EnableRelay,
    pump_speed: f64,
    st_plant: Stamper,
    st_sensors: Stamper,
    st_watchdog: Stamper,
    st_haptic: Stamper,
    st_cylinder: Stamper,
    st_feedback: Stamper,
    st_valve: Stamper,
    st_inputs: Stamper,
    tick: u64,
    next_inputs: PlantInputs,
    last_safety: Option<SafetyState>,
    feedback: HapticFeedback,
    neutral_ticks: u64,
    last: TickSamples,
    /// Whether the supervisor produced the last tick's valve command (not a dropped frame).
    valve_fresh: bool,
}

impl ClosedLoop {
    pub fn new(config: &LoopConfig, machine: &Machine, seed: u64) -> Result<Self, LoopError> {
        use henre_runtime::Section;
        config.valve_io.validate().map_err(|e| LoopError::ValveIo(e.to_string()))?;
        Ok(Self {
            machine: machine.clone(),
            planner: Planner::new(&config.planner, machine)?,
            supervisor: Supervisor::new(&config.supervisor, machine)?,
            gate: ValveIo::new(&config.valve_io),
            plant: Plant::new(&config.plant, machine, seed)?,
            relay: EnableRelay::new(config.relay_stale_cycles.max(1)),
            pump_speed: config.valve_io.pump_speed,
            st_plant: Stamper::new(ServiceId::SimPlant),
            st_sensors: Stamper::new(ServiceId::ValveIo),
            st_watchdog: Stamper::new(ServiceId::Watchdog),
            st_haptic: Stamper::new(ServiceId::Haptic),
            st_cylinder: Stamper::new(ServiceId::Planner),
            st_feedback: Stamper::new(ServiceId::Planner),
            st_valve: Stamper::new(ServiceId::Supervisor),
            st_inputs: Stamper::new(ServiceId::ValveIo),
            tick: 0,
            next_inputs: NEUTRAL_INPUTS,
            last_safety: None,
            feedback: HapticFeedback { header: SampleHeader::new(ServiceId::Planner), ..HapticFeedback::default() },
            neutral_ticks: 0,
            last: TickSamples::default(),
            valve_fresh: false,
        })
    }

    /// Ticks run so far.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// The samples of the last tick.
    pub fn last(&self) -> &TickSamples {
        &self.last
    }

    /// Engine/pump speed sent to the plant from the next tick on (fraction of rated, (0, 1]).
    pub fn set_pump_speed(&mut self, fraction: f64) {
        if fraction.is_finite() && fraction > 0.0 {
            self.pump_speed = fraction.min(1.0);
        }
    }

    pub fn faults(&self) -> LoopFaults {
        let pf = self.plant.faults();
        LoopFaults {
            planner: self.planner.faults().total(),
            supervisor: self.supervisor.faults().total(),
            valve_io_rejections: self.gate.rejections().total(),
            valve_io_neutral_ticks: self.neutral_ticks,
            plant_invalid_input_ticks: pf.invalid_input_ticks,
            plant_pves_faults: pf.pves_faults,
            plant_numeric_resets: pf.numeric_resets,
        }
    }

    /// One tick of the whole chain with the source's command.
    pub fn step(&mut self, source: &mut dyn CommandSource, env: &mut dyn Environment) -> &TickSamples {
        let mut cmd = |t: f64, s: &SensorFrame, fb: &HapticFeedback| source.command(t, s, fb);
        self.step_with(&mut cmd, env);
        if self.valve_fresh {
            source.observe_valve(&self.last.valve);
        }
        &self.last
    }

    /// One tick with a command closure (what [`ClosedLoop::step`] does with a source).
    pub fn step_with(
        &mut self,
        command: &mut dyn FnMut(f64, &SensorFrame, &HapticFeedback) -> SourceCommand,
        env: &mut dyn Environment,
    ) -> &TickSamples {
        let (mut samples, sensors, safety) = self.sense(env);
        let (k, now, t) = (samples.tick, samples.tick * PERIOD_NS, samples.time_s);
        // 4–6 — source, planner, supervisor (a dropped frame: nothing new for them this tick)
        let valve = match sensors {
            Some(f) => {
                let origin = f.header.stamp_ns;
                let (cyl, fb) = match command(t, &f, &self.feedback) {
                    SourceCommand::Task(mut h) => {
                        self.st_haptic.stamp(&mut h.header, k, now, 0);
                        samples.haptic = h;
                        samples.through_planner = true;
                        let (mut c, mut fb) = self.planner.step(&f, &h);
                        self.st_cylinder.stamp(&mut c.header, k, now, origin);
                        self.st_feedback.stamp(&mut fb.header, k, now, origin);
                        (c, fb)
                    }
                    SourceCommand::Cylinder(mut c) => {
                        self.st_cylinder.stamp(&mut c.header, k, now, origin);
                        (c, self.feedback)
                    }
                };
                self.feedback = fb;
                samples.cylinder = cyl;
                samples.feedback = fb;
                let mut v = self.supervisor.step(&f, &cyl);
                self.st_valve.stamp(&mut v.header, k, now, origin);
                Some(v)
            }
            None => None,
        };
        self.actuate(samples, valve, safety)
    }

    /// One tick where `command` stands in for the supervisor (calibration runs): it gets the
    /// checked sensor frame and returns the valve command, which goes through the same gate.
    pub fn step_valve(
        &mut self,
        command: &mut dyn FnMut(f64, &SensorFrame) -> ValveCommand,
        env: &mut dyn Environment,
    ) -> &TickSamples {
        let (samples, sensors, safety) = self.sense(env);
        let (k, now, t) = (samples.tick, samples.tick * PERIOD_NS, samples.time_s);
        let valve = sensors.map(|f| {
            let mut v = command(t, &f);
            self.st_valve.stamp(&mut v.header, k, now, f.header.stamp_ns);
            v
        });
        self.actuate(samples, valve, safety)
    }

    /// Steps 1–3: the plant, valve-io's sensor check, the watchdog verdict.
    fn sense(&mut self, env: &mut dyn Environment) -> (TickSamples, Option<SensorFrame>, SafetyState) {
        self.tick += 1;
        let k = self.tick;
        let now = k * PERIOD_NS;
        let t = k as f64 * PERIOD_S;
        // 1 — plant, with the inputs and the verdict of tick k−1
        let applied = self.next_inputs;
        let powered = self.relay.step(applied.enable == 1, self.last_safety.as_ref());
        let (mut frame, mut truth) = self.plant.step(&applied, powered, env);
        frame.enable_line = u32::from(powered);
        truth.valves_powered = u32::from(powered);
        self.st_plant.stamp(&mut frame.header, k, now, 0);
        truth.header = frame.header;
        // 2 — valve-io re-publishes the checked frame
        let plant_stamp = frame.header.stamp_ns;
        let sensors = match self.gate.sensors(Some(frame)) {
            Some(mut f) => {
                self.st_sensors.stamp(&mut f.header, k, now, plant_stamp);
                Some(f)
            }
            None => None,
        };
        // 3 — watchdog verdict of this tick (released)
        let mut safety = SafetyState { hold: 0, enable_line: 1, ..SafetyState::default() };
        self.st_watchdog.stamp(&mut safety.header, k, now, 0);
        let mut samples = TickSamples { tick: k, time_s: t, applied, truth, ..TickSamples::default() };
        if let Some(f) = sensors {
            samples.sensors = f;
        }
        (samples, sensors, safety)
    }

    /// Step 7: the gate and the inputs for the next tick.
    fn actuate(&mut self, mut samples: TickSamples, valve: Option<ValveCommand>, safety: SafetyState) -> &TickSamples {
        let (k, now) = (samples.tick, samples.tick * PERIOD_NS);
        // 7 — the gate
        if let Some(v) = valve.as_ref() {
            self.gate.offer(v);
        }
        let out = self.gate.step(Some(&safety));
        if out.neutral != henre_valve_io::Neutral::No {
            self.neutral_ticks += 1;
        }
        let mut inputs = PlantInputs {
            spool_voltage: out.spool_voltage,
            relief_voltage: out.relief_voltage,
            pump_speed: self.pump_speed,
            enable: u32::from(out.enable),
            ..PlantInputs::default()
        };
        self.st_inputs.stamp(&mut inputs.header, k, now, 0);
        self.next_inputs = inputs;
        self.last_safety = Some(safety);
        self.valve_fresh = valve.is_some();
        samples.valve = valve.unwrap_or_default();
        samples.inputs = inputs;
        self.last = samples;
        &self.last
    }
}
