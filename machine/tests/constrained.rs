//! Constrained inverse kinematics (§3.2.4): feasibility, nearest-point optimality and regions of
//! the closed form, the weighted projected descent against it, the constrained velocity map,
//! and the Fig. 3.8 experiment.

#![allow(clippy::needless_range_loop)]

use std::f64::consts::{FRAC_PI_2, PI};

use henre_machine::{
    ControlPoint, GradientIk, GradientIkConfig, IkError, LimitState, Machine, TaskPose, constraint_bits as cb,
    wrap_angle,
};

/// Deterministic pseudo-random numbers in [0, 1) (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Targets anywhere around the machine, most of them outside the workspace.
fn targets(n: usize, seed: u64) -> Vec<TaskPose> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| TaskPose::new(rng.range(-3.0, 3.0), rng.range(-1.0, 3.5), rng.range(-3.5, 3.0), rng.range(-PI, PI)))
        .collect()
}

fn feasible(m: &Machine, joints: &[f64; 4], point: ControlPoint) -> bool {
    m.limits.contains(joints, 1e-12) && m.forward(joints, point).r >= m.limits.r_min_m - 1e-9
}

#[test]
fn closed_form_is_always_within_limits_and_r_min() {
    let m = Machine::jd47();
    for point in [ControlPoint::Proximal, ControlPoint::Distal] {
        for t in targets(20_000, 1) {
            let s = m.constrained_inverse(&t, point).unwrap();
            assert!(feasible(&m, &s.joints, point), "{point:?} {t:?} -> {s:?}");
            // the reported pose is the forward kinematics of the answer
            let p = m.forward(&s.joints, point);
            assert!((p.r - s.pose.r).abs() < 1e-12 && (p.z - s.pose.z).abs() < 1e-12);
            // bits and region agree
            assert_eq!(s.region.r_min, s.active & cb::R_MIN != 0);
            assert_eq!(s.region.boom == LimitState::Max, s.active & cb::BOOM_MAX != 0);
            assert_eq!(s.region.stick == LimitState::Min, s.active & cb::STICK_MIN != 0);
        }
    }
}

#[test]
fn closed_form_leaves_reachable_targets_alone() {
    let m = Machine::jd47();
    let l = m.limits;
    let mut rng = Rng(2);
    for point in [ControlPoint::Proximal, ControlPoint::Distal] {
        for _ in 0..5000 {
            let q = [0usize, 1, 2, 3].map(|i| rng.range(l.min[i] + 1e-6, l.max[i] - 1e-6));
            let t = m.forward(&q, point);
            if t.r < l.r_min_m {
                continue;
            }
            let s = m.constrained_inverse(&t, point).unwrap();
            assert_eq!(s.active, 0, "{q:?}");
            assert_eq!(s.region.name(), "R00");
            for i in 0..4 {
                assert!((s.joints[i] - q[i]).abs() < 1e-9, "{q:?} -> {:?}", s.joints);
            }
        }
    }
}

#[test]
fn closed_form_wrist_is_the_nearest_feasible_point() {
    // brute force: the feasible wrist set sampled on a fine (θ2, θ3) grid
    let m = Machine::jd47();
    let l = m.limits;
    let n = 600;
    let mut pts = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let q = [
                0.0,
                l.min[1] + (l.max[1] - l.min[1]) * i as f64 / n as f64,
                l.min[2] + (l.max[2] - l.min[2]) * j as f64 / n as f64,
                0.0,
            ];
            let p = m.forward(&q, ControlPoint::Proximal);
            if p.r >= l.r_min_m {
                pts.push((p.r, p.z));
            }
        }
    }
    // grid spacing bounds the brute-force error: ≤ (a2 + a3) · (range / n)
    let h = (m.dh.a2_m + m.dh.a3_m) * (l.max[1] - l.min[1]).max(l.max[2] - l.min[2]) / n as f64;
    for t in targets(400, 3) {
        let s = m.constrained_inverse(&t, ControlPoint::Proximal).unwrap();
        let d_closed = (s.pose.r - t.r).hypot(s.pose.z - t.z);
        let d_brute = pts.iter().map(|(r, z)| (r - t.r).hypot(z - t.z)).fold(f64::INFINITY, f64::min);
        assert!(d_closed <= d_brute + 1e-9, "{t:?}: closed form {d_closed} farther than a grid point {d_brute}");
        assert!(d_closed >= d_brute - h, "{t:?}: closed form {d_closed} vs brute force {d_brute} (h = {h})");
    }
}

#[test]
fn regions_of_fig_3_4_and_3_5() {
    let m = Machine::jd47();
    let ik =
        |r: f64, z: f64| m.constrained_inverse(&TaskPose::new(0.0, r, z, FRAC_PI_2), ControlPoint::Proximal).unwrap();
    // beyond full reach, level with the boom pin: stick fully out, boom free
    assert_eq!(ik(3.0, 0.0).region.name(), "R0+");
    // high above: boom at its maximum
    let up = ik(0.9, 2.6);
    assert_eq!(up.region.boom, LimitState::Max, "{}", up.region.name());
    // far up and out: both at their maximum (corner O3++)
    assert_eq!(ik(2.0, 3.0).region.name(), "R++");
    // deep below and behind: boom at its minimum
    assert_eq!(ik(0.2, -3.2).region.boom, LimitState::Min);
    // close to the boom pin: stick folded to its minimum
    assert_eq!(ik(0.6, 0.2).region.stick, LimitState::Min);
    // behind the r_min line, inside the joint workspace: r_min only
    let s = ik(0.1, -1.8);
    assert_eq!(s.region.name(), "R00r");
    assert!((s.pose.r - m.limits.r_min_m).abs() < 1e-12 && (s.pose.z + 1.8).abs() < 1e-12);
    // bucket limits: position priority, φ clamped
    let s = m.constrained_inverse(&TaskPose::new(0.0, 1.8, 0.3, -PI / 2.0), ControlPoint::Proximal).unwrap();
    assert_ne!(s.active & (cb::BUCKET_MIN | cb::BUCKET_MAX), 0);
    assert!((s.pose.r - 1.8).abs() < 1e-12 && (s.pose.z - 0.3).abs() < 1e-12);
    // swing limits
    let s = m.constrained_inverse(&TaskPose::new(2.0, 1.8, 0.3, 1.0), ControlPoint::Proximal).unwrap();
    assert_eq!(s.active & cb::SWING_MAX, cb::SWING_MAX);
    assert_eq!(s.joints[0], m.limits.max[0]);
    // non-finite input is an error naming the coordinate
    assert!(matches!(
        m.constrained_inverse(&TaskPose::new(0.0, 1.0, f64::NAN, 0.0), ControlPoint::Distal),
        Err(IkError::NonFinite { field: "z", .. })
    ));
}

#[test]
fn gradient_is_feasible_and_never_worse_than_its_warm_start() {
    let m = Machine::jd47();
    for point in [ControlPoint::Proximal, ControlPoint::Distal] {
        let mut ik = GradientIk::new(GradientIkConfig::default()).unwrap();
        let cfg = *ik.config();
        for t in targets(5000, 4) {
            let closed = m.constrained_inverse(&t, point).unwrap();
            let s = ik.solve(&m, &t, point).unwrap();
            assert!(feasible(&m, &s.joints, point), "{point:?} {t:?} -> {s:?}");
            let cost = |p: &TaskPose| {
                let e = [t.r - p.r, t.z - p.z, wrap_angle(t.phi - p.phi)];
                0.5 * (cfg.w_r * e[0] * e[0] + cfg.w_z * e[1] * e[1] + cfg.w_phi * e[2] * e[2])
            };
            let (cs, cc) = (cost(&s.pose), cost(&closed.pose));
            assert!(cs <= cc * (1.0 + 1e-9) + 1e-14, "{t:?}: {cs} > {cc}");
            assert!((cost(&s.pose) - s.cost).abs() < 1e-12);
        }
    }
}

#[test]
fn gradient_agrees_with_closed_form_for_proximal_control() {
    // W_r = W_z ≫ W_φ: the optimum is the nearest feasible wrist, as in the closed form.
    let m = Machine::jd47();
    let cfg = GradientIkConfig { w_r: 1.0, w_z: 1.0, w_phi: 1e-4, ..GradientIkConfig::default() };
    // (a) the production scheme (closed-form warm start)
    let mut ik = GradientIk::new(cfg).unwrap();
    for t in targets(3000, 5) {
        let c = m.constrained_inverse(&t, ControlPoint::Proximal).unwrap();
        let g = ik.solve(&m, &t, ControlPoint::Proximal).unwrap();
        // with the bucket free, φ is met exactly and the optimum is the nearest feasible wrist;
        // with the bucket at a limit L trades O(W_φ/W_r) of position for bucket angle
        let tol = if c.active & (cb::BUCKET_MIN | cb::BUCKET_MAX) == 0 { 1e-9 } else { 1e-3 };
        assert!((g.pose.r - c.pose.r).hypot(g.pose.z - c.pose.z) < tol, "{t:?}: {:?} vs {:?}", g.pose, c.pose);
    }
    // (b) the descent alone, from the middle of the joint range, on targets up to 0.3 m outside
    // the workspace: it must find the same point
    let cold = GradientIk::new(GradientIkConfig { iterations: 60, warm_start_closed_form: false, ..cfg }).unwrap();
    let l = m.limits;
    let mid = [0.0, 0.5 * (l.min[1] + l.max[1]), 0.5 * (l.min[2] + l.max[2]), 0.5 * (l.min[3] + l.max[3])];
    let mut rng = Rng(6);
    let mut checked = 0;
    for _ in 0..4000 {
        let q = [0usize, 1, 2, 3].map(|i| rng.range(l.min[i], l.max[i]));
        let p = m.forward(&q, ControlPoint::Proximal);
        let t = TaskPose::new(0.0, p.r + rng.range(-0.3, 0.3), p.z + rng.range(-0.3, 0.3), rng.range(-PI, PI));
        let c = m.constrained_inverse(&t, ControlPoint::Proximal).unwrap();
        let g = cold.descend(&m, &t, ControlPoint::Proximal, mid, 0);
        checked += 1;
        let dc = (c.pose.r - t.r).hypot(c.pose.z - t.z);
        let dg = (g.pose.r - t.r).hypot(g.pose.z - t.z);
        assert!(dg >= dc - 1e-9, "descent beat the exact projection: {dg} < {dc}");
        let tol = if c.active & (cb::BUCKET_MIN | cb::BUCKET_MAX) == 0 { 1e-6 } else { 1e-3 };
        assert!(
            (g.pose.r - c.pose.r).hypot(g.pose.z - c.pose.z) < tol,
            "{t:?}: descent {:?} vs closed {:?}",
            g.pose,
            c.pose
        );
    }
    assert_eq!(checked, 4000);
}

#[test]
fn gradient_trades_bucket_angle_against_tip_position_for_distal_control() {
    // distal control with an infeasible φ: the closed form keeps the wrist and moves the tip,
    // the weighted descent gives some φ for a much smaller tip error
    let m = Machine::jd47();
    let t = TaskPose::new(0.0, 1.6, 0.0, -PI / 2.0); // tip straight above the wrist: θ4 beyond its limit
    let c = m.constrained_inverse(&t, ControlPoint::Distal).unwrap();
    assert_ne!(c.active & (cb::BUCKET_MIN | cb::BUCKET_MAX), 0);
    let mut ik = GradientIk::new(GradientIkConfig { iterations: 20, ..GradientIkConfig::default() }).unwrap();
    let g = ik.solve(&m, &t, ControlPoint::Distal).unwrap();
    let tip_err = |p: &TaskPose| (p.r - t.r).hypot(p.z - t.z);
    assert!(tip_err(&g.pose) < 0.2 * tip_err(&c.pose), "{} vs {}", tip_err(&g.pose), tip_err(&c.pose));
    assert!(g.cost < c.cost);
    // warm start: the second call starts from the first answer and does not get worse
    let g2 = ik.solve(&m, &t, ControlPoint::Distal).unwrap();
    assert!(g2.cost <= g.cost + 1e-15);
}

#[test]
fn constrained_velocity_removes_the_normal_component() {
    let m = Machine::jd47();
    let l = m.limits;
    // stick at its maximum (Fig. 3.6–3.7): wrist on the outer arc about O1
    let q = [0.0, 0.3, l.max[2], -1.2];
    let p = m.forward(&q, ControlPoint::Proximal);
    let (dr, dz) = (p.r - m.dh.a1_m, p.z);
    let d = dr.hypot(dz);
    let n = [dr / d, dz / d]; // outward normal of the θ3max edge
    let t = [-n[1], n[0]]; // tangent (counter-clockwise)
    let (vn, vt) = (0.05, 0.02);
    let v = [0.0, vn * n[0] + vt * t[0], vn * n[1] + vt * t[1], 0.0];
    let c = m.constrained_joint_velocity(&q, &v, ControlPoint::Proximal, 0);
    assert_eq!(c.active, cb::STICK_MAX);
    assert_eq!(c.joint_velocity[2], 0.0);
    // ω2 = v∥ / d (thesis §3.2.4), and the task velocity is the tangential part only
    assert!((c.joint_velocity[1] - vt / d).abs() < 1e-12, "{} vs {}", c.joint_velocity[1], vt / d);
    assert!((c.task_velocity[1] - vt * t[0]).abs() < 1e-12 && (c.task_velocity[2] - vt * t[1]).abs() < 1e-12);
    assert!(c.task_velocity[3].abs() < 1e-12, "φ held by the bucket");
    // the full-rank Jacobian instead would have moved the wrist perpendicular to the command
    let naive = m.jacobian(&q, ControlPoint::Proximal).joint_velocity(&v).unwrap();
    assert!(naive[2] > 0.0, "the unconstrained map pushes the stick past its limit");
    // moving inwards is allowed at the limit
    let inward = [0.0, -v[1], -v[2], 0.0];
    let c = m.constrained_joint_velocity(&q, &inward, ControlPoint::Proximal, 0);
    assert_eq!(c.active, 0);
    let exact = m.jacobian(&q, ControlPoint::Proximal).joint_velocity(&inward).unwrap();
    for i in 0..4 {
        assert!((c.joint_velocity[i] - exact[i]).abs() < 1e-6 * (1.0 + exact[i].abs()));
    }
    // with the command beyond the limit (the IK's active set as hint) the stick is held both ways
    let c = m.constrained_joint_velocity(&q, &inward, ControlPoint::Proximal, cb::STICK_MAX);
    assert_eq!((c.active, c.joint_velocity[2]), (cb::STICK_MAX, 0.0));
    let along = c.task_velocity[1] * n[0] + c.task_velocity[2] * n[1];
    assert!(along.abs() < 1e-12, "no normal component: {along}");
    // r_min: an inward ṙ is removed, ż kept
    let s = m.constrained_inverse(&TaskPose::new(0.0, 0.1, -1.8, FRAC_PI_2), ControlPoint::Proximal).unwrap();
    let c = m.constrained_joint_velocity(&s.joints, &[0.0, -0.1, 0.05, 0.0], ControlPoint::Proximal, 0);
    assert_ne!(c.active & cb::R_MIN, 0);
    assert!(c.task_velocity[1].abs() < 1e-9 && (c.task_velocity[2] - 0.05).abs() < 1e-9);
    // swing at its limit
    let c = m.constrained_joint_velocity(&[l.max[0], 0.3, -1.0, -1.0], &[0.3, 0.0, 0.0, 0.0], ControlPoint::Distal, 0);
    assert_eq!((c.active, c.joint_velocity[0]), (cb::SWING_MAX, 0.0));
    // bad input: zero rates
    let c = m.constrained_joint_velocity(&q, &[0.0, f64::NAN, 0.0, 0.0], ControlPoint::Proximal, 0);
    assert_eq!(c.joint_velocity, [0.0; 4]);
}

/// The Fig. 3.8 experiment: a circle of the wrist partly outside the workspace near θ3max,
/// tracked (left) with the constrained inverse kinematics and the reduced-rank velocity map, and
/// (right) with the unconstrained map and the limits enforced at cylinder level.
mod fig_3_8 {
    use super::*;

    pub const DT: f64 = 1e-3;
    pub const N: usize = 4000; // 4 s per circle at 1 kHz
    pub const RADIUS: f64 = 0.10;

    pub fn circle(m: &Machine) -> Vec<(f64, f64, f64, f64)> {
        // centre 5 cm inside the θ3max edge at z = 0 (the edge is at r = 2.385 m)
        let edge = m.constrained_inverse(&TaskPose::new(0.0, 3.0, 0.0, 0.0), ControlPoint::Proximal).unwrap().pose.r;
        let c = edge - 0.05;
        let w = 2.0 * PI / (N as f64 * DT);
        (0..=N)
            .map(|k| {
                let a = w * k as f64 * DT;
                (c + RADIUS * a.cos(), RADIUS * a.sin(), -RADIUS * w * a.sin(), RADIUS * w * a.cos())
            })
            .collect()
    }

    /// Simulated wrist path: joints integrate v = feed-forward + K_p (target − joints), clamped.
    pub fn simulate(m: &Machine, task_level: bool) -> Vec<(f64, f64)> {
        let phi = FRAC_PI_2;
        let path = circle(m);
        let kp = 50.0;
        let l = m.limits;
        let start =
            m.constrained_inverse(&TaskPose::new(0.0, path[0].0, path[0].1, phi), ControlPoint::Proximal).unwrap();
        let mut q = start.joints;
        let mut out = Vec::with_capacity(path.len());
        for &(r, z, vr, vz) in &path {
            let target = TaskPose::new(0.0, r, z, phi);
            let (qd_ff, q_target) = if task_level {
                let s = m.constrained_inverse(&target, ControlPoint::Proximal).unwrap();
                // the constraints active at the end of this step (command + v dt)
                let ahead = TaskPose::new(0.0, r + vr * DT, z + vz * DT, phi);
                let hint = m.constrained_inverse(&ahead, ControlPoint::Proximal).unwrap().active;
                let v = m.constrained_joint_velocity(&q, &[0.0, vr, vz, 0.0], ControlPoint::Proximal, hint);
                (v.joint_velocity, s.joints)
            } else {
                // unconstrained IK with the reach saturated, limits only on the cylinders
                let x = r - m.dh.a1_m;
                let d = x.hypot(z).min(m.dh.a2_m + m.dh.a3_m - 1e-9);
                let scaled = TaskPose::new(0.0, m.dh.a1_m + x * d / x.hypot(z), z * d / x.hypot(z), phi);
                let qt = m.inverse(&scaled, ControlPoint::Proximal).unwrap();
                let v = m.jacobian(&q, ControlPoint::Proximal).joint_velocity(&[0.0, vr, vz, 0.0]).unwrap_or([0.0; 4]);
                (v, qt)
            };
            for i in 1..4 {
                q[i] += DT * (qd_ff[i] + kp * (q_target[i] - q[i]));
            }
            // limits enforced on the joints (task level: already inside) or at the cylinders
            let y = m.actuators_from_joints(&q);
            let mut yc = y;
            for (i, id) in [
                (1, henre_machine::CylinderId::Boom),
                (2, henre_machine::CylinderId::Stick),
                (3, henre_machine::CylinderId::Bucket),
            ] {
                let c = m.cylinder(id);
                let (y_lo, y_hi) = {
                    let a = m.actuators_from_joints(&l.min)[i];
                    let b = m.actuators_from_joints(&l.max)[i];
                    (a.min(b).max(c.min_length_m), a.max(b).min(c.max_length_m))
                };
                yc[i] = y[i].clamp(y_lo, y_hi);
            }
            q = m.joints_from_actuators(&yc).unwrap();
            let p = m.forward(&q, ControlPoint::Proximal);
            out.push((p.r, p.z));
        }
        out
    }

    pub fn max_step(path: &[(f64, f64)]) -> f64 {
        path.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).fold(0.0, f64::max)
    }
}

#[test]
fn fig_3_8_task_level_constraints_follow_the_edge_without_jumps() {
    let m = Machine::jd47();
    let input = fig_3_8::circle(&m);
    let input_step = 2.0 * PI * fig_3_8::RADIUS / fig_3_8::N as f64;
    let left = fig_3_8::simulate(&m, true);
    let right = fig_3_8::simulate(&m, false);
    let (jl, jr) = (fig_3_8::max_step(&left), fig_3_8::max_step(&right));
    assert!(jl <= 2.0 * input_step, "task-level: largest step {jl} m > 2 × input step {input_step} m");
    assert!(jr > 10.0 * input_step, "cylinder-level: expected jumps, largest step {jr} m");
    eprintln!("Fig. 3.8: input step {input_step:.2e} m, largest step task-level {jl:.2e} m, cylinder-level {jr:.2e} m");
    // the left path follows the edge: on the outside part of the circle it stays within 5 mm
    // of the nearest feasible point of the command
    let mut outside = 0;
    for (k, (r, z, _, _)) in input.iter().enumerate().skip(200) {
        let s = m.constrained_inverse(&TaskPose::new(0.0, *r, *z, FRAC_PI_2), ControlPoint::Proximal).unwrap();
        let e = (left[k].0 - s.pose.r).hypot(left[k].1 - s.pose.z);
        assert!(e < 0.005, "step {k}: {e} m from the constrained target");
        if s.active & cb::STICK_MAX != 0 {
            outside += 1;
        }
    }
    assert!(outside > fig_3_8::N / 8, "the circle must cross the θ3max edge ({outside} steps outside)");
}
