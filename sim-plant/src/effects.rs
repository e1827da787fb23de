//! The effect library: every phenomenon of the high-fidelity plant beyond the reduced model
//! (V-HEnRE, thesis §6.1) is a named **effect** that can be switched on and off and
//! parameterised on its own. `reduced` = no effect, `hifi` = every effect at its default.
//!
//! The registry ([`REGISTRY`]) names each effect, says what physics it adds (with the thesis
//! section/equation), and lists its parameters with unit, default, allowed range and whether a
//! diagnosis should fit it ([`ParamSpec::fit`]: the one to three parameters that carry the
//! effect; the others are shape constants). The allowed range is also the search box a fit may
//! use. The gap diagnosis (DESIGN §4) reuses exactly this library: it switches candidates on
//! over the reduced model and fits their `fit` parameters.
//!
//! Text form (CLI `--effects`, [`Effects::apply_spec`]): a comma-separated list of
//! `name`, `name=key:value;key:value`, `-name` (switch off), `all` or `none`, applied left to
//! right on top of the fidelity's base set, e.g. `friction=coulomb_n:500,-sensor_noise`.

use std::fmt::Write as _;

/// Maximum number of parameters of one effect.
pub const MAX_PARAMS: usize = 8;

/// The effects, in registry order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum EffectId {
    FlowGain = 0,
    Deadband,
    SpoolDelay,
    PilotStarvation,
    PumpSaturation,
    CompensatorSaturation,
    Friction,
    Backlash,
    OilCompliance,
    Leakage,
    FlowMeterLag,
    ReliefBypassDependence,
    RigidBody,
    SensorNoise,
    Temperature,
}

/// Number of effects.
pub const N_EFFECTS: usize = 15;

impl EffectId {
    pub const ALL: [EffectId; N_EFFECTS] = [
        EffectId::FlowGain,
        EffectId::Deadband,
        EffectId::SpoolDelay,
        EffectId::PilotStarvation,
        EffectId::PumpSaturation,
        EffectId::CompensatorSaturation,
        EffectId::Friction,
        EffectId::Backlash,
        EffectId::OilCompliance,
        EffectId::Leakage,
        EffectId::FlowMeterLag,
        EffectId::ReliefBypassDependence,
        EffectId::RigidBody,
        EffectId::SensorNoise,
        EffectId::Temperature,
    ];

    pub fn spec(self) -> &'static EffectSpec {
        &REGISTRY[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.spec().name
    }

    pub fn from_name(name: &str) -> Option<EffectId> {
        REGISTRY.iter().find(|s| s.name == name).map(|s| s.id)
    }
}

/// One parameter of an effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub unit: &'static str,
    /// The value of the hifi plant (the stand-in for the real HEnRE).
    pub default: f64,
    pub min: f64,
    pub max: f64,
    /// A diagnosis fits this parameter (the others are shape constants held at the default).
    pub fit: bool,
    pub description: &'static str,
}

/// One effect of the registry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffectSpec {
    pub id: EffectId,
    pub name: &'static str,
    /// The physics it adds, with the thesis reference.
    pub description: &'static str,
    pub params: &'static [ParamSpec],
}

impl EffectSpec {
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }

    /// Names of the parameters a diagnosis fits.
    pub fn fit_params(&self) -> impl Iterator<Item = &'static ParamSpec> {
        self.params.iter().filter(|p| p.fit)
    }
}

const fn p(
    name: &'static str,
    unit: &'static str,
    default: f64,
    min: f64,
    max: f64,
    fit: bool,
    description: &'static str,
) -> ParamSpec {
    ParamSpec { name, unit, default, min, max, fit, description }
}

/// L/min in m³/s.
const LPM: f64 = 1.0e-3 / 60.0;

/// The registry: every effect with its parameters and defaults.
pub static REGISTRY: [EffectSpec; N_EFFECTS] = [
    EffectSpec {
        id: EffectId::FlowGain,
        name: "flow_gain",
        description: "actual/expected steady flow K_flow differs from 1, per direction (Eq. 4.51); the \
                      reduced model assumes actual flow = expected flow (§6.4)",
        params: &[
            p("gain_extend", "1", 1.10, 0.5, 1.6, true, "K_flow for positive spool (extend, +θ1)"),
            p("gain_retract", "1", 0.93, 0.5, 1.6, true, "K_flow for negative spool (retract, −θ1)"),
        ],
    },
    EffectSpec {
        id: EffectId::Deadband,
        name: "deadband",
        description: "the true spool overlap and neutral position differ from the machine file's \
                      nominal dead band (SPEC §3.1: up to 30 % of travel on proportional valves)",
        params: &[
            p("width_scale", "1", 1.25, 0.3, 3.0, true, "true overlap / nominal overlap"),
            p("offset_m", "m", 0.1e-3, -1.5e-3, 1.5e-3, true, "spool neutral offset (shifts the dead band)"),
        ],
    },
    EffectSpec {
        id: EffectId::SpoolDelay,
        name: "spool_delay",
        description: "the pure delay of Eq. 4.4 is replaced by its cause: the 40 Hz PWM of the PVES \
                      samples and holds the spool command (mean delay half a period), plus a \
                      residual transport delay",
        params: &[
            p("pwm_hz", "Hz", 40.0, 5.0, 1000.0, true, "PWM frequency of the solenoid bridge"),
            p("delay_s", "s", 0.002, 0.0, 0.05, true, "transport delay after the sample-and-hold"),
        ],
    },
    EffectSpec {
        id: EffectId::PilotStarvation,
        name: "pilot_starvation",
        description: "the pilot pressure P_p comes from a reducing valve (set point in the machine \
                      file) fed by P_s; when P_s is low the PVES bridge is starved and the spool \
                      slows: dead-band crossing ≈ 50 ms at P_s > 2.76 MPa, up to ≈ 110 ms below \
                      2.07 MPa (§4.2.1, Fig. 4.6)",
        params: &[
            p(
                "dp_reducer_pa",
                "Pa",
                0.35e6,
                0.0,
                3.0e6,
                true,
                "pressure drop across the reducing valve (P_p = P_s − drop, at most the set point)",
            ),
            p("exponent", "1", 1.3, 0.25, 4.0, true, "spool bandwidth ∝ (P_p / set point)^exponent"),
            p("min_speed", "1", 0.05, 0.01, 1.0, false, "lowest relative spool bandwidth (return spring)"),
            p("tau_s", "s", 0.01, 0.001, 0.2, false, "time constant of the pilot line"),
        ],
    },
    EffectSpec {
        id: EffectId::PumpSaturation,
        name: "pump_saturation",
        description: "the fixed-displacement pump loses flow with pressure (volumetric efficiency) \
                      and, when the valves ask for more than it delivers, the flow goes to the \
                      lowest-pressure functions first instead of being shared evenly (§4.3.3)",
        params: &[p(
            "efficiency_loss",
            "1",
            0.06,
            0.0,
            0.4,
            true,
            "fraction of the flow lost at the machine's maximum pressure (linear in P_s)",
        )],
    },
    EffectSpec {
        id: EffectId::CompensatorSaturation,
        name: "compensator_saturation",
        description: "the pressure compensators are real valves (Eq. 4.46-4.48): first-order \
                      dynamics; wide open below their margin F0/A_v so flow follows the orifice \
                      law ∝ √ΔP (Fig. 4.26); at their closing limit (low load pressure, high P_s) \
                      they cannot throttle enough and the flow gain exceeds 1 (boom ripple, §4.4.4)",
        params: &[
            p("margin_scale", "1", 1.0, 0.3, 2.0, true, "true F0/A_v over the machine file's compensator margin"),
            p("tau_s", "s", 0.004, 0.0005, 0.05, true, "compensator spool time constant"),
            p(
                "min_opening",
                "1",
                0.015,
                0.0,
                0.5,
                true,
                "smallest opening of the compensator (relative to fully open)",
            ),
            p("area_ratio", "1", 2.5, 1.0, 10.0, false, "full compensator orifice / full metering orifice"),
        ],
    },
    EffectSpec {
        id: EffectId::Friction,
        name: "friction",
        description: "cylinder friction: direction-dependent viscous and quadratic terms (Eq. 5.3) \
                      plus Coulomb friction with a Stribeck breakaway peak; values for the boom \
                      cylinder, the others scaled by their cap area",
        params: &[
            p("bv_extend_ns_m", "N·s/m", 2500.0, 0.0, 5.0e4, true, "viscous coefficient b_v⁺, extending"),
            p("bv_retract_ns_m", "N·s/m", 3500.0, 0.0, 5.0e4, true, "viscous coefficient b_v⁻, retracting"),
            p("bq_extend_ns2_m2", "N·s²/m²", 1.5e4, 0.0, 5.0e5, false, "quadratic coefficient b_q⁺"),
            p("bq_retract_ns2_m2", "N·s²/m²", 2.0e4, 0.0, 5.0e5, false, "quadratic coefficient b_q⁻"),
            p("coulomb_n", "N", 250.0, 0.0, 5000.0, true, "Coulomb friction force"),
            p("stribeck_n", "N", 150.0, 0.0, 5000.0, false, "extra breakaway force at rest (Stribeck peak)"),
            p(
                "stribeck_velocity_m_s",
                "m/s",
                0.004,
                1.0e-4,
                0.1,
                false,
                "Stribeck velocity (also the smoothing of the Coulomb step)",
            ),
        ],
    },
    EffectSpec {
        id: EffectId::Backlash,
        name: "backlash",
        description: "play in the swing linkage: the swing frame follows the swing cylinders only \
                      after the gap is taken up; with feedback this makes the swing limit cycle \
                      (§7.3.7)",
        params: &[
            p("gap_rad", "rad", 0.012, 0.0, 0.1, true, "total angular play"),
            p("stiffness_nm_rad", "N·m/rad", 2.0e5, 1.0e3, 1.0e7, false, "contact stiffness once the gap is closed"),
            p("damping_nms_rad", "N·m·s/rad", 2.0e3, 0.0, 1.0e5, false, "contact damping"),
            p("drive_inertia_kgm2", "kg·m²", 4.0, 0.1, 100.0, false, "inertia on the cylinder side of the gap"),
        ],
    },
    EffectSpec {
        id: EffectId::OilCompliance,
        name: "oil_compliance",
        description: "the oil, hoses and the supply line are compressible: cap/rod and supply \
                      pressure states with bulk modulus and line volumes, meter-in and meter-out \
                      orifices (Eq. 4.14-4.17); pump saturation and stall then come from the supply \
                      pressure state instead of the kinematic rule",
        params: &[
            p(
                "bulk_modulus_pa",
                "Pa",
                0.9e9,
                1.0e8,
                2.0e9,
                true,
                "effective bulk modulus (oil with hoses and entrained air)",
            ),
            p(
                "line_volume_m3",
                "m³",
                3.0e-4,
                2.0e-5,
                5.0e-3,
                true,
                "dead volume of each work port (hose and cylinder end)",
            ),
            p(
                "supply_volume_m3",
                "m³",
                8.0e-4,
                5.0e-5,
                1.0e-2,
                false,
                "volume between pump, relief and the valve inlets",
            ),
        ],
    },
    EffectSpec {
        id: EffectId::Leakage,
        name: "leakage",
        description: "internal leakage: across each piston (cap ↔ rod) and from each work port \
                      through the closed spool to tank, so a loaded cylinder drifts slowly",
        params: &[
            p("piston_m3s_pa", "m³/(s·Pa)", 2.0e-13, 0.0, 1.0e-10, true, "laminar piston leakage coefficient"),
            p(
                "spool_m3s_pa",
                "m³/(s·Pa)",
                5.0e-14,
                0.0,
                1.0e-10,
                true,
                "laminar spool leakage coefficient, per work port",
            ),
        ],
    },
    EffectSpec {
        id: EffectId::FlowMeterLag,
        name: "flow_meter_lag",
        description: "the HYDAC EVS 3100 pump flow meter: ≈ 50 ms first-order lag and a 6-60 L/min \
                      range (reads 0 below it, saturates above) (SPEC §1)",
        params: &[
            p("tau_s", "s", 0.05, 0.001, 1.0, true, "time constant"),
            p("min_m3s", "m³/s", 6.0 * LPM, 0.0, 20.0 * LPM, false, "lowest flow the meter reads"),
            p("max_m3s", "m³/s", 60.0 * LPM, 20.0 * LPM, 200.0 * LPM, false, "highest flow the meter reads"),
        ],
    },
    EffectSpec {
        id: EffectId::ReliefBypassDependence,
        name: "relief_bypass_dependence",
        description: "a relief valve regulates only while enough flow bypasses it: above the knee \
                      (≈ 10 L/min) P_s depends mainly on its setting and rises slightly with flow, \
                      below it the pressure falls off sharply (Fig. 4.13-4.14; all three regulators, \
                      §4.1)",
        params: &[
            p(
                "knee_m3s",
                "m³/s",
                10.0 * LPM,
                1.0 * LPM,
                30.0 * LPM,
                true,
                "bypass flow below which regulation is lost",
            ),
            p(
                "rise_per_m3s",
                "s/m³",
                180.0,
                0.0,
                3000.0,
                true,
                "relative pressure rise per bypass flow above the knee (P = P_set (1 + rise (Q − Q_knee)))",
            ),
            p(
                "exponent",
                "1",
                1.5,
                1.0,
                10.0,
                false,
                "sharpness: P = P_set·(1 − (1 − Q/Q_knee)^exponent) below the knee",
            ),
            p("tau_s", "s", 0.02, 0.001, 0.5, false, "time constant of the bypass flow the relief responds to"),
        ],
    },
    EffectSpec {
        id: EffectId::RigidBody,
        name: "rigid_body",
        description: "coupled rigid-body dynamics of swing and arm (Lagrange, Appendix B): \
                      pose-dependent inertia, off-diagonal coupling, Coriolis and centrifugal \
                      terms. Without oil_compliance the motion stays flow-imposed and the inverse \
                      dynamics add the inertial load to the pressures; with oil_compliance but \
                      without it each joint keeps only its own (diagonal) inertia",
        params: &[p(
            "inertia_scale",
            "1",
            1.0,
            0.3,
            3.0,
            true,
            "true inertia / machine-file inertia (masses and link inertias)",
        )],
    },
    EffectSpec {
        id: EffectId::SensorNoise,
        name: "sensor_noise",
        description: "seeded Gaussian noise and ADC quantisation on every measured channel",
        params: &[
            p("pressure_sigma_pa", "Pa", 15.0e3, 0.0, 1.0e6, true, "pressure transducers"),
            p("position_sigma_m", "m", 3.0e-5, 0.0, 1.0e-2, true, "cylinder length sensors"),
            p("angle_sigma_rad", "rad", 2.0e-4, 0.0, 1.0e-1, false, "swing rotary sensor"),
            p("spool_sigma_m", "m", 1.0e-5, 0.0, 1.0e-3, false, "PVES spool position output"),
            p("flow_sigma_m3s", "m³/s", 2.0e-6, 0.0, 1.0e-4, false, "flow meter"),
            p("temperature_sigma_c", "°C", 0.05, 0.0, 5.0, false, "oil temperature"),
            p("force_sigma_n", "N", 20.0, 0.0, 1.0e4, false, "load pin and link load cell"),
            p("adc_bits", "bit", 12.0, 6.0, 24.0, false, "ADC resolution over each sensor's range"),
        ],
    },
    EffectSpec {
        id: EffectId::Temperature,
        name: "temperature",
        description: "the oil warms from its initial to its final temperature (first order) and hot \
                      oil gives more flow for the same spool (ρ and C_d, Eq. 4.1: K_flow > 1 hot, \
                      < 1 cold); the reduced model runs at the reference temperature",
        params: &[
            p("initial_c", "°C", 38.0, -20.0, 100.0, true, "oil temperature at the start"),
            p("final_c", "°C", 55.0, -20.0, 100.0, false, "temperature the oil settles at"),
            p("tau_s", "s", 1200.0, 1.0, 1.0e5, false, "warm-up time constant"),
            p("gain_per_k", "1/K", 0.004, 0.0, 0.03, true, "relative flow change per kelvin from the reference"),
            p("reference_c", "°C", 40.0, -20.0, 100.0, false, "temperature at which the machine file's flows hold"),
        ],
    },
];

/// Errors of an effect specification.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EffectError {
    #[error("unknown effect `{name}` (known: {known})")]
    UnknownEffect { name: String, known: String },
    #[error("effect `{effect}` has no parameter `{param}` (its parameters: {known})")]
    UnknownParam { effect: &'static str, param: String, known: String },
    #[error("effect `{effect}`: parameter `{param}` = {value} is outside [{min}, {max}] {unit}")]
    OutOfRange { effect: &'static str, param: &'static str, value: f64, min: f64, max: f64, unit: &'static str },
    #[error("effect `{effect}`: parameter `{param}`: `{value}` is not a number")]
    NotANumber { effect: &'static str, param: String, value: String },
    #[error("effect `{effect}`: `{item}` is not `key:value`")]
    Syntax { effect: String, item: String },
    #[error("effect `{effect}`: {reason}")]
    Inconsistent { effect: &'static str, reason: String },
}

fn known_effects() -> String {
    REGISTRY.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
}

/// On/off and parameter values of one effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffectSettings {
    pub enabled: bool,
    /// Parameter values in the order of [`EffectSpec::params`] (unused slots 0).
    pub params: [f64; MAX_PARAMS],
}

/// The state of the whole library: which effects are on and their parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Effects {
    settings: [EffectSettings; N_EFFECTS],
}

impl Default for Effects {
    fn default() -> Self {
        Self::none()
    }
}

impl Effects {
    fn with_all(enabled: bool) -> Self {
        let mut settings = [EffectSettings { enabled, params: [0.0; MAX_PARAMS] }; N_EFFECTS];
        for (s, spec) in settings.iter_mut().zip(REGISTRY.iter()) {
            for (v, ps) in s.params.iter_mut().zip(spec.params) {
                *v = ps.default;
            }
        }
        Self { settings }
    }

    /// The reduced model: every effect off (parameters at their defaults).
    pub fn none() -> Self {
        Self::with_all(false)
    }

    /// The hifi plant: every effect on at its defaults.
    pub fn all() -> Self {
        Self::with_all(true)
    }

    /// Only `ids` on.
    pub fn only(ids: &[EffectId]) -> Self {
        let mut e = Self::none();
        for &id in ids {
            e.enable(id, true);
        }
        e
    }

    pub fn is_on(&self, id: EffectId) -> bool {
        self.settings[id as usize].enabled
    }

    pub fn enable(&mut self, id: EffectId, on: bool) {
        self.settings[id as usize].enabled = on;
    }

    pub fn settings(&self, id: EffectId) -> &EffectSettings {
        &self.settings[id as usize]
    }

    /// Effects switched on, in registry order.
    pub fn enabled(&self) -> impl Iterator<Item = EffectId> + '_ {
        EffectId::ALL.into_iter().filter(|&id| self.is_on(id))
    }

    /// Value of a parameter. Panics only on a name that is not in the registry, which is a
    /// programming error inside this crate (names are compile-time constants here).
    pub(crate) fn get(&self, id: EffectId, name: &str) -> f64 {
        let i = id.spec().param_index(name).unwrap_or_else(|| unreachable!("no parameter {name} in {}", id.name()));
        self.settings[id as usize].params[i]
    }

    /// Value of a parameter by name.
    pub fn param(&self, id: EffectId, name: &str) -> Result<f64, EffectError> {
        let spec = id.spec();
        let i = spec.param_index(name).ok_or_else(|| EffectError::UnknownParam {
            effect: spec.name,
            param: name.to_string(),
            known: spec.params.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })?;
        Ok(self.settings[id as usize].params[i])
    }

    /// Sets a parameter (checked against the registry range). Does not switch the effect on.
    pub fn set_param(&mut self, id: EffectId, name: &str, value: f64) -> Result<(), EffectError> {
        let spec = id.spec();
        let i = spec.param_index(name).ok_or_else(|| EffectError::UnknownParam {
            effect: spec.name,
            param: name.to_string(),
            known: spec.params.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })?;
        let ps = &spec.params[i];
        if !value.is_finite() || value < ps.min || value > ps.max {
            return Err(EffectError::OutOfRange {
                effect: spec.name,
                param: ps.name,
                value,
                min: ps.min,
                max: ps.max,
                unit: ps.unit,
            });
        }
        self.settings[id as usize].params[i] = value;
        Ok(())
    }

    /// Cross-parameter checks (ranges are checked on every set).
    pub fn validate(&self) -> Result<(), EffectError> {
        for id in EffectId::ALL {
            let spec = id.spec();
            for (i, ps) in spec.params.iter().enumerate() {
                let v = self.settings[id as usize].params[i];
                if !v.is_finite() || v < ps.min || v > ps.max {
                    return Err(EffectError::OutOfRange {
                        effect: spec.name,
                        param: ps.name,
                        value: v,
                        min: ps.min,
                        max: ps.max,
                        unit: ps.unit,
                    });
                }
            }
        }
        let lo = self.get(EffectId::FlowMeterLag, "min_m3s");
        let hi = self.get(EffectId::FlowMeterLag, "max_m3s");
        if lo >= hi {
            return Err(EffectError::Inconsistent {
                effect: "flow_meter_lag",
                reason: format!("min_m3s = {lo} must be below max_m3s = {hi}"),
            });
        }
        Ok(())
    }

    /// Applies a text specification (module docs) on top of `self`.
    pub fn apply_spec(&mut self, spec: &str) -> Result<(), EffectError> {
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            match item {
                "all" => {
                    for id in EffectId::ALL {
                        self.enable(id, true);
                    }
                    continue;
                }
                "none" => {
                    for id in EffectId::ALL {
                        self.enable(id, false);
                    }
                    continue;
                }
                _ => {}
            }
            let (off, body) = match item.strip_prefix('-').or_else(|| item.strip_prefix('!')) {
                Some(rest) => (true, rest.trim()),
                None => (false, item),
            };
            let (name, params) = match body.split_once('=') {
                Some((n, p)) => (n.trim(), Some(p)),
                None => (body, None),
            };
            let id = EffectId::from_name(name)
                .ok_or_else(|| EffectError::UnknownEffect { name: name.to_string(), known: known_effects() })?;
            if let Some(params) = params {
                for kv in params.split(';').map(str::trim).filter(|s| !s.is_empty()) {
                    let (k, v) = kv
                        .split_once(':')
                        .ok_or_else(|| EffectError::Syntax { effect: name.to_string(), item: kv.to_string() })?;
                    let (k, v) = (k.trim(), v.trim());
                    let value: f64 = v.parse().map_err(|_| EffectError::NotANumber {
                        effect: id.name(),
                        param: k.to_string(),
                        value: v.to_string(),
                    })?;
                    self.set_param(id, k, value)?;
                }
            }
            self.enable(id, !off);
        }
        self.validate()
    }

    /// A compact text form that [`Effects::apply_spec`] reads back (on top of `none`): the
    /// effects switched on, each with the parameters that differ from the default.
    pub fn to_spec(&self) -> String {
        let mut out = String::new();
        for id in self.enabled() {
            if !out.is_empty() {
                out.push(',');
            }
            out.push_str(id.name());
            let spec = id.spec();
            let mut first = true;
            for (i, ps) in spec.params.iter().enumerate() {
                let v = self.settings[id as usize].params[i];
                if v != ps.default {
                    out.push(if first { '=' } else { ';' });
                    first = false;
                    let _ = write!(out, "{}:{}", ps.name, v);
                }
            }
        }
        if out.is_empty() { "none".to_string() } else { out }
    }
}

/// The registry as a human-readable table (for `henre sim effects`).
pub fn registry_text() -> String {
    let mut s = String::new();
    for spec in REGISTRY.iter() {
        let _ = writeln!(s, "{}\n    {}", spec.name, spec.description);
        for ps in spec.params {
            let _ = writeln!(
                s,
                "    {:<24} default {:<12} range [{}, {}] {}{}  {}",
                ps.name,
                format!("{}", ps.default),
                ps.min,
                ps.max,
                ps.unit,
                if ps.fit { "  (fit)" } else { "" },
                ps.description
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_is_consistent() {
        for (i, spec) in REGISTRY.iter().enumerate() {
            assert_eq!(spec.id as usize, i, "{} out of order", spec.name);
            assert!(spec.params.len() <= MAX_PARAMS);
            assert!(spec.params.iter().any(|p| p.fit), "{} has no fit parameter", spec.name);
            for p in spec.params {
                assert!(p.min <= p.default && p.default <= p.max, "{}.{} default outside its range", spec.name, p.name);
            }
        }
        assert!(Effects::all().validate().is_ok());
        assert_eq!(Effects::all().enabled().count(), N_EFFECTS);
        assert_eq!(Effects::none().enabled().count(), 0);
    }

    #[test]
    fn docs_list_every_effect() {
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/plant.md")).unwrap();
        for spec in REGISTRY.iter() {
            assert!(doc.contains(&format!("`{}`", spec.name)), "docs/plant.md does not describe `{}`", spec.name);
        }
    }

    #[test]
    fn spec_parsing() {
        let mut e = Effects::none();
        e.apply_spec("friction=coulomb_n:500;bv_extend_ns_m:1000, deadband").unwrap();
        assert!(e.is_on(EffectId::Friction) && e.is_on(EffectId::Deadband));
        assert_eq!(e.param(EffectId::Friction, "coulomb_n").unwrap(), 500.0);
        assert_eq!(e.param(EffectId::Friction, "bv_extend_ns_m").unwrap(), 1000.0);
        let mut h = Effects::all();
        h.apply_spec("-sensor_noise,!backlash").unwrap();
        assert!(!h.is_on(EffectId::SensorNoise) && !h.is_on(EffectId::Backlash) && h.is_on(EffectId::Friction));
        // round trip through the compact form
        let mut back = Effects::none();
        back.apply_spec(&e.to_spec()).unwrap();
        assert_eq!(back, e);
        let mut n = Effects::all();
        n.apply_spec("none").unwrap();
        assert_eq!(n.enabled().count(), 0);
    }

    #[test]
    fn spec_errors_are_clear() {
        let mut e = Effects::none();
        let err = e.apply_spec("frictoin").unwrap_err().to_string();
        assert!(err.contains("unknown effect `frictoin`") && err.contains("friction"), "{err}");
        let err = e.apply_spec("friction=colomb:3").unwrap_err().to_string();
        assert!(err.contains("no parameter `colomb`") && err.contains("coulomb_n"), "{err}");
        let err = e.apply_spec("friction=coulomb_n:-1").unwrap_err().to_string();
        assert!(err.contains("outside [0, 5000]"), "{err}");
        let err = e.apply_spec("friction=coulomb_n:abc").unwrap_err().to_string();
        assert!(err.contains("not a number"), "{err}");
        let err = e.apply_spec("friction=coulomb_n").unwrap_err().to_string();
        assert!(err.contains("not `key:value`"), "{err}");
    }
}
