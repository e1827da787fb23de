//! The UDP device bridge: a host with a real haptic device (a PHANToM-like handle) sends the
//! handle pose at 1 kHz and receives the force to display. Format and rules are in
//! `docs/haptic.md`; in short, every datagram is little-endian:
//!
//! ```text
//! offset size  field
//!  0      4    magic        b"HNRH"
//!  4      2    version      1
//!  6      2    kind         1 = pose (device host → haptic service), 2 = force (service → host)
//!  8      4    sequence     per sender and kind, +1 per packet, wrapping
//! 12      2    length       total datagram length in bytes (pose 100, force 56)
//! 14      2    flags        pose: 0; force: bit 0 engaged, bit 1 saturated
//! 16      8    timestamp_us sender's monotonic clock (µs)
//! pose (kind 1):
//! 24     32    pose         f64 × 4: handle x, y, z (m, device frame), roll (rad)
//! 56     32    velocity     f64 × 4 (m/s, rad/s); NaN = not measured
//! 88      4    buttons      bit 0 engage (clutch closed), bit 1 detect; other bits 0
//! 92      4    reserved     0
//! 96      4    crc32        CRC-32 (IEEE 802.3) of bytes 0..96
//! force (kind 2):
//! 24     24    force        f64 × 3: device-frame force (N), already saturated
//! 48      4    reserved     0
//! 52      4    crc32        CRC-32 of bytes 0..52
//! ```
//!
//! [`decode_pose`] / [`decode_force`] accept exactly that and nothing else (wrong size, magic,
//! version, kind, length field, reserved bits, checksum, non-finite pose or ±∞ velocity are
//! errors). [`UdpBridge`] is the pure receive filter: only the configured peer, only newer
//! sequence numbers (out-of-order and duplicate packets dropped), only packets delayed by less
//! than `max_latency_s` against the fastest delivery seen (stale ones dropped), and no pose
//! once nothing valid arrived for `timeout_s`; each kind of rejection is counted and has no
//! other effect. [`UdpDevice`] is the non-blocking socket backend; [`TestPeer`] plays the device
//! host in tests.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

use crate::device::{DeviceDisplay, DeviceSample, HapticDevice, buttons};

/// b"HNRH".
pub const MAGIC: [u8; 4] = *b"HNRH";
pub const VERSION: u16 = 1;
pub const KIND_POSE: u16 = 1;
pub const KIND_FORCE: u16 = 2;
pub const POSE_PACKET_LEN: usize = 100;
pub const FORCE_PACKET_LEN: usize = 56;
/// A datagram longer than the longest packet is oversized.
pub const MAX_PACKET_LEN: usize = POSE_PACKET_LEN;
const HEADER_LEN: usize = 24;

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF).
pub fn crc32(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

/// Why a datagram was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("datagram of {0} bytes is longer than any packet")]
    Oversized(usize),
    #[error("datagram of {0} bytes is too short")]
    TooShort(usize),
    #[error("bad magic")]
    BadMagic,
    #[error("unsupported version {0}")]
    BadVersion(u16),
    #[error("unexpected kind {0}")]
    BadKind(u16),
    #[error("length field {field} does not match the datagram's {actual} bytes")]
    LengthMismatch { field: u16, actual: usize },
    #[error("reserved bits set")]
    Reserved,
    #[error("checksum mismatch")]
    Checksum,
    #[error("non-finite value")]
    NonFinite,
}

/// A decoded pose packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosePacket {
    pub sequence: u32,
    pub timestamp_us: u64,
    /// Handle x, y, z (m) and roll (rad), device frame.
    pub pose: [f64; 4],
    /// NaN entries: not measured.
    pub velocity: [f64; 4],
    pub buttons: u32,
}

/// A decoded force packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForcePacket {
    pub sequence: u32,
    pub timestamp_us: u64,
    pub flags: u16,
    pub force_n: [f64; 3],
}

/// Bits of [`ForcePacket::flags`].
pub mod force_flags {
    pub const ENGAGED: u16 = 1 << 0;
    pub const SATURATED: u16 = 1 << 1;
}

#[inline]
fn put_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}
#[inline]
fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}
#[inline]
fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}
#[inline]
fn put_f64(b: &mut [u8], at: usize, v: f64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}
#[inline]
fn get_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
#[inline]
fn get_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
#[inline]
fn get_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}
#[inline]
fn get_f64(b: &[u8], at: usize) -> f64 {
    f64::from_bits(get_u64(b, at))
}

fn put_header(b: &mut [u8], kind: u16, seq: u32, len: usize, flags: u16, ts: u64) {
    b[0..4].copy_from_slice(&MAGIC);
    put_u16(b, 4, VERSION);
    put_u16(b, 6, kind);
    put_u32(b, 8, seq);
    put_u16(b, 12, len as u16);
    put_u16(b, 14, flags);
    put_u64(b, 16, ts);
}

/// Encodes a pose packet.
pub fn encode_pose(p: &PosePacket) -> [u8; POSE_PACKET_LEN] {
    let mut b = [0u8; POSE_PACKET_LEN];
    put_header(&mut b, KIND_POSE, p.sequence, POSE_PACKET_LEN, 0, p.timestamp_us);
    for i in 0..4 {
        put_f64(&mut b, 24 + 8 * i, p.pose[i]);
        put_f64(&mut b, 56 + 8 * i, p.velocity[i]);
    }
    put_u32(&mut b, 88, p.buttons);
    let c = crc32(&b[..POSE_PACKET_LEN - 4]);
    put_u32(&mut b, POSE_PACKET_LEN - 4, c);
    b
}

/// Encodes a force packet.
pub fn encode_force(p: &ForcePacket) -> [u8; FORCE_PACKET_LEN] {
    let mut b = [0u8; FORCE_PACKET_LEN];
    put_header(&mut b, KIND_FORCE, p.sequence, FORCE_PACKET_LEN, p.flags, p.timestamp_us);
    for i in 0..3 {
        put_f64(&mut b, 24 + 8 * i, p.force_n[i]);
    }
    let c = crc32(&b[..FORCE_PACKET_LEN - 4]);
    put_u32(&mut b, FORCE_PACKET_LEN - 4, c);
    b
}

fn check_header(b: &[u8], kind: u16, len: usize) -> Result<(), PacketError> {
    if b.len() > MAX_PACKET_LEN {
        return Err(PacketError::Oversized(b.len()));
    }
    if b.len() < HEADER_LEN {
        return Err(PacketError::TooShort(b.len()));
    }
    if b[0..4] != MAGIC {
        return Err(PacketError::BadMagic);
    }
    let v = get_u16(b, 4);
    if v != VERSION {
        return Err(PacketError::BadVersion(v));
    }
    let k = get_u16(b, 6);
    if k != kind {
        return Err(PacketError::BadKind(k));
    }
    let l = get_u16(b, 12);
    if l as usize != b.len() || b.len() != len {
        return Err(PacketError::LengthMismatch { field: l, actual: b.len() });
    }
    if get_u32(b, len - 4) != crc32(&b[..len - 4]) {
        return Err(PacketError::Checksum);
    }
    Ok(())
}

/// Decodes a pose datagram; anything but a well-formed pose packet is an error.
pub fn decode_pose(b: &[u8]) -> Result<PosePacket, PacketError> {
    check_header(b, KIND_POSE, POSE_PACKET_LEN)?;
    let buttons = get_u32(b, 88);
    if get_u16(b, 14) != 0 || get_u32(b, 92) != 0 || buttons & !(buttons::ENGAGE | buttons::DETECT) != 0 {
        return Err(PacketError::Reserved);
    }
    let pose: [f64; 4] = core::array::from_fn(|i| get_f64(b, 24 + 8 * i));
    let velocity: [f64; 4] = core::array::from_fn(|i| get_f64(b, 56 + 8 * i));
    if !pose.iter().all(|v| v.is_finite()) || velocity.iter().any(|v| v.is_infinite()) {
        return Err(PacketError::NonFinite);
    }
    Ok(PosePacket { sequence: get_u32(b, 8), timestamp_us: get_u64(b, 16), pose, velocity, buttons })
}

/// Decodes a force datagram (the device host's side).
pub fn decode_force(b: &[u8]) -> Result<ForcePacket, PacketError> {
    check_header(b, KIND_FORCE, FORCE_PACKET_LEN)?;
    let flags = get_u16(b, 14);
    if flags & !(force_flags::ENGAGED | force_flags::SATURATED) != 0 || get_u32(b, 48) != 0 {
        return Err(PacketError::Reserved);
    }
    let force_n: [f64; 3] = core::array::from_fn(|i| get_f64(b, 24 + 8 * i));
    if !force_n.iter().all(|v| v.is_finite()) {
        return Err(PacketError::NonFinite);
    }
    Ok(ForcePacket { sequence: get_u32(b, 8), timestamp_us: get_u64(b, 16), flags, force_n })
}

/// Receive-filter settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BridgeConfig {
    /// The only address whose packets are accepted.
    pub peer: SocketAddr,
    /// No pose after this long without a valid packet (s).
    pub timeout_s: f64,
    /// A packet delayed by more than this against the fastest delivery seen is stale (s).
    pub max_latency_s: f64,
}

/// What the filter dropped and accepted (since creation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    pub accepted: u64,
    /// Failed decoding: too short, magic, version, kind, length, reserved bits, non-finite.
    pub malformed: u64,
    pub oversized: u64,
    pub checksum: u64,
    pub foreign_peer: u64,
    pub out_of_order: u64,
    pub stale: u64,
    /// Times the link went from fresh to timed out.
    pub timeouts: u64,
}

impl BridgeCounters {
    pub fn rejected(&self) -> u64 {
        self.malformed + self.oversized + self.checksum + self.foreign_peer + self.out_of_order + self.stale
    }
}

/// The pure receive filter of the bridge.
#[derive(Clone, Debug)]
pub struct UdpBridge {
    config: BridgeConfig,
    counters: BridgeCounters,
    last: Option<PosePacket>,
    last_rx_s: f64,
    min_offset_s: f64,
    min_offset_at_s: f64,
    fresh: bool,
}

/// The minimum delivery offset may rise by this much per second (clock drift allowance).
const DRIFT_S_PER_S: f64 = 1e-4;

impl UdpBridge {
    pub fn new(config: BridgeConfig) -> Self {
        Self {
            config,
            counters: BridgeCounters::default(),
            last: None,
            last_rx_s: f64::NEG_INFINITY,
            min_offset_s: f64::INFINITY,
            min_offset_at_s: 0.0,
            fresh: false,
        }
    }

    pub fn config(&self) -> &BridgeConfig {
        &self.config
    }

    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    /// Offers one datagram from `from`, received at `now_s`. Returns the pose if it was accepted.
    pub fn accept(&mut self, from: SocketAddr, bytes: &[u8], now_s: f64) -> Option<PosePacket> {
        if from != self.config.peer {
            self.counters.foreign_peer += 1;
            return None;
        }
        let p = match decode_pose(bytes) {
            Ok(p) => p,
            Err(PacketError::Oversized(_)) => {
                self.counters.oversized += 1;
                return None;
            }
            Err(PacketError::Checksum) => {
                self.counters.checksum += 1;
                return None;
            }
            Err(_) => {
                self.counters.malformed += 1;
                return None;
            }
        };
        let resync = !self.is_fresh(now_s);
        if let (Some(last), false) = (self.last, resync)
            && (p.sequence.wrapping_sub(last.sequence) as i32) <= 0
        {
            self.counters.out_of_order += 1;
            return None;
        }
        let offset = now_s - p.timestamp_us as f64 * 1e-6;
        if resync || !self.min_offset_s.is_finite() {
            self.min_offset_s = offset;
        } else {
            self.min_offset_s += DRIFT_S_PER_S * (now_s - self.min_offset_at_s).max(0.0);
            if offset - self.min_offset_s > self.config.max_latency_s {
                self.counters.stale += 1;
                self.min_offset_at_s = now_s;
                return None;
            }
            self.min_offset_s = self.min_offset_s.min(offset);
        }
        self.min_offset_at_s = now_s;
        self.counters.accepted += 1;
        self.last = Some(p);
        self.last_rx_s = now_s;
        self.fresh = true;
        Some(p)
    }

    fn is_fresh(&self, now_s: f64) -> bool {
        self.last.is_some() && now_s - self.last_rx_s <= self.config.timeout_s
    }

    /// The newest accepted pose if it is not older than `timeout_s`.
    pub fn latest(&mut self, now_s: f64) -> Option<PosePacket> {
        let fresh = self.is_fresh(now_s);
        if self.fresh && !fresh {
            self.counters.timeouts += 1;
        }
        self.fresh = fresh;
        if fresh { self.last } else { None }
    }
}

/// Socket settings of [`UdpDevice`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UdpDeviceConfig {
    /// Local address to bind (e.g. 0.0.0.0:47110).
    pub bind: SocketAddr,
    pub bridge: BridgeConfig,
    /// Datagrams read per cycle at most (the rest wait for the next cycle).
    pub max_reads_per_cycle: u32,
}

/// The UDP device bridge backend: non-blocking socket, fixed buffers, no allocation per cycle.
#[derive(Debug)]
pub struct UdpDevice {
    socket: UdpSocket,
    bridge: UdpBridge,
    max_reads: u32,
    buf: [u8; 2048],
    tx_seq: u32,
    /// Send failures (the peer not listening is not an error of ours).
    pub send_errors: u64,
    /// Receive errors other than "would block".
    pub receive_errors: u64,
}

impl UdpDevice {
    pub fn new(config: &UdpDeviceConfig) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(config.bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            bridge: UdpBridge::new(config.bridge),
            max_reads: config.max_reads_per_cycle.max(1),
            buf: [0u8; 2048],
            tx_seq: 0,
            send_errors: 0,
            receive_errors: 0,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn counters(&self) -> BridgeCounters {
        self.bridge.counters()
    }
}

impl HapticDevice for UdpDevice {
    fn read(&mut self, t_s: f64) -> DeviceSample {
        for _ in 0..self.max_reads {
            match self.socket.recv_from(&mut self.buf) {
                Ok((n, from)) => {
                    // a datagram that filled the buffer may have been truncated: still oversized
                    let _ = self.bridge.accept(from, &self.buf[..n], t_s);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    // e.g. ICMP port unreachable from an earlier send: count, keep going
                    self.receive_errors += 1;
                    break;
                }
            }
        }
        match self.bridge.latest(t_s) {
            Some(p) => {
                DeviceSample { pose: p.pose, velocity: p.velocity, buttons: p.buttons, valid: true, task_space: false }
            }
            None => DeviceSample::invalid(),
        }
    }

    fn display(&mut self, display: &DeviceDisplay, t_s: f64) {
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let mut flags = 0;
        if display.engaged {
            flags |= force_flags::ENGAGED;
        }
        if display.saturated {
            flags |= force_flags::SATURATED;
        }
        let force = if display.force_n.iter().all(|v| v.is_finite()) { display.force_n } else { [0.0; 3] };
        let pkt = encode_force(&ForcePacket {
            sequence: self.tx_seq,
            timestamp_us: (t_s.max(0.0) * 1e6) as u64,
            flags,
            force_n: force,
        });
        if self.socket.send_to(&pkt, self.bridge.config().peer).is_err() {
            self.send_errors += 1;
        }
    }

    fn name(&self) -> &'static str {
        "udp"
    }
}

/// The device host's side, for tests and bench tools: sends poses, receives forces.
#[derive(Debug)]
pub struct TestPeer {
    socket: UdpSocket,
    seq: u32,
}

impl TestPeer {
    /// Binds `bind` (use port 0 for any free port); non-blocking.
    pub fn bind(bind: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, seq: 0 })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Sends the next pose packet to `to`.
    pub fn send_pose(
        &mut self,
        to: SocketAddr,
        timestamp_us: u64,
        pose: [f64; 4],
        buttons: u32,
    ) -> std::io::Result<()> {
        self.seq = self.seq.wrapping_add(1);
        let p = PosePacket { sequence: self.seq, timestamp_us, pose, velocity: [f64::NAN; 4], buttons };
        self.socket.send_to(&encode_pose(&p), to).map(|_| ())
    }

    /// Sends raw bytes (malformed packets in tests).
    pub fn send_raw(&self, to: SocketAddr, bytes: &[u8]) -> std::io::Result<()> {
        self.socket.send_to(bytes, to).map(|_| ())
    }

    /// The newest force packet waiting, if any (older ones are skipped).
    pub fn recv_force(&self) -> Option<ForcePacket> {
        let mut buf = [0u8; 256];
        let mut newest = None;
        while let Ok((n, _)) = self.socket.recv_from(&mut buf) {
            if let Ok(p) = decode_force(&buf[..n]) {
                newest = Some(p);
            }
        }
        newest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(seq: u32, ts: u64) -> PosePacket {
        PosePacket {
            sequence: seq,
            timestamp_us: ts,
            pose: [0.01, 0.02, -0.03, 0.4],
            velocity: [f64::NAN; 4],
            buttons: 1,
        }
    }

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn round_trips() {
        let p = pose(7, 123_456);
        let b = encode_pose(&p);
        let d = decode_pose(&b).unwrap();
        assert_eq!((d.sequence, d.timestamp_us, d.pose, d.buttons), (7, 123_456, p.pose, 1));
        assert!(d.velocity.iter().all(|v| v.is_nan()));
        let f = ForcePacket { sequence: 3, timestamp_us: 9, flags: force_flags::SATURATED, force_n: [1.0, -2.0, 0.5] };
        assert_eq!(decode_force(&encode_force(&f)).unwrap(), f);
        // a force packet is not a pose packet and vice versa
        assert!(decode_pose(&encode_force(&f)).is_err());
        assert!(decode_force(&b).is_err());
    }

    #[test]
    fn each_malformation_is_rejected() {
        let good = encode_pose(&pose(1, 0));
        let reseal = |mut b: [u8; POSE_PACKET_LEN]| {
            let c = crc32(&b[..96]);
            b[96..].copy_from_slice(&c.to_le_bytes());
            b
        };
        let mut b = good;
        b[0] = b'X';
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::BadMagic));
        let mut b = good;
        b[4] = 2;
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::BadVersion(2)));
        let mut b = good;
        b[6] = 9;
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::BadKind(9)));
        let mut b = good;
        b[12] = 99;
        assert!(matches!(decode_pose(&reseal(b)), Err(PacketError::LengthMismatch { .. })));
        let mut b = good;
        b[88] = 0x04; // unknown button bit
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::Reserved));
        let mut b = good;
        b[24..32].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::NonFinite));
        let mut b = good;
        b[56..64].copy_from_slice(&f64::INFINITY.to_le_bytes());
        assert_eq!(decode_pose(&reseal(b)), Err(PacketError::NonFinite));
        let mut b = good;
        b[30] ^= 0x10; // a flipped bit without resealing
        assert_eq!(decode_pose(&b), Err(PacketError::Checksum));
        assert_eq!(decode_pose(&good[..50]), Err(PacketError::LengthMismatch { field: 100, actual: 50 }));
        assert_eq!(decode_pose(&good[..10]), Err(PacketError::TooShort(10)));
        let long = [0u8; 101];
        assert_eq!(decode_pose(&long), Err(PacketError::Oversized(101)));
    }

    #[test]
    fn bridge_filters_peer_order_staleness_and_timeout() {
        let cfg = BridgeConfig { peer: addr(4000), timeout_s: 0.05, max_latency_s: 0.02 };
        let mut br = UdpBridge::new(cfg);
        let t0 = 10.0;
        assert!(br.accept(addr(4000), &encode_pose(&pose(1, 1_000_000)), t0).is_some());
        // foreign peer: dropped, the accepted state is unchanged
        let mut foreign = pose(2, 1_001_000);
        foreign.pose[0] = 9.0;
        assert!(br.accept(addr(4001), &encode_pose(&foreign), t0 + 0.001).is_none());
        assert_eq!(br.latest(t0 + 0.001).unwrap().pose[0], 0.01);
        // duplicate and older sequence numbers
        assert!(br.accept(addr(4000), &encode_pose(&pose(1, 1_001_000)), t0 + 0.001).is_none());
        assert!(br.accept(addr(4000), &encode_pose(&pose(3, 1_002_000)), t0 + 0.002).is_some());
        assert!(br.accept(addr(4000), &encode_pose(&pose(2, 1_001_000)), t0 + 0.003).is_none());
        // stale: sent at +3 ms, arriving 30 ms later than the fastest delivery
        assert!(br.accept(addr(4000), &encode_pose(&pose(4, 1_003_000)), t0 + 0.033).is_none());
        // oversized and malformed
        assert!(br.accept(addr(4000), &[0u8; 300], t0 + 0.034).is_none());
        assert!(br.accept(addr(4000), b"hello", t0 + 0.034).is_none());
        let c = br.counters();
        assert_eq!((c.accepted, c.foreign_peer, c.out_of_order, c.stale, c.oversized, c.malformed), (2, 1, 2, 1, 1, 1));
        // the last accepted pose is still the one with sequence 3
        assert_eq!(br.latest(t0 + 0.04).unwrap().sequence, 3);
        // timeout: nothing valid for > 50 ms
        assert!(br.latest(t0 + 0.06).is_none());
        assert_eq!(br.counters().timeouts, 1);
        // after a timeout a restarted device (sequence from 1) is accepted again
        assert!(br.accept(addr(4000), &encode_pose(&pose(1, 5_000)), t0 + 0.5).is_some());
        assert_eq!(br.latest(t0 + 0.5).unwrap().sequence, 1);
    }

    #[test]
    fn sequence_wraps() {
        let cfg = BridgeConfig { peer: addr(4000), timeout_s: 1.0, max_latency_s: 1.0 };
        let mut br = UdpBridge::new(cfg);
        assert!(br.accept(addr(4000), &encode_pose(&pose(u32::MAX, 0)), 0.0).is_some());
        assert!(br.accept(addr(4000), &encode_pose(&pose(0, 1000)), 0.001).is_some());
        assert!(br.accept(addr(4000), &encode_pose(&pose(u32::MAX, 2000)), 0.002).is_none());
    }
}
