//! Issue 7 in the planner: the workspace fixture's path along the edge (Fig. 7.15), the trench
//! and object fixtures, impedance shaping from the pressure estimate (Eq. 7.9–7.11, full <
//! half < off in yield), direct force feed-forward (Eq. 7.5) and the coupling saturation.

mod common;

use common::{PHI, command, frame_at, frame_at_joints, joints_at};
use henre_force::{ForceParams, WrenchPoint};
use henre_machine::{CylinderId, Machine};
use henre_planner::{
    ControllerChoice, CouplingTarget, FixtureConfig, ObjectFixture, Planner, PlannerConfig, ShapingConfig,
    TrenchFixture,
};
use henre_shared_types::{SensorFrame, ShapingController, constraint_bits, haptic_flags};

/// Cap pressures that make the estimator (true gravity, no friction, still rods) read the tip
/// wrench `f = [F_r, F_z, τ_φ]` at joints `q`: τ_e = Jᵀ F (closed form of Eq. 5.38), then
/// F_hydr,i = (τ_e,i + G_i) / J_i.
fn frame_with_wrench(m: &Machine, q: &[f64; 4], f: [f64; 3], seq: u64) -> SensorFrame {
    let dh = m.dh;
    let (s2, c2) = q[1].sin_cos();
    let (s23, c23) = (q[1] + q[2]).sin_cos();
    let (s24, c24) = (q[1] + q[2] + q[3]).sin_cos();
    let tau4 = -dh.a4_m * s24 * f[0] + dh.a4_m * c24 * f[1] + f[2];
    let tau3 = tau4 + (-dh.a3_m * s23 * f[0] + dh.a3_m * c23 * f[1]);
    let tau2 = tau3 + (-dh.a2_m * s2 * f[0] + dh.a2_m * c2 * f[1]);
    let tau = [0.0, tau2, tau3, tau4];
    let g = ForceParams::from_machine(m, Default::default()).gravity_torques(q);
    let jac = m.actuator_jacobian(q);
    let mut fr = frame_at_joints(m, q, seq);
    for (i, id) in [(1, CylinderId::Boom), (2, CylinderId::Stick), (3, CylinderId::Bucket)] {
        let force = (tau[i] + g[i]) / jac[i];
        let c = m.cylinder(id);
        // a positive force on the cap side, a negative one on the rod side
        if force >= 0.0 {
            fr.cap_pressure_pa[i] = force / c.cap_area_m2;
        } else {
            fr.rod_pressure_pa[i] = -force / c.rod_area_m2;
        }
    }
    fr
}

/// The moment of a tip force (F_r, F_z) about the wrist: the tip is P03 − a4 (cos φ, sin φ), so a
/// bucket rotation φ̇ at a fixed wrist moves the tip by a4 (sin φ, −cos φ) φ̇.
fn lever_moment(m: &Machine, q: &[f64; 4], f_r: f64, f_z: f64) -> f64 {
    let phi = m.forward(q, henre_machine::ControlPoint::Proximal).phi;
    m.dh.a4_m * (f_r * phi.sin() - f_z * phi.cos())
}

/// τ_φ about the wrist of the tip wrench `f = [F_r, F_z, τ_tip]`.
fn wrist_torque(m: &Machine, q: &[f64; 4], f: [f64; 3]) -> f64 {
    f[2] + lever_moment(m, q, f[0], f[1])
}

/// τ_φ for β_φ is the moment about the command's control point, the one v_dc's φ̇ belongs to: a
/// tip estimate moved to the wrist equals the estimator's own wrist wrench, and the other way
/// round. (`shaping_force`, the feed-forward and `bucket_force` stay at the estimator's point.)
#[test]
fn shaping_force_is_the_wrench_at_the_control_point() {
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let want = [-6000.0, 800.0, 100.0];
    let at = |point: WrenchPoint, distal: bool| {
        let cfg = PlannerConfig {
            estimator: henre_force::EstimatorConfig { point, ..Default::default() },
            ..PlannerConfig::default()
        };
        let mut p = Planner::new(&cfg, &m).unwrap();
        let mut h = command([0.0, 1.9, 0.4, PHI], [0.0; 4], true, 1);
        if distal {
            h.flags |= haptic_flags::DISTAL;
        }
        p.step(&frame_with_wrench(&m, &q, want, 1), &h);
        let t = p.trace();
        (t.force_estimate, [t.shaping_force[0], t.shaping_force[1], t.shaping_torque_nm])
    };
    let (est_tip, wrist_from_tip) = at(WrenchPoint::Tip, false);
    let (est_wrist, wrist_from_wrist) = at(WrenchPoint::Wrist, false);
    let (_, tip_from_tip) = at(WrenchPoint::Tip, true);
    let (_, tip_from_wrist) = at(WrenchPoint::Wrist, true);
    let tol = 1e-6 * 6000.0;
    // the estimator's own wrenches: the tip one is `want`, the wrist one carries the lever
    assert!((est_tip[2] - want[2]).abs() < tol, "{est_tip:?}");
    assert!((est_wrist[2] - wrist_torque(&m, &q, want)).abs() < tol, "{est_wrist:?}");
    assert!((est_wrist[2] - est_tip[2]).abs() > 1000.0, "a 6 kN tip force has a lever: {est_wrist:?}");
    for (got, exp) in
        [(wrist_from_tip, est_wrist), (wrist_from_wrist, est_wrist), (tip_from_tip, est_tip), (tip_from_wrist, est_tip)]
    {
        for i in 0..3 {
            assert!((got[i] - exp[i]).abs() < tol, "{got:?} vs {exp:?}");
        }
    }
}

/// A bucket curl that drives the tip into an object (wrist held, tip force towards the machine)
/// is work on the environment: β_φ yields (0 at this force with full), and curling the other way
/// is not shaped. With τ_φ about the tip (the soil model's point, ≈ 0 for a point contact) the
/// curl would have gone on at β_φ = 1 — what let "full" push a buried object to the relief
/// pressure in the dig study.
#[test]
fn a_curl_into_an_object_is_shaped() {
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    // the tip pushes 6 kN towards the machine (−r), no moment about the tip
    let f_tip = [-6000.0, 0.0, 0.0];
    // φ̇ < 0 moves the tip by a4 (sin φ, −cos φ) φ̇: towards −r, into the force
    let curl = |rate: f64| {
        let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
        let mut beta = [1.0; 2];
        for k in 1..=50u64 {
            let x = [0.0, 1.9, 0.4, PHI + rate * (k - 1) as f64 * 1e-3];
            let mut h = command(x, [0.0, 0.0, 0.0, rate], true, k);
            h.controller = ShapingController::Full as u32;
            let (_, fb) = p.step(&frame_with_wrench(&m, &q, f_tip, k), &h);
            beta = fb.beta;
        }
        beta
    };
    assert!(PHI.sin() > 0.5);
    assert_eq!(curl(-0.3)[1], 0.0, "curling into the object stalls the bucket");
    assert_eq!(curl(0.3)[1], 1.0, "curling away is not shaped");
}

#[test]
fn the_estimate_in_the_cycle_reads_the_wrench_the_pressures_carry() {
    let m = Machine::jd47();
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let want = [1200.0, -3000.0, 150.0];
    let f = frame_with_wrench(&m, &q, want, 1);
    let (_, fb) = p.step(&f, &command([0.0, 1.9, 0.4, PHI], [0.0; 4], true, 1));
    let got = p.trace().force_estimate;
    assert!(p.trace().estimate_valid);
    for i in 0..3 {
        assert!((got[i] - want[i]).abs() < 1e-6 * 3000.0, "{got:?} vs {want:?}");
    }
    assert_eq!(fb.bucket_force, got, "reported to the haptic side");
    assert_eq!(p.config().estimator.point, WrenchPoint::Tip);
    // β_φ takes τ_φ about the command's control point (the wrist here)
    assert!((p.trace().shaping_torque_nm - wrist_torque(&m, &q, want)).abs() < 1e-6 * 3000.0);
    // no valid pressures: the zero wrench, counted in the estimator, the planner keeps running
    let mut bad = f;
    bad.valid &= !henre_shared_types::sensor_bits::CAP_PRESSURE;
    let (c, fb) = p.step(&bad, &command([0.0, 1.9, 0.4, PHI], [0.0; 4], true, 2));
    assert_eq!(fb.bucket_force, [0.0; 3]);
    assert_eq!(c.mode[1], henre_shared_types::CylinderMode::Position as u32);
    assert_eq!(p.estimator().faults().pressure, 1);
}

/// The handle moves down at 0.1 m/s while the bucket pushes 2 kN down on the soil: work on the
/// environment, so shaping yields; β = 1 − ‖F_e‖ / F_stall with v_dc at least the handle speed.
fn shaped_step(controller: ShapingController, force: [f64; 3], v_z: f64) -> (f64, f64, [f64; 2]) {
    let m = Machine::jd47();
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let f = frame_with_wrench(&m, &q, force, 1);
    let mut h = command([0.0, 1.9, 0.4, PHI], [0.0, 0.0, v_z, 0.0], true, 1);
    h.controller = controller as u32;
    p.step(&f, &h);
    // after 50 ms of the handle moving, measured pose still at the start (stalled machine)
    let mut out = None;
    for k in 2..=50u64 {
        let mut h = command([0.0, 1.9, 0.4 + v_z * (k - 1) as f64 * 1e-3, PHI], [0.0, 0.0, v_z, 0.0], true, k);
        h.controller = controller as u32;
        let (c, _) = p.step(&frame_with_wrench(&m, &q, force, k), &h);
        out = Some(c);
    }
    let c = out.unwrap();
    // the boom cylinder's corrected command v_d + K_p (y_d − y) as the supervisor will form it
    let kp = 5.0;
    let y = m.actuators_from_joints(&q);
    let v_boom = c.velocity[1] + kp * (c.position[1] - y[1]);
    let v_stick = c.velocity[2] + kp * (c.position[2] - y[2]);
    (v_boom, v_stick, p.trace().beta)
}

#[test]
fn shaping_yields_to_force_half_more_than_full_off_not_at_all() {
    let down = [0.0, -2000.0, 0.0];
    let (off_b, off_s, off_beta) = shaped_step(ShapingController::Off, down, -0.1);
    let (full_b, full_s, full_beta) = shaped_step(ShapingController::Full, down, -0.1);
    let (half_b, _half_s, half_beta) = shaped_step(ShapingController::Half, down, -0.1);
    assert_eq!(off_beta, [1.0, 1.0]);
    assert!(half_beta[0] < full_beta[0] && full_beta[0] < 1.0, "half {half_beta:?} full {full_beta:?}");
    // the cylinder command is scaled by β: |half| < |full| < |off|, same direction
    assert!(off_b.abs() > 1e-3, "the handle asks for motion: {off_b}");
    assert!(half_b.abs() < full_b.abs() && full_b.abs() < off_b.abs(), "{half_b} {full_b} {off_b}");
    assert!((full_b / off_b - full_beta[0]).abs() < 1e-9 && (full_s / off_s - full_beta[0]).abs() < 1e-9);
    assert!(half_b * off_b >= 0.0);
    // moving away from the force (lifting out of the soil): no shaping
    let (_, _, up_beta) = shaped_step(ShapingController::Half, down, 0.1);
    assert_eq!(up_beta[0], 1.0);
    // a large force against the motion stalls the machine: β = 0, command = the measured pose
    let (b, s, stall) = shaped_step(ShapingController::Half, [0.0, -2e4, 0.0], -0.1);
    assert_eq!(stall[0], 0.0);
    assert!(b.abs() < 1e-12 && s.abs() < 1e-12, "{b} {s}");
}

#[test]
fn controller_is_selected_per_command_or_pinned_by_config() {
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let f = frame_with_wrench(&m, &q, [0.0, -2000.0, 0.0], 1);
    let cfg = PlannerConfig {
        shaping: ShapingConfig { controller: ControllerChoice::Off, ..Default::default() },
        ..Default::default()
    };
    let mut p = Planner::new(&cfg, &m).unwrap();
    let mut h = command([0.0, 1.9, 0.4, PHI], [0.0, 0.0, -0.1, 0.0], true, 1);
    h.controller = ShapingController::Half as u32;
    p.step(&f, &h);
    assert_eq!(p.trace().beta, [1.0, 1.0]);
    assert_eq!(p.trace().controller, ShapingController::Off as u32);
    // an unknown controller code is an invalid command (Hold + fault)
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    h.controller = 7;
    let (c, _) = p.step(&f, &h);
    assert_eq!(c.mode, [henre_shared_types::CylinderMode::Hold as u32; 4]);
    assert_eq!(p.faults().command, 1);
}

#[test]
fn feedforward_adds_the_reaction_of_the_bucket_force_and_the_coupling_saturates() {
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let want = [800.0, -2500.0, 0.0];
    let f = frame_with_wrench(&m, &q, want, 1);
    let x = [0.0, 1.9, 0.4, PHI];
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let (_, plain) = p.step(&f, &command(x, [0.0; 4], true, 1));
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let mut h = command(x, [0.0; 4], true, 1);
    h.flags |= haptic_flags::FORCE_FEEDFORWARD;
    let (_, ff) = p.step(&f, &h);
    assert_eq!(plain.feedforward_force, [0.0; 3]);
    for i in 0..2 {
        assert!((ff.feedforward_force[i] + want[i]).abs() < 1e-3, "{:?}", ff.feedforward_force);
        assert!((ff.coupling_force[i + 1] - plain.coupling_force[i + 1] - ff.feedforward_force[i]).abs() < 1e-9);
    }
    // saturation: the handle 1 m beyond the workspace → |F| = the device limit, direction kept
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let f0 = frame_at(&m, 2.2, 0.4, PHI, 1);
    let mut fb = Default::default();
    let mut r: f64 = 2.2;
    for k in 1..5000u64 {
        r = (r + 0.3e-3).min(3.4);
        (_, fb) = p.step(&f0, &command([0.0, r, 0.4, PHI], [0.0, 0.3, 0.0, 0.0], true, k));
    }
    let fb: henre_shared_types::HapticFeedback = fb;
    let lim = p.config().coupling_force_limit_n;
    let n = fb.coupling_force[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((n - lim).abs() < 1e-6 * lim, "|F| {n} vs limit {lim}");
    let xb = fb.bucket_pose;
    let e = [r - xb[1], 0.4 - xb[2]];
    let en = e[0].hypot(e[1]);
    let fnorm = fb.coupling_force[1].hypot(fb.coupling_force[2]);
    // anti-parallel to x_h − x_b
    assert!(((fb.coupling_force[1] * e[0] + fb.coupling_force[2] * e[1]) / (fnorm * en) + 1.0).abs() < 1e-9);
}

#[test]
fn stall_is_felt_through_the_coupling_to_the_measured_pose() {
    // default coupling target: the measured bucket. A machine that does not move (stalled, or
    // β = 0) while the handle moves on gives a force growing with the distance, pointing back
    let m = Machine::jd47();
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let f = frame_at(&m, 1.9, 0.4, PHI, 1);
    let mut last = 0.0;
    for k in 1..=200u64 {
        let z = 0.4 - 0.2e-3 * k as f64;
        let (_, fb) = p.step(&f, &command([0.0, 1.9, z, PHI], [0.0, 0.0, -0.2, 0.0], true, k));
        assert_eq!(fb.bucket_pose, p.trace().measured_pose);
        let k_h = p.config().coupling_stiffness[2];
        assert!((fb.coupling_force[2] - k_h * (0.4 - z)).abs() < 1e-6 * k_h, "k {k}: {:?}", fb.coupling_force);
        assert!(fb.coupling_force[2] > last);
        last = fb.coupling_force[2];
    }
}

#[test]
fn workspace_fixture_path_runs_along_the_edge() {
    // Fig. 7.15: the handle moves down a vertical line outside the reach; x_b slides along the
    // edge (stick at its maximum: the wrist on a circle about the boom pin), the coupling force
    // points from the handle back to x_b.
    let m = Machine::jd47();
    let cfg = PlannerConfig {
        coupling_force_limit_n: 1e7,
        coupling_target: CouplingTarget::Achievable,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&cfg, &m).unwrap();
    let f = frame_at(&m, 2.2, 0.4, PHI, 1);
    let mut k = 1u64;
    // out to r = 2.9 at z = 0.4
    let mut r = 2.2;
    while r < 2.9 {
        r += 0.2e-3;
        p.step(&f, &command([0.0, r, 0.4, PHI], [0.0, 0.2, 0.0, 0.0], true, k));
        k += 1;
    }
    let mut z = 0.4;
    let mut path = Vec::new();
    while z > -0.4 {
        z -= 0.2e-3;
        let (_, fb) = p.step(&f, &command([0.0, r, z, PHI], [0.0, 0.0, -0.2, 0.0], true, k));
        k += 1;
        let xb = fb.bucket_pose;
        assert_ne!(fb.active_constraints & !constraint_bits::FIXTURE, 0, "on the edge at z {z}");
        let e = [r - xb[1], z - xb[2]];
        let dot = fb.coupling_force[1] * e[0] + fb.coupling_force[2] * e[1];
        assert!(dot < 0.0, "force points back at z {z}");
        assert!(fb.coupling_force[1] < 0.0, "back towards the machine");
        path.push((xb[1], xb[2]));
    }
    let (r0, z0) = path[0];
    let (r1, z1) = *path.last().unwrap();
    assert!(z0 - z1 > 0.5, "x_b follows the handle down along the edge: {z0} → {z1}");
    // each point of the path is at (nearly) the same distance from the boom pin: the edge
    let d = |(r, z): (f64, f64)| (r - m.dh.a1_m).hypot(z);
    let d0 = d(path[0]);
    for &pt in &path {
        assert!((d(pt) - d0).abs() < 5e-3, "{pt:?}: {} vs {d0}", d(pt));
    }
    assert!(r0 < r && r1 < r);
}

#[test]
fn trench_fixture_keeps_the_tip_on_the_floor_and_slides_along_it() {
    let m = Machine::jd47();
    let a4 = m.dh.a4_m;
    // wrist control at φ = PHI: tip = wrist − a4 (cos φ, sin φ)
    let tip_dz = -a4 * PHI.sin();
    let floor = 0.35 + tip_dz; // the tip's floor where the wrist is at z = 0.35
    let cfg = PlannerConfig {
        coupling_force_limit_n: 1e7,
        coupling_target: CouplingTarget::Achievable,
        fixtures: FixtureConfig {
            trench: Some(TrenchFixture {
                floor_z_m: floor,
                r_ref_m: 0.0,
                grade: 0.0,
                swing_rad: 0.0,
                swing_half_width_rad: 0.5,
            }),
            objects: vec![],
        },
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&cfg, &m).unwrap();
    let f = frame_at(&m, 1.9, 0.4, PHI, 1);
    let mut k = 1u64;
    let mut z = 0.4;
    // down to 10 cm below the floor
    while z > 0.25 {
        z -= 0.1e-3;
        p.step(&f, &command([0.0, 1.9, z, PHI], [0.0, 0.0, -0.1, 0.0], true, k));
        k += 1;
    }
    // then along the floor towards the machine
    let mut r = 1.9;
    while r > 1.7 {
        r -= 0.1e-3;
        let (_, fb) = p.step(&f, &command([0.0, r, z, PHI], [0.0, -0.1, 0.0, 0.0], true, k));
        k += 1;
        assert_ne!(fb.active_constraints & constraint_bits::FIXTURE, 0);
        let xb = fb.bucket_pose;
        assert!((xb[2] - 0.35).abs() < 1e-6, "wrist held where the tip is on the floor: {xb:?}");
        assert!((xb[1] - r).abs() < 1e-6, "slides with the handle along the floor");
        assert!(fb.coupling_force[2] > 0.0, "pushes the hand up");
        // the achievable velocity has no downward part
        assert!(p.trace().achievable_velocity[2].abs() < 1e-9);
    }
}

#[test]
fn object_fixture_keeps_the_tip_out_of_the_disc() {
    let m = Machine::jd47();
    let tip = |x: [f64; 4]| (x[1] - m.dh.a4_m * x[3].cos(), x[2] - m.dh.a4_m * x[3].sin());
    let start = [0.0, 1.9, 0.4, PHI];
    let (tr, tz) = tip(start);
    let obj = ObjectFixture { r_m: tr, z_m: tz - 0.25, radius_m: 0.15, swing_rad: 0.0, swing_half_width_rad: 0.5 };
    let cfg = PlannerConfig {
        coupling_target: CouplingTarget::Achievable,
        fixtures: FixtureConfig { trench: None, objects: vec![obj] },
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&cfg, &m).unwrap();
    let f = frame_at(&m, 1.9, 0.4, PHI, 1);
    let mut z = 0.4;
    let mut touched = false;
    for k in 1..3000u64 {
        z -= 0.1e-3;
        let (_, fb) = p.step(&f, &command([0.0, 1.9, z, PHI], [0.0, 0.0, -0.1, 0.0], true, k));
        let (br, bz) = tip(fb.bucket_pose);
        let d = (br - obj.r_m).hypot(bz - obj.z_m);
        assert!(d >= obj.radius_m - 1e-6, "tip inside the keep-out disc at k {k}: {d}");
        touched |= fb.active_constraints & constraint_bits::FIXTURE != 0;
    }
    assert!(touched);
}

#[test]
fn rate_mode_is_shaped_too() {
    // resolved rate mode: v_dc = v_h mapped (no position term); the same β scales it
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let f = frame_with_wrench(&m, &q, [0.0, -500.0, 0.0], 1);
    let run = |c: ShapingController| {
        let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
        let mut h = command([0.0; 4], [0.0, 0.0, -0.1, 0.0], true, 1);
        h.mode = henre_shared_types::MotionMode::Rate as u32;
        h.controller = c as u32;
        let (cmd, fb) = p.step(&f, &h);
        (cmd.velocity, fb.beta)
    };
    let (v_off, b_off) = run(ShapingController::Off);
    let (v_half, b_half) = run(ShapingController::Half);
    assert_eq!(b_off, [1.0, 1.0]);
    // β = 1 − 500 / (2500 √(0.1 / 0.5)) ≈ 0.553
    let want = 1.0 - 500.0 / (2500.0 * (0.1f64 / 0.5).sqrt());
    assert!((b_half[0] - want).abs() < 1e-6, "{b_half:?} vs {want}");
    for i in 1..3 {
        assert!((v_half[i] - want * v_off[i]).abs() < 1e-9, "{v_half:?} {v_off:?}");
    }
}

#[test]
fn load_cell_source_uses_the_load_cell_when_valid_else_the_estimate() {
    use henre_planner::ForceSource;
    let m = Machine::jd47();
    let q = joints_at(&m, 1.9, 0.4, PHI);
    let mut f = frame_with_wrench(&m, &q, [300.0, -1500.0, 80.0], 1);
    f.load_cell_n = [4000.0, -2500.0, 1200.0];
    let cfg = PlannerConfig {
        shaping: ShapingConfig { force_source: ForceSource::LoadCell, ..ShapingConfig::default() },
        ..PlannerConfig::default()
    };
    let x = [0.0, 1.9, 0.4, PHI];
    let mut p = Planner::new(&cfg, &m).unwrap();
    let (_, fb) = p.step(&f, &command(x, [0.0; 4], true, 1));
    let cell = henre_force::LoadCell::new(&m).stick_frame_force(&p.trace().measured_joints, &f.load_cell_n).unwrap();
    assert_eq!(fb.bucket_force, [cell[0], cell[1], p.trace().force_estimate[2]]);
    assert_eq!(p.trace().shaping_force, fb.bucket_force);
    // β_φ: the estimate's τ_φ moved to the wrist with the cell's force
    let tau = p.trace().force_estimate[2] + lever_moment(&m, &q, cell[0], cell[1]);
    assert!((p.trace().shaping_torque_nm - tau).abs() < 1e-9 * 4000.0, "τ {tau}");
    // the frame does not flag the load cell: the pressure estimate
    f.valid &= !henre_shared_types::sensor_bits::LOAD_CELL;
    let (_, fb) = p.step(&f, &command(x, [0.0; 4], true, 2));
    assert_eq!(fb.bucket_force, p.trace().force_estimate);
}

/// §7.5 in the planner: the bucket keeps moving out against a 5 kN tip force (work on the
/// environment, P′_e ≈ −1 kW) while the handle is still (P′_h = 0): the observer goes negative.
/// β2 acts only with PASSIVITY + FORCE_FEEDFORWARD: it reduces the rod speeds along the port
/// forces (a dissipation) and keeps V_s ≥ −ε; otherwise the command is unchanged.
fn pushing_run(flags: u32) -> (Planner, Vec<henre_shared_types::CylinderCommand>) {
    let m = Machine::jd47();
    let mut p = Planner::new(&PlannerConfig::default(), &m).unwrap();
    let mut out = Vec::new();
    for k in 0..200u64 {
        let r = 1.9 + 0.2e-3 * k as f64;
        let q = joints_at(&m, r, 0.4, PHI);
        let f = frame_with_wrench(&m, &q, [5000.0, 0.0, 0.0], k + 1);
        let mut h = command([0.0, 1.95, 0.4, PHI], [0.0; 4], true, k + 1);
        h.flags |= flags;
        out.push(p.step(&f, &h).0);
    }
    (p, out)
}

#[test]
fn planner_beta2_dissipates_the_environment_port_deficit_only_when_asked() {
    let ff = haptic_flags::FORCE_FEEDFORWARD;
    let both = ff | haptic_flags::PASSIVITY;
    let (off, c_off) = pushing_run(ff);
    let (on, c_on) = pushing_run(both);
    let (pas_only, c_pas) = pushing_run(haptic_flags::PASSIVITY);
    // off: the observer watches and goes negative (≈ −1 kW for ≈ 0.2 s, after the rate filter)
    assert!(off.passivity().min_energy_j() < -50.0, "{}", off.passivity().min_energy_j());
    assert_eq!(off.trace().beta2, 0.0);
    assert!(!off.trace().passivity_active);
    // PASSIVITY without the direct force term: no damping, same command as off
    assert_eq!(pas_only.trace().beta2, 0.0);
    assert!(c_pas.iter().zip(&c_off).all(|(a, b)| a.velocity == b.velocity));
    // on: β2 > 0, V_s ≥ −ε, and the reduction is a dissipation along the port forces
    assert!(on.trace().passivity_active && on.trace().beta2 > 0.0, "{:?}", on.trace());
    assert!(on.passivity().min_energy_j() >= -1e-6, "{}", on.passivity().min_energy_j());
    assert!(on.passivity().dissipated_j() > 50.0);
    let est = on.estimator().trace();
    let dv = on.trace().passivity_dv;
    let work: f64 = (1..4).map(|i| dv[i] * (est.hydraulic_force_n[i] - est.gravity_force_n[i])).sum();
    assert!(work < 0.0, "dv {dv:?}");
    let last = c_on.len() - 1;
    for i in 1..4 {
        assert!((c_on[last].velocity[i] - c_off[last].velocity[i] - dv[i]).abs() < 1e-12);
        assert!(c_on[last].velocity[i].abs() <= on.config().max_actuator_speed[i]);
    }
    // the swing is never touched, the positions are not changed by β2
    assert!(c_on.iter().zip(&c_off).all(|(a, b)| a.velocity[0] == b.velocity[0] && a.position == b.position));
}

/// One α for both sides (§7.5): the planner's default share of the deficit booked for the
/// handle is the haptic side's default `passivity.human_share`, so by default each side
/// dissipates its part once (no double damping); the planner never hands β2's rest to a handle
/// it does not drive.
#[test]
fn one_alpha_for_both_sides_by_default() {
    let planner = PlannerConfig::default().passivity;
    let haptic = henre_haptic::HapticConfig::default().passivity;
    assert_eq!(planner.human_share, haptic.human_share);
    assert_eq!(planner.human_share, 0.5);
    assert!(haptic.human_port_applied && !planner.observer_config().human_port_applied);
    assert!(!haptic.environment_port_applied && planner.observer_config().environment_port_applied);
}
