//! Cost of the haptic service's 1 kHz work against a same-run baseline (validating the two
//! samples of a cycle: `HapticFeedback::validate` + `HapticCommand::validate`, the least any
//! consumer of them does):
//! - `interface_step`: `offer_feedback` + `HapticInterface::step` (mapping, force, passivity on);
//! - `operator_cycle`: the simulated operator's `read` + `display` around the interface step;
//! - `udp_decode` / `udp_bridge_accept`: one pose datagram parsed / filtered.
//!
//! `cargo bench -p henre-haptic --bench haptic_step -- --measurement-time 3 --warm-up-time 1`

use std::hint::black_box;
use std::net::SocketAddr;

use criterion::{Criterion, criterion_group, criterion_main};
use henre_haptic::device::{DeviceSample, HapticDevice, buttons};
use henre_haptic::operator::{OperatorConfig, SimulatedOperator};
use henre_haptic::udp::{BridgeConfig, PosePacket, UdpBridge, decode_pose, encode_pose};
use henre_haptic::{HapticConfig, HapticInterface};
use henre_shared_types::{HapticFeedback, SampleHeader, ServiceId};

fn feedback(k: usize) -> HapticFeedback {
    let a = k as f64 * 1e-3;
    HapticFeedback {
        header: SampleHeader { seq: k as u64 + 1, ..SampleHeader::new(ServiceId::Planner) },
        coupling_force: [100.0 * a.sin(), 8000.0 * a.cos(), -3000.0, 50.0],
        bucket_pose: [0.0, 2.0 + 0.1 * a.sin(), 0.2, 1.2],
        bucket_force: [8000.0, -3000.0, 100.0],
        beta: [0.8, 1.0],
        ..HapticFeedback::default()
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("haptic");
    let fbs: Vec<HapticFeedback> = (0..1024).map(feedback).collect();
    let samples: Vec<DeviceSample> = (0..1024)
        .map(|k| {
            let a = k as f64 * 1e-3;
            DeviceSample {
                pose: [0.01 * a.sin(), 0.02 * a.cos(), -0.01, 0.1],
                velocity: [f64::NAN; 4],
                buttons: buttons::ENGAGE,
                valid: true,
                task_space: false,
            }
        })
        .collect();
    let mut hc = HapticConfig { force_feedforward: true, ..Default::default() };
    hc.passivity.enabled = true;
    let mut iface = HapticInterface::new(&hc).unwrap();
    let mut k = 0usize;
    let mut t = 0.0;
    let cmd = iface.step(&samples[0], 0.0).command;
    g.bench_function("baseline_validate", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            black_box(fbs[k].validate().is_ok()) & black_box(black_box(&cmd).validate().is_ok())
        })
    });
    g.bench_function("interface_step", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            t += 1e-3;
            iface.offer_feedback(&fbs[k], t);
            black_box(iface.step(&samples[k], t))
        })
    });
    let mut person = SimulatedOperator::new(&OperatorConfig { seed: 3, ..Default::default() }, &hc.mapping).unwrap();
    let mut iface2 = HapticInterface::new(&hc).unwrap();
    let mut t2 = 0.0;
    g.bench_function("operator_cycle", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            t2 += 1e-3;
            iface2.offer_feedback(&fbs[k], t2);
            let s = person.read(t2);
            let out = iface2.step(&s, t2);
            person.display(&out.display, t2);
            black_box(out.command.task_position[1])
        })
    });
    let pkts: Vec<[u8; 100]> = (0..1024u32)
        .map(|i| {
            encode_pose(&PosePacket {
                sequence: i + 1,
                timestamp_us: i as u64 * 1000,
                pose: [0.01, 0.02, 0.03, 0.4],
                velocity: [f64::NAN; 4],
                buttons: 1,
            })
        })
        .collect();
    g.bench_function("udp_decode", |b| {
        b.iter(|| {
            k = (k + 1) & 1023;
            black_box(decode_pose(black_box(&pkts[k])).is_ok())
        })
    });
    let peer = SocketAddr::from(([127, 0, 0, 1], 47111));
    let mut br = UdpBridge::new(BridgeConfig { peer, timeout_s: 1e9, max_latency_s: 1e9 });
    let mut seq = 0u32;
    let mut tb = 0.0;
    g.bench_function("udp_bridge_accept", |b| {
        b.iter(|| {
            seq = seq.wrapping_add(1);
            tb += 1e-3;
            let p = encode_pose(&PosePacket {
                sequence: seq,
                timestamp_us: (tb * 1e6) as u64,
                pose: [0.01; 4],
                velocity: [f64::NAN; 4],
                buttons: 1,
            });
            black_box(br.accept(peer, &p, tb).is_some())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
