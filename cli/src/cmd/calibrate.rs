//! `henre calibrate`: calibration runs.
//!
//! `henre calibrate relief [--plant reduced|hifi] [--config PLANT.toml] [--machine FILE]
//! [--seed N] [--voltages LIST] [--flows-lpm LIST] [--settle-s S] [--measure-s S]
//! [--write-into DEPLOY.toml] [--out DIR] [--map-out FILE] [--no-plot] [--json]`
//!
//! Sweeps the electro-proportional relief voltage V_p × the flow diverted into the valves
//! (hence the bypass flow Q_bypass) with the supervisor crate's `ReliefCalibration` component,
//! which talks to the machine only through valve commands and sensor frames — here through the
//! valve-io gate to the simulated plant in process (`henre_closed_loop::calibrate`); on a real
//! machine the same component takes the supervisor's place behind valve-io. Then it fits the
//! monotone lattice map `ReliefMap` on the points with Q_bypass ≥ Q_min/2 (below it the relief
//! does not regulate, see `henre_closed_loop::calibrate::FIT_MIN_BYPASS_FRACTION`) but every
//! 5th of them, reports the map error on those held-out points, and writes the map into a deployment file as `[supervisor.relief_map]`
//! (every other table, key and comment kept):
//!
//! - `--write-into FILE`: that deployment file is updated in place;
//! - otherwise a copy of the bench deployment (`deploy/bench.toml`, embedded) is written to
//!   `<out>/deploy.toml`, with `[deployment].machine` removed so that it names the embedded
//!   JD 47 wherever the file lives (or set to `--machine` as given).
//!
//! `<out>` (default `out/calibrate/relief-<plant>-s<seed>`) also receives `points.csv` (every
//! measured point, with a `held_out` column), `relief_map.toml` (the bare map) and
//! `relief.png` (P_s over Q_bypass per V_p, measured and fitted, laid out like Fig. 4.14).
//! `--map-out FILE` writes the bare map there too.
//!
//! `--json` prints one object: `plant`, `seed`, `points`, `skipped_points`,
//! `excluded_low_bypass`, `fit_min_bypass_m3s`, `holdout_every`, `sim_seconds`,
//! `wall_seconds`, `train` and `held_out` (each `{n, pressure_rmse_pa, pressure_max_abs_pa,
//! n_inverse, voltage_rmse_v, voltage_max_abs_v, pressure_rmse_regulating_pa,
//! pressure_max_abs_regulating_pa}`; the `n_inverse` points are those at Q_bypass ≥ Q_min), `deployment`, `map_file`, `points_file`,
//! `map_out`, `plot`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use henre_closed_loop::calibrate::{self, CalibrationOutcome, HOLDOUT_EVERY};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, PlantConfig};
use henre_supervisor::SupervisorConfig;
use henre_supervisor::relief_calibration::CalibrationPlan;

const LPM: f64 = 1e-3 / 60.0;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    #[command(subcommand)]
    pub what: CalibrateWhat,
}

#[derive(clap::Subcommand)]
pub enum CalibrateWhat {
    /// Relief-valve map: sweep V_p × bypass flow, fit, write into a deployment file (§4.3.4).
    Relief(ReliefArgs),
}

#[derive(clap::Args)]
pub struct ReliefArgs {
    /// Plant fidelity: `reduced` or `hifi`.
    #[arg(long, default_value = "hifi")]
    pub plant: String,
    /// Plant config TOML (its fidelity is replaced by --plant; the regulator is set to the
    /// electro-proportional relief being calibrated).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Machine file (default: the embedded JD 47).
    #[arg(long, value_name = "FILE")]
    pub machine: Option<PathBuf>,
    /// Seed of the plant's sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Relief voltages V_p to sweep (V, comma list; default 0, 1, …, 10).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub voltages: Option<Vec<f64>>,
    /// Flows diverted into the valves per point (L/min, comma list; default
    /// 0,5,10,14,18,21,24,26,28,30,31,32).
    #[arg(long = "flows-lpm", value_delimiter = ',', value_name = "LIST")]
    pub flows_lpm: Option<Vec<f64>>,
    /// Settling time per point (s).
    #[arg(long, value_name = "S")]
    pub settle_s: Option<f64>,
    /// Averaging window per point (s).
    #[arg(long, value_name = "S")]
    pub measure_s: Option<f64>,
    /// Deployment TOML to write the map into (in place); default: a copy of the bench
    /// deployment at `<out>/deploy.toml`.
    #[arg(long, value_name = "FILE")]
    pub write_into: Option<PathBuf>,
    /// Output directory (points, map, figure, default deployment copy).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also write the bare map TOML here.
    #[arg(long, value_name = "FILE")]
    pub map_out: Option<PathBuf>,
    /// Do not draw the figure.
    #[arg(long)]
    pub no_plot: bool,
    /// Print one JSON object (see the module docs).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: CalibrateArgs) -> anyhow::Result<()> {
    match args.what {
        CalibrateWhat::Relief(a) => relief(a),
    }
}

fn plan_of(args: &ReliefArgs) -> anyhow::Result<CalibrationPlan> {
    let d = CalibrationPlan::default();
    let plan = CalibrationPlan {
        voltages_v: args.voltages.clone().unwrap_or(d.voltages_v),
        valve_flows_m3s: match &args.flows_lpm {
            Some(q) => q.iter().map(|x| x * LPM).collect(),
            None => d.valve_flows_m3s,
        },
        settle_s: args.settle_s.unwrap_or(d.settle_s),
        measure_s: args.measure_s.unwrap_or(d.measure_s),
        ..d
    };
    plan.validate().map_err(|e| {
        let flag = match e.field {
            "voltages_v" => "--voltages",
            "valve_flows_m3s" => "--flows-lpm",
            "settle_s" => "--settle-s",
            "measure_s" => "--measure-s",
            other => other,
        };
        anyhow::anyhow!("{flag}: {}", e.problem)
    })?;
    if plan.voltages_v.len() < 2 {
        bail!("--voltages: give at least two voltages (the map interpolates between them)");
    }
    if plan.valve_flows_m3s.len() < 2 {
        bail!("--flows-lpm: give at least two flows (the map interpolates between them)");
    }
    Ok(plan)
}

fn relief(args: ReliefArgs) -> anyhow::Result<()> {
    let machine = match &args.machine {
        Some(p) => Machine::from_file(p).with_context(|| format!("machine file {}", p.display()))?,
        None => Machine::jd47(),
    };
    let fidelity = Fidelity::from_name(&args.plant)
        .with_context(|| format!("--plant `{}`: expected `reduced` or `hifi`", args.plant))?;
    let mut plant = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            PlantConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))?
        }
        None => PlantConfig::default(),
    };
    // --plant replaces the file's fidelity; the file's effect overrides apply on top of it
    let effects = {
        let mut f = plant.clone();
        f.fidelity = fidelity;
        f.effects().context("plant config effects")?
    };
    plant.fidelity = fidelity;
    plant.set_effects(&effects);
    plant.validate().context("plant config")?;
    let plan = plan_of(&args)?;
    // read the target deployment before the (long) sweep so that a bad file fails at once
    let (base_doc, deploy_path) = match &args.write_into {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("--write-into: reading {}", p.display()))?;
            (text, p.clone())
        }
        None => (String::new(), PathBuf::new()),
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("out/calibrate/relief-{}-s{}", args.plant, args.seed)));
    let base_doc = if args.write_into.is_some() { base_doc } else { default_deployment(args.machine.as_deref())? };
    let deploy_path = if args.write_into.is_some() { deploy_path } else { out.join("deploy.toml") };
    // check that the map can go into this document (it is parsed the same way below)
    henre_supervisor::ReliefMap::nominal()
        .insert_into_toml(&base_doc, "supervisor")
        .with_context(|| format!("deployment file {}", deploy_path.display()))?;

    let outcome = calibrate::calibrate_relief(&plant, &machine, args.seed, &plan)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let doc = write_deployment(&outcome, &base_doc, &deploy_path)?;
    let map_file = out.join("relief_map.toml");
    let map_text = outcome.map.to_toml_string()?;
    write(&map_file, &map_text)?;
    if let Some(p) = &args.map_out {
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        let header = format!(
            "# relief-valve map P_s(V_p, Q_bypass) fitted by `henre calibrate relief --plant {} --seed {}`\n\
             # held-out error at Q_bypass >= Q_min: {:.0} kPa RMS / {:.0} kPa max (P), {:.3} V RMS / {:.3} V max (inverse)\n",
            args.plant,
            args.seed,
            outcome.report.held_out.pressure_rmse_regulating_pa * 1e-3,
            outcome.report.held_out.pressure_max_abs_regulating_pa * 1e-3,
            outcome.report.held_out.voltage_rmse_v,
            outcome.report.held_out.voltage_max_abs_v
        );
        write(p, &format!("{header}{map_text}"))?;
    }
    let points_file = out.join("points.csv");
    write(&points_file, &points_csv(&outcome))?;
    let plot = if args.no_plot {
        None
    } else {
        let p = out.join("relief.png");
        let title = format!("relief-valve calibration — {} plant, seed {}", args.plant, args.seed);
        calibrate::plot_calibration(&p, &title, &outcome)?;
        Some(p)
    };
    drop(doc);
    let r = &outcome.report;
    if args.json {
        let j = serde_json::json!({
            "plant": args.plant,
            "seed": args.seed,
            "points": outcome.points.len(),
            "skipped_points": outcome.skipped_points,
            "sim_seconds": outcome.sim_seconds,
            "wall_seconds": outcome.wall_seconds,
            "holdout_every": HOLDOUT_EVERY,
            "excluded_low_bypass": outcome.excluded_low_bypass,
            "fit_min_bypass_m3s": outcome.fit_min_bypass_m3s,
            "train": r.train,
            "held_out": r.held_out,
            "deployment": deploy_path.display().to_string(),
            "map_file": map_file.display().to_string(),
            "map_out": args.map_out.as_ref().map(|p| p.display().to_string()),
            "points_file": points_file.display().to_string(),
            "plot": plot.as_ref().map(|p| p.display().to_string()),
        });
        println!("{j}");
    } else {
        println!(
            "relief calibration on the {} plant (seed {}): {} points ({} skipped, {} below {:.1} L/min of bypass not fitted), {:.1} s simulated in {:.1} s",
            args.plant,
            args.seed,
            outcome.points.len(),
            outcome.skipped_points,
            outcome.excluded_low_bypass,
            outcome.fit_min_bypass_m3s / LPM,
            outcome.sim_seconds,
            outcome.wall_seconds
        );
        for (label, e) in [("train", &r.train), ("held out", &r.held_out)] {
            println!(
                "{label:>9}: {} points, P error {:.0} kPa RMS / {:.0} kPa max; at Q ≥ Q_min ({} points) {:.0} kPa RMS / {:.0} kPa max, inverse {:.3} V RMS / {:.3} V max",
                e.n,
                e.pressure_rmse_pa * 1e-3,
                e.pressure_max_abs_pa * 1e-3,
                e.n_inverse,
                e.pressure_rmse_regulating_pa * 1e-3,
                e.pressure_max_abs_regulating_pa * 1e-3,
                e.voltage_rmse_v,
                e.voltage_max_abs_v
            );
        }
        println!("deployment: {} ([supervisor.relief_map])", deploy_path.display());
        println!("map:        {}", map_file.display());
        println!("points:     {}", points_file.display());
        if let Some(p) = &plot {
            println!("plot:       {}", p.display());
        }
    }
    Ok(())
}

/// The embedded bench deployment with `[deployment].machine` pointing at `machine` (absolute)
/// or removed (the embedded JD 47), so the copy is valid wherever it is written.
fn default_deployment(machine: Option<&Path>) -> anyhow::Result<String> {
    let mut doc: toml_edit::DocumentMut =
        henre_launcher::system::BENCH_TOML.parse().context("embedded deploy/bench.toml")?;
    if let Some(t) = doc.get_mut("deployment").and_then(|d| d.as_table_mut()) {
        match machine {
            Some(p) => {
                let abs = std::fs::canonicalize(p).with_context(|| format!("machine file {}", p.display()))?;
                t.insert("machine", toml_edit::value(abs.display().to_string()));
            }
            None => {
                t.remove("machine");
            }
        }
    }
    Ok(doc.to_string())
}

/// Insert the map into `base`, check that the result's `[supervisor]` section is a valid
/// supervisor config with this map, and write it.
fn write_deployment(outcome: &CalibrationOutcome, base: &str, path: &Path) -> anyhow::Result<String> {
    let doc = outcome.map.insert_into_toml(base, "supervisor")?;
    let table: toml::Table = toml::from_str(&doc).context("the updated deployment file does not parse")?;
    let section = table.get("supervisor").cloned().unwrap_or_else(|| toml::Value::Table(toml::Table::new()));
    let text = toml::to_string(&section).context("[supervisor] section")?;
    let cfg = SupervisorConfig::from_toml_str(&text)
        .with_context(|| format!("the [supervisor] section of {} is not a valid supervisor config", path.display()))?;
    if cfg.relief_map.as_ref() != Some(&outcome.map) {
        bail!("the relief map read back from {} differs from the fitted one", path.display());
    }
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    write(path, &doc)?;
    Ok(doc)
}

/// Every measured point with its use: `fit`, `held_out` (every 5th fitted point) or
/// `low_bypass` (below the fitted range, see `FIT_MIN_BYPASS_FRACTION`).
fn points_csv(outcome: &CalibrationOutcome) -> String {
    let mut s = String::from("voltage_v,bypass_m3s,pressure_pa,use\n");
    let mut k = 0;
    for p in &outcome.points {
        let role = if p.bypass_m3s < outcome.fit_min_bypass_m3s {
            "low_bypass"
        } else {
            k += 1;
            if (k - 1) % HOLDOUT_EVERY == HOLDOUT_EVERY - 1 { "held_out" } else { "fit" }
        };
        s.push_str(&format!("{},{},{},{role}\n", p.voltage_v, p.bypass_m3s, p.pressure_pa));
    }
    s
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
