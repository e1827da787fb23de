//! The plant configuration: what is specific to the *simulated* plant (fidelity, effect
//! switches and parameters, regulator hardware configuration, relief-valve truth curve, initial
//! state, integration step). Nominal valve, cylinder, link and pump values are not repeated
//! here: they come from the machine file (`henre-machine`).
//!
//! TOML, `deny_unknown_fields`, then [`PlantConfig::validate`] which names the field and the
//! allowed range. Example:
//!
//! ```toml
//! fidelity = "hifi"                 # reduced | hifi: the base effect set
//! regulator = "load_sensing"        # load_sensing | constant_relief | electro_proportional
//! [effects.friction]                # override one effect on top of the base set
//! enabled = true
//! coulomb_n = 400.0
//! [effects.sensor_noise]
//! enabled = false
//! [integration]
//! substeps = 10                     # hydraulic sub-steps per 1 ms control tick
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::effects::{EffectError, EffectId, Effects};

/// Model fidelity: the base set of effects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// V-HEnRE (thesis §6.1): every effect off.
    Reduced,
    /// The stand-in for the real HEnRE: every effect on.
    #[default]
    Hifi,
}

impl Fidelity {
    pub fn base_effects(self) -> Effects {
        match self {
            Fidelity::Reduced => Effects::none(),
            Fidelity::Hifi => Effects::all(),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Fidelity::Reduced => "reduced",
            Fidelity::Hifi => "hifi",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "reduced" => Some(Fidelity::Reduced),
            "hifi" => Some(Fidelity::Hifi),
            _ => None,
        }
    }
}

/// Which main pressure regulator is installed (thesis §4.2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Regulator {
    /// Hydro-mechanical load sensing built into the PVG-32 (Eq. 4.5–4.7): P_s follows
    /// max P_LSi + margin through the shuttle valves.
    LoadSensing,
    /// Constant relief (LS network plugged): P_s held at `constant_relief_pa`.
    ConstantRelief,
    /// External electro-proportional relief (Sun RPEC-8WN): P_s set by V_p through
    /// `relief_curve`; the PVG's internal relief (machine max pressure) stays as the upper limit.
    #[default]
    ElectroProportional,
}

impl Regulator {
    pub fn name(self) -> &'static str {
        match self {
            Regulator::LoadSensing => "load_sensing",
            Regulator::ConstantRelief => "constant_relief",
            Regulator::ElectroProportional => "electro_proportional",
        }
    }
}

/// A parameter value in an `[effects.<name>]` table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EffectValue {
    Flag(bool),
    Number(f64),
}

/// Initial state when the plant is created (the diagnosis sets states with `set_state`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialConfig {
    /// `[θ1 (rad), y2, y3, y4 (m)]`; `None` = swing 0, cylinders at mid stroke.
    pub actuators: Option<[f64; 4]>,
    /// Pressure on the side of each actuator that does not carry the load at rest (Pa); the
    /// other side is set to hold the arm against gravity.
    pub low_side_pressure_pa: f64,
}

impl Default for InitialConfig {
    fn default() -> Self {
        Self { actuators: None, low_side_pressure_pa: 0.5e6 }
    }
}

/// Integration step sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationConfig {
    /// Sub-steps per 1 ms control tick for the stiff hydraulic/mechanical states when
    /// `oil_compliance` is on (1–100). The reduced (kinematic) structure always integrates
    /// once per tick (spool dynamics exactly discretised).
    pub substeps: u32,
}

impl Default for IntegrationConfig {
    fn default() -> Self {
        Self { substeps: 10 }
    }
}

/// The simulated plant's own configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    pub fidelity: Fidelity,
    /// Per-effect overrides on top of the fidelity's base set: `enabled` and parameters.
    pub effects: BTreeMap<String, BTreeMap<String, EffectValue>>,
    pub regulator: Regulator,
    /// Pressure compensators installed in the sections (hardware, §4.4.1; Fig. 4.26 compares
    /// with and without). Without them the meter-in flow follows the orifice law
    /// Q = K_q(x) √(P_s − P_port).
    pub compensators: bool,
    /// Setting of the constant relief (Pa), `regulator = "constant_relief"`.
    pub constant_relief_pa: f64,
    /// Electro-proportional relief truth: `[V_p (V), P_s (Pa)]` points at ample bypass flow
    /// (the knee of Fig. 4.14), strictly increasing in both, linear between points.
    pub relief_curve: Vec<[f64; 2]>,
    /// Return line (tank) pressure (Pa).
    pub tank_pressure_pa: f64,
    /// Reduced model: the in-flow falls from nominal to zero over this band of load pressure
    /// below the highest pressure the regulator can deliver (stall, §6.1) (Pa).
    pub stall_band_pa: f64,
    /// Orifices are linearised below this pressure drop (laminar region; keeps √ΔP smooth) (Pa).
    pub laminar_dp_pa: f64,
    /// Ideal compensator (compensator_saturation off) with compliance: the flow fades to zero
    /// over this available drop so oil never flows uphill (Pa).
    pub ideal_compensator_fade_pa: f64,
    pub initial: InitialConfig,
    pub integration: IntegrationConfig,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            fidelity: Fidelity::Hifi,
            effects: BTreeMap::new(),
            regulator: Regulator::ElectroProportional,
            compensators: true,
            constant_relief_pa: 10.0e6,
            // Fig. 4.13-4.14: V_p = 3, 5, 7, 10 V give roughly 2-13 MPa at ample bypass.
            relief_curve: vec![[0.0, 0.6e6], [3.0, 2.0e6], [5.0, 5.2e6], [7.0, 8.6e6], [10.0, 13.0e6]],
            tank_pressure_pa: 0.0,
            stall_band_pa: 0.5e6,
            laminar_dp_pa: 0.05e6,
            ideal_compensator_fade_pa: 0.1e6,
            initial: InitialConfig::default(),
            integration: IntegrationConfig::default(),
        }
    }
}

/// Errors of a plant configuration.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("plant config: {0}")]
    Parse(String),
    #[error("plant config: `{field}` = {value} is outside {allowed}")]
    OutOfRange { field: String, value: String, allowed: String },
    #[error("plant config: `{field}`: {reason}")]
    Invalid { field: String, reason: String },
    #[error("plant config: [effects.{effect}]: {source}")]
    Effect { effect: String, source: EffectError },
}

fn check(field: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field: field.to_string(),
            value: value.to_string(),
            allowed: format!("[{min}, {max}]"),
        })
    }
}

impl PlantConfig {
    /// Parses TOML and validates.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let c: PlantConfig = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// A default config of the given fidelity.
    pub fn with_fidelity(fidelity: Fidelity) -> Self {
        Self { fidelity, ..Self::default() }
    }

    /// The effect set: the fidelity's base with the `[effects.*]` overrides applied.
    pub fn effects(&self) -> Result<Effects, ConfigError> {
        let mut e = self.fidelity.base_effects();
        for (name, table) in &self.effects {
            let wrap = |source: EffectError| ConfigError::Effect { effect: name.clone(), source };
            let id = EffectId::from_name(name).ok_or_else(|| {
                wrap(EffectError::UnknownEffect {
                    name: name.clone(),
                    known: EffectId::ALL.iter().map(|i| i.name()).collect::<Vec<_>>().join(", "),
                })
            })?;
            for (key, value) in table {
                match (key.as_str(), value) {
                    ("enabled", EffectValue::Flag(b)) => e.enable(id, *b),
                    ("enabled", EffectValue::Number(_)) => {
                        return Err(ConfigError::Invalid {
                            field: format!("effects.{name}.enabled"),
                            reason: "must be true or false".into(),
                        });
                    }
                    (_, EffectValue::Number(v)) => e.set_param(id, key, *v).map_err(wrap)?,
                    (_, EffectValue::Flag(_)) => {
                        return Err(ConfigError::Invalid {
                            field: format!("effects.{name}.{key}"),
                            reason: "must be a number".into(),
                        });
                    }
                }
            }
        }
        e.validate().map_err(|source| ConfigError::Effect { effect: "*".into(), source })?;
        Ok(e)
    }

    /// Replaces the effect overrides so that [`PlantConfig::effects`] returns exactly `e`
    /// (every effect written out with its switch and parameters).
    pub fn set_effects(&mut self, e: &Effects) {
        self.effects.clear();
        for id in EffectId::ALL {
            let mut table = BTreeMap::new();
            table.insert("enabled".to_string(), EffectValue::Flag(e.is_on(id)));
            for (i, ps) in id.spec().params.iter().enumerate() {
                table.insert(ps.name.to_string(), EffectValue::Number(e.settings(id).params[i]));
            }
            self.effects.insert(id.name().to_string(), table);
        }
    }

    /// Checks every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.effects()?;
        check("constant_relief_pa", self.constant_relief_pa, 0.2e6, 40.0e6)?;
        check("tank_pressure_pa", self.tank_pressure_pa, 0.0, 2.0e6)?;
        check("stall_band_pa", self.stall_band_pa, 1.0e3, 5.0e6)?;
        check("laminar_dp_pa", self.laminar_dp_pa, 1.0e2, 1.0e6)?;
        check("ideal_compensator_fade_pa", self.ideal_compensator_fade_pa, 1.0e3, 2.0e6)?;
        check("initial.low_side_pressure_pa", self.initial.low_side_pressure_pa, 0.0, 20.0e6)?;
        if let Some(a) = &self.initial.actuators {
            for (i, v) in a.iter().enumerate() {
                if !v.is_finite() {
                    return Err(ConfigError::Invalid {
                        field: format!("initial.actuators[{i}]"),
                        reason: "must be finite".into(),
                    });
                }
            }
        }
        let n = self.integration.substeps;
        if !(1..=100).contains(&n) {
            return Err(ConfigError::OutOfRange {
                field: "integration.substeps".into(),
                value: n.to_string(),
                allowed: "[1, 100]".into(),
            });
        }
        if self.relief_curve.len() < 2 {
            return Err(ConfigError::Invalid {
                field: "relief_curve".into(),
                reason: "needs at least two [V, Pa] points".into(),
            });
        }
        for (i, pt) in self.relief_curve.iter().enumerate() {
            check(&format!("relief_curve[{i}][0] (V)"), pt[0], 0.0, 10.0)?;
            check(&format!("relief_curve[{i}][1] (Pa)"), pt[1], 0.0, 40.0e6)?;
            if i > 0 {
                let prev = self.relief_curve[i - 1];
                if !(pt[0] > prev[0] && pt[1] > prev[1]) {
                    return Err(ConfigError::Invalid {
                        field: format!("relief_curve[{i}]"),
                        reason: "points must increase strictly in voltage and pressure".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Electro-proportional relief setting at ample bypass for a voltage (Pa), linear between
    /// the curve points and held constant beyond its ends.
    pub fn relief_pressure(&self, volts: f64) -> f64 {
        relief_curve_eval(&self.relief_curve, volts)
    }
}

pub(crate) fn relief_curve_eval(curve: &[[f64; 2]], volts: f64) -> f64 {
    let Some(first) = curve.first() else { return 0.0 };
    if !(volts > first[0]) {
        return first[1];
    }
    for w in curve.windows(2) {
        let (a, b) = (w[0], w[1]);
        if volts <= b[0] {
            return a[1] + (b[1] - a[1]) * (volts - a[0]) / (b[0] - a[0]);
        }
    }
    curve[curve.len() - 1][1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_hifi_has_all_effects() {
        let c = PlantConfig::default();
        c.validate().unwrap();
        assert_eq!(c.effects().unwrap(), Effects::all());
        assert_eq!(PlantConfig::with_fidelity(Fidelity::Reduced).effects().unwrap(), Effects::none());
    }

    #[test]
    fn toml_overrides_and_errors() {
        let c = PlantConfig::from_toml(
            "fidelity = \"reduced\"\nregulator = \"load_sensing\"\n[effects.friction]\nenabled = true\ncoulomb_n = 400\n",
        )
        .unwrap();
        let e = c.effects().unwrap();
        assert!(e.is_on(EffectId::Friction) && !e.is_on(EffectId::Deadband));
        assert_eq!(e.param(EffectId::Friction, "coulomb_n").unwrap(), 400.0);
        let err = PlantConfig::from_toml("fidelty = \"hifi\"\n").unwrap_err().to_string();
        assert!(err.contains("fidelty"), "{err}");
        let err = PlantConfig::from_toml("[effects.friction]\ncoulomb_n = -3.0\n").unwrap_err().to_string();
        assert!(err.contains("coulomb_n") && err.contains("outside"), "{err}");
        let err = PlantConfig::from_toml("[effects.fricton]\nenabled = true\n").unwrap_err().to_string();
        assert!(err.contains("unknown effect `fricton`"), "{err}");
        let err = PlantConfig::from_toml("[integration]\nsubsteps = 0\n").unwrap_err().to_string();
        assert!(err.contains("integration.substeps") && err.contains("[1, 100]"), "{err}");
        let err = PlantConfig::from_toml("relief_curve = [[0.0, 1e6], [5.0, 0.5e6]]\n").unwrap_err().to_string();
        assert!(err.contains("relief_curve[1]"), "{err}");
        let err = PlantConfig::from_toml("tank_pressure_pa = -1.0\n").unwrap_err().to_string();
        assert!(err.contains("tank_pressure_pa"), "{err}");
    }

    #[test]
    fn set_effects_round_trips() {
        let mut e = Effects::none();
        e.apply_spec("friction=coulomb_n:700,backlash").unwrap();
        let mut c = PlantConfig::default();
        c.set_effects(&e);
        assert_eq!(c.effects().unwrap(), e);
        let text = toml::to_string(&c).unwrap();
        assert_eq!(PlantConfig::from_toml(&text).unwrap().effects().unwrap(), e);
    }

    #[test]
    fn relief_curve_interpolates() {
        let c = PlantConfig::default();
        assert_eq!(c.relief_pressure(3.0), 2.0e6);
        assert!((c.relief_pressure(4.0) - 3.6e6).abs() < 1.0);
        assert_eq!(c.relief_pressure(-1.0), 0.6e6);
        assert_eq!(c.relief_pressure(f64::NAN), 0.6e6);
        assert_eq!(c.relief_pressure(12.0), 13.0e6);
    }
}
