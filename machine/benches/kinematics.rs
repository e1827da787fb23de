//! Per-call cost of the kinematics used on the 1 kHz path, each against a baseline measured in
//! the same run (the ratio is what BENCHMARKS.md reports).
//!
//! `cargo bench -p henre-machine --bench kinematics -- --measurement-time 3 --warm-up-time 1`
//!
//! - `baseline/trig8`: the eight sin/cos evaluations of §3.2.2 (four `sin_cos`), the floor of
//!   any forward kinematics.
//! - `baseline/nalgebra_inverse4`: a general 4×4 inverse (`Matrix4::try_inverse`).
//! - `fk_jacobian_inverse`: forward kinematics + cylindrical Jacobian + its closed-form inverse
//!   as a 4×4 matrix (target ≤ 1 µs).
//! - `fk_jacobian_joint_velocity`: the same with the inverse applied to one task velocity (what
//!   a controller needs).
//! - `constrained_ik/closed`: closed-form constrained IK over a mix of targets inside and
//!   outside the workspace (target ≤ 2 µs).
//! - `constrained_ik/gradient_8it`: weighted projected descent at the default 1 kHz budget of 8
//!   iterations, warm start included (target ≤ 20 µs).
//! - `constrained_ik/gradient_8it_cold`: the descent alone from mid-range joints every call (no
//!   warm start), so the whole budget is spent — the per-call upper figure.
//! - `constrained_velocity`: the constrained velocity map with an active limit.
//! - `cylinders/actuators_and_jacobian`: joint → cylinder lengths and ∂y/∂θ (four-bar included).

use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_machine::{ControlPoint, GradientIk, GradientIkConfig, Machine, TaskPose, constraint_bits};
use nalgebra::Matrix4;

/// Poses spread over the joint range (inside the limits).
fn joint_set(m: &Machine) -> Vec<[f64; 4]> {
    let l = m.limits;
    (0..64)
        .map(|k| {
            let f = |i: usize, s: f64| l.min[i] + (l.max[i] - l.min[i]) * ((k as f64 * s).sin() * 0.5 + 0.5);
            [f(0, 0.37), f(1, 0.71), f(2, 1.13), f(3, 1.57)]
        })
        .collect()
}

/// Targets: half reachable, half outside (beyond reach, above, below, behind r_min).
fn target_set(m: &Machine) -> Vec<TaskPose> {
    let mut v: Vec<TaskPose> = joint_set(m).iter().step_by(2).map(|q| m.forward(q, ControlPoint::Proximal)).collect();
    for k in 0..32 {
        let a = k as f64 * 0.41;
        v.push(TaskPose::new(
            0.1 * a.sin(),
            1.2 + 1.6 * a.cos(),
            0.4 + 2.4 * (1.3 * a).sin(),
            FRAC_PI_2 + 0.8 * a.cos(),
        ));
    }
    v
}

fn bench(c: &mut Criterion) {
    let m = Machine::jd47();
    let joints = joint_set(&m);
    let targets = target_set(&m);
    let mut g = c.benchmark_group("kinematics");

    g.bench_function("baseline/trig8", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % joints.len();
            let q = black_box(&joints[k]);
            let a = q[0].sin_cos();
            let b2 = q[1].sin_cos();
            let c23 = (q[1] + q[2]).sin_cos();
            let c24 = (q[1] + q[2] + q[3]).sin_cos();
            black_box((a, b2, c23, c24))
        })
    });

    g.bench_function("baseline/nalgebra_inverse4", |b| {
        let mats: Vec<Matrix4<f64>> = joints.iter().map(|q| m.jacobian(q, ControlPoint::Distal).matrix()).collect();
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % mats.len();
            black_box(black_box(&mats[k]).try_inverse())
        })
    });

    g.bench_function("fk_jacobian_inverse", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % joints.len();
            let (pose, jac) = m.forward_and_jacobian(black_box(&joints[k]), ControlPoint::Distal);
            black_box((pose, pose.cartesian(), jac.inverse()))
        })
    });

    g.bench_function("fk_jacobian_joint_velocity", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % joints.len();
            let (pose, jac) = m.forward_and_jacobian(black_box(&joints[k]), ControlPoint::Distal);
            black_box((pose, jac.joint_velocity(black_box(&[0.01, -0.1, 0.05, 0.2]))))
        })
    });

    g.bench_function("constrained_ik/closed", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(m.constrained_inverse(black_box(&targets[k]), ControlPoint::Proximal))
        })
    });

    g.bench_function("constrained_ik/closed_distal", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(m.constrained_inverse(black_box(&targets[k]), ControlPoint::Distal))
        })
    });

    g.bench_function("constrained_ik/gradient_8it", |b| {
        let mut ik = GradientIk::new(GradientIkConfig::default()).unwrap();
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(ik.solve(&m, black_box(&targets[k]), ControlPoint::Distal))
        })
    });

    g.bench_function("constrained_ik/gradient_8it_cold", |b| {
        // the descent alone from mid-range joints each call: all 8 iterations are used
        let ik =
            GradientIk::new(GradientIkConfig { warm_start_closed_form: false, ..GradientIkConfig::default() }).unwrap();
        let l = m.limits;
        let mid = [0.0, 0.5 * (l.min[1] + l.max[1]), 0.5 * (l.min[2] + l.max[2]), 0.5 * (l.min[3] + l.max[3])];
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % targets.len();
            black_box(ik.descend(&m, black_box(&targets[k]), ControlPoint::Distal, mid, 0))
        })
    });

    g.bench_function("constrained_velocity", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % joints.len();
            black_box(m.constrained_joint_velocity(
                black_box(&joints[k]),
                black_box(&[0.0, 0.1, -0.05, 0.0]),
                ControlPoint::Proximal,
                constraint_bits::STICK_MAX,
            ))
        })
    });

    g.bench_function("cylinders/actuators_and_jacobian", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % joints.len();
            let q = black_box(&joints[k]);
            black_box((m.actuators_and_jacobian(q), m.swing_cylinders(q[0])))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
