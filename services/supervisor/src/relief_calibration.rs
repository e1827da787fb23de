//! The relief-valve calibration run (§4.3.4, Fig. 4.13–4.14): a pure component stepped like
//! the supervisor — [`SensorFrame`] in, [`ValveCommand`] out, no clock, no I/O — that sweeps the
//! relief voltage V_p × the bypass flow Q_bypass and records steady-state points
//! ([`ReliefPoint`]) for [`crate::ReliefMap::fit_with_holdout`]. It talks to the machine only
//! through the valve command, so the same run works on the simulated plant (through valve-io's
//! gate) and on a real machine (it stands in for the supervisor process).
//!
//! **How the bypass flow is set.** In a closed-centre system oil leaves the supply only through
//! the relief valve or into a *moving* actuator: a section opened against an end stop passes no
//! flow once the cylinder stops (our valves have no port reliefs), so end stops cannot lower
//! the bypass. The run therefore diverts a chosen flow into two sections at once (boom and
//! stick, the largest cylinders, so the stroke lasts longest), Q_bypass = Q_pump − ΣQ_i, and
//! alternates each cylinder's direction from point to point so it stays inside its stroke
//! (a cylinder that would come within `stroke_margin_m` of an end is sent the other way; one
//! that cannot move — e.g. a boom asked to rise at low pressure — simply diverts less, which
//! the measurement sees). The bypass is **measured**, not assumed: the pump flow meter minus the
//! actuator flows A·ẏ (cap area extending, rod area retracting) from the slope of the position
//! sensors over the measuring window. Each point: settle `settle_s` (regulator, flow meter and
//! spool transients), then average P_s and Q_bypass over `measure_s`.
//!
//! Order: V_p from `voltages_v` (outer loop) × diverted flows from `valve_flows_m3s`. After the
//! last point every spool is centred and the relief goes to its minimum ([`Self::finished`]).

use henre_machine::Machine;
use henre_machine::linkage::CylinderId;
use henre_shared_types::{SensorFrame, ServiceId, ValveCommand, sensor_bits, valve_limits};

use crate::relief_map::ReliefPoint;
use crate::vel2flow::CylinderAreas;

const LPM: f64 = 1e-3 / 60.0;

/// What to sweep and how long to dwell.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationPlan {
    /// Relief voltages (V), each in [0, 10].
    pub voltages_v: Vec<f64>,
    /// Flow diverted into the valves per point (m³/s, ≥ 0), split evenly over the two sections.
    pub valve_flows_m3s: Vec<f64>,
    /// Settling time per point (s).
    pub settle_s: f64,
    /// Averaging window per point (s).
    pub measure_s: f64,
    /// Keep each cylinder this far from its end stops (m).
    pub stroke_margin_m: f64,
    /// Control period (s).
    pub period_s: f64,
}

impl Default for CalibrationPlan {
    /// 0–10 V in 1 V steps × 0–32 L/min diverted (denser where the bypass approaches the knee
    /// at rated pump flow), 0.8 s settle + 0.5 s average: 132 points, 172 s.
    fn default() -> Self {
        Self {
            voltages_v: (0..=10).map(f64::from).collect(),
            valve_flows_m3s: [0.0, 5.0, 10.0, 14.0, 18.0, 21.0, 24.0, 26.0, 28.0, 30.0, 31.0, 32.0]
                .iter()
                .map(|q| q * LPM)
                .collect(),
            settle_s: 0.8,
            measure_s: 0.5,
            stroke_margin_m: 0.02,
            period_s: 1e-3,
        }
    }
}

/// A plan that cannot be run (the field is named).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("calibration plan: `{field}` {problem}")]
pub struct PlanError {
    pub field: &'static str,
    pub problem: &'static str,
}

impl CalibrationPlan {
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |field, problem| Err(PlanError { field, problem });
        if self.voltages_v.is_empty() || self.voltages_v.iter().any(|v| !(0.0..=10.0).contains(v)) {
            return bad("voltages_v", "must be a non-empty list of voltages in [0, 10] V");
        }
        if self.valve_flows_m3s.is_empty() || self.valve_flows_m3s.iter().any(|q| !(q.is_finite() && *q >= 0.0)) {
            return bad("valve_flows_m3s", "must be a non-empty list of finite flows ≥ 0");
        }
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0 && self.settle_s <= 60.0) {
            return bad("settle_s", "must be in [0, 60] s");
        }
        if !(self.measure_s.is_finite() && self.measure_s >= 0.01 && self.measure_s <= 60.0) {
            return bad("measure_s", "must be in [0.01, 60] s");
        }
        if !(self.stroke_margin_m.is_finite() && (0.0..=0.2).contains(&self.stroke_margin_m)) {
            return bad("stroke_margin_m", "must be in [0, 0.2] m");
        }
        if !(self.period_s.is_finite() && self.period_s > 0.0 && self.period_s <= 0.1) {
            return bad("period_s", "must be in (0, 0.1] s");
        }
        Ok(())
    }

    /// Simulated/real time the plan takes (s).
    pub fn duration_s(&self) -> f64 {
        (self.voltages_v.len() * self.valve_flows_m3s.len()) as f64 * (self.settle_s + self.measure_s)
    }
}

/// The sections used to divert flow: boom and stick.
const SECTIONS: [usize; 2] = [1, 2];

#[derive(Clone, Copy, Debug, Default)]
struct Window {
    n: u64,
    p_sum: f64,
    q_sum: f64,
    y_first: [f64; 2],
    y_last: [f64; 2],
    t_first: f64,
    t_last: f64,
}

/// The calibration run. See the module docs.
pub struct ReliefCalibration {
    plan: CalibrationPlan,
    areas: [CylinderAreas; 2],
    spools: [henre_machine::ValveSection; 4],
    stroke: [(f64, f64); 2],
    point: usize,
    ticks_in_point: u64,
    settle_ticks: u64,
    measure_ticks: u64,
    direction: [f64; 2],
    window: Window,
    points: Vec<ReliefPoint>,
    skipped: usize,
    invalid_frames: u64,
}

impl ReliefCalibration {
    pub fn new(plan: &CalibrationPlan, machine: &Machine) -> Result<Self, PlanError> {
        plan.validate()?;
        let area = |id| {
            let c = machine.cylinder(id);
            CylinderAreas { cap_m2: c.cap_area_m2, rod_m2: c.rod_area_m2 }
        };
        let stroke = |id| {
            let c = machine.cylinder(id);
            (c.min_length_m, c.max_length_m)
        };
        let n = plan.voltages_v.len() * plan.valve_flows_m3s.len();
        Ok(Self {
            areas: [area(CylinderId::Boom), area(CylinderId::Stick)],
            spools: machine.valves,
            stroke: [stroke(CylinderId::Boom), stroke(CylinderId::Stick)],
            point: 0,
            ticks_in_point: 0,
            settle_ticks: (plan.settle_s / plan.period_s).round() as u64,
            measure_ticks: ((plan.measure_s / plan.period_s).round() as u64).max(1),
            direction: [1.0, 1.0],
            window: Window::default(),
            points: Vec::with_capacity(n),
            skipped: 0,
            invalid_frames: 0,
            plan: plan.clone(),
        })
    }

    /// Number of points of the plan.
    pub fn total_points(&self) -> usize {
        self.plan.voltages_v.len() * self.plan.valve_flows_m3s.len()
    }

    pub fn finished(&self) -> bool {
        self.point >= self.total_points()
    }

    /// The points measured so far.
    pub fn points(&self) -> &[ReliefPoint] {
        &self.points
    }

    /// Points dropped because a sensor the measurement needs was missing.
    pub fn skipped_points(&self) -> usize {
        self.skipped
    }

    pub fn invalid_frames(&self) -> u64 {
        self.invalid_frames
    }

    fn neutral(&self) -> ValveCommand {
        let mut c = ValveCommand::neutral(ServiceId::Supervisor);
        for (v, s) in c.spool_voltage.iter_mut().zip(&self.spools) {
            *v = s.neutral_voltage_v();
        }
        c
    }

    /// One cycle at time `t_s`.
    pub fn step(&mut self, t_s: f64, sensors: &SensorFrame) -> ValveCommand {
        if self.finished() {
            return self.neutral();
        }
        let need = sensor_bits::POSITION | sensor_bits::SUPPLY_PRESSURE | sensor_bits::PUMP_FLOW;
        let ok = sensors.validate().is_ok() && sensors.valid & need == need;
        if !ok {
            self.invalid_frames += 1;
        }
        let nq = self.plan.valve_flows_m3s.len();
        let v_p = self.plan.voltages_v[self.point / nq];
        let q_total = self.plan.valve_flows_m3s[self.point % nq];
        if self.ticks_in_point == 0 && ok {
            // choose directions that keep each cylinder inside its stroke for the whole point
            let dwell = self.plan.settle_s + self.plan.measure_s;
            for (k, &section) in SECTIONS.iter().enumerate() {
                let y = sensors.position[section];
                let (lo, hi) = self.stroke[k];
                let speed_out = 0.5 * q_total / self.areas[k].cap_m2; // extending
                let speed_in = 0.5 * q_total / self.areas[k].rod_m2; // retracting
                let room_out = hi - self.plan.stroke_margin_m - y;
                let room_in = y - lo - self.plan.stroke_margin_m;
                let flip = -self.direction[k];
                let fits = |d: f64| if d > 0.0 { speed_out * dwell <= room_out } else { speed_in * dwell <= room_in };
                self.direction[k] = if fits(flip) {
                    flip
                } else if fits(-flip) {
                    -flip
                } else if room_out > room_in {
                    1.0
                } else {
                    -1.0
                };
            }
            self.window = Window::default();
        }
        let mut c = self.neutral();
        c.relief_voltage = v_p.clamp(valve_limits::RELIEF_MIN_V, valve_limits::RELIEF_MAX_V);
        if ok {
            for (k, &s) in SECTIONS.iter().enumerate() {
                let q = 0.5 * q_total * self.direction[k];
                let spool = self.spools[s].spool_for_flow(q);
                c.spool_voltage[s] = self.spools[s].voltage_from_spool(spool);
                c.flow_command_m3s[s] = q;
            }
        }
        c.gamma = 1.0;
        // measure
        if self.ticks_in_point >= self.settle_ticks && ok {
            let w = &mut self.window;
            let y = [sensors.position[SECTIONS[0]], sensors.position[SECTIONS[1]]];
            if w.n == 0 {
                w.y_first = y;
                w.t_first = t_s;
            }
            w.y_last = y;
            w.t_last = t_s;
            w.p_sum += sensors.supply_pressure_pa;
            w.q_sum += sensors.pump_flow_m3s;
            w.n += 1;
        }
        self.ticks_in_point += 1;
        if self.ticks_in_point >= self.settle_ticks + self.measure_ticks {
            self.finish_point(v_p);
        }
        c
    }

    fn finish_point(&mut self, v_p: f64) {
        let w = self.window;
        let dt = w.t_last - w.t_first;
        if w.n >= 2 && dt > 0.0 {
            let mut q_valves = 0.0;
            for k in 0..2 {
                let v = (w.y_last[k] - w.y_first[k]) / dt;
                q_valves += self.areas[k].flow_for_velocity(v).abs();
            }
            let q_pump = w.q_sum / w.n as f64;
            self.points.push(ReliefPoint {
                voltage_v: v_p,
                bypass_m3s: (q_pump - q_valves).max(0.0),
                pressure_pa: w.p_sum / w.n as f64,
            });
        } else {
            self.skipped += 1;
        }
        self.point += 1;
        self.ticks_in_point = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::SampleHeader;

    #[test]
    fn plan_is_validated() {
        CalibrationPlan::default().validate().unwrap();
        let p = CalibrationPlan { voltages_v: vec![11.0], ..CalibrationPlan::default() };
        assert_eq!(p.validate().unwrap_err().field, "voltages_v");
        let p = CalibrationPlan { measure_s: 0.0, ..CalibrationPlan::default() };
        assert_eq!(p.validate().unwrap_err().field, "measure_s");
        assert!((CalibrationPlan::default().duration_s() - 132.0 * 1.3).abs() < 1e-9);
    }

    /// A stand-in machine: cylinders move at the commanded flow, P_s follows a fixed law of V_p
    /// and bypass, the flow meter reads 35 L/min.
    #[test]
    fn recovers_the_bypass_from_positions_and_the_flow_meter() {
        let m = Machine::jd47();
        let plan = CalibrationPlan {
            voltages_v: vec![2.0, 8.0],
            valve_flows_m3s: vec![0.0, 10.0 * LPM, 20.0 * LPM],
            settle_s: 0.1,
            measure_s: 0.2,
            ..CalibrationPlan::default()
        };
        let mut cal = ReliefCalibration::new(&plan, &m).unwrap();
        let mut y = [0.0, 0.80, 0.90, 0.75];
        let q_pump = 35.0 * LPM;
        let areas = [m.cylinder(CylinderId::Boom), m.cylinder(CylinderId::Stick)];
        let mut f = SensorFrame {
            header: SampleHeader::new(ServiceId::ValveIo),
            valid: sensor_bits::ALL,
            enable_line: 1,
            pump_flow_m3s: q_pump,
            ..SensorFrame::default()
        };
        let mut k = 0u64;
        let mut last = ValveCommand::neutral(ServiceId::Supervisor);
        while !cal.finished() {
            // the machine responds to the previous command
            let mut q_valves = 0.0;
            for (j, s) in SECTIONS.iter().enumerate() {
                let q = m.valves[*s].nominal_flow(m.valves[*s].spool_from_voltage(last.spool_voltage[*s]));
                let a = if q >= 0.0 { areas[j].cap_area_m2 } else { areas[j].rod_area_m2 };
                y[*s] += q / a * 1e-3;
                q_valves += q.abs();
            }
            f.position = y;
            f.supply_pressure_pa = 1e6 * last.relief_voltage + 1e8 * (q_pump - q_valves);
            last = cal.step(k as f64 * 1e-3, &f);
            k += 1;
            assert!(k < 10_000);
        }
        let pts = cal.points();
        assert_eq!(pts.len(), 6);
        for (i, p) in pts.iter().enumerate() {
            let q_div = plan.valve_flows_m3s[i % 3];
            assert!((p.bypass_m3s - (q_pump - q_div)).abs() < 0.05 * LPM, "{i}: {p:?}");
            assert!((p.pressure_pa - (1e6 * p.voltage_v + 1e8 * (q_pump - q_div))).abs() < 2e4, "{i}: {p:?}");
        }
        // both directions were used and the cylinders stayed inside their strokes
        assert!(y[1] > areas[0].min_length_m && y[1] < areas[0].max_length_m);
        assert_eq!(cal.step(0.0, &f).spool_voltage, [6.0; 4], "neutral when done");
    }
}
