//! `henre-test-plant`: a deliberately simple plant behind the real plant host (the enable relay,
//! the lockstep clock): first-order spools (τ 20 ms towards the commanded stroke while powered;
//! spring return to neutral, τ 10 ms, when the relay is open) and cylinders moving at 0.1 m/s per
//! full stroke. Stands in for `henre-sim-plant` where a test needs predictable spool motion.

use henre_runtime::Runtime;
use henre_shared_types::{PlantInputs, PlantTruth, SensorFrame, ServiceId, sensor_bits, valve_limits};
use henre_valve_io::plant_host::{self, PlantModel, SimPlantSection};

/// Full spool stroke (m) at ±3 V from neutral.
const STROKE_M: f64 = 0.007;
const DT: f64 = 0.001;

struct Simple {
    spool_m: [f64; 4],
    position: [f64; 4],
}

impl PlantModel for Simple {
    fn step(&mut self, inputs: &PlantInputs, powered: bool) -> (SensorFrame, PlantTruth) {
        for i in 0..4 {
            let (target, tau) = if powered {
                ((inputs.spool_voltage[i] - valve_limits::SPOOL_NEUTRAL_V) / 3.0 * STROKE_M, 0.020)
            } else {
                (0.0, 0.010)
            };
            self.spool_m[i] += (target - self.spool_m[i]) * (DT / tau);
            self.position[i] += 0.1 * (self.spool_m[i] / STROKE_M) * DT;
        }
        let frame = SensorFrame {
            position: self.position,
            spool_position_m: self.spool_m,
            valid: sensor_bits::POSITION | sensor_bits::SPOOL_POSITION,
            ..SensorFrame::default()
        };
        let truth = PlantTruth { joint_position: self.position, ..PlantTruth::default() };
        (frame, truth)
    }
}

fn main() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::SimPlant)?;
    let section: SimPlantSection = rt.section()?;
    let mut model = Simple { spool_m: [0.0; 4], position: [0.0, 1.0, 1.0, 1.0] };
    let summary = plant_host::run(&rt, &section, &mut model)?;
    tracing::info!(?summary, "test plant stopped");
    Ok(())
}
