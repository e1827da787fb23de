//! Synthetic withheld-effect data (DESIGN §4 step 4): closed-loop runs of the reduced plant plus
//! chosen effects (and sensor noise), written as "real" logs; the effects go to a separate truth
//! file that the diagnosis never reads.
//!
//! Scenarios: `excite-a` (training, 20 s) and `excite-b` (held out, 15 s) — every actuator
//! follows seeded minimum-jerk moves in cylinder space (position mode through the supervisor):
//! holds and starts from rest, reversals without a pause, long and short moves, several
//! actuators at once (flow demand, γ < 1); `excite-60` the same for 60 s (benchmark) — plus the
//! SPEC §4 `arc` and `elbow` paths through
//! the planner for the thesis case.

use std::path::{Path, PathBuf};

use henre_closed_loop::run::{RunOptions, run};
use henre_closed_loop::source::{CommandSource, SourceCommand, min_jerk};
use henre_closed_loop::{LoopConfig, ScenarioRequest};
use henre_machine::Machine;
use henre_shared_types::{CylinderCommand, CylinderMode, HapticFeedback, SampleHeader, SensorFrame, ServiceId};
use henre_sim_plant::{EffectId, Effects, Fidelity, NoEnvironment, PlantConfig, Regulator};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::GapError;

/// One move of one actuator: offset `from` → `to` over `[t0, t1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Move {
    t0: f64,
    t1: f64,
    from: f64,
    to: f64,
}

/// Seeded multi-actuator excitation in cylinder space (see the module docs).
pub struct ExciteSource {
    name: &'static str,
    duration_s: f64,
    moves: [Vec<Move>; 4],
    y0: Option<[f64; 4]>,
}

/// Mean speed of a move per actuator (rad/s, m/s).
pub const EXCITE_SPEED: [f64; 4] = [0.10, 0.022, 0.025, 0.03];

/// Largest offset from the start position per actuator (rad, m).
pub const EXCITE_AMPLITUDE: [f64; 4] = [0.30, 0.09, 0.11, 0.09];

impl ExciteSource {
    pub fn new(name: &'static str, duration_s: f64, seed: u64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x6a70_5f65_7863_6974);
        let moves = std::array::from_fn(|i| {
            let mut v = Vec::new();
            let a = EXCITE_AMPLITUDE[i];
            let mut t = 0.5 + rng.random_range(0.0..1.5);
            let mut pos: f64 = 0.0;
            while t < duration_s - 1.5 {
                let reversal = rng.random_bool(0.35);
                let target = if reversal && pos != 0.0 {
                    -pos.signum() * rng.random_range(0.3..1.0) * a
                } else {
                    rng.random_range(-1.0..1.0) * a
                };
                // mean speed EXCITE_SPEED × [0.5, 1.5]: minimum-jerk peaks at 1.9× the mean
                let len = ((target - pos).abs() / (EXCITE_SPEED[i] * rng.random_range(0.5..1.5))).clamp(0.4, 4.0);
                let t1 = (t + len).min(duration_s - 0.5);
                v.push(Move { t0: t, t1, from: pos, to: target });
                pos = target;
                t = t1 + if reversal && rng.random_bool(0.5) { 0.0 } else { rng.random_range(0.3..2.5) };
            }
            v
        });
        Self { name, duration_s, moves, y0: None }
    }

    /// Offset and rate of actuator `i` at `t`.
    pub fn offset(&self, i: usize, t: f64) -> (f64, f64) {
        let mut pos = 0.0;
        for m in &self.moves[i] {
            if t < m.t0 {
                return (pos, 0.0);
            }
            if t < m.t1 {
                let d = m.t1 - m.t0;
                let (s, ds) = min_jerk((t - m.t0) / d);
                return (m.from + (m.to - m.from) * s, (m.to - m.from) * ds / d);
            }
            pos = m.to;
        }
        (pos, 0.0)
    }
}

impl CommandSource for ExciteSource {
    fn name(&self) -> &str {
        self.name
    }
    fn duration_s(&self) -> f64 {
        self.duration_s
    }
    fn command(&mut self, t_s: f64, sensors: &SensorFrame, _feedback: &HapticFeedback) -> SourceCommand {
        let y0 = *self.y0.get_or_insert(sensors.position);
        let mut c = CylinderCommand {
            header: SampleHeader::new(ServiceId::Planner),
            position: y0,
            velocity: [0.0; 4],
            mode: [CylinderMode::Position as u32; 4],
        };
        for i in 0..4 {
            let (o, v) = self.offset(i, t_s);
            c.position[i] = y0[i] + o;
            c.velocity[i] = v;
        }
        SourceCommand::Cylinder(c)
    }
}

/// The synthetic scenarios.
pub const SCENARIOS: [&str; 5] = ["excite-a", "excite-b", "excite-60", "arc", "elbow"];

/// The plant config of a synthetic "real" machine: reduced plus `effects` (electro-proportional
/// relief, as the ELS scenarios).
pub fn real_config(effects: &Effects) -> PlantConfig {
    let mut p = PlantConfig::with_fidelity(Fidelity::Reduced);
    p.regulator = Regulator::ElectroProportional;
    p.set_effects(effects);
    p
}

/// Runs one scenario closed loop on a plant with `effects`; writes `out` (CSV run log).
pub fn run_scenario(
    scenario: &str,
    plant: &PlantConfig,
    machine: &Machine,
    seed: u64,
    out: &Path,
) -> Result<(), GapError> {
    let dir = out.with_extension("run");
    let opts = RunOptions { out_dir: Some(dir.clone()), settle_s: 1.0, ..RunOptions::default() };
    let sim = |e: &dyn std::fmt::Display| GapError::Sim(format!("{scenario}: {e}"));
    match scenario {
        "excite-a" | "excite-b" | "excite-60" => {
            let (name, dur, s) = match scenario {
                "excite-a" => ("excite-a", 20.0, seed),
                "excite-b" => ("excite-b", 15.0, seed.wrapping_add(0x9e37_79b9)),
                _ => ("excite-60", 60.0, seed.wrapping_add(0x3c6e_f372)),
            };
            let mut src = ExciteSource::new(name, dur, s);
            let config = LoopConfig { plant: plant.clone(), ..LoopConfig::default() };
            run(&config, machine, seed, &mut src, &mut NoEnvironment, &opts).map_err(|e| sim(&e))?;
        }
        "arc" | "elbow" => {
            let mut req = ScenarioRequest::new(
                scenario,
                plant.fidelity,
                henre_closed_loop::Controller::PiLead,
                henre_closed_loop::RegulatorChoice::Els,
            );
            req.plant = Some(plant.clone());
            let mut sc = henre_closed_loop::scenario::build(&req, machine).map_err(|e| sim(&e))?;
            run(&sc.config, machine, seed, sc.source.as_mut(), &mut NoEnvironment, &opts).map_err(|e| sim(&e))?;
        }
        other => {
            return Err(GapError::Input(format!("unknown synth scenario `{other}` (known: {})", SCENARIOS.join(", "))));
        }
    }
    std::fs::rename(dir.join("log.csv"), out).map_err(|e| GapError::Io(format!("{}: {e}", out.display())))?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// What `henre gap synth` wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SynthOutput {
    pub real: PathBuf,
    pub holdout: PathBuf,
    pub truth: PathBuf,
}

/// The truth file (never read by the diagnosis).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// Effects beyond the reduced model, as `--effects` text (sensor noise excluded).
    pub effects: String,
    pub names: Vec<String>,
    pub sensor_noise: bool,
    pub seed: u64,
    pub train_scenario: String,
    pub holdout_scenario: String,
}

/// Writes `real.csv`, `holdout.csv` and `truth.json` into `dir`.
pub fn synth(
    effects: &Effects,
    noise: bool,
    machine: &Machine,
    seed: u64,
    scenarios: (&str, &str),
    dir: &Path,
) -> Result<SynthOutput, GapError> {
    std::fs::create_dir_all(dir).map_err(|e| GapError::Io(format!("{}: {e}", dir.display())))?;
    let mut e = *effects;
    e.enable(EffectId::SensorNoise, noise);
    e.validate().map_err(|err| GapError::Input(err.to_string()))?;
    let plant = real_config(&e);
    let real = dir.join("real.csv");
    let holdout = dir.join("holdout.csv");
    run_scenario(scenarios.0, &plant, machine, seed, &real)?;
    run_scenario(scenarios.1, &plant, machine, seed.wrapping_add(1), &holdout)?;
    let mut shown = *effects;
    shown.enable(EffectId::SensorNoise, false);
    let truth = Truth {
        effects: shown.to_spec(),
        names: shown.enabled().map(|id| id.name().to_string()).collect(),
        sensor_noise: noise,
        seed,
        train_scenario: scenarios.0.to_string(),
        holdout_scenario: scenarios.1.to_string(),
    };
    let tp = dir.join("truth.json");
    std::fs::write(&tp, serde_json::to_string_pretty(&truth).unwrap_or_default())
        .map_err(|e| GapError::Io(format!("{}: {e}", tp.display())))?;
    Ok(SynthOutput { real, holdout, truth: tp })
}

/// Effects the random cases draw from, with parameter draws that make a visible gap. Left out
/// (see docs/gap.md): `backlash` (the drive side of the gap is not measured, so every reset
/// loses the backlash state), `rigid_body` (on the reduced structure it only adds inertial
/// pressure, below the noise of the quasi-static pressures), `flow_meter_lag` (the fixed pump
/// delivers a near-constant flow: nothing to lag), `temperature` (with a measured, nearly
/// constant oil temperature it is a symmetric `flow_gain`), `pilot_starvation` (it acts only
/// below P_s ≈ 5 MPa, which the excitation scenarios under electronic LS rarely reach: in a
/// development run it was missed in 4 of 4 cases), `sensor_noise` (the measurement).
pub const EVAL_POOL: [EffectId; 9] = [
    EffectId::FlowGain,
    EffectId::Deadband,
    EffectId::SpoolDelay,
    EffectId::PumpSaturation,
    EffectId::CompensatorSaturation,
    EffectId::Friction,
    EffectId::OilCompliance,
    EffectId::Leakage,
    EffectId::ReliefBypassDependence,
];

fn sign(rng: &mut Pcg64Mcg) -> f64 {
    if rng.random_bool(0.5) { 1.0 } else { -1.0 }
}

/// Switches `id` on in `e` with random, clearly non-nominal parameters.
pub fn draw_effect(e: &mut Effects, id: EffectId, rng: &mut Pcg64Mcg) {
    let mut set = |k: &str, v: f64| {
        let _ = e.set_param(id, k, v);
    };
    match id {
        EffectId::FlowGain => {
            let g = sign(rng) * rng.random_range(0.15..0.35);
            set("gain_extend", 1.0 + g);
            set("gain_retract", 1.0 + g * rng.random_range(0.5..1.2));
        }
        EffectId::Deadband => {
            set("width_scale", rng.random_range(1.8..2.8));
            set("offset_m", sign(rng) * rng.random_range(0.3e-3..1.0e-3));
        }
        EffectId::SpoolDelay => {
            set("pwm_hz", rng.random_range(30.0..60.0));
            set("delay_s", rng.random_range(0.02..0.045));
        }
        EffectId::PilotStarvation => {
            set("dp_reducer_pa", rng.random_range(2.0e6..2.8e6));
            set("exponent", rng.random_range(1.5..3.0));
        }
        EffectId::PumpSaturation => set("efficiency_loss", rng.random_range(0.2..0.4)),
        EffectId::CompensatorSaturation => {
            set("margin_scale", rng.random_range(0.4..0.7));
            set("min_opening", rng.random_range(0.05..0.2));
        }
        EffectId::Friction => {
            set("coulomb_n", rng.random_range(1500.0..4000.0));
            set("bv_extend_ns_m", rng.random_range(1.0e4..4.0e4));
            set("bv_retract_ns_m", rng.random_range(1.0e4..4.0e4));
        }
        EffectId::Leakage => {
            set("piston_m3s_pa", rng.random_range(2.0e-11..8.0e-11));
            set("spool_m3s_pa", rng.random_range(1.0e-11..5.0e-11));
        }
        EffectId::OilCompliance => {
            set("bulk_modulus_pa", rng.random_range(2.0e8..6.0e8));
            set("line_volume_m3", rng.random_range(5.0e-4..2.0e-3));
        }
        EffectId::ReliefBypassDependence => {
            set("knee_m3s", rng.random_range(3.3e-4..5.0e-4));
            set("rise_per_m3s", rng.random_range(500.0..2000.0));
        }
        _ => {}
    }
    e.enable(id, true);
}

/// One or two random effects of [`EVAL_POOL`] with random parameters, switched on in `e`.
pub fn draw_random(e: &mut Effects, seed: u64) {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x5171_7e11);
    let n = 1 + usize::from(rng.random_bool(0.4));
    let mut picked = Vec::new();
    while picked.len() < n {
        let id = EVAL_POOL[rng.random_range(0..EVAL_POOL.len())];
        if !picked.contains(&id) {
            picked.push(id);
            draw_effect(e, id, &mut rng);
        }
    }
}
