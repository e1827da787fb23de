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
//! - `henre sim run --scenario dig --plant reduced|hifi [--seed N] [--soil FILE] [--duration S]
//!   [--json]`: the scripted dig cycle in the soil (`henre_sim_plant::dig`); writes `log.csv`,
//!   `plot.png` (forces, load cells, volumes, tip) and `trench.png` (trench profile and bucket
//!   path). `--json`: `{"sim_seconds", "wall_seconds", "steps", "log", "plot", "trench_plot",
//!   "plant", "regulator", "effects", "scenario", "seed", "real_time_factor", "cycles",
//!   "removed_m3", "bucket_m3", "pile_m3", "volume_balance_error_m3" (removed − bucket − pile),
//!   "productivity_m3_per_min" (removed per simulated minute), "bucket_force_peak_n",
//!   "bucket_force_mean_in_soil_n", "phase_force_peaks_n" ({phase: N}), "cycle_force_peaks_n",
//!   "cycle_fill_m3", "load_pin_peak_n", "link_force_peak_n", "trench_depth_m", "shear_count",
//!   "ik_failures", "input_faults", "soil_faults"}` (stable contract).
//! - `henre sim scenarios [--json]`: the open-loop scenarios (and `dig`).
//! - `henre sim effects [--json]`: the effect registry (names, parameters, defaults, ranges).
//! - `henre sim convergence [--scenario NAME] [--duration S] [--json]`: step-size study of the
//!   hifi plant's dynamic structure.
//!
//! `--effects` is applied on top of the plant's base set (`reduced` = none, `hifi` = all):
//! a comma list of `name`, `name=key:value;key:value`, `-name`, `all`, `none`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use henre_machine::Machine;
use henre_sim_plant::dig::{self, DigParams, DigRunOptions};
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
    Run(Box<RunArgs>),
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
    /// Soil config TOML for `--scenario dig` (default: the soil crate's defaults).
    #[arg(long, value_name = "FILE")]
    pub soil: Option<PathBuf>,
    /// Print one JSON object (the contract in the module docs).
    #[arg(long)]
    pub json: bool,
    /// Options of the closed-loop scenarios (`sim_closed.rs`).
    #[command(flatten)]
    pub closed: super::sim_closed::ClosedArgs,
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
        SimWhat::Run(a) => run_sim(*a),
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
fn closed_loop_dispatch(name: &str, args: &RunArgs) -> Option<anyhow::Result<()>> {
    // ---- DISPATCH POINT: closed-loop scenarios (henre-closed-loop) go here ----
    super::sim_closed::dispatch(name, args, &args.closed)
}

fn run_sim(args: RunArgs) -> anyhow::Result<()> {
    if args.scenario.as_deref() == Some(dig::DIG_SCENARIO.name) && args.input.is_none() {
        let j = dig_run(&args)?;
        print_dig(&j, args.json);
        return Ok(());
    }
    let Some(j) = open_loop(&args)? else { return Ok(()) };
    if args.json {
        println!("{j}");
    } else {
        println!(
            "{}: {:.3} s simulated in {:.3} s ({:.0}× real time), {} steps, {} plant, {}",
            j["scenario"].as_str().unwrap_or_default(),
            j["sim_seconds"].as_f64().unwrap_or_default(),
            j["wall_seconds"].as_f64().unwrap_or_default(),
            j["real_time_factor"].as_f64().unwrap_or_default(),
            j["steps"],
            args.plant,
            j["regulator"].as_str().unwrap_or_default()
        );
        println!("effects: {}", j["effects"].as_str().unwrap_or_default());
        println!("log:  {}", j["log"].as_str().unwrap_or_default());
        if let Some(p) = j["plot"].as_str() {
            println!("plot: {p}");
        }
        let input_faults = j["input_faults"].as_u64().unwrap_or_default();
        if input_faults > 0 {
            println!("invalid input ticks (treated as neutral): {input_faults}");
        }
    }
    Ok(())
}

/// The open-loop run; `None` when a closed-loop scenario was dispatched (it prints itself).
fn open_loop(args: &RunArgs) -> anyhow::Result<Option<serde_json::Value>> {
    let machine = load_machine(&args.machine)?;
    let (label, schedule): (String, Schedule) = match (&args.scenario, &args.input) {
        (Some(name), None) => match scenario::lookup(name, &machine) {
            Some(s) => (name.clone(), s),
            None => {
                if let Some(result) = closed_loop_dispatch(name, args) {
                    return result.map(|()| None);
                }
                bail!(
                    "unknown scenario `{name}`, known: {} (closed loop: {})",
                    scenario::names().join(", "),
                    super::sim_closed::names().join(", ")
                );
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
    Ok(Some(j))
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
            .chain(std::iter::once({
                let d = dig::DIG_SCENARIO;
                serde_json::json!({"name": d.name, "description": d.description, "duration_s": d.default_duration_s})
            }))
            .collect();
        println!("{}", serde_json::json!({ "scenarios": v, "closed_loop": super::sim_closed::list_json() }));
    } else {
        for (s, d) in SCENARIOS.iter().zip(&durations) {
            println!("{:<16} {:>6.1} s  {}", s.name, d, s.description);
        }
        let d = dig::DIG_SCENARIO;
        println!("{:<16} {:>6.1} s  {}", d.name, d.default_duration_s, d.description);
        super::sim_closed::print_list();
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

/// `--scenario dig`: the scripted dig cycles with the soil attached; returns the JSON object.
fn dig_run(args: &RunArgs) -> anyhow::Result<serde_json::Value> {
    let machine = load_machine(&args.machine)?;
    let params = DigParams::default();
    let start = dig::start_actuators(&machine, &params).context("dig script")?;
    let duration = args.duration.unwrap_or(f64::from(params.cycles) * params.cycle_s());
    if !(duration.is_finite() && duration > 0.0 && duration <= 86_400.0) {
        bail!("--duration {duration} is outside (0, 86400] s");
    }
    let soil_cfg = match &args.soil {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            henre_sim_plant::soil::SoilConfig::from_toml_str(&text)
                .with_context(|| format!("--soil {}", p.display()))?
        }
        None => henre_sim_plant::soil::SoilConfig::default(),
    };
    let mut soil = henre_sim_plant::soil::Soil::new(&soil_cfg, &machine).context("soil config")?;
    let mut cfg = build_config(&args.plant, &args.config, &args.effects, &args.regulator)?;
    cfg.initial.actuators = Some(start);
    let effects = cfg.effects()?;
    let mut plant = Plant::new(&cfg, &machine, args.seed)?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/sim/dig-{}-s{}", args.plant, args.seed)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let options = DigRunOptions {
        duration_s: duration,
        log: Some(out.join("log.csv")),
        plot: (!args.no_plot).then(|| out.join("plot.png")),
        trench_plot: (!args.no_plot).then(|| out.join("trench.png")),
        title: format!("dig — {} plant, {}, seed {}", args.plant, cfg.regulator.name(), args.seed),
    };
    let s = dig::run_dig(&mut plant, &mut soil, &params, &options)?;
    Ok(serde_json::json!({
        "sim_seconds": s.sim_seconds,
        "wall_seconds": s.wall_seconds,
        "steps": s.steps,
        "log": path_str(s.log.as_deref()),
        "plot": path_str(s.plot.as_deref()),
        "trench_plot": path_str(s.trench_plot.as_deref()),
        "plant": args.plant,
        "regulator": cfg.regulator.name(),
        "effects": effects.to_spec(),
        "scenario": dig::DIG_SCENARIO.name,
        "seed": args.seed,
        "real_time_factor": s.sim_seconds / s.wall_seconds.max(1e-9),
        "cycles": s.cycles,
        "removed_m3": s.removed_m3,
        "bucket_m3": s.bucket_m3,
        "pile_m3": s.pile_m3,
        "volume_balance_error_m3": s.volume_balance_error_m3,
        "productivity_m3_per_min": s.productivity_m3_per_min,
        "bucket_force_peak_n": s.bucket_force_peak_n,
        "bucket_force_mean_in_soil_n": s.bucket_force_mean_in_soil_n,
        "phase_force_peaks_n": dig::DigPhase::ALL
            .iter()
            .map(|ph| (ph.name().to_string(), serde_json::json!(s.phase_force_peaks_n[ph.index()])))
            .collect::<serde_json::Map<_, _>>(),
        "cycle_force_peaks_n": s.cycle_force_peaks_n,
        "cycle_fill_m3": s.cycle_fill_m3,
        "load_pin_peak_n": s.load_pin_peak_n,
        "link_force_peak_n": s.link_force_peak_n,
        "trench_depth_m": s.trench_depth_m,
        "shear_count": s.shear_count,
        "ik_failures": s.ik_failures,
        "input_faults": s.input_faults,
        "soil_faults": s.soil_faults,
    }))
}

fn print_dig(j: &serde_json::Value, json: bool) {
    if json {
        println!("{j}");
        return;
    }
    let f = |k: &str| j[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "dig: {:.1} s simulated in {:.2} s ({:.0}× real time), {} cycles, {} plant, {}",
        f("sim_seconds"),
        f("wall_seconds"),
        f("real_time_factor"),
        j["cycles"],
        j["plant"].as_str().unwrap_or_default(),
        j["regulator"].as_str().unwrap_or_default()
    );
    println!(
        "removed {:.4} m³ (bucket {:.4}, pile {:.4}, balance error {:.1e} m³), {:.3} m³/min",
        f("removed_m3"),
        f("bucket_m3"),
        f("pile_m3"),
        f("volume_balance_error_m3"),
        f("productivity_m3_per_min")
    );
    println!(
        "bucket force peak {:.0} N, mean in soil {:.0} N; trench {:.2} m deep",
        f("bucket_force_peak_n"),
        f("bucket_force_mean_in_soil_n"),
        f("trench_depth_m")
    );
    for k in ["log", "plot", "trench_plot"] {
        if let Some(p) = j[k].as_str() {
            println!("{k}: {p}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct T {
        #[command(flatten)]
        run: RunArgs,
    }

    fn args(a: &[&str]) -> RunArgs {
        T::try_parse_from(std::iter::once("run").chain(a.iter().copied())).unwrap().run
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("henre-sim-cli-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// The `--json` contract of the open-loop runner: the documented fields, and the files
    /// exist where it says.
    #[test]
    fn open_loop_json_contract() {
        let out = tmp("open");
        let o = out.to_str().unwrap();
        let a = args(&["--plant", "reduced", "--scenario", "boom-step", "--duration", "0.5", "--out", o, "--json"]);
        let j = open_loop(&a).unwrap().unwrap();
        for k in [
            "sim_seconds",
            "wall_seconds",
            "steps",
            "log",
            "plot",
            "plant",
            "effects",
            "scenario",
            "seed",
            "real_time_factor",
            "input_faults",
            "final_actuators",
            "supply_pressure_min_pa",
            "supply_pressure_max_pa",
        ] {
            assert!(j.get(k).is_some(), "missing `{k}` in {j}");
        }
        assert_eq!(j["steps"], 500);
        assert!((j["sim_seconds"].as_f64().unwrap() - 0.5).abs() < 1e-9);
        assert!(Path::new(j["log"].as_str().unwrap()).is_file());
        assert!(Path::new(j["plot"].as_str().unwrap()).is_file());
        let _ = std::fs::remove_dir_all(&out);
    }

    /// `--scenario dig --json`: the contract fields, volume balance, productivity = removed
    /// per simulated minute; same seed ⇒ same figures.
    #[test]
    fn dig_json_contract_and_determinism() {
        let out = tmp("dig");
        let o = out.to_str().unwrap();
        let run = |seed: &str| {
            dig_run(&args(&[
                "--plant",
                "reduced",
                "--scenario",
                "dig",
                "--duration",
                "15",
                "--seed",
                seed,
                "--out",
                o,
                "--json",
            ]))
            .unwrap()
        };
        let j = run("3");
        for k in [
            "sim_seconds",
            "wall_seconds",
            "steps",
            "log",
            "plot",
            "trench_plot",
            "removed_m3",
            "productivity_m3_per_min",
            "bucket_force_peak_n",
            "volume_balance_error_m3",
            "bucket_m3",
            "pile_m3",
            "cycles",
        ] {
            assert!(j.get(k).is_some(), "missing `{k}` in {j}");
        }
        let removed = j["removed_m3"].as_f64().unwrap();
        assert!(removed > 0.02, "one cycle removes soil: {removed}");
        let bal = removed - j["bucket_m3"].as_f64().unwrap() - j["pile_m3"].as_f64().unwrap();
        assert!((bal - j["volume_balance_error_m3"].as_f64().unwrap()).abs() < 1e-12);
        assert!(j["volume_balance_error_m3"].as_f64().unwrap().abs() < 1e-9);
        let prod = j["productivity_m3_per_min"].as_f64().unwrap();
        assert!((prod - removed / (15.0 / 60.0)).abs() < 1e-9, "{prod}");
        assert!(j["bucket_force_peak_n"].as_f64().unwrap() > 1000.0);
        for k in ["log", "plot", "trench_plot"] {
            assert!(Path::new(j[k].as_str().unwrap()).is_file(), "{k}");
        }
        let again = run("3");
        for k in ["removed_m3", "bucket_force_peak_n", "pile_m3"] {
            assert_eq!(j[k], again[k], "{k}: same seed, same result");
        }
        let _ = std::fs::remove_dir_all(&out);
    }

    /// Malformed inputs are errors that name what was wrong, never a panic.
    #[test]
    fn malformed_inputs_are_clear_errors() {
        let dir = tmp("bad");
        std::fs::create_dir_all(&dir).unwrap();
        let o = dir.join("out");
        let o = o.to_str().unwrap();
        let err = |a: RunArgs| -> String {
            let r =
                if a.scenario.as_deref() == Some("dig") { dig_run(&a).map(|_| ()) } else { open_loop(&a).map(|_| ()) };
            format!("{:#}", r.expect_err("must fail"))
        };
        // a CSV input with a broken number
        let bad_csv = dir.join("bad.csv");
        std::fs::write(&bad_csv, "time_s,v_in2_v\n0.0,6.0\n0.5,seven\n").unwrap();
        let e = err(args(&["--input", bad_csv.to_str().unwrap(), "--out", o]));
        assert!(e.contains("bad.csv"), "{e}");
        // an input without command columns
        let no_cmd = dir.join("nocmd.csv");
        std::fs::write(&no_cmd, "time_s\n0.0\n0.5\n").unwrap();
        let e = err(args(&["--input", no_cmd.to_str().unwrap(), "--out", o]));
        assert!(e.contains("no command columns"), "{e}");
        // a plant config with an unknown field and one with a value out of range
        let cfg1 = dir.join("unknown.toml");
        std::fs::write(&cfg1, "stall_band = 3\n").unwrap();
        let e = err(args(&["--scenario", "hold", "--config", cfg1.to_str().unwrap(), "--out", o]));
        assert!(e.contains("unknown.toml") && e.contains("stall_band"), "{e}");
        let cfg2 = dir.join("range.toml");
        std::fs::write(&cfg2, "[integration]\nsubsteps = 0\n").unwrap();
        let e = err(args(&["--scenario", "hold", "--config", cfg2.to_str().unwrap(), "--out", o]));
        assert!(e.contains("substeps"), "{e}");
        // bad effects spec, plant, regulator, duration, scenario
        let e = err(args(&["--scenario", "hold", "--effects", "frction", "--out", o]));
        assert!(e.contains("frction"), "{e}");
        let e = err(args(&["--scenario", "hold", "--plant", "medium", "--out", o]));
        assert!(e.contains("medium"), "{e}");
        let e = err(args(&["--scenario", "hold", "--regulator", "magic", "--out", o]));
        assert!(e.contains("magic"), "{e}");
        let e = err(args(&["--scenario", "hold", "--duration", "NaN", "--out", o]));
        assert!(e.contains("--duration"), "{e}");
        let e = err(args(&["--scenario", "nope", "--out", o]));
        assert!(e.contains("unknown scenario `nope`"), "{e}");
        // dig: a broken soil file
        let soil = dir.join("soil.toml");
        std::fs::write(&soil, "[impedance]\nstiffness_n_per_m = -5.0\n").unwrap();
        let e = err(args(&["--scenario", "dig", "--soil", soil.to_str().unwrap(), "--out", o]));
        assert!(e.contains("soil.toml") && e.contains("stiffness"), "{e}");
        let e = err(args(&["--scenario", "dig", "--duration=-1", "--out", o]));
        assert!(e.contains("--duration"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
