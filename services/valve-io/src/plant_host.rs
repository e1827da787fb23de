//! The process loop of a simulated plant: the far end of valve-io's `sim` backend.
//!
//! Each cycle the host takes the newest [`PlantInputs`] (what valve-io's outputs hold — like a
//! DAC, the last value stays until a new one arrives), decides the **independent enable relay**
//! and steps the model: the PVE supply is powered only if valve-io's `enable == 1` **and** a
//! fresh watchdog [`SafetyState`] says `enable_line == 1`; a stale or missing verdict opens the
//! relay (fail-safe), and unpowered spools spring to neutral in the model. It publishes
//! `PLANT_SENSORS` (with the relay read-back in `enable_line`) and `PLANT_TRUTH`.
//!
//! In lockstep the plant is the clock source: before tick 1 it waits for a heartbeat of every
//! service of the deployment (the start barrier); tick k+1 is stepped once valve-io's inputs and
//! the watchdog's verdict of tick k are present, and never more than
//! `lockstep_recorder_window` ticks ahead of the recorder when one is deployed.

use std::path::PathBuf;

use henre_runtime::{ConfigError, IpcError, Runtime, Section, check_range};
use henre_shared_types::{
    Heartbeat, PlantInputs, PlantTruth, SafetyState, SensorFrame, ServiceId, ServiceState, topic, valve_limits,
};
use henre_watchdog::SafetyView;
use serde::Deserialize;

/// A plant model the host can step (the sim-plant library's `Plant`, or a test model).
pub trait PlantModel {
    /// Advance one control period with the machine's electrical inputs; `valves_powered` is the
    /// state of the PVE supply relay (false: spools spring to neutral whatever the inputs say).
    fn step(&mut self, inputs: &PlantInputs, valves_powered: bool) -> (SensorFrame, PlantTruth);
}

/// Plant fidelity (DESIGN §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    Reduced,
    Hifi,
}

/// `[sim-plant]` section of the deployment file (the process settings; the model parameters
/// come from the sim-plant library's own config file named in `config`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimPlantSection {
    pub fidelity: Fidelity,
    /// Seed of every random effect (sensor noise, soil): same seed ⇒ same run in lockstep.
    pub seed: u64,
    /// Scenario name (soil, objects), interpreted by the plant library.
    pub scenario: Option<String>,
    /// Plant config file (relative to the deployment file); library defaults if absent.
    pub config: Option<PathBuf>,
    /// Stop after this many ticks (0: run until stopped). A lockstep run ends this way.
    pub ticks: u64,
    /// A watchdog verdict not renewed for this many cycles opens the enable relay.
    pub safety_stale_cycles: u32,
    /// Start the machine at rest with the wrist P03 at this task pose `[θ (rad), r, z (m),
    /// φ (rad)]` (solved by the constrained IK; an unreachable pose is an error). Overrides the
    /// plant config's `initial.actuators`. `None`: the plant config's initial state.
    pub initial_wrist_pose: Option<[f64; 4]>,
}

impl Default for SimPlantSection {
    fn default() -> Self {
        Self {
            fidelity: Fidelity::Hifi,
            seed: 1,
            scenario: None,
            config: None,
            ticks: 0,
            safety_stale_cycles: 5,
            initial_wrist_pose: None,
        }
    }
}

impl Section for SimPlantSection {
    fn validate(&self) -> Result<(), ConfigError> {
        check_range("safety_stale_cycles", self.safety_stale_cycles, 1, 1000)?;
        if let Some(p) = &self.initial_wrist_pose
            && p.iter().any(|x| !x.is_finite())
        {
            return Err(ConfigError::invalid(
                "initial_wrist_pose",
                format!("{p:?}"),
                "four finite numbers [θ rad, r m, z m, φ rad]",
            ));
        }
        Ok(())
    }
}

/// The plant's enable relay: valve-io's half AND the watchdog's fresh half.
#[derive(Clone, Copy, Debug)]
pub struct EnableRelay {
    view: SafetyView,
}

impl EnableRelay {
    pub fn new(safety_stale_cycles: u32) -> Self {
        Self { view: SafetyView::new(safety_stale_cycles) }
    }

    /// One cycle: `valve_io_enable` from the plant inputs, the newest verdict at hand.
    #[inline]
    pub fn step(&mut self, valve_io_enable: bool, safety: Option<&SafetyState>) -> bool {
        self.view.observe(safety);
        valve_io_enable && self.view.enable_line()
    }
}

/// Inputs with every spool centred, relief at minimum and the relay open.
pub const NEUTRAL_INPUTS: PlantInputs = PlantInputs {
    header: henre_shared_types::SampleHeader::new(ServiceId::ValveIo),
    spool_voltage: [valve_limits::SPOOL_NEUTRAL_V; 4],
    relief_voltage: valve_limits::RELIEF_MIN_V,
    pump_speed: 1.0,
    enable: 0,
    _reserved: 0,
};

/// What a host run did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HostSummary {
    pub ticks: u64,
    pub invalid_inputs: u64,
    pub unpowered_ticks: u64,
    /// Services still missing at the lockstep start barrier.
    pub barrier_missing: u32,
}

/// Run the plant process loop until stopped (or `section.ticks`).
pub fn run<M: PlantModel>(rt: &Runtime, section: &SimPlantSection, model: &mut M) -> Result<HostSummary, IpcError> {
    let ls = rt.is_lockstep();
    let ipc = &rt.ipc;
    let mut inputs = ipc.input::<PlantInputs>(topic::PLANT_INPUTS, 1)?.awaited_if(ls);
    let mut safety = ipc.input::<SafetyState>(topic::SAFETY_STATE, 1)?.awaited_if(ls);
    let window = u64::from(rt.file.deployment.lockstep_recorder_window);
    let mut heartbeats = ipc.multi_input::<Heartbeat>(topic::HEARTBEAT, window, 256)?;
    let services = rt.file.services();
    if ls && services.contains(&ServiceId::Recorder) {
        heartbeats.set_awaited(ServiceId::Recorder.bit());
    }
    let mut sensors_out = ipc.output::<SensorFrame>(topic::PLANT_SENSORS, ServiceId::SimPlant)?;
    let mut truth_out = ipc.output::<PlantTruth>(topic::PLANT_TRUTH, ServiceId::SimPlant)?;
    let mut relay = EnableRelay::new(section.safety_stale_cycles);
    let invalid = rt.telemetry.counter("invalid_plant_inputs");
    let mut summary = HostSummary::default();
    let mut cycle = rt.cycle()?;
    if ls {
        let required = services.iter().filter(|s| **s != ServiceId::SimPlant).fold(0, |m, s| m | s.bit());
        let timeout = u64::from(rt.file.deployment.lockstep_startup_ms) * 1_000_000;
        summary.barrier_missing = cycle.barrier(&mut heartbeats, required, timeout)?;
        if summary.barrier_missing != 0 {
            let missing: Vec<&str> =
                ServiceId::ALL.iter().filter(|s| summary.barrier_missing & s.bit() != 0).map(|s| s.name()).collect();
            tracing::warn!(?missing, "lockstep start without every service");
        }
    }
    rt.ready();
    while let Some(tick) = cycle.next(&mut [&mut inputs, &mut safety, &mut heartbeats])? {
        let pi = match inputs.get(&tick) {
            Some(p) if p.validate().is_ok() => *p,
            Some(_) => {
                summary.invalid_inputs += 1;
                invalid.set(summary.invalid_inputs);
                NEUTRAL_INPUTS
            }
            None => NEUTRAL_INPUTS,
        };
        let powered = relay.step(pi.enable == 1, safety.get(&tick));
        if !powered {
            summary.unpowered_ticks += 1;
        }
        let (mut frame, mut truth) = model.step(&pi, powered);
        frame.enable_line = u32::from(powered);
        truth.valves_powered = u32::from(powered);
        sensors_out.publish(&mut frame, &tick, 0)?;
        truth_out.publish(&mut truth, &tick, 0)?;
        cycle.set_state(ServiceState::Healthy);
        summary.ticks += 1;
        if section.ticks > 0 && summary.ticks >= section.ticks {
            tracing::info!(ticks = summary.ticks, "run complete");
            break;
        }
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::SampleHeader;

    #[test]
    fn relay_needs_both_halves_and_a_fresh_verdict() {
        let mut r = EnableRelay::new(3);
        let mut s = SafetyState { enable_line: 1, ..Default::default() };
        s.header = SampleHeader { seq: 1, stamp_ns: 1, ..SampleHeader::new(ServiceId::Watchdog) };
        assert!(!r.step(true, None), "no verdict yet");
        assert!(r.step(true, Some(&s)));
        assert!(!r.step(false, Some(&s)), "valve-io half open");
        assert!(r.step(true, Some(&s)));
        assert!(!r.step(true, Some(&s)), "same verdict for 3 cycles: stale → open");
        s.header.seq = 2;
        s.enable_line = 0;
        s.hold = 1;
        assert!(!r.step(true, Some(&s)), "watchdog dropped the line");
    }

    #[test]
    fn neutral_inputs_are_valid() {
        assert_eq!(NEUTRAL_INPUTS.validate(), Ok(()));
    }
}
