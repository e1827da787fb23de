//! Property tests (proptest) of the laws issue 2 asks for, over random poses inside the software
//! limits and random targets anywhere: FK∘IK = identity to 1e-9, Jacobians against central
//! differences, J·J⁻¹ = I, cylinder round trips and derivatives, power consistency, and the
//! constrained IK staying within the limits with r ≥ r_min.

#![allow(clippy::needless_range_loop)]

use std::sync::LazyLock;

use henre_machine::{ControlPoint, GradientIk, GradientIkConfig, Machine, TaskPose, wrap_angle};
use nalgebra::Matrix4;
use proptest::prelude::*;

static M: LazyLock<Machine> = LazyLock::new(Machine::jd47);

/// Joints inside the software limits.
fn joints() -> impl Strategy<Value = [f64; 4]> {
    let l = M.limits;
    (l.min[0]..=l.max[0], l.min[1]..=l.max[1], l.min[2]..=l.max[2], l.min[3]..=l.max[3])
        .prop_map(|(a, b, c, d)| [a, b, c, d])
}

fn point() -> impl Strategy<Value = ControlPoint> {
    prop_oneof![Just(ControlPoint::Proximal), Just(ControlPoint::Distal)]
}

/// Targets anywhere around the machine (mostly outside the workspace).
fn target() -> impl Strategy<Value = TaskPose> {
    (-3.5f64..3.5, -1.5f64..4.0, -4.0f64..3.5, -4.0f64..4.0).prop_map(|(t, r, z, p)| TaskPose::new(t, r, z, p))
}

fn vec4(lim: f64) -> impl Strategy<Value = [f64; 4]> {
    (-lim..lim, -lim..lim, -lim..lim, -lim..lim).prop_map(|(a, b, c, d)| [a, b, c, d])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn fk_ik_round_trip(q in joints(), p in point()) {
        let pose = M.forward(&q, p);
        let back = M.inverse(&pose, p).unwrap();
        let again = M.forward(&back, p);
        prop_assert!((again.r - pose.r).abs() < 1e-9 && (again.z - pose.z).abs() < 1e-9);
        prop_assert!(wrap_angle(again.phi - pose.phi).abs() < 1e-9 && (again.theta - pose.theta).abs() < 1e-12);
        for i in 0..4 {
            prop_assert!(wrap_angle(back[i] - q[i]).abs() < 1e-9, "{:?} -> {:?}", q, back);
        }
    }

    #[test]
    fn jacobian_matches_central_differences(q in joints(), p in point()) {
        let h = 1e-6;
        let (p0, j) = M.forward_and_jacobian(&q, p);
        let jm = j.matrix();
        for k in 0..4 {
            let (mut a, mut b) = (q, q);
            a[k] += h;
            b[k] -= h;
            let (pa, pb) = (M.forward(&a, p), M.forward(&b, p));
            let fd = [
                p0.r * (pa.theta - pb.theta) / (2.0 * h),
                (pa.r - pb.r) / (2.0 * h),
                (pa.z - pb.z) / (2.0 * h),
                wrap_angle(pa.phi - pb.phi) / (2.0 * h),
            ];
            for i in 0..4 {
                prop_assert!((jm[(i, k)] - fd[i]).abs() < 1e-7, "J[{},{}] = {} vs {}", i, k, jm[(i, k)], fd[i]);
            }
        }
    }

    #[test]
    fn jacobian_inverse_is_inverse(q in joints(), p in point()) {
        let j = M.jacobian(&q, p);
        let inv = j.inverse().unwrap();
        prop_assert!((j.matrix() * inv - Matrix4::identity()).abs().max() < 1e-10);
        // and it agrees with a general numeric inverse
        let num = j.matrix().try_inverse().unwrap();
        prop_assert!((num - inv).abs().max() < 1e-8 * (1.0 + num.abs().max()));
    }

    #[test]
    fn cylinder_round_trip_and_derivatives(q in joints()) {
        let y = M.actuators_from_joints(&q);
        let back = M.joints_from_actuators(&y).unwrap();
        for i in 0..4 {
            prop_assert!((back[i] - q[i]).abs() < 1e-9);
        }
        let h = 1e-7;
        let jac = M.actuator_jacobian(&q);
        for i in 1..4 {
            let (mut a, mut b) = (q, q);
            a[i] += h;
            b[i] -= h;
            let fd = (M.actuators_from_joints(&a)[i] - M.actuators_from_joints(&b)[i]) / (2.0 * h);
            prop_assert!((jac[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()), "dy/dθ{}: {} vs {}", i + 1, jac[i], fd);
        }
        let s = M.swing_cylinders(q[0]);
        let (sa, sb) = (M.swing_cylinders(q[0] + h), M.swing_cylinders(q[0] - h));
        for c in 0..2 {
            let fd = (sa.length_m[c] - sb.length_m[c]) / (2.0 * h);
            prop_assert!((s.dlength_dtheta[c] - fd).abs() < 1e-7);
        }
    }

    #[test]
    fn power_is_consistent_across_spaces(q in joints(), p in point(), qd in vec4(0.5), f in vec4(5.0e3)) {
        let j = M.jacobian(&q, p);
        let xd = j.task_velocity(&qd);
        let tau = j.joint_torques(&f);
        let p_task: f64 = (0..4).map(|i| f[i] * xd[i]).sum();
        let p_joint: f64 = (0..4).map(|i| tau[i] * qd[i]).sum();
        prop_assert!((p_task - p_joint).abs() < 1e-9 * (1.0 + p_task.abs()));
        let eff = M.actuator_forces_from_joint_torques(&q, &tau);
        let yd = M.actuator_rates_from_joint_rates(&q, &qd);
        let p_cyl: f64 = (0..4).map(|i| eff[i] * yd[i]).sum();
        prop_assert!((p_cyl - p_joint).abs() < 1e-9 * (1.0 + p_joint.abs()));
        // the task velocity maps back to the joint rates
        let back = j.joint_velocity(&xd).unwrap();
        for i in 0..4 {
            prop_assert!((back[i] - qd[i]).abs() < 1e-9 * (1.0 + qd[i].abs()));
        }
    }

    #[test]
    fn constrained_ik_is_feasible(t in target(), p in point()) {
        let l = M.limits;
        let c = M.constrained_inverse(&t, p).unwrap();
        prop_assert!(l.contains(&c.joints, 1e-12), "{:?}", c);
        prop_assert!(M.forward(&c.joints, p).r >= l.r_min_m - 1e-9, "{:?}", c);
        let mut g = GradientIk::new(GradientIkConfig::default()).unwrap();
        let s = g.solve(&M, &t, p).unwrap();
        prop_assert!(l.contains(&s.joints, 1e-12), "{:?}", s);
        prop_assert!(M.forward(&s.joints, p).r >= l.r_min_m - 1e-9, "{:?}", s);
        prop_assert!(s.cost <= c.cost * (1.0 + 1e-9) + 1e-14, "gradient {} worse than its warm start {}", s.cost, c.cost);
    }
}
