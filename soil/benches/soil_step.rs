//! Cost of one soil step against a same-run baseline.
//!
//! `cargo bench -p henre-soil --bench soil_step -- --measurement-time 3 --warm-up-time 1`
//!
//! - `baseline/spring_damper`: one planar spring–damper force with a rotation (the least any
//!   impedance environment costs per step) — the same-run baseline for the ratio.
//! - `soil/free_air`: the tip above the ground (pass test, object tests, dump test), three planes.
//! - `soil/free_air_no_objects`: the same without buried planes.
//! - `soil/drag_in_soil`: a drag through the soil, cutting the profile, three buried planes.
//! - `soil/object_contact`: the tip pressed on a buried plane while in the soil.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_machine::Machine;
use henre_soil::{BuriedPlaneConfig, Soil, SoilConfig, TipKinematics};

fn config_with_objects() -> SoilConfig {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes = vec![
        BuriedPlaneConfig { r_m: 1.6, depth_m: 0.5, angle_rad: 0.3, length_m: 0.5, thickness_m: 0.1 },
        BuriedPlaneConfig { r_m: 2.2, depth_m: 0.45, angle_rad: -0.2, length_m: 0.6, thickness_m: 0.1 },
        BuriedPlaneConfig { r_m: 2.7, depth_m: 0.3, angle_rad: 0.0, length_m: 0.4, thickness_m: 0.1 },
    ];
    cfg
}

fn bench(c: &mut Criterion) {
    let dt = 1e-3;
    let mut g = c.benchmark_group("per_step");

    g.bench_function("baseline/spring_damper", |b| {
        let mut x = [0.0f64; 2];
        let mut k = 0u64;
        b.iter(|| {
            k += 1;
            let phi = black_box(2.0 + 1e-6 * (k % 1000) as f64);
            let (s, c) = phi.sin_cos();
            let v = black_box([-0.2, 0.01]);
            let e = [c * x[0] + s * x[1], -s * x[0] + c * x[1]];
            let f = [-1.5e5 * e[0] - 3e3 * v[0], -1.5e5 * e[1] - 6e3 * v[1]];
            x[0] += v[0] * dt;
            x[1] += v[1] * dt;
            black_box([c * f[0] - s * f[1], s * f[0] + c * f[1]])
        })
    });

    g.bench_function("soil/free_air", |b| {
        let mut soil = Soil::new(&config_with_objects(), &Machine::jd47()).unwrap();
        let tip = TipKinematics::new([0.0, 2.0, 0.2, 1.6], [0.0, -0.2, 0.0, 0.0]);
        b.iter(|| black_box(soil.step(black_box(&tip), dt)))
    });

    g.bench_function("soil/free_air_no_objects", |b| {
        let mut soil = Soil::new(&SoilConfig::default(), &Machine::jd47()).unwrap();
        let tip = TipKinematics::new([0.0, 2.0, 0.2, 1.6], [0.0, -0.2, 0.0, 0.0]);
        b.iter(|| black_box(soil.step(black_box(&tip), dt)))
    });

    g.bench_function("soil/drag_in_soil", |b| {
        let mut soil = Soil::new(&config_with_objects(), &Machine::jd47()).unwrap();
        let mut r = 2.9;
        b.iter(|| {
            // Drag inwards 0.2 m/s at 15 cm depth; wrap round and reset when the reach is used.
            r -= 0.2 * dt;
            if r < 1.0 {
                r = 2.9;
                soil.reset();
            }
            let tip = TipKinematics::new([0.0, r, -0.506, 1.9], [0.0, -0.2, 0.0, 0.0]);
            black_box(soil.step(black_box(&tip), dt))
        })
    });

    g.bench_function("soil/object_contact", |b| {
        let mut soil = Soil::new(&config_with_objects(), &Machine::jd47()).unwrap();
        // Top of plane 2 is at z = −0.356 − 0.3 = −0.656 at r = 2.7; press 2 cm into it.
        let down = TipKinematics::new([0.0, 2.7, -0.676, 1.9], [0.0, 0.0, 0.0, 0.0]);
        for k in 0..200 {
            let z = -0.356 - (0.32 * k as f64 / 200.0);
            soil.step(&TipKinematics::new([0.0, 2.7, z, 1.9], [0.0, 0.0, -0.32 / 0.2, 0.0]), dt);
        }
        b.iter(|| black_box(soil.step(black_box(&down), dt)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
