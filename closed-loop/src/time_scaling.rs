//! Path time-scaling under the flow limiter: a [`TaskPath`] played at a variable speed so that
//! the reference does not run away from a machine the flow limiter (§4.3.3) holds back.
//!
//! Without it, a path that asks more pump-fed flow than Q_pump − Q_min (SPEC §4's Elbow: 31.5
//! L/min against 25 L/min at rated pump flow) keeps moving while the machine is scaled back by
//! γ < 1; the error y_d − y grows, the position law K_p (y_d − y) asks still more flow and the
//! wrist lags its path by centimetres (Δr 7.7 cm on hifi). With it the path's own clock τ runs
//! at σ ∈ [σ_min, 1] of real time, dτ = σ dt, and the source sends x_h = p(τ), v_h = σ p'(τ):
//! the *same geometric path*, slower where the pump cannot follow. The direction of motion is
//! the path's tangent whatever σ is (preserved by construction), and the tracking errors are
//! measured against what the planner was actually commanded (the time-scaled reference).
//!
//! **The law** (per 1 ms tick):
//!
//! - *Feed-forward.* D(τ) = Σ_i |vel2flow_i(ẏ_i(τ))|, the pump-fed flow the path's own cylinder
//!   velocities ask at unit speed (cap area extending, rod area retracting, swing through both
//!   swing cylinders: the supervisor's vel2flow), is tabulated when the source is built (IK of
//!   the path every [`DEMAND_GRID_S`]; no IK on the cycle). The demand at speed σ is σ·D, so
//!   σ_ff = margin · (Q_pump − Q_min) / max D over [τ, τ + lookahead] keeps the feed-forward
//!   below the flow the limiter leaves, with `margin` of that flow left for the position law's
//!   correction. Q_pump is the pump flow meter (low-passed), as the supervisor's limiter uses.
//!   The look-ahead lets σ fall before the demand peak at a bounded rate.
//! - *Feedback.* If the supervisor's γ of the previous cycle is < 1 anyway (the correction
//!   K_p (y_d − y) or another cylinder pushed the total over), the target is also ≤ σ·γ: the
//!   feed-forward is brought to what the machine is doing.
//! - σ follows min(σ_ff, σ·γ) rate-limited (falls ≤ `fall_rate_per_s`, rises ≤
//!   `rise_rate_per_s`): the reference stays smooth (the extra reference acceleration is at most
//!   σ̇ · |p'|) and γ recovers — σ is bounded below by the feed-forward's own need, not driven
//!   towards 0 by a γ that the slowed reference itself restores to 1.
//!
//! While σ = 1 the source is the plain path exactly (τ = t to the last bit), so a path that
//! never needs it (the Arc, 25 L/min available) runs as without time scaling.

use henre_machine::{ControlPoint, CylinderId, Machine, TaskPose};
use henre_shared_types::{HapticFeedback, SensorFrame, ValveCommand, sensor_bits};
use henre_supervisor::vel2flow::{CylinderAreas, Vel2Flow};

use crate::source::{CommandSource, SourceCommand, TaskPath, TimeScaleState};

/// Grid of the demand table in path time (s).
pub const DEMAND_GRID_S: f64 = 0.005;

/// Settings of the time scaling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeScalingConfig {
    /// Fraction of Q_pump − Q_min the feed-forward may take (0, 1].
    pub margin: f64,
    /// Bypass flow the supervisor's limiter keeps (m³/s): its `flow_limiter.q_min_m3s`.
    pub q_min_m3s: f64,
    /// Pump flow assumed while the flow meter is not valid (m³/s).
    pub pump_flow_fallback_m3s: f64,
    /// Path-time window ahead of τ over which the demand's maximum is taken (s).
    pub lookahead_s: f64,
    /// Largest fall and rise of σ per second.
    pub fall_rate_per_s: f64,
    pub rise_rate_per_s: f64,
    /// Lower bound of σ (the path keeps moving).
    pub min_scale: f64,
    /// Time constant of the pump flow meter's low-pass (s).
    pub pump_flow_tau_s: f64,
}

impl Default for TimeScalingConfig {
    fn default() -> Self {
        Self {
            margin: 0.9,
            q_min_m3s: 10.0 / 60_000.0,
            pump_flow_fallback_m3s: 15.0 / 60_000.0,
            lookahead_s: 0.5,
            fall_rate_per_s: 1.0,
            rise_rate_per_s: 0.5,
            min_scale: 0.05,
            pump_flow_tau_s: 0.05,
        }
    }
}

/// Why a time-scaled path cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TimeScalingError {
    #[error("time scaling: {field} = {value} is outside {range}")]
    Config { field: &'static str, value: f64, range: &'static str },
    #[error("time scaling: the path `{path}` leaves the workspace at path time {t_s:.3} s")]
    Workspace { path: String, t_s: f64 },
}

impl TimeScalingConfig {
    pub fn validate(&self) -> Result<(), TimeScalingError> {
        let check = |field, value: f64, ok: bool, range| {
            if ok && value.is_finite() { Ok(()) } else { Err(TimeScalingError::Config { field, value, range }) }
        };
        check("margin", self.margin, self.margin > 0.0 && self.margin <= 1.0, "(0, 1]")?;
        check("q_min_m3s", self.q_min_m3s, self.q_min_m3s >= 0.0, "[0, ∞)")?;
        check("pump_flow_fallback_m3s", self.pump_flow_fallback_m3s, self.pump_flow_fallback_m3s > 0.0, "(0, ∞)")?;
        check("lookahead_s", self.lookahead_s, (0.0..=5.0).contains(&self.lookahead_s), "[0, 5] s")?;
        check("fall_rate_per_s", self.fall_rate_per_s, self.fall_rate_per_s > 0.0, "(0, ∞)")?;
        check("rise_rate_per_s", self.rise_rate_per_s, self.rise_rate_per_s > 0.0, "(0, ∞)")?;
        check("min_scale", self.min_scale, self.min_scale > 0.0 && self.min_scale <= 1.0, "(0, 1]")?;
        check("pump_flow_tau_s", self.pump_flow_tau_s, self.pump_flow_tau_s >= 0.0, "[0, ∞)")
    }
}

/// The pump-fed flow a path asks at unit speed, tabulated over its path time.
#[derive(Clone, Debug, PartialEq)]
pub struct DemandTable {
    /// D(τ_k), τ_k = k · [`DEMAND_GRID_S`] (m³/s).
    demand: Vec<f64>,
    /// max D over [τ_k, τ_k + lookahead] (m³/s).
    ahead: Vec<f64>,
}

impl DemandTable {
    /// Tabulate the demand of `path` on `machine` (constrained IK at the proximal point, the
    /// planner's) with a look-ahead window of `lookahead_s`.
    pub fn new(path: &TaskPath, machine: &Machine, lookahead_s: f64) -> Result<Self, TimeScalingError> {
        let areas = |id| {
            let c = machine.cylinder(id);
            CylinderAreas { cap_m2: c.cap_area_m2, rod_m2: c.rod_area_m2 }
        };
        let v2f = [
            Vel2Flow::Swing([areas(CylinderId::SwingA), areas(CylinderId::SwingB)]),
            Vel2Flow::Cylinder(areas(CylinderId::Boom)),
            Vel2Flow::Cylinder(areas(CylinderId::Stick)),
            Vel2Flow::Cylinder(areas(CylinderId::Bucket)),
        ];
        let h = DEMAND_GRID_S;
        let n = (path.duration_s() / h).ceil() as usize + 2;
        let actuators = |t: f64| -> Result<[f64; 4], TimeScalingError> {
            let (p, _) = path.at(t);
            let err = || TimeScalingError::Workspace { path: path.name().to_string(), t_s: t };
            let sol = machine
                .constrained_inverse(&TaskPose::new(path.theta_rad, p[0], p[1], path.phi_rad), ControlPoint::Proximal)
                .map_err(|_| err())?;
            machine.try_actuators_from_joints(&sol.joints).map_err(|_| err())
        };
        let ys = (0..=n).map(|k| actuators(k as f64 * h)).collect::<Result<Vec<_>, _>>()?;
        let demand: Vec<f64> = (0..n)
            .map(|k| {
                // central difference (one-sided at τ = 0) of the actuators at unit speed
                let (a, b, dt) = if k == 0 { (0, 1, h) } else { (k - 1, k + 1, 2.0 * h) };
                let jac = machine.swing_cylinders(ys[k][0]).dlength_dtheta;
                (0..4).map(|i| v2f[i].flow((ys[b][i] - ys[a][i]) / dt, (jac[0], jac[1])).abs()).sum()
            })
            .collect();
        let w = (lookahead_s / h).round() as usize;
        let ahead = (0..n).map(|k| demand[k..(k + w + 1).min(n)].iter().copied().fold(0.0, f64::max)).collect();
        Ok(Self { demand, ahead })
    }

    fn index(&self, tau: f64) -> usize {
        ((tau.max(0.0) / DEMAND_GRID_S) as usize).min(self.demand.len() - 1)
    }

    /// D(τ) at unit speed (m³/s; grid value at or before τ).
    pub fn demand_m3s(&self, tau: f64) -> f64 {
        self.demand[self.index(tau)]
    }

    /// Largest D over the look-ahead window from τ (the grid cells either side, conservative).
    pub fn ahead_m3s(&self, tau: f64) -> f64 {
        let k = self.index(tau);
        self.ahead[k].max(self.ahead[(k + 1).min(self.ahead.len() - 1)])
    }

    /// Largest D over the whole path (m³/s).
    pub fn peak_m3s(&self) -> f64 {
        self.demand.iter().copied().fold(0.0, f64::max)
    }
}

/// A [`TaskPath`] played with path time-scaling (module docs).
#[derive(Clone, Debug)]
pub struct TimeScaledPath {
    path: TaskPath,
    table: DemandTable,
    config: TimeScalingConfig,
    /// σ and its smallest value so far.
    scale: f64,
    min_scale: f64,
    /// Path time lost against real time, Σ (1 − σ) dt: τ = t − lag (exactly t while σ = 1).
    lag_s: f64,
    last_t: Option<f64>,
    /// The supervisor's γ of the last cycle.
    gamma: f64,
    pump_flow_m3s: Option<f64>,
}

impl TimeScaledPath {
    pub fn new(path: TaskPath, machine: &Machine, config: TimeScalingConfig) -> Result<Self, TimeScalingError> {
        config.validate()?;
        let table = DemandTable::new(&path, machine, config.lookahead_s)?;
        Ok(Self {
            path,
            table,
            config,
            scale: 1.0,
            min_scale: 1.0,
            lag_s: 0.0,
            last_t: None,
            gamma: 1.0,
            pump_flow_m3s: None,
        })
    }

    pub fn path(&self) -> &TaskPath {
        &self.path
    }

    pub fn table(&self) -> &DemandTable {
        &self.table
    }

    /// σ now.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Path time at real time `t_s` (after the tick at `t_s` was commanded).
    fn tau(&self, t_s: f64) -> f64 {
        t_s - self.lag_s
    }

    fn pump_flow(&mut self, sensors: &SensorFrame, dt: f64) -> f64 {
        let meas = if sensors.valid & sensor_bits::PUMP_FLOW != 0
            && sensors.pump_flow_m3s.is_finite()
            && sensors.pump_flow_m3s >= 0.0
        {
            sensors.pump_flow_m3s
        } else {
            self.config.pump_flow_fallback_m3s
        };
        let q = match self.pump_flow_m3s {
            None => meas,
            Some(q) if self.config.pump_flow_tau_s > 0.0 => {
                q + (meas - q) * (dt / (self.config.pump_flow_tau_s + dt)).min(1.0)
            }
            Some(_) => meas,
        };
        self.pump_flow_m3s = Some(q);
        q
    }
}

impl CommandSource for TimeScaledPath {
    fn name(&self) -> &str {
        self.path.name()
    }
    fn duration_s(&self) -> f64 {
        self.path.duration_s()
    }
    fn command(&mut self, t_s: f64, sensors: &SensorFrame, feedback: &HapticFeedback) -> SourceCommand {
        let dt = match self.last_t {
            Some(t0) if t_s > t0 => t_s - t0,
            Some(_) => 0.0,
            None => 0.0,
        };
        self.last_t = Some(t_s);
        let q_pump = self.pump_flow(sensors, dt);
        // σ over the last interval was `self.scale`: advance the lag with it
        self.lag_s += (1.0 - self.scale) * dt;
        let tau = self.tau(t_s);
        let c = &self.config;
        let available = (q_pump - c.q_min_m3s).max(0.0);
        let need = self.table.ahead_m3s(tau);
        let ff = if need > 0.0 { (c.margin * available / need).min(1.0) } else { 1.0 };
        let fb = if self.gamma < 1.0 { self.scale * self.gamma } else { 1.0 };
        let target = ff.min(fb).clamp(c.min_scale, 1.0);
        let step = (target - self.scale).clamp(-c.fall_rate_per_s * dt, c.rise_rate_per_s * dt);
        self.scale = if target == 1.0 && self.scale + step >= 1.0 { 1.0 } else { self.scale + step };
        self.min_scale = self.min_scale.min(self.scale);
        let mut cmd = self.path.command(tau, sensors, feedback);
        if let SourceCommand::Task(h) = &mut cmd {
            for v in &mut h.task_velocity {
                *v *= self.scale;
            }
        }
        cmd
    }
    fn at_rest(&self, t_s: f64) -> bool {
        self.path.at_rest(self.tau(t_s))
    }
    fn observe_valve(&mut self, valve: &ValveCommand) {
        self.gamma = if valve.gamma.is_finite() { valve.gamma.clamp(0.0, 1.0) } else { 1.0 };
    }
    fn time_scale(&self, t_s: f64) -> Option<TimeScaleState> {
        Some(TimeScaleState { scale: self.scale, path_time_s: self.tau(t_s), min_scale: self.min_scale })
    }
    fn complete(&self, t_s: f64) -> bool {
        self.tau(t_s) >= self.path.duration_s()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_shared_types::HapticFeedback;

    fn frame(q_pump: f64) -> SensorFrame {
        SensorFrame { pump_flow_m3s: q_pump, valid: sensor_bits::PUMP_FLOW, ..SensorFrame::default() }
    }

    #[test]
    fn the_spec_elbow_demand_peaks_in_its_second_leg() {
        let m = Machine::jd47();
        let t = DemandTable::new(&TaskPath::elbow(1.0), &m, 0.5).unwrap();
        let lpm = 60_000.0;
        // the planner's feed-forward peak measured in closed loop: 31.5 L/min (tests/scenarios.rs)
        assert!((t.peak_m3s() * lpm - 31.5).abs() < 1.0, "peak {} L/min", t.peak_m3s() * lpm);
        assert!(t.demand_m3s(7.5) * lpm > 25.0 && t.demand_m3s(2.5) * lpm < 25.0);
        assert!(t.ahead_m3s(7.0) >= t.demand_m3s(7.4));
        assert_eq!(t.demand_m3s(10.8), 0.0, "at rest in the final hold");
    }

    #[test]
    fn scale_keeps_the_feed_forward_within_the_flow_and_the_path_geometry() {
        let m = Machine::jd47();
        let cfg = TimeScalingConfig::default();
        let mut src = TimeScaledPath::new(TaskPath::elbow(1.0), &m, cfg).unwrap();
        let plain = TaskPath::elbow(1.0);
        let q_pump = 35.0 / 60_000.0;
        let fb = HapticFeedback::default();
        let mut t = 0.0;
        let mut last_v: Option<[f64; 2]> = None;
        while !src.complete(t) && t < 30.0 {
            t += 1e-3;
            let SourceCommand::Task(h) = src.command(t, &frame(q_pump), &fb) else { panic!() };
            let st = src.time_scale(t).unwrap();
            // the pose is the path's at τ and the velocity σ times its tangent
            let (p, v) = plain.at(st.path_time_s);
            assert_eq!([h.task_position[1], h.task_position[2]], p);
            assert!((h.task_velocity[1] - st.scale * v[0]).abs() < 1e-15);
            // feed-forward demand at σ within margin · 25 L/min (+ the grid's error)
            let demand = st.scale * src.table().demand_m3s(st.path_time_s);
            assert!(demand <= 1.01 * cfg.margin * (q_pump - cfg.q_min_m3s), "t {t}: {} L/min", demand * 60_000.0);
            if let Some(lv) = last_v {
                let dv = (h.task_velocity[1] - lv[0]).hypot(h.task_velocity[2] - lv[1]);
                assert!(dv < 2e-3, "t {t}: velocity step {dv}");
            }
            last_v = Some([h.task_velocity[1], h.task_velocity[2]]);
        }
        let st = src.time_scale(t).unwrap();
        assert!(st.min_scale < 0.85 && st.min_scale > 0.6, "σ_min {}", st.min_scale);
        // the whole path was played, later than in 11 s but recovering σ = 1 at the end
        assert!(t > 11.3 && t < 13.0, "ended at {t}");
        assert_eq!(src.scale(), 1.0);
    }

    #[test]
    fn sigma_one_is_the_plain_path_bit_for_bit() {
        let m = Machine::jd47();
        let mut src = TimeScaledPath::new(TaskPath::arc(1.0), &m, TimeScalingConfig::default()).unwrap();
        let mut plain = TaskPath::arc(1.0);
        let fb = HapticFeedback::default();
        for k in 1..6000 {
            let t = k as f64 * 1e-3;
            let f = frame(35.0 / 60_000.0);
            assert_eq!(src.command(t, &f, &fb), plain.command(t, &f, &fb), "t {t}");
        }
        assert_eq!(src.time_scale(6.0).unwrap().min_scale, 1.0);
    }

    #[test]
    fn gamma_below_one_slows_the_path_and_it_recovers() {
        let m = Machine::jd47();
        let mut src = TimeScaledPath::new(TaskPath::arc(1.0), &m, TimeScalingConfig::default()).unwrap();
        let fb = HapticFeedback::default();
        let f = frame(35.0 / 60_000.0);
        let mut t = 0.0;
        for k in 1..=3000 {
            t = k as f64 * 1e-3;
            src.command(t, &f, &fb);
            let g = if (1000..1500).contains(&k) { 0.5 } else { 1.0 };
            src.observe_valve(&ValveCommand { gamma: g, ..ValveCommand::default() });
        }
        let st = src.time_scale(t).unwrap();
        assert!(st.min_scale < 0.7, "σ_min {}", st.min_scale);
        assert!(st.path_time_s < t - 0.1);
        for k in 3001..=6000 {
            src.command(k as f64 * 1e-3, &f, &fb);
        }
        assert_eq!(src.scale(), 1.0, "recovers once γ = 1");
    }

    #[test]
    fn bad_config_is_an_error_naming_the_field() {
        let m = Machine::jd47();
        let cfg = TimeScalingConfig { margin: f64::NAN, ..TimeScalingConfig::default() };
        let e = TimeScaledPath::new(TaskPath::arc(1.0), &m, cfg).unwrap_err().to_string();
        assert!(e.contains("margin"), "{e}");
        let cfg = TimeScalingConfig { min_scale: 0.0, ..TimeScalingConfig::default() };
        assert!(TimeScaledPath::new(TaskPath::arc(1.0), &m, cfg).unwrap_err().to_string().contains("min_scale"));
    }
}
