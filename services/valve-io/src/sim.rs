//! The `sim` backend: the machine is the sim-plant process. Valve outputs go out as
//! [`PlantInputs`] on `PLANT_INPUTS`; sensor readings come in as [`SensorFrame`] on
//! `PLANT_SENSORS`. In lockstep the plant's sensor frame is valve-io's clock.

use henre_runtime::{Awaitable, Input, Ipc, Output, Tick};
use henre_shared_types::{PlantInputs, SensorFrame, ServiceId, topic};

use crate::{Backend, BackendError, ValveOutputs};

pub struct SimBackend {
    sensors: Input<SensorFrame>,
    inputs: Output<PlantInputs>,
    pump_speed: f64,
    last_key: Option<(u64, u64)>,
}

impl SimBackend {
    pub fn new(ipc: &Ipc, lockstep: bool, pump_speed: f64) -> Result<Self, BackendError> {
        // Awaited in both modes: in real time valve-io spins (bounded) for the plant's frame of
        // this period, in lockstep the frame is the clock.
        let sensors = ipc.input::<SensorFrame>(topic::PLANT_SENSORS, 0)?.awaited().trigger_if(lockstep);
        let inputs = ipc.output::<PlantInputs>(topic::PLANT_INPUTS, ServiceId::ValveIo)?;
        Ok(Self { sensors, inputs, pump_speed, last_key: None })
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn read(&mut self, tick: &Tick) -> Result<Option<SensorFrame>, BackendError> {
        self.sensors.poll()?;
        let Some(f) = self.sensors.get(tick) else { return Ok(None) };
        let key = (f.header.seq, f.header.stamp_ns);
        if self.last_key == Some(key) {
            return Ok(None);
        }
        self.last_key = Some(key);
        Ok(Some(*f))
    }

    fn write(&mut self, tick: &Tick, out: &ValveOutputs) -> Result<(), BackendError> {
        let mut p = PlantInputs {
            spool_voltage: out.spool_voltage,
            relief_voltage: out.relief_voltage,
            pump_speed: self.pump_speed,
            enable: u32::from(out.enable),
            ..PlantInputs::default()
        };
        self.inputs.publish(&mut p, tick, 0)?;
        Ok(())
    }

    fn clock(&mut self) -> Option<&mut dyn Awaitable> {
        Some(&mut self.sensors)
    }
}
