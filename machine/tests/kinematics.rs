//! Task ↔ joint ↔ cylinder maps over a dense grid of the workspace: round trips, Jacobians
//! against central differences, J·J⁻¹ = I, power consistency, and the Fig. 3.1 convention.

#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;

use henre_machine::{ControlPoint, Machine, TaskPose, wrap_angle};
use nalgebra::Matrix4;

const POINTS: [ControlPoint; 2] = [ControlPoint::Proximal, ControlPoint::Distal];

/// A dense grid over the software joint range (swing, boom, stick, bucket).
fn grid(m: &Machine, n: usize) -> Vec<[f64; 4]> {
    let l = m.limits;
    let at = |i: usize, k: usize| l.min[i] + (l.max[i] - l.min[i]) * k as f64 / n as f64;
    let mut v = Vec::new();
    for a in 0..=n {
        for b in 0..=n {
            for c in 0..=n {
                for d in 0..=n {
                    v.push([at(0, a), at(1, b), at(2, c), at(3, d)]);
                }
            }
        }
    }
    v
}

#[test]
fn fig_3_1_convention() {
    let m = Machine::jd47();
    let d = m.dh;
    let q = [20f64.to_radians(), 60f64.to_radians(), -80f64.to_radians(), -50f64.to_radians()];
    let p = m.forward(&q, ControlPoint::Distal);
    // φ = θ2 + θ3 + θ4 − π = −250° ≡ 110°
    assert!((p.phi - wrap_angle(q[1] + q[2] + q[3] - PI)).abs() < 1e-12);
    assert!((p.phi.to_degrees() - 110.0).abs() < 1e-9);
    // independent evaluation of Eq. 3.5–3.8
    let r3 = d.a1_m + d.a2_m * 60f64.to_radians().cos() + d.a3_m * (-20f64).to_radians().cos();
    let z3 = d.a2_m * 60f64.to_radians().sin() + d.a3_m * (-20f64).to_radians().sin();
    let r4 = r3 + d.a4_m * (-70f64).to_radians().cos();
    let z4 = z3 + d.a4_m * (-70f64).to_radians().sin();
    assert!((p.r - r4).abs() < 1e-12 && (p.z - z4).abs() < 1e-12);
    let w = m.forward(&q, ControlPoint::Proximal);
    assert!((w.r - r3).abs() < 1e-12 && (w.z - z3).abs() < 1e-12);
    // Fig. 3.1 axes: wrist at ≈ (175, 72) cm, tip below it and further out
    assert!((r3 - 1.749).abs() < 0.002 && (z3 - 0.720).abs() < 0.002, "{r3} {z3}");
    // the wrist is P04 + a4 (cos φ, sin φ)
    assert!((p.r + d.a4_m * p.phi.cos() - r3).abs() < 1e-12 && (p.z + d.a4_m * p.phi.sin() - z3).abs() < 1e-12);
    // Cartesian form (Eq. 3.2): the plane is rotated by θ1
    let c = p.cartesian();
    assert!(
        (c.x - p.r * 20f64.to_radians().cos()).abs() < 1e-12 && (c.y - p.r * 20f64.to_radians().sin()).abs() < 1e-12
    );
    let back = TaskPose::from_cartesian(&c);
    assert!((back.r - p.r).abs() < 1e-12 && (back.theta - p.theta).abs() < 1e-12);
    // the pose is inside the software limits
    assert!(m.limits.contains(&q, 0.0));
}

#[test]
fn forward_inverse_round_trip_on_grid() {
    let m = Machine::jd47();
    for point in POINTS {
        for q in grid(&m, 12) {
            let p = m.forward(&q, point);
            let back = m.inverse(&p, point).unwrap();
            for i in 0..4 {
                assert!(wrap_angle(back[i] - q[i]).abs() < 1e-9, "{point:?} {q:?} -> {back:?}");
            }
            let p2 = m.forward(&back, point);
            assert!((p2.r - p.r).abs() < 1e-9 && (p2.z - p.z).abs() < 1e-9 && wrap_angle(p2.phi - p.phi).abs() < 1e-9);
        }
    }
}

#[test]
fn jacobian_matches_central_differences_and_inverts() {
    let m = Machine::jd47();
    let h = 1e-6;
    for point in POINTS {
        for q in grid(&m, 6) {
            let (p0, j) = m.forward_and_jacobian(&q, point);
            let jm = j.matrix();
            for k in 0..4 {
                let mut a = q;
                let mut b = q;
                a[k] += h;
                b[k] -= h;
                let (pa, pb) = (m.forward(&a, point), m.forward(&b, point));
                // row 1: tangential speed r θ̇ (Eq. 3.31)
                let col = [
                    p0.r * (pa.theta - pb.theta) / (2.0 * h),
                    (pa.r - pb.r) / (2.0 * h),
                    (pa.z - pb.z) / (2.0 * h),
                    wrap_angle(pa.phi - pb.phi) / (2.0 * h),
                ];
                for i in 0..4 {
                    assert!((jm[(i, k)] - col[i]).abs() < 1e-7, "{point:?} J[{i},{k}] {} vs {}", jm[(i, k)], col[i]);
                }
            }
            let inv = j.inverse().expect("regular inside the limits");
            assert!((jm * inv - Matrix4::identity()).abs().max() < 1e-10);
            assert!((inv * jm - Matrix4::identity()).abs().max() < 1e-10);
            // block determinant a2 a3 sin θ3
            assert!((j.block_determinant() - m.dh.a2_m * m.dh.a3_m * q[2].sin()).abs() < 1e-12);
        }
    }
}

#[test]
fn power_consistency_task_joint_cylinder() {
    // F·Ẋ = τ·Θ̇ = f·Ẏ with τ = Jᵀ F and the cylinder efforts from τ
    let m = Machine::jd47();
    let mut k = 0u64;
    for point in POINTS {
        for q in grid(&m, 5) {
            k += 1;
            let s = |i: u64| ((k * 7 + i * 13) % 17) as f64 / 8.5 - 1.0;
            let qd = [0.3 * s(1), 0.2 * s(2), -0.25 * s(3), 0.4 * s(4)];
            let f = [800.0 * s(5), -1500.0 * s(6), 2000.0 * s(7), 300.0 * s(8)];
            let j = m.jacobian(&q, point);
            let xd = j.task_velocity(&qd);
            let tau = j.joint_torques(&f);
            let p_task: f64 = f.iter().zip(&xd).map(|(a, b)| a * b).sum();
            let p_joint: f64 = tau.iter().zip(&qd).map(|(a, b)| a * b).sum();
            assert!((p_task - p_joint).abs() < 1e-9 * (1.0 + p_task.abs()), "{p_task} {p_joint}");
            // cylinder space: boom, stick, bucket cylinders and the two swing cylinders
            let eff = m.actuator_forces_from_joint_torques(&q, &tau);
            let yd = m.actuator_rates_from_joint_rates(&q, &qd);
            let sw = m.swing_cylinders(q[0]);
            // split the swing torque over the two cylinders in proportion to their arms
            let d = sw.dlength_dtheta;
            let n2 = d[0] * d[0] + d[1] * d[1];
            let fs = [tau[0] * d[0] / n2, tau[0] * d[1] / n2];
            assert!((sw.torque(&fs) - tau[0]).abs() < 1e-9 * (1.0 + tau[0].abs()));
            let vs = sw.velocities(qd[0]);
            let p_cyl = fs[0] * vs[0] + fs[1] * vs[1] + (1..4).map(|i| eff[i] * yd[i]).sum::<f64>();
            assert!((p_cyl - p_joint).abs() < 1e-9 * (1.0 + p_joint.abs()), "{p_cyl} {p_joint}");
            // and back: joint torques from cylinder forces
            let back = m.joint_torques_from_actuator_forces(&q, &eff);
            for i in 0..4 {
                assert!((back[i] - tau[i]).abs() < 1e-9 * (1.0 + tau[i].abs()));
            }
            // task force from joint torques (Eq. 5.38)
            let f2 = j.task_force(&tau).unwrap();
            for i in 0..4 {
                assert!((f2[i] - f[i]).abs() < 1e-6 * (1.0 + f[i].abs()), "{f2:?} {f:?}");
            }
        }
    }
}

#[test]
fn cylinder_maps_round_trip_and_derivatives() {
    let m = Machine::jd47();
    let h = 1e-7;
    for q in grid(&m, 10) {
        let y = m.actuators_from_joints(&q);
        let back = m.joints_from_actuators(&y).unwrap();
        for i in 0..4 {
            assert!((back[i] - q[i]).abs() < 1e-9, "{q:?} -> {y:?} -> {back:?}");
        }
        let dj = m.actuator_jacobian(&q);
        for i in 1..4 {
            let mut a = q;
            let mut b = q;
            a[i] += h;
            b[i] -= h;
            let fd = (m.actuators_from_joints(&a)[i] - m.actuators_from_joints(&b)[i]) / (2.0 * h);
            assert!((dj[i] - fd).abs() < 1e-6 * (1.0 + fd.abs()), "dy{}/dθ{}: {} vs {fd}", i + 1, i + 1, dj[i]);
            // the joint-from-cylinder direction: ∂θ/∂y = 1/(∂y/∂θ)
            let mut ya = y;
            let mut yb = y;
            ya[i] += h;
            yb[i] -= h;
            let fd_inv =
                (m.joints_from_actuators(&ya).unwrap()[i] - m.joints_from_actuators(&yb).unwrap()[i]) / (2.0 * h);
            assert!((fd_inv * dj[i] - 1.0).abs() < 1e-5, "dθ/dy {fd_inv} vs 1/{}", dj[i]);
        }
        // cylinders within their strokes inside the software limits
        let lengths = m.cylinder_lengths(&q);
        for (k, id) in henre_machine::CylinderId::ALL.iter().enumerate() {
            let c = m.cylinder(*id);
            assert!(lengths[k] >= c.min_length_m && lengths[k] <= c.max_length_m, "{id:?} {}", lengths[k]);
        }
        // thesis signs: extending the boom, stick and bucket cylinders lowers/folds/curls
        assert!(dj[1] < 0.0 && dj[2] < 0.0 && dj[3] < 0.0);
    }
}

#[test]
fn swing_cylinder_jacobian_and_over_centre() {
    let m = Machine::jd47();
    let h = 1e-7;
    let l = m.limits;
    for k in 0..=200 {
        let t1 = l.min[0] + (l.max[0] - l.min[0]) * k as f64 / 200.0;
        let s = m.swing_cylinders(t1);
        let (a, b) = (m.swing_cylinders(t1 + h), m.swing_cylinders(t1 - h));
        for c in 0..2 {
            let fd = (a.length_m[c] - b.length_m[c]) / (2.0 * h);
            assert!((s.dlength_dtheta[c] - fd).abs() < 1e-7, "{t1}: {} vs {fd}", s.dlength_dtheta[c]);
        }
        // mirror symmetry
        let mirror = m.swing_cylinders(-t1);
        assert!((mirror.length_m[0] - s.length_m[1]).abs() < 1e-12);
    }
    // each cylinder passes over centre inside the range: θ1 is not a function of its length
    let over = m.swing_cylinders(65f64.to_radians());
    assert!(over.dlength_dtheta[0].abs() < 1e-9 && (over.length_m[0] - 0.86).abs() < 1e-9);
    let (y_before, y_after) =
        (m.swing_cylinders(55f64.to_radians()).length_m[0], m.swing_cylinders(75f64.to_radians()).length_m[0]);
    assert!((y_before - y_after).abs() < 1e-3, "two swing angles share one length of cylinder A");
    // but the pair is never stalled: one of the two always has a moment arm
    for k in 0..=200 {
        let t1 = l.min[0] + (l.max[0] - l.min[0]) * k as f64 / 200.0;
        let d = m.swing_cylinders(t1).dlength_dtheta;
        assert!(d[0].abs().max(d[1].abs()) > 0.05, "{t1}: {d:?}");
    }
}

#[test]
fn actuator_errors_name_the_entry() {
    let m = Machine::jd47();
    let e = m.joints_from_actuators(&[0.0, 0.8, f64::NAN, 0.7]).unwrap_err();
    assert!(e.to_string().contains("y3"), "{e}");
    let e = m.joints_from_actuators(&[0.0, 2.0, 0.9, 0.7]).unwrap_err();
    assert!(e.to_string().contains("y2"), "{e}");
    let e = m.joints_from_actuators(&[0.0, 0.8, 0.9, 5.0]).unwrap_err();
    assert!(e.to_string().contains("y4"), "{e}");
    assert!(m.try_actuators_from_joints(&[0.0, 0.1, -1.0, f64::INFINITY]).is_err());
    // a bucket angle the four-bar cannot assemble: NaN in the infallible map, error in the other
    let far = [0.0, 0.1, -1.0, 2.8];
    if m.bucket_linkage().length_from_angle(far[3]).is_none() {
        assert!(m.actuators_from_joints(&far)[3].is_nan());
        assert!(m.try_actuators_from_joints(&far).is_err());
    }
}

#[test]
fn bucket_pins_are_consistent() {
    let m = Machine::jd47();
    let fb = *m.bucket_linkage();
    for q in grid(&m, 6) {
        let p = m.bucket_pins(&q).unwrap();
        let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!((d(p.c3, p.tip) - m.dh.a4_m).abs() < 1e-12);
        assert!((d(p.g, p.h) - fb.r_hg_m).abs() < 1e-9);
        assert!((d(p.c3, p.g) - fb.r_3g_m).abs() < 1e-9);
        assert!((d(p.f, p.h) - fb.r_fh_m).abs() < 1e-9);
        assert!((d(p.e, p.h) - m.actuators_from_joints(&q)[3]).abs() < 1e-9, "|EH| is the bucket cylinder");
        let w = m.forward(&q, ControlPoint::Proximal);
        assert!((p.c3[0] - w.r).abs() < 1e-12 && (p.c3[1] - w.z).abs() < 1e-12);
        // G sits at θG34 from the bucket line O3→O4, measured counter-clockwise
        let ang = |v: [f64; 2]| v[1].atan2(v[0]);
        let bucket_dir = ang([p.tip[0] - p.c3[0], p.tip[1] - p.c3[1]]);
        let g_dir = ang([p.g[0] - p.c3[0], p.g[1] - p.c3[1]]);
        assert!(wrap_angle(g_dir - bucket_dir - fb.theta_g34_rad).abs() < 1e-9);
        // E and F lie on the stick side away from the tractor or on it, between O2 and O3
        let o2 = [m.dh.a1_m + m.dh.a2_m * q[1].cos(), m.dh.a2_m * q[1].sin()];
        assert!(d(p.e, o2) < m.dh.a3_m && d(p.e, p.c3) < m.dh.a3_m);
    }
}

#[test]
fn combined_actuator_map_equals_the_separate_ones() {
    let m = Machine::jd47();
    for q in grid(&m, 5) {
        let (y, d) = m.actuators_and_jacobian(&q);
        assert_eq!(y, m.actuators_from_joints(&q));
        assert_eq!(d, m.actuator_jacobian(&q));
    }
}
