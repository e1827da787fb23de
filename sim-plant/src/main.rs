//! `henre-sim-plant`: the simulated plant process — the real `henre_sim_plant::Plant` (reduced
//! or hifi, seeded) behind the plant host of `henre_valve_io::plant_host` (the independent
//! enable relay that springs the spools to neutral on a dropped enable line or a stale watchdog
//! verdict, and in lockstep the clock source of the whole system).
//!
//! `[sim-plant]`: `fidelity` (reduced | hifi), `seed`, `scenario` (absent/"free": no contact,
//! "soil": the default trench of `henre-soil`, or a soil config file `*.toml` — a
//! `henre_soil::SoilConfig`: impedance, ground, dump, buried objects `[[objects.planes]]`,
//! validated, unknown fields rejected, a `[bucket]` table rejected as moved: the soil's bucket is
//! the machine file's `[bucket]`; give an absolute path: the runtime re-parses the deployment with `/`
//! as its directory, so a relative one resolves against `/`, as `config` does), `config` (a plant config file, else the library
//! defaults), `ticks`, `initial_wrist_pose` (start at rest with the wrist at `[θ, r, z, φ]`).
//!
//! Option: `--summary-out FILE` writes, when the process stops, a TOML summary of the soil
//! ([`SoilSummary`]: every contact episode on a buried object with its peak force, each object's
//! first contact, removed / bucket / pile volumes) and the plant's ticks — what `henre dig`
//! through the processes takes the object metrics from.

use std::path::PathBuf;

use anyhow::Context;
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_runtime::{Runtime, config_error, usage_error};
use henre_shared_types::{PlantInputs, PlantTruth, SensorFrame, ServiceId};
use henre_sim_plant::soil::{Soil, SoilConfig};
use henre_sim_plant::{Environment, Fidelity, NoEnvironment, Plant, PlantConfig};
use henre_valve_io::plant_host::{self, PlantModel, SimPlantSection};
use serde::Serialize;

/// What the bucket meets.
enum Env {
    Free(NoEnvironment),
    Soil(Box<Soil>),
}

struct Hosted {
    plant: Plant,
    env: Env,
    ticks: u64,
}

impl PlantModel for Hosted {
    fn step(&mut self, inputs: &PlantInputs, valves_powered: bool) -> (SensorFrame, PlantTruth) {
        self.ticks += 1;
        let env: &mut dyn Environment = match &mut self.env {
            Env::Free(e) => e,
            Env::Soil(s) => s.as_mut(),
        };
        self.plant.step(inputs, valves_powered, env)
    }
}

/// One contact episode on a buried object (soil time = plant time since the first tick, s).
#[derive(Debug, Serialize)]
struct EpisodeSummary {
    object: usize,
    start_s: f64,
    end_s: f64,
    peak_force_n: f64,
    peak_time_s: f64,
}

/// One buried object.
#[derive(Debug, Serialize)]
struct ObjectSummary {
    episodes: u32,
    first_contact_s: Option<f64>,
    max_peak_n: f64,
}

/// The `--summary-out` file.
#[derive(Debug, Serialize)]
struct SoilSummary {
    /// Plant ticks run.
    ticks: u64,
    scenario: String,
    removed_m3: f64,
    bucket_m3: f64,
    pile_m3: f64,
    capacity_m3: f64,
    /// Episodes that fell out of the soil's log (their peaks are missing from `episodes`).
    episodes_dropped: u64,
    objects: Vec<ObjectSummary>,
    /// Finished episodes oldest first, then the ones in progress.
    episodes: Vec<EpisodeSummary>,
}

fn soil_summary(soil: &Soil, n_objects: usize, ticks: u64, scenario: &str) -> SoilSummary {
    SoilSummary {
        ticks,
        scenario: scenario.to_string(),
        removed_m3: soil.removed_m3(),
        bucket_m3: soil.bucket_m3(),
        pile_m3: soil.pile_m3(),
        capacity_m3: soil.capacity_m3(),
        episodes_dropped: soil.episodes_dropped(),
        objects: (0..n_objects)
            .filter_map(|i| soil.object_stats(i))
            .map(|s| ObjectSummary {
                episodes: s.episodes,
                first_contact_s: s.first_contact_s,
                max_peak_n: s.max_peak_n,
            })
            .collect(),
        episodes: soil
            .all_episodes()
            .map(|e| EpisodeSummary {
                object: e.object,
                start_s: e.start_s,
                end_s: e.end_s,
                peak_force_n: e.peak_force_n,
                peak_time_s: e.peak_time_s,
            })
            .collect(),
    }
}

/// `--summary-out FILE` (the only option).
fn parse_args(args: &[String]) -> anyhow::Result<Option<PathBuf>> {
    let mut summary = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--summary-out" => {
                let p = it.next().ok_or_else(|| usage_error("henre-sim-plant: --summary-out needs a file"))?;
                summary = Some(PathBuf::from(p));
            }
            _ => {
                return Err(
                    usage_error(format!("henre-sim-plant: unknown option {a:?} (known: --summary-out FILE)")).into()
                );
            }
        }
    }
    Ok(summary)
}

/// The soil of a scenario: "soil" (the default trench) or a soil config file (`*.toml`).
fn soil_config(rt: &Runtime, scenario: &str) -> anyhow::Result<SoilConfig> {
    if scenario == "soil" {
        return Ok(SoilConfig::default());
    }
    let p = rt.file.resolve(std::path::Path::new(scenario));
    let origin = format!("[sim-plant] scenario: soil config {}", p.display());
    let text = std::fs::read_to_string(&p).map_err(|e| config_error(origin.clone(), e))?;
    SoilConfig::from_toml_str(&text).map_err(|e| config_error(origin, e).into())
}

fn main() -> std::process::ExitCode {
    // a configuration error exits 78 (EX_CONFIG): the launcher and systemd do not restart it
    henre_runtime::exit_status(run())
}

fn run() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::SimPlant)?;
    let summary_out = parse_args(&rt.args)?;
    let section: SimPlantSection = rt.section()?;
    let mut config = match &section.config {
        Some(p) => {
            let p = rt.file.resolve(p);
            let origin = format!("[sim-plant] config {}", p.display());
            let text = std::fs::read_to_string(&p).map_err(|e| config_error(origin.clone(), e))?;
            PlantConfig::from_toml(&text).map_err(|e| config_error(origin, e))?
        }
        None => PlantConfig::default(),
    };
    config.fidelity = match section.fidelity {
        plant_host::Fidelity::Reduced => Fidelity::Reduced,
        plant_host::Fidelity::Hifi => Fidelity::Hifi,
    };
    let machine =
        Machine::from_file_or_jd47(rt.file.machine_path().as_deref()).map_err(|e| config_error("machine file", e))?;
    if let Some(p) = section.initial_wrist_pose {
        let pose = TaskPose::new(p[0], p[1], p[2], p[3]);
        let sol = machine
            .constrained_inverse(&pose, ControlPoint::Proximal)
            .map_err(|e| config_error("[sim-plant] initial_wrist_pose", format!("{p:?}: {e}")))?;
        if sol.active != 0 {
            return Err(config_error(
                "[sim-plant] initial_wrist_pose",
                format!("{p:?} is outside the workspace (constraint bits {:#x})", sol.active),
            )
            .into());
        }
        let y = machine
            .try_actuators_from_joints(&sol.joints)
            .map_err(|e| config_error("[sim-plant] initial_wrist_pose", format!("{p:?}: {e}")))?;
        config.initial.actuators = Some(y);
    }
    let scenario = section.scenario.clone().unwrap_or_else(|| "free".into());
    let (env, n_objects) = match scenario.as_str() {
        "free" => (Env::Free(NoEnvironment), 0),
        s if s == "soil" || s.ends_with(".toml") => {
            let cfg = soil_config(&rt, s)?;
            let soil = Soil::new(&cfg, &machine).with_context(|| format!("[sim-plant] scenario {s:?}: soil model"))?;
            (Env::Soil(Box::new(soil)), cfg.objects.planes.len())
        }
        other => {
            return Err(config_error(
                "[sim-plant] scenario",
                format!("{other:?} is unknown (known: \"free\", \"soil\", or a soil config file *.toml)"),
            )
            .into());
        }
    };
    let plant = Plant::new(&config, &machine, section.seed).context("building the plant")?;
    tracing::info!(fidelity = ?section.fidelity, seed = section.seed, scenario = ?section.scenario, "sim-plant");
    let mut hosted = Hosted { plant, env, ticks: 0 };
    let summary = plant_host::run(&rt, &section, &mut hosted)?;
    tracing::info!(?summary, faults = ?hosted.plant.faults(), "sim-plant stopped");
    if let Some(path) = &summary_out {
        let text = match &hosted.env {
            Env::Soil(soil) => toml::to_string(&soil_summary(soil, n_objects, hosted.ticks, &scenario))?,
            Env::Free(_) => format!("ticks = {}\nscenario = \"free\"\n", hosted.ticks),
        };
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
