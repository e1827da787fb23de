//! The closed-loop scenarios of issue 5 (thesis §4.3–4.4), each a function of a
//! [`ScenarioRequest`] (plant fidelity, controller, regulator, K_flow) and a seed:
//!
//! | name | source | what it shows | thesis |
//! |---|---|---|---|
//! | `elbow`, `arc` | SPEC §4 paths through the planner, time-scaled under the flow limiter by default | task/cylinder tracking envelopes, P-only vs PI-lead | Fig. 4.35–4.37 |
//! | `elbow-slow` | the Elbow with its second leg in 7 s | the envelopes where the flow suffices (see below) | Fig. 4.36 |
//! | `boom-sine-cl` | boom sine 5 cm, 0.25 Hz in cylinder space | P_s under each regulator; sustained oscillation under hydro-mechanical LS | Fig. 4.11, 4.21 |
//! | `flow-low`, `flow-low-no-limiter` | fast diagonal wrist cycles in resolved rate mode at idle pump flow (15 L/min), not time-scaled; on hifi with [`overrunning_load_controller`] | P_s collapse without the limiter; γ keeps P_s and the direction | Fig. 4.15–4.19 |
//! | `flow-high`, `flow-high-no-limiter` | the same at rated pump flow (35 L/min) | the limiter is rarely active | Fig. 4.20 |
//! | `direction-change`, `direction-change-no-dead-zone` | boom retract → extend → rest | limit cycle without the input dead-zone | Fig. 4.34 |
//! | `boom-ramp` | boom triangle at 3 cm/s, K_flow = 0.8 unless given | zero ramp error with PI-lead, Δ/((1+Δ)K_p) with P-only | Fig. 4.33, Eq. 4.52 |
//!
//! On the JD 47 machine file the SPEC Elbow's second leg (r 210 → 140 cm in 5 s, minimum
//! jerk) asks for 31.5 L/min of pump-fed flow at its peak (stick 24.2 L/min), more than the
//! 35 − 10 = 25 L/min the flow limiter allows at rated pump flow with Q_min = 10 L/min. Played
//! at its own pace (`time_scaling: Some(false)`, `--time-scaling off`) γ falls to ≈ 0.37 and the
//! wrist lags its path by several cm whatever the controller. With path time-scaling
//! ([`crate::time_scaling`], the default for `elbow`, `elbow-slow`, `arc`) the path is slowed
//! to σ ≥ 0.69 (0.82 s longer on hifi), γ stays 1 and the envelopes hold against the slowed
//! reference; `elbow-slow` (7 s) stays within the limit either way. The flow-* cycles are not
//! time-scaled by default: they exist to show the limiter acting.
//!
//! The flow-limiter cycles are sent in rate mode, as a joystick or a rate-mode handle would send
//! them: in position mode a path the limited machine cannot follow runs away from it,
//! K_p (y_d − y) grows without bound and γ falls towards 0.
//!
//! Relief map: the supervisor inverts [`ReliefMap::calibrated_default`] (the map `henre
//! calibrate relief` measured on the default hifi plant, embedded in the supervisor crate) unless
//! the request's supervisor config carries its own.
//!
//! Regulators: `els` = electronic LS + MWMF through the electro-proportional relief (plant
//! `electro_proportional`); `hydromech` = the PVG's hydro-mechanical LS (plant `load_sensing`,
//! the supervisor sends no pressure request); `constant` = a constant 8 MPa request through the
//! same electro-proportional relief.

use std::path::PathBuf;

use henre_haptic::paths::plane_pose;
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_sim_plant::{EffectId, Fidelity, NoEnvironment, PlantConfig, Regulator};
use henre_supervisor::{RegulatorMode, ReliefMap, SupervisorConfig};

use crate::chain::LoopConfig;
use crate::plots::Figure;
use crate::run::{RunError, RunOptions, RunOutcome, run};
use crate::source::{CommandSource, CylinderProfile, CylinderSource, Leg, PATH_PHI_RAD, TaskPath};
use crate::time_scaling::{TimeScaledPath, TimeScalingConfig, TimeScalingError};

/// Velocity/flow controller (§4.4.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Controller {
    /// Double-lead-PI G_CQ (Eq. 4.55, Table 4.1).
    PiLead,
    /// Position feedback only (K_Q = 0).
    POnly,
}

impl Controller {
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "pi-lead" => Some(Self::PiLead),
            "p-only" => Some(Self::POnly),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::PiLead => "pi-lead",
            Self::POnly => "p-only",
        }
    }
}

/// Pressure regulation (§4.2.2, §4.3.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RegulatorChoice {
    Els,
    HydroMech,
    Constant,
}

impl RegulatorChoice {
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "els" => Some(Self::Els),
            "hydromech" => Some(Self::HydroMech),
            "constant" => Some(Self::Constant),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Els => "els",
            Self::HydroMech => "hydromech",
            Self::Constant => "constant",
        }
    }
}

/// A scenario of the registry.
#[derive(Clone, Copy, Debug)]
pub struct ScenarioSpec {
    pub name: &'static str,
    pub description: &'static str,
}

/// The registry.
pub const SCENARIOS: &[ScenarioSpec] = &[
    ScenarioSpec { name: "elbow", description: "SPEC §4 Elbow path of the wrist, φ constant (Fig. 4.35-4.36)" },
    ScenarioSpec {
        name: "elbow-slow",
        description: "the Elbow with its second leg in 7 s, within the pump's flow (Fig. 4.36)",
    },
    ScenarioSpec { name: "arc", description: "SPEC §4 Arc path of the wrist, φ constant (Fig. 4.35, 4.37)" },
    ScenarioSpec { name: "boom-sine-cl", description: "boom sine 5 cm at 0.25 Hz under feedback (Fig. 4.11, 4.21)" },
    ScenarioSpec {
        name: "flow-low",
        description: "fast diagonal wrist cycles (rate mode) at idle pump flow, flow limiter on (Fig. 4.16, 4.19)",
    },
    ScenarioSpec {
        name: "flow-low-no-limiter",
        description: "as flow-low without the flow limiter (Fig. 4.15, 4.17, 4.18)",
    },
    ScenarioSpec { name: "flow-high", description: "the diagonal cycles at rated pump flow, limiter on (Fig. 4.20)" },
    ScenarioSpec { name: "flow-high-no-limiter", description: "as flow-high without the flow limiter" },
    ScenarioSpec {
        name: "direction-change",
        description: "boom retract → extend → rest with the input dead-zone (Fig. 4.34)",
    },
    ScenarioSpec {
        name: "direction-change-no-dead-zone",
        description: "the same without the input dead-zone: limit cycle at rest (Fig. 4.34)",
    },
    ScenarioSpec { name: "boom-ramp", description: "boom triangle at 3 cm/s on a plant with K_flow = 0.8 (Fig. 4.33)" },
];

/// Names of the closed-loop scenarios.
pub fn names() -> Vec<&'static str> {
    SCENARIOS.iter().map(|s| s.name).collect()
}

/// How to build a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioRequest {
    pub name: String,
    pub fidelity: Fidelity,
    pub controller: Controller,
    pub regulator: RegulatorChoice,
    /// Plant flow gain K_flow (Eq. 4.51) for both directions; `None`: the scenario's (boom-ramp
    /// 0.8) or the fidelity's default.
    pub k_flow: Option<f64>,
    /// Base plant config (fidelity and regulator are replaced); `None` = defaults.
    pub plant: Option<PlantConfig>,
    /// Base supervisor config (controller, regulator and scenario switches are applied on top);
    /// `None` = [`SupervisorConfig::default`].
    pub supervisor: Option<SupervisorConfig>,
    /// Path time-scaling under the flow limiter ([`crate::time_scaling`]); `None`: the
    /// scenario's default (on for `elbow`, `elbow-slow`, `arc`; off for the rate-mode `flow-*`
    /// cycles, which exist to show the limiter acting). Task-path scenarios only.
    pub time_scaling: Option<bool>,
}

impl ScenarioRequest {
    pub fn new(name: &str, fidelity: Fidelity, controller: Controller, regulator: RegulatorChoice) -> Self {
        Self {
            name: name.to_string(),
            fidelity,
            controller,
            regulator,
            k_flow: None,
            plant: None,
            supervisor: None,
            time_scaling: None,
        }
    }
}

/// Why a scenario cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown closed-loop scenario `{name}`, known: {known}")]
    Unknown { name: String, known: String },
    #[error("k_flow = {0} is outside [0.5, 1.6]")]
    KFlow(f64),
    #[error("plant config: {0}")]
    Plant(String),
    #[error("the start pose of `{0}` is outside the workspace")]
    StartPose(String),
    #[error("time scaling applies to task-path scenarios (elbow, elbow-slow, arc, flow-*), not `{0}`")]
    TimeScalingNotAPath(String),
    #[error(transparent)]
    TimeScaling(#[from] TimeScalingError),
}

/// A built scenario: the loop config, the source and the figures.
pub struct Scenario {
    pub name: &'static str,
    pub config: LoopConfig,
    pub source: Box<dyn CommandSource>,
    pub figures: Vec<Figure>,
}

/// Rated and idle pump speed fractions (machine file: 35 and 15 L/min).
fn idle_speed(machine: &Machine) -> f64 {
    machine.hydraulics.pump_flow_idle_m3s / machine.hydraulics.pump_flow_rated_m3s
}

/// Fast diagonal cycles of the wrist: out-and-down (boom lowers, stick opens) and back.
fn diagonal_cycles() -> TaskPath {
    let a = plane_pose([1.60, 0.60]);
    let b = plane_pose([2.05, 0.20]);
    let legs = [
        Leg::Hold { at: a, duration_s: 0.5 },
        Leg::Line { from: a, to: b, duration_s: 8.0 },
        Leg::Hold { at: b, duration_s: 0.5 },
        Leg::Line { from: b, to: a, duration_s: 8.0 },
        Leg::Hold { at: a, duration_s: 0.5 },
        Leg::Line { from: a, to: b, duration_s: 8.0 },
        Leg::Hold { at: b, duration_s: 0.5 },
        Leg::Line { from: b, to: a, duration_s: 8.0 },
        Leg::Hold { at: a, duration_s: 1.0 },
    ];
    TaskPath::new("diagonal", &legs, 0.0, PATH_PHI_RAD)
}

/// The controller of the rate-mode `flow-*` cycles on the hifi plant unless the request brings
/// its own supervisor config (an empty `--supervisor-config` file gives Table 4.1's; the reduced
/// plant, whose sections are ideal compensated flow sources, keeps Table 4.1's): its PI-lead plus the
/// supervisor's opt-in pieces for a load that overruns its meter-out orifice and a spool overlap
/// wider than the machine file's — the overrun flow gain from the low-passed load pressure
/// (τ 0.3 s), the band-limited pressure feedback while the load overruns (2·10⁻¹¹ m³/(s·Pa),
/// 1.5–5 Hz), the dead-band search (0.7 mm/s) — and the state filter G_f at 10 Hz instead of
/// 20 Hz (less sensor noise through the lead into the boom's oil-column mode; GM 7.9 at 7.5 Hz,
/// PM 82° at 0.8 Hz instead of 8.7 at 10.9 Hz, 86°). With it the achieved r–z direction stays
/// within 5° of the commanded one while γ < 1 on the hifi plant (docs/hydraulic-control.md).
/// Same as [`SupervisorConfig::with_overrunning_load_preset`].
pub fn overrunning_load_controller(sup: &mut SupervisorConfig) {
    *sup = sup.clone().with_overrunning_load_preset();
}

/// Actuators `[θ1, y2, y3, y4]` with the wrist at (r, z) and φ = [`PATH_PHI_RAD`].
fn actuators_at(machine: &Machine, r: f64, z: f64, name: &str) -> Result<[f64; 4], ScenarioError> {
    let sol = machine
        .constrained_inverse(&TaskPose::new(0.0, r, z, PATH_PHI_RAD), ControlPoint::Proximal)
        .map_err(|_| ScenarioError::StartPose(name.to_string()))?;
    if sol.active != 0 {
        return Err(ScenarioError::StartPose(name.to_string()));
    }
    machine.try_actuators_from_joints(&sol.joints).map_err(|_| ScenarioError::StartPose(name.to_string()))
}

/// Whether path time-scaling is on by default for scenario `name` (the coordinated paths).
pub fn time_scaling_default(name: &str) -> bool {
    matches!(name, "elbow" | "elbow-slow" | "arc")
}

/// Build a scenario.
pub fn build(req: &ScenarioRequest, machine: &Machine) -> Result<Scenario, ScenarioError> {
    let spec = SCENARIOS
        .iter()
        .find(|s| s.name == req.name)
        .ok_or_else(|| ScenarioError::Unknown { name: req.name.clone(), known: names().join(", ") })?;
    let mut plant = req.plant.clone().unwrap_or_default();
    plant.fidelity = req.fidelity;
    // the fidelity's base effects plus the file's overrides
    let mut effects = plant.effects().map_err(|e| ScenarioError::Plant(e.to_string()))?;
    let mut sup = req.supervisor.clone().unwrap_or_default();
    // the relief map in the loop: the one `henre calibrate relief` measured on the hifi plant
    // unless the request brings its own (e.g. `ReliefMap::nominal()` for comparison)
    if sup.relief_map.is_none() {
        sup.relief_map = Some(ReliefMap::calibrated_default());
    }
    match req.controller {
        // PI-lead: the base config's K_Q (Table 4.1: 5) unless it was P-only
        Controller::PiLead if sup.compensator.k_q == 0.0 => sup.compensator.k_q = 5.0,
        Controller::PiLead => {}
        Controller::POnly => sup.compensator.k_q = 0.0,
    }
    let (plant_reg, sup_reg) = match req.regulator {
        RegulatorChoice::Els => (Regulator::ElectroProportional, RegulatorMode::ElectronicLs),
        RegulatorChoice::HydroMech => (Regulator::LoadSensing, RegulatorMode::HydroMechanicalLs),
        RegulatorChoice::Constant => (Regulator::ElectroProportional, RegulatorMode::ConstantPressure),
    };
    plant.regulator = plant_reg;
    sup.regulator = sup_reg;
    let mut valve_io = henre_valve_io::ValveIoConfig::default();
    let mut k_flow = req.k_flow;
    let name = spec.name;
    let scaling = TimeScalingConfig {
        q_min_m3s: sup.flow_limiter.q_min_m3s,
        pump_flow_fallback_m3s: sup.flow_limiter.pump_flow_fallback_m3s,
        ..TimeScalingConfig::default()
    };
    // a task path, time-scaled if asked (or by the scenario's default)
    let path_source = |p: TaskPath, default: bool| -> Result<Box<dyn CommandSource>, ScenarioError> {
        Ok(if req.time_scaling.unwrap_or(default) {
            Box::new(TimeScaledPath::new(p, machine, scaling)?)
        } else {
            Box::new(p)
        })
    };
    let is_path = matches!(name, "elbow" | "elbow-slow" | "arc") || name.starts_with("flow-");
    if req.time_scaling == Some(true) && !is_path {
        return Err(ScenarioError::TimeScalingNotAPath(name.to_string()));
    }
    let (source, start, figures): (Box<dyn CommandSource>, Option<[f64; 4]>, Vec<Figure>) = match name {
        "elbow" | "elbow-slow" | "arc" => {
            let p = match name {
                "elbow" => TaskPath::elbow(1.0),
                "elbow-slow" => TaskPath::elbow_timed("elbow-slow", 5.0, 7.0, 1.0),
                _ => TaskPath::arc(1.0),
            };
            let s = p.start();
            let start = actuators_at(machine, s[0], s[1], name)?;
            (
                path_source(p, time_scaling_default(name))?,
                Some(start),
                vec![Figure::Tracking, Figure::Hydraulics, Figure::Pressure, Figure::Path],
            )
        }
        "boom-sine-cl" => {
            let src = CylinderSource::new(
                name,
                1,
                CylinderProfile::Sine { amplitude_m: 0.05, frequency_hz: 0.25, start_s: 0.5 },
                12.5,
            );
            (Box::new(src), None, vec![Figure::Hydraulics, Figure::Pressure])
        }
        "flow-low" | "flow-low-no-limiter" | "flow-high" | "flow-high-no-limiter" => {
            // the effects it compensates are the hifi plant's (and a real PVG's); the reduced
            // plant's sections are ideal compensated flow sources (Table 4.1 follows it to 0.05°)
            if req.supervisor.is_none() && req.fidelity == Fidelity::Hifi {
                overrunning_load_controller(&mut sup);
            }
            if name.starts_with("flow-low") {
                valve_io.pump_speed = idle_speed(machine);
            }
            if name.ends_with("no-limiter") {
                sup.flow_limiter.enabled = false;
            }
            let p = diagonal_cycles().in_rate_mode();
            let s = p.start();
            let start = actuators_at(machine, s[0], s[1], name)?;
            (
                path_source(p, time_scaling_default(name))?,
                Some(start),
                vec![Figure::Hydraulics, Figure::Pressure, Figure::Tracking, Figure::Path],
            )
        }
        "direction-change" | "direction-change-no-dead-zone" => {
            if name.ends_with("no-dead-zone") {
                sup.dead_zone.delta_v_m_s = 0.0;
                sup.dead_zone.delta_swing_rad_s = Some(0.0);
            }
            let src = CylinderSource::new(
                name,
                1,
                CylinderProfile::DirectionChange {
                    start_s: 0.5,
                    first_m: -0.02,
                    first_s: 0.8,
                    second_m: 0.01,
                    second_s: 0.5,
                },
                5.0,
            );
            (Box::new(src), None, vec![Figure::DirectionChange, Figure::Hydraulics])
        }
        "boom-ramp" => {
            k_flow = Some(k_flow.unwrap_or(0.8));
            let src = CylinderSource::new(
                name,
                1,
                CylinderProfile::Ramp { speed_m_s: 0.03, leg_s: 4.0, legs: 3, start_s: 0.5, blend_s: 0.3 },
                13.5,
            );
            (Box::new(src), None, vec![Figure::Hydraulics])
        }
        _ => unreachable!("every registered scenario is built"),
    };
    if let Some(k) = k_flow {
        if !(0.5..=1.6).contains(&k) {
            return Err(ScenarioError::KFlow(k));
        }
        effects.enable(EffectId::FlowGain, true);
        for p in ["gain_extend", "gain_retract"] {
            effects.set_param(EffectId::FlowGain, p, k).map_err(|e| ScenarioError::Plant(e.to_string()))?;
        }
    }
    plant.set_effects(&effects);
    // task paths start at rest at their first pose; cylinder tests at mid stroke (plant default)
    plant.initial.actuators = start;
    plant.validate().map_err(|e| ScenarioError::Plant(e.to_string()))?;
    let config = LoopConfig { plant, supervisor: sup, valve_io, ..LoopConfig::default() };
    Ok(Scenario { name, config, source, figures })
}

/// Build and run a scenario; figures and the log go to `out_dir` if given.
pub fn run_scenario(
    req: &ScenarioRequest,
    machine: &Machine,
    seed: u64,
    out_dir: Option<PathBuf>,
) -> Result<(Scenario, RunOutcome), ScenarioRunError> {
    let mut sc = build(req, machine)?;
    let title = format!(
        "{} — {} plant, {}, {}, seed {seed}",
        sc.name,
        req.fidelity.name(),
        req.controller.name(),
        req.regulator.name()
    );
    let opts = RunOptions {
        duration_s: None,
        figures: if out_dir.is_some() { sc.figures.clone() } else { Vec::new() },
        out_dir,
        title,
        settle_s: 1.0,
    };
    let outcome = run(&sc.config, machine, seed, sc.source.as_mut(), &mut NoEnvironment, &opts)?;
    Ok((sc, outcome))
}

/// Errors of [`run_scenario`].
#[derive(Debug, thiserror::Error)]
pub enum ScenarioRunError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Run(#[from] RunError),
}
