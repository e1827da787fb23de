//! The human-factors study of §7.3 in simulation: the seeded simulated operator
//! (`henre_haptic::SimulatedOperator`) digs a trench with a buried object through the haptic
//! interface → planner (impedance shaping full / half / off) → supervisor → valve-io gate →
//! plant in soil, in process (`henre-closed-loop`), and the trial's metrics of Tables 7.4–7.6
//! are taken from the plant's ground truth and the soil's contact log.
//!
//! Per tick: the interface gets the planner's feedback of the previous tick, the operator's
//! handle sample, and gives the task command (with the controller of the trial) and the device
//! force, which the operator feels from then on; the operator sees the bucket pose, the bucket
//! fill and the ground under the tip (the simulator's display, §6.3).
//!
//! Metrics (all N unless stated; "‖F‖" is the magnitude of the true (F_r, F_z) of the bucket on
//! soil and objects):
//! - `object_largest_peak_n`: the largest contact-force peak on any buried object (0 if never
//!   touched); `object_all_peaks_mean_n`: mean peak over every contact episode (0 if none);
//!   `object_hits`: episodes.
//! - `digging_peak_mean_n`: mean over the operator's passes (penetrate → curl) of the peak ‖F‖
//!   while no object is touched; `digging_force_mean_n`: mean ‖F‖ in soil, no object contact.
//! - `productivity_m3_per_min`: soil removed from the trench per minute of the trial.
//! - `haptic_force_mean_n`: mean magnitude of the displayed handle force while engaged.
//! - `detected` (bool), `detection_time_s`, `first_contact_s`.

use henre_closed_loop::{ClosedLoop, LoopConfig, LoopError, SourceCommand};
use henre_haptic::operator::{DigPhase, Scene};
use henre_haptic::{HapticConfig, HapticDevice, HapticInterface, SimulatedOperator};
use henre_machine::{ControlPoint, Machine};
use henre_planner::{CouplingTarget, PlannerConfig};
use henre_plot::{Panel, Series, panels_png};
pub use henre_shared_types::ShapingController;
use henre_sim_plant::dig::{DigParams, start_actuators};
use henre_sim_plant::soil::{BuriedPlaneConfig, Soil, SoilConfig};
use henre_sim_plant::{Fidelity, PlantConfig};
use serde::Serialize;

pub use crate::trench_metrics::{TrenchMetrics, TrenchOutcome, TrenchTick, TrialMetrics, TrialSeries};

/// Errors of a trial.
#[derive(Debug, thiserror::Error)]
pub enum DigError {
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error("{0}")]
    Config(String),
    #[error("plot: {0}")]
    Plot(#[from] henre_plot::PlotError),
}

/// One trial's set-up.
#[derive(Clone, Debug)]
pub struct TrialConfig {
    pub controller: ShapingController,
    pub seed: u64,
    pub fidelity: Fidelity,
    /// Buried planes (default: one 40 cm slab 25 cm under the surface at r = 2.15 m).
    pub objects: Vec<BuriedPlaneConfig>,
    /// Dig cycles of the operator.
    pub cycles: u32,
    /// Longest trial (s).
    pub max_duration_s: f64,
    /// Operator skill and aggressiveness.
    pub skill: f64,
    pub aggressiveness: f64,
    /// Keep per-tick series for plots (every 10th tick).
    pub keep_series: bool,
    /// What the planner's coupling pulls towards (and the operator sees).
    pub coupling_target: CouplingTarget,
}

impl Default for TrialConfig {
    fn default() -> Self {
        Self {
            controller: ShapingController::Full,
            seed: 1,
            fidelity: Fidelity::Hifi,
            objects: vec![default_object()],
            cycles: 3,
            max_duration_s: 120.0,
            skill: 0.5,
            aggressiveness: 0.6,
            keep_series: false,
            coupling_target: CouplingTarget::Measured,
        }
    }
}

/// The default buried object of the study.
pub fn default_object() -> BuriedPlaneConfig {
    BuriedPlaneConfig { r_m: 2.15, depth_m: 0.25, angle_rad: 0.0, length_m: 0.4, thickness_m: 0.1 }
}

pub fn controller_name(c: ShapingController) -> &'static str {
    match c {
        ShapingController::Off => "off",
        ShapingController::Half => "half",
        ShapingController::Full => "full",
    }
}

/// A hard-contact cue (or the detection) counts as "on the object" if the bucket touched a
/// buried object within this time before it (s): the reaction time (≤ 0.3 s), the cue's window
/// (≤ 0.5 s) and margin.
pub const CUE_ON_OBJECT_WINDOW_S: f64 = 1.0;

/// Whether the operator's cues came from touching the object (the plant's truth).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CueAudit {
    /// Hard-contact cues with an object contact in the last [`CUE_ON_OBJECT_WINDOW_S`].
    pub cues_on_object: u32,
    /// Hard-contact cues without one: the person took soil for an object.
    pub cues_in_soil: u32,
    /// The detection was reported without an object contact in the last
    /// [`CUE_ON_OBJECT_WINDOW_S`] (a false detection).
    pub false_detection: bool,
}

/// Run one trial.
pub fn run_trial(machine: &Machine, cfg: &TrialConfig) -> Result<(TrialMetrics, TrialSeries), DigError> {
    run_trial_audited(machine, cfg).map(|(m, s, _)| (m, s))
}

/// Run one trial and say which of the operator's cues came from the object ([`CueAudit`]).
pub fn run_trial_audited(
    machine: &Machine,
    cfg: &TrialConfig,
) -> Result<(TrialMetrics, TrialSeries, CueAudit), DigError> {
    if !(cfg.max_duration_s > 0.0 && cfg.max_duration_s <= 3600.0) {
        return Err(DigError::Config(format!("max duration {} s is not in (0, 3600]", cfg.max_duration_s)));
    }
    let mut soil_cfg = SoilConfig::default();
    soil_cfg.objects.planes = cfg.objects.clone();
    soil_cfg.validate().map_err(|e| DigError::Config(format!("soil: {e}")))?;
    let mut soil = Soil::new(&soil_cfg, machine).map_err(|e| DigError::Config(format!("soil: {e}")))?;
    let mut plant = PlantConfig::with_fidelity(cfg.fidelity);
    plant.initial.actuators =
        Some(start_actuators(machine, &DigParams::default()).map_err(|e| DigError::Config(e.to_string()))?);
    let planner = PlannerConfig { coupling_target: cfg.coupling_target, ..PlannerConfig::default() };
    let lc = LoopConfig { plant, planner, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&lc, machine, cfg.seed)?;
    let hc = HapticConfig::default();
    let mut iface = HapticInterface::new(&hc).map_err(|e| DigError::Config(e.to_string()))?;
    iface.set_controller(cfg.controller);
    let ocfg = crate::dig_processes::operator_config(cfg, &soil_cfg);
    let mut op = SimulatedOperator::new(&ocfg, &hc.mapping).map_err(|e| DigError::Config(e.to_string()))?;
    let capacity = soil.capacity_m3();
    let steps = (cfg.max_duration_s / henre_closed_loop::chain::PERIOD_S).round() as u64;
    let mut acc = TrenchMetrics::new(cfg.keep_series);
    let mut duration = cfg.max_duration_s;
    let start = std::time::Instant::now();
    let mut audit = CueAudit::default();
    let mut last_object_s = f64::NEG_INFINITY;
    let (mut cues_seen, mut detected_seen) = (0u32, false);
    for _ in 0..steps {
        // what the display shows: fill and the ground under the tip
        let q = cl.last().truth.joint_position;
        let tip = machine.forward(&q, ControlPoint::Distal);
        let scene = Scene { bucket_fill: soil.bucket_m3() / capacity, ground_z_m: soil.profile().surface_at(tip.r) };
        op.set_scene(&scene);
        let mut display_force = [0.0; 3];
        let mut engaged = false;
        let mut cmd = |t: f64, _: &_, fb: &_| {
            iface.offer_feedback(fb, t);
            let sample = op.read(t);
            let out = iface.step(&sample, t);
            op.display(&out.display, t);
            display_force = out.display.force_n;
            engaged = out.display.engaged;
            SourceCommand::Task(out.command)
        };
        let s = *cl.step_with(&mut cmd, &mut soil);
        let tr = cl.planner.trace();
        let phase = op.phase();
        if s.truth.object_contact != 0 {
            last_object_s = s.time_s;
        }
        let on_object = s.time_s - last_object_s <= CUE_ON_OBJECT_WINDOW_S;
        let st = op.stats();
        if st.hard_cues > cues_seen {
            let n = st.hard_cues - cues_seen;
            if on_object {
                audit.cues_on_object += n;
            } else {
                audit.cues_in_soil += n;
            }
            cues_seen = st.hard_cues;
        }
        if st.detection.is_some() && !detected_seen {
            detected_seen = true;
            audit.false_detection = !on_object;
        }
        acc.push(&TrenchTick {
            time_s: s.time_s,
            bucket_force_rz_n: [s.truth.bucket_force[0], s.truth.bucket_force[1]],
            soil_contact: s.truth.soil_contact != 0,
            object_contact: s.truth.object_contact != 0,
            object_force_n: s.truth.object_force_n,
            beta: tr.beta,
            force_estimate_rz_n: [tr.force_estimate[0], tr.force_estimate[1]],
            haptic_force_n: display_force,
            engaged,
            phase,
            tip_r_m: tip.r,
            tip_z_m: tip.z,
        });
        if phase == DigPhase::Done {
            duration = s.time_s;
            break;
        }
    }
    let first_contact = (0..cfg.objects.len())
        .filter_map(|i| soil.object_stats(i).and_then(|s| s.first_contact_s))
        .fold(None, |a: Option<f64>, b| Some(a.map_or(b, |a| a.min(b))));
    let stats = *op.stats();
    let f = cl.planner.faults();
    let m = acc.finish(&TrenchOutcome {
        controller: controller_name(cfg.controller).into(),
        seed: cfg.seed,
        plant: cfg.fidelity.name().into(),
        duration_s: duration,
        cycles_completed: stats.cycles_completed,
        episode_peaks_n: soil.all_episodes().map(|e| e.peak_force_n).collect(),
        first_contact_s: first_contact,
        removed_m3: soil.removed_m3(),
        detection_time_s: stats.detection.map(|d| d.time_s),
        planner_fault_kinds: [f.sensor, f.command, f.kinematics],
        wall_seconds: start.elapsed().as_secs_f64(),
    });
    let series = acc.into_series();
    Ok((m, series, audit))
}

/// The figure of one trial: force (true, estimate, on the object), β, haptic force, tip path.
pub fn plot_trial(path: &std::path::Path, title: &str, s: &TrialSeries) -> Result<(), DigError> {
    let kn = |v: &[f64]| v.iter().map(|x| x * 1e-3).collect::<Vec<_>>();
    let (ft, fe, fo) = (kn(&s.force_true_n), kn(&s.force_estimate_n), kn(&s.object_force_n));
    let panels = [
        Panel::new(
            "bucket force ‖(F_r, F_z)‖",
            "kN",
            vec![
                Series::line("true", &s.t, &ft),
                Series::dashed("estimate F̂_e", &s.t, &fe),
                Series::line("on object", &s.t, &fo),
            ],
        ),
        Panel::new(
            "impedance shaping β",
            "β",
            vec![Series::line("β (r, z)", &s.t, &s.beta_rz), Series::dashed("β φ", &s.t, &s.beta_phi)],
        )
        .y_range(-0.05, 1.05),
        Panel::new("haptic force", "N", vec![Series::line("‖F_device‖", &s.t, &s.haptic_force_n)]),
        Panel::new("bucket tip", "m", vec![Series::line("r", &s.t, &s.tip_r), Series::line("z", &s.t, &s.tip_z)]),
    ];
    panels_png(path, title, "time (s)", &panels, 1100, 220)?;
    Ok(())
}

/// Means over seeds per controller (Tables 7.4–7.6 layout).
#[derive(Clone, Debug, Default, Serialize)]
pub struct ControllerSummary {
    pub controller: String,
    pub trials: usize,
    /// Trials in which the bucket touched an object; the two object means are over these.
    pub trials_with_object_contact: usize,
    pub object_largest_peak_n: f64,
    pub object_all_peaks_mean_n: f64,
    pub digging_peak_mean_n: f64,
    pub digging_force_mean_n: f64,
    pub productivity_m3_per_min: f64,
    pub haptic_force_mean_n: f64,
    pub detection_rate: f64,
    /// Trials whose detection came without an object contact in the last
    /// [`CUE_ON_OBJECT_WINDOW_S`] (counted in `detection_rate` too).
    pub false_detections: usize,
    /// Hard-contact cues per trial with and without an object contact just before.
    pub cues_on_object_mean: f64,
    pub cues_in_soil_mean: f64,
}

/// Run every controller × seed; returns the trials and the per-controller means.
pub fn run_study(
    machine: &Machine,
    base: &TrialConfig,
    seeds: &[u64],
) -> Result<(Vec<TrialMetrics>, Vec<ControllerSummary>), DigError> {
    let mut trials = Vec::new();
    let mut out = Vec::new();
    for c in [ShapingController::Half, ShapingController::Full, ShapingController::Off] {
        let mut ms = Vec::new();
        let mut audits = Vec::new();
        for &seed in seeds {
            let cfg = TrialConfig { controller: c, seed, keep_series: false, ..base.clone() };
            let (m, _, a) = run_trial_audited(machine, &cfg)?;
            ms.push(m);
            audits.push(a);
        }
        let n = ms.len().max(1) as f64;
        let mean = |f: &dyn Fn(&TrialMetrics) -> f64| ms.iter().map(f).sum::<f64>() / n;
        let hit: Vec<&TrialMetrics> = ms.iter().filter(|m| m.object_hits > 0).collect();
        let nh = hit.len().max(1) as f64;
        let mean_hit = |f: &dyn Fn(&TrialMetrics) -> f64| hit.iter().map(|m| f(m)).sum::<f64>() / nh;
        out.push(ControllerSummary {
            controller: controller_name(c).into(),
            trials: ms.len(),
            trials_with_object_contact: hit.len(),
            object_largest_peak_n: mean_hit(&|m| m.object_largest_peak_n),
            object_all_peaks_mean_n: mean_hit(&|m| m.object_all_peaks_mean_n),
            digging_peak_mean_n: mean(&|m| m.digging_peak_mean_n),
            digging_force_mean_n: mean(&|m| m.digging_force_mean_n),
            productivity_m3_per_min: mean(&|m| m.productivity_m3_per_min),
            haptic_force_mean_n: mean(&|m| m.haptic_force_mean_n),
            detection_rate: mean(&|m| f64::from(u8::from(m.detected))),
            false_detections: audits.iter().filter(|a| a.false_detection).count(),
            cues_on_object_mean: audits.iter().map(|a| f64::from(a.cues_on_object)).sum::<f64>() / n,
            cues_in_soil_mean: audits.iter().map(|a| f64::from(a.cues_in_soil)).sum::<f64>() / n,
        });
        trials.extend(ms);
    }
    Ok((trials, out))
}
