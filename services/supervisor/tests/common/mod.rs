//! Shared helpers of the supervisor's integration tests: valid samples and a minimal
//! V-HEnRE-like actuator (spool dynamics of Eq. 4.4 with its delay, the machine's dead band and
//! nominal compensated flow scaled by K_flow, an ideal integrator to cylinder position). It is a
//! test fixture for loop behaviour, not the project's plant (that is `henre-sim-plant`).
#![allow(dead_code)]

use henre_machine::Machine;
use henre_machine::hydraulics::ValveSection;
use henre_shared_types::{CylinderCommand, CylinderMode, SampleHeader, SensorFrame, ServiceId, sensor_bits};

pub const LPM: f64 = 1e-3 / 60.0;

/// Mid-stroke pose: θ1 = 0, cylinders at the middle of their strokes.
pub fn mid_pose(machine: &Machine) -> [f64; 4] {
    use henre_machine::linkage::CylinderId;
    let mid = |id| {
        let c = machine.cylinder(id);
        0.5 * (c.min_length_m + c.max_length_m)
    };
    [0.0, mid(CylinderId::Boom), mid(CylinderId::Stick), mid(CylinderId::Bucket)]
}

pub fn frame(position: [f64; 4]) -> SensorFrame {
    SensorFrame {
        header: SampleHeader { seq: 1, ..SampleHeader::new(ServiceId::ValveIo) },
        position,
        cap_pressure_pa: [4e6, 6e6, 3e6, 2e6],
        rod_pressure_pa: [1e6, 2e6, 5e6, 1.5e6],
        spool_position_m: [0.0; 4],
        supply_pressure_pa: 8e6,
        load_sense_pressure_pa: 6e6,
        pump_flow_m3s: 30.0 * LPM,
        oil_temperature_c: 40.0,
        load_cell_n: [0.0; 3],
        valid: sensor_bits::ALL & !sensor_bits::LOAD_CELL,
        enable_line: 1,
    }
}

pub fn command(position: [f64; 4], velocity: [f64; 4], mode: CylinderMode) -> CylinderCommand {
    CylinderCommand {
        header: SampleHeader { seq: 1, ..SampleHeader::new(ServiceId::Planner) },
        position,
        velocity,
        mode: [mode as u32; 4],
    }
}

/// One actuator: voltage → spool (Eq. 4.4: 2nd order, 12.5 ms delay) → flow → position.
pub struct TestActuator {
    valve: ValveSection,
    cap_m2: f64,
    rod_m2: f64,
    k_flow: f64,
    delay: [f64; 13],
    head: usize,
    x: f64,
    xd: f64,
    pub y: f64,
}

impl TestActuator {
    pub fn new(valve: ValveSection, cap_m2: f64, rod_m2: f64, k_flow: f64, y0: f64) -> Self {
        Self { valve, cap_m2, rod_m2, k_flow, delay: [0.0; 13], head: 0, x: 0.0, xd: 0.0, y: y0 }
    }

    pub fn spool_m(&self) -> f64 {
        self.x
    }

    /// Advance 1 ms with PVES input `volts`.
    pub fn step(&mut self, volts: f64) {
        const T: f64 = 1e-3;
        let x_cmd = self.valve.spool_from_voltage(volts);
        // 12.5 ms ≈ 13 samples of transport delay.
        let x_in = self.delay[self.head];
        self.delay[self.head] = x_cmd;
        self.head = (self.head + 1) % self.delay.len();
        // ẍ = ω_n² (x_in − x) − 2ζω_n ẋ (Eq. 4.4 with unit gain), semi-implicit Euler.
        let (w2, c) = (1947.0, 62.1);
        self.xd += T * (w2 * (x_in - self.x) - c * self.xd);
        self.x += T * self.xd;
        let q = self.k_flow * self.valve.nominal_flow(self.x);
        let v = if q >= 0.0 { q / self.cap_m2 } else { q / self.rod_m2 };
        self.y += T * v;
    }
}
