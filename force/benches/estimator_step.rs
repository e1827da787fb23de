//! Cost of one pressure-based force estimate (Eq. 5.36–5.38) — part of the ≤ 20 µs planner
//! cycle — against a same-run baseline: the machine's forward kinematics and Jacobian at the
//! same pose (`Machine::forward_and_jacobian`), the least any consumer of the pose computes.
//!
//! `cargo bench -p henre-force --bench estimator_step -- --measurement-time 3 --warm-up-time 1`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_force::{BucketForceEstimator, EstimatorConfig, ForceParams, FrictionParams};
use henre_machine::{ControlPoint, Machine};
use henre_shared_types::{SensorFrame, sensor_bits};

fn bench(c: &mut Criterion) {
    let m = Machine::jd47();
    let fr = FrictionParams {
        bv_extend_ns_m: 2500.0,
        bv_retract_ns_m: 3500.0,
        bq_extend_ns2_m2: 1.5e4,
        bq_retract_ns2_m2: 2e4,
    };
    let params = ForceParams::from_machine(&m, [fr; 3]);
    let mut est = BucketForceEstimator::new(&m, &params, &EstimatorConfig::default()).expect("valid");
    // 1024 poses along a drag, with pressures and rates that vary
    let data: Vec<([f64; 4], [f64; 4], SensorFrame)> = (0..1024)
        .map(|k| {
            let a = k as f64 / 1024.0;
            let q = [0.0, 0.3 + 0.4 * a, -1.6 + 0.5 * a, -1.2 + 0.3 * a];
            let rates = [0.0, 0.02 - 0.04 * a, -0.03 + 0.05 * a, 0.01];
            let f = SensorFrame {
                cap_pressure_pa: [0.0, 4e6 + 2e6 * a, 3e6, 2e6 + 1e6 * a],
                rod_pressure_pa: [0.0, 1e6, 2e6 - 1e6 * a, 1.5e6],
                valid: sensor_bits::ALL,
                ..SensorFrame::default()
            };
            (q, rates, f)
        })
        .collect();
    let mut g = c.benchmark_group("force");
    let mut i = 0usize;
    g.bench_function("baseline_forward_and_jacobian", |b| {
        b.iter(|| {
            let (q, _, _) = &data[i & 1023];
            i += 1;
            black_box(m.forward_and_jacobian(black_box(q), ControlPoint::Distal))
        })
    });
    let mut j = 0usize;
    g.bench_function("estimate", |b| {
        b.iter(|| {
            let (q, r, f) = &data[j & 1023];
            j += 1;
            black_box(est.estimate(black_box(f), black_box(q), black_box(r)))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
