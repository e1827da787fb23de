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
//! - `reduced/dig-soil`, `hifi/dig-soil`: boom down into the soil crate's model (environment
//!   called every tick / every sub-step), from a pose 15 cm above the ground.
//! - `reduced/dig-cycle`, `hifi/dig-cycle`: one whole scripted dig cycle (`dig::run_dig`
//!   without log or plot: script, IK, cylinder loop, plant and soil), 14.7 s of simulated
//!   time per iteration — divide by 14.7 for the cost of a simulated second.
//!
//! Real-time factor = 1 s / (time per iteration).

use std::hint::black_box;

use criterion::{BenchmarkGroup, Criterion, criterion_group, criterion_main, measurement::WallTime};
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_shared_types::PlantInputs;
use henre_sim_plant::dig::{self, DigParams, DigRunOptions};
use henre_sim_plant::{Environment, Fidelity, NoEnvironment, Plant, PlantConfig, scenario};

fn bench_plant(
    g: &mut BenchmarkGroup<'_, WallTime>,
    name: &str,
    machine: &Machine,
    cfg: &PlantConfig,
    inputs: &[PlantInputs],
    make_env: &dyn Fn() -> Box<dyn Environment>,
) {
    let mut plant = Plant::new(cfg, machine, 7).expect("valid config");
    let start = plant.state();
    g.bench_function(name, |b| {
        b.iter(|| {
            plant.set_state(&start);
            let mut env = make_env();
            let mut acc = 0.0;
            for i in inputs {
                let (s, _) = plant.step(black_box(i), true, env.as_mut());
                acc += s.position[1];
            }
            black_box(acc)
        })
    });
}

fn bench(c: &mut Criterion) {
    let machine = Machine::jd47();
    let sine = scenario::lookup("boom-sine", &machine).expect("registered scenario");
    let inputs: Vec<PlantInputs> = (0..1000).map(|k| sine.at(k as f64 * 1e-3)).collect();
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

    let free = || Box::new(NoEnvironment) as Box<dyn Environment>;
    bench_plant(&mut g, "reduced/boom-sine", &machine, &PlantConfig::with_fidelity(Fidelity::Reduced), &inputs, &free);
    bench_plant(&mut g, "hifi/boom-sine", &machine, &PlantConfig::with_fidelity(Fidelity::Hifi), &inputs, &free);
    let mut five = PlantConfig::with_fidelity(Fidelity::Hifi);
    five.integration.substeps = 5;
    bench_plant(&mut g, "hifi_substeps_5/boom-sine", &machine, &five, &inputs, &free);

    let pose = TaskPose::new(0.0, 2.0, -0.2, 1.9);
    let start = machine.actuators_from_joints(&machine.inverse(&pose, ControlPoint::Distal).expect("reachable"));
    let dig: Vec<PlantInputs> = (0..1000)
        .map(|_| PlantInputs {
            spool_voltage: [6.0, 7.5, 6.0, 6.0],
            relief_voltage: 8.0,
            pump_speed: 1.0,
            enable: 1,
            ..PlantInputs::default()
        })
        .collect();
    let soil = henre_soil::Soil::new(&henre_soil::SoilConfig::default(), &machine).expect("default soil");
    let in_soil = || Box::new(soil.clone()) as Box<dyn Environment>;
    for fid in [Fidelity::Reduced, Fidelity::Hifi] {
        let mut cfg = PlantConfig::with_fidelity(fid);
        cfg.initial.actuators = Some(start);
        bench_plant(&mut g, &format!("{}/dig-soil", fid.name()), &machine, &cfg, &dig, &in_soil);
    }
    g.finish();

    let mut g = c.benchmark_group("dig_cycle");
    g.sample_size(10);
    let params = DigParams::default();
    let start = dig::start_actuators(&machine, &params).expect("default script");
    let options =
        DigRunOptions { duration_s: params.cycle_s(), log: None, plot: None, trench_plot: None, title: String::new() };
    for fid in [Fidelity::Reduced, Fidelity::Hifi] {
        let mut cfg = PlantConfig::with_fidelity(fid);
        cfg.initial.actuators = Some(start);
        let mut plant = Plant::new(&cfg, &machine, 7).expect("valid config");
        let state = plant.state();
        let mut soil = soil.clone();
        g.bench_function(format!("{}/dig-cycle", fid.name()), |b| {
            b.iter(|| {
                plant.set_state(&state);
                soil.reset();
                let s = dig::run_dig(&mut plant, &mut soil, &params, &options).expect("dig run");
                black_box(s.removed_m3)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
