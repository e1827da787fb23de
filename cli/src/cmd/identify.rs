//! `henre identify friction`: bucket-force identification on a simulated plant (thesis Ch. 5).
//!
//! `henre identify friction [--plant hifi|reduced] [--seed N] [--effects SPEC] [--windows plan|segmented]
//! [--speeds LIST] [--poses LIST] [--log FILE | --save-log FILE] [--dig-s S] [--out DIR] [--params-out FILE]
//! [--no-plot] [--json]`
//!
//! `--log FILE` identifies from a recorded CSV run log instead (windows found by segmentation,
//! no truth column in the tables); `--save-log FILE` writes the plan run's channels as one.
//!
//! Runs the identification plan (`henre_force::IdentPlan`: one joint at a time at constant
//! speed, varied speed and pose) on the plant in process (supervisor → valve-io gate → plant),
//! fits the gravity + direction-dependent friction model of Eq. 5.3 by sequential and by
//! concurrent LLS, and prints Table 5.1 (MSE of F̂_hydr per DOF) and Table 5.2 (parameters
//! against the plant's true values). The concurrent parameters are written as the params TOML
//! (`<out>/force_params.toml`, and `--params-out FILE`) that the planner's `force_params`
//! reads. Then (unless `--dig-s 0`) the planner digs in soil with those parameters for
//! `--dig-s` seconds (the plant's dig script as the handle) and F̂_e is compared with the true
//! wrench and the load cell along and across the direction of the tip's motion (Fig. 5.7–5.8);
//! `<out>/estimate.png` shows it.
//!
//! `--json` prints one object: `plant`, `seed`, `effects`, `source`, `sim_seconds` (s of data), `wall_seconds`, `windows`,
//! `window_count`, `samples` `[boom, stick, bucket]`, `mse_sequential_n2`, `mse_concurrent_n2`,
//! `mse_truth_n2` (null for a log) (each `[boom, stick, bucket]`), `parameters` (rows `{name, key, unit,
//! sequential, concurrent, truth}`, friction in kN units as Table 5.2), `unidentified`,
//! `params_file`, `dig` (null or `{sim_seconds, samples, min_speed_m_s, along_motion,
//! across_motion, load_cell_along, load_cell_across, estimate_vs_load_cell_along,
//! estimate_vs_load_cell_across}`, each `{rms_error_n, rms_reference_n, relative_error,
//! correlation}`), `plot`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use henre_force::{IdentPlanConfig, SegmentConfig};
use henre_machine::Machine;
use henre_plot::{Panel, Series, panels_png};
use henre_sim_plant::{Fidelity, PlantConfig};
use henre_study::identify::{self, WindowSource};

#[derive(clap::Args)]
pub struct IdentifyArgs {
    #[command(subcommand)]
    pub what: IdentifyWhat,
}

#[derive(clap::Subcommand)]
pub enum IdentifyWhat {
    /// Gravity + friction of Eq. 5.3 from identification runs on a simulated plant (Ch. 5).
    Friction(FrictionArgs),
}

#[derive(clap::Args)]
pub struct FrictionArgs {
    /// Plant fidelity: `reduced` or `hifi`.
    #[arg(long, default_value = "hifi")]
    pub plant: String,
    /// Seed of the plant's sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Plant effect overrides (`henre sim effects` syntax), e.g.
    /// `friction=coulomb_n:0;stribeck_n:0` to leave only the Eq. 5.3 friction in the plant.
    #[arg(long, value_name = "SPEC")]
    pub effects: Option<String>,
    /// Constant-speed windows: `segmented` (found in the log: where the joint really moves at a
    /// steady speed) or `plan` (the plan's windows, which include the lag of the closed loop).
    #[arg(long, default_value = "segmented")]
    pub windows: String,
    /// Sweep speeds (m/s, comma list; default 0.02,0.045,0.08).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub speeds: Option<Vec<f64>>,
    /// Poses of the still joints as fractions of their range (comma list; default 0.2,0.5,0.8).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    pub poses: Option<Vec<f64>>,
    /// Seconds of digging for the F̂_e comparison (0 = skip).
    #[arg(long = "dig-s", default_value_t = 60.0)]
    pub dig_s: f64,
    /// Output directory (default out/identify/friction-<plant>-s<seed>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Identify from this recorded CSV run log (docs/runlog.md; time, θ1, y2–y4 and the
    /// cap/rod pressures are needed) instead of running the plan; windows are segmented.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Write the identification run's channels as a CSV run log here.
    #[arg(long = "save-log", value_name = "FILE")]
    pub save_log: Option<PathBuf>,
    /// Also write the concurrent parameters here.
    #[arg(long = "params-out", value_name = "FILE")]
    pub params_out: Option<PathBuf>,
    #[arg(long = "no-plot")]
    pub no_plot: bool,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: IdentifyArgs) -> anyhow::Result<()> {
    match args.what {
        IdentifyWhat::Friction(a) => friction(a),
    }
}

fn friction(a: FrictionArgs) -> anyhow::Result<()> {
    let Some(fidelity) = Fidelity::from_name(&a.plant) else {
        bail!("--plant `{}`: expected `reduced` or `hifi`", a.plant)
    };
    let windows = match a.windows.as_str() {
        "plan" => WindowSource::Plan,
        "segmented" => WindowSource::Segmented,
        w => bail!("--windows `{w}`: expected `plan` or `segmented`"),
    };
    if !(a.dig_s.is_finite() && (0.0..=3600.0).contains(&a.dig_s)) {
        bail!("--dig-s {}: expected a number of seconds in [0, 3600]", a.dig_s);
    }
    let mut plan = IdentPlanConfig::default();
    if let Some(s) = a.speeds {
        plan.speeds_m_s = s;
    }
    if let Some(p) = a.poses {
        plan.pose_fractions = p;
    }
    plan.validate().context("identification plan")?;
    let machine = Machine::jd47();
    let mut plant = PlantConfig::with_fidelity(fidelity);
    if let Some(spec) = &a.effects {
        let mut e = plant.effects().context("plant effects")?;
        e.apply_spec(spec).with_context(|| format!("--effects `{spec}`"))?;
        plant.set_effects(&e);
    }
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("out/identify/friction-{}-s{}", a.plant, a.seed)));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let (tables, sim_seconds, wall_seconds, source) = match &a.log {
        Some(path) => {
            let start = std::time::Instant::now();
            let log = henre_runlog::csv::read_log(path).with_context(|| format!("reading {}", path.display()))?;
            let ticks = identify::ticks_from_log(&log)?;
            let seg = SegmentConfig::default();
            let w = henre_force::segment_windows(&ticks, &seg);
            if w.is_empty() {
                bail!("{}: no constant-speed windows of a single arm joint found", path.display());
            }
            let t = identify::fit_ticks(&machine, &ticks, &w, WindowSource::Segmented, None, &seg)?;
            let span = ticks.last().map_or(0.0, |l| l.time_s) - ticks.first().map_or(0.0, |f| f.time_s);
            (t, span, start.elapsed().as_secs_f64(), format!("log {}", path.display()))
        }
        None => {
            let run = identify::run_plan(&machine, &plant, &plan, a.seed)?;
            if let Some(p) = &a.save_log {
                identify::write_ticks_log(p, &run.ticks)?;
            }
            let t = identify::fit(&machine, &run, windows, &SegmentConfig::default())?;
            (t, run.sim_seconds, run.wall_seconds, format!("the {} plant", a.plant))
        }
    };
    let params_file = out.join("force_params.toml");
    let text = tables.concurrent.to_toml_string()?;
    std::fs::write(&params_file, &text).with_context(|| format!("writing {}", params_file.display()))?;
    if let Some(p) = &a.params_out {
        std::fs::write(p, &text).with_context(|| format!("writing {}", p.display()))?;
    }
    let dig = if a.dig_s > 0.0 {
        Some(identify::compare_while_digging(&machine, &plant, &tables.concurrent, a.seed, a.dig_s, 0.05)?)
    } else {
        None
    };
    let mut plot = None;
    if let (Some(d), false) = (&dig, a.no_plot) {
        let p = out.join("estimate.png");
        let s = &d.series;
        let kn = |v: &[f64]| v.iter().map(|x| x * 1e-3).collect::<Vec<_>>();
        let (ea, ta, ec, tc) = (kn(&s.est_along), kn(&s.true_along), kn(&s.est_across), kn(&s.true_across));
        let (er, tr, lr) = (kn(&s.estimate[0]), kn(&s.truth[0]), kn(&s.load_cell[0]));
        let (ez, tz, lz) = (kn(&s.estimate[1]), kn(&s.truth[1]), kn(&s.load_cell[1]));
        let panels = [
            Panel::new(
                "along the motion",
                "kN",
                vec![Series::line("F̂_e (pressures)", &s.t, &ea), Series::dashed("true", &s.t, &ta)],
            ),
            Panel::new(
                "across the motion",
                "kN",
                vec![Series::line("F̂_e (pressures)", &s.t, &ec), Series::dashed("true", &s.t, &tc)],
            ),
            Panel::new(
                "F_r",
                "kN",
                vec![
                    Series::line("F̂_e", &s.t, &er),
                    Series::dashed("true", &s.t, &tr),
                    Series::points("load cell", &s.t, &lr),
                ],
            ),
            Panel::new(
                "F_z",
                "kN",
                vec![
                    Series::line("F̂_e", &s.t, &ez),
                    Series::dashed("true", &s.t, &tz),
                    Series::points("load cell", &s.t, &lz),
                ],
            ),
        ];
        panels_png(&p, "bucket force while digging (soil contact, tip moving)", "time (s)", &panels, 1100, 240)?;
        plot = Some(p);
    }

    if a.json {
        let v = serde_json::json!({
            "plant": a.plant,
            "seed": a.seed,
            "effects": a.effects,
            "source": source,
            "sim_seconds": sim_seconds,
            "wall_seconds": wall_seconds,
            "windows": tables.windows,
            "window_count": tables.window_count,
            "samples": tables.samples,
            "mse_sequential_n2": tables.mse_sequential_n2,
            "mse_concurrent_n2": tables.mse_concurrent_n2,
            "mse_truth_n2": tables.mse_truth_n2,
            "parameters": tables.parameters,
            "unidentified": tables.unidentified,
            "params_file": params_file,
            "dig": dig,
            "plot": plot,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "identification on {source}, seed {}: {:.0} s of data in {:.1} s, {} windows ({:?}), samples boom/stick/bucket {:?}",
        a.seed, sim_seconds, wall_seconds, tables.window_count, tables.windows, tables.samples
    );
    println!("\nTable 5.1 — MSE of F̂_hydr (N²)");
    println!("{:<8} {:>14} {:>14} {:>14}", "DOF", "sequential", "concurrent", "true params");
    for (i, n) in identify::joint_names().iter().enumerate() {
        let t = tables.mse_truth_n2.map_or("—".to_string(), |t| format!("{:.4e}", t[i]));
        println!("{:<8} {:>14.4e} {:>14.4e} {:>14}", n, tables.mse_sequential_n2[i], tables.mse_concurrent_n2[i], t);
    }
    println!("\nTable 5.2 — parameters");
    println!("{:<30} {:<10} {:>12} {:>12} {:>12}", "parameter", "unit", "sequential", "concurrent", "true");
    for r in &tables.parameters {
        let t = r.truth.map_or("—".to_string(), |t| format!("{t:.4}"));
        println!("{:<30} {:<10} {:>12.4} {:>12.4} {:>12}", r.name, r.unit, r.sequential, r.concurrent, t);
    }
    if !tables.unidentified.is_empty() {
        println!("unidentified: {}", tables.unidentified.join(", "));
    }
    println!("\nparameters (concurrent) written to {}", params_file.display());
    if let Some(d) = &dig {
        println!(
            "\nF̂_e while digging ({:.0} s, {} ticks in soil with |v_tip| ≥ {} m/s; {} ticks with a saturated load cell left out):",
            d.sim_seconds, d.samples, d.min_speed_m_s, d.load_cell_saturated
        );
        let row = |n: &str, x: &identify::AxisAgreement| {
            println!(
                "  {:<34} rms err {:>7.0} N  rms ref {:>7.0} N  rel {:>5.2}  corr {:>5.2}",
                n, x.rms_error_n, x.rms_reference_n, x.relative_error, x.correlation
            )
        };
        row("estimate vs truth, along motion", &d.along_motion);
        row("estimate vs truth, across motion", &d.across_motion);
        row("load cell vs truth, along", &d.load_cell_along);
        row("load cell vs truth, across", &d.load_cell_across);
        row("estimate vs load cell, along", &d.estimate_vs_load_cell_along);
        row("estimate vs load cell, across", &d.estimate_vs_load_cell_across);
    }
    if let Some(p) = plot {
        println!("plot: {}", p.display());
    }
    Ok(())
}
