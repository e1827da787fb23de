//! `henre bench`: benchmarks. `henre bench pipeline [--seconds N] [--json]` measures the 1 kHz
//! chain latency (sensor frame published → valve command at valve-io, through the planner and
//! supervisor processes) while the plant runs, with the same-run baselines (a raw iceoryx2 hop,
//! the chain over UDP loopback). See `henre_launcher::bench` for the method.

use std::path::PathBuf;

use anyhow::Context;
use henre_launcher::bench::{DEFAULT_PLANT_EXE, PipelineOptions, PlannerStage, run_pipeline};
use henre_runtime::StopFlag;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: BenchCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// Chain latency percentiles over ≥ 60 000 cycles (default 65 s) plus the baselines.
    Pipeline {
        /// Measured seconds of the pipeline (1000 cycles each).
        #[arg(long, default_value_t = 65.0)]
        seconds: f64,
        /// Measured seconds of each baseline.
        #[arg(long, default_value_t = 10.0)]
        baseline_seconds: f64,
        /// Plant executable.
        #[arg(long, default_value = DEFAULT_PLANT_EXE)]
        plant_exe: String,
        #[arg(long, value_parser = ["reduced", "hifi"], default_value = "hifi")]
        plant: String,
        #[arg(long, default_value = "out/bench-pipeline")]
        run_dir: PathBuf,
        /// The planner hop: the real planner (fed by the scripted dig cycle) or the pass-through
        /// stand-in (IPC cost only).
        #[arg(long, value_parser = ["planner", "pass-through"], default_value = "planner")]
        planner: String,
        /// SCHED_FIFO priority (1–99) of the services and the baseline threads, as the cab's
        /// systemd units set it; 0 (default): the bench deployment's normal scheduling.
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=99))]
        priority: u32,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Pipeline { seconds, baseline_seconds, plant_exe, plant, run_dir, planner, priority, json } => {
            if !(seconds.is_finite() && seconds > 0.0 && baseline_seconds.is_finite() && baseline_seconds > 0.0) {
                anyhow::bail!("--seconds and --baseline-seconds must be positive");
            }
            let stop = StopFlag::new();
            stop.install_signal_handlers().context("installing the Ctrl-C handler")?;
            let planner_stage = if planner == "pass-through" { PlannerStage::PassThrough } else { PlannerStage::Planner };
            let opts =
                PipelineOptions { seconds, baseline_seconds, plant_exe, fidelity: plant, run_dir, planner_stage, priority };
            let r = run_pipeline(&opts, &stop, |m| eprintln!("henre bench pipeline: {m}"))?;
            let p = &r.pipeline;
            if json {
                let by: serde_json::Map<String, serde_json::Value> =
                    r.missed_by_service.iter().map(|(n, m)| (n.clone(), serde_json::json!(m))).collect();
                println!(
                    "{}",
                    serde_json::json!({
                        "p50_us": p.p50_us, "p99_us": p.p99_us, "p999_us": p.p999_us, "max_us": p.max_us,
                        "mean_us": p.mean_us, "cycles": p.count, "late_cycles": r.late_cycles, "missed_cycles": r.missed_cycles,
                        "missed_cycles_by_service": by, "seconds": r.seconds,
                        "baseline_iceoryx2_hop_p50_us": r.iceoryx2_hop.p50_us,
                        "baseline_iceoryx2_hop_p99_us": r.iceoryx2_hop.p99_us,
                        "baseline_iceoryx2_hop_p999_us": r.iceoryx2_hop.p999_us,
                        "baseline_iceoryx2_hop_max_us": r.iceoryx2_hop.max_us,
                        "baseline_udp_chain_p50_us": r.udp_chain.p50_us,
                        "baseline_udp_chain_p99_us": r.udp_chain.p99_us,
                        "baseline_udp_chain_p999_us": r.udp_chain.p999_us,
                        "baseline_udp_chain_max_us": r.udp_chain.max_us,
                        "ratio_p99_to_udp_chain": p.p99_us / r.udp_chain.p99_us.max(1e-9),
                        "ratio_p99_to_iceoryx2_hop": p.p99_us / r.iceoryx2_hop.p99_us.max(1e-9),
                        "plant": r.plant, "planner_stage": r.planner_stage,
                        "baseline_iceoryx2_hop_spin_p50_us": r.iceoryx2_hop_spin.p50_us,
                        "baseline_iceoryx2_hop_spin_p99_us": r.iceoryx2_hop_spin.p99_us,
                        "baseline_iceoryx2_hop_spin_p999_us": r.iceoryx2_hop_spin.p999_us,
                        "baseline_iceoryx2_hop_spin_max_us": r.iceoryx2_hop_spin.max_us,
                        "ratio_p50_to_iceoryx2_hop": p.p50_us / r.iceoryx2_hop.p50_us.max(1e-9),
                        "priority": r.priority,
                        "load_average_start": r.load_average_start, "load_average_end": r.load_average_end,
                    })
                );
            } else {
                println!("pipeline (sensor frame → valve command, 3 hops + planner + supervisor), {} cycles in {:.1} s", p.count, r.seconds);
                println!("  p50 {:>8.1} µs   p99 {:>8.1} µs   p99.9 {:>8.1} µs   max {:>9.1} µs", p.p50_us, p.p99_us, p.p999_us, p.max_us);
                println!("  late cycles (command not at valve-io within its wait) {}", r.late_cycles);
                println!("  missed cycles {} ({:?})", r.missed_cycles, r.missed_by_service);
                let h = &r.iceoryx2_hop;
                println!("baseline iceoryx2 hop:  p50 {:>6.1}  p99 {:>6.1}  p99.9 {:>6.1}  max {:>8.1} µs ({} samples)", h.p50_us, h.p99_us, h.p999_us, h.max_us, h.count);
                let u = &r.udp_chain;
                println!("baseline UDP chain:     p50 {:>6.1}  p99 {:>6.1}  p99.9 {:>6.1}  max {:>8.1} µs ({} samples)", u.p50_us, u.p99_us, u.p999_us, u.max_us, u.count);
                let hs = &r.iceoryx2_hop_spin;
                println!("baseline iceoryx2 hop, sleep + spin: p50 {:>6.1}  p99 {:>6.1}  p99.9 {:>6.1}  max {:>8.1} µs", hs.p50_us, hs.p99_us, hs.p999_us, hs.max_us);
                println!("pipeline p99 / UDP chain p99 = {:.2}", p.p99_us / u.p99_us.max(1e-9));
                println!("priority {} (0: normal scheduling); load average {:?} → {:?}", r.priority, r.load_average_start, r.load_average_end);
                println!("plant: {}; planner: {}", r.plant, r.planner_stage);
            }
        }
    }
    Ok(())
}
