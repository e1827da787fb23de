//! Identification runs (§5.1): "moving one joint at a time with a constant speed … speed,
//! pressure and orientation were varied as much as possible".
//!
//! - [`IdentPlan`] generates the run as a cylinder-space reference `[θ1, y2, y3, y4]` with
//!   velocities, which a closed loop (planner-less: straight into the supervisor as a
//!   `CylinderCommand` in position mode) executes: for each moving joint, for each pose of the
//!   neighbouring joint and each speed, a reposition (minimum-jerk), a settle, a sweep out and a
//!   sweep back at constant speed with short acceleration ramps. Its exact constant-speed
//!   windows are [`IdentPlan::windows`]. Evaluating the reference does not allocate.
//! - [`segment_windows`] finds the constant-speed windows in a log without a plan (one arm
//!   joint moving with a steady speed, the others and the swing still), and
//!   [`samples_from_windows`] turns windows of a log into [`IdentSample`]s (block averages of
//!   position and pressure, speed by a local least-squares slope).

use henre_machine::{CylinderId, Machine};
use henre_shared_types::{CylinderCommand, CylinderMode, SampleHeader, ServiceId};
use serde::{Deserialize, Serialize};

use crate::ForceError;
use crate::params::ArmJoint;
use crate::regressor::IdentSample;

/// What the generator varies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentPlanConfig {
    /// Constant rod speeds of the sweeps (m/s), each run out and back. Range (0, 0.5].
    pub speeds_m_s: Vec<f64>,
    /// Poses of the two still joints, as fractions f of their software range: the neighbouring
    /// joint (bucket sweeps: the stick; stick sweeps: the boom; boom sweeps: the stick) at f, the
    /// third one at 1 − f, so orientations vary and the concurrent LLS sees every gravity term
    /// at several angles. Each in [0, 1].
    pub pose_fractions: Vec<f64>,
    /// Part of the moving joint's software range that is swept, `[from, to]` in [0, 1].
    pub sweep_range: [f64; 2],
    /// Acceleration of the ramps into and out of the constant speed (m/s²). Range (0, 10].
    pub accel_m_s2: f64,
    /// Rod speed of the repositioning moves (m/s). Range (0, 0.5].
    pub reposition_speed_m_s: f64,
    /// Hold after each move (s). Range [0, 10].
    pub settle_s: f64,
    /// Trimmed from each end of a constant-speed window (s) so transients of the closed loop
    /// stay out. Range [0, 5].
    pub trim_s: f64,
    /// Joints to identify, in the order they are run.
    pub joints: Vec<ArmJoint>,
}

impl Default for IdentPlanConfig {
    fn default() -> Self {
        Self {
            speeds_m_s: vec![0.02, 0.045, 0.08],
            pose_fractions: vec![0.2, 0.5, 0.8],
            sweep_range: [0.1, 0.9],
            accel_m_s2: 0.5,
            reposition_speed_m_s: 0.06,
            settle_s: 0.5,
            trim_s: 0.15,
            joints: vec![ArmJoint::Bucket, ArmJoint::Stick, ArmJoint::Boom],
        }
    }
}

impl IdentPlanConfig {
    pub fn validate(&self) -> Result<(), ForceError> {
        let bad = |field, value, range| Err(ForceError::OutOfRange { field, value, range });
        if self.speeds_m_s.is_empty() {
            return bad("speeds_m_s", 0.0, "a non-empty list");
        }
        for &v in &self.speeds_m_s {
            if !(v > 0.0 && v <= 0.5) {
                return bad("speeds_m_s", v, "(0, 0.5]");
            }
        }
        if self.pose_fractions.is_empty() {
            return bad("pose_fractions", 0.0, "a non-empty list");
        }
        for &p in &self.pose_fractions {
            if !(0.0..=1.0).contains(&p) {
                return bad("pose_fractions", p, "[0, 1]");
            }
        }
        let [a, b] = self.sweep_range;
        if !((0.0..=1.0).contains(&a) && (0.0..=1.0).contains(&b) && b - a >= 0.05) {
            return bad("sweep_range", b - a, "0 ≤ from < to ≤ 1 with to − from ≥ 0.05");
        }
        if !(self.accel_m_s2 > 0.0 && self.accel_m_s2 <= 10.0) {
            return bad("accel_m_s2", self.accel_m_s2, "(0, 10]");
        }
        if !(self.reposition_speed_m_s > 0.0 && self.reposition_speed_m_s <= 0.5) {
            return bad("reposition_speed_m_s", self.reposition_speed_m_s, "(0, 0.5]");
        }
        if !(0.0..=10.0).contains(&self.settle_s) {
            return bad("settle_s", self.settle_s, "[0, 10]");
        }
        if !(0.0..=5.0).contains(&self.trim_s) {
            return bad("trim_s", self.trim_s, "[0, 5]");
        }
        if self.joints.is_empty() {
            return bad("joints", 0.0, "a non-empty list");
        }
        Ok(())
    }
}

/// What a segment of the plan does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SegmentKind {
    /// Minimum-jerk move of all actuators to the next start pose.
    Reposition,
    /// Hold still.
    Settle,
    /// One joint at constant speed (with ramps): `speed_m_s` is signed.
    Sweep { joint: ArmJoint, speed_m_s: f64 },
}

/// One piece of the plan: from `from` at `t0_s` to `to` at `t1_s` (actuator arrays).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentSegment {
    pub kind: SegmentKind,
    pub t0_s: f64,
    pub t1_s: f64,
    pub from: [f64; 4],
    pub to: [f64; 4],
}

/// A constant-speed window: joint, time span and (signed) speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    pub joint: ArmJoint,
    pub t0_s: f64,
    pub t1_s: f64,
    pub speed_m_s: f64,
}

/// The reference at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentReference {
    /// `[θ1, y2, y3, y4]` (rad, m).
    pub position: [f64; 4],
    /// `[θ̇1, ẏ2, ẏ3, ẏ4]`.
    pub velocity: [f64; 4],
    /// Inside a constant-speed window (trimmed): which joint.
    pub window: Option<ArmJoint>,
}

/// The generated identification run.
#[derive(Clone, Debug, PartialEq)]
pub struct IdentPlan {
    segments: Vec<IdentSegment>,
    trim_s: f64,
    accel: f64,
}

fn range_of(machine: &Machine, j: ArmJoint) -> (f64, f64) {
    let lo = machine.limits.min;
    let hi = machine.limits.max;
    let a = j.actuator();
    let mut q_lo = [0.0, 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2]), 0.5 * (lo[3] + hi[3])];
    let mut q_hi = q_lo;
    q_lo[a] = lo[a];
    q_hi[a] = hi[a];
    let (y0, y1) = (machine.actuators_from_joints(&q_lo)[a], machine.actuators_from_joints(&q_hi)[a]);
    (y0.min(y1), y0.max(y1))
}

/// Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivative.
#[inline]
fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t3 = t * t * t;
    (t3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - 2.0 * t + t * t))
}

impl IdentPlan {
    /// The plan for `machine` (its software limits bound the sweeps).
    pub fn new(machine: &Machine, config: &IdentPlanConfig) -> Result<Self, ForceError> {
        config.validate()?;
        let ranges: [(f64, f64); 3] = core::array::from_fn(|i| range_of(machine, ArmJoint::ALL[i]));
        let at = |j: ArmJoint, frac: f64| {
            let (lo, hi) = ranges[j.index()];
            lo + frac * (hi - lo)
        };
        let mid = [0.0, at(ArmJoint::Boom, 0.5), at(ArmJoint::Stick, 0.5), at(ArmJoint::Bucket, 0.5)];
        let mut segs = Vec::new();
        let mut t = 0.0;
        let mut y = mid;
        let push_hold = |segs: &mut Vec<IdentSegment>, t: &mut f64, y: [f64; 4], dur: f64| {
            if dur > 0.0 {
                segs.push(IdentSegment { kind: SegmentKind::Settle, t0_s: *t, t1_s: *t + dur, from: y, to: y });
                *t += dur;
            }
        };
        push_hold(&mut segs, &mut t, y, config.settle_s.max(0.2));
        for &j in &config.joints {
            let (neighbour, third) = match j {
                ArmJoint::Bucket => (ArmJoint::Stick, ArmJoint::Boom),
                ArmJoint::Stick => (ArmJoint::Boom, ArmJoint::Bucket),
                ArmJoint::Boom => (ArmJoint::Stick, ArmJoint::Bucket),
            };
            for &pose in &config.pose_fractions {
                for &v in &config.speeds_m_s {
                    let mut start = mid;
                    start[neighbour.actuator()] = at(neighbour, pose);
                    start[third.actuator()] = at(third, 1.0 - pose);
                    start[j.actuator()] = at(j, config.sweep_range[0]);
                    let end_y = at(j, config.sweep_range[1]);
                    // reposition
                    let dist = (0..4).map(|i| (start[i] - y[i]).abs()).fold(0.0, f64::max);
                    if dist > 1e-6 {
                        let dur = (1.875 * dist / config.reposition_speed_m_s).max(1.0);
                        segs.push(IdentSegment {
                            kind: SegmentKind::Reposition,
                            t0_s: t,
                            t1_s: t + dur,
                            from: y,
                            to: start,
                        });
                        t += dur;
                        push_hold(&mut segs, &mut t, start, config.settle_s);
                    }
                    // out and back at constant speed
                    let stroke = end_y - start[j.actuator()];
                    let dur = stroke / v + v / config.accel_m_s2;
                    let mut out = start;
                    out[j.actuator()] = end_y;
                    segs.push(IdentSegment {
                        kind: SegmentKind::Sweep { joint: j, speed_m_s: v },
                        t0_s: t,
                        t1_s: t + dur,
                        from: start,
                        to: out,
                    });
                    t += dur;
                    push_hold(&mut segs, &mut t, out, config.settle_s);
                    segs.push(IdentSegment {
                        kind: SegmentKind::Sweep { joint: j, speed_m_s: -v },
                        t0_s: t,
                        t1_s: t + dur,
                        from: out,
                        to: start,
                    });
                    t += dur;
                    push_hold(&mut segs, &mut t, start, config.settle_s);
                    y = start;
                }
            }
        }
        Ok(Self { segments: segs, trim_s: config.trim_s, accel: config.accel_m_s2 })
    }

    pub fn duration_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t1_s)
    }

    pub fn segments(&self) -> &[IdentSegment] {
        &self.segments
    }

    /// The exact constant-speed windows (ramps and `trim_s` removed).
    pub fn windows(&self) -> Vec<Window> {
        self.segments
            .iter()
            .filter_map(|s| match s.kind {
                SegmentKind::Sweep { joint, speed_m_s } => {
                    let ramp = speed_m_s.abs() / self.accel + self.trim_s;
                    let (t0, t1) = (s.t0_s + ramp, s.t1_s - ramp);
                    (t1 > t0).then_some(Window { joint, t0_s: t0, t1_s: t1, speed_m_s })
                }
                _ => None,
            })
            .collect()
    }

    /// The reference at `t_s` (before the start: the first pose; after the end: the last).
    pub fn reference(&self, t_s: f64) -> IdentReference {
        let Some(first) = self.segments.first() else {
            return IdentReference { position: [0.0; 4], velocity: [0.0; 4], window: None };
        };
        let k = self.segments.partition_point(|s| s.t1_s <= t_s);
        let Some(seg) = self.segments.get(k) else {
            let last = self.segments[self.segments.len() - 1];
            return IdentReference { position: last.to, velocity: [0.0; 4], window: None };
        };
        if t_s < first.t0_s {
            return IdentReference { position: first.from, velocity: [0.0; 4], window: None };
        }
        let tau = t_s - seg.t0_s;
        let dur = seg.t1_s - seg.t0_s;
        match seg.kind {
            SegmentKind::Settle => IdentReference { position: seg.from, velocity: [0.0; 4], window: None },
            SegmentKind::Reposition => {
                let (s, ds) = min_jerk(tau / dur);
                let mut p = [0.0; 4];
                let mut v = [0.0; 4];
                for i in 0..4 {
                    p[i] = seg.from[i] + s * (seg.to[i] - seg.from[i]);
                    v[i] = ds / dur * (seg.to[i] - seg.from[i]);
                }
                IdentReference { position: p, velocity: v, window: None }
            }
            SegmentKind::Sweep { joint, speed_m_s } => {
                // trapezoid: ramp up over t_a, cruise, ramp down; distance = |stroke|
                let a = joint.actuator();
                let vmax = speed_m_s.abs();
                let sign = speed_m_s.signum();
                let ta = vmax / self.accel;
                let (dist, vel) = if tau < ta {
                    (0.5 * self.accel * tau * tau, self.accel * tau)
                } else if tau < dur - ta {
                    (0.5 * self.accel * ta * ta + vmax * (tau - ta), vmax)
                } else {
                    let rem = (dur - tau).max(0.0);
                    ((seg.to[a] - seg.from[a]).abs() - 0.5 * self.accel * rem * rem, self.accel * rem)
                };
                let mut p = seg.from;
                let mut v = [0.0; 4];
                p[a] = seg.from[a] + sign * dist;
                v[a] = sign * vel;
                let inside = tau >= ta + self.trim_s && tau <= dur - ta - self.trim_s;
                IdentReference { position: p, velocity: v, window: inside.then_some(joint) }
            }
        }
    }

    /// The reference as a supervisor command (position mode, Eq. 4.49); the caller stamps it.
    pub fn command(&self, t_s: f64) -> CylinderCommand {
        let r = self.reference(t_s);
        CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position: r.position,
            velocity: r.velocity,
            mode: [CylinderMode::Position as u32; 4],
        }
    }
}

/// One tick of a log, the measured channels the identification needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentTick {
    pub time_s: f64,
    /// `[θ1, y2, y3, y4]` (rad, m).
    pub position: [f64; 4],
    pub cap_pressure_pa: [f64; 4],
    pub rod_pressure_pa: [f64; 4],
}

/// How [`segment_windows`] and [`samples_from_windows`] read a log.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// Half width of the local least-squares slope that estimates speed (s).
    pub slope_half_window_s: f64,
    /// A joint moves when |ẏ| ≥ this (m/s).
    pub min_speed_m_s: f64,
    /// The other arm joints are still when |ẏ| ≤ this (m/s), the swing when |θ̇1| ≤ 10× this (rad/s).
    pub still_speed_m_s: f64,
    /// Speed is constant when it stays within this fraction of the window's median.
    pub speed_tolerance: f64,
    /// Shortest window kept (s), after trimming.
    pub min_window_s: f64,
    /// Trimmed from both ends of a window (s).
    pub trim_s: f64,
    /// One sample per block of this length (s): block means of position and pressure.
    pub block_s: f64,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self {
            slope_half_window_s: 0.025,
            min_speed_m_s: 0.005,
            still_speed_m_s: 0.002,
            speed_tolerance: 0.15,
            min_window_s: 0.3,
            trim_s: 0.1,
            block_s: 0.01,
        }
    }
}

/// Least-squares slope of `x(t)` over ticks `lo..=hi`.
fn slope(ticks: &[IdentTick], lo: usize, hi: usize, a: usize) -> f64 {
    let n = (hi - lo + 1) as f64;
    let (mut st, mut sx) = (0.0, 0.0);
    for t in &ticks[lo..=hi] {
        st += t.time_s;
        sx += t.position[a];
    }
    let (mt, mx) = (st / n, sx / n);
    let (mut num, mut den) = (0.0, 0.0);
    for t in &ticks[lo..=hi] {
        let dt = t.time_s - mt;
        num += dt * (t.position[a] - mx);
        den += dt * dt;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

fn half_window(ticks: &[IdentTick], seconds: f64) -> usize {
    if ticks.len() < 2 {
        return 1;
    }
    let dt = (ticks[ticks.len() - 1].time_s - ticks[0].time_s) / (ticks.len() - 1) as f64;
    ((seconds / dt.max(1e-6)).round() as usize).max(1)
}

fn rates(ticks: &[IdentTick], h: usize) -> Vec<[f64; 4]> {
    let n = ticks.len();
    (0..n)
        .map(|k| {
            let lo = k.saturating_sub(h);
            let hi = (k + h).min(n - 1);
            if hi <= lo { [0.0; 4] } else { core::array::from_fn(|a| slope(ticks, lo, hi, a)) }
        })
        .collect()
}

/// Constant-speed windows of one arm joint in a log (ticks in increasing time).
pub fn segment_windows(ticks: &[IdentTick], config: &SegmentConfig) -> Vec<Window> {
    if ticks.len() < 3 {
        return Vec::new();
    }
    let h = half_window(ticks, config.slope_half_window_s);
    let v = rates(ticks, h);
    // per tick: the single moving joint (with its direction), if any
    let moving: Vec<Option<(ArmJoint, bool)>> = v
        .iter()
        .map(|r| {
            if !r.iter().all(|x| x.is_finite()) || r[0].abs() > 10.0 * config.still_speed_m_s {
                return None;
            }
            let fast: Vec<ArmJoint> =
                ArmJoint::ALL.into_iter().filter(|j| r[j.actuator()].abs() >= config.min_speed_m_s).collect();
            let still = ArmJoint::ALL.into_iter().filter(|j| r[j.actuator()].abs() <= config.still_speed_m_s).count();
            (fast.len() == 1 && still == 2).then(|| (fast[0], r[fast[0].actuator()] > 0.0))
        })
        .collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < ticks.len() {
        let Some(key) = moving[k] else {
            k += 1;
            continue;
        };
        let start = k;
        while k < ticks.len() && moving[k] == Some(key) {
            k += 1;
        }
        let end = k - 1;
        let a = key.0.actuator();
        // keep the part whose speed is within tolerance of the run's median
        let mut speeds: Vec<f64> = v[start..=end].iter().map(|r| r[a]).collect();
        speeds.sort_by(f64::total_cmp);
        let med = speeds[speeds.len() / 2];
        let ok = |i: usize| (v[i][a] - med).abs() <= config.speed_tolerance * med.abs();
        let mut i = start;
        while i <= end {
            if !ok(i) {
                i += 1;
                continue;
            }
            let s = i;
            while i <= end && ok(i) {
                i += 1;
            }
            let (t0, t1) = (ticks[s].time_s + config.trim_s, ticks[i - 1].time_s - config.trim_s);
            if t1 - t0 >= config.min_window_s {
                out.push(Window { joint: key.0, t0_s: t0, t1_s: t1, speed_m_s: med });
            }
        }
    }
    out
}

/// Identification samples from the windows of a log: one per `block_s`, with block means of
/// position and pressure and the speed from the local slope. Ticks whose pose cannot be
/// assembled or whose pressures are not finite are skipped.
pub fn samples_from_windows(
    machine: &Machine,
    ticks: &[IdentTick],
    windows: &[Window],
    config: &SegmentConfig,
) -> Vec<IdentSample> {
    let mut out = Vec::new();
    if ticks.len() < 3 {
        return out;
    }
    let h = half_window(ticks, config.slope_half_window_s);
    let block = half_window(ticks, config.block_s).max(1);
    let cyl = [CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket].map(|c| *machine.cylinder(c));
    for w in windows {
        let lo = ticks.partition_point(|t| t.time_s < w.t0_s);
        let hi = ticks.partition_point(|t| t.time_s <= w.t1_s);
        let mut k = lo;
        while k + block <= hi {
            let blk = &ticks[k..k + block];
            let n = blk.len() as f64;
            let mut pos = [0.0; 4];
            let mut f = [0.0; 4];
            for t in blk {
                for a in 0..4 {
                    pos[a] += t.position[a] / n;
                }
                for (i, c) in cyl.iter().enumerate() {
                    f[i + 1] += c.hydraulic_force_n(t.cap_pressure_pa[i + 1], t.rod_pressure_pa[i + 1]) / n;
                }
            }
            let centre = k + block / 2;
            let (s_lo, s_hi) = (centre.saturating_sub(h), (centre + h).min(ticks.len() - 1));
            let rate: [f64; 4] = core::array::from_fn(|a| slope(ticks, s_lo, s_hi, a));
            if let Ok(joints) = machine.joints_from_actuators(&pos) {
                let s = IdentSample::new(machine, w.joint, joints, rate, f);
                if s.is_usable() {
                    out.push(s);
                }
            }
            k += block;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_sweeps_one_joint_at_a_time_within_limits() {
        let m = Machine::jd47();
        let cfg = IdentPlanConfig::default();
        let plan = IdentPlan::new(&m, &cfg).unwrap();
        assert!(plan.duration_s() > 60.0 && plan.duration_s() < 1200.0, "{}", plan.duration_s());
        let w = plan.windows();
        // every joint × pose × speed × direction has one window
        assert_eq!(w.len(), 3 * cfg.pose_fractions.len() * cfg.speeds_m_s.len() * 2);
        let mut t = 0.0;
        let mut last = plan.reference(0.0).position;
        while t < plan.duration_s() {
            let r = plan.reference(t);
            // continuous, never faster than the fastest sweep or reposition speed
            for i in 0..4 {
                assert!((r.position[i] - last[i]).abs() <= 0.08 * 0.01 + 1e-9, "jump at {t}");
            }
            if let Some(j) = r.window {
                let moving: Vec<usize> = (0..4).filter(|&i| r.velocity[i] != 0.0).collect();
                assert_eq!(moving, vec![j.actuator()]);
                assert!(cfg.speeds_m_s.iter().any(|v| (r.velocity[j.actuator()].abs() - v).abs() < 1e-12));
            }
            let q = m.joints_from_actuators(&r.position).expect("assembles");
            assert!(m.limits.contains(&q, 1e-6), "{q:?} at {t}");
            last = r.position;
            t += 0.01;
        }
        let c = plan.command(w[0].t0_s + 0.01);
        assert_eq!(c.mode, [CylinderMode::Position as u32; 4]);
    }

    #[test]
    fn reference_velocity_is_the_derivative_of_position() {
        let m = Machine::jd47();
        let plan = IdentPlan::new(&m, &IdentPlanConfig::default()).unwrap();
        let h = 1e-5;
        let mut t = 0.013;
        while t < plan.duration_s() {
            let (a, b, r) = (plan.reference(t - h), plan.reference(t + h), plan.reference(t));
            for i in 0..4 {
                let fd = (b.position[i] - a.position[i]) / (2.0 * h);
                assert!((fd - r.velocity[i]).abs() < 1e-3, "t {t} i {i}: {fd} vs {}", r.velocity[i]);
            }
            t += 0.37;
        }
    }

    #[test]
    fn segmentation_finds_the_plan_windows_in_its_own_trajectory() {
        let m = Machine::jd47();
        let cfg = IdentPlanConfig { speeds_m_s: vec![0.03, 0.07], pose_fractions: vec![0.5], ..Default::default() };
        let plan = IdentPlan::new(&m, &cfg).unwrap();
        let ticks: Vec<IdentTick> = (0..(plan.duration_s() * 1000.0) as usize)
            .map(|k| {
                let t = k as f64 * 1e-3;
                IdentTick {
                    time_s: t,
                    position: plan.reference(t).position,
                    cap_pressure_pa: [5e6; 4],
                    rod_pressure_pa: [1e6; 4],
                }
            })
            .collect();
        let found = segment_windows(&ticks, &SegmentConfig::default());
        let truth = plan.windows();
        assert_eq!(found.len(), truth.len(), "{found:?}");
        for (f, t) in found.iter().zip(&truth) {
            assert_eq!(f.joint, t.joint);
            assert!((f.speed_m_s - t.speed_m_s).abs() < 1e-3 * t.speed_m_s.abs().max(1.0));
            // found windows lie within the true constant-speed stretch (± ramp + trim)
            assert!(f.t0_s >= t.t0_s - 0.5 && f.t1_s <= t.t1_s + 0.5, "{f:?} vs {t:?}");
        }
        let samples = samples_from_windows(&m, &ticks, &found, &SegmentConfig::default());
        assert!(samples.len() > 100);
        for s in &samples {
            let a = s.joint.actuator();
            assert!((s.actuator_rates[a].abs() - 0.03).abs() < 2e-3 || (s.actuator_rates[a].abs() - 0.07).abs() < 2e-3);
        }
    }
}
