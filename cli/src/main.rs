//! `henre`: the one command-line entry point (kinematics, simulation, analysis, calibration,
//! bench launcher, demo, benchmarks, studies, gap diagnosis, logs). Each subcommand is a thin
//! module in `cmd/` over the library crates.

mod cmd;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "henre", version, about = "HEnRE-rs: coordinated haptic control of a hydraulic backhoe")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Kinematics: forward/inverse, cylinder maps, workspace picture.
    Kin(cmd::kin::KinArgs),
    /// Batch simulation of the plant (open loop) and closed-loop scenarios.
    Sim(cmd::sim::SimArgs),
    /// Control-loop analysis (margins, Bode plot).
    Analyze(cmd::analyze::AnalyzeArgs),
    /// Calibration runs (relief-valve map).
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Identification runs (friction and gravity for the bucket force estimate).
    Identify(cmd::identify::IdentifyArgs),
    /// Bench launcher: start the services and the sim-plant, supervise, stop on Ctrl-C.
    Up(cmd::up::UpArgs),
    /// The main job: the whole multi-process system on the embedded defaults, with a summary.
    Demo(cmd::demo::DemoArgs),
    /// Benchmarks (pipeline latency, ...).
    Bench(cmd::bench::BenchArgs),
    /// The digging study: a simulated operator digs a trench with a buried object, through the
    /// multi-process system in lockstep (`--in-process`: in this process; `--study`: always in process).
    Dig(cmd::dig::DigArgs),
    /// Sim-to-real gap diagnosis.
    Gap(cmd::gap::GapArgs),
    /// Run logs: export MCAP to CSV.
    Log(cmd::log::LogArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kin(a) => cmd::kin::run(a),
        Command::Sim(a) => cmd::sim::run(a),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Identify(a) => cmd::identify::run(a),
        Command::Up(a) => cmd::up::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Dig(a) => cmd::dig::run(a),
        Command::Gap(a) => cmd::gap::run(a),
        Command::Log(a) => cmd::log::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
