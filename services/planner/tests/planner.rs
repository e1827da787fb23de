//! Planner behaviour: hold until engaged, bumpless synchronisation, consistent y_d/v_d, the
//! workspace edge felt through the coupling (Eq. 7.2), faults → Hold, rate mode.

mod common;

use common::{PHI, command, frame_at, frame_at_joints, joints_at};
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_planner::{CouplingTarget, IkMethod, Planner, PlannerConfig, PlannerState};
use henre_shared_types::{CylinderMode, MotionMode, constraint_bits, feedback_flags, haptic_flags};

fn planner(ik: IkMethod) -> Planner {
    Planner::new(&PlannerConfig { ik, ..PlannerConfig::default() }, &Machine::jd47()).unwrap()
}

#[test]
fn holds_at_the_measured_pose_until_engaged() {
    let m = Machine::jd47();
    let mut p = planner(IkMethod::Gradient);
    let f = frame_at(&m, 1.9, 0.4, PHI, 1);
    let (c, fb) = p.step(&f, &command([0.0, 2.0, 0.2, PHI], [0.0; 4], false, 1));
    assert_eq!(c.mode, [CylinderMode::Hold as u32; 4]);
    assert_eq!(c.position, f.position);
    assert_eq!(c.velocity, [0.0; 4]);
    assert_eq!(fb.flags & feedback_flags::SYNCED, 0);
    assert_eq!(p.trace().state, PlannerState::Hold);
    // MotionMode::Hold while engaged: also Hold, no fault
    let mut h = command([0.0, 1.9, 0.4, PHI], [0.0; 4], true, 2);
    h.mode = MotionMode::Hold as u32;
    assert_eq!(p.step(&f, &h).0.mode, [CylinderMode::Hold as u32; 4]);
    assert_eq!(p.faults().total(), 0);
}

#[test]
fn engagement_is_bumpless_and_synchronises_at_the_sync_speed() {
    let m = Machine::jd47();
    for ik in [IkMethod::Gradient, IkMethod::ClosedForm] {
        let mut p = planner(ik);
        let cfg = p.config().clone();
        let f = frame_at(&m, 1.9, 0.4, PHI, 1);
        // the handle is 10 cm away in r when the operator engages
        let target = [0.0, 2.0, 0.4, PHI];
        let (c, fb) = p.step(&f, &command(target, [0.0; 4], true, 1));
        assert_eq!(c.mode, [CylinderMode::Position as u32; 4]);
        for i in 1..4 {
            // first command one sync step away from the measured pose: no jump
            assert!((c.position[i] - f.position[i]).abs() < 1e-3, "{ik:?} y{}: {c:?}", i + 1);
        }
        assert_eq!(fb.flags & feedback_flags::SYNCED, 0);
        let dt = cfg.period_s;
        let mut last_r = p.trace().commanded_pose[1];
        let mut synced_at = None;
        for k in 2..4000u64 {
            let (_, fb) = p.step(&f, &command(target, [0.0; 4], true, k));
            let r = p.trace().commanded_pose[1];
            assert!((r - last_r).abs() <= cfg.sync_speed[1] * dt + 1e-12, "catch-up faster than sync_speed");
            last_r = r;
            if fb.flags & feedback_flags::SYNCED != 0 {
                synced_at = Some(k);
                break;
            }
        }
        // 0.1 m at 0.05 m/s: 2 s
        let k = synced_at.expect("synchronises");
        assert!((1990..=2010).contains(&k), "{ik:?}: synced at {k}");
        assert_eq!(p.trace().commanded_pose, target);
        assert_eq!(p.trace().state, PlannerState::Tracking);
    }
}

#[test]
fn cylinder_velocity_is_the_derivative_of_the_cylinder_position() {
    let m = Machine::jd47();
    let mut p = planner(IkMethod::Gradient);
    let f = frame_at(&m, 1.8, 0.3, PHI, 1);
    let dt = 1e-3;
    let v = [0.05, -0.08, 0.06, 0.1]; // θ̇ (rad/s), ṙ, ż (m/s), φ̇ (rad/s)
    let x = |k: u64| {
        let t = k as f64 * dt;
        [v[0] * t, 1.8 + v[1] * t, 0.3 + v[2] * t, PHI + v[3] * t]
    };
    let mut prev: Option<([f64; 4], [f64; 4])> = None;
    for k in 0..200u64 {
        let (c, fb) = p.step(&f, &command(x(k), v, true, k + 1));
        assert_ne!(fb.flags & feedback_flags::SYNCED, 0, "starts at the measured pose: synced at once");
        if let Some((y0, v0)) = prev {
            for i in 0..4 {
                let fd = (c.position[i] - y0[i]) / dt;
                let mean = 0.5 * (c.velocity[i] + v0[i]);
                assert!((fd - mean).abs() < 1e-4 * (1.0 + mean.abs()), "k {k} i {i}: fd {fd} v {mean}");
            }
        }
        prev = Some((c.position, c.velocity));
        // the commanded pose is reached by the IK (inside the workspace)
        let xb = p.trace().achievable_pose;
        for i in 1..3 {
            assert!((xb[i] - x(k)[i]).abs() < 1e-6, "{xb:?} vs {:?}", x(k));
        }
        assert!((xb[3] - x(k)[3]).abs() < 1e-4);
    }
}

#[test]
fn beyond_the_workspace_the_coupling_pulls_back_to_the_edge() {
    let m = Machine::jd47();
    // unsaturated coupling here (the saturation has its own test)
    let cfg = PlannerConfig {
        coupling_force_limit_n: 1e7,
        coupling_target: CouplingTarget::Achievable,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&cfg, &m).unwrap();
    let f = frame_at(&m, 2.2, 0.4, PHI, 1);
    // synchronise at the measured pose, then the handle moves out in r at 0.2 m/s to r = 3 m
    let mut r = 2.2;
    let mut k = 1;
    let mut fb = Default::default();
    let mut c = Default::default();
    while r < 3.0 {
        r += 0.2e-3;
        (c, fb) = p.step(&f, &command([0.0, r, 0.4, PHI], [0.0, 0.2, 0.0, 0.0], true, k));
        k += 1;
    }
    let _ = c;
    let fb: henre_shared_types::HapticFeedback = fb;
    assert_ne!(
        fb.active_constraints & constraint_bits::STICK_MAX,
        0,
        "stick at its limit: {:#x}",
        fb.active_constraints
    );
    let xb = fb.bucket_pose;
    assert!(xb[1] < 2.75, "achievable r on the edge: {xb:?}");
    // force points back from the handle towards x_b, magnitude k_h·|x_h − x_b|
    let e = [r - xb[1], 0.4 - xb[2]];
    let dot = fb.coupling_force[1] * e[0] + fb.coupling_force[2] * e[1];
    assert!(dot < 0.0);
    let k_h = p.config().coupling_stiffness[1];
    assert!((fb.coupling_force[1] + k_h * e[0]).abs() < 1e-6 * k_h);
    // the achievable velocity has no component normal to the edge: with the stick at its
    // maximum the wrist is on a circle about the boom pin O1, so v_b ⟂ (P03 − O1) (Fig. 3.6)
    let v_b = p.trace().achievable_velocity;
    let radial = [xb[1] - m.dh.a1_m, xb[2]];
    let n = radial[0].hypot(radial[1]);
    let normal = (v_b[1] * radial[0] + v_b[2] * radial[1]) / n;
    assert!(normal.abs() < 1e-6, "normal component {normal} of {v_b:?}");
    // … and what is left is the tangential part of the command (0.2 m/s in r)
    let t = [-radial[1] / n, radial[0] / n];
    assert!(((v_b[1] * t[0] + v_b[2] * t[1]) - 0.2 * t[0]).abs() < 1e-6, "{v_b:?}");
}

#[test]
fn invalid_input_gives_hold_a_fault_and_resynchronisation() {
    let m = Machine::jd47();
    let mut p = planner(IkMethod::Gradient);
    let f = frame_at(&m, 1.9, 0.4, PHI, 1);
    let x = [0.0, 1.9, 0.4, PHI];
    p.step(&f, &command(x, [0.0; 4], true, 1));
    let mut bad = f;
    bad.position[2] = f64::NAN;
    let (c, _) = p.step(&bad, &command(x, [0.0; 4], true, 2));
    assert_eq!(c.mode, [CylinderMode::Hold as u32; 4]);
    assert_eq!(c.position, f.position, "last valid position");
    assert_eq!(p.faults().sensor, 1);
    bad = f;
    bad.position[1] = 5.0; // boom cylinder cannot be 5 m long
    p.step(&bad, &command(x, [0.0; 4], true, 3));
    assert_eq!(p.faults().sensor, 2);
    let mut h = command(x, [0.0; 4], true, 4);
    h.task_position[3] = f64::INFINITY;
    assert_eq!(p.step(&f, &h).0.mode, [CylinderMode::Hold as u32; 4]);
    h = command(x, [0.0, 50.0, 0.0, 0.0], true, 5);
    assert_eq!(p.step(&f, &h).0.mode, [CylinderMode::Hold as u32; 4], "too fast");
    h = command(x, [0.0; 4], true, 6);
    h.mode = 9;
    p.step(&f, &h);
    assert_eq!(p.faults().command, 3);
    // back to valid input: starts again from the measured pose (a handle 5 cm away does not jump)
    let (c, fb) = p.step(&f, &command([0.0, 1.95, 0.4, PHI], [0.0; 4], true, 7));
    assert_eq!(c.mode, [CylinderMode::Position as u32; 4]);
    assert!((c.position[2] - f.position[2]).abs() < 1e-3);
    assert_eq!(fb.flags & feedback_flags::SYNCED, 0);
}

#[test]
fn rate_mode_maps_the_task_velocity_through_the_jacobian() {
    let m = Machine::jd47();
    let mut p = planner(IkMethod::Gradient);
    let q = joints_at(&m, 1.8, 0.3, PHI);
    let f = frame_at_joints(&m, &q, 1);
    let mut h = command([0.0; 4], [0.0, 0.1, 0.0, 0.0], true, 1);
    h.mode = MotionMode::Rate as u32;
    let (c, fb) = p.step(&f, &h);
    assert_eq!(c.mode, [CylinderMode::Rate as u32; 4]);
    // the resulting joint rates produce ṙ = 0.1 m/s, ż = φ̇ = 0
    let w = m.joint_rates_from_actuator_rates(&q, &c.velocity);
    let v = m.jacobian(&q, ControlPoint::Proximal).task_velocity(&w);
    assert!((v[1] - 0.1).abs() < 1e-9 && v[2].abs() < 1e-9 && v[3].abs() < 1e-9, "{v:?}");
    assert_eq!(fb.coupling_force, [0.0; 4]);
    assert_eq!(p.trace().state, PlannerState::Rate);
}

#[test]
fn distal_flag_controls_the_tip() {
    let m = Machine::jd47();
    let mut p = planner(IkMethod::Gradient);
    let q = joints_at(&m, 1.8, 0.3, PHI);
    let f = frame_at_joints(&m, &q, 1);
    let tip = m.forward(&q, ControlPoint::Distal);
    let mut h = command(tip.to_array(), [0.0; 4], true, 1);
    h.flags |= haptic_flags::DISTAL;
    let (c, fb) = p.step(&f, &h);
    assert_ne!(fb.flags & feedback_flags::SYNCED, 0);
    for i in 0..4 {
        assert!((c.position[i] - f.position[i]).abs() < 1e-6, "{i}");
    }
    let back = m.forward(&p.trace().joints_d, ControlPoint::Distal);
    assert!((back.r - tip.r).abs() < 1e-6 && (back.z - tip.z).abs() < 1e-6);
    let _ = TaskPose::default();
}
