//! The haptic interface service: device backends (scripted paths, simulated operator, UDP
//! bridge), device ↔ task mapping (§7.1, Eq. 7.1), the displayed force (virtual coupling of
//! Eq. 7.2 scaled to the device and saturated) and time-domain passivity on the human port
//! (§7.5).
//!
//! - [`config`]: [`HapticConfig`], the `[haptic]` section of the deployment file.
//! - [`device`]: the [`HapticDevice`] trait, [`DeviceSample`] / [`DeviceDisplay`], the scripted
//!   backend.
//! - [`gamepad`]: a gamepad (Linux joystick device) in resolved rate mode.
//! - [`paths`]: the scripted task-space paths Elbow, Arc (SPEC §4) and a dig cycle.
//! - [`mapping`]: device workspace → task space: velocity scale, offsets, rate mode, re-homing.
//! - [`interface`]: [`HapticInterface`], the 1 kHz component: device sample → [`HapticCommand`],
//!   [`HapticFeedback`] → device force.
//! - [`operator`]: the seeded simulated operator digging a trench.
//! - [`passivity`]: energy observer and adaptive damping β1, β2 (Eq. 7.18–7.33).
//! - [`service`]: the process's options and the [`service::Backend`] they open.
//! - [`udp`]: the UDP device bridge (packet format in `docs/haptic.md`).
//!
//! [`HapticCommand`]: henre_shared_types::HapticCommand
//! [`HapticFeedback`]: henre_shared_types::HapticFeedback

// Index loops over the four task axes read like the equations.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod device;
pub mod gamepad;
pub mod interface;
pub mod mapping;
pub mod operator;
pub mod passivity;
pub mod paths;
pub mod service;
pub mod udp;

pub use config::{ControllerName, DeviceConfig, HapticConfig, HapticConfigError, ModeName, PointName};
pub use device::{DeviceDisplay, DeviceSample, HapticDevice, ScriptedDevice};
pub use interface::HapticInterface;
pub use mapping::{Mapping, MappingConfig};
pub use operator::{OperatorConfig, SimulatedOperator};
pub use passivity::{EnvironmentPort, HumanPort, PassivityConfig, PassivityObserver};
pub use paths::ScriptedPath;
pub use udp::{UdpBridge, UdpDevice};
