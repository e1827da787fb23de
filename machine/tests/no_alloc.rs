//! The per-cycle functions allocate nothing (counting global allocator, this thread only).

#![allow(clippy::needless_range_loop)]

use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;

use henre_machine::{ControlPoint, GradientIk, GradientIkConfig, Machine, TaskPose, constraint_bits};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn per_cycle_functions_do_not_allocate() {
    let m = Machine::jd47();
    let mut ik = GradientIk::new(GradientIkConfig::default()).unwrap();
    let valve = m.valves[1];
    let targets: Vec<TaskPose> = (0..200)
        .map(|k| {
            let a = k as f64 * 0.37;
            TaskPose::new(0.2 * a.sin(), 1.2 + 1.6 * a.cos(), 0.3 + 2.2 * (1.3 * a).sin(), FRAC_PI_2 + a.cos())
        })
        .collect();
    assert!(henre_alloc_counter::counter_works());
    let n = allocations_during(|| {
        for (k, t) in targets.iter().enumerate() {
            for p in [ControlPoint::Proximal, ControlPoint::Distal] {
                let c = m.constrained_inverse(t, p).unwrap();
                let g = ik.solve(&m, t, p).unwrap();
                let (pose, jac) = m.forward_and_jacobian(&g.joints, p);
                black_box((
                    pose.cartesian(),
                    jac.inverse(),
                    jac.joint_velocity(&[0.0, 0.1, 0.0, 0.0]),
                    jac.joint_torques(&[1.0; 4]),
                ));
                black_box(m.inverse(&c.pose, p).ok());
                black_box(m.constrained_joint_velocity(
                    &c.joints,
                    &[0.01, -0.1, 0.05, 0.1],
                    p,
                    constraint_bits::STICK_MAX,
                ));
                let (y, d) = m.actuators_and_jacobian(&c.joints);
                black_box((
                    m.joints_from_actuators(&y).ok(),
                    d,
                    m.actuator_jacobian(&c.joints),
                    m.swing_cylinders(c.joints[0]),
                ));
                black_box(m.joint_torques_from_actuator_forces(&c.joints, &[1.0; 4]));
                black_box((m.gravity_torques(&c.joints), m.bucket_pins(&c.joints)));
            }
            let x = (k as f64 - 100.0) * 1e-4;
            black_box((valve.spool_from_voltage(6.0 + x * 1e3), valve.nominal_flow(x), valve.spool_for_flow(x * 1e-2)));
            black_box((valve.orifice_flow(x, 2.0e6), valve.compensated_flow(x, 0.5e6), valve.voltage_from_spool(x)));
        }
    });
    assert_eq!(n, 0, "a per-cycle function allocated {n} times");
}
