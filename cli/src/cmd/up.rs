//! `henre up`: the bench launcher. Starts the services of a deployment (default: the embedded
//! `deploy/bench.toml`) and the sim-plant, supervises them (a crashed one is restarted with
//! back-off, the others never), prints live status, and stops everything cleanly on Ctrl-C
//! (SIGTERM, SIGKILL after a timeout). Contract: `henre up --plant hifi [--lockstep]
//! [--scenario …]` runs until stopped (in lockstep with `--ticks N`: until the plant has run N
//! ticks).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use henre_launcher::Event;
use henre_launcher::system::{Outcome, RunOptions, System, bench_deployment};
use henre_runtime::toml::Value;
use henre_runtime::{ClockMode, DeploymentFile, StopFlag, service_from_name};
use henre_runtime::shared_types::ServiceId;

#[derive(clap::Args, Debug, Clone)]
pub struct UpArgs {
    /// Plant fidelity.
    #[arg(long, value_parser = ["reduced", "hifi"], default_value = "hifi")]
    pub plant: String,
    /// Lockstep: the plant's tick drives every service, as fast as the CPU allows.
    #[arg(long)]
    pub lockstep: bool,
    /// Plant scenario ("free", "soil").
    #[arg(long)]
    pub scenario: Option<String>,
    /// Seed of the plant's random effects.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Stop after the plant has run this many ticks (1 ms each).
    #[arg(long)]
    pub ticks: Option<u64>,
    /// Stop after this many seconds of wall time.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Deployment file (default: the embedded deploy/bench.toml).
    #[arg(long)]
    pub deployment: Option<PathBuf>,
    /// iceoryx2 prefix (default: the deployment's).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Only these services (comma-separated names, e.g. watchdog,sim-plant,valve-io).
    #[arg(long, value_delimiter = ',')]
    pub services: Option<Vec<String>>,
    /// Scripted path the haptic process plays (its `--device scripted --path …`): elbow, arc, dig.
    #[arg(long, value_parser = ["elbow", "arc", "dig"], default_value = "elbow")]
    pub path: String,
    /// An extra argument for one service: SERVICE=ARG (repeatable, in order), e.g.
    /// `--arg haptic=--controller --arg haptic=off`.
    #[arg(long = "arg", value_name = "SERVICE=ARG", allow_hyphen_values = true)]
    pub args: Vec<String>,
    /// Use another executable for a service: SERVICE=PROGRAM (a path, or a name looked up like
    /// the henre-* executables), e.g. sim-plant=henre-test-plant.
    #[arg(long = "program", value_name = "SERVICE=PROGRAM")]
    pub programs: Vec<String>,
    /// Recording (MCAP) path; default <run-dir>/run.mcap when the recorder is deployed.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Do not start the recorder.
    #[arg(long)]
    pub no_record: bool,
    /// Directory for the effective deployment, the process logs and the recording.
    #[arg(long, default_value = "out/up")]
    pub run_dir: PathBuf,
    /// Seconds between status prints (0: none).
    #[arg(long, default_value_t = 2.0)]
    pub status_every: f64,
    /// Process output to the terminal instead of <run-dir>/<service>.log.
    #[arg(long)]
    pub foreground_logs: bool,
}

/// The deployment and run options an `up`-style invocation describes.
pub fn prepare(args: &UpArgs) -> anyhow::Result<(DeploymentFile, RunOptions)> {
    let mut file = match &args.deployment {
        Some(p) => DeploymentFile::load(p)?,
        None => bench_deployment()?,
    };
    if let Some(p) = &args.prefix {
        file.deployment.prefix = p.clone();
    }
    if args.lockstep {
        file.deployment.clock = ClockMode::Lockstep;
    }
    if let Some(list) = &args.services {
        for s in list {
            if service_from_name(s).is_none() {
                bail!("--services: unknown service {s:?}");
            }
        }
        file.deployment.services = list.clone();
    }
    if args.no_record {
        file.deployment.services.retain(|s| s != "recorder");
    }
    file.set_field(ServiceId::SimPlant, "fidelity", Value::String(args.plant.clone()));
    if let Some(s) = &args.scenario {
        file.set_field(ServiceId::SimPlant, "scenario", Value::String(s.clone()));
    }
    if let Some(seed) = args.seed {
        file.set_field(ServiceId::SimPlant, "seed", Value::Integer(i64::try_from(seed).context("--seed too large")?));
    }
    if let Some(t) = args.ticks {
        file.set_field(ServiceId::SimPlant, "ticks", Value::Integer(i64::try_from(t).context("--ticks too large")?));
    }
    // re-validate the edited file (prefix, services)
    let file = DeploymentFile::parse(&file.to_toml()?, file.origin(), file.dir())?;
    let mut programs = Vec::new();
    for p in &args.programs {
        let (svc, prog) = p.split_once('=').with_context(|| format!("--program {p:?}: expected SERVICE=PROGRAM"))?;
        let id = service_from_name(svc).with_context(|| format!("--program: unknown service {svc:?}"))?;
        let path = PathBuf::from(prog);
        let path = if path.components().count() > 1 { path } else { henre_launcher::find_executable(prog)? };
        programs.push((id, path));
    }
    let mut extra_args: Vec<(ServiceId, Vec<String>)> = Vec::new();
    if file.services().contains(&ServiceId::Haptic) {
        extra_args.push((ServiceId::Haptic, ["--device", "scripted", "--path", args.path.as_str()].map(String::from).to_vec()));
    }
    for a in &args.args {
        let (svc, arg) = a.split_once('=').with_context(|| format!("--arg {a:?}: expected SERVICE=ARG"))?;
        let id = service_from_name(svc).with_context(|| format!("--arg: unknown service {svc:?}"))?;
        match extra_args.iter_mut().find(|(s, _)| *s == id) {
            Some((_, v)) => v.push(arg.to_string()),
            None => extra_args.push((id, vec![arg.to_string()])),
        }
    }
    let record = file.services().contains(&ServiceId::Recorder).then(|| args.record.clone().unwrap_or_else(|| args.run_dir.join("run.mcap")));
    let opts = RunOptions {
        run_dir: args.run_dir.clone(),
        record,
        extra_args,
        programs,
        log_to_files: !args.foreground_logs,
        backoff: henre_launcher::Backoff::default(),
    };
    Ok((file, opts))
}

fn print_event(e: &Event) {
    match e {
        Event::Started { name, pid } => eprintln!("started    {name} (pid {pid})"),
        Event::Exited { name, pid, status, restart_in: Some(d) } => {
            eprintln!("crashed    {name} (pid {pid}, {status}); restart in {} ms", d.as_millis())
        }
        Event::Exited { name, pid, status, restart_in: None } => eprintln!("exited     {name} (pid {pid}, {status})"),
        Event::Restarted { name, pid, restarts } => eprintln!("restarted  {name} (pid {pid}, restart #{restarts})"),
        Event::RunComplete { name } => eprintln!("complete   {name} finished its ticks"),
        Event::Failed { name, reason } => eprintln!("FAILED     {name}: {reason}"),
    }
}

pub fn run(args: UpArgs) -> anyhow::Result<()> {
    henre_runtime::init_tracing();
    let (file, opts) = prepare(&args)?;
    let stop = StopFlag::new();
    stop.install_signal_handlers().context("installing the Ctrl-C handler")?;
    let services: Vec<&str> = file.services().iter().map(|s| s.name()).collect();
    eprintln!(
        "henre up: deployment {} ({:?}, prefix {}), services {services:?}, run dir {}",
        file.deployment.name,
        file.deployment.clock,
        file.deployment.prefix,
        opts.run_dir.display()
    );
    let lockstep = file.deployment.clock == ClockMode::Lockstep;
    let (mut system, events) = System::start(file, opts)?;
    events.iter().for_each(print_event);
    let every = (args.status_every > 0.0).then(|| Duration::from_secs_f64(args.status_every));
    let limit = args.seconds.map(Duration::from_secs_f64);
    let outcome = system.supervise(&stop, limit, every, print_event, |s| eprint!("{s}"));
    if outcome == Outcome::RunComplete && lockstep
        && let Some(t) = args.ticks
        && !system.wait_final_tick(t, Duration::from_secs(5))
    {
        eprintln!("warning: not every service reported the last tick before the stop");
    }
    eprintln!("stopping ({outcome:?})…");
    eprint!("{}", system.status());
    for (name, status) in system.stop(Duration::from_secs(2)) {
        eprintln!("stopped    {name}: {status}");
    }
    if let Some(r) = &system.opts.record {
        eprintln!("recording: {}", r.display());
    }
    eprintln!("logs: {}", system.run_dir().display());
    Ok(())
}
