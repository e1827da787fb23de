//! Constrained inverse kinematics and the constrained velocity mapping (thesis §3.2.4,
//! Fig. 3.4–3.8, Eq. 3.47–3.65; SPEC §2).
//!
//! 1. **Closed form** ([`crate::Machine::constrained_inverse`]): the wrist P03 is confined to the
//!    workspace R00 of the r–z plane bounded by four circular arcs (θ2 = θ2min/max: circles of
//!    radius a3 about the elbow O2∓; θ3 = θ3min/max: circles about the boom pin O1) and by the
//!    line r = r_min (Fig. 3.5). A commanded wrist outside is mapped to the nearest point of
//!    that set; which arc, corner or line it lands on is the region R_ij of Fig. 3.4 (i = boom,
//!    j = stick: `+` max limit, `-` min limit, `0` free; a trailing `r` when r_min is active).
//!    The nearest point is found exactly: it is the commanded point itself, a foot of the
//!    perpendicular on one of the arcs or the line, or a vertex — a fixed, small candidate set.
//!    The bucket angle follows with θ4 clamped to its limits (position priority). For distal
//!    control the wrist target is P04 + a4 (cos φ, sin φ) and r_min applies to the tip.
//! 2. **Weighted optimisation** ([`GradientIk`]): minimise
//!    L = ½ W_r Δr² + ½ W_z Δz² + ½ W_φ Δφ² (Eq. 3.47) over Ξ = (θ2, θ3, θ4) by projected
//!    descent (Eq. 3.48–3.61) with the joint limits as box constraints and the r_min constraint
//!    linearised through ∂r/∂Ξ (Eq. 3.62–3.65), a fixed iteration budget per call, warm-started
//!    from the better (lower L) of the closed-form solution and the previous call's result.
//!    Each iteration scales the gradient by the Gauss–Newton metric JᵀWJ and solves that
//!    quadratic model over the box and the linearised r_min half-space exactly (a 3-variable
//!    active-set QP whose multipliers play the role of the thesis' Λ), then backtracks on L
//!    along the projected path, falling back to the plain steepest-descent direction of
//!    Eq. 3.48; points that fall inside r_min are pushed back along ∂Ξ/∂r (Eq. 3.64). The plain
//!    steepest descent of Eq. 3.48 alone needs thousands of iterations when W_φ ≪ W_r; the
//!    metric keeps it a descent method on the same L with the same constraints, so every
//!    accepted step lowers L and the answer is never worse than the warm start.
//! 3. **Constrained velocity** ([`crate::Machine::constrained_joint_velocity`], Fig. 3.6–3.7):
//!    with a joint at its limit (and the command pushing further) the joint's rate is fixed to
//!    zero and the task velocity is mapped by weighted least squares on the remaining joints,
//!    which removes the component normal to the active constraint surface (θ3 at its limit:
//!    ω2 = v_∥/d). With r at r_min an inward ṙ is removed.
//!
//! Active constraints are reported as [`constraint_bits`], the same values as
//! `henre_shared_types::constraint_bits`.

use std::f64::consts::PI;

use crate::error::IkError;
use crate::kinematics::{ControlPoint, DhParameters, TaskPose, Terms, boom_stick_for_wrist, wrap_angle, wrist_target};
use crate::machine::Machine;

/// Bits of the active-constraint set. These mirror `henre_shared_types::constraint_bits`
/// (this crate does not depend on shared-types, which pulls in iceoryx2).
pub mod constraint_bits {
    pub const BOOM_MIN: u32 = 1 << 0;
    pub const BOOM_MAX: u32 = 1 << 1;
    pub const STICK_MIN: u32 = 1 << 2;
    pub const STICK_MAX: u32 = 1 << 3;
    pub const BUCKET_MIN: u32 = 1 << 4;
    pub const BUCKET_MAX: u32 = 1 << 5;
    pub const R_MIN: u32 = 1 << 6;
    pub const SWING_MIN: u32 = 1 << 7;
    pub const SWING_MAX: u32 = 1 << 8;

    /// Joint limit bits by joint index `[swing, boom, stick, bucket]`: (min, max).
    pub const JOINT: [(u32, u32); 4] =
        [(SWING_MIN, SWING_MAX), (BOOM_MIN, BOOM_MAX), (STICK_MIN, STICK_MAX), (BUCKET_MIN, BUCKET_MAX)];

    /// Names of the set bits, in bit order.
    pub fn names(bits: u32) -> impl Iterator<Item = &'static str> {
        const ALL: [(u32, &str); 9] = [
            (BOOM_MIN, "BOOM_MIN"),
            (BOOM_MAX, "BOOM_MAX"),
            (STICK_MIN, "STICK_MIN"),
            (STICK_MAX, "STICK_MAX"),
            (BUCKET_MIN, "BUCKET_MIN"),
            (BUCKET_MAX, "BUCKET_MAX"),
            (R_MIN, "R_MIN"),
            (SWING_MIN, "SWING_MIN"),
            (SWING_MAX, "SWING_MAX"),
        ];
        ALL.into_iter().filter(move |(b, _)| bits & b != 0).map(|(_, n)| n)
    }
}

use constraint_bits as cb;

/// State of one joint limit in a region label.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum LimitState {
    #[default]
    Free,
    Min,
    Max,
}

/// Region of Fig. 3.4/3.5 the commanded wrist fell in: boom and stick limit states, and
/// whether r_min is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Region {
    pub boom: LimitState,
    pub stick: LimitState,
    pub r_min: bool,
}

impl Region {
    /// "R00", "R+0", "R0-", "R+-", … and with r_min active "R00r", "R0-r", ….
    pub fn name(&self) -> &'static str {
        const NAMES: [[[&str; 2]; 3]; 3] = [
            [["R00", "R00r"], ["R0-", "R0-r"], ["R0+", "R0+r"]],
            [["R-0", "R-0r"], ["R--", "R--r"], ["R-+", "R-+r"]],
            [["R+0", "R+0r"], ["R+-", "R+-r"], ["R++", "R++r"]],
        ];
        let i = |s: LimitState| match s {
            LimitState::Free => 0,
            LimitState::Min => 1,
            LimitState::Max => 2,
        };
        NAMES[i(self.boom)][i(self.stick)][usize::from(self.r_min)]
    }

    fn from_bits(bits: u32) -> Self {
        let st = |min: u32, max: u32| {
            if bits & min != 0 {
                LimitState::Min
            } else if bits & max != 0 {
                LimitState::Max
            } else {
                LimitState::Free
            }
        };
        Region {
            boom: st(cb::BOOM_MIN, cb::BOOM_MAX),
            stick: st(cb::STICK_MIN, cb::STICK_MAX),
            r_min: bits & cb::R_MIN != 0,
        }
    }

    fn bits(&self) -> u32 {
        let b = match self.boom {
            LimitState::Free => 0,
            LimitState::Min => cb::BOOM_MIN,
            LimitState::Max => cb::BOOM_MAX,
        };
        let s = match self.stick {
            LimitState::Free => 0,
            LimitState::Min => cb::STICK_MIN,
            LimitState::Max => cb::STICK_MAX,
        };
        b | s | if self.r_min { cb::R_MIN } else { 0 }
    }
}

/// A constrained inverse-kinematics answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// `[θ1, θ2, θ3, θ4]` within the software limits (rad).
    pub joints: [f64; 4],
    /// The pose those joints reach (of the requested control point).
    pub pose: TaskPose,
    /// [`constraint_bits`] that limited the answer.
    pub active: u32,
    /// Region of Fig. 3.4/3.5.
    pub region: Region,
    /// L of Eq. 3.47 at the answer (closed form: with the weights of [`GradientIkConfig::default`]).
    pub cost: f64,
    /// Descent iterations used (0 for the closed form).
    pub iterations: u32,
}

/// Geometry of the r–z workspace R00 derived from the DH lengths and the limits.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct WorkspaceGeometry {
    a1: f64,
    a2: f64,
    a3: f64,
    t2: [f64; 2],
    t3: [f64; 2],
    /// wrist distance from O1 at θ3 = θ3min, θ3max
    d: [f64; 2],
    /// angle of O1→P03 relative to the boom at θ3min, θ3max (= −θ312)
    delta: [f64; 2],
    /// elbow O2 at θ2min, θ2max
    o2: [[f64; 2]; 2],
    /// P03 at (θ2 i, θ3 j)
    corner: [[[f64; 2]; 2]; 2],
    max_r: f64,
}

#[derive(Clone, Copy, Debug)]
struct Candidate {
    t2: f64,
    t3: f64,
    region: Region,
    dist2: f64,
}

#[inline]
fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (x, y) = (a[0] - b[0], a[1] - b[1]);
    x * x + y * y
}

const ON_RANGE: f64 = 1e-12;

impl WorkspaceGeometry {
    pub(crate) fn new(dh: &DhParameters, lim: &crate::machine::JointLimits) -> Self {
        let (a1, a2, a3) = (dh.a1_m, dh.a2_m, dh.a3_m);
        let t2 = [lim.min[1], lim.max[1]];
        let t3 = [lim.min[2], lim.max[2]];
        let mut w = WorkspaceGeometry { a1, a2, a3, t2, t3, ..Default::default() };
        for j in 0..2 {
            let (s, c) = t3[j].sin_cos();
            w.d[j] = (a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * c).sqrt();
            w.delta[j] = (a3 * s).atan2(a2 + a3 * c);
        }
        for i in 0..2 {
            let (s, c) = t2[i].sin_cos();
            w.o2[i] = [a1 + a2 * c, a2 * s];
            for j in 0..2 {
                w.corner[i][j] = w.point(t2[i], t3[j]);
            }
        }
        // largest r of the wrist: the θ3max arc at θ2 = −δ if that is inside the boom range
        let mut max_r = f64::NEG_INFINITY;
        for i in 0..2 {
            for j in 0..2 {
                max_r = max_r.max(w.corner[i][j][0]);
            }
        }
        let t2_star = -w.delta[1];
        if t2_star >= t2[0] && t2_star <= t2[1] {
            max_r = max_r.max(a1 + w.d[1]);
        }
        for i in 0..2 {
            // the θ2 arcs: largest r at θ3 = −θ2
            let t3_star = -t2[i];
            if t3_star >= t3[0] && t3_star <= t3[1] {
                max_r = max_r.max(w.o2[i][0] + a3);
            }
        }
        w.max_r = max_r;
        w
    }

    pub(crate) fn max_radius_m(&self) -> f64 {
        self.max_r
    }

    #[inline]
    fn point(&self, t2: f64, t3: f64) -> [f64; 2] {
        let (s2, c2) = t2.sin_cos();
        let (s23, c23) = (t2 + t3).sin_cos();
        [self.a1 + self.a2 * c2 + self.a3 * c23, self.a2 * s2 + self.a3 * s23]
    }

    #[inline]
    fn in2(&self, t2: f64) -> bool {
        t2 >= self.t2[0] - ON_RANGE && t2 <= self.t2[1] + ON_RANGE
    }
    #[inline]
    fn in3(&self, t3: f64) -> bool {
        t3 >= self.t3[0] - ON_RANGE && t3 <= self.t3[1] + ON_RANGE
    }

    /// (θ2, θ3) if the wrist point is inside R00.
    #[inline]
    fn inside(&self, dh: &DhParameters, p: [f64; 2]) -> Option<(f64, f64)> {
        let (t2, t3) = boom_stick_for_wrist(dh, p[0], p[1])?;
        (self.in2(t2) && self.in3(t3)).then_some((t2, t3))
    }

    #[inline]
    fn consider(best: &mut Option<Candidate>, c: Candidate) {
        if best.is_none_or(|b| c.dist2 < b.dist2) {
            *best = Some(c);
        }
    }

    /// Nearest point of R00 ∩ {r ≥ r_w} (r_w = −∞: no radius constraint) to p.
    fn project(&self, dh: &DhParameters, p: [f64; 2], r_w: f64) -> Option<Candidate> {
        let free = Region::default();
        if p[0] >= r_w
            && let Some((t2, t3)) = self.inside(dh, p)
        {
            return Some(Candidate { t2, t3, region: free, dist2: 0.0 });
        }
        let ok_r = |q: [f64; 2]| q[0] >= r_w - 1e-12;
        let mut best: Option<Candidate> = None;
        let o1 = [self.a1, 0.0];
        let stick_state = [LimitState::Min, LimitState::Max];
        let boom_state = [LimitState::Min, LimitState::Max];
        // θ3 arcs: circles about O1
        let v = [p[0] - o1[0], p[1] - o1[1]];
        let n = v[0].hypot(v[1]);
        if n > 0.0 {
            let psi = v[1].atan2(v[0]);
            for j in 0..2 {
                for (sign, off) in [(1.0, 0.0), (-1.0, PI)] {
                    let q = [o1[0] + sign * self.d[j] * v[0] / n, o1[1] + sign * self.d[j] * v[1] / n];
                    let t2 = wrap_angle(psi + off - self.delta[j]);
                    if self.in2(t2) && ok_r(q) {
                        let region = Region { stick: stick_state[j], ..free };
                        Self::consider(&mut best, Candidate { t2, t3: self.t3[j], region, dist2: dist2(p, q) });
                    }
                }
            }
        }
        // θ2 arcs: circles about O2∓, radius a3
        for i in 0..2 {
            let c = self.o2[i];
            let v = [p[0] - c[0], p[1] - c[1]];
            let n = v[0].hypot(v[1]);
            if n == 0.0 {
                continue;
            }
            let psi = v[1].atan2(v[0]);
            for (sign, off) in [(1.0, 0.0), (-1.0, PI)] {
                let q = [c[0] + sign * self.a3 * v[0] / n, c[1] + sign * self.a3 * v[1] / n];
                let t3 = wrap_angle(psi + off - self.t2[i]);
                if self.in3(t3) && ok_r(q) {
                    let region = Region { boom: boom_state[i], ..free };
                    Self::consider(&mut best, Candidate { t2: self.t2[i], t3, region, dist2: dist2(p, q) });
                }
            }
        }
        // corners
        for i in 0..2 {
            for j in 0..2 {
                let q = self.corner[i][j];
                if ok_r(q) {
                    let region = Region { boom: boom_state[i], stick: stick_state[j], r_min: false };
                    Self::consider(&mut best, Candidate { t2: self.t2[i], t3: self.t3[j], region, dist2: dist2(p, q) });
                }
            }
        }
        if r_w.is_finite() {
            // the r_min line: foot of the perpendicular, and its intersections with the arcs
            let foot = [r_w, p[1]];
            if let Some((t2, t3)) = self.inside(dh, foot) {
                let region = Region { r_min: true, ..free };
                Self::consider(&mut best, Candidate { t2, t3, region, dist2: dist2(p, foot) });
            }
            for j in 0..2 {
                let h2 = self.d[j] * self.d[j] - (r_w - o1[0]) * (r_w - o1[0]);
                if h2 >= 0.0 {
                    for sz in [1.0, -1.0] {
                        let q = [r_w, sz * h2.sqrt()];
                        let t2 = wrap_angle(q[1].atan2(q[0] - o1[0]) - self.delta[j]);
                        if self.in2(t2) {
                            let region = Region { stick: stick_state[j], r_min: true, ..free };
                            Self::consider(&mut best, Candidate { t2, t3: self.t3[j], region, dist2: dist2(p, q) });
                        }
                    }
                }
            }
            for i in 0..2 {
                let c = self.o2[i];
                let h2 = self.a3 * self.a3 - (r_w - c[0]) * (r_w - c[0]);
                if h2 >= 0.0 {
                    for sz in [1.0, -1.0] {
                        let q = [r_w, c[1] + sz * h2.sqrt()];
                        let t3 = wrap_angle((q[1] - c[1]).atan2(q[0] - c[0]) - self.t2[i]);
                        if self.in3(t3) {
                            let region = Region { boom: boom_state[i], r_min: true, ..free };
                            Self::consider(&mut best, Candidate { t2: self.t2[i], t3, region, dist2: dist2(p, q) });
                        }
                    }
                }
            }
        }
        best
    }
}

/// Move `a` by multiples of 2π to the representative nearest the window [lo, hi], then clamp.
/// Returns the angle and −1/0/+1 for clamped at min / free / clamped at max.
#[inline]
fn into_window(a: f64, lo: f64, hi: f64) -> (f64, i8) {
    let mid = 0.5 * (lo + hi);
    let w = mid + wrap_angle(a - mid);
    if w < lo {
        (lo, -1)
    } else if w > hi {
        (hi, 1)
    } else {
        (w, 0)
    }
}

#[inline]
fn clamp_bits(joint: usize, state: i8) -> u32 {
    match state {
        -1 => cb::JOINT[joint].0,
        1 => cb::JOINT[joint].1,
        _ => 0,
    }
}

/// Weights of Eq. 3.47 and the budget of the descent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradientIkConfig {
    /// W_r (1/m²).
    pub w_r: f64,
    /// W_z (1/m²).
    pub w_z: f64,
    /// W_φ (1/rad²).
    pub w_phi: f64,
    /// Descent iterations per call (the fixed per-cycle budget).
    pub iterations: u32,
    /// Warm start from the better of the closed form and the previous result (true, the thesis
    /// scheme); false starts from the previous result only (or mid-range if there is none).
    pub warm_start_closed_form: bool,
}

impl Default for GradientIkConfig {
    /// W_r = W_z = 1 m⁻², W_φ = 0.01 rad⁻² (1° of bucket angle weighs like 1.7 mm), 8 iterations.
    fn default() -> Self {
        Self { w_r: 1.0, w_z: 1.0, w_phi: 0.01, iterations: 8, warm_start_closed_form: true }
    }
}

/// An invalid [`GradientIkConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("gradient IK config: `{field}` {reason}")]
pub struct GradientIkConfigError {
    pub field: &'static str,
    pub reason: String,
}

impl GradientIkConfig {
    pub fn validate(&self) -> Result<(), GradientIkConfigError> {
        for (field, v) in [("w_r", self.w_r), ("w_z", self.w_z), ("w_phi", self.w_phi)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GradientIkConfigError { field, reason: format!("must be a finite weight > 0, got {v}") });
            }
        }
        if self.iterations == 0 || self.iterations > 10_000 {
            return Err(GradientIkConfigError {
                field: "iterations",
                reason: format!("must be in [1, 10000], got {}", self.iterations),
            });
        }
        Ok(())
    }
}

/// Weighted projected-descent constrained IK (Eq. 3.47–3.65) with its warm-start memory. Step it
/// once per control cycle; it does not allocate.
#[derive(Clone, Debug)]
pub struct GradientIk {
    config: GradientIkConfig,
    previous: Option<[f64; 4]>,
}

/// Residual, Jacobian block and cost at Ξ.
#[derive(Clone, Copy, Debug)]
struct Eval {
    e: [f64; 3],
    j: [[f64; 3]; 3],
    r: f64,
    cost: f64,
}

impl GradientIk {
    pub fn new(config: GradientIkConfig) -> Result<Self, GradientIkConfigError> {
        config.validate()?;
        Ok(Self { config, previous: None })
    }

    pub fn config(&self) -> &GradientIkConfig {
        &self.config
    }

    /// Forget the previous solution (e.g. after a restart, so the next call starts from the
    /// closed form).
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// Seed the warm start (e.g. with the measured pose on start-up).
    pub fn set_previous(&mut self, joints: [f64; 4]) {
        self.previous = joints.iter().all(|v| v.is_finite()).then_some(joints);
    }

    fn eval(&self, dh: &DhParameters, target: &TaskPose, joints: &[f64; 4], a4: f64) -> Eval {
        let t = Terms::new(dh, joints, a4);
        let r = t.r(dh);
        let z = t.z();
        let e = [target.r - r, target.z - z, wrap_angle(target.phi + PI - joints[1] - joints[2] - joints[3])];
        let c = &self.config;
        let cost = 0.5 * (c.w_r * e[0] * e[0] + c.w_z * e[1] * e[1] + c.w_phi * e[2] * e[2]);
        let s24 = t.as2 + t.as3 + t.as4;
        let s34 = t.as3 + t.as4;
        let c24 = t.ac2 + t.ac3 + t.ac4;
        let c34 = t.ac3 + t.ac4;
        Eval { e, j: [[-s24, -s34, -t.as4], [c24, c34, t.ac4], [1.0, 1.0, 1.0]], r, cost }
    }

    /// Bring a box-feasible Ξ back onto r ≥ r_min by Newton steps along ∂Ξ/∂r (the linearised
    /// constraint of Eq. 3.62–3.65), keeping the box.
    fn restore_r_min(
        &self,
        machine: &Machine,
        target: &TaskPose,
        point: ControlPoint,
        mut q: [f64; 4],
    ) -> ([f64; 4], Eval) {
        let (lim, dh, a4) = (&machine.limits, &machine.dh, point.a4(&machine.dh));
        let mut ev = self.eval(dh, target, &q, a4);
        for k in 0..6 {
            if ev.r >= lim.r_min_m - 1e-13 {
                break;
            }
            let dr = lim.r_min_m - ev.r;
            // first along ∂Ξ/∂r at constant z and φ; where a bound blocks that, along the
            // gradient of r over the joints that can still move
            let col = if k < 2 { machine.jacobian(&q, point).joint_velocity(&[0.0, 1.0, 0.0, 0.0]) } else { None };
            let step = match col {
                Some(c) => [c[1] * dr, c[2] * dr, c[3] * dr],
                None => {
                    let mut gr = ev.j[0];
                    for i in 0..3 {
                        let x = q[i + 1];
                        if (x <= lim.min[i + 1] && gr[i] < 0.0) || (x >= lim.max[i + 1] && gr[i] > 0.0) {
                            gr[i] = 0.0;
                        }
                    }
                    let n2 = dot3(&gr, &gr);
                    if n2 <= 0.0 {
                        break;
                    }
                    [gr[0] * dr / n2, gr[1] * dr / n2, gr[2] * dr / n2]
                }
            };
            for i in 1..4 {
                q[i] = (q[i] + step[i - 1]).clamp(lim.min[i], lim.max[i]);
            }
            ev = self.eval(dh, target, &q, a4);
        }
        (q, ev)
    }

    /// Solve for one target: warm start, `iterations` projected descent steps, feasibility check.
    pub fn solve(&mut self, machine: &Machine, target: &TaskPose, point: ControlPoint) -> Result<IkSolution, IkError> {
        if let Some((field, value)) = target.first_non_finite() {
            return Err(IkError::NonFinite { field, value });
        }
        let closed = machine.constrained_inverse(target, point)?;
        let lim = &machine.limits;
        let a4 = point.a4(&machine.dh);
        let prev = self.previous.filter(|p| p.iter().all(|v| v.is_finite())).map(|p| {
            let mut q = lim.clamp(&p);
            q[0] = closed.joints[0];
            q
        });
        let start = if self.config.warm_start_closed_form {
            match prev {
                Some(p)
                    if self.eval(&machine.dh, target, &p, a4).cost
                        < self.eval(&machine.dh, target, &closed.joints, a4).cost =>
                {
                    p
                }
                _ => closed.joints,
            }
        } else {
            prev.unwrap_or_else(|| {
                let mut m = [0.0; 4];
                for i in 0..4 {
                    m[i] = 0.5 * (lim.min[i] + lim.max[i]);
                }
                m[0] = closed.joints[0];
                m
            })
        };
        let mut sol = self.descend(machine, target, point, start, closed.active & (cb::SWING_MIN | cb::SWING_MAX));
        // Infeasible answers are never returned: the closed form is feasible by construction.
        if !lim.contains(&sol.joints, 1e-12) || sol.pose.r < lim.r_min_m - 1e-9 {
            sol = closed;
        }
        self.previous = Some(sol.joints);
        Ok(sol)
    }

    /// `iterations` projected descent steps from `start` (θ1 is taken from `start`).
    pub fn descend(
        &self,
        machine: &Machine,
        target: &TaskPose,
        point: ControlPoint,
        start: [f64; 4],
        swing_bits: u32,
    ) -> IkSolution {
        let dh = &machine.dh;
        let lim = &machine.limits;
        let a4 = point.a4(dh);
        let w = [self.config.w_r, self.config.w_z, self.config.w_phi];
        let lo = [lim.min[1], lim.min[2], lim.min[3]];
        let hi = [lim.max[1], lim.max[2], lim.max[3]];
        let r_min = lim.r_min_m;
        let mut q = lim.clamp(&start);
        q[0] = start[0];
        let mut ev = self.eval(dh, target, &q, a4);
        let mut used = 0;
        for _ in 0..self.config.iterations {
            used += 1;
            // g = ∇L = −Jᵀ W e ; H = Jᵀ W J
            let mut g = [0.0; 3];
            let mut h = [[0.0; 3]; 3];
            for a in 0..3 {
                for k in 0..3 {
                    g[a] -= ev.j[k][a] * w[k] * ev.e[k];
                    for b in 0..3 {
                        h[a][b] += ev.j[k][a] * w[k] * ev.j[k][b];
                    }
                }
            }
            let tr = h[0][0] + h[1][1] + h[2][2];
            for (i, row) in h.iter_mut().enumerate() {
                row[i] += 1e-10 * tr + 1e-300;
            }
            // the Gauss–Newton step: the quadratic model of L minimised over the box and the
            // linearised r_min constraint r + (∂r/∂Ξ)·δ ≥ r_min (Eq. 3.51–3.65)
            let grad_r = [ev.j[0][0], ev.j[0][1], ev.j[0][2]];
            let box_lo = [lo[0] - q[1], lo[1] - q[2], lo[2] - q[3]];
            let box_hi = [hi[0] - q[1], hi[1] - q[2], hi[2] - q[3]];
            let Some(d) = qp_step(&h, &g, &box_lo, &box_hi, &grad_r, r_min - ev.r) else { break };
            let d_free = inv3(&h).map(|hi| {
                let x = mul3(&hi, &g);
                [-x[0], -x[1], -x[2]]
            });
            // backtracking on L (plus a penalty on r_min violation) along the projected path:
            // first the step on the face, then the free Gauss–Newton step, then steepest descent
            // (Eq. 3.48), so that a non-stationary point always makes progress
            let merit = |e: &Eval| e.cost + 1e6 * (r_min - 1e-12 - e.r).max(0.0);
            let m0 = merit(&ev);
            let scale = 1.0 / (tr + 1e-300);
            let steepest = [-g[0] * scale, -g[1] * scale, -g[2] * scale];
            let mut accepted = None;
            'search: for dir in [Some(d), d_free, Some(steepest)].into_iter().flatten() {
                let mut step = 1.0;
                for _ in 0..8 {
                    let mut trial = q;
                    for i in 0..3 {
                        trial[i + 1] = (q[i + 1] + step * dir[i]).clamp(lo[i], hi[i]);
                    }
                    let (trial, et) = self.restore_r_min(machine, target, point, trial);
                    if merit(&et) < m0 {
                        accepted = Some((trial, et));
                        break 'search;
                    }
                    step *= 0.5;
                }
            }
            let Some((trial, et)) = accepted else { break };
            let converged = (m0 - merit(&et)) <= 1e-15 * (1.0 + m0);
            q = trial;
            ev = et;
            if converged {
                break;
            }
        }
        let (q, ev) = self.restore_r_min(machine, target, point, q);
        let mut active = swing_bits;
        for i in 1..4 {
            if q[i] <= lim.min[i] + 1e-9 {
                active |= cb::JOINT[i].0;
            } else if q[i] >= lim.max[i] - 1e-9 {
                active |= cb::JOINT[i].1;
            }
        }
        if ev.r <= r_min + 1e-7 {
            active |= cb::R_MIN;
        }
        IkSolution {
            joints: q,
            pose: machine.forward(&q, point),
            active,
            region: Region::from_bits(active),
            cost: ev.cost,
            iterations: used,
        }
    }
}

#[inline]
fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn mul3(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [dot3(&m[0], v), dot3(&m[1], v), dot3(&m[2], v)]
}

#[inline]
fn inv3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c00 = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    let c01 = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    let c02 = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    let det = m[0][0] * c00 + m[0][1] * c01 + m[0][2] * c02;
    if !(det.abs() > 1e-300) || !det.is_finite() {
        return None;
    }
    let id = 1.0 / det;
    Some([
        [c00 * id, (m[0][2] * m[2][1] - m[0][1] * m[2][2]) * id, (m[0][1] * m[1][2] - m[0][2] * m[1][1]) * id],
        [c01 * id, (m[0][0] * m[2][2] - m[0][2] * m[2][0]) * id, (m[0][2] * m[1][0] - m[0][0] * m[1][2]) * id],
        [c02 * id, (m[0][1] * m[2][0] - m[0][0] * m[2][1]) * id, (m[0][0] * m[1][1] - m[0][1] * m[1][0]) * id],
    ])
}

/// min ½ δᵀHδ + gᵀδ subject to lo ≤ δ ≤ hi and aᵀδ ≥ c, by the primal active-set method
/// (Nocedal & Wright, Alg. 16.3) from the feasible δ = 0 (lo ≤ 0 ≤ hi, c ≤ 0 is assumed; a
/// positive c is treated as 0 — the caller restores r ≥ r_min). 3 variables, 7 constraints,
/// bounded work. H must be symmetric positive definite.
fn qp_step(h: &[[f64; 3]; 3], g: &[f64; 3], lo: &[f64; 3], hi: &[f64; 3], a: &[f64; 3], c: f64) -> Option<[f64; 3]> {
    let hinv = inv3(h)?;
    let c = c.min(0.0);
    // constraint k: row(k)·δ ≥ rhs(k); 0..3 lower bounds, 3..6 upper bounds, 6 r_min
    let row = |k: usize| -> [f64; 3] {
        let mut r = [0.0; 3];
        match k {
            0..=2 => r[k] = 1.0,
            3..=5 => r[k - 3] = -1.0,
            _ => r = *a,
        }
        r
    };
    let rhs = |k: usize| match k {
        0..=2 => lo[k].min(0.0),
        3..=5 => -hi[k - 3].max(0.0),
        _ => c,
    };
    let mut work = [usize::MAX; 3];
    let mut n = 0usize;
    for k in 0..7 {
        if n < 3 && rhs(k) > -1e-13 {
            work[n] = k;
            n += 1;
        }
    }
    let mut delta = [0.0; 3];
    for _ in 0..16 {
        // equality-constrained step p from δ on the working set: C_W p = 0
        let grad = [dot3(&h[0], &delta) + g[0], dot3(&h[1], &delta) + g[1], dot3(&h[2], &delta) + g[2]];
        let hg = mul3(&hinv, &grad);
        let hc: [[f64; 3]; 3] = std::array::from_fn(|i| if i < n { mul3(&hinv, &row(work[i])) } else { [0.0; 3] });
        let mut mu = [0.0; 3];
        if n > 0 {
            let mut s = [[0.0; 3]; 3];
            let mut b = [0.0; 3];
            for i in 0..3 {
                if i < n {
                    let ri = row(work[i]);
                    for j in 0..n {
                        s[i][j] = dot3(&ri, &hc[j]);
                    }
                    b[i] = dot3(&ri, &hg);
                } else {
                    s[i][i] = 1.0;
                }
            }
            let Some(si) = inv3(&s) else {
                // dependent working set: drop the newest constraint
                n -= 1;
                continue;
            };
            mu = mul3(&si, &b);
            for m in mu.iter_mut().skip(n) {
                *m = 0.0;
            }
        }
        let p: [f64; 3] = std::array::from_fn(|k| -hg[k] + (0..n).map(|i| hc[i][k] * mu[i]).sum::<f64>());
        let pn = p[0].abs() + p[1].abs() + p[2].abs();
        if pn <= 1e-15 * (1.0 + delta[0].abs() + delta[1].abs() + delta[2].abs()) {
            // stationary on the working set: done if every multiplier is ≥ 0, else release one
            match (0..n).filter(|&i| mu[i] < -1e-14).min_by(|&x, &y| mu[x].total_cmp(&mu[y])) {
                None => return Some(delta),
                Some(i) => {
                    work[i] = work[n - 1];
                    n -= 1;
                }
            }
            continue;
        }
        // longest feasible step along p; a blocking constraint joins the working set
        let mut alpha = 1.0;
        let mut block = None;
        for k in 0..7 {
            if work[..n].contains(&k) {
                continue;
            }
            let rp = dot3(&row(k), &p);
            if rp < -1e-300 {
                let t = ((rhs(k) - dot3(&row(k), &delta)) / rp).max(0.0);
                if t < alpha {
                    alpha = t;
                    block = Some(k);
                }
            }
        }
        for k in 0..3 {
            delta[k] += alpha * p[k];
        }
        match block {
            Some(k) if n < 3 => {
                work[n] = k;
                n += 1;
            }
            Some(_) => return Some(delta),
            None => {}
        }
    }
    Some(delta)
}

/// A task velocity mapped through the constrained Jacobian.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstrainedVelocity {
    /// `[θ̇1, θ̇2, θ̇3, θ̇4]` (rad/s); a joint at an active limit has rate 0.
    pub joint_velocity: [f64; 4],
    /// The task velocity `[v_θ, ṙ, ż, φ̇]` those joint rates produce (the command with the
    /// component normal to the active constraints removed).
    pub task_velocity: [f64; 4],
    /// [`constraint_bits`] that removed part of the command.
    pub active: u32,
}

/// A joint this close to its software limit counts as at the limit (rad).
pub const LIMIT_TOL_RAD: f64 = 1e-6;
/// The control point this close to r_min counts as on it (m).
pub const LIMIT_TOL_M: f64 = 1e-6;

/// Weights of the position-priority least squares in the constrained velocity map (r, z ≫ φ).
const VEL_W: [f64; 3] = [1.0, 1.0, 1e-9];

impl Machine {
    /// Closed-form constrained inverse kinematics (§3.2.4, Fig. 3.4–3.5): the answer is always
    /// within the software limits with the control point at r ≥ r_min. Fails only on
    /// non-finite input.
    pub fn constrained_inverse(&self, pose: &TaskPose, point: ControlPoint) -> Result<IkSolution, IkError> {
        if let Some((field, value)) = pose.first_non_finite() {
            return Err(IkError::NonFinite { field, value });
        }
        let lim = &self.limits;
        let (t1, s1) = into_window(pose.theta, lim.min[0], lim.max[0]);
        let mut active = clamp_bits(0, s1);
        let (r3, z3) = wrist_target(&self.dh, pose, point);
        let a4 = point.a4(&self.dh);
        // r_min applies to the control point: for the tip, r3 ≥ r_min + a4 cos φ
        let mut r_w = lim.r_min_m + a4 * pose.phi.cos();
        let mut out = None;
        for pass in 0..8 {
            if pass == 7 {
                // guaranteed: with the wrist at r ≥ r_min + a4 the tip is at r ≥ r_min for any θ4
                r_w = lim.r_min_m + a4;
            }
            let Some(c) = self
                .ws
                .project(&self.dh, [r3, z3], r_w)
                .or_else(|| self.ws.project(&self.dh, [r3, z3], f64::NEG_INFINITY))
            else {
                break;
            };
            let (t4, s4) = into_window(PI + pose.phi - c.t2 - c.t3, lim.min[3], lim.max[3]);
            let joints = [t1, c.t2, c.t3, t4];
            let achieved = self.forward(&joints, point);
            let mut region = c.region;
            if pass > 0 {
                region.r_min = true;
            }
            out = Some((joints, achieved, region, s4));
            // with the bucket clamped the tip swings with it: push the wrist out if needed
            if s4 == 0 || achieved.r >= lim.r_min_m - 1e-12 {
                break;
            }
            r_w += lim.r_min_m - achieved.r + 1e-9;
        }
        let Some((joints, achieved, region, s4)) = out else {
            // unreachable for a validated machine (R00 is not empty)
            return Err(IkError::Unreachable {
                d_m: (r3 - self.dh.a1_m).hypot(z3),
                min_m: self.ws.d[0],
                max_m: self.ws.d[1],
            });
        };
        active |= region.bits() | clamp_bits(3, s4);
        let cfg = GradientIkConfig::default();
        let e = [pose.r - achieved.r, pose.z - achieved.z, wrap_angle(pose.phi - achieved.phi)];
        let cost = 0.5 * (cfg.w_r * e[0] * e[0] + cfg.w_z * e[1] * e[1] + cfg.w_phi * e[2] * e[2]);
        Ok(IkSolution { joints, pose: achieved, active, region, cost, iterations: 0 })
    }

    /// Constrained velocity mapping (Fig. 3.6–3.7): the joint rates for a task velocity
    /// `[v_θ, ṙ, ż, φ̇]` at `joints`.
    ///
    /// - A limit whose bit is set in `active_hint` — pass the [`IkSolution::active`] of the
    ///   commanded position at the end of this step (x_d + v_d·dt), so that a joint is held
    ///   before the integration carries it past its limit — is active: the command lies beyond it, so the
    ///   constrained target does not move across it and that joint's rate (or ṙ at r_min) is 0
    ///   whichever way the command moves.
    /// - A joint within [`LIMIT_TOL_RAD`] of a limit (r within [`LIMIT_TOL_M`] of r_min) that is
    ///   not in the hint is held only if the command pushes it further out.
    ///
    /// The remaining joints take the weighted least-squares answer (position before φ), which
    /// removes the velocity component normal to the active constraint surface. Non-finite input
    /// gives zero rates.
    pub fn constrained_joint_velocity(
        &self,
        joints: &[f64; 4],
        task_velocity: &[f64; 4],
        point: ControlPoint,
        active_hint: u32,
    ) -> ConstrainedVelocity {
        let zero = ConstrainedVelocity { joint_velocity: [0.0; 4], task_velocity: [0.0; 4], active: 0 };
        if !joints.iter().chain(task_velocity.iter()).all(|v| v.is_finite()) {
            return zero;
        }
        let lim = &self.limits;
        let hinted = |i: usize| active_hint & (cb::JOINT[i].0 | cb::JOINT[i].1);
        let at_min = |i: usize| joints[i] <= lim.min[i] + LIMIT_TOL_RAD;
        let at_max = |i: usize| joints[i] >= lim.max[i] - LIMIT_TOL_RAD;
        let (pose, jac) = self.forward_and_jacobian(joints, point);
        let mut v = *task_velocity;
        let mut active = 0;
        if active_hint & cb::R_MIN != 0 || (pose.r <= lim.r_min_m + LIMIT_TOL_M && v[1] < 0.0) {
            v[1] = 0.0;
            active |= cb::R_MIN;
        }
        // swing
        let mut w1 = if jac.radius_m.abs() > 1e-9 { v[0] / jac.radius_m } else { 0.0 };
        if hinted(0) != 0 {
            active |= hinted(0);
            w1 = 0.0;
        } else if (at_min(0) && w1 < 0.0) || (at_max(0) && w1 > 0.0) {
            active |= if w1 < 0.0 { cb::SWING_MIN } else { cb::SWING_MAX };
            w1 = 0.0;
        }
        let b = jac.block();
        let target = [v[1], v[2], v[3]];
        let mut fixed = [false; 3];
        for i in 0..3 {
            if hinted(i + 1) != 0 {
                fixed[i] = true;
                active |= hinted(i + 1);
            }
        }
        let mut w = [0.0; 3];
        for _ in 0..4 {
            // weighted least squares on the free joints
            let mut m = [[0.0; 3]; 3];
            let mut rhs = [0.0; 3];
            for a in 0..3 {
                if fixed[a] {
                    m[a][a] = 1.0;
                    continue;
                }
                for k in 0..3 {
                    rhs[a] += b[k][a] * VEL_W[k] * target[k];
                    for c in 0..3 {
                        if !fixed[c] {
                            m[a][c] += b[k][a] * VEL_W[k] * b[k][c];
                        }
                    }
                }
                m[a][a] += 1e-12 * m[a][a] + 1e-300;
            }
            w = match inv3(&m) {
                Some(mi) => mul3(&mi, &rhs),
                None => [0.0; 3],
            };
            let mut changed = false;
            for i in 0..3 {
                if !fixed[i] && ((at_min(i + 1) && w[i] < 0.0) || (at_max(i + 1) && w[i] > 0.0)) {
                    fixed[i] = true;
                    active |= if w[i] < 0.0 { cb::JOINT[i + 1].0 } else { cb::JOINT[i + 1].1 };
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        for i in 0..3 {
            if fixed[i] {
                w[i] = 0.0;
            }
        }
        let joint_velocity = [w1, w[0], w[1], w[2]];
        ConstrainedVelocity { joint_velocity, task_velocity: jac.task_velocity(&joint_velocity), active }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_mirror_shared_types() {
        // These values mirror henre_shared_types::constraint_bits (the lead adds a cross-check
        // test in a crate that depends on both).
        assert_eq!(cb::BOOM_MIN, 1);
        assert_eq!(cb::BOOM_MAX, 2);
        assert_eq!(cb::STICK_MIN, 4);
        assert_eq!(cb::STICK_MAX, 8);
        assert_eq!(cb::BUCKET_MIN, 16);
        assert_eq!(cb::BUCKET_MAX, 32);
        assert_eq!(cb::R_MIN, 64);
        assert_eq!(cb::SWING_MIN, 128);
        assert_eq!(cb::SWING_MAX, 256);
        assert_eq!(cb::names(cb::R_MIN | cb::BOOM_MAX).collect::<Vec<_>>(), ["BOOM_MAX", "R_MIN"]);
    }

    #[test]
    fn region_names() {
        let r = Region { boom: LimitState::Max, stick: LimitState::Min, r_min: false };
        assert_eq!(r.name(), "R+-");
        assert_eq!(Region::default().name(), "R00");
        assert_eq!(Region { r_min: true, ..Default::default() }.name(), "R00r");
        assert_eq!(Region::from_bits(r.bits()), r);
    }

    #[test]
    fn window() {
        let (lo, hi) = (-160f64.to_radians(), 10f64.to_radians());
        assert_eq!(into_window(-0.5, lo, hi), (-0.5, 0));
        let (a, s) = into_window(-0.5 + 2.0 * PI, lo, hi);
        assert!((a + 0.5).abs() < 1e-12 && s == 0);
        assert_eq!(into_window(1.0, lo, hi), (hi, 1));
        assert_eq!(into_window(-3.0, lo, hi), (lo, -1));
    }

    #[test]
    fn inv3_inverts() {
        let m = [[2.0, 1.0, 0.5], [0.3, 3.0, -1.0], [1.0, 1.0, 1.0]];
        let i = inv3(&m).unwrap();
        for a in 0..3 {
            for b in 0..3 {
                let p: f64 = (0..3).map(|k| m[a][k] * i[k][b]).sum();
                assert!((p - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!(inv3(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
    }
}
