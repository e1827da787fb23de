//! Cost of one simulated second (1000 ticks of 1 ms) of the plant against a same-run baseline,
//! single-threaded. Run:
//! `cargo bench -p henre-sim-plant --bench plant_step -- --measurement-time 3 --warm-up-time 1`
//!
//! - `baseline/kinematics`: 1000 × forward kinematics + Jacobian of the tip and the cylinder
//!   lengths (`Machine::forward_and_jacobian` + `actuators_from_joints`) — the least any plant
//!   that reports a pose does per tick. The ratios in docs/benchmarks/plant.md are to this.
//! - `reduced/boom-sine`: the reduced plant (V-HEnRE) on the boom sine scenario.
//! - `hifi/boom-sine`: the hifi plant (every effect, 10 sub-steps/ms) on the same scenario.
//! - `hifi_substeps_5/boom-sine`: the hifi plant at 5 sub-steps/ms.
//!
//! Real-time factor = 1 s / (time per iteration).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_machine::{ControlPoint, Machine};
use henre_shared_types::PlantInputs;
use henre_sim_plant::scenario;
use henre_sim_plant::{Fidelity, NoEnvironment, Plant, PlantConfig};

fn inputs(machine: &Machine) -> Vec<PlantInputs> {
    let s = scenario::lookup("boom-sine", machine).expect("registered scenario");
    (0..1000).map(|k| s.at(k as f64 * 1e-3)).collect()
}

fn bench(c: &mut Criterion) {
    let machine = Machine::jd47();
    let inputs = inputs(&machine);
    let mut g = c.benchmark_group("plant_1s");
    g.sample_size(20);

    g.bench_function("baseline/kinematics", |b| {
        let mut q = [0.0, 0.3, -1.3, -1.0];
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..1000 {
                q[1] = 0.3 + 1e-4 * k as f64;
                let (p, j) = machine.forward_and_jacobian(black_box(&q), ControlPoint::Distal);
                let a = machine.actuators_from_joints(&q);
                acc += p.r + j.radius_m + a[1] + a[3];
            }
            black_box(acc)
        })
    });

    let mut run = |name: &str, cfg: PlantConfig| {
        let mut plant = Plant::new(&cfg, &machine, 7).expect("valid config");
        let start = plant.state();
        g.bench_function(name, |b| {
            b.iter(|| {
                plant.set_state(&start);
                let mut env = NoEnvironment;
                let mut acc = 0.0;
                for i in &inputs {
                    let (s, _) = plant.step(black_box(i), true, &mut env);
                    acc += s.position[1];
                }
                black_box(acc)
            })
        });
    };
    run("reduced/boom-sine", PlantConfig::with_fidelity(Fidelity::Reduced));
    run("hifi/boom-sine", PlantConfig::with_fidelity(Fidelity::Hifi));
    let mut five = PlantConfig::with_fidelity(Fidelity::Hifi);
    five.integration.substeps = 5;
    run("hifi_substeps_5/boom-sine", five);
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
