//! `henre sim run --scenario NAME` for the closed-loop scenarios of `henre-closed-loop`
//! (planner → supervisor → valve-io gate → plant in process; issue 5):
//!
//! `henre sim run --scenario elbow|arc|boom-sine-cl|flow-low|flow-low-no-limiter|flow-high|
//! flow-high-no-limiter|direction-change|direction-change-no-dead-zone|boom-ramp
//! --plant reduced|hifi --controller pi-lead|p-only [--regulator els|hydromech|constant]
//! [--k-flow K] [--supervisor-config FILE] [--time-scaling on|off] [--seed N] [--out DIR] [--no-plot] [--json]`
//!
//! Writes `log.csv` (docs/runlog.md) and the scenario's figures into `--out` (default
//! `out/sim/<scenario>-<plant>-<controller>-<regulator>-s<seed>`). `--json` prints one object
//! (stable contract, scripts depend on it): `max_abs_dr_m`, `max_abs_dz_m`, `max_abs_dphi_rad`,
//! `max_abs_dy_m` (array, cylinders 2–4), `min_ps_pa`, `max_ps_pa`, `min_gamma` — all measured
//! after the first second — and `sim_seconds`, `wall_seconds`, `real_time_factor`, `log`,
//! `plots`, `scenario`, `plant`, `controller`, `regulator`, `seed`, plus the other fields of
//! `henre_closed_loop::Metrics` (`rms_*`, `min_ps_whole_run_pa`, `gamma_active_fraction`,
//! `max_direction_error_rad`, `ps_peak`, `rest_spool_sign_changes`, `rest_max_abs_error`,
//! `min_time_scale`, `path_time_ratio`, `faults`, …) and `time_scaling` (`"on"`/`"off"`, `null` for
//! cylinder-space scenarios). Values that do not apply (task errors of a cylinder-space scenario) are `null`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use henre_closed_loop::scenario::{self, Controller, RegulatorChoice, ScenarioRequest};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, PlantConfig};
use henre_supervisor::SupervisorConfig;

use super::sim::RunArgs;

/// The closed-loop options of `henre sim run` (flattened into its arguments).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ClosedArgs {
    /// Closed-loop velocity/flow controller: `pi-lead` (Eq. 4.55) or `p-only` (K_Q = 0).
    #[arg(long, value_name = "pi-lead|p-only")]
    pub controller: Option<String>,
    /// Closed loop: plant flow gain K_flow for both directions (Eq. 4.51), e.g. 0.8.
    #[arg(long, value_name = "K")]
    pub k_flow: Option<f64>,
    /// Closed loop: supervisor config TOML (`SupervisorConfig`; the scenario's switches apply on top).
    #[arg(long, value_name = "FILE")]
    pub supervisor_config: Option<PathBuf>,
    /// Closed loop: path time-scaling under the flow limiter (`on`|`off`; default on for elbow,
    /// elbow-slow and arc, off for the flow-* cycles; task-path scenarios only).
    #[arg(long, value_name = "on|off")]
    pub time_scaling: Option<String>,
}

/// Names of the closed-loop scenarios.
pub fn names() -> Vec<&'static str> {
    scenario::names()
}

/// Natural length of a closed-loop scenario on the default machine (s).
fn duration_of(name: &str) -> Option<f64> {
    let req = ScenarioRequest::new(name, Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    scenario::build(&req, &Machine::jd47()).ok().map(|s| s.source.duration_s())
}

/// The closed-loop scenarios for `henre sim scenarios --json`.
pub fn list_json() -> serde_json::Value {
    scenario::SCENARIOS
        .iter()
        .map(|s| serde_json::json!({"name": s.name, "description": s.description, "duration_s": duration_of(s.name)}))
        .collect()
}

/// The closed-loop scenarios for `henre sim scenarios`.
pub fn print_list() {
    println!(
        "\nclosed loop (planner → supervisor → valve-io → plant; --controller, --regulator els|hydromech|constant):"
    );
    for s in scenario::SCENARIOS {
        println!("{:<30} {:>6.1} s  {}", s.name, duration_of(s.name).unwrap_or(f64::NAN), s.description);
    }
}

/// Whether `name` is a closed-loop scenario.
pub fn knows(name: &str) -> bool {
    scenario::names().contains(&name)
}

/// Run the closed-loop scenario `name` with the `henre sim run` arguments; `None` if the name
/// is not a closed-loop scenario.
pub fn dispatch(name: &str, args: &RunArgs, closed: &ClosedArgs) -> Option<anyhow::Result<()>> {
    knows(name).then(|| run(name, args, closed))
}

fn run(name: &str, args: &RunArgs, closed: &ClosedArgs) -> anyhow::Result<()> {
    let machine = match &args.machine {
        Some(p) => Machine::from_file(p).with_context(|| format!("machine file {}", p.display()))?,
        None => Machine::jd47(),
    };
    let fidelity = Fidelity::from_name(&args.plant)
        .with_context(|| format!("--plant `{}`: expected `reduced` or `hifi`", args.plant))?;
    let controller_name = closed.controller.as_deref().unwrap_or("pi-lead");
    let controller = Controller::from_name(controller_name)
        .with_context(|| format!("--controller `{controller_name}`: expected `pi-lead` or `p-only`"))?;
    let regulator_name = args.regulator.as_deref().unwrap_or("els");
    let regulator = RegulatorChoice::from_name(regulator_name).with_context(|| {
        format!("--regulator `{regulator_name}`: closed-loop scenarios take `els`, `hydromech` or `constant`")
    })?;
    if args.effects.is_some() {
        bail!("--effects is for open-loop runs; give a plant config with --config for a closed-loop scenario");
    }
    if args.input.is_some() || args.duration.is_some() {
        bail!("--input and --duration do not apply to closed-loop scenarios (each has its own length)");
    }
    let mut req = ScenarioRequest::new(name, fidelity, controller, regulator);
    req.k_flow = closed.k_flow;
    req.time_scaling = match closed.time_scaling.as_deref() {
        None => None,
        Some("on") => Some(true),
        Some("off") => Some(false),
        Some(other) => bail!("--time-scaling `{other}`: expected `on` or `off`"),
    };
    if let Some(p) = &args.config {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        req.plant = Some(PlantConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))?);
    }
    if let Some(p) = &closed.supervisor_config {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        req.supervisor = Some(SupervisorConfig::from_toml_str(&text).with_context(|| format!("in {}", p.display()))?);
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "out/sim/{name}-{}-{}-{}-s{}",
            args.plant,
            controller.name(),
            regulator.name(),
            args.seed
        ))
    });
    let (_, outcome) = if args.no_plot {
        // the log is still written: build the request's run without figures
        let mut sc = scenario::build(&req, &machine)?;
        let opts = henre_closed_loop::RunOptions {
            out_dir: Some(out.clone()),
            settle_s: 1.0,
            ..henre_closed_loop::RunOptions::default()
        };
        let o = henre_closed_loop::run::run(
            &sc.config,
            &machine,
            args.seed,
            sc.source.as_mut(),
            &mut henre_sim_plant::NoEnvironment,
            &opts,
        )?;
        (sc.name, o)
    } else {
        let (sc, o) = scenario::run_scenario(&req, &machine, args.seed, Some(out.clone()))?;
        (sc.name, o)
    };
    let m = &outcome.metrics;
    // whether the path was played with time scaling (null for cylinder-space scenarios)
    let time_scaling = match (m.min_time_scale.is_finite(), req.time_scaling) {
        (false, _) => None,
        (true, Some(on)) => Some(if on { "on" } else { "off" }),
        (true, None) => Some(if scenario::time_scaling_default(name) { "on" } else { "off" }),
    };
    let log = outcome.log.as_ref().map(|p| p.display().to_string());
    let plots: Vec<String> = outcome.plots.iter().map(|p| p.display().to_string()).collect();
    if args.json {
        let mut j = serde_json::to_value(m).context("metrics to JSON")?;
        if let Some(o) = j.as_object_mut() {
            o.insert("scenario".into(), name.into());
            o.insert("plant".into(), args.plant.clone().into());
            o.insert("controller".into(), controller.name().into());
            o.insert("regulator".into(), regulator.name().into());
            o.insert("seed".into(), args.seed.into());
            o.insert("time_scaling".into(), time_scaling.into());
            o.insert("log".into(), log.into());
            o.insert("plots".into(), plots.into());
        }
        println!("{j}");
    } else {
        println!(
            "{name}: {:.2} s simulated in {:.2} s ({:.0}× real time), {} plant, {}, {}",
            m.sim_seconds,
            m.wall_seconds,
            m.real_time_factor,
            args.plant,
            controller.name(),
            regulator.name()
        );
        let cm = |v: f64| v * 100.0;
        println!(
            "after {:.0} s: |Δr| ≤ {:.2} cm, |Δz| ≤ {:.2} cm, |Δφ| ≤ {:.2}°, |ΔY2..4| ≤ {:.2} / {:.2} / {:.2} cm",
            m.settle_s,
            cm(m.max_abs_dr_m),
            cm(m.max_abs_dz_m),
            m.max_abs_dphi_rad.to_degrees(),
            cm(m.max_abs_dy_m[0]),
            cm(m.max_abs_dy_m[1]),
            cm(m.max_abs_dy_m[2])
        );
        println!(
            "P_s {:.2}–{:.2} MPa (whole run from {:.2}), γ ≥ {:.2} ({:.0} % of the time < 1), P_s peak {:.3} MPa at {:.2} Hz",
            m.min_ps_pa * 1e-6,
            m.max_ps_pa * 1e-6,
            m.min_ps_whole_run_pa * 1e-6,
            m.min_gamma,
            m.gamma_active_fraction * 100.0,
            m.ps_peak.amplitude * 1e-6,
            m.ps_peak.frequency_hz
        );
        if m.min_time_scale.is_finite() && m.min_time_scale < 1.0 {
            println!(
                "path time-scaling: σ ≥ {:.3}, path time / run time {:.3} (errors are against the slowed reference)",
                m.min_time_scale, m.path_time_ratio
            );
        }
        if m.rest_seconds > 0.0 {
            println!(
                "at rest {:.1} s: spool sign changes {:?}, largest |y_d − y| {:.3} mm (boom)",
                m.rest_seconds,
                m.rest_spool_sign_changes,
                m.rest_max_abs_error[1] * 1e3
            );
        }
        if let Some(l) = &log {
            println!("log:   {l}");
        }
        for p in &plots {
            println!("plot:  {p}");
        }
    }
    Ok(())
}
