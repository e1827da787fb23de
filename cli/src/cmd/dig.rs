//! `henre dig`: one simulated-operator trench (the human-factors study of §7.3).
//!
//! `henre dig --controller full|half|off --seed N [--plant hifi|reduced] [--object R,DEPTH,ANGLE,LENGTH]…
//! [--cycles N] [--max-s S] [--skill X] [--aggressiveness X] [--coupling measured|achievable]
//! [--in-process] [--study SEEDS] [--out DIR] [--no-plot] [--json]`
//!
//! The seeded simulated operator digs `--cycles` passes of a trench with buried planes
//! (`--object` r (m), depth below the surface (m), angle (rad), length (m); repeatable; default
//! one 0.4 m slab 0.25 m deep at r = 2.15 m) through haptic interface → planner (impedance
//! shaping with the controller) → supervisor → valve-io gate → plant in soil.
//!
//! By default **through the multi-process system** (`henre_study::dig_processes`): every
//! service of the bench deployment a process, lockstep, an iceoryx2 prefix of its own, the
//! operator in the haptic process, the soil and its objects in the sim-plant process; the run
//! directory `--out` holds the deployment, the logs, `run.mcap` and the processes' summaries.
//! It ends at the operator's Done or after `--max-s`; Ctrl-C stops every process. Same seed ⇒
//! same JSON (lockstep; `lockstep_stalls` 0). `--in-process` runs the same components in this
//! process (`henre-closed-loop`, stamped as in lockstep) — much faster; `--study` is always in
//! process.
//!
//! `--json` prints one object (contract): `object_largest_peak_n`, `object_all_peaks_mean_n`,
//! `digging_peak_mean_n`, `productivity_m3_per_min`, `haptic_force_mean_n`, `detected`, and
//! `controller`, `seed`, `plant`, `duration_s`, `cycles_completed`, `object_hits`,
//! `digging_force_mean_n`, `passes`, `removed_m3`, `detection_time_s`, `first_contact_s`,
//! `beta_rz_mean_in_soil`, `planner_faults`, `wall_seconds`, `mode` (`"processes"` or
//! `"in-process"`), `plot`; through the processes also `processes` (prefix, run directory,
//! recording, end (`done` / `max-duration`), end tick, lockstep stalls, the planner's input
//! faults — its fault kinds are not published, `planner_fault_kinds` is zero there).
//! The figure `<out>/trench.png` (default out/dig/<controller>-s<seed>) shows force, β and
//! haptic force over the trench.

use std::path::PathBuf;

use anyhow::{Context, bail};
use henre_machine::Machine;
use henre_planner::CouplingTarget;
use henre_sim_plant::Fidelity;
use henre_sim_plant::soil::BuriedPlaneConfig;
use henre_study::dig::ShapingController;
use henre_study::dig::{self, TrialConfig};

#[derive(clap::Args)]
pub struct DigArgs {
    /// Impedance-shaping controller: `full` (5 kN), `half` (2.5 kN) or `off`.
    #[arg(long, default_value = "full")]
    pub controller: String,
    /// Seed of the operator and the plant.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Plant fidelity: `hifi` or `reduced`.
    #[arg(long, default_value = "hifi")]
    pub plant: String,
    /// A buried plane `R,DEPTH,ANGLE,LENGTH` (m, m, rad, m); repeatable.
    #[arg(long = "object", value_name = "R,DEPTH,ANGLE,LENGTH")]
    pub objects: Vec<String>,
    /// No buried object.
    #[arg(long = "no-object")]
    pub no_object: bool,
    /// Dig cycles of the operator.
    #[arg(long, default_value_t = 3)]
    pub cycles: u32,
    /// Longest trial (s).
    #[arg(long = "max-s", default_value_t = 120.0)]
    pub max_s: f64,
    #[arg(long, default_value_t = 0.5)]
    pub skill: f64,
    #[arg(long, default_value_t = 0.6)]
    pub aggressiveness: f64,
    /// Coupling target of the planner: `measured` (the bucket; default) or `achievable`.
    #[arg(long, default_value = "measured")]
    pub coupling: String,
    /// Study mode (always in process): every controller (half, full, off) × these seeds (comma
    /// list); prints the per-controller means (Tables 7.4–7.6) instead of one trial;
    /// `--controller` is ignored.
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub study: Option<Vec<u64>>,
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[arg(long = "no-plot")]
    pub no_plot: bool,
    #[arg(long)]
    pub json: bool,
    /// Run the trench in this process (`henre-closed-loop`) instead of through the processes.
    #[arg(long = "in-process")]
    pub in_process: bool,
}

pub fn parse_controller(s: &str) -> anyhow::Result<ShapingController> {
    Ok(match s {
        "full" => ShapingController::Full,
        "half" => ShapingController::Half,
        "off" => ShapingController::Off,
        _ => bail!("--controller `{s}`: expected `full`, `half` or `off`"),
    })
}

fn parse_object(s: &str) -> anyhow::Result<BuriedPlaneConfig> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--object `{s}`: expected four numbers R,DEPTH,ANGLE,LENGTH"))?;
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        bail!("--object `{s}`: expected four finite numbers R,DEPTH,ANGLE,LENGTH");
    }
    Ok(BuriedPlaneConfig { r_m: v[0], depth_m: v[1], angle_rad: v[2], length_m: v[3], thickness_m: 0.1 })
}

pub fn run(a: DigArgs) -> anyhow::Result<()> {
    let controller = parse_controller(&a.controller)?;
    let Some(fidelity) = Fidelity::from_name(&a.plant) else {
        bail!("--plant `{}`: expected `reduced` or `hifi`", a.plant)
    };
    if !(0.0..=1.0).contains(&a.skill) || !(0.0..=1.0).contains(&a.aggressiveness) {
        bail!("--skill {} / --aggressiveness {}: expected values in [0, 1]", a.skill, a.aggressiveness);
    }
    if !(1..=100).contains(&a.cycles) {
        bail!("--cycles {}: expected 1..=100", a.cycles);
    }
    let objects = if a.no_object {
        if !a.objects.is_empty() {
            bail!("--no-object and --object exclude each other");
        }
        Vec::new()
    } else if a.objects.is_empty() {
        vec![dig::default_object()]
    } else {
        a.objects.iter().map(|s| parse_object(s)).collect::<anyhow::Result<_>>()?
    };
    let coupling_target = match a.coupling.as_str() {
        "measured" => CouplingTarget::Measured,
        "achievable" => CouplingTarget::Achievable,
        c => bail!("--coupling `{c}`: expected `measured` or `achievable`"),
    };
    let cfg = TrialConfig {
        coupling_target,
        controller,
        seed: a.seed,
        fidelity,
        objects,
        cycles: a.cycles,
        max_duration_s: a.max_s,
        skill: a.skill,
        aggressiveness: a.aggressiveness,
        keep_series: !a.no_plot,
    };
    let machine = Machine::jd47();
    if let Some(seeds) = &a.study {
        if seeds.is_empty() || seeds.len() > 100 {
            bail!("--study: expected 1 to 100 seeds");
        }
        let (trials, summary) = dig::run_study(&machine, &cfg, seeds)?;
        if a.json {
            println!(
                "{}",
                serde_json::json!({ "mode": "in-process", "seeds": seeds, "summary": summary, "trials": trials })
            );
            return Ok(());
        }
        println!(
            "study ({} plant, in process, seeds {:?}): means per controller (object peaks over the trials that hit it)",
            a.plant, seeds
        );
        println!(
            "{:<6} {:>6} {:>14} {:>14} {:>12} {:>12} {:>12} {:>10} {:>9}",
            "ctrl", "hit", "obj largest N", "obj peaks N", "dig peak N", "dig mean N", "m³/min", "haptic N", "detected"
        );
        for s in &summary {
            println!(
                "{:<6} {:>6} {:>14.0} {:>14.0} {:>12.0} {:>12.0} {:>12.3} {:>10.2} {:>9.2}",
                s.controller,
                format!("{}/{}", s.trials_with_object_contact, s.trials),
                s.object_largest_peak_n,
                s.object_all_peaks_mean_n,
                s.digging_peak_mean_n,
                s.digging_force_mean_n,
                s.productivity_m3_per_min,
                s.haptic_force_mean_n,
                s.detection_rate
            );
        }
        return Ok(());
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("out/dig/{}-s{}", a.controller, a.seed)));
    let (m, series, processes) = if a.in_process {
        let (m, s) = dig::run_trial(&machine, &cfg)?;
        (m, s, None)
    } else {
        let stop = henre_runtime::StopFlag::new();
        stop.install_signal_handlers().context("installing the Ctrl-C handler")?;
        let prefix = henre_runtime::ScopedPrefix::new("dig");
        if !a.json {
            eprintln!(
                "henre dig: through the processes (lockstep, prefix {}), run dir {}",
                prefix.as_str(),
                out.display()
            );
        }
        let (m, s, run) =
            henre_study::dig_processes::run_trial_processes(&machine, &cfg, &out, prefix.as_str(), &stop)?;
        (m, s, Some(run))
    };
    let mode = if processes.is_some() { "processes" } else { "in-process" };
    let mut plot = None;
    if !a.no_plot {
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let p = out.join("trench.png");
        let title = format!("simulated operator, controller {}, seed {} ({mode})", a.controller, a.seed);
        dig::plot_trial(&p, &title, &series)?;
        plot = Some(p);
    }
    if a.json {
        let mut v = serde_json::to_value(&m)?;
        v["mode"] = serde_json::json!(mode);
        v["plot"] = serde_json::json!(plot);
        if let Some(r) = &processes {
            v["processes"] = serde_json::to_value(r)?;
        }
        println!("{v}");
        return Ok(());
    }
    println!(
        "dig ({}, {mode}, {} plant, seed {}): {:.1} s, {} cycles, {} passes, {:.1} s wall",
        m.controller, m.plant, m.seed, m.duration_s, m.cycles_completed, m.passes, m.wall_seconds
    );
    println!(
        "  object: largest peak {:.0} N, all peaks mean {:.0} N, {} hits, detected {}",
        m.object_largest_peak_n, m.object_all_peaks_mean_n, m.object_hits, m.detected
    );
    println!(
        "  digging: peak mean {:.0} N, force mean {:.0} N, β(r,z) mean in soil {:.2}",
        m.digging_peak_mean_n, m.digging_force_mean_n, m.beta_rz_mean_in_soil
    );
    println!(
        "  productivity {:.3} m³/min ({:.3} m³ removed), haptic force mean {:.2} N",
        m.productivity_m3_per_min, m.removed_m3, m.haptic_force_mean_n
    );
    if let Some(r) = &processes {
        println!(
            "  processes: ended {} at tick {}, lockstep stalls {}, planner input faults {}, recording {}",
            r.end,
            r.end_tick,
            r.lockstep_stalls,
            r.planner_input_faults,
            r.recording.display()
        );
    }
    if let Some(p) = plot {
        println!("  plot: {}", p.display());
    }
    Ok(())
}
