//! Planner cycle cost (measure + pressure-based F̂_e + constrained IK + constrained velocity
//! mapping + impedance shaping ("full": β from F̂_e every cycle) +
//! coupling with feed-forward and saturation; one variant adds a trench and an object fixture) against a
//! same-run baseline: validating the two input samples and the measured joints
//! (`SensorFrame::validate` + `HapticCommand::validate` + `joints_from_actuators`), the least
//! any consumer of them does.
//!
//! `cargo bench -p henre-planner --bench planner_step -- --measurement-time 3 --warm-up-time 1`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_planner::{FixtureConfig, IkMethod, ObjectFixture, Planner, PlannerConfig, TrenchFixture};
use henre_shared_types::{
    HapticCommand, MotionMode, SampleHeader, SensorFrame, ServiceId, ShapingController, haptic_flags, sensor_bits,
};

/// 1024 (frame, command) pairs along the Arc of SPEC §4 (wrist, φ = 1.2 rad), the measured
/// pose lagging the command by 5 mm.
fn inputs(m: &Machine) -> Vec<(SensorFrame, HapticCommand)> {
    (0..1024)
        .map(|k| {
            let a = std::f64::consts::FRAC_PI_2 * k as f64 / 1024.0;
            let (r, z) = (1.70 + 0.40 * a.cos(), 0.20 + 0.40 * a.sin());
            let phi = 1.2;
            let q = m
                .constrained_inverse(&TaskPose::new(0.0, r - 0.005, z, phi), ControlPoint::Proximal)
                .expect("finite")
                .joints;
            let f = SensorFrame {
                header: SampleHeader { seq: k + 1, ..SampleHeader::new(ServiceId::ValveIo) },
                position: m.actuators_from_joints(&q),
                cap_pressure_pa: [0.0, 9e6, 7e6, 6e6],
                rod_pressure_pa: [0.0, 1e6, 2e6, 1e6],
                valid: sensor_bits::ALL,
                enable_line: 1,
                ..SensorFrame::default()
            };
            let h = HapticCommand {
                header: SampleHeader { seq: k + 1, ..SampleHeader::new(ServiceId::Haptic) },
                task_position: [0.0, r, z, phi],
                task_velocity: [0.0, -0.1 * a.sin(), 0.1 * a.cos(), 0.0],
                mode: MotionMode::Position as u32,
                controller: ShapingController::Full as u32,
                flags: haptic_flags::ENGAGED | haptic_flags::FORCE_FEEDFORWARD | haptic_flags::PASSIVITY,
                ..HapticCommand::default()
            };
            (f, h)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = Machine::jd47();
    let data = inputs(&m);
    let mut g = c.benchmark_group("planner");
    let mut i = 0usize;
    g.bench_function("baseline_validate_and_measure", |b| {
        b.iter(|| {
            let (f, h) = &data[i & 1023];
            i += 1;
            let ok = f.validate().is_ok() && h.validate().is_ok();
            black_box((ok, m.joints_from_actuators(black_box(&f.position))))
        })
    });
    let fixtures = FixtureConfig {
        trench: Some(TrenchFixture {
            floor_z_m: -0.2,
            r_ref_m: 2.0,
            grade: 0.05,
            swing_rad: 0.0,
            swing_half_width_rad: 0.5,
        }),
        objects: vec![ObjectFixture { r_m: 1.9, z_m: 0.1, radius_m: 0.1, swing_rad: 0.0, swing_half_width_rad: 0.5 }],
    };
    for (name, ik, fx) in [
        ("step_gradient_ik", IkMethod::Gradient, FixtureConfig::default()),
        ("step_gradient_ik_fixtures", IkMethod::Gradient, fixtures),
        ("step_closed_form_ik", IkMethod::ClosedForm, FixtureConfig::default()),
    ] {
        let cfg = PlannerConfig { ik, fixtures: fx, ..PlannerConfig::default() };
        let mut p = Planner::new(&cfg, &m).expect("default config");
        // synchronise first so the benchmark measures the tracking cycle
        for (f, h) in data.iter().take(64) {
            p.step(f, h);
        }
        let mut j = 0usize;
        g.bench_function(name, |b| {
            b.iter(|| {
                let (f, h) = &data[j & 1023];
                j += 1;
                black_box(p.step(black_box(f), black_box(h)))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
