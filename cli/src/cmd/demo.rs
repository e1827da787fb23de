//! `henre demo`: the README's main job. Runs the whole multi-process system on the embedded
//! defaults (`deploy/bench.toml`: watchdog, sim-plant hifi, valve-io, supervisor, planner,
//! haptic, recorder) twice — the scripted operator playing the **Elbow** in free space, then one
//! **dig cycle** in the soil — and prints, per phase, what the recording shows: tracking error
//! of the wrist, supply-pressure range, γ, deadline misses, IPC latency percentiles and safety
//! events, with where the log (MCAP + CSV) and the plots are.
//!
//! Real time by default (`--lockstep`: driven by the plant's clock, deterministic, as fast as the
//! CPU allows). The scripted operator follows the bucket (`--pace follow`: the path slows while
//! the machine lags). Each phase ends when the plant has run its ticks (start-up allowance + the
//! haptic path's lead-in and path times [`PACED_ALLOWANCE`] + a tail), so both clock modes end
//! the same way.
//!
//! How the figures are made (all from the recording, tick by tick):
//! - tracking: x_h (the haptic command's `task_position`) − x_m (forward kinematics of the
//!   measured cylinder positions at the wrist P03), after the first second, as in
//!   `henre sim closed` (`henre_closed_loop::metrics`, same code);
//! - P_s range, γ: the sensor frames and the supervisor's valve commands (after 1 s);
//! - deadline misses: per service, the heartbeat counters from the first release to the end;
//! - IPC latency (real time): valve-io's histogram of sensor frame published → valve command
//!   computed from it received by valve-io (through planner and supervisor), start-up second
//!   left out;
//! - safety events: watchdog holds entered after the first release (reason and late services),
//!   leaving out the final 50 ms (the plant stops at the end of the phase).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use henre_closed_loop::metrics::{self, Metrics, Sample};
use henre_closed_loop::plots::{self, Figure};
use henre_haptic::paths::{PathName, ScriptedPath};
use henre_launcher::ProcState;
use henre_launcher::bench::Percentiles;
use henre_launcher::system::{Outcome, RunOptions, System, bench_deployment};
use henre_machine::{ControlPoint, Machine};
use henre_runlog::mcap::{Recorded, export_csv, read_file};
use henre_runtime::shared_types::{
    CylinderCommand, HapticCommand, Heartbeat, PlantTruth, SafetyState, SensorFrame, ServiceId, ValveCommand,
    safety_reason,
};
use henre_runtime::stats::Histogram;
use henre_runtime::toml::Value;
use henre_runtime::{ClockMode, ScopedPrefix, StopFlag};

/// Seconds the haptic device rests at the path start (the planner synchronises to it).
const LEAD_IN_S: f64 = 2.0;
/// Start-up allowance before the haptic process's first cycle (plant ticks).
const STARTUP_S: f64 = 1.5;
/// Rest after the path.
const TAIL_S: f64 = 1.0;
/// The scripted operator follows the bucket (`--pace follow`: slower while the machine lags,
/// the flow limiter's γ < 1 or the soil holding it back), so a phase allows the path this many
/// times its own duration: (elbow, dig). Measured (lockstep, seed 1): the Elbow's 12 s take
/// 12.3 s, the dig cycle's 23.5 s take ≈ 35 s (its bucket is held back in the cut).
const PACED_ALLOWANCE: (f64, f64) = (1.3, 1.7);

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Lockstep: driven by the plant's clock, deterministic, as fast as the CPU allows.
    #[arg(long)]
    pub lockstep: bool,
    /// Phases to run, in order: elbow (free space), dig (soil).
    #[arg(long, value_delimiter = ',', default_value = "elbow,dig", value_parser = ["elbow", "dig"])]
    pub phases: Vec<String>,
    /// Plant fidelity.
    #[arg(long, value_parser = ["reduced", "hifi"], default_value = "hifi")]
    pub plant: String,
    /// Seed of the plant's random effects.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Cut every phase to this many plant ticks (1 ms each; tests and quick looks).
    #[arg(long)]
    pub ticks: Option<u64>,
    /// Output directory (one sub-directory per phase).
    #[arg(long, default_value = "out/demo")]
    pub run_dir: PathBuf,
    /// Do not draw the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// What one phase showed.
#[derive(Debug, serde::Serialize)]
struct PhaseReport {
    phase: String,
    scenario: &'static str,
    path: &'static str,
    clock: &'static str,
    plant: String,
    seed: u64,
    ticks: u64,
    wall_s: f64,
    recording: String,
    csv: String,
    plots: Vec<String>,
    /// The closed-loop metrics of the recorded ticks (after 1 s): tracking, P_s, γ, direction.
    metrics: Metrics,
    /// Largest task-space error |x_h − x_m| of the wrist in the r–z plane after 1 s (m).
    max_abs_rz_error_m: f64,
    /// Deadline misses per service from the first release to the end.
    deadline_misses: BTreeMap<String, u64>,
    latency_us: Option<LatencyJson>,
    /// Tick of the first release of the watchdog's hold (start-up), relative to the first tick.
    first_release_tick: Option<u64>,
    safety_holds: Vec<HoldJson>,
    restarts: BTreeMap<String, u32>,
    messages: usize,
}

#[derive(Debug, serde::Serialize)]
struct LatencyJson {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    cycles: u64,
}

#[derive(Debug, serde::Serialize)]
struct HoldJson {
    tick: u64,
    ticks_held: u64,
    reason: Vec<&'static str>,
    late_services: Vec<&'static str>,
}

fn reason_names(bits: u32) -> Vec<&'static str> {
    [
        (safety_reason::HEARTBEAT_MISSED, "heartbeat missed"),
        (safety_reason::OUTPUT_STALE, "output stale"),
        (safety_reason::NOT_HEALTHY, "not healthy"),
        (safety_reason::REQUESTED, "requested"),
        (safety_reason::STARTUP, "start-up"),
    ]
    .into_iter()
    .filter(|(b, _)| bits & b != 0)
    .map(|(_, n)| n)
    .collect()
}

fn service_names(mask: u32) -> Vec<&'static str> {
    ServiceId::ALL.iter().filter(|s| mask & s.bit() != 0).map(|s| s.name()).collect()
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    henre_runtime::init_tracing();
    if args.phases.is_empty() {
        bail!("--phases: name at least one of elbow, dig");
    }
    if args.ticks == Some(0) {
        bail!("--ticks must be at least 1");
    }
    let stop = StopFlag::new();
    stop.install_signal_handlers().context("installing the Ctrl-C handler")?;
    let machine = Machine::jd47();
    let mut reports = Vec::new();
    let t0 = Instant::now();
    for phase in &args.phases {
        if stop.is_set() {
            break;
        }
        let r = run_phase(&args, phase, &machine, &stop)?;
        if !args.json {
            print_phase(&r);
        }
        reports.push(r);
    }
    let total = t0.elapsed().as_secs_f64();
    let summary =
        serde_json::json!({ "phases": reports, "wall_s": total, "run_dir": args.run_dir.display().to_string() });
    std::fs::create_dir_all(&args.run_dir)?;
    let summary_path = args.run_dir.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", summary_path.display()))?;
    if args.json {
        println!("{summary}");
    } else {
        println!("demo finished in {total:.1} s; summary: {}", summary_path.display());
    }
    Ok(())
}

fn run_phase(args: &DemoArgs, phase: &str, machine: &Machine, stop: &StopFlag) -> anyhow::Result<PhaseReport> {
    let (scenario, path, name) = match phase {
        "elbow" => ("free", "elbow", PathName::Elbow),
        "dig" => ("soil", "dig", PathName::Dig),
        other => bail!("unknown phase {other:?}"),
    };
    // the haptic process plays this path (lead-in at rest, legs, at rest after); the plant
    // starts at rest at its first pose, so the planner's bumpless synchronisation has nothing
    // to catch up
    let scripted = ScriptedPath::named(name, LEAD_IN_S, 1);
    let start = scripted.start();
    let allowance = if name == PathName::Dig { PACED_ALLOWANCE.1 } else { PACED_ALLOWANCE.0 };
    let full_ticks = ((STARTUP_S + allowance * scripted.duration_s() + TAIL_S) * 1000.0).round() as u64;
    let ticks = args.ticks.map_or(full_ticks, |t| t.min(full_ticks));
    let dir = args.run_dir.join(phase);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let dir = dir.canonicalize()?;
    let record = dir.join("run.mcap");
    let latency_file = dir.join("latency.txt");

    let prefix = ScopedPrefix::new(&format!("demo_{phase}"));
    let mut file = bench_deployment()?;
    file.deployment.prefix = prefix.as_str().to_string();
    file.deployment.clock = if args.lockstep { ClockMode::Lockstep } else { ClockMode::Realtime };
    file.set_field(ServiceId::SimPlant, "fidelity", Value::String(args.plant.clone()));
    file.set_field(ServiceId::SimPlant, "scenario", Value::String(scenario.into()));
    file.set_field(ServiceId::SimPlant, "seed", Value::Integer(i64::try_from(args.seed).context("--seed too large")?));
    file.set_field(ServiceId::SimPlant, "ticks", Value::Integer(ticks as i64));
    file.set_field(
        ServiceId::SimPlant,
        "initial_wrist_pose",
        Value::Array(start.iter().map(|x| Value::Float(*x)).collect()),
    );
    let mut extra_args = vec![(
        ServiceId::Haptic,
        vec![
            "--device".into(),
            "scripted".into(),
            "--path".into(),
            path.into(),
            "--lead-in".into(),
            format!("{LEAD_IN_S}"),
            "--pace".into(),
            "follow".into(),
        ],
    )];
    if !args.lockstep {
        extra_args.push((
            ServiceId::ValveIo,
            vec!["--latency-out".into(), latency_file.display().to_string(), "--latency-skip-ms".into(), "1000".into()],
        ));
    }
    let opts = RunOptions {
        run_dir: dir.clone(),
        record: Some(record.clone()),
        extra_args,
        programs: Vec::new(),
        log_to_files: true,
        backoff: henre_launcher::Backoff::default(),
    };
    if !args.json {
        eprintln!(
            "henre demo: phase {phase} ({path} path, {scenario}, plant {}, {}, seed {}, {ticks} ticks) …",
            args.plant,
            if args.lockstep { "lockstep" } else { "real time" },
            args.seed
        );
    }
    let t0 = Instant::now();
    let (mut sys, _) = System::start(file, opts)?;
    // real time: the ticks plus a generous start-up; lockstep: wall time is what the CPU takes
    let limit = Duration::from_secs_f64(ticks as f64 / 1000.0 * if args.lockstep { 20.0 } else { 1.0 } + 30.0);
    let outcome = sys.supervise(stop, Some(limit), None, |_| {}, |_| {});
    if outcome == Outcome::RunComplete && args.lockstep && !sys.wait_final_tick(ticks, Duration::from_secs(10)) {
        eprintln!("warning: not every service reported the last tick before the stop");
    }
    let restarts: BTreeMap<String, u32> = sys.launcher.states().into_iter().map(|(n, _, r)| (n, r)).collect();
    let failed: Vec<String> = sys
        .launcher
        .states()
        .into_iter()
        .filter(|(n, st, _)| n != "sim-plant" && !matches!(st, ProcState::Running { .. }))
        .map(|(n, st, _)| format!("{n}: {st:?}"))
        .collect();
    sys.stop(Duration::from_secs(3));
    let wall_s = t0.elapsed().as_secs_f64();
    drop(sys);
    drop(prefix);
    match outcome {
        Outcome::RunComplete => {}
        Outcome::Stopped => bail!("stopped (Ctrl-C); logs in {}", dir.display()),
        o => bail!("phase {phase} did not complete ({o:?}; {}); logs in {}", failed.join("; "), dir.display()),
    }
    if !failed.is_empty() {
        bail!("phase {phase}: services not running at the end: {}; logs in {}", failed.join("; "), dir.display());
    }

    let recs = read_file(&record).with_context(|| format!("reading the recording {}", record.display()))?;
    let csv = dir.join("run.csv");
    export_csv(&recs, &csv, 0.001).with_context(|| format!("writing {}", csv.display()))?;
    let a = analyse(&recs, machine);
    let mut plot_paths = Vec::new();
    if !args.no_plots && a.samples.len() > 10 {
        for f in [Figure::Tracking, Figure::Hydraulics, Figure::Path] {
            let p = dir.join(f.file_name());
            plots::draw(f, &p, &format!("henre demo: {phase} ({scenario}, {})", args.plant), &a.samples)
                .with_context(|| format!("drawing {}", p.display()))?;
            plot_paths.push(p.display().to_string());
        }
    }
    let latency_us = std::fs::read_to_string(&latency_file).ok().and_then(|t| Histogram::from_text(&t)).map(|h| {
        let p = Percentiles::of(&h);
        LatencyJson { p50: p.p50_us, p99: p.p99_us, p999: p.p999_us, max: p.max_us, cycles: p.count }
    });
    Ok(PhaseReport {
        phase: phase.into(),
        scenario,
        path,
        clock: if args.lockstep { "lockstep" } else { "realtime" },
        plant: args.plant.clone(),
        seed: args.seed,
        ticks,
        wall_s,
        recording: record.display().to_string(),
        csv: csv.display().to_string(),
        plots: plot_paths,
        metrics: a.metrics,
        max_abs_rz_error_m: a.max_rz_error_m,
        deadline_misses: a.deadline_misses,
        latency_us,
        first_release_tick: a.first_release_tick,
        safety_holds: a.holds,
        restarts,
        messages: recs.len(),
    })
}

struct Analysis {
    samples: Vec<Sample>,
    metrics: Metrics,
    max_rz_error_m: f64,
    deadline_misses: BTreeMap<String, u64>,
    first_release_tick: Option<u64>,
    holds: Vec<HoldJson>,
}

#[derive(Default, Clone, Copy)]
struct TickData {
    sensors: Option<SensorFrame>,
    valve: Option<ValveCommand>,
    cylinder: Option<CylinderCommand>,
    haptic: Option<HapticCommand>,
    truth: Option<PlantTruth>,
    safety: Option<SafetyState>,
}

/// The demo's figures from a recording (see the module docs).
fn analyse(recs: &[Recorded], machine: &Machine) -> Analysis {
    let mut ticks: BTreeMap<u64, TickData> = BTreeMap::new();
    let mut beats: Vec<Heartbeat> = Vec::new();
    for r in recs {
        let k = r.header().tick;
        match r {
            Recorded::SensorFrame(s) => ticks.entry(k).or_default().sensors = Some(*s),
            Recorded::ValveCommand(s) => ticks.entry(k).or_default().valve = Some(*s),
            Recorded::CylinderCommand(s) => ticks.entry(k).or_default().cylinder = Some(*s),
            Recorded::HapticCommand(s) => ticks.entry(k).or_default().haptic = Some(*s),
            Recorded::PlantTruth(s) => ticks.entry(k).or_default().truth = Some(*s),
            Recorded::SafetyState(s) => ticks.entry(k).or_default().safety = Some(*s),
            Recorded::Heartbeat(h) => beats.push(*h),
            _ => {}
        }
    }
    let k0 = ticks.keys().next().copied().unwrap_or(0);
    let k_last = ticks.keys().next_back().copied().unwrap_or(0);
    // the plant's last tick: after it the services see no more frames and stop being healthy
    let k_plant_last = ticks.iter().rev().find(|(_, t)| t.sensors.is_some()).map_or(k_last, |(&k, _)| k);
    // safety: the first release, then every hold entered while the plant ran (not its last 50 ms)
    let mut first_release = None;
    let mut holds: Vec<HoldJson> = Vec::new();
    let mut held_since: Option<usize> = None;
    let mut prev_hold = 1;
    for (&k, t) in &ticks {
        let Some(s) = t.safety else { continue };
        if s.hold == 0 && first_release.is_none() {
            first_release = Some(k);
        }
        if first_release.is_some() {
            if s.hold == 1 && prev_hold == 0 && k + 50 < k_plant_last {
                holds.push(HoldJson {
                    tick: k - k0,
                    ticks_held: 0,
                    reason: reason_names(s.reason),
                    late_services: service_names(s.late_services),
                });
                held_since = Some(holds.len() - 1);
            }
            if let Some(i) = held_since {
                if s.hold == 1 {
                    holds[i].ticks_held += 1;
                } else {
                    held_since = None;
                }
            }
        }
        prev_hold = s.hold;
    }
    // deadline misses from the first release
    let release = first_release.unwrap_or(k0);
    let mut deadline_misses = BTreeMap::new();
    for s in ServiceId::ALL {
        let mine: Vec<&Heartbeat> = beats.iter().filter(|h| h.header.source == s as u32).collect();
        let (Some(last), Some(first)) = (mine.last(), mine.iter().find(|h| h.header.tick >= release)) else { continue };
        deadline_misses.insert(s.name().to_string(), last.deadline_misses.saturating_sub(first.deadline_misses));
    }
    // closed-loop samples of every tick with the whole chain present
    let valves = machine.valves;
    let mut samples = Vec::with_capacity(ticks.len());
    let mut t_first = None;
    for (&k, t) in &ticks {
        let (Some(f), Some(v), Some(c), Some(h)) = (t.sensors, t.valve, t.cylinder, t.haptic) else { continue };
        let t0 = *t_first.get_or_insert(k);
        let joints = machine.joints_from_actuators(&f.position).ok();
        let x_meas = joints.map_or([f64::NAN; 4], |q| machine.forward(&q, ControlPoint::Proximal).to_array());
        let mut v_cmd = [0.0; 2];
        if let Some(q) = joints {
            let jac = machine.jacobian(&q, ControlPoint::Proximal);
            let w = machine.joint_rates_from_actuator_rates(&q, &v.v_dc_star);
            let tv = jac.task_velocity(&w);
            v_cmd = [tv[1], tv[2]];
        }
        let v_ach = t.truth.map_or([0.0; 2], |tr| {
            let ta = machine.jacobian(&tr.joint_position, ControlPoint::Proximal).task_velocity(&tr.joint_velocity);
            [ta[1], ta[2]].map(|x: f64| if x.is_finite() { x } else { 0.0 })
        });
        samples.push(Sample {
            t: (k - t0) as f64 * 0.001,
            x_ref: h.task_position,
            x_meas,
            y: f.position,
            y_d: c.position,
            v_d: c.velocity,
            mode: c.mode,
            p_s: f.supply_pressure_pa,
            p_ls: f.load_sense_pressure_pa,
            p_c: f.cap_pressure_pa,
            p_r: f.rod_pressure_pa,
            p_sd_raw: v.p_sd_raw_pa,
            p_sd_mwmf: v.p_sd_mwmf_pa,
            gamma: v.gamma,
            q_pump: f.pump_flow_m3s,
            q_req: [f64::NAN; 4],
            q_cmd: v.flow_command_m3s,
            q_act: [f64::NAN; 4],
            q_bypass: f64::NAN,
            u: v.spool_voltage,
            spool_cmd: std::array::from_fn(|i| valves[i].spool_from_voltage(v.spool_voltage[i])),
            spool: f.spool_position_m,
            v_star: v.v_dc_star,
            v_cmd_rz: v_cmd,
            v_ach_rz: v_ach,
            v_ref_rz: [h.task_velocity[1], h.task_velocity[2]],
            at_rest: h.task_velocity.iter().all(|x| x.abs() < 1e-9),
            through_planner: true,
        });
    }
    let dead_band = std::array::from_fn(|i| valves[i].dead_band_m);
    let mut m = metrics::compute(&samples, 1.0, dead_band, 0.001);
    m.sim_seconds = samples.len() as f64 * 0.001;
    let max_rz_error_m = samples
        .iter()
        .filter(|s| s.t >= 1.0)
        .map(|s| (s.x_ref[1] - s.x_meas[1]).hypot(s.x_ref[2] - s.x_meas[2]))
        .filter(|e| e.is_finite())
        .fold(f64::NAN, f64::max);
    Analysis {
        samples,
        metrics: m,
        max_rz_error_m,
        deadline_misses,
        first_release_tick: first_release.map(|k| k - k0),
        holds,
    }
}

/// What the tracking error of a phase is made of, beyond the controller: the scripted operator
/// plays its path by the clock, whatever the machine does.
fn tracking_note(phase: &str, gamma_active_fraction: f64) -> Option<&'static str> {
    match phase {
        "elbow" if gamma_active_fraction > 0.0 => Some(
            "the Elbow's 5 s legs ask more pump flow than the flow limiter leaves; the scripted operator follows \
             the bucket (`--pace follow`), slowing along the same path while it lags",
        ),
        "dig" => Some(
            "in the cut the soil holds the bucket back (P_s up to the relief); the scripted operator waits for it \
             in r–z, not in the bucket angle — `henre dig` runs the simulated operator, who feels the force",
        ),
        _ => None,
    }
}

fn print_phase(r: &PhaseReport) {
    let m = &r.metrics;
    println!(
        "== {} ({} path, {}, plant {}, {}, seed {}): {} ticks in {:.1} s",
        r.phase, r.path, r.scenario, r.plant, r.clock, r.seed, r.ticks, r.wall_s
    );
    println!(
        "  tracking (wrist, after 1 s): max |Δr| {:.2} cm, max |Δz| {:.2} cm, max |Δ(r,z)| {:.2} cm, rms Δr {:.2} cm, rms Δz {:.2} cm, max |Δφ| {:.2}°",
        m.max_abs_dr_m * 100.0,
        m.max_abs_dz_m * 100.0,
        r.max_abs_rz_error_m * 100.0,
        m.rms_dr_m * 100.0,
        m.rms_dz_m * 100.0,
        m.max_abs_dphi_rad.to_degrees()
    );
    println!(
        "  supply pressure P_s {:.2} … {:.2} MPa; γ min {:.3} (γ < 1 on {:.1} % of the ticks)",
        m.min_ps_pa / 1e6,
        m.max_ps_pa / 1e6,
        m.min_gamma,
        m.gamma_active_fraction * 100.0
    );
    if let Some(why) = tracking_note(&r.phase, m.gamma_active_fraction) {
        println!("  ({why})");
    }
    let misses: Vec<String> = r.deadline_misses.iter().map(|(n, k)| format!("{n} {k}")).collect();
    println!("  deadline misses (after the release): {}", misses.join(", "));
    match &r.latency_us {
        Some(l) => println!(
            "  IPC latency sensor frame → valve command at valve-io ({} cycles): p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            l.cycles, l.p50, l.p99, l.p999, l.max
        ),
        None => println!("  IPC latency: not measured (lockstep)"),
    }
    match r.first_release_tick {
        Some(k) => println!("  safety: released at tick {k}; {} hold(s) during the run", r.safety_holds.len()),
        None => println!("  safety: the watchdog never released the machine"),
    }
    for h in r.safety_holds.iter().take(5) {
        println!("    hold at tick {} for {} ticks: {:?}, late {:?}", h.tick, h.ticks_held, h.reason, h.late_services);
    }
    if r.clock == "realtime" && !r.safety_holds.is_empty() {
        println!(
            "    (each hold stops the machine for the watchdog's settle time; the scripted operator slows its path \
             meanwhile but does not stop it, which shows in the tracking error; holds on a real-time run come from \
             services that missed their deadlines — a loaded machine, see the deadline misses; \
             `henre demo --lockstep` is not timing-dependent)"
        );
    }
    let restarted: Vec<String> = r.restarts.iter().filter(|(_, n)| **n > 0).map(|(s, n)| format!("{s} ×{n}")).collect();
    if !restarted.is_empty() {
        println!("  restarts: {}", restarted.join(", "));
    }
    println!("  log: {} ({} messages), CSV: {}", r.recording, r.messages, r.csv);
    if !r.plots.is_empty() {
        println!("  plots: {}", r.plots.join(", "));
    }
}
