//! Zero heap allocations in the 1 kHz paths after construction — the interface step, the
//! simulated operator, the scripted device, the UDP parser/bridge and the UDP socket backend —
//! counted by a global allocator wrapper (only on this test's thread).

mod common;

use std::net::SocketAddr;

use common::{GROUND_Z_M, Object, ToyMachine};
use henre_haptic::config::ModeName;
use henre_haptic::device::{DeviceSample, HapticDevice, ScriptedDevice};
use henre_haptic::operator::{OperatorConfig, SimulatedOperator};
use henre_haptic::paths::ScriptedPath;
use henre_haptic::udp::{BridgeConfig, PosePacket, TestPeer, UdpBridge, UdpDevice, UdpDeviceConfig, encode_pose};
use henre_haptic::{HapticConfig, HapticInterface};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn the_counter_counts() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
}

#[test]
fn operator_and_interface_cycles_never_allocate() {
    for mode in [ModeName::Position, ModeName::Rate] {
        let mut hc = HapticConfig { mode, force_feedforward: true, ..Default::default() };
        hc.passivity.enabled = true;
        let mut iface = HapticInterface::new(&hc).unwrap();
        let mut o = OperatorConfig { seed: 2, skill: 0.9, ..Default::default() };
        o.task.cycles = 1;
        let mut person = SimulatedOperator::new(&o, &hc.mapping).unwrap();
        let mut m = ToyMachine::new([0.0, 2.1, 0.6, 1.2]);
        m.object = Some(Object { r_min: 2.2, r_max: 2.3, z_top: GROUND_Z_M - 0.08 });
        let mut fb = m.feedback(&Default::default());
        let n = allocations_during(|| {
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                iface.offer_feedback(&fb, t);
                let mut s = person.read(t);
                if k % 997 == 0 {
                    s.pose[1] = f64::NAN; // fault path
                }
                let out = iface.step(&s, t);
                m.step(&out.command, 1e-3);
                fb = m.feedback(&out.command);
                if k % 1999 == 0 {
                    fb.coupling_force[2] = f64::NAN; // rejected feedback
                }
                person.display(&out.display, t);
            }
        });
        assert_eq!(n, 0, "{mode:?}: {n} allocations in 20 000 cycles");
        assert!(iface.stats().invalid_samples >= 20);
    }
}

#[test]
fn scripted_and_udp_paths_never_allocate() {
    let mut dev = ScriptedDevice::from_path(ScriptedPath::dig(1.0, 2));
    let mut iface = HapticInterface::new(&HapticConfig::default()).unwrap();
    let n = allocations_during(|| {
        for k in 0..5000 {
            let t = k as f64 * 1e-2;
            let s = dev.read(t);
            let out = iface.step(&s, t);
            dev.display(&out.display, t);
        }
    });
    assert_eq!(n, 0, "scripted: {n} allocations");

    let peer = SocketAddr::from(([127, 0, 0, 1], 47999));
    let mut br = UdpBridge::new(BridgeConfig { peer, timeout_s: 0.05, max_latency_s: 0.02 });
    let pkts: Vec<[u8; 100]> = (1..=100u32)
        .map(|i| {
            encode_pose(&PosePacket {
                sequence: i,
                timestamp_us: i as u64 * 1000,
                pose: [0.01; 4],
                velocity: [f64::NAN; 4],
                buttons: 1,
            })
        })
        .collect();
    let junk = [0xAAu8; 300];
    let n = allocations_during(|| {
        for (i, p) in pkts.iter().enumerate() {
            let t = i as f64 * 1e-3;
            std::hint::black_box(br.accept(peer, p, t));
            std::hint::black_box(br.accept(peer, &junk[..(i % 300)], t));
            std::hint::black_box(br.latest(t));
        }
    });
    assert_eq!(n, 0, "bridge: {n} allocations");

    let mut host = TestPeer::bind(SocketAddr::from(([127, 0, 0, 1], 0))).unwrap();
    let cfg = UdpDeviceConfig {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        bridge: BridgeConfig { peer: host.local_addr().unwrap(), timeout_s: 0.5, max_latency_s: 0.5 },
        max_reads_per_cycle: 16,
    };
    let mut udp = UdpDevice::new(&cfg).unwrap();
    let to = udp.local_addr().unwrap();
    let mut iface = HapticInterface::new(&HapticConfig::default()).unwrap();
    for k in 0..50 {
        host.send_pose(to, k * 1000, [0.0; 4], 1).unwrap();
    }
    let n = allocations_during(|| {
        for k in 0..200 {
            let t = k as f64 * 1e-3;
            let s: DeviceSample = udp.read(t);
            let out = iface.step(&s, t);
            udp.display(&out.display, t);
        }
    });
    assert_eq!(n, 0, "udp device: {n} allocations");

    // the gamepad backend on a file of joystick events
    let path = std::env::temp_dir().join(format!("henre-js-noalloc-{}", std::process::id()));
    let ev = |value: i16, kind: u8, number: u8| {
        let mut e = [0u8; 8];
        e[4..6].copy_from_slice(&value.to_le_bytes());
        e[6] = kind;
        e[7] = number;
        e
    };
    let bytes: Vec<u8> = (0..64).flat_map(|i| ev(i * 100, if i % 2 == 0 { 2 } else { 1 }, (i % 6) as u8)).collect();
    std::fs::write(&path, &bytes).unwrap();
    let mut pad = henre_haptic::gamepad::GamepadDevice::open(&path, Default::default()).unwrap();
    let mut iface = HapticInterface::new(&HapticConfig { mode: ModeName::Rate, ..Default::default() }).unwrap();
    let n = allocations_during(|| {
        for k in 0..100 {
            let t = k as f64 * 1e-3;
            let s = pad.read(t);
            let out = iface.step(&s, t);
            pad.display(&out.display, t);
        }
    });
    assert_eq!(n, 0, "gamepad: {n} allocations");
    let _ = std::fs::remove_file(&path);
}
