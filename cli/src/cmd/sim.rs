//! `henre sim`: batch simulation of the plant.
//!
//! - `henre sim run --plant reduced|hifi [--effects SPEC] [--config FILE] [--regulator R]
//!   (--input FILE | --scenario NAME) [--duration S] [--seed N] [--out DIR] [--json]`:
//!   open-loop valve-voltage scenarios through the plant in process (no IPC); writes the CSV
//!   run log (`log.csv`, docs/runlog.md) and a PNG laid out like Fig. 4.15–4.20 (`plot.png`)
//!   into `--out` (default `out/sim/<scenario>-<plant>-s<seed>`). `--json` prints one object:
//!   `{"sim_seconds", "wall_seconds", "steps", "log", "plot", "plant", "effects", "scenario",
//!   "seed", "real_time_factor", "input_faults", "final_actuators", "supply_pressure_min_pa",
//!   "supply_pressure_max_pa"}` (stable contract: scripts depend on it).
//! - `henre sim scenarios [--json]`: the open-loop scenarios.
//! - `henre sim effects [--json]`: the effect registry (names, parameters, defaults, ranges).
//! - `henre sim convergence [--scenario NAME] [--duration S] [--json]`: step-size study of the
//!   hifi plant's dynamic structure.
//!
//! `--effects` is applied on top of the plant's base set (`reduced` = none, `hifi` = all):
//! a comma list of `name`, `name=key:value;key:value`, `-name`, `all`, `none`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use henre_machine::Machine;
use henre_sim_plant::effects::{self, REGISTRY};
use henre_sim_plant::runner::{self, RunOptions};
use henre_sim_plant::scenario::{self, SCENARIOS, Schedule};
use henre_sim_plant::{Fidelity, NoEnvironment, Plant, PlantConfig, Regulator};

#[derive(clap::Args)]
pub struct SimArgs {
    #[command(subcommand)]
    pub what: SimWhat,
}

#[derive(clap::Subcommand)]
pub enum SimWhat {
    /// Run a scenario or an input file through the plant, write the log and the plot.
    Run(RunArgs),
    /// List the open-loop scenarios.
    Scenarios(ListArgs),
    /// List the effects with their parameters and defaults.
    Effects(ListArgs),
    /// Step-size convergence study of the hifi plant.
    Convergence(ConvergenceArgs),
}

#[derive(clap::Args)]
pub struct ListArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// Plant fidelity: `reduced` (V-HEnRE, no effect) or `hifi` (every effect).
    #[arg(long, default_value = "hifi")]
    pub plant: String,
    /// Effects on top of the base set, e.g. `friction=coulomb_n:400,-sensor_noise`.
    #[arg(long, value_name = "SPEC")]
    pub effects: Option<String>,
    /// Plant config TOML (its fidelity is replaced by --plant).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Machine file (default: the embedded jd47).
    #[arg(long, value_name = "FILE")]
    pub machine: Option<PathBuf>,
    /// Main pressure regulator: load_sensing, constant_relief or electro_proportional.
    #[arg(long)]
    pub regulator: Option<String>,
    /// A scenario name (`henre sim scenarios`).
    #[arg(long, conflicts_with = "input")]
    pub scenario: Option<String>,
    /// A command-input CSV (docs/runlog.md: `time_s` and command columns).
    #[arg(long, value_name = "FILE")]
    pub input: Option<PathBuf>,
    /// Simulated duration (s); default: the scenario's or the input file's length.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory for log.csv and plot.png.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Relief voltage for input files without a `v_p_v` column (V).
    #[arg(long, default_value_t = 7.0)]
    pub relief_voltage: f64,
    /// Do not write the plot.
    #[arg(long)]
    pub no_plot: bool,
    /// Print one JSON object (the contract in the module docs).
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct ConvergenceArgs {
    /// Scenario to integrate.
    #[arg(long, default_value = "boom-step")]
    pub scenario: String,
    /// Simulated duration (s).
    #[arg(long, default_value_t = 2.5)]
    pub duration: f64,
    /// Sub-step counts per 1 ms tick to compare (the largest is the reference).
    #[arg(long, value_delimiter = ',', default_values_t = vec![1u32, 2, 5, 10, 20, 50, 100])]
    pub substeps: Vec<u32>,
    /// Effects on top of hifi (sensor noise is always switched off for the comparison).
    #[arg(long, value_name = "SPEC")]
    pub effects: Option<String>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: SimArgs) -> anyhow::Result<()> {
    match args.what {
        SimWhat::Run(a) => run_sim(a),
        SimWhat::Scenarios(a) => list_scenarios(a),
        SimWhat::Effects(a) => list_effects(a),
        SimWhat::Convergence(a) => convergence(a),
    }
}

fn load_machine(path: &Option<PathBuf>) -> anyhow::Result<Machine> {
    match path {
        Some(p) => Machine::from_file(p).with_context(|| format!("machine file {}", p.display())),
        None => Ok(Machine::jd47()),
    }
}

fn parse_regulator(s: &str) -> anyhow::Result<Regulator> {
    Ok(match s {
        "load_sensing" | "ls" => Regulator::LoadSensing,
        "constant_relief" | "constant" => Regulator::ConstantRelief,
        "electro_proportional" | "ep" => Regulator::ElectroProportional,
        other => bail!("--regulator `{other}`: expected load_sensing, constant_relief or electro_proportional"),
    })
}

fn build_config(
    plant: &str,
    config: &Option<PathBuf>,
    effects_spec: &Option<String>,
    regulator: &Option<String>,
) -> anyhow::Result<PlantConfig> {
    let fidelity =
        Fidelity::from_name(plant).with_context(|| format!("--plant `{plant}`: expected `reduced` or `hifi`"))?;
    let mut cfg = match config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            PlantConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => PlantConfig::default(),
    };
    // --plant replaces the file's fidelity; the file's overrides apply on top of it
    let mut with_fid = cfg.clone();
    with_fid.fidelity = fidelity;
    let mut e = with_fid.effects().context("plant config effects")?;
    if let Some(spec) = effects_spec {
        e.apply_spec(spec).context("--effects")?;
    }
    cfg.fidelity = fidelity;
    cfg.set_effects(&e);
    if let Some(r) = regulator {
        cfg.regulator = parse_regulator(r)?;
    }
    cfg.validate()?;
    Ok(cfg)
}

/// Closed-loop scenarios (elbow, arc, dig, …) are added by the closed-loop crate through
/// this dispatch point: return `Some(result)` for a name it knows. Until then nothing is
/// known and the caller replies "unknown scenario, known: …".
fn closed_loop_dispatch(_name: &str, _args: &RunArgs) -> Option<anyhow::Result<()>> {
    // ---- DISPATCH POINT: closed-loop scenarios (henre-closed-loop) go here ----
    None
}

fn run_sim(args: RunArgs) -> anyhow::Result<()> {
    let machine = load_machine(&args.machine)?;
    let (label, schedule): (String, Schedule) = match (&args.scenario, &args.input) {
        (Some(name), None) => match scenario::lookup(name, &machine) {
            Some(s) => (name.clone(), s),
            None => {
                if let Some(result) = closed_loop_dispatch(name, &args) {
                    return result;
                }
                bail!("unknown scenario `{name}`, known: {}", scenario::names().join(", "));
            }
        },
        (None, Some(path)) => {
            let log = henre_runlog::csv::read_log(path).with_context(|| format!("--input {}", path.display()))?;
            if log.records.is_empty() {
                bail!("--input {}: no rows", path.display());
            }
            if !log.report.has_group(henre_runlog::csv::Group::Commands) {
                bail!(
                    "--input {}: no command columns (v_in1_v … v_in4_v, v_p_v, pump_speed_frac, enable)",
                    path.display()
                );
            }
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "input".into());
            (stem, scenario::from_log(&log, args.relief_voltage))
        }
        (None, None) => bail!("give --scenario NAME or --input FILE"),
        (Some(_), Some(_)) => bail!("give either --scenario or --input, not both"),
    };
    if !(args.relief_voltage.is_finite() && (0.0..=10.0).contains(&args.relief_voltage)) {
        bail!("--relief-voltage {} is outside [0, 10] V", args.relief_voltage);
    }
    let duration = args.duration.unwrap_or(schedule.duration_s);
    if !(duration.is_finite() && duration > 0.0 && duration <= 86_400.0) {
        bail!("--duration {duration} is outside (0, 86400] s");
    }
    let cfg = build_config(&args.plant, &args.config, &args.effects, &args.regulator)?;
    let effects = cfg.effects()?;
    let mut plant = Plant::new(&cfg, &machine, args.seed)?;
    let out =
        args.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/sim/{label}-{}-s{}", args.plant, args.seed)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let log = out.join("log.csv");
    let plot = (!args.no_plot).then(|| out.join("plot.png"));
    let options = RunOptions {
        duration_s: duration,
        log: Some(log),
        plot,
        title: format!("{label} — {} plant, {}, seed {}", args.plant, cfg.regulator.name(), args.seed),
        safety_enable: true,
    };
    let summary = runner::run_open_loop(&mut plant, &schedule, &mut NoEnvironment, &options)?;
    let f = summary.faults;
    let input_faults = f.invalid_input_ticks;
    if args.json {
        let j = serde_json::json!({
            "sim_seconds": summary.sim_seconds,
            "wall_seconds": summary.wall_seconds,
            "steps": summary.steps,
            "log": path_str(summary.log.as_deref()),
            "plot": summary.plot.as_deref().map(|p| p.display().to_string()),
            "plant": args.plant,
            "regulator": cfg.regulator.name(),
            "effects": effects.to_spec(),
            "scenario": label,
            "seed": args.seed,
            "real_time_factor": summary.sim_seconds / summary.wall_seconds.max(1e-9),
            "input_faults": input_faults,
            "pves_faults": f.pves_faults,
            "final_actuators": summary.final_actuators,
            "supply_pressure_min_pa": summary.supply_pressure_range_pa.0,
            "supply_pressure_max_pa": summary.supply_pressure_range_pa.1,
        });
        println!("{j}");
    } else {
        println!(
            "{label}: {:.3} s simulated in {:.3} s ({:.0}× real time), {} steps, {} plant, {}",
            summary.sim_seconds,
            summary.wall_seconds,
            summary.sim_seconds / summary.wall_seconds.max(1e-9),
            summary.steps,
            args.plant,
            cfg.regulator.name()
        );
        println!("effects: {}", effects.to_spec());
        println!("log:  {}", path_str(summary.log.as_deref()).unwrap_or_default());
        if let Some(p) = &summary.plot {
            println!("plot: {}", p.display());
        }
        if input_faults > 0 {
            println!("invalid input ticks (treated as neutral): {input_faults}");
        }
    }
    Ok(())
}

fn path_str(p: Option<&Path>) -> Option<String> {
    p.map(|p| p.display().to_string())
}

fn list_scenarios(args: ListArgs) -> anyhow::Result<()> {
    let m = Machine::jd47();
    let durations: Vec<f64> =
        SCENARIOS.iter().map(|s| scenario::lookup(s.name, &m).map_or(s.default_duration_s, |x| x.duration_s)).collect();
    if args.json {
        let v: Vec<_> = SCENARIOS
            .iter()
            .zip(&durations)
            .map(|(s, d)| serde_json::json!({"name": s.name, "description": s.description, "duration_s": d}))
            .collect();
        println!("{}", serde_json::json!({ "scenarios": v }));
    } else {
        for (s, d) in SCENARIOS.iter().zip(&durations) {
            println!("{:<16} {:>6.1} s  {}", s.name, d, s.description);
        }
    }
    Ok(())
}

fn list_effects(args: ListArgs) -> anyhow::Result<()> {
    if args.json {
        let v: Vec<_> = REGISTRY
            .iter()
            .map(|e| {
                let ps: Vec<_> = e
                    .params
                    .iter()
                    .map(|p| {
                        serde_json::json!({"name": p.name, "unit": p.unit, "default": p.default, "min": p.min,
                            "max": p.max, "fit": p.fit, "description": p.description})
                    })
                    .collect();
                serde_json::json!({"name": e.name, "description": e.description, "params": ps})
            })
            .collect();
        println!("{}", serde_json::json!({ "effects": v }));
    } else {
        print!("{}", effects::registry_text());
        println!("\n--effects SPEC: comma list of name | name=key:value;key:value | -name | all | none,");
        println!("applied on top of --plant reduced (none on) or hifi (all on).");
    }
    Ok(())
}

fn convergence(args: ConvergenceArgs) -> anyhow::Result<()> {
    let machine = Machine::jd47();
    let schedule = scenario::lookup(&args.scenario, &machine)
        .with_context(|| format!("unknown scenario `{}`, known: {}", args.scenario, scenario::names().join(", ")))?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 600.0) {
        bail!("--duration {} is outside (0, 600] s", args.duration);
    }
    let mut subs = args.substeps.clone();
    subs.sort_unstable();
    subs.dedup();
    if subs.is_empty() || subs.iter().any(|&n| !(1..=100).contains(&n)) {
        bail!("--substeps: each count must be in [1, 100]");
    }
    let mut spec = args.effects.clone().unwrap_or_default();
    spec.push_str(",-sensor_noise");
    let base = build_config("hifi", &None, &Some(spec), &None)?;
    let reference = *subs.last().unwrap_or(&100);
    let make = |n: u32| {
        let mut c = base.clone();
        c.integration.substeps = n;
        Plant::new(&c, &machine, 1).unwrap_or_else(|e| panic!("validated config: {e}"))
    };
    let rows = runner::convergence_study(&make, &schedule, args.duration, &subs[..subs.len() - 1], reference);
    if args.json {
        let v: Vec<_> = rows
            .iter()
            .map(|r| {
                serde_json::json!({"substeps": r.substeps, "step_s": r.step_s,
                "max_position_error_m": r.max_position_error_m, "max_pressure_error_pa": r.max_pressure_error_pa,
                "wall_per_sim_s": r.wall_per_sim_s})
            })
            .collect();
        println!("{}", serde_json::json!({"scenario": args.scenario, "reference_substeps": reference, "rows": v}));
    } else {
        println!("{} for {} s, reference {} sub-steps per ms", args.scenario, args.duration, reference);
        println!(
            "{:>8} {:>10} {:>16} {:>16} {:>12}",
            "substeps", "step (ms)", "max |Δy| (mm)", "max |ΔP| (kPa)", "wall/sim"
        );
        for r in rows {
            println!(
                "{:>8} {:>10.4} {:>16.5} {:>16.3} {:>12.4}",
                r.substeps,
                r.step_s * 1e3,
                r.max_position_error_m * 1e3,
                r.max_pressure_error_pa * 1e-3,
                r.wall_per_sim_s
            );
        }
    }
    Ok(())
}
