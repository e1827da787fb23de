//! [`HapticConfig`]: every tunable of the haptic interface, TOML via serde with
//! `deny_unknown_fields`, then [`HapticConfig::validate`] naming the field and its range.
//!
//! ```toml
//! mode = "position"          # position (Eq. 7.1) | rate (resolved rate)
//! controller = "full"        # impedance shaping of the study: off | half | full
//! control_point = "wrist"    # wrist (P03, the study's mapping) | tip (P04)
//! swing_rate = false         # swing in rate mode (§7.3.7)
//! force_feedforward = false  # ask the planner for the direct force term (Eq. 7.5)
//! [mapping]                  # velocity_scale = 25, force_scale = 10000, axes, origins, rate gains
//! [display]                  # force_limit_n = 3.3 (PHANToM Omni peak)
//! [passivity]                # enabled = false, human_share = 0.5, beta1_max, …
//! [device]                   # backend = "none" | "operator" | "udp" (+ its settings)
//! ```

use std::net::SocketAddr;

use henre_shared_types::{MotionMode, ShapingController};
use serde::{Deserialize, Serialize};

use crate::mapping::MappingConfig;
use crate::operator::OperatorConfig;
use crate::passivity::PassivityConfig;

/// Position or resolved rate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ModeName {
    #[default]
    Position,
    Rate,
}

impl ModeName {
    pub fn motion_mode(self) -> MotionMode {
        match self {
            ModeName::Position => MotionMode::Position,
            ModeName::Rate => MotionMode::Rate,
        }
    }
}

/// The study's impedance-shaping controllers (§7.3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerName {
    Off,
    Half,
    #[default]
    Full,
}

impl ControllerName {
    pub fn shaping(self) -> ShapingController {
        match self {
            ControllerName::Off => ShapingController::Off,
            ControllerName::Half => ShapingController::Half,
            ControllerName::Full => ShapingController::Full,
        }
    }

    pub fn from_shaping(c: ShapingController) -> Self {
        match c {
            ShapingController::Off => ControllerName::Off,
            ShapingController::Half => ControllerName::Half,
            ShapingController::Full => ControllerName::Full,
        }
    }
}

/// Which point of the bucket the handle drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PointName {
    /// The wrist P03 (the study: "the end-point of the Omni is mapped to the wrist").
    #[default]
    Wrist,
    /// The tip P04.
    Tip,
}

/// How the force reaches the hand.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisplayConfig {
    /// The device's force limit (N): the displayed force vector is scaled down to it (PHANToM
    /// Omni ≈ 3.3 N peak). Range (0, 50].
    pub force_limit_n: f64,
    /// Cut-off of the low-pass on the differentiated handle velocity, when the device does not
    /// report one (Hz). Range [1, 500].
    pub velocity_filter_hz: f64,
    /// Display the tangential (swing) coupling force. Range: bool.
    pub swing_force: bool,
}

impl Default for DisplayConfig {
    fn default() -> Self {
        Self { force_limit_n: 3.3, velocity_filter_hz: 30.0, swing_force: true }
    }
}

/// The backend the process builds from the configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum DeviceConfig {
    /// Supplied in code (a scripted path, a test device).
    #[default]
    None,
    /// The simulated operator.
    Operator(OperatorConfig),
    /// The UDP device bridge.
    Udp {
        /// Local address to bind, e.g. "0.0.0.0:47110".
        bind: SocketAddr,
        /// The device host: the only accepted sender, and where forces go.
        peer: SocketAddr,
        /// No pose after this long without a valid packet (s). Range [0.002, 1].
        #[serde(default = "default_timeout")]
        timeout_s: f64,
        /// Packets later than this against the fastest delivery are stale (s). Range [0.001, 1].
        #[serde(default = "default_latency")]
        max_latency_s: f64,
    },
}

fn default_timeout() -> f64 {
    0.05
}

fn default_latency() -> f64 {
    0.02
}

/// Every tunable of the haptic interface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HapticConfig {
    /// Control period (s), used when the step times do not advance. Range [1e-4, 0.01].
    pub period_s: f64,
    pub mode: ModeName,
    pub controller: ControllerName,
    pub control_point: PointName,
    pub swing_rate: bool,
    /// Swing rate gain in swing-rate mode (rad/s per m of handle). Range [0, 1000].
    pub swing_rate_gain_rad_s_per_m: f64,
    pub force_feedforward: bool,
    pub mapping: MappingConfig,
    pub display: DisplayConfig,
    pub passivity: PassivityConfig,
    pub device: DeviceConfig,
}

impl Default for HapticConfig {
    fn default() -> Self {
        Self {
            period_s: 1e-3,
            mode: ModeName::Position,
            controller: ControllerName::Full,
            control_point: PointName::Wrist,
            swing_rate: false,
            swing_rate_gain_rad_s_per_m: 15.0,
            force_feedforward: false,
            mapping: MappingConfig::default(),
            display: DisplayConfig::default(),
            passivity: PassivityConfig::default(),
            device: DeviceConfig::None,
        }
    }
}

/// A configuration value outside its range, or an unreadable file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HapticConfigError {
    #[error("haptic config: `{field}` = {value} is outside {range}")]
    OutOfRange { field: String, value: f64, range: &'static str },
    #[error("haptic config: `{field}`: {reason}")]
    Invalid { field: &'static str, reason: String },
    #[error("haptic config: {0}")]
    Parse(String),
}

fn range(field: &str, value: f64, lo: f64, hi: f64, text: &'static str) -> Result<(), HapticConfigError> {
    if value >= lo && value <= hi {
        Ok(())
    } else {
        Err(HapticConfigError::OutOfRange { field: field.to_string(), value, range: text })
    }
}

impl HapticConfig {
    pub fn from_toml_str(s: &str) -> Result<Self, HapticConfigError> {
        let c: HapticConfig = toml::from_str(s).map_err(|e| HapticConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_toml_string(&self) -> Result<String, HapticConfigError> {
        toml::to_string(self).map_err(|e| HapticConfigError::Parse(e.to_string()))
    }

    /// Every field against its range; the first violation is returned with its name.
    pub fn validate(&self) -> Result<(), HapticConfigError> {
        range("period_s", self.period_s, 1e-4, 0.01, "[1e-4, 0.01]")?;
        range("swing_rate_gain_rad_s_per_m", self.swing_rate_gain_rad_s_per_m, 0.0, 1000.0, "[0, 1000]")?;
        let m = &self.mapping;
        range("mapping.velocity_scale", m.velocity_scale, 1e-6, 1000.0, "(0, 1000]")?;
        range("mapping.force_scale", m.force_scale, 1e-6, 1e6, "(0, 1e6]")?;
        range("mapping.swing_gain_rad_per_m", m.swing_gain_rad_per_m, 1e-6, 1000.0, "(0, 1000]")?;
        range("mapping.phi_gain", m.phi_gain, 1e-6, 10.0, "(0, 10]")?;
        let idx: Vec<usize> = m.axes.iter().map(|a| a.parts().0).collect();
        if idx[0] == idx[1] || idx[1] == idx[2] || idx[0] == idx[2] {
            return Err(HapticConfigError::Invalid {
                field: "mapping.axes",
                reason: "the swing, r and z axes must be three different device axes".into(),
            });
        }
        for (name, arr) in [("mapping.device_origin", &m.device_origin), ("mapping.task_origin", &m.task_origin)] {
            for (i, v) in arr.iter().enumerate() {
                range(&format!("{name}[{i}]"), *v, -100.0, 100.0, "[−100, 100]")?;
            }
        }
        for i in 0..4 {
            range(&format!("mapping.rate_gain[{i}]"), m.rate_gain[i], 0.0, 1000.0, "[0, 1000]")?;
            range(&format!("mapping.rate_dead_zone[{i}]"), m.rate_dead_zone[i], 0.0, 0.1, "[0, 0.1]")?;
        }
        range("mapping.centering_stiffness_n_per_m", m.centering_stiffness_n_per_m, 0.0, 2000.0, "[0, 2000]")?;
        let d = &self.display;
        range("display.force_limit_n", d.force_limit_n, 1e-6, 50.0, "(0, 50]")?;
        range("display.velocity_filter_hz", d.velocity_filter_hz, 1.0, 500.0, "[1, 500]")?;
        self.passivity.validate().map_err(|(f, v, r)| HapticConfigError::OutOfRange {
            field: format!("passivity.{f}"),
            value: v,
            range: r,
        })?;
        match &self.device {
            DeviceConfig::None => {}
            DeviceConfig::Operator(o) => o.validate().map_err(|e| HapticConfigError::OutOfRange {
                field: format!("device.{}", e.field),
                value: e.value,
                range: e.range,
            })?,
            DeviceConfig::Udp { timeout_s, max_latency_s, .. } => {
                range("device.timeout_s", *timeout_s, 0.002, 1.0, "[0.002, 1]")?;
                range("device.max_latency_s", *max_latency_s, 0.001, 1.0, "[0.001, 1]")?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips() {
        let c = HapticConfig::default();
        c.validate().unwrap();
        let text = c.to_toml_string().unwrap();
        assert_eq!(HapticConfig::from_toml_str(&text).unwrap(), c);
    }

    /// `cargo test -p henre-haptic --lib print_default_config -- --ignored --nocapture`: the
    /// defaults as a `[haptic]` section (docs/haptic.md).
    #[test]
    #[ignore]
    fn print_default_config() {
        println!("{}", HapticConfig::default().to_toml_string().unwrap());
    }

    #[test]
    fn errors_name_the_field() {
        let e = HapticConfig::from_toml_str("[display]\nforce_limit_n = -1.0\n").unwrap_err().to_string();
        assert!(e.contains("display.force_limit_n"), "{e}");
        let e = HapticConfig::from_toml_str("[mapping]\naxes = [\"+x\", \"-x\", \"+y\"]\n").unwrap_err().to_string();
        assert!(e.contains("mapping.axes"), "{e}");
        let e = HapticConfig::from_toml_str("bogus = 1\n").unwrap_err().to_string();
        assert!(e.contains("bogus"), "{e}");
        let e = HapticConfig::from_toml_str("[device]\nbackend = \"operator\"\nskill = 2.0\n").unwrap_err().to_string();
        assert!(e.contains("device.skill"), "{e}");
        let c = HapticConfig::from_toml_str(
            "[device]\nbackend = \"udp\"\nbind = \"127.0.0.1:47110\"\npeer = \"127.0.0.1:47111\"\n",
        )
        .unwrap();
        assert!(matches!(c.device, DeviceConfig::Udp { timeout_s, .. } if timeout_s == 0.05));
        let e = HapticConfig::from_toml_str("[passivity]\nhuman_share = 3.0\n").unwrap_err().to_string();
        assert!(e.contains("passivity.human_share"), "{e}");
    }
}
