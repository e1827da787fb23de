//! Diagnosing a 60 s, 1 kHz log against the full effect library (issue 8: ≤ 10 s on the 2-core
//! machine, both cores used), with one plain multiple-shooting replay of the same log as the
//! same-run baseline. `cargo bench -p henre-gap --bench diagnose`.

use criterion::{Criterion, criterion_group, criterion_main};
use henre_gap::diagnose::DiagnoseOptions;
use henre_gap::replay::{Replayer, windows};
use henre_gap::{Data, diagnose, load};
use henre_machine::Machine;
use henre_sim_plant::Effects;

fn bench(c: &mut Criterion) {
    let m = Machine::jd47();
    let dir = std::env::temp_dir().join(format!("henre-gap-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut e = Effects::none();
    e.apply_spec("friction=coulomb_n:2500;bv_extend_ns_m:20000;bv_retract_ns_m:25000").unwrap();
    let mut plant = henre_gap::synth::real_config(&e);
    plant.set_effects(&{
        let mut x = e;
        x.enable(henre_sim_plant::EffectId::SensorNoise, true);
        x
    });
    let log = dir.join("real-60s.csv");
    henre_gap::synth::run_scenario("excite-60", &plant, &m, 3, &log).unwrap();
    let trace = load(&log, &m).unwrap();
    assert!(trace.duration_s() > 59.0 && (trace.rate_hz - 1000.0).abs() < 1.0);
    let opts = DiagnoseOptions::default();
    let mut g = c.benchmark_group("gap");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(20));
    g.warm_up_time(std::time::Duration::from_secs(1));
    g.bench_function("baseline/one_replay_60s", |b| {
        let scales = trace.scales();
        let ws = windows(&trace, opts.window_s, 0, trace.len());
        b.iter(|| {
            let mut rep = Replayer::new(&opts.sim, &opts.sim_effects, &m).unwrap();
            std::hint::black_box(rep.residual(&trace, &ws, &scales).nrmse(&scales))
        })
    });
    g.bench_function("diagnose_60s_full_library", |b| {
        b.iter(|| {
            let data = Data::new(trace.clone(), None, opts.train_fraction, "real", None);
            let (d, _) = diagnose(&data, &m, &opts).unwrap();
            std::hint::black_box(d.heldout_nrmse_after)
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
