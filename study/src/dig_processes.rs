//! One simulated-operator trench **through the multi-process system** (the `henre dig` contract
//! of issue 7): every service of the bench deployment a process, in lockstep, with the operator
//! in the haptic process and the soil with its buried objects in the sim-plant process. The
//! metrics are the in-process trial's ([`crate::trench_metrics`]), fed from the recording (MCAP)
//! and the summaries the sim-plant and the haptic process write when they stop.
//!
//! What it writes into `out` (the run directory): `deployment.toml` (the embedded bench
//! deployment with lockstep, a prefix of its own, the plant's fidelity/seed/ticks, the soil file,
//! the dig start pose and the operator), `soil.toml` (the trench and its objects), one log per
//! process, `run.mcap`, `plant-summary.toml`, `haptic-summary.json`.
//!
//! Where the per-tick figures come from (tick k = the plant's tick):
//! - bucket force, soil/object contact, object force, tip: `PlantTruth` of tick k;
//! - β and F̂_e: the planner's `HapticFeedback` of tick k;
//! - engaged: the haptic command of tick k; the displayed handle force: the coupling force of
//!   the feedback the haptic process had at tick k (tick k − 1, lag 1) through the device mapping
//!   and the force limit, as the interface computes it (exact in position mode without the
//!   passivity controller — the only configuration run here);
//! - the operator's phase: its phase transitions (haptic summary, operator time + the first tick
//!   the haptic process saw);
//! - object episodes, first contact: the soil's own log (plant summary), episodes begun before
//!   the operator's Done; removed volume: `PlantTruth` at the last tick accumulated.
//! - The recorder completes a tick only two ticks later, so the accumulation stops two ticks
//!   before the trench's end (the operator's Done, or the last tick); the duration is the end.
//!
//! The trench ends at the operator's Done (the haptic process stops itself,
//! `--exit-when-done`) or after `max_duration_s` (the plant's `ticks`). Every process is stopped
//! on return, on error and on Ctrl-C (`stop`); the prefix is the caller's.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use henre_haptic::operator::DigPhase;
use henre_haptic::service::ServiceOptions;
use henre_haptic::{DeviceConfig, HapticConfig, Mapping, ModeName, OperatorConfig};
use henre_launcher::Event;
use henre_launcher::system::{RunOptions, System, bench_deployment};
use henre_machine::{ControlPoint, Machine};
use henre_planner::CouplingTarget;
use henre_runlog::mcap::{Recorded, read_file};
use henre_runtime::toml::Value;
use henre_runtime::{ClockMode, DeploymentFile, StopFlag};
use henre_shared_types::{HapticCommand, HapticFeedback, PlantTruth, ServiceId, haptic_flags};
use henre_sim_plant::dig::{DigParams, start_actuators};
use henre_sim_plant::soil::SoilConfig;
use serde::Deserialize;

use crate::dig::{DigError, TrialConfig, controller_name};
use crate::trench_metrics::{TrenchMetrics, TrenchOutcome, TrenchTick, TrialMetrics, TrialSeries};

/// How the processes ran.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ProcessRun {
    pub prefix: String,
    pub run_dir: PathBuf,
    pub recording: PathBuf,
    /// "done" (the operator finished) or "max-duration".
    pub end: String,
    /// The plant tick the trench ended at.
    pub end_tick: u64,
    /// The first tick the haptic process saw (its operator's time 0).
    pub haptic_first_tick: u64,
    /// Largest lockstep stall count of any service (0: the run depended on nothing but the seed).
    pub lockstep_stalls: u64,
    /// The planner's rejected inputs (its heartbeat's `input_faults` at the end tick).
    pub planner_input_faults: u64,
    /// Ticks on which the recomputed display force was limited to the device's force limit,
    /// and the haptic interface's own count of saturated cycles (its summary): a check of the
    /// recomputed haptic force (measured: within 1 % on the full trenches, the interface higher).
    pub display_saturated_ticks: u64,
    pub haptic_saturated_cycles: u64,
    /// Wall time of the whole run (start to every process stopped), s.
    pub wall_seconds: f64,
    /// At the longest trial: every service reported the plant's last tick before the stop.
    pub final_tick_reported: bool,
}

fn cfg_err(m: impl std::fmt::Display) -> DigError {
    DigError::Config(m.to_string())
}

/// The operator of a trial (as [`crate::dig::run_trial`] builds it).
pub fn operator_config(cfg: &TrialConfig, soil: &SoilConfig) -> OperatorConfig {
    let mut o = OperatorConfig {
        seed: cfg.seed,
        skill: cfg.skill,
        aggressiveness: cfg.aggressiveness,
        stop_on_detection: false,
        ..OperatorConfig::default()
    };
    o.task.cycles = cfg.cycles;
    o.task.ground_z_m = soil.ground.surface_z_m;
    o
}

/// The deployment and run options of a trial in `out` with iceoryx2 `prefix`.
pub fn prepare(
    machine: &Machine,
    cfg: &TrialConfig,
    out: &Path,
    prefix: &str,
) -> Result<(DeploymentFile, RunOptions, HapticConfig), DigError> {
    if !(cfg.max_duration_s > 0.0 && cfg.max_duration_s <= 3600.0) {
        return Err(cfg_err(format!("max duration {} s is not in (0, 3600]", cfg.max_duration_s)));
    }
    std::fs::create_dir_all(out).map_err(|e| cfg_err(format!("creating {}: {e}", out.display())))?;
    let out = out.canonicalize().map_err(|e| cfg_err(format!("{}: {e}", out.display())))?;
    let mut soil = SoilConfig::default();
    soil.objects.planes = cfg.objects.clone();
    soil.validate().map_err(|e| cfg_err(format!("soil: {e}")))?;
    let soil_path = out.join("soil.toml");
    let text = toml::to_string(&soil).map_err(|e| cfg_err(format!("soil config: {e}")))?;
    std::fs::write(&soil_path, text).map_err(|e| cfg_err(format!("writing {}: {e}", soil_path.display())))?;
    // the in-process trial's start: the dig script's start pose, as the wrist pose the
    // sim-plant solves back to the same joints
    let y = start_actuators(machine, &DigParams::default()).map_err(|e| cfg_err(e.to_string()))?;
    let q = machine.joints_from_actuators(&y).map_err(|e| cfg_err(format!("start pose: {e}")))?;
    let w = machine.forward(&q, ControlPoint::Proximal);
    let mut file = bench_deployment().map_err(|e| cfg_err(e.to_string()))?;
    file.deployment.prefix = prefix.to_string();
    file.deployment.clock = ClockMode::Lockstep;
    file.deployment.name = format!("dig-{}-s{}", controller_name(cfg.controller), cfg.seed);
    let ticks = (cfg.max_duration_s * 1000.0).round() as i64;
    let sp = ServiceId::SimPlant;
    file.set_field(sp, "fidelity", Value::String(cfg.fidelity.name().into()));
    file.set_field(sp, "seed", Value::Integer(i64::try_from(cfg.seed).map_err(|_| cfg_err("seed too large"))?));
    file.set_field(sp, "scenario", Value::String(soil_path.display().to_string()));
    file.set_field(sp, "ticks", Value::Integer(ticks));
    file.set_field(sp, "initial_wrist_pose", Value::Array([w.theta, w.r, w.z, w.phi].map(Value::Float).to_vec()));
    let op = operator_config(cfg, &soil);
    let device = Value::try_from(DeviceConfig::Operator(op)).map_err(|e| cfg_err(format!("operator config: {e}")))?;
    file.set_field(ServiceId::Haptic, "device", device);
    let target = match cfg.coupling_target {
        CouplingTarget::Measured => "measured",
        CouplingTarget::Achievable => "achievable",
    };
    file.set_field(ServiceId::Planner, "coupling_target", Value::String(target.into()));
    let text = file.to_toml().map_err(|e| cfg_err(e.to_string()))?;
    let file =
        DeploymentFile::parse(&text, "henre dig deployment", Path::new("/")).map_err(|e| cfg_err(e.to_string()))?;
    let haptic_args: Vec<String> = [
        "--device",
        "operator",
        "--controller",
        controller_name(cfg.controller),
        "--summary-out",
        &out.join("haptic-summary.json").display().to_string(),
        "--exit-when-done",
    ]
    .map(String::from)
    .to_vec();
    // the haptic process's own configuration, for the display force
    let hcfg: HapticConfig = file.section_as(ServiceId::Haptic).map_err(|e| cfg_err(e.to_string()))?;
    let opt_args: Vec<String> = haptic_args.iter().filter(|a| *a != "--exit-when-done").cloned().collect();
    let hopts = ServiceOptions::parse(&opt_args, &hcfg).map_err(|e| cfg_err(format!("haptic options: {e}")))?;
    if hopts.config.mode != ModeName::Position || hopts.config.passivity.enabled || hopts.config.swing_rate {
        return Err(cfg_err("the display force is recomputed for position mode without passivity/swing rate only"));
    }
    let opts = RunOptions {
        run_dir: out.clone(),
        record: Some(out.join("run.mcap")),
        extra_args: vec![
            (ServiceId::Haptic, haptic_args),
            (ServiceId::SimPlant, vec!["--summary-out".into(), out.join("plant-summary.toml").display().to_string()]),
        ],
        programs: vec![],
        log_to_files: true,
        backoff: henre_launcher::Backoff::default(),
    };
    Ok((file, opts, hopts.config))
}

/// Stops every process when dropped (errors, panics).
struct Running(System);

impl Drop for Running {
    fn drop(&mut self) {
        self.0.stop(Duration::from_secs(5));
    }
}

fn tail_of_logs(dir: &Path) -> String {
    let mut s = String::new();
    for name in ["sim-plant", "haptic", "planner", "supervisor", "valve-io", "watchdog", "recorder"] {
        let text = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(4).collect();
        if !tail.is_empty() {
            s.push_str(&format!("\n--- {name}.log\n"));
            for l in tail.into_iter().rev() {
                s.push_str(l);
                s.push('\n');
            }
        }
    }
    s
}

#[derive(Deserialize)]
struct EpisodeRow {
    start_s: f64,
    peak_force_n: f64,
}

#[derive(Deserialize)]
struct ObjectRow {
    first_contact_s: Option<f64>,
}

#[derive(Deserialize)]
struct PlantSummary {
    episodes_dropped: u64,
    objects: Vec<ObjectRow>,
    episodes: Vec<EpisodeRow>,
}

fn phase_named(s: &str) -> Option<DigPhase> {
    use DigPhase::*;
    Some(match s {
        "Idle" => Idle,
        "Approach" => Approach,
        "Penetrate" => Penetrate,
        "Drag" => Drag,
        "BackOff" => BackOff,
        "Curl" => Curl,
        "Lift" => Lift,
        "SwingOut" => SwingOut,
        "Dump" => Dump,
        "SwingBack" => SwingBack,
        "Retreat" => Retreat,
        "Done" => Done,
        _ => return None,
    })
}

/// Run one trial through the processes in `out` with iceoryx2 `prefix` (the caller's, unique);
/// `stop` ends it early (Ctrl-C) with an error. The trial's `keep_series` keeps the figure.
pub fn run_trial_processes(
    machine: &Machine,
    cfg: &TrialConfig,
    out: &Path,
    prefix: &str,
    stop: &StopFlag,
) -> Result<(TrialMetrics, TrialSeries, ProcessRun), DigError> {
    let (file, opts, hcfg) = prepare(machine, cfg, out, prefix)?;
    let run_dir = opts.run_dir.clone();
    let recording = opts.record.clone().unwrap_or_default();
    let wall = Instant::now();
    let (system, _) = System::start(file, opts).map_err(|e| cfg_err(format!("starting the processes: {e}")))?;
    let mut sys = Running(system);
    // generous: lockstep runs at a few times real time; a loaded machine may be slower
    let limit = Duration::from_secs_f64(120.0 + 20.0 * cfg.max_duration_s);
    let end = loop {
        let mut ended = None;
        for e in sys.0.launcher.poll() {
            match &e {
                Event::Exited { name, status, restart_in: None, .. } if name == "haptic" => {
                    if status != "exit 0" {
                        return Err(cfg_err(format!("the haptic process ended: {status}{}", tail_of_logs(&run_dir))));
                    }
                    ended = Some("done");
                }
                Event::Exited { name, status, restart_in: Some(_), .. } => {
                    return Err(cfg_err(format!("{name} crashed ({status}){}", tail_of_logs(&run_dir))));
                }
                Event::Failed { name, reason } => {
                    return Err(cfg_err(format!("{name}: {reason}{}", tail_of_logs(&run_dir))));
                }
                _ => {}
            }
        }
        if let Some(e) = ended {
            break e;
        }
        if sys.0.launcher.run_complete() {
            break "max-duration";
        }
        if stop.is_set() {
            return Err(cfg_err("interrupted: every process stopped"));
        }
        if wall.elapsed() > limit {
            return Err(cfg_err(format!("no end after {limit:?} of wall time{}", tail_of_logs(&run_dir))));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut all_final = true;
    if end == "max-duration" {
        // every service (the recorder too) has finished the plant's last tick
        let ticks = (cfg.max_duration_s * 1000.0).round() as u64;
        all_final = sys.0.wait_final_tick(ticks, Duration::from_secs(10));
    } else {
        // let the recorder catch up (it runs at most a window behind the plant)
        std::thread::sleep(Duration::from_millis(300));
    }
    drop(sys);
    let wall_seconds = wall.elapsed().as_secs_f64();
    let (metrics, series, mut run) = evaluate(machine, cfg, &hcfg, &run_dir, &recording, end == "done")?;
    run.prefix = prefix.to_string();
    run.end = end.into();
    run.wall_seconds = wall_seconds;
    run.final_tick_reported = all_final;
    let metrics = TrialMetrics { wall_seconds, ..metrics };
    Ok((metrics, series, run))
}

/// The metrics of a run kept in `out` (a finished [`run_trial_processes`] with the same `cfg`),
/// recomputed from its recording and summaries; `done`: it ended at the operator's Done.
pub fn evaluate_run(
    machine: &Machine,
    cfg: &TrialConfig,
    out: &Path,
    done: bool,
) -> Result<(TrialMetrics, TrialSeries, ProcessRun), DigError> {
    let (_, opts, hcfg) = prepare(machine, cfg, out, "henre_dig_evaluate_")?;
    let recording = opts.record.clone().unwrap_or_default();
    evaluate(machine, cfg, &hcfg, &opts.run_dir, &recording, done)
}

/// The metrics of a finished run from its recording and summaries.
fn evaluate(
    machine: &Machine,
    cfg: &TrialConfig,
    hcfg: &HapticConfig,
    run_dir: &Path,
    recording: &Path,
    done: bool,
) -> Result<(TrialMetrics, TrialSeries, ProcessRun), DigError> {
    let recs = read_file(recording).map_err(|e| cfg_err(format!("recording {}: {e}", recording.display())))?;
    let mut truth: Vec<Option<PlantTruth>> = Vec::new();
    let mut feedback: Vec<Option<HapticFeedback>> = Vec::new();
    let mut command: Vec<Option<HapticCommand>> = Vec::new();
    fn put<T>(v: &mut Vec<Option<T>>, k: u64, s: T) {
        let k = k as usize;
        if v.len() <= k {
            v.resize_with(k + 1, || None);
        }
        v[k] = Some(s);
    }
    let (mut stalls, mut planner_faults) = (0u64, Vec::new());
    for r in &recs {
        match r {
            Recorded::PlantTruth(s) => put(&mut truth, s.header.tick, *s),
            Recorded::HapticFeedback(s) => put(&mut feedback, s.header.tick, *s),
            Recorded::HapticCommand(s) => put(&mut command, s.header.tick, *s),
            Recorded::Heartbeat(h) => {
                stalls = stalls.max(h.deadline_misses);
                if h.header.source == ServiceId::Planner as u32 {
                    planner_faults.push((h.header.tick, h.input_faults));
                }
            }
            _ => {}
        }
    }
    drop(recs);
    let first = command.iter().position(Option::is_some).ok_or_else(|| cfg_err("no haptic command recorded"))? as u64;
    let last_cmd = command.len() as u64 - 1;
    let last_truth = truth.len().checked_sub(1).ok_or_else(|| cfg_err("no plant truth recorded"))? as u64;
    // haptic summary: the operator's counters and phase transitions
    let hpath = run_dir.join("haptic-summary.json");
    let htext = std::fs::read_to_string(&hpath).map_err(|e| cfg_err(format!("{}: {e}", hpath.display())))?;
    let h: serde_json::Value =
        serde_json::from_str(&htext).map_err(|e| cfg_err(format!("{}: {e}", hpath.display())))?;
    let dev = &h["device"];
    let mut transitions: Vec<(u64, DigPhase)> = Vec::new();
    for t in dev["transitions"].as_array().ok_or_else(|| cfg_err("haptic summary: no transitions"))? {
        let (Some(ts), Some(name)) = (t[0].as_f64(), t[1].as_str()) else {
            return Err(cfg_err(format!("haptic summary: bad transition {t}")));
        };
        let p = phase_named(name).ok_or_else(|| cfg_err(format!("haptic summary: unknown phase {name:?}")))?;
        // the operator enters a phase during the read of the haptic tick whose time t_s is at
        // or just after the transition (its sub-steps can be shorter than the period)
        transitions.push((first + (ts * 1000.0 - 1e-6).ceil().max(0.0) as u64, p));
    }
    if transitions.len() >= henre_haptic::operator::MAX_TRANSITIONS {
        return Err(cfg_err("the operator made more phase transitions than its summary keeps (256): passes unknown"));
    }
    // the end: the Done tick, else the plant's last; the recorder completes a tick only when
    // the plant is two ticks further (a bounded run records up to its last tick − 2), so the
    // last two ticks of the trench (the operator already done, or the run's end) are not
    // accumulated — the same two for every run of a seed
    let (end_tick, duration_s) = if done {
        let k = transitions
            .iter()
            .find(|(_, p)| *p == DigPhase::Done)
            .map(|(k, _)| *k)
            .ok_or_else(|| cfg_err("the haptic process stopped but its operator is not done"))?;
        (k, k as f64 * 1e-3)
    } else {
        ((cfg.max_duration_s * 1000.0).round() as u64, cfg.max_duration_s)
    };
    let last_tick = end_tick.saturating_sub(2);
    if last_tick > last_truth || last_tick > last_cmd || last_tick < first {
        return Err(cfg_err(format!(
            "the recording ends at tick {last_truth} (truth) / {last_cmd} (haptic) before the trench's tick {last_tick}"
        )));
    }
    let mapping = Mapping::new(&hcfg.mapping);
    let limit = hcfg.display.force_limit_n;
    let mut acc = TrenchMetrics::new(cfg.keep_series);
    let (mut ti, mut phase) = (0usize, DigPhase::Idle);
    let (mut missing, mut saturated) = (0u64, 0u64);
    for k in first..=last_tick {
        while ti < transitions.len() && transitions[ti].0 <= k {
            phase = transitions[ti].1;
            ti += 1;
        }
        let (Some(tr), Some(cmd)) = (truth[k as usize], command[k as usize]) else {
            missing += 1;
            continue;
        };
        let fb = feedback.get(k as usize).copied().flatten();
        let fb_prev = feedback.get(k as usize - 1).copied().flatten();
        let engaged = cmd.flags & haptic_flags::ENGAGED != 0;
        let mut f = [0.0; 3];
        if engaged && let Some(p) = fb_prev {
            let mut task = p.coupling_force;
            if !hcfg.display.swing_force {
                task[0] = 0.0;
            }
            f = mapping.device_force(&task);
            let m = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            if !m.is_finite() {
                f = [0.0; 3];
            } else if m > limit {
                f = f.map(|x| x * limit / m);
                saturated += 1;
            }
        }
        let tip = machine.forward(&tr.joint_position, ControlPoint::Distal);
        acc.push(&TrenchTick {
            time_s: k as f64 * 1e-3,
            bucket_force_rz_n: [tr.bucket_force[0], tr.bucket_force[1]],
            soil_contact: tr.soil_contact != 0,
            object_contact: tr.object_contact != 0,
            object_force_n: tr.object_force_n,
            beta: fb.map_or([1.0, 1.0], |f| f.beta),
            force_estimate_rz_n: fb.map_or([0.0; 2], |f| [f.bucket_force[0], f.bucket_force[1]]),
            haptic_force_n: f,
            engaged,
            phase,
            tip_r_m: tip.r,
            tip_z_m: tip.z,
        });
    }
    if missing > 0 {
        return Err(cfg_err(format!("{missing} ticks of the trench are missing from the recording")));
    }
    let ppath = run_dir.join("plant-summary.toml");
    let ptext = std::fs::read_to_string(&ppath).map_err(|e| cfg_err(format!("{}: {e}", ppath.display())))?;
    let ps: PlantSummary = toml::from_str(&ptext).map_err(|e| cfg_err(format!("{}: {e}", ppath.display())))?;
    if ps.episodes_dropped > 0 {
        return Err(cfg_err(format!("the soil's episode log dropped {} episodes", ps.episodes_dropped)));
    }
    let first_contact = ps
        .objects
        .iter()
        .filter_map(|o| o.first_contact_s)
        .filter(|t| *t <= duration_s)
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))));
    let removed = truth[last_tick as usize].map_or(0.0, |t| t.removed_volume_m3);
    let planner_input_faults =
        planner_faults.iter().filter(|(k, _)| *k <= last_tick).map(|(_, f)| *f).max().unwrap_or(0);
    let m = acc.finish(&TrenchOutcome {
        controller: controller_name(cfg.controller).into(),
        seed: cfg.seed,
        plant: cfg.fidelity.name().into(),
        duration_s,
        cycles_completed: dev["cycles_completed"].as_u64().unwrap_or(0) as u32,
        episode_peaks_n: ps.episodes.iter().filter(|e| e.start_s <= duration_s).map(|e| e.peak_force_n).collect(),
        first_contact_s: first_contact,
        removed_m3: removed,
        detection_time_s: dev["detection_s"].as_f64(),
        // the kinds are not published: the total is `ProcessRun::planner_input_faults`
        planner_fault_kinds: [0; 3],
        wall_seconds: 0.0,
    });
    let run = ProcessRun {
        run_dir: run_dir.to_path_buf(),
        recording: recording.to_path_buf(),
        end_tick,
        haptic_first_tick: first,
        lockstep_stalls: stalls,
        planner_input_faults,
        display_saturated_ticks: saturated,
        haptic_saturated_cycles: h["saturated_cycles"].as_u64().unwrap_or(0),
        ..ProcessRun::default()
    };
    Ok((m, acc.into_series(), run))
}
