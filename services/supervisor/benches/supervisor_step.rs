//! One whole supervisor cycle (4 actuators + flow limiter + ELS/MWMF + relief map; also with the
//! overrunning-load preset) against a
//! same-run baseline: validating the two input samples, the first thing any consumer of them
//! must do. Run:
//! `cargo bench -p henre-supervisor --bench supervisor_step -- --measurement-time 3 --warm-up-time 1`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_machine::Machine;
use henre_machine::linkage::CylinderId;
use henre_shared_types::{CylinderCommand, CylinderMode, SampleHeader, SensorFrame, ServiceId, sensor_bits};
use henre_supervisor::config::SupervisorConfig;
use henre_supervisor::supervisor::Supervisor;

fn inputs(machine: &Machine, k: u64) -> (SensorFrame, CylinderCommand) {
    let mid = |id| {
        let c = machine.cylinder(id);
        0.5 * (c.min_length_m + c.max_length_m)
    };
    let t = (k % 10_000) as f64 * 1e-3;
    let y = [0.1 * t.sin(), mid(CylinderId::Boom), mid(CylinderId::Stick), mid(CylinderId::Bucket)];
    let frame = SensorFrame {
        header: SampleHeader { seq: k + 1, ..SampleHeader::new(ServiceId::ValveIo) },
        position: y,
        cap_pressure_pa: [4e6, 6e6, 3e6, 2e6],
        rod_pressure_pa: [1e6, 2e6, 5e6, 1.5e6],
        spool_position_m: [0.0; 4],
        supply_pressure_pa: 8e6,
        load_sense_pressure_pa: 6e6,
        pump_flow_m3s: 20e-3 / 60.0,
        oil_temperature_c: 40.0,
        load_cell_n: [0.0; 3],
        valid: sensor_bits::ALL,
        enable_line: 1,
    };
    let cmd = CylinderCommand {
        header: SampleHeader { seq: k + 1, ..SampleHeader::new(ServiceId::Planner) },
        position: [y[0] + 0.01, y[1] + 0.002 * t.cos(), y[2] - 0.003, y[3] + 0.001],
        velocity: [0.2 * t.cos(), 0.03, -0.02 * t.sin(), 0.01],
        mode: [CylinderMode::Position as u32; 4],
    };
    (frame, cmd)
}

fn bench(c: &mut Criterion) {
    let machine = Machine::jd47();
    // Pre-computed inputs, cycled, so both benchmarks read the same data.
    let data: Vec<(SensorFrame, CylinderCommand)> = (0..1024).map(|k| inputs(&machine, k)).collect();
    let mut g = c.benchmark_group("supervisor");
    let mut k = 0usize;
    g.bench_function("baseline_validate_inputs", |b| {
        b.iter(|| {
            let (f, cmd) = &data[k & 1023];
            k += 1;
            black_box(f.validate().is_ok() && cmd.validate().is_ok())
        })
    });
    let mut s = Supervisor::new(&SupervisorConfig::default(), &machine).expect("supervisor");
    let mut k = 0usize;
    g.bench_function("step_els_mwmf_limiter", |b| {
        b.iter(|| {
            let (f, cmd) = &data[k & 1023];
            k += 1;
            black_box(s.step(black_box(f), black_box(cmd)))
        })
    });
    let preset = SupervisorConfig::default().with_overrunning_load_preset();
    let mut s = Supervisor::new(&preset, &machine).expect("supervisor");
    let mut k = 0usize;
    g.bench_function("step_overrunning_load_preset", |b| {
        b.iter(|| {
            let (f, cmd) = &data[k & 1023];
            k += 1;
            black_box(s.step(black_box(f), black_box(cmd)))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
