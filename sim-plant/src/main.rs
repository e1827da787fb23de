//! `henre-sim-plant`: the simulated plant process — the real `henre_sim_plant::Plant` (reduced
//! or hifi, seeded) behind the plant host of `henre_valve_io::plant_host` (the independent
//! enable relay that springs the spools to neutral on a dropped enable line or a stale watchdog
//! verdict, and in lockstep the clock source of the whole system).
//!
//! `[sim-plant]`: `fidelity` (reduced | hifi), `seed`, `scenario` (absent/"free": no contact,
//! "soil": the default trench of `henre-soil`), `config` (a plant config file, else the library
//! defaults), `ticks`, `initial_wrist_pose` (start at rest with the wrist at `[θ, r, z, φ]`).

use anyhow::Context;
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_runtime::Runtime;
use henre_shared_types::{PlantInputs, PlantTruth, SensorFrame, ServiceId};
use henre_sim_plant::{Environment, Fidelity, NoEnvironment, Plant, PlantConfig};
use henre_valve_io::plant_host::{self, PlantModel, SimPlantSection};

struct Hosted {
    plant: Plant,
    env: Box<dyn Environment>,
}

impl PlantModel for Hosted {
    fn step(&mut self, inputs: &PlantInputs, valves_powered: bool) -> (SensorFrame, PlantTruth) {
        self.plant.step(inputs, valves_powered, self.env.as_mut())
    }
}

fn main() -> anyhow::Result<()> {
    let rt = Runtime::start(ServiceId::SimPlant)?;
    if let Some(a) = rt.args.first() {
        anyhow::bail!("henre-sim-plant: unknown option {a:?}");
    }
    let section: SimPlantSection = rt.section()?;
    let mut config = match &section.config {
        Some(p) => {
            let p = rt.file.resolve(p);
            let text = std::fs::read_to_string(&p).with_context(|| format!("plant config {}", p.display()))?;
            PlantConfig::from_toml(&text).with_context(|| format!("plant config {}", p.display()))?
        }
        None => PlantConfig::default(),
    };
    config.fidelity = match section.fidelity {
        plant_host::Fidelity::Reduced => Fidelity::Reduced,
        plant_host::Fidelity::Hifi => Fidelity::Hifi,
    };
    let machine = match rt.file.machine_path() {
        Some(p) => Machine::from_file(&p).with_context(|| format!("machine file {}", p.display()))?,
        None => Machine::jd47(),
    };
    if let Some(p) = section.initial_wrist_pose {
        let pose = TaskPose::new(p[0], p[1], p[2], p[3]);
        let sol = machine
            .constrained_inverse(&pose, ControlPoint::Proximal)
            .map_err(|e| anyhow::anyhow!("[sim-plant] initial_wrist_pose {p:?}: {e}"))?;
        if sol.active != 0 {
            anyhow::bail!("[sim-plant] initial_wrist_pose {p:?} is outside the workspace (constraint bits {:#x})", sol.active);
        }
        let y = machine
            .try_actuators_from_joints(&sol.joints)
            .map_err(|e| anyhow::anyhow!("[sim-plant] initial_wrist_pose {p:?}: {e}"))?;
        config.initial.actuators = Some(y);
    }
    let env: Box<dyn Environment> = match section.scenario.as_deref() {
        None | Some("free") => Box::new(NoEnvironment),
        Some("soil") => Box::new(henre_soil::Soil::new(&henre_soil::SoilConfig::default()).context("soil model")?),
        Some(other) => anyhow::bail!("[sim-plant] scenario {other:?} is unknown (known: \"free\", \"soil\")"),
    };
    let plant = Plant::new(&config, &machine, section.seed).context("building the plant")?;
    tracing::info!(fidelity = ?section.fidelity, seed = section.seed, scenario = ?section.scenario, "sim-plant");
    let mut hosted = Hosted { plant, env };
    let summary = plant_host::run(&rt, &section, &mut hosted)?;
    tracing::info!(?summary, faults = ?hosted.plant.faults(), "sim-plant stopped");
    Ok(())
}
