//! Scripted task-space paths of the bucket wrist (proximal control point): the **one**
//! definition of the minimum-jerk legs and of the SPEC §4 paths' geometry, used by the scripted
//! device backend here ([`ScriptedPath`], [`crate::device::ScriptedDevice::from_path`]) and by
//! `henre-closed-loop`'s `TaskPath` (its scenarios, path time-scaling and the flow-limiter's
//! diagonal cycles).
//!
//! Why here: the paths are what an operator's hand does, in the task space a haptic command
//! carries (`[θ, r, z, φ]`); this crate is the one that sends them in the multi-process system,
//! and `henre-closed-loop` already depends on it, while `henre-machine` knows the backhoe (its
//! geometry, kinematics and limits), not what is asked of it.
//!
//! - **Elbow** (SPEC §4, [`spec::elbow`]): wrist from (r, z) = (210, 60) cm down to
//!   (210, 20) cm, then in to (140, 20) cm, each leg 5 s.
//! - **Arc** (SPEC §4, [`spec::arc`]): a quarter circle of radius 40 cm about (170, 20) cm from
//!   (210, 20) to (170, 60) cm in 5 s.
//! - **Dig**: one scripted dig cycle (our definition, for demos and the soil model): from the
//!   Elbow's start, approach above the trench, penetrate 20 cm below the ground, drag towards the
//!   machine, curl, lift, swing to the pile, dump, swing back to the start. The tip depths are
//!   chosen for the default ground (tip z = −0.356 m, soil `ground.surface_z_m`), a4 = 0.47 m.
//!
//! Every moving [`Leg`] is minimum jerk s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (in angle for the arc), so the
//! velocity is zero at every waypoint. The Elbow and Arc keep θ = 0 and φ = [`PATH_PHI_RAD`]
//! ([`plane_pose`]). A [`ScriptedPath`] begins with `lead_in_s` at rest at its start (the planner
//! synchronises bumplessly to it) and ends at rest; the dig path can repeat.
//! Fixed storage ([`Legs`], at most [`MAX_LEGS`]): evaluating a path never allocates.

/// Absolute bucket angle held along the Elbow and Arc paths (rad): 1.2 rad (68.8°) keeps θ4 at
/// least 60° inside its software limits along both paths (θ2, θ3 at least 5°) for the JD 47
/// machine file.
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

/// The task pose `[θ = 0, r, z, φ = PATH_PHI_RAD]` of a wrist at `rz` (m) in the plane of the
/// SPEC paths.
#[inline]
pub const fn plane_pose(rz: [f64; 2]) -> [f64; 4] {
    [0.0, rz[0], rz[1], PATH_PHI_RAD]
}

/// The SPEC §4 paths' geometry (wrist, m; θ = 0, φ = [`PATH_PHI_RAD`]).
pub mod spec {
    use std::f64::consts::FRAC_PI_2;

    use super::{Leg, PATH_PHI_RAD, plane_pose};

    /// Duration of each SPEC leg (s).
    pub const LEG_S: f64 = 5.0;
    /// Elbow waypoints (r, z): start, corner, end.
    pub const ELBOW_RZ_M: [[f64; 2]; 3] = [[2.10, 0.60], [2.10, 0.20], [1.40, 0.20]];
    /// Arc centre (r, z).
    pub const ARC_CENTRE_RZ_M: [f64; 2] = [1.70, 0.20];
    /// Arc radius.
    pub const ARC_RADIUS_M: f64 = 0.40;
    /// Arc end (r, z) as the SPEC gives it (the leg's own end, centre + radius, is 1 ulp higher
    /// in z: 0.20 + 0.40 = 0.6000000000000001 in binary floating point).
    pub const ARC_END_RZ_M: [f64; 2] = [1.70, 0.60];

    /// The Elbow's two legs, down in `down_s` and in in `in_s` (SPEC: [`LEG_S`] each).
    pub const fn elbow(down_s: f64, in_s: f64) -> [Leg; 2] {
        let [a, b, c] = ELBOW_RZ_M;
        [
            Leg::Line { from: plane_pose(a), to: plane_pose(b), duration_s: down_s },
            Leg::Line { from: plane_pose(b), to: plane_pose(c), duration_s: in_s },
        ]
    }

    /// The Arc's leg, from angle 0 (r = 210 cm) to π/2 (z = 60 cm) in `duration_s` (SPEC:
    /// [`LEG_S`]).
    pub const fn arc(duration_s: f64) -> Leg {
        Leg::Arc {
            centre: ARC_CENTRE_RZ_M,
            radius_m: ARC_RADIUS_M,
            a0: 0.0,
            a1: FRAC_PI_2,
            theta_rad: 0.0,
            phi_rad: PATH_PHI_RAD,
            duration_s,
        }
    }
}

/// One leg of a path, in task space `[θ, r, z, φ]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Leg {
    /// Minimum-jerk straight line (every coordinate) from `from` to `to`.
    Line { from: [f64; 4], to: [f64; 4], duration_s: f64 },
    /// Minimum-jerk (in angle) arc in the r–z plane about `centre` with `radius_m` from angle
    /// `a0` to `a1` (rad, from +r towards +z); θ and φ held.
    Arc { centre: [f64; 2], radius_m: f64, a0: f64, a1: f64, theta_rad: f64, phi_rad: f64, duration_s: f64 },
    /// Stand still at `at` for `duration_s`.
    Hold { at: [f64; 4], duration_s: f64 },
}

impl Leg {
    pub fn duration_s(&self) -> f64 {
        match *self {
            Leg::Line { duration_s, .. } | Leg::Arc { duration_s, .. } | Leg::Hold { duration_s, .. } => duration_s,
        }
    }

    /// Pose and velocity `[θ̇, ṙ, ż, φ̇]` at `t` into the leg (clamped to it: at rest at its ends
    /// and outside it).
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
            Leg::Hold { at, .. } => (at, [0.0; 4]),
        }
    }

    /// The same leg with θ and φ held at `theta_rad`, `phi_rad` (a leg of the r–z plane).
    pub fn in_plane(self, theta_rad: f64, phi_rad: f64) -> Self {
        let put = |mut p: [f64; 4]| {
            p[0] = theta_rad;
            p[3] = phi_rad;
            p
        };
        match self {
            Leg::Line { from, to, duration_s } => Leg::Line { from: put(from), to: put(to), duration_s },
            Leg::Arc { centre, radius_m, a0, a1, duration_s, .. } => {
                Leg::Arc { centre, radius_m, a0, a1, theta_rad, phi_rad, duration_s }
            }
            Leg::Hold { at, duration_s } => Leg::Hold { at: put(at), duration_s },
        }
    }

    fn start(&self) -> [f64; 4] {
        self.at(0.0).0
    }

    fn end(&self) -> [f64; 4] {
        self.at(self.duration_s()).0
    }
}

/// Legs played one after the other, in fixed storage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Legs {
    legs: [Option<Leg>; MAX_LEGS],
    starts: [f64; MAX_LEGS],
    duration_s: f64,
}

impl Legs {
    /// At most [`MAX_LEGS`] legs; more are ignored.
    pub fn new(legs: &[Leg]) -> Self {
        let mut l = [None; MAX_LEGS];
        let mut starts = [0.0; MAX_LEGS];
        let mut t = 0.0;
        for (i, leg) in legs.iter().take(MAX_LEGS).enumerate() {
            l[i] = Some(*leg);
            starts[i] = t;
            t += leg.duration_s();
        }
        Self { legs: l, starts, duration_s: t }
    }

    /// The legs with θ and φ held at `theta_rad`, `phi_rad` ([`Leg::in_plane`]).
    pub fn in_plane(mut self, theta_rad: f64, phi_rad: f64) -> Self {
        for leg in self.legs.iter_mut().flatten() {
            *leg = leg.in_plane(theta_rad, phi_rad);
        }
        self
    }

    /// Sum of the legs' durations (s).
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The legs in order.
    pub fn iter(&self) -> impl Iterator<Item = &Leg> {
        self.legs.iter().flatten()
    }

    /// The first leg's start (zeros without legs).
    pub fn start(&self) -> [f64; 4] {
        self.legs[0].map_or([0.0; 4], |l| l.start())
    }

    /// The last leg's end (zeros without legs).
    pub fn end(&self) -> [f64; 4] {
        self.iter().last().map_or([0.0; 4], |l| l.end())
    }

    /// Pose and velocity at `t` from the first leg's start: the first leg at its start before
    /// it, the end at rest from the end on (and for a NaN `t`).
    pub fn at(&self, t: f64) -> ([f64; 4], [f64; 4]) {
        for (leg, &start) in self.legs.iter().zip(&self.starts) {
            let Some(leg) = leg else { break };
            if t < start + leg.duration_s() {
                return leg.at((t - start).max(0.0));
            }
        }
        (self.end(), [0.0; 4])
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
    legs: Legs,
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
        Self { name, legs: Legs::new(legs), lead_in_s: lead_in_s.max(0.0), repeats: repeats.max(1) }
    }

    /// SPEC §4 Elbow after `lead_in_s` at its start.
    pub fn elbow(lead_in_s: f64) -> Self {
        Self::new(PathName::Elbow, &spec::elbow(spec::LEG_S, spec::LEG_S), lead_in_s, 1)
    }

    /// SPEC §4 Arc after `lead_in_s` at its start.
    pub fn arc(lead_in_s: f64) -> Self {
        Self::new(PathName::Arc, &[spec::arc(spec::LEG_S)], lead_in_s, 1)
    }

    /// The scripted dig cycle (module docs), `cycles` times, after `lead_in_s`. Tip waypoints:
    /// approach (2.55, −0.25) → penetrate to (2.50, −0.556) → drag to (1.90, −0.556) → curl
    /// to φ = 0.6 → lift 0.6 m → swing to θ = 1.2 rad → dump (φ = 2.6) → back to the start
    /// (the Elbow's start).
    pub fn dig(lead_in_s: f64, cycles: u32) -> Self {
        let start = plane_pose(spec::ELBOW_RZ_M[0]);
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
            Leg::Line { from: dumped, to: start, duration_s: 4.0 },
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
        self.lead_in_s + self.legs.duration_s() * self.repeats as f64
    }

    /// The start pose.
    pub fn start(&self) -> [f64; 4] {
        self.legs.start()
    }

    /// Pose `[θ, r, z, φ]` and velocity `[θ̇, ṙ, ż, φ̇]` at `t_s` (at rest before the lead-in
    /// ends and after the last repetition; non-finite `t_s` gives the start at rest).
    pub fn at(&self, t_s: f64) -> ([f64; 4], [f64; 4]) {
        let t = t_s - self.lead_in_s;
        let cycle_s = self.legs.duration_s();
        if !t.is_finite() || t <= 0.0 || cycle_s <= 0.0 {
            return (self.start(), [0.0; 4]);
        }
        if t >= cycle_s * self.repeats as f64 {
            return (self.legs.end(), [0.0; 4]);
        }
        self.legs.at(t % cycle_s)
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

    #[test]
    fn spec_geometry_matches_section_4() {
        // Elbow: (210, 60) → (210, 20) → (140, 20) cm, 5 s legs, θ = 0, φ = PATH_PHI_RAD
        let [down, inn] = spec::elbow(spec::LEG_S, spec::LEG_S);
        assert_eq!(down.start(), [0.0, 2.10, 0.60, PATH_PHI_RAD]);
        assert_eq!(down.end(), [0.0, 2.10, 0.20, PATH_PHI_RAD]);
        assert_eq!(inn.start(), down.end());
        let e = inn.end();
        assert!((e[1] - 1.40).abs() < 1e-15 && e[2] == 0.20 && e[0] == 0.0 && e[3] == PATH_PHI_RAD);
        assert_eq!((down.duration_s(), inn.duration_s()), (5.0, 5.0));
        // Arc: r 40 cm about (170, 20) from (210, 20) to (170, 60) cm in 5 s
        let a = spec::arc(spec::LEG_S);
        assert_eq!(a.start(), [0.0, 2.10, 0.20, PATH_PHI_RAD]);
        let e = a.end();
        assert!((e[1] - spec::ARC_END_RZ_M[0]).abs() < 1e-15 && (e[2] - spec::ARC_END_RZ_M[1]).abs() < 1e-15);
        assert_eq!(a.duration_s(), 5.0);
        for k in 0..=20 {
            let (p, _) = a.at(0.25 * k as f64);
            assert!(((p[1] - 1.70).hypot(p[2] - 0.20) - 0.40).abs() < 1e-12, "on the circle");
            assert_eq!((p[0], p[3]), (0.0, PATH_PHI_RAD));
        }
    }

    #[test]
    fn legs_clamp_to_their_ends_and_hold() {
        let [down, inn] = spec::elbow(2.0, 3.0);
        let hold = Leg::Hold { at: plane_pose([1.40, 0.20]), duration_s: 1.0 };
        let legs = Legs::new(&[down, inn, hold]);
        assert_eq!(legs.duration_s(), 6.0);
        assert_eq!(legs.iter().count(), 3);
        // before the start: the first leg at its start, at rest
        let (p, v) = legs.at(-1.0);
        assert_eq!(p, down.start());
        assert!(v.iter().all(|&x| x == 0.0));
        // inside the second leg: that leg, 1 s in
        assert_eq!(legs.at(3.0), inn.at(1.0));
        // holding, after the end and for NaN: the hold pose at rest
        for t in [5.5, 6.0, 100.0, f64::NAN] {
            assert_eq!(legs.at(t), (plane_pose([1.40, 0.20]), [0.0; 4]), "t = {t}");
        }
        // moving legs are at rest at their ends and outside them
        for leg in [down, spec::arc(5.0)] {
            for t in [-1.0, 0.0, leg.duration_s(), leg.duration_s() + 1.0] {
                assert!(leg.at(t).1.iter().all(|&x| x == 0.0), "{leg:?} at {t}");
            }
        }
        // empty: zeros
        assert_eq!(Legs::new(&[]).at(1.0), ([0.0; 4], [0.0; 4]));
        // more than MAX_LEGS: the rest ignored
        assert_eq!(Legs::new(&[hold; MAX_LEGS + 3]).duration_s(), MAX_LEGS as f64);
    }

    #[test]
    fn in_plane_sets_theta_and_phi_only() {
        let line = Leg::Line { from: [0.3, 1.0, 2.0, 0.4], to: [0.5, 3.0, 4.0, 0.6], duration_s: 2.0 };
        let arc = spec::arc(5.0);
        let hold = Leg::Hold { at: [0.1, 1.0, 2.0, 0.2], duration_s: 1.0 };
        for leg in [line, arc, hold] {
            let flat = leg.in_plane(-0.2, 0.9);
            assert_eq!(flat.duration_s(), leg.duration_s());
            for k in 0..=10 {
                let t = 0.2 * k as f64;
                let ((p, v), (q, w)) = (leg.at(t), flat.at(t));
                assert_eq!((q[0], q[3], w[0], w[3]), (-0.2, 0.9, 0.0, 0.0));
                assert_eq!((q[1], q[2], w[1], w[2]), (p[1], p[2], v[1], v[2]));
            }
        }
        let legs = Legs::new(&[line, hold]).in_plane(-0.2, 0.9);
        assert!(legs.iter().all(|l| l.start()[0] == -0.2 && l.end()[3] == 0.9));
    }
}
