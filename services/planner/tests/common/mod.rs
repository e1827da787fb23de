#![allow(dead_code)]
//! Shared helpers: frames at a task pose, commands.

use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_shared_types::{HapticCommand, MotionMode, SampleHeader, SensorFrame, ServiceId, haptic_flags, sensor_bits};

/// φ feasible along the SPEC §4 paths for the JD 47 machine file.
pub const PHI: f64 = 1.2;

pub fn joints_at(m: &Machine, r: f64, z: f64, phi: f64) -> [f64; 4] {
    let sol = m.constrained_inverse(&TaskPose::new(0.0, r, z, phi), ControlPoint::Proximal).expect("finite");
    assert_eq!(sol.active, 0, "({r}, {z}, {phi}) must be inside the workspace");
    sol.joints
}

pub fn frame_at_joints(m: &Machine, q: &[f64; 4], seq: u64) -> SensorFrame {
    SensorFrame {
        header: SampleHeader { seq, stamp_ns: seq * 1_000_000, tick: seq, ..SampleHeader::new(ServiceId::ValveIo) },
        position: m.actuators_from_joints(q),
        valid: sensor_bits::ALL,
        enable_line: 1,
        ..SensorFrame::default()
    }
}

pub fn frame_at(m: &Machine, r: f64, z: f64, phi: f64, seq: u64) -> SensorFrame {
    frame_at_joints(m, &joints_at(m, r, z, phi), seq)
}

pub fn command(x: [f64; 4], v: [f64; 4], engaged: bool, seq: u64) -> HapticCommand {
    HapticCommand {
        header: SampleHeader { seq, ..SampleHeader::new(ServiceId::Haptic) },
        task_position: x,
        task_velocity: v,
        mode: MotionMode::Position as u32,
        flags: if engaged { haptic_flags::ENGAGED } else { 0 },
        ..HapticCommand::default()
    }
}
