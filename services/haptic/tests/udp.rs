//! The UDP device bridge over loopback (pose in, force out; foreign, malformed and oversized
//! datagrams counted and dropped without effect) and property tests of the parser.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use henre_haptic::device::{DeviceDisplay, HapticDevice, buttons};
use henre_haptic::udp::{
    self, BridgeConfig, ForcePacket, POSE_PACKET_LEN, PosePacket, TestPeer, UdpBridge, UdpDevice, UdpDeviceConfig,
    decode_force, decode_pose, encode_force, encode_pose,
};
use proptest::prelude::*;

fn local() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 0))
}

/// Read the device until `cond` holds on its counters (loopback delivery is fast but not
/// instantaneous), at most 2 s.
fn read_until(dev: &mut UdpDevice, t_s: f64, cond: impl Fn(&UdpDevice) -> bool) -> henre_haptic::device::DeviceSample {
    let start = Instant::now();
    loop {
        let s = dev.read(t_s);
        if cond(dev) || start.elapsed() > Duration::from_secs(2) {
            return s;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn loopback_pose_in_force_out_and_only_the_peer_is_heard() {
    let mut peer = TestPeer::bind(local()).unwrap();
    let mut stranger = TestPeer::bind(local()).unwrap();
    let cfg = UdpDeviceConfig {
        bind: local(),
        bridge: BridgeConfig { peer: peer.local_addr().unwrap(), timeout_s: 0.5, max_latency_s: 0.5 },
        max_reads_per_cycle: 16,
    };
    let mut dev = UdpDevice::new(&cfg).unwrap();
    let to = dev.local_addr().unwrap();
    assert!(!dev.read(0.0).valid, "nothing received yet");
    peer.send_pose(to, 1_000, [0.01, 0.02, -0.03, 0.4], buttons::ENGAGE).unwrap();
    let s = read_until(&mut dev, 0.001, |d| d.counters().accepted == 1);
    assert!(s.valid && !s.task_space);
    assert_eq!((s.pose, s.buttons), ([0.01, 0.02, -0.03, 0.4], buttons::ENGAGE));
    // a stranger's pose, garbage, an oversized datagram and a corrupted packet from the peer:
    // all counted, none changes the pose
    stranger.send_pose(to, 2_000, [9.0, 9.0, 9.0, 9.0], buttons::ENGAGE).unwrap();
    peer.send_raw(to, b"not a packet").unwrap();
    peer.send_raw(to, &[0u8; 1500]).unwrap();
    let mut bad = encode_pose(&PosePacket {
        sequence: 2,
        timestamp_us: 2_000,
        pose: [5.0; 4],
        velocity: [f64::NAN; 4],
        buttons: 1,
    });
    bad[40] ^= 1;
    peer.send_raw(to, &bad).unwrap();
    let s = read_until(&mut dev, 0.002, |d| {
        let c = d.counters();
        c.foreign_peer == 1 && c.malformed == 1 && c.oversized == 1 && c.checksum == 1
    });
    let c = dev.counters();
    assert_eq!((c.accepted, c.foreign_peer, c.malformed, c.oversized, c.checksum), (1, 1, 1, 1, 1), "{c:?}");
    assert_eq!(s.pose, [0.01, 0.02, -0.03, 0.4], "rejected datagrams have no effect");
    // force out to the peer
    dev.display(
        &DeviceDisplay { force_n: [0.5, -1.0, 2.0], saturated: true, engaged: true, ..Default::default() },
        0.002,
    );
    let start = Instant::now();
    let f = loop {
        if let Some(f) = peer.recv_force() {
            break f;
        }
        assert!(start.elapsed() < Duration::from_secs(2), "no force packet arrived");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(f.force_n, [0.5, -1.0, 2.0]);
    assert_eq!(f.flags, udp::force_flags::ENGAGED | udp::force_flags::SATURATED);
    // nothing for longer than the timeout: no pose (the interface disengages)
    assert!(!dev.read(1.0).valid);
    assert_eq!(dev.counters().timeouts, 1);
}

fn pose_strategy() -> impl Strategy<Value = PosePacket> {
    let f = -10.0f64..10.0;
    (
        any::<u32>(),
        any::<u64>(),
        [f.clone(), f.clone(), f.clone(), f.clone()],
        [f.clone(), f.clone(), f.clone(), f],
        0u32..4,
    )
        .prop_map(|(sequence, timestamp_us, pose, velocity, buttons)| PosePacket {
            sequence,
            timestamp_us,
            pose,
            velocity,
            buttons,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Any byte string: the parser returns (never panics), and whatever it accepts re-encodes
    /// to exactly those bytes (nothing but a well-formed packet is accepted).
    #[test]
    fn arbitrary_bytes_never_panic_and_only_exact_packets_pass(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        if let Ok(p) = decode_pose(&bytes) {
            prop_assert_eq!(&encode_pose(&p)[..], &bytes[..]);
        }
        if let Ok(f) = decode_force(&bytes) {
            prop_assert_eq!(&encode_force(&f)[..], &bytes[..]);
        }
    }

    /// Round trip, and every single-bit error and every truncation or extension is rejected.
    #[test]
    fn round_trip_and_corruption_is_rejected(p in pose_strategy(), bit in 0usize..(POSE_PACKET_LEN * 8), cut in 0usize..POSE_PACKET_LEN, extra in 1usize..64) {
        let b = encode_pose(&p);
        prop_assert_eq!(decode_pose(&b).unwrap(), p);
        let mut flipped = b;
        flipped[bit / 8] ^= 1 << (bit % 8);
        prop_assert!(decode_pose(&flipped).is_err());
        prop_assert!(decode_pose(&b[..cut]).is_err());
        let mut long = b.to_vec();
        long.extend(std::iter::repeat_n(0u8, extra));
        prop_assert!(decode_pose(&long).is_err());
        let f = ForcePacket { sequence: p.sequence, timestamp_us: p.timestamp_us, flags: (p.buttons & 3) as u16, force_n: [p.pose[0], p.pose[1], p.pose[2]] };
        prop_assert_eq!(decode_force(&encode_force(&f)).unwrap(), f);
    }

    /// Through the bridge: a stream of arbitrary datagrams from the peer and from strangers
    /// never yields a pose that was not sent by the peer in a valid packet.
    #[test]
    fn the_bridge_only_yields_the_peers_valid_poses(
        junk in proptest::collection::vec((any::<bool>(), proptest::collection::vec(any::<u8>(), 0..120)), 1..40),
        p in pose_strategy(),
    ) {
        let peer = SocketAddr::from(([10, 0, 0, 2], 47111));
        let stranger = SocketAddr::from(([10, 0, 0, 3], 47111));
        let mut br = UdpBridge::new(BridgeConfig { peer, timeout_s: 1.0, max_latency_s: 1.0 });
        let good = PosePacket { sequence: 1, timestamp_us: 0, ..p };
        prop_assert!(br.accept(peer, &encode_pose(&good), 0.0).is_some());
        let mut stranger_valid = 0;
        for (i, (from_peer, bytes)) in junk.iter().enumerate() {
            let from = if *from_peer { peer } else { stranger };
            let t = 1e-3 * (i + 1) as f64;
            // a stranger may even send well-formed packets
            let bytes = if !*from_peer && i % 3 == 0 {
                stranger_valid += 1;
                encode_pose(&PosePacket { sequence: 1000 + i as u32, timestamp_us: (t * 1e6) as u64, ..p }).to_vec()
            } else {
                bytes.clone()
            };
            let accepted = br.accept(from, &bytes, t);
            if let Some(a) = accepted {
                prop_assert!(*from_peer);
                prop_assert_eq!(&encode_pose(&a)[..], &bytes[..]);
            }
        }
        let c = br.counters();
        prop_assert!(c.foreign_peer >= stranger_valid);
        prop_assert_eq!(c.accepted + c.rejected(), 1 + junk.len() as u64);
    }
}
