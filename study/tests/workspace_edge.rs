//! Fig. 7.15 on the closed loop (planner → supervisor → valve-io gate → reduced plant), with
//! the default coupling to the measured bucket: the handle goes 0.7 m beyond the reach and then
//! down; the bucket runs along the workspace edge and the coupling force points back to it.

use henre_closed_loop::{ClosedLoop, LoopConfig, SourceCommand};
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_shared_types::{HapticCommand, MotionMode, SampleHeader, ServiceId, haptic_flags};
use henre_sim_plant::{Fidelity, NoEnvironment, PlantConfig};

#[test]
fn outside_the_workspace_the_bucket_runs_along_the_edge_and_the_force_points_back() {
    let m = Machine::jd47();
    let phi = 1.2;
    let q0 = m.constrained_inverse(&TaskPose::new(0.0, 2.2, 0.4, phi), ControlPoint::Proximal).unwrap().joints;
    let mut plant = PlantConfig::with_fidelity(Fidelity::Reduced);
    plant.initial.actuators = Some(m.actuators_from_joints(&q0));
    let cfg = LoopConfig { plant, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&cfg, &m, 1).unwrap();
    let mut env = NoEnvironment;
    // handle: 1 s still, out to r = 2.9 m at 0.2 m/s, then down to z = −0.3 m at 0.1 m/s
    let handle = |t: f64| -> ([f64; 4], [f64; 4]) {
        let t1 = 1.0;
        let t2 = t1 + 0.7 / 0.2;
        if t < t1 {
            ([0.0, 2.2, 0.4, phi], [0.0; 4])
        } else if t < t2 {
            ([0.0, 2.2 + 0.2 * (t - t1), 0.4, phi], [0.0, 0.2, 0.0, 0.0])
        } else {
            let z = (0.4 - 0.1 * (t - t2)).max(-0.3);
            ([0.0, 2.9, z, phi], [0.0, 0.0, if z > -0.3 { -0.1 } else { 0.0 }, 0.0])
        }
    };
    let mut path = Vec::new();
    for k in 0..16_000u64 {
        let mut cmd = |t: f64, _: &_, _: &_| {
            let (x, v) = handle(t);
            SourceCommand::Task(HapticCommand {
                header: SampleHeader::new(ServiceId::Haptic),
                task_position: x,
                task_velocity: v,
                mode: MotionMode::Position as u32,
                flags: haptic_flags::ENGAGED,
                ..HapticCommand::default()
            })
        };
        let s = *cl.step_with(&mut cmd, &mut env);
        let t = s.time_s;
        if t > 6.0 && k % 100 == 0 {
            let fb = s.feedback;
            let (x_h, _) = handle(t);
            let x_m = fb.bucket_pose;
            // the force points from the handle back towards the bucket, inwards
            let e = [x_h[1] - x_m[1], x_h[2] - x_m[2]];
            assert!(fb.coupling_force[1] * e[0] + fb.coupling_force[2] * e[1] < 0.0, "t {t}: {fb:?}");
            assert!(fb.coupling_force[1] < 0.0, "t {t}");
            assert_ne!(fb.active_constraints, 0, "t {t}: on the edge");
            path.push((x_m[1], x_m[2]));
        }
    }
    assert_eq!(cl.faults().planner, 0);
    let d = |(r, z): (f64, f64)| (r - m.dh.a1_m).hypot(z);
    let (first, last) = (path[0], *path.last().unwrap());
    assert!(first.1 - last.1 > 0.4, "the bucket follows down along the edge: {first:?} → {last:?}");
    for &p in &path {
        assert!((d(p) - d(first)).abs() < 0.03, "{p:?} off the edge ({} vs {})", d(p), d(first));
        assert!(p.0 < 2.6, "never beyond the reach: {p:?}");
    }
}
