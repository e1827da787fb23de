//! Scripted task-space paths of the bucket wrist (proximal control point), played by the
//! scripted device backend ([`crate::device::ScriptedDevice::from_path`]).
//!
//! - **Elbow** (SPEC §4): wrist from (r, z) = (210, 60) cm down to (210, 20) cm, then in to
//!   (140, 20) cm, each leg 5 s.
//! - **Arc** (SPEC §4): a quarter circle of radius 40 cm about (170, 20) cm from (210, 20) to
//!   (170, 60) cm in 5 s.
//! - **Dig**: one scripted dig cycle (our definition, for demos and the soil model): from the
//!   Elbow's start, approach above the trench, penetrate 20 cm below the ground, drag towards the
//!   machine, curl, lift, swing to the pile, dump, swing back to the start. The tip depths are
//!   chosen for the default ground (tip z = −0.356 m, soil `ground.surface_z_m`), a4 = 0.47 m.
//!
//! Every leg is minimum jerk s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (in angle for the arc), so the velocity is
//! zero at every waypoint. The Elbow and Arc keep θ = 0 and φ = [`PATH_PHI_RAD`] (feasible
//! along both paths for the JD 47). Every path begins with `lead_in_s` at rest at its start
//! (the planner synchronises bumplessly to it) and ends at rest; the dig path can repeat.
//! Fixed storage: evaluating a path never allocates.

use std::f64::consts::FRAC_PI_2;

/// Absolute bucket angle held along the Elbow and Arc (rad), as in `henre-closed-loop`.
pub const PATH_PHI_RAD: f64 = 1.2;

/// Most legs a path holds.
pub const MAX_LEGS: usize = 16;

/// Minimum-jerk profile: s and ds/dτ for τ ∈ [0, 1] (clamped).
#[inline]
pub fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    (t2 * t * (10.0 - 15.0 * t + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * t + t2))
}

/// One leg of a path, in task space `[θ, r, z, φ]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Leg {
    /// Minimum-jerk straight line (every coordinate) from `from` to `to`.
    Line { from: [f64; 4], to: [f64; 4], duration_s: f64 },
    /// Minimum-jerk (in angle) arc in the r–z plane about `centre` from angle `a0` to `a1`
    /// (rad, from +r towards +z); θ and φ held.
    Arc { centre: [f64; 2], radius_m: f64, a0: f64, a1: f64, theta_rad: f64, phi_rad: f64, duration_s: f64 },
}

impl Leg {
    pub fn duration_s(&self) -> f64 {
        match *self {
            Leg::Line { duration_s, .. } | Leg::Arc { duration_s, .. } => duration_s,
        }
    }

    /// Pose and velocity `[θ̇, ṙ, ż, φ̇]` at `t` into the leg (clamped to it).
    pub fn at(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        match *self {
            Leg::Line { from, to, duration_s } => {
                let (s, ds) = min_jerk(t / duration_s);
                let rate = if t > 0.0 && t < duration_s { ds / duration_s } else { 0.0 };
                (
                    core::array::from_fn(|i| from[i] + s * (to[i] - from[i])),
                    core::array::from_fn(|i| rate * (to[i] - from[i])),
                )
            }
            Leg::Arc { centre, radius_m, a0, a1, theta_rad, phi_rad, duration_s } => {
                let (s, ds) = min_jerk(t / duration_s);
                let a = a0 + s * (a1 - a0);
                let rate = if t > 0.0 && t < duration_s { ds / duration_s * (a1 - a0) } else { 0.0 };
                let (sa, ca) = a.sin_cos();
                (
                    [theta_rad, centre[0] + radius_m * ca, centre[1] + radius_m * sa, phi_rad],
                    [0.0, -radius_m * sa * rate, radius_m * ca * rate, 0.0],
                )
            }
        }
    }

    fn start(&self) -> [f64; 4] {
        self.at(0.0).0
    }
}

/// Which scripted path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathName {
    Elbow,
    Arc,
    Dig,
}

impl PathName {
    /// From the CLI spelling `elbow | arc | dig`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "elbow" => Some(Self::Elbow),
            "arc" => Some(Self::Arc),
            "dig" => Some(Self::Dig),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Elbow => "elbow",
            Self::Arc => "arc",
            Self::Dig => "dig",
        }
    }
}

/// A scripted path of the wrist: lead-in at rest, the legs, optionally repeated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScriptedPath {
    name: PathName,
    legs: [Option<Leg>; MAX_LEGS],
    starts: [f64; MAX_LEGS],
    legs_s: f64,
    lead_in_s: f64,
    repeats: u32,
}

/// Wrist of a tip pose (a4 = 0.47 m along the bucket angle φ).
fn wrist(theta: f64, tip_r: f64, tip_z: f64, phi: f64) -> [f64; 4] {
    const A4_M: f64 = 0.47;
    let (s, c) = phi.sin_cos();
    [theta, tip_r + A4_M * c, tip_z + A4_M * s, phi]
}

impl ScriptedPath {
    /// A path of `legs` (at most [`MAX_LEGS`]; more are ignored).
    pub fn new(name: PathName, legs: &[Leg], lead_in_s: f64, repeats: u32) -> Self {
        let mut l = [None; MAX_LEGS];
        let mut starts = [0.0; MAX_LEGS];
        let mut t = 0.0;
        for (i, leg) in legs.iter().take(MAX_LEGS).enumerate() {
            l[i] = Some(*leg);
            starts[i] = t;
            t += leg.duration_s();
        }
        Self { name, legs: l, starts, legs_s: t, lead_in_s: lead_in_s.max(0.0), repeats: repeats.max(1) }
    }

    /// SPEC §4 Elbow after `lead_in_s` at its start.
    pub fn elbow(lead_in_s: f64) -> Self {
        let (a, b, c) =
            ([0.0, 2.10, 0.60, PATH_PHI_RAD], [0.0, 2.10, 0.20, PATH_PHI_RAD], [0.0, 1.40, 0.20, PATH_PHI_RAD]);
        let legs = [Leg::Line { from: a, to: b, duration_s: 5.0 }, Leg::Line { from: b, to: c, duration_s: 5.0 }];
        Self::new(PathName::Elbow, &legs, lead_in_s, 1)
    }

    /// SPEC §4 Arc after `lead_in_s` at its start.
    pub fn arc(lead_in_s: f64) -> Self {
        let legs = [Leg::Arc {
            centre: [1.70, 0.20],
            radius_m: 0.40,
            a0: 0.0,
            a1: FRAC_PI_2,
            theta_rad: 0.0,
            phi_rad: PATH_PHI_RAD,
            duration_s: 5.0,
        }];
        Self::new(PathName::Arc, &legs, lead_in_s, 1)
    }

    /// The scripted dig cycle (module docs), `cycles` times, after `lead_in_s`. Tip waypoints:
    /// approach (2.55, −0.25) → penetrate to (2.50, −0.556) → drag to (1.90, −0.556) → curl
    /// to φ = 0.6 → lift 0.6 m → swing to θ = 1.2 rad → dump (φ = 2.6) → back to the start.
    pub fn dig(lead_in_s: f64, cycles: u32) -> Self {
        let start = [0.0, 2.10, 0.60, PATH_PHI_RAD];
        let (phi_dig, phi_carry, phi_dump, pile) = (2.0, 0.6, 2.6, 1.2);
        let approach = wrist(0.0, 2.55, -0.25, phi_dig);
        let bottom = wrist(0.0, 2.50, -0.556, phi_dig);
        let dragged = wrist(0.0, 1.90, -0.556, phi_dig);
        let curled = wrist(0.0, 1.85, -0.50, phi_carry);
        let lifted = [0.0, curled[1], curled[2] + 0.6, phi_carry];
        let swung = [pile, lifted[1], lifted[2], phi_carry];
        let dumped = [pile, lifted[1], lifted[2], phi_dump];
        let legs = [
            Leg::Line { from: start, to: approach, duration_s: 3.0 },
            Leg::Line { from: approach, to: bottom, duration_s: 2.0 },
            Leg::Line { from: bottom, to: dragged, duration_s: 4.0 },
            Leg::Line { from: dragged, to: curled, duration_s: 2.0 },
            Leg::Line { from: curled, to: lifted, duration_s: 2.0 },
            Leg::Line { from: lifted, to: swung, duration_s: 3.0 },
            Leg::Line { from: swung, to: dumped, duration_s: 1.5 },
            Leg::Line { from: dumped, to: [0.0, start[1], start[2], start[3]], duration_s: 4.0 },
        ];
        Self::new(PathName::Dig, &legs, lead_in_s, cycles)
    }

    /// A path by name.
    pub fn named(name: PathName, lead_in_s: f64, cycles: u32) -> Self {
        match name {
            PathName::Elbow => Self::elbow(lead_in_s),
            PathName::Arc => Self::arc(lead_in_s),
            PathName::Dig => Self::dig(lead_in_s, cycles),
        }
    }

    pub fn name(&self) -> PathName {
        self.name
    }

    /// Lead-in + every repetition (s).
    pub fn duration_s(&self) -> f64 {
        self.lead_in_s + self.legs_s * self.repeats as f64
    }

    /// The start pose.
    pub fn start(&self) -> [f64; 4] {
        self.legs[0].map_or([0.0; 4], |l| l.start())
    }

    /// Pose `[θ, r, z, φ]` and velocity `[θ̇, ṙ, ż, φ̇]` at `t_s` (at rest before the lead-in
    /// ends and after the last repetition; non-finite `t_s` gives the start at rest).
    pub fn at(&self, t_s: f64) -> ([f64; 4], [f64; 4]) {
        let mut t = t_s - self.lead_in_s;
        if !t.is_finite() || t <= 0.0 || self.legs_s <= 0.0 {
            return (self.start(), [0.0; 4]);
        }
        let total = self.legs_s * self.repeats as f64;
        if t >= total {
            // the end of the last leg, at rest
            return (self.end(), [0.0; 4]);
        }
        t %= self.legs_s;
        let mut last = None;
        for (leg, &start) in self.legs.iter().zip(&self.starts) {
            let Some(leg) = leg else { break };
            if t < start + leg.duration_s() {
                return leg.at(t - start);
            }
            last = Some(leg);
        }
        (last.map_or(self.start(), |l| l.at(l.duration_s()).0), [0.0; 4])
    }

    fn end(&self) -> [f64; 4] {
        self.legs.iter().flatten().last().map_or([0.0; 4], |l| l.at(l.duration_s()).0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_machine::{ControlPoint, Machine, TaskPose, kinematics};

    #[test]
    fn elbow_and_arc_pass_the_spec_waypoints() {
        let e = ScriptedPath::elbow(1.0);
        assert_eq!(e.at(0.5), ([0.0, 2.10, 0.60, PATH_PHI_RAD], [0.0; 4]));
        let (p, v) = e.at(6.0);
        assert!((p[1] - 2.10).abs() < 1e-12 && (p[2] - 0.20).abs() < 1e-12 && v[2].abs() < 1e-12);
        let (p, _) = e.at(11.0);
        assert!((p[1] - 1.40).abs() < 1e-12 && (p[2] - 0.20).abs() < 1e-12);
        // half way down the first leg: min-jerk peak speed 1.875 · 0.4 m / 5 s
        let (p, v) = e.at(1.0 + 2.5);
        assert!((p[2] - 0.40).abs() < 1e-12 && (v[2] + 1.875 * 0.4 / 5.0).abs() < 1e-12);
        let a = ScriptedPath::arc(0.0);
        let (p, _) = a.at(2.5);
        let d = ((p[1] - 1.70).powi(2) + (p[2] - 0.20).powi(2)).sqrt();
        assert!((d - 0.40).abs() < 1e-12);
        let (p, v) = a.at(5.0);
        assert!((p[1] - 1.70).abs() < 1e-12 && (p[2] - 0.60).abs() < 1e-12 && v == [0.0; 4]);
        assert_eq!(a.at(f64::NAN).0, a.start());
    }

    #[test]
    fn velocity_is_the_derivative_of_the_pose() {
        for path in [ScriptedPath::elbow(0.5), ScriptedPath::arc(0.5), ScriptedPath::dig(0.5, 2)] {
            let h = 1e-6;
            let mut t = 0.013;
            while t < path.duration_s() {
                let (_, v) = path.at(t);
                let (a, b) = (path.at(t - h).0, path.at(t + h).0);
                for i in 0..4 {
                    let fd = (b[i] - a[i]) / (2.0 * h);
                    assert!((fd - v[i]).abs() < 1e-4, "{:?} t={t} i={i}: {fd} vs {}", path.name(), v[i]);
                }
                t += 0.0731;
            }
        }
    }

    #[test]
    fn dig_cycle_is_reachable_goes_below_ground_and_returns() {
        let m = Machine::jd47();
        let dig = ScriptedPath::dig(0.0, 2);
        let mut deepest_tip = f64::INFINITY;
        let mut t = 0.0;
        while t <= dig.duration_s() {
            let (p, _) = dig.at(t);
            let pose = TaskPose { theta: p[0], r: p[1], z: p[2], phi: p[3] };
            let j = kinematics::inverse(&m.dh, &pose, ControlPoint::Proximal)
                .unwrap_or_else(|e| panic!("dig path not reachable at t={t}: {p:?}: {e:?}"));
            assert!(m.limits.contains(&j, 1e-6), "dig path outside the joint limits at t={t}: {p:?} → {j:?}");
            let tip_z = p[2] - 0.47 * p[3].sin();
            deepest_tip = deepest_tip.min(tip_z);
            t += 0.05;
        }
        assert!(deepest_tip < -0.356 - 0.15, "the dig must cut into the ground: {deepest_tip}");
        // a cycle ends where the next begins
        let cycle = dig.duration_s() / 2.0;
        let (a, b) = (dig.at(cycle - 1e-9).0, dig.at(cycle + 1e-9).0);
        assert!((0..4).all(|i| (a[i] - b[i]).abs() < 1e-6), "{a:?} vs {b:?}");
    }
}
