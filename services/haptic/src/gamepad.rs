//! A gamepad in resolved rate mode (the option): the Linux joystick interface
//! (`/dev/input/jsN`, 8-byte `js_event`s: u32 time (ms), i16 value, u8 type, u8 number) read
//! without blocking. The sticks become a virtual handle displacement, which the interface's rate
//! law turns into a task velocity (the gamepad has no force output: `display` is ignored).
//!
//! Default layout (an Xbox-style pad): left stick x → handle x (swing), left stick y → handle z
//! (stick forward = away from the operator = +r), right stick y → handle y (forward = up = +z),
//! right stick x → roll (φ); full deflection = 4 cm of handle (0.5 rad of roll). The handle
//! drives the machine while the right shoulder button is held (dead-man); button 0 reports a
//! buried object (DETECT).

use std::fs::File;
use std::io::{ErrorKind, Read};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;

use crate::device::{DeviceDisplay, DeviceSample, HapticDevice, buttons};

/// `js_event::type` bits.
pub const JS_EVENT_BUTTON: u8 = 0x01;
pub const JS_EVENT_AXIS: u8 = 0x02;
pub const JS_EVENT_INIT: u8 = 0x80;

/// Axis numbers and scales of the layout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GamepadLayout {
    /// Axis of handle x, z, y and roll.
    pub axis_x: u8,
    pub axis_z: u8,
    pub axis_y: u8,
    pub axis_roll: u8,
    /// Handle metres at full deflection, roll radians at full deflection.
    pub full_scale_m: f64,
    pub full_scale_rad: f64,
    /// Dead-man button (held: engaged) and detect button.
    pub engage_button: u8,
    pub detect_button: u8,
}

impl Default for GamepadLayout {
    fn default() -> Self {
        Self {
            axis_x: 0,
            axis_z: 1,
            axis_y: 4,
            axis_roll: 3,
            full_scale_m: 0.04,
            full_scale_rad: 0.5,
            engage_button: 5,
            detect_button: 0,
        }
    }
}

/// The pad's state, updated from events (pure: tests feed bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GamepadState {
    pub axes: [i16; 16],
    pub buttons: u32,
    /// Events of an unknown type or number (ignored).
    pub ignored: u64,
}

impl GamepadState {
    /// Apply one 8-byte `js_event`.
    pub fn apply(&mut self, ev: &[u8; 8]) {
        let value = i16::from_le_bytes([ev[4], ev[5]]);
        let kind = ev[6] & !JS_EVENT_INIT;
        let n = ev[7] as usize;
        match kind {
            JS_EVENT_AXIS if n < self.axes.len() => self.axes[n] = value,
            JS_EVENT_BUTTON if n < 32 => {
                if value != 0 {
                    self.buttons |= 1 << n;
                } else {
                    self.buttons &= !(1 << n);
                }
            }
            _ => self.ignored += 1,
        }
    }

    /// The virtual handle pose `[x, y, z, roll]` and the [`buttons`] bits.
    pub fn handle(&self, l: &GamepadLayout) -> ([f64; 4], u32) {
        let a = |n: u8| self.axes.get(n as usize).map_or(0.0, |&v| f64::from(v) / 32767.0);
        let pose = [
            l.full_scale_m * a(l.axis_x),
            -l.full_scale_m * a(l.axis_y),
            l.full_scale_m * a(l.axis_z),
            l.full_scale_rad * a(l.axis_roll),
        ];
        let mut b = 0;
        if self.buttons & (1 << l.engage_button) != 0 {
            b |= buttons::ENGAGE;
        }
        if self.buttons & (1 << l.detect_button) != 0 {
            b |= buttons::DETECT;
        }
        (pose, b)
    }
}

/// The joystick-device backend.
pub struct GamepadDevice {
    file: File,
    layout: GamepadLayout,
    state: GamepadState,
    partial: [u8; 8],
    have: usize,
    /// Read errors other than "would block" (the device vanished: no pose from then on).
    pub read_errors: u64,
}

impl GamepadDevice {
    /// Opens `path` (e.g. `/dev/input/js0`) without blocking.
    pub fn open(path: &Path, layout: GamepadLayout) -> std::io::Result<Self> {
        let file = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path)?;
        Ok(Self { file, layout, state: GamepadState::default(), partial: [0; 8], have: 0, read_errors: 0 })
    }

    pub fn state(&self) -> &GamepadState {
        &self.state
    }
}

impl HapticDevice for GamepadDevice {
    fn read(&mut self, _t_s: f64) -> DeviceSample {
        let mut buf = [0u8; 256];
        // at most a few reads per cycle: a pad sends far fewer than 32 events per millisecond
        for _ in 0..4 {
            match self.file.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    for &b in &buf[..n] {
                        self.partial[self.have] = b;
                        self.have += 1;
                        if self.have == 8 {
                            self.state.apply(&self.partial);
                            self.have = 0;
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    self.read_errors += 1;
                    break;
                }
            }
        }
        if self.read_errors > 0 {
            return DeviceSample::invalid();
        }
        let (pose, b) = self.state.handle(&self.layout);
        DeviceSample { pose, velocity: [f64::NAN; 4], buttons: b, valid: true, task_space: false }
    }

    fn display(&mut self, _display: &DeviceDisplay, _t_s: f64) {}

    fn name(&self) -> &'static str {
        "gamepad"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(value: i16, kind: u8, number: u8) -> [u8; 8] {
        let mut e = [0u8; 8];
        e[4..6].copy_from_slice(&value.to_le_bytes());
        e[6] = kind;
        e[7] = number;
        e
    }

    #[test]
    fn events_become_a_handle_displacement_and_buttons() {
        let l = GamepadLayout::default();
        let mut s = GamepadState::default();
        s.apply(&ev(-32767, JS_EVENT_AXIS | JS_EVENT_INIT, 1)); // left stick fully forward
        s.apply(&ev(16384, JS_EVENT_AXIS, 0)); // half right
        s.apply(&ev(-32767, JS_EVENT_AXIS, 4)); // right stick forward: up
        s.apply(&ev(1, JS_EVENT_BUTTON, 5));
        let (p, b) = s.handle(&l);
        assert!((p[2] + 0.04).abs() < 1e-12, "forward = away from the operator: {p:?}");
        assert!((p[0] - 0.02).abs() < 1e-5 && (p[1] - 0.04).abs() < 1e-12 && p[3] == 0.0);
        assert_eq!(b, buttons::ENGAGE);
        s.apply(&ev(0, JS_EVENT_BUTTON, 5));
        s.apply(&ev(1, JS_EVENT_BUTTON, 0));
        assert_eq!(s.handle(&l).1, buttons::DETECT);
        s.apply(&ev(5, 0x10, 0));
        s.apply(&ev(5, JS_EVENT_AXIS, 200));
        assert_eq!(s.ignored, 2);
    }

    #[test]
    fn a_device_file_is_read_without_blocking() {
        let dir = std::env::temp_dir().join(format!("henre-js-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("js0");
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&ev(-32767, JS_EVENT_AXIS, 1));
        bytes.extend_from_slice(&ev(1, JS_EVENT_BUTTON, 5));
        bytes.extend_from_slice(&ev(7, JS_EVENT_AXIS, 0)[..3]); // a partial event stays pending
        std::fs::write(&path, &bytes).unwrap();
        let mut d = GamepadDevice::open(&path, GamepadLayout::default()).unwrap();
        let s = d.read(0.0);
        assert!(s.valid && s.buttons == buttons::ENGAGE && (s.pose[2] + 0.04).abs() < 1e-12);
        assert_eq!(d.read(0.001).pose, s.pose, "nothing new");
        assert!(GamepadDevice::open(&dir.join("missing"), GamepadLayout::default()).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
