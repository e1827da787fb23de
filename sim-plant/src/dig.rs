//! The scripted dig cycle (issue 4): a simple task-space script of the bucket tip — penetrate,
//! drag, curl, lift, swing, dump, return — repeated for a number of cycles, driven through the
//! machine crate's inverse kinematics and a cylinder position loop into the plant's valve
//! voltages, with the soil crate's model attached ([`run_dig`]).
//!
//! - [`DigScript`]: the tip target `[θ, r, z, φ]` over time. Each cycle starts and ends at the
//!   *start pose* above the trench; at the start of a cycle the script takes a copy of the
//!   current trench surface and cuts `cut_depth_m` below it (never below `z_min_m`), as an
//!   operator follows the trench bottom. Every leg has a trapezoidal speed profile.
//! - [`DigController`]: target pose → closed-form IK (distal point, Eq. 3.38–3.46; joints
//!   clamped to the software limits) → actuator targets `[θ1, y2, y3, y4]`; the actuator rate
//!   command is the script's feed-forward plus `kp_per_s` × the position error of the measured
//!   (sensor) positions; rate → flow (cap or rod area, swing: port volume derivative), all
//!   flows scaled by one factor to stay inside a share of the pump flow (flow sharing) → spool
//!   through the inverse dead band (Fig. 4.30) → PVES voltage. No allocation, no panic; a
//!   non-finite measurement gives neutral spools.
//! - [`run_dig`]: the loop at 1 kHz, the run log (CSV, docs/runlog.md, with the truth group:
//!   bucket force, volumes, contacts) and two PNGs: `trench.png` (initial and final trench
//!   profile and the bucket-tip path in the r–z plane) and `plot.png` (bucket force, load cells,
//!   volumes, tip coordinates over time). [`DigSummary`] carries the contract figures of
//!   `henre sim run --scenario dig --json`.
//!
//! The stall that ends a hard drag is the plant's (pump, relief, compensator): the script is
//! time-based and does not wait; a bucket that stalls cuts less.

use std::path::{Path, PathBuf};
use std::time::Instant;

use henre_machine::{ControlPoint, CylinderId, Machine, TaskPose};
use henre_plot::{Panel, Series, panels_png, xy_png};
use henre_runlog::csv::{CsvLogWriter, Group, LogRecord};
use henre_shared_types::{PlantInputs, SampleHeader, SensorFrame, ServiceId, Stamper, sensor_bits, valve_limits};
use henre_soil::{PROFILE_BINS, Soil};

use crate::plant::{Plant, TICK_S};
use crate::runner::RunError;
use crate::scenario::ScenarioSpec;

/// The dig scenario in the registry listing (`henre sim scenarios`).
pub const DIG_SCENARIO: ScenarioSpec = ScenarioSpec {
    name: "dig",
    description: "scripted dig cycles in the soil (penetrate, drag, curl, lift, swing, dump, return), task-space script + IK + cylinder position loop",
    default_duration_s: 4.0 * DigParams::DEFAULT_CYCLE_S,
};

/// The phases of one dig cycle, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DigPhase {
    Penetrate,
    Drag,
    Curl,
    Lift,
    Swing,
    Dump,
    Return,
}

impl DigPhase {
    pub const ALL: [DigPhase; 7] = [
        DigPhase::Penetrate,
        DigPhase::Drag,
        DigPhase::Curl,
        DigPhase::Lift,
        DigPhase::Swing,
        DigPhase::Dump,
        DigPhase::Return,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DigPhase::Penetrate => "penetrate",
            DigPhase::Drag => "drag",
            DigPhase::Curl => "curl",
            DigPhase::Lift => "lift",
            DigPhase::Swing => "swing",
            DigPhase::Dump => "dump",
            DigPhase::Return => "return",
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

/// Errors of the dig parameters.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DigError {
    #[error("dig parameters: `{field}` = {value} is outside {allowed}")]
    OutOfRange { field: &'static str, value: f64, allowed: &'static str },
    #[error("dig parameters: the {what} pose ({pose:?}) is not reachable: {reason}")]
    Unreachable { what: &'static str, pose: [f64; 4], reason: String },
}

/// The dig script and its controller. Lengths in m, angles in rad (φ: Eq. 3.9, the tip→wrist
/// chord; the soil dumps for φ ≥ its `phi_open_rad`, 2.2 rad by default), times in s.
#[derive(Clone, Debug, PartialEq)]
pub struct DigParams {
    /// Swing angle of the trench (the soil's trench sector, 0 by default).
    pub trench_theta_rad: f64,
    /// Radius where the bucket enters (far end of the drag) and where the drag ends.
    pub r_far_m: f64,
    pub r_near_m: f64,
    /// Depth of the cut below the surface the cycle starts from.
    pub cut_depth_m: f64,
    /// The cut never goes below this height (reach of the arm at the dig angle).
    pub z_min_m: f64,
    /// Height of the start pose above which each cycle begins (above the ground).
    pub start_z_m: f64,
    /// Bucket angle while penetrating and dragging, after the curl, and for dumping.
    pub dig_phi_rad: f64,
    pub curl_phi_rad: f64,
    pub dump_phi_rad: f64,
    /// How far the tip rises and moves in during the curl (scooping).
    pub curl_rise_m: f64,
    pub curl_in_m: f64,
    /// Carry height (lift, swing, dump).
    pub carry_z_m: f64,
    /// Where the bucket is dumped: swing angle (outside the trench sector) and radius.
    pub dump_theta_rad: f64,
    pub dump_r_m: f64,
    /// Duration of each phase, in [`DigPhase::ALL`] order (dump: the opening move takes 70 %,
    /// then the bucket is held open).
    pub phase_s: [f64; 7],
    /// Cylinder position loop gain (1/s): rate command = feed-forward + kp × error.
    pub kp_per_s: f64,
    /// Position errors below which (and with no feed-forward) the section is left neutral:
    /// `[θ1 (rad), y2, y3, y4 (m)]`.
    pub hold_tolerance: [f64; 4],
    /// Share of the pump flow (rated minus the relief's regulating bypass) the commanded
    /// flows may take together; above it all sections are scaled down by one factor.
    pub flow_budget_fraction: f64,
    /// Electro-proportional relief voltage V_p held through the run (V).
    pub relief_voltage_v: f64,
    /// Number of cycles the default duration covers.
    pub cycles: u32,
    /// Bucket tip to wrist (m): the radius of the curl and the dump (the soil's `bucket.a4_m`).
    pub a4_m: f64,
}

impl DigParams {
    /// Length of the default cycle (s) (sum of the default `phase_s`).
    pub const DEFAULT_CYCLE_S: f64 = 1.5 + 3.5 + 1.5 + 2.0 + 1.7 + 2.0 + 2.5;

    /// Length of one cycle (s).
    pub fn cycle_s(&self) -> f64 {
        self.phase_s.iter().sum()
    }

    /// The start pose `[θ, r, z, φ]` every cycle begins and ends at.
    pub fn start_pose(&self) -> TaskPose {
        TaskPose::new(self.trench_theta_rad, self.r_far_m, self.start_z_m, self.dig_phi_rad)
    }

    /// Carry pose after the lift (over the trench, bucket curled).
    pub fn carry_pose(&self) -> TaskPose {
        TaskPose::new(self.trench_theta_rad, self.r_near_m + 0.1, self.carry_z_m, self.curl_phi_rad)
    }

    /// Over the pile, bucket still curled.
    pub fn over_pile_pose(&self) -> TaskPose {
        TaskPose::new(self.dump_theta_rad, self.dump_r_m, self.carry_z_m, self.curl_phi_rad)
    }

    /// Bucket opened over the pile (turned about the wrist; tip radius and height follow).
    pub fn dump_pose(&self) -> TaskPose {
        TaskPose::from_array(about_wrist(self.a4_m, &self.over_pile_pose().to_array(), self.dump_phi_rad))
    }

    /// Names the first parameter outside its range; checks that the fixed poses are reachable
    /// inside the joint limits.
    pub fn validate(&self, machine: &Machine) -> Result<(), DigError> {
        let chk = |field: &'static str, v: f64, lo: f64, hi: f64, allowed: &'static str| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(DigError::OutOfRange { field, value: v, allowed })
            }
        };
        chk("trench_theta_rad", self.trench_theta_rad, -1.2, 1.2, "[-1.2, 1.2]")?;
        chk("r_far_m", self.r_far_m, 1.0, 2.9, "[1.0, 2.9]")?;
        chk("r_near_m", self.r_near_m, 1.0, self.r_far_m - 0.1, "[1.0, r_far_m - 0.1]")?;
        chk("cut_depth_m", self.cut_depth_m, 0.0, 0.5, "[0, 0.5]")?;
        chk("z_min_m", self.z_min_m, -2.5, 0.0, "[-2.5, 0]")?;
        chk("start_z_m", self.start_z_m, -1.0, 1.0, "[-1, 1]")?;
        chk("dig_phi_rad", self.dig_phi_rad, 0.0, 3.2, "[0, 3.2]")?;
        chk("curl_phi_rad", self.curl_phi_rad, 0.0, 3.2, "[0, 3.2]")?;
        chk("dump_phi_rad", self.dump_phi_rad, 0.0, 3.2, "[0, 3.2]")?;
        chk("curl_rise_m", self.curl_rise_m, 0.0, 0.5, "[0, 0.5]")?;
        chk("curl_in_m", self.curl_in_m, 0.0, 0.5, "[0, 0.5]")?;
        chk("carry_z_m", self.carry_z_m, -1.0, 1.5, "[-1, 1.5]")?;
        chk("dump_theta_rad", self.dump_theta_rad, -1.5, 1.5, "[-1.5, 1.5]")?;
        chk("dump_r_m", self.dump_r_m, 1.0, 2.9, "[1.0, 2.9]")?;
        for (i, &d) in self.phase_s.iter().enumerate() {
            let field = [
                "phase_s.penetrate",
                "phase_s.drag",
                "phase_s.curl",
                "phase_s.lift",
                "phase_s.swing",
                "phase_s.dump",
                "phase_s.return",
            ][i];
            chk(field, d, 0.1, 60.0, "[0.1, 60] s")?;
        }
        chk("kp_per_s", self.kp_per_s, 0.1, 50.0, "[0.1, 50] 1/s")?;
        for (i, &h) in self.hold_tolerance.iter().enumerate() {
            chk(
                ["hold_tolerance[0]", "hold_tolerance[1]", "hold_tolerance[2]", "hold_tolerance[3]"][i],
                h,
                0.0,
                0.05,
                "[0, 0.05]",
            )?;
        }
        chk("flow_budget_fraction", self.flow_budget_fraction, 0.05, 2.0, "[0.05, 2]")?;
        chk("relief_voltage_v", self.relief_voltage_v, 0.0, 10.0, "[0, 10] V")?;
        chk("cycles", f64::from(self.cycles), 1.0, 1000.0, "[1, 1000]")?;
        chk("a4_m", self.a4_m, 0.1, 1.5, "[0.1, 1.5]")?;
        let fixed = [
            ("start", self.start_pose()),
            ("carry", self.carry_pose()),
            ("swing", self.over_pile_pose()),
            ("dump", self.dump_pose()),
            ("deepest cut", TaskPose::new(self.trench_theta_rad, self.r_near_m, self.z_min_m, self.dig_phi_rad)),
            (
                "deepest curl",
                TaskPose::new(
                    self.trench_theta_rad,
                    self.r_near_m - self.curl_in_m,
                    self.z_min_m + self.curl_rise_m,
                    self.curl_phi_rad,
                ),
            ),
        ];
        let (lo, hi) = (machine.limits.min, machine.limits.max);
        for (what, pose) in fixed {
            let j = machine.inverse(&pose, ControlPoint::Distal).map_err(|e| DigError::Unreachable {
                what,
                pose: pose.to_array(),
                reason: e.to_string(),
            })?;
            if let Some(i) = (0..4).find(|&i| !(j[i] >= lo[i] && j[i] <= hi[i])) {
                return Err(DigError::Unreachable {
                    what,
                    pose: pose.to_array(),
                    reason: format!(
                        "joint {} = {:.3} rad outside the limits [{:.3}, {:.3}]",
                        i + 1,
                        j[i],
                        lo[i],
                        hi[i]
                    ),
                });
            }
        }
        Ok(())
    }
}

impl Default for DigParams {
    fn default() -> Self {
        Self {
            trench_theta_rad: 0.0,
            r_far_m: 2.4,
            r_near_m: 1.7,
            cut_depth_m: 0.19,
            z_min_m: -1.1,
            start_z_m: -0.2,
            dig_phi_rad: 1.7,
            curl_phi_rad: 0.8,
            dump_phi_rad: 2.5,
            curl_rise_m: 0.15,
            curl_in_m: 0.1,
            carry_z_m: 0.15,
            dump_theta_rad: 0.5,
            dump_r_m: 2.0,
            phase_s: [1.5, 3.5, 1.5, 2.0, 1.7, 2.0, 2.5],
            kp_per_s: 5.0,
            hold_tolerance: [0.003, 0.002, 0.002, 0.002],
            flow_budget_fraction: 1.2,
            relief_voltage_v: 8.0,
            cycles: 4,
            a4_m: 0.47,
        }
    }
}

/// `pose` `[θ, r, z, φ]` with the bucket turned to `phi` about its wrist.
fn about_wrist(a4_m: f64, pose: &[f64; 4], phi: f64) -> [f64; 4] {
    let (s0, c0) = pose[3].sin_cos();
    let (s1, c1) = phi.sin_cos();
    [pose[0], pose[1] + a4_m * (c0 - c1), pose[2] + a4_m * (s0 - s1), phi]
}

/// Leg profile s(τ), τ clamped to [0, 1]: trapezoidal speed with linear ramps over the first
/// and last quarter (peak speed 4/3 of the mean, where a minimum-jerk move needs 15/8: the
/// pump flow limits the peak).
#[inline]
fn leg_profile(tau: f64) -> f64 {
    const A: f64 = 0.25;
    const V: f64 = 1.0 / (1.0 - A);
    let t = tau.clamp(0.0, 1.0);
    if t < A {
        V * t * t / (2.0 * A)
    } else if t <= 1.0 - A {
        V * (t - 0.5 * A)
    } else {
        1.0 - V * (1.0 - t) * (1.0 - t) / (2.0 * A)
    }
}

#[inline]
fn lerp4(a: &[f64; 4], b: &[f64; 4], s: f64) -> [f64; 4] {
    std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
}

/// The task-space script: where the tip should be at each time.
#[derive(Clone, Debug)]
pub struct DigScript {
    p: DigParams,
    cycle_s: f64,
    /// Surface heights at the start of the current cycle, with the profile's geometry.
    surface: [f64; PROFILE_BINS],
    r_start_m: f64,
    bin_m: f64,
    a4_m: f64,
    cycle: i64,
}

impl DigScript {
    /// A script for `params` over the soil's profile geometry (validate `params` first).
    pub fn new(params: &DigParams, soil: &Soil) -> Self {
        let prof = soil.profile();
        Self {
            p: params.clone(),
            cycle_s: params.cycle_s(),
            surface: *soil.surface_z_m(),
            r_start_m: prof.r_start_m(),
            bin_m: prof.bin_m(),
            a4_m: params.a4_m,
            cycle: -1,
        }
    }

    pub fn params(&self) -> &DigParams {
        &self.p
    }

    /// Cycle index and phase at time `t_s`.
    pub fn phase_at(&self, t_s: f64) -> (u64, DigPhase, f64) {
        let t = t_s.max(0.0);
        let k = (t / self.cycle_s).floor();
        let mut tc = t - k * self.cycle_s;
        for ph in DigPhase::ALL {
            let d = self.p.phase_s[ph.index()];
            if tc < d {
                return (k as u64, ph, tc / d);
            }
            tc -= d;
        }
        (k as u64, DigPhase::Return, 1.0)
    }

    /// Called once per tick before [`DigScript::target`]: at the start of a cycle takes the
    /// trench surface the cycle will cut from.
    pub fn update(&mut self, t_s: f64, soil: &Soil) {
        let (k, _, _) = self.phase_at(t_s);
        if k as i64 != self.cycle {
            self.cycle = k as i64;
            self.surface = *soil.surface_z_m();
        }
    }

    fn surface_at(&self, r: f64) -> f64 {
        let x = (r - self.r_start_m) / self.bin_m - 0.5;
        let last = PROFILE_BINS - 1;
        if !(x > 0.0) {
            return self.surface[0];
        }
        if x >= last as f64 {
            return self.surface[last];
        }
        let i = x as usize;
        let f = x - i as f64;
        self.surface[i] + f * (self.surface[i + 1] - self.surface[i])
    }

    /// The pose with the bucket turned to `phi` about the wrist of `pose` (the wrist is at
    /// tip + a4 (cos φ, sin φ) in the r–z plane).
    fn about_wrist(&self, pose: &[f64; 4], phi: f64) -> [f64; 4] {
        about_wrist(self.a4_m, pose, phi)
    }

    /// Height of the cut at radius `r`.
    fn cut_z(&self, r: f64) -> f64 {
        (self.surface_at(r) - self.p.cut_depth_m).max(self.p.z_min_m)
    }

    /// The tip target `[θ, r, z, φ]` at time `t_s`.
    pub fn target(&self, t_s: f64) -> TaskPose {
        let p = &self.p;
        let th = p.trench_theta_rad;
        let (_, phase, tau) = self.phase_at(t_s);
        let s = leg_profile(tau);
        let r_in = p.r_far_m - 0.05;
        let start = p.start_pose().to_array();
        let entry = [th, r_in, self.cut_z(r_in), p.dig_phi_rad];
        let drag_end = [th, p.r_near_m, self.cut_z(p.r_near_m), p.dig_phi_rad];
        // the curl turns the bucket while the tip scoops up and a little in (turning about
        // the wrist would drive the tip 0.4 m into the trench's near wall)
        let curl = |s: f64| {
            [
                th,
                drag_end[1] - s * p.curl_in_m,
                drag_end[2] + s * p.curl_rise_m,
                p.dig_phi_rad + s * (p.curl_phi_rad - p.dig_phi_rad),
            ]
        };
        let curled = curl(1.0);
        let carry = p.carry_pose().to_array();
        let over_pile = p.over_pile_pose().to_array();
        let a = match phase {
            DigPhase::Penetrate => lerp4(&start, &entry, s),
            DigPhase::Drag => {
                let r = r_in + s * (p.r_near_m - r_in);
                [th, r, self.cut_z(r), p.dig_phi_rad]
            }
            DigPhase::Curl => curl(s),
            DigPhase::Lift => lerp4(&curled, &carry, s),
            DigPhase::Swing => lerp4(&carry, &over_pile, s),
            // opened about the wrist too, then held open
            DigPhase::Dump => {
                let s = leg_profile(tau / 0.7);
                self.about_wrist(&over_pile, p.curl_phi_rad + s * (p.dump_phi_rad - p.curl_phi_rad))
            }
            DigPhase::Return => lerp4(&p.dump_pose().to_array(), &start, s),
        };
        TaskPose::from_array(a)
    }
}

/// Task-space target → valve voltages: IK, cylinder position loop, inverse flow map.
#[derive(Clone, Debug)]
pub struct DigController {
    machine: Machine,
    kp: f64,
    tol: [f64; 4],
    flow_budget_m3s: f64,
    last_target: [f64; 4],
    /// Ticks where the IK failed and the last reachable target was kept.
    pub ik_failures: u64,
    /// Ticks with a non-finite measurement (neutral output).
    pub invalid_measurements: u64,
}

/// Feed-forward look-ahead of the target (s).
const FF_DT_S: f64 = 0.01;

impl DigController {
    pub fn new(machine: &Machine, params: &DigParams) -> Self {
        Self {
            machine: machine.clone(),
            kp: params.kp_per_s,
            tol: params.hold_tolerance,
            flow_budget_m3s: params.flow_budget_fraction
                * (machine.hydraulics.pump_flow_rated_m3s - machine.hydraulics.relief_regulating_flow_m3s),
            last_target: [f64::NAN; 4],
            ik_failures: 0,
            invalid_measurements: 0,
        }
    }

    /// Actuator targets `[θ1, y2, y3, y4]` for a tip pose (joints clamped to the software
    /// limits); `None` if the IK fails or the bucket linkage cannot assemble.
    pub fn actuator_target(&self, pose: &TaskPose) -> Option<[f64; 4]> {
        let j = self.machine.inverse(pose, ControlPoint::Distal).ok()?;
        let j = self.machine.limits.clamp(&j);
        let a = self.machine.actuators_from_joints(&j);
        a.iter().all(|v| v.is_finite()).then_some(a)
    }

    /// The four PVES voltages for the target now and `FF_DT_S` later, from the measured
    /// positions.
    pub fn voltages(&mut self, target: &TaskPose, target_next: &TaskPose, sensors: &SensorFrame) -> [f64; 4] {
        let neutral = [valve_limits::SPOOL_NEUTRAL_V; 4];
        let y = sensors.position;
        if !y.iter().all(|v| v.is_finite()) || sensors.valid & sensor_bits::POSITION == 0 {
            self.invalid_measurements += 1;
            return neutral;
        }
        let now = match self.actuator_target(target) {
            Some(a) => {
                self.last_target = a;
                a
            }
            None => {
                self.ik_failures += 1;
                if !self.last_target[0].is_finite() {
                    return neutral;
                }
                self.last_target
            }
        };
        let next = self.actuator_target(target_next).unwrap_or(now);
        let m = &self.machine;
        let mut out = neutral;
        let mut flow = [0.0; 4];
        for j in 0..4 {
            let ff = (next[j] - now[j]) / FF_DT_S;
            let e = now[j] - y[j];
            if e.abs() < self.tol[j] && ff.abs() < 0.2 * self.tol[j] {
                continue;
            }
            let v = ff + self.kp * e;
            // flow into the port that makes the actuator move at v
            let q = if j == 0 {
                let sw = m.swing_cylinders(y[0]);
                let a = m.cylinder(CylinderId::SwingA);
                let b = m.cylinder(CylinderId::SwingB);
                let (da, db) = (sw.dlength_dtheta[0], sw.dlength_dtheta[1]);
                let dvc = a.cap_area_m2 * da - b.rod_area_m2 * db;
                let dvr = -a.rod_area_m2 * da + b.cap_area_m2 * db;
                if v * dvc >= 0.0 { (v * dvc).abs() } else { -(v * dvr).abs() }
            } else {
                let c = m.cylinder([CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket][j - 1]);
                if v >= 0.0 { v * c.cap_area_m2 } else { v * c.rod_area_m2 }
            };
            flow[j] = q;
        }
        // flow sharing: every section scaled by one factor so the total stays inside the
        // budget (otherwise the pump saturates, the lowest load takes the flow and the motion
        // loses its coordination)
        let total: f64 = flow.iter().map(|q| q.abs()).sum();
        let scale = if total > self.flow_budget_m3s { self.flow_budget_m3s / total } else { 1.0 };
        for j in 0..4 {
            if flow[j] != 0.0 {
                let valve = &m.valves[j];
                out[j] = valve.voltage_from_spool(valve.spool_for_flow(scale * flow[j]));
            }
        }
        out
    }
}

/// What a dig run produced (the `--json` contract figures).
#[derive(Clone, Debug)]
pub struct DigSummary {
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub steps: u64,
    pub log: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    pub trench_plot: Option<PathBuf>,
    /// Complete cycles in the run (a started one counts if it reached its return phase).
    pub cycles: u64,
    /// Soil removed from the trench, in the bucket at the end, on the pile (m³).
    pub removed_m3: f64,
    pub bucket_m3: f64,
    pub pile_m3: f64,
    /// removed − bucket − pile (m³).
    pub volume_balance_error_m3: f64,
    /// Removed volume per minute of simulated time (m³/min).
    pub productivity_m3_per_min: f64,
    /// Largest planar force of the bucket on the soil and objects (N).
    pub bucket_force_peak_n: f64,
    /// Mean planar force while in soil (N).
    pub bucket_force_mean_in_soil_n: f64,
    /// Largest force in each phase over all cycles (N), [`DigPhase::ALL`] order: the digging
    /// force proper is penetrate + drag; the curl of a full bucket pushes soil it cannot take
    /// (λ = 0) and peaks higher.
    pub phase_force_peaks_n: [f64; 7],
    /// Largest force per cycle (N), up to the first 64 cycles.
    pub cycle_force_peaks_n: Vec<f64>,
    /// Bucket fill at the end of each cycle's curl (m³).
    pub cycle_fill_m3: Vec<f64>,
    /// Largest load-pin (planar) and link force readings (N).
    pub load_pin_peak_n: f64,
    pub link_force_peak_n: f64,
    /// Deepest point of the final trench below the initial surface (m).
    pub trench_depth_m: f64,
    pub shear_count: u64,
    pub soil_faults: u64,
    pub ik_failures: u64,
    pub input_faults: u64,
}

/// Where a dig run writes, and how long it runs.
#[derive(Clone, Debug)]
pub struct DigRunOptions {
    pub duration_s: f64,
    pub log: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    pub trench_plot: Option<PathBuf>,
    pub title: String,
}

/// The initial actuator array for the plant config (`initial.actuators`): the script's start
/// pose.
pub fn start_actuators(machine: &Machine, params: &DigParams) -> Result<[f64; 4], DigError> {
    params.validate(machine)?;
    let c = DigController::new(machine, params);
    c.actuator_target(&params.start_pose()).ok_or_else(|| DigError::Unreachable {
        what: "start",
        pose: params.start_pose().to_array(),
        reason: "linkage does not assemble".into(),
    })
}

const PLOT_EVERY: u64 = 10;

#[derive(Default)]
struct DigPlot {
    t: Vec<f64>,
    f: [Vec<f64>; 3],
    lc: [Vec<f64>; 3],
    vol: [Vec<f64>; 3],
    tip: [Vec<f64>; 3],
    path_r: Vec<f64>,
    path_z: Vec<f64>,
}

/// Runs the dig script on `plant` (whose initial pose should be [`start_actuators`]) in `soil`.
pub fn run_dig(
    plant: &mut Plant,
    soil: &mut Soil,
    params: &DigParams,
    options: &DigRunOptions,
) -> Result<DigSummary, RunError> {
    if !(options.duration_s > 0.0 && options.duration_s <= 86_400.0) {
        return Err(RunError::Duration(options.duration_s));
    }
    let machine = plant.machine().clone();
    let mut script = DigScript::new(params, soil);
    let mut ctl = DigController::new(&machine, params);
    let initial_surface = *soil.surface_z_m();
    let steps = (options.duration_s / TICK_S).round() as u64;
    let mut writer = match &options.log {
        Some(p) => Some(CsvLogWriter::create(p, &[Group::Truth])?),
        None => None,
    };
    let mut plot = DigPlot::default();
    let want_plot = options.plot.is_some() || options.trench_plot.is_some();
    let mut stamp_in = Stamper::new(ServiceId::ValveIo);
    let mut stamp_out = Stamper::new(ServiceId::SimPlant);
    let mut record = LogRecord::nan();
    let mut sensors = SensorFrame { position: plant.actuators(), valid: sensor_bits::POSITION, ..Default::default() };
    let (mut peak, mut sum_f, mut n_f) = (0.0f64, 0.0, 0u64);
    let mut phase_peaks = [0.0f64; 7];
    let (mut pin_peak, mut link_peak) = (0.0f64, 0.0f64);
    let mut cycle_peaks: Vec<f64> = Vec::new();
    let mut cycle_fill: Vec<f64> = Vec::new();
    let mut cycles = 0u64;
    let start = Instant::now();
    for k in 0..steps {
        let t = k as f64 * TICK_S;
        script.update(t, soil);
        let (cycle, phase, _) = script.phase_at(t);
        let target = script.target(t);
        let next = script.target(t + FF_DT_S);
        let volts = ctl.voltages(&target, &next, &sensors);
        let mut inputs = PlantInputs {
            spool_voltage: volts,
            relief_voltage: params.relief_voltage_v,
            pump_speed: 1.0,
            enable: 1,
            ..PlantInputs::default()
        };
        stamp_in.stamp(&mut inputs.header, k, k * 1_000_000, 0);
        let (mut s, mut truth) = plant.step(&inputs, true, soil);
        stamp_out.stamp(&mut s.header, k + 1, (k + 1) * 1_000_000, k * 1_000_000);
        truth.header = SampleHeader { ..s.header };
        sensors = s;
        let f = truth.bucket_force[0].hypot(truth.bucket_force[1]);
        peak = peak.max(f);
        phase_peaks[phase.index()] = phase_peaks[phase.index()].max(f);
        let ci = cycle as usize;
        if ci < 64 {
            while cycle_peaks.len() <= ci {
                cycle_peaks.push(0.0);
                cycle_fill.push(0.0);
            }
            cycle_peaks[ci] = cycle_peaks[ci].max(f);
            if phase == DigPhase::Curl {
                cycle_fill[ci] = truth.bucket_volume_m3;
            }
        }
        if phase == DigPhase::Return {
            cycles = cycles.max(cycle + 1);
        }
        if truth.soil_contact == 1 {
            sum_f += f;
            n_f += 1;
        }
        if s.valid & sensor_bits::LOAD_CELL != 0 {
            pin_peak = pin_peak.max(s.load_cell_n[0].hypot(s.load_cell_n[1]));
            link_peak = link_peak.max(s.load_cell_n[2].abs());
        }
        if let Some(w) = writer.as_mut() {
            record.time_s = (k + 1) as f64 * TICK_S;
            record.inputs = inputs;
            record.sensors = s;
            record.truth = truth;
            w.write(&record)?;
        }
        if want_plot && k % PLOT_EVERY == 0 {
            let tip = machine.forward(&truth.joint_position, ControlPoint::Distal);
            plot.t.push((k + 1) as f64 * TICK_S);
            plot.f[0].push(f * 1e-3);
            plot.f[1].push(truth.bucket_force[0] * 1e-3);
            plot.f[2].push(truth.bucket_force[1] * 1e-3);
            for i in 0..3 {
                plot.lc[i].push(s.load_cell_n[i] * 1e-3);
            }
            plot.vol[0].push(truth.bucket_volume_m3 * 1e3);
            plot.vol[1].push(truth.removed_volume_m3 * 1e3);
            plot.vol[2].push(truth.pile_volume_m3 * 1e3);
            plot.tip[0].push(tip.r);
            plot.tip[1].push(tip.z);
            plot.tip[2].push(tip.phi);
            if (tip.theta - params.trench_theta_rad).abs() <= 0.25 {
                plot.path_r.push(tip.r);
                plot.path_z.push(tip.z);
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    if let Some(w) = writer.as_mut() {
        w.flush()?;
    }
    let prof = soil.profile();
    let r_bins: Vec<f64> = (0..PROFILE_BINS).map(|i| prof.bin_centre_m(i)).collect();
    let depth = (0..PROFILE_BINS).map(|i| initial_surface[i] - soil.surface_z_m()[i]).fold(0.0f64, f64::max);
    if let Some(path) = &options.trench_plot {
        let init = initial_surface.to_vec();
        let fin = soil.surface_z_m().to_vec();
        let series = [
            Series::dashed("initial surface", &r_bins, &init),
            Series::line("final trench", &r_bins, &fin),
            Series::points("bucket tip (in the trench sector)", &plot.path_r, &plot.path_z),
        ];
        let title = format!("{} — trench profile and bucket path", options.title);
        xy_png(path, &title, "r (m)", "z (m)", &series, (1100, 600), true)?;
    }
    if let Some(path) = &options.plot {
        write_dig_plot(path, &options.title, &plot)?;
    }
    let sim = steps as f64 * TICK_S;
    let removed = soil.removed_m3();
    Ok(DigSummary {
        sim_seconds: sim,
        wall_seconds: wall,
        steps,
        log: options.log.clone(),
        plot: options.plot.clone(),
        trench_plot: options.trench_plot.clone(),
        cycles,
        removed_m3: removed,
        bucket_m3: soil.bucket_m3(),
        pile_m3: soil.pile_m3(),
        volume_balance_error_m3: soil.volume_balance_error_m3(),
        productivity_m3_per_min: removed / (sim / 60.0),
        bucket_force_peak_n: peak,
        phase_force_peaks_n: phase_peaks,
        bucket_force_mean_in_soil_n: if n_f > 0 { sum_f / n_f as f64 } else { 0.0 },
        cycle_force_peaks_n: cycle_peaks,
        cycle_fill_m3: cycle_fill,
        load_pin_peak_n: pin_peak,
        link_force_peak_n: link_peak,
        trench_depth_m: depth,
        shear_count: soil.shear_count(),
        soil_faults: soil.fault_count(),
        ik_failures: ctl.ik_failures,
        input_faults: plant.faults().invalid_input_ticks,
    })
}

fn write_dig_plot(path: &Path, title: &str, d: &DigPlot) -> Result<(), RunError> {
    let t = &d.t;
    let force = Panel::new(
        "Force of the bucket on the soil",
        "F (kN)",
        vec![
            Series::line("|F| planar", t, &d.f[0]),
            Series::dashed("F_r", t, &d.f[1]),
            Series::dashed("F_z", t, &d.f[2]),
        ],
    );
    let lc = Panel::new(
        "Load cells (Eq. 5.39-5.43)",
        "F (kN)",
        vec![
            Series::line("pin x (stick frame)", t, &d.lc[0]),
            Series::line("pin y (stick frame)", t, &d.lc[1]),
            Series::line("link GH", t, &d.lc[2]),
        ],
    );
    let vol = Panel::new(
        "Soil volumes",
        "V (L)",
        vec![
            Series::line("bucket", t, &d.vol[0]),
            Series::line("removed", t, &d.vol[1]),
            Series::dashed("pile", t, &d.vol[2]),
        ],
    );
    let tip = Panel::new(
        "Bucket tip",
        "r, z (m), φ (rad)",
        vec![Series::line("r", t, &d.tip[0]), Series::line("z", t, &d.tip[1]), Series::dashed("φ", t, &d.tip[2])],
    );
    panels_png(path, title, "time (s)", &[force, lc, vol, tip], 1100, 240)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_soil::SoilConfig;

    fn script() -> DigScript {
        DigScript::new(
            &DigParams::default(),
            &Soil::new(&SoilConfig::default(), &henre_machine::Machine::jd47()).unwrap(),
        )
    }

    #[test]
    fn leg_profile_is_monotone_continuous_and_peaks_at_four_thirds() {
        let mut prev = 0.0;
        let mut vmax: f64 = 0.0;
        for i in 1..=1000 {
            let t = i as f64 / 1000.0;
            let s = leg_profile(t);
            assert!(s >= prev && s - prev < 2e-3, "{t}: {prev} → {s}");
            vmax = vmax.max((s - prev) * 1000.0);
            prev = s;
        }
        assert!((prev - 1.0).abs() < 1e-12 && leg_profile(0.0) == 0.0 && leg_profile(7.0) == 1.0);
        assert!((vmax - 4.0 / 3.0).abs() < 1e-2, "{vmax}");
    }

    #[test]
    fn the_script_is_continuous_across_phases_and_cycles() {
        let sc = script();
        let p = sc.params();
        let mut t = 0.0;
        let mut prev = sc.target(0.0).to_array();
        assert_eq!(prev, p.start_pose().to_array());
        let mut seen = [false; 7];
        while t < 2.0 * p.cycle_s() {
            t += 1e-3;
            let a = sc.target(t).to_array();
            for i in 0..4 {
                assert!((a[i] - prev[i]).abs() < 3e-3, "{t}: {prev:?} → {a:?} ({:?})", sc.phase_at(t));
            }
            seen[sc.phase_at(t).1.index()] = true;
            prev = a;
        }
        assert!(seen.iter().all(|&s| s), "every phase occurs");
        // the cut lies cut_depth below the surface (flat initial ground at −0.356 m)
        let (_, ph, _) = sc.phase_at(p.phase_s[0] + 1.0);
        assert_eq!(ph, DigPhase::Drag);
        let z = sc.target(p.phase_s[0] + 1.0).z;
        assert!((z - (-0.356 - p.cut_depth_m)).abs() < 1e-9, "{z}");
        // the dump turns the bucket about the wrist: the wrist stays put
        let w = |x: &TaskPose| [x.r + p.a4_m * x.phi.cos(), x.z + p.a4_m * x.phi.sin()];
        let (a, b) = (p.over_pile_pose(), p.dump_pose());
        let (wa, wb) = (w(&a), w(&b));
        assert!((wa[0] - wb[0]).abs() < 1e-12 && (wa[1] - wb[1]).abs() < 1e-12);
    }

    #[test]
    fn controller_is_neutral_on_bad_measurements_and_at_the_target() {
        let m = Machine::jd47();
        let p = DigParams::default();
        let mut c = DigController::new(&m, &p);
        let target = p.start_pose();
        let y = c.actuator_target(&target).unwrap();
        let mut s = SensorFrame { position: y, valid: sensor_bits::POSITION, ..Default::default() };
        let n = [valve_limits::SPOOL_NEUTRAL_V; 4];
        assert_eq!(c.voltages(&target, &target, &s), n, "at the target: hold");
        s.position[2] = f64::NAN;
        assert_eq!(c.voltages(&target, &target, &s), n);
        assert_eq!(c.invalid_measurements, 1);
        // stick too short: the controller extends it (positive spool = cylinder extends)
        s.position = y;
        s.position[2] -= 0.05;
        let v = c.voltages(&target, &target, &s);
        assert!(v[2] > valve_limits::SPOOL_NEUTRAL_V + 0.3, "{v:?}");
        // an unreachable target keeps the last reachable one
        let far = TaskPose::new(0.0, 9.0, 0.0, 1.0);
        let v2 = c.voltages(&far, &far, &s);
        assert_eq!(v2, v);
        assert_eq!(c.ik_failures, 1);
    }
}
