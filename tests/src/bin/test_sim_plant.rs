//! `henre-test-sim-plant`: the sim-plant *process* — the real `henre_sim_plant::Plant` (reduced
//! or hifi, seeded) behind the plant host (enable relay, lockstep clock source) of
//! `henre_valve_io::plant_host`. This is the body `sim-plant/src/main.rs` is meant to have; it
//! lives here until the sim-plant crate depends on the runtime (see the issue-6 report), so
//! system tests and `henre bench pipeline` can run the real plant meanwhile.
//!
//! `[sim-plant]`: `fidelity` (reduced | hifi), `seed`, `scenario` (absent/"free": no contact,
//! "soil": the default trench of `henre-soil`), `config` (a plant config file, else the library
//! defaults), `ticks`.

use anyhow::Context;
use henre_machine::Machine;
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
