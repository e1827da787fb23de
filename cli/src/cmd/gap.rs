//! `henre gap …` — sim-to-real gap diagnosis (issue 8, DESIGN §4, docs/gap.md):
//!
//! - `henre gap diagnose --real LOG [--holdout LOG] [--sim reduced|hifi] [--sim-effects SPEC]
//!   [--candidates a,b,…] [--channels KINDS] [--window S] [--time-offset auto|S] [--max-effects N]
//!   [--out DIR] [--json]` — LOG is a
//!   CSV run log (docs/runlog.md) or an MCAP recording. `--json` prints exactly one object
//!   (stable contract, scripts depend on it): `location` {`channel`, `regime`, `share`, plus
//!   `support` and `alternatives` [{`channel`, `regime`, `share`, `support`}]: a near-tied
//!   runner-up, at most one},
//!   `effects` [{`name`, `params`, `heldout_shrink`}], `verdict` (`explained`|`unexplained`),
//!   `heldout_nrmse_before`, `heldout_nrmse_after`, plus `details` (everything else). `--out`
//!   writes `report.md`, `diagnosis.json` and the plots.
//! - `henre gap synth (--effects NAME[=k:v;…],… | --random) [--seed S] [--base reduced|hifi]
//!   [--train SCENARIO] [--holdout SCENARIO] [--no-noise] --out DIR [--json]` — closed-loop
//!   "real" logs `real.csv`, `holdout.csv` and the truth in `truth.json`.
//! - `henre gap evaluate --cases N --seed S [--json]` — blind evaluation; `--json`: `cases`,
//!   `single_effect_accuracy`, `pair_accuracy`, `location_accuracy`, `median_heldout_shrink`,
//!   `null_correct_rate`, `wall_seconds`, `location_top_accuracy`, `location_tie_rate`,
//!   `confusion`, `results`, ….

use std::path::PathBuf;

use anyhow::{Context, bail};
use henre_gap::diagnose::{DiagnoseOptions, OffsetMode, final_effects};
use henre_gap::{Data, diagnose, load};
use henre_machine::Machine;
use henre_sim_plant::{EffectId, Effects, Fidelity, PlantConfig};

#[derive(clap::Args)]
pub struct GapArgs {
    #[command(subcommand)]
    pub command: GapCommand,
}

#[derive(clap::Subcommand)]
pub enum GapCommand {
    /// Diagnose a log against a simulator: where, which effect, how far it shrinks.
    Diagnose(DiagnoseArgs),
    /// Write synthetic "real" logs with withheld effects (truth in a separate file).
    Synth(SynthArgs),
    /// Blind evaluation over random cases.
    Evaluate(EvaluateArgs),
}

#[derive(clap::Args)]
pub struct DiagnoseArgs {
    /// The "real" log (CSV run log or .mcap).
    #[arg(long, value_name = "LOG")]
    pub real: PathBuf,
    /// A second log held out from the fit (default: the last 40 % of --real).
    #[arg(long, value_name = "LOG")]
    pub holdout: Option<PathBuf>,
    /// Simulator: `reduced` (default) or `hifi`.
    #[arg(long, default_value = "reduced")]
    pub sim: String,
    /// Effects of the simulator on top of --sim (`henre sim effects` text form).
    #[arg(long, value_name = "SPEC")]
    pub sim_effects: Option<String>,
    /// Candidate effects (comma separated; default: the whole library but sensor_noise).
    #[arg(long, value_name = "LIST")]
    pub candidates: Option<String>,
    /// Multiple-shooting window (s).
    #[arg(long, default_value_t = 0.5)]
    pub window: f64,
    /// Command → measurement offset: `auto` or seconds.
    #[arg(long, default_value = "auto")]
    pub time_offset: String,
    /// Compare only these channel kinds (comma separated: position, velocity, pressure, flow, spool).
    #[arg(long, value_name = "KINDS")]
    pub channels: Option<String>,
    /// Most effects to add.
    #[arg(long, default_value_t = 3)]
    pub max_effects: usize,
    /// Machine file (default: the JD 47).
    #[arg(long)]
    pub machine: Option<PathBuf>,
    /// Write report.md, diagnosis.json and plots here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct SynthArgs {
    /// Effects to withhold (text form, e.g. `friction=coulomb_n:2000,deadband`).
    #[arg(long, value_name = "SPEC", conflicts_with = "random")]
    pub effects: Option<String>,
    /// Draw one or two random effects with random parameters from the evaluation pool.
    #[arg(long)]
    pub random: bool,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Base of the "real" plant: `reduced` (default) or `hifi` (every effect at its default).
    #[arg(long, default_value = "reduced")]
    pub base: String,
    /// Training scenario (excite-a, excite-b, arc, elbow).
    #[arg(long, default_value = "excite-a")]
    pub train: String,
    /// Held-out scenario.
    #[arg(long, default_value = "excite-b")]
    pub holdout: String,
    /// No sensor noise.
    #[arg(long)]
    pub no_noise: bool,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct EvaluateArgs {
    #[arg(long, default_value_t = 20)]
    pub cases: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Index of the first case (to re-run one case of a seed: `--first K --cases 1`).
    #[arg(long, default_value_t = 0)]
    pub first: usize,
    /// Scratch directory for the synthetic logs (default: the system temp dir).
    #[arg(long)]
    pub scratch: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

fn machine(path: &Option<PathBuf>) -> anyhow::Result<Machine> {
    Ok(match path {
        Some(p) => Machine::from_file(p).with_context(|| format!("machine file {}", p.display()))?,
        None => Machine::jd47(),
    })
}

fn options(a: &DiagnoseArgs) -> anyhow::Result<DiagnoseOptions> {
    let fidelity = Fidelity::from_name(&a.sim).with_context(|| format!("--sim `{}`: use reduced or hifi", a.sim))?;
    let mut effects = fidelity.base_effects();
    if let Some(s) = &a.sim_effects {
        effects.apply_spec(s).with_context(|| format!("--sim-effects `{s}`"))?;
    }
    let mut o = DiagnoseOptions { sim: PlantConfig::with_fidelity(fidelity), sim_effects: effects, ..Default::default() };
    o.sim.set_effects(&effects);
    if let Some(list) = &a.candidates {
        o.candidates = list
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|n| EffectId::from_name(n).with_context(|| format!("--candidates: unknown effect `{n}`")))
            .collect::<anyhow::Result<_>>()?;
    }
    o.window_s = a.window;
    o.max_effects = a.max_effects;
    o.offset = match a.time_offset.as_str() {
        "auto" => OffsetMode::Auto,
        s => OffsetMode::Fixed(s.parse().with_context(|| format!("--time-offset `{s}`: `auto` or seconds"))?),
    };
    o.validate()?;
    Ok(o)
}

fn run_diagnose(a: DiagnoseArgs) -> anyhow::Result<()> {
    let m = machine(&a.machine)?;
    let opts = options(&a)?;
    let mut real = load(&a.real, &m)?;
    let mut hold = a.holdout.as_ref().map(|p| load(p, &m)).transpose()?;
    if let Some(list) = &a.channels {
        use henre_gap::data::ChannelKind;
        let kinds: Vec<ChannelKind> = list
            .split(',')
            .map(str::trim)
            .map(|k| match k {
                "position" => Ok(ChannelKind::Position),
                "velocity" => Ok(ChannelKind::Velocity),
                "pressure" => Ok(ChannelKind::Pressure),
                "flow" => Ok(ChannelKind::Flow),
                "spool" => Ok(ChannelKind::Spool),
                other => bail!("--channels: unknown kind `{other}` (position, velocity, pressure, flow, spool)"),
            })
            .collect::<anyhow::Result<_>>()?;
        real.restrict(&kinds);
        if let Some(h) = hold.as_mut() {
            h.restrict(&kinds);
        }
    }
    let rn = a.real.display().to_string();
    let hn = a.holdout.as_ref().map(|p| p.display().to_string());
    let data = Data::new(real, hold, opts.train_fraction, &rn, hn.as_deref());
    let (d, maps) = diagnose(&data, &m, &opts)?;
    if let Some(dir) = &a.out {
        let closed = henre_gap::closed::closed_view(&data.hold, &opts, &final_effects(&opts, &d), &m)?;
        let files = henre_gap::report::write(dir, &d, &maps, &data, &opts, &m, closed.as_ref())?;
        let jp = dir.join("diagnosis.json");
        std::fs::write(&jp, serde_json::to_string_pretty(&d)?).with_context(|| jp.display().to_string())?;
        if !a.json {
            for f in files {
                println!("wrote {}", f.display());
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&d)?);
    } else {
        println!("{}", d.location.statement);
        println!(
            "verdict: {:?}; held-out NRMSE {:.4} → {:.4}",
            d.verdict, d.heldout_nrmse_before, d.heldout_nrmse_after
        );
        for e in &d.effects {
            println!("  + {:<26} share of the gap {:5.1} %  {:?}", e.name, 100.0 * e.heldout_shrink, e.params);
        }
        for n in &d.details.notes {
            println!("note: {n}");
        }
    }
    Ok(())
}

fn run_synth(a: SynthArgs) -> anyhow::Result<()> {
    let m = Machine::jd47();
    let base = Fidelity::from_name(&a.base).with_context(|| format!("--base `{}`: use reduced or hifi", a.base))?;
    let mut e: Effects = base.base_effects();
    e.enable(EffectId::SensorNoise, false);
    if let Some(s) = &a.effects {
        e.apply_spec(s).with_context(|| format!("--effects `{s}`"))?;
    } else if a.random {
        henre_gap::synth::draw_random(&mut e, a.seed);
    } else if base == Fidelity::Reduced {
        bail!("give --effects SPEC or --random (or --base hifi)");
    }
    let noise = !a.no_noise;
    let out = henre_gap::synth::synth(&e, noise, &m, a.seed, (&a.train, &a.holdout), &a.out)?;
    if a.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!("wrote {}, {} and {} (the truth; the diagnosis never reads it)", out.real.display(), out.holdout.display(), out.truth.display());
    }
    Ok(())
}

fn run_evaluate(a: EvaluateArgs) -> anyhow::Result<()> {
    if a.cases == 0 || a.cases > 10_000 {
        bail!("--cases {}: must be in 1..=10000", a.cases);
    }
    let m = Machine::jd47();
    let scratch = a.scratch.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("henre-gap-eval-{}", std::process::id())));
    let opts = DiagnoseOptions::default();
    let quiet = a.json;
    let ev = henre_gap::evaluate::evaluate_range(a.first, a.cases, a.seed, &m, &opts, &scratch, &mut |r| {
        if !quiet {
            eprintln!(
                "case {:3} {:?} truth [{}] found [{}] {:?} {} loc {}/{}{} {} shrink {:.0} % ({:.1} s)",
                r.index,
                r.kind,
                r.truth.join(","),
                r.found.join(","),
                r.verdict,
                if r.effect_correct { "ok" } else { "WRONG" },
                r.location.0,
                r.location.1,
                r.location_alternative.as_ref().map_or(String::new(), |a| format!(" (or {}/{})", a.0, a.1)),
                if r.location_correct { "ok" } else { "off" },
                100.0 * r.heldout_shrink,
                r.wall_seconds
            );
        }
    })?;
    let _ = std::fs::remove_dir_all(&scratch);
    if a.json {
        println!("{}", serde_json::to_string(&ev)?);
    } else {
        println!(
            "cases {}  single {:.0} % ({})  pairs {:.0} % ({})  null {:.0} % ({})  location {:.0} % (named cell alone {:.0} %, near-ties {:.0} %)  median shrink {:.0} %  {:.0} s",
            ev.cases,
            100.0 * ev.single_effect_accuracy,
            ev.single_cases,
            100.0 * ev.pair_accuracy,
            ev.pair_cases,
            100.0 * ev.null_correct_rate,
            ev.null_cases,
            100.0 * ev.location_accuracy,
            100.0 * ev.location_top_accuracy,
            100.0 * ev.location_tie_rate,
            100.0 * ev.median_heldout_shrink,
            ev.wall_seconds
        );
        println!("confusion (truth → first effect named):");
        for (t, row) in &ev.confusion {
            println!("  {t:<24} {row:?}");
        }
    }
    Ok(())
}

pub fn run(args: GapArgs) -> anyhow::Result<()> {
    match args.command {
        GapCommand::Diagnose(a) => run_diagnose(a),
        GapCommand::Synth(a) => run_synth(a),
        GapCommand::Evaluate(a) => run_evaluate(a),
    }
}
