//! A closed-loop run: (config, seed, source, environment) → CSV run log + figures + [`Metrics`].
//!
//! The log is the shared CSV format (docs/runlog.md) with the supervisor, reference,
//! task-reference and truth groups. As in the open-loop runner, the row at t_k = k·T holds the
//! sensor frame read at the end of tick k, the `PlantInputs` applied during that tick, and the
//! valve command, cylinder command and task reference that produced those inputs (computed at
//! tick k−1 from frame k−1) — the commands in force during the tick. Same seed ⇒ same bytes.

use std::path::{Path, PathBuf};
use std::time::Instant;

use henre_machine::{ControlPoint, Machine};
use henre_runlog::csv::{CsvLogWriter, Group, LogRecord, RunLogError};
use henre_shared_types::{CylinderCommand, HapticCommand, ValveCommand};
use henre_sim_plant::Environment;

use crate::chain::{ClosedLoop, LoopConfig, LoopError, PERIOD_S};
use crate::metrics::{self, Metrics, Sample};
use crate::plots::{self, Figure};
use crate::source::{CommandSource, TimeScaleState};

/// A run without a fixed duration lasts at most this many times the source's nominal one.
pub const MAX_EXTENSION: u64 = 4;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error(transparent)]
    Log(#[from] RunLogError),
    #[error("plot: {0}")]
    Plot(#[from] henre_plot::PlotError),
    #[error("creating {path}: {message}")]
    Io { path: String, message: String },
    #[error("duration {0} s is not in (0, 3600]")]
    Duration(f64),
}

/// Where and what to write.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Simulated time (s); `None` = the source's duration.
    pub duration_s: Option<f64>,
    /// Output directory for `log.csv` and the figures; `None` writes nothing.
    pub out_dir: Option<PathBuf>,
    /// Figures to draw (into `out_dir`).
    pub figures: Vec<Figure>,
    /// Title prefix of the figures.
    pub title: String,
    /// Start of the "after settle" metrics (s); the envelopes use 1 s.
    pub settle_s: f64,
}

/// What a run produced.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    pub metrics: Metrics,
    pub log: Option<PathBuf>,
    pub plots: Vec<PathBuf>,
    /// The per-tick series (for tests and studies).
    pub samples: Vec<Sample>,
    /// The path clock per tick (σ, τ), aligned with `samples`; empty for sources without one
    /// (cylinder-space sources).
    pub path_clock: Vec<TimeScaleState>,
}

/// Run `source` through the chain built from `config` on `machine` with `seed`.
pub fn run(
    config: &LoopConfig,
    machine: &Machine,
    seed: u64,
    source: &mut dyn CommandSource,
    env: &mut dyn Environment,
    options: &RunOptions,
) -> Result<RunOutcome, RunError> {
    let duration = options.duration_s.unwrap_or_else(|| source.duration_s());
    if !(duration > 0.0 && duration <= 3600.0) {
        return Err(RunError::Duration(duration));
    }
    let steps = (duration / PERIOD_S).round() as u64;
    let mut cl = ClosedLoop::new(config, machine, seed)?;
    if let Some(d) = &options.out_dir {
        std::fs::create_dir_all(d)
            .map_err(|e| RunError::Io { path: d.display().to_string(), message: e.to_string() })?;
    }
    let log_path = options.out_dir.as_ref().map(|d| d.join("log.csv"));
    let mut writer = match &log_path {
        Some(p) => {
            Some(CsvLogWriter::create(p, &[Group::Supervisor, Group::Reference, Group::TaskReference, Group::Truth])?)
        }
        None => None,
    };
    let mut samples = Vec::with_capacity(steps as usize);
    let mut path_clock = Vec::new();
    let mut record = LogRecord::nan();
    let (mut prev_valve, mut prev_cyl, mut prev_task) =
        (ValveCommand::default(), CylinderCommand::default(), [f64::NAN; 4]);
    let mut first = true;
    let valves = machine.valves;
    let start = Instant::now();
    // a time-scaled path may need longer than its nominal duration: run on until it has been
    // played to its end (unless the caller fixed the duration), at most MAX_EXTENSION × longer
    let max_steps = if options.duration_s.is_some() { steps } else { steps * MAX_EXTENSION };
    let mut k = 0u64;
    while k < steps || (k < max_steps && !source.complete(k as f64 * PERIOD_S)) {
        k += 1;
        let s = *cl.step(source, env);
        if let Some(w) = writer.as_mut() {
            record.time_s = s.time_s;
            record.inputs = s.applied;
            record.sensors = s.sensors;
            record.truth = s.truth;
            if first {
                record.valve = LogRecord::nan().valve;
                record.reference = LogRecord::nan().reference;
                record.task_reference = [f64::NAN; 4];
            } else {
                record.valve = prev_valve;
                record.reference = prev_cyl;
                record.task_reference = prev_task;
            }
            w.write(&record)?;
        }
        first = false;
        prev_valve = s.valve;
        prev_cyl = s.cylinder;
        prev_task = if s.through_planner { s.haptic.task_position } else { [f64::NAN; 4] };
        samples.push(sample_of(&cl, &s, source.at_rest(s.time_s), &valves));
        if let Some(ts) = source.time_scale(s.time_s) {
            path_clock.push(ts);
        }
    }
    let steps = k;
    let wall = start.elapsed().as_secs_f64();
    if let Some(w) = writer.as_mut() {
        w.flush()?;
    }
    let dead_band = std::array::from_fn(|i| valves[i].dead_band_m);
    let mut m = metrics::compute(&samples, options.settle_s, dead_band, PERIOD_S);
    m.sim_seconds = steps as f64 * PERIOD_S;
    m.wall_seconds = wall;
    m.real_time_factor = m.sim_seconds / wall.max(1e-9);
    m.faults = cl.faults();
    if let (Some(last), Some(t_end)) = (path_clock.last(), samples.last().map(|s| s.t)) {
        m.min_time_scale = path_clock.iter().map(|c| c.scale).fold(f64::INFINITY, f64::min);
        m.path_time_ratio = last.path_time_s / t_end;
    } else {
        m.min_time_scale = f64::NAN;
        m.path_time_ratio = f64::NAN;
    }
    let mut plots_out = Vec::new();
    if let Some(d) = &options.out_dir {
        for f in &options.figures {
            let p = d.join(f.file_name());
            plots::draw(*f, &p, &options.title, &samples)?;
            plots_out.push(p);
        }
    }
    Ok(RunOutcome { metrics: m, log: log_path, plots: plots_out, samples, path_clock })
}

fn sample_of(
    cl: &ClosedLoop,
    s: &crate::chain::TickSamples,
    at_rest: bool,
    valves: &[henre_machine::ValveSection; 4],
) -> Sample {
    let f = &s.sensors;
    let v = &s.valve;
    let internals = cl.plant.internals();
    let machine = &cl.machine;
    let (x_ref, x_meas) = if s.through_planner {
        (s.haptic.task_position, cl.planner.trace().measured_pose)
    } else {
        ([f64::NAN; 4], [f64::NAN; 4])
    };
    // r–z task velocities: commanded (v*_dc mapped at the measured pose), achieved (truth)
    let mut v_cmd = [0.0; 2];
    if let Ok(q) = machine.joints_from_actuators(&f.position) {
        let jac = machine.jacobian(&q, ControlPoint::Proximal);
        let w = machine.joint_rates_from_actuator_rates(&q, &v.v_dc_star);
        let tv = jac.task_velocity(&w);
        v_cmd = [tv[1], tv[2]];
    }
    let qt = s.truth.joint_position;
    let ta = machine.jacobian(&qt, ControlPoint::Proximal).task_velocity(&s.truth.joint_velocity);
    let v_ach = [ta[1], ta[2]].map(|x: f64| if x.is_finite() { x } else { 0.0 });
    let h: &HapticCommand = &s.haptic;
    Sample {
        t: s.time_s,
        x_ref,
        x_meas,
        y: f.position,
        y_d: s.cylinder.position,
        v_d: s.cylinder.velocity,
        mode: s.cylinder.mode,
        p_s: f.supply_pressure_pa,
        p_ls: f.load_sense_pressure_pa,
        p_c: f.cap_pressure_pa,
        p_r: f.rod_pressure_pa,
        p_sd_raw: v.p_sd_raw_pa,
        p_sd_mwmf: v.p_sd_mwmf_pa,
        gamma: v.gamma,
        q_pump: f.pump_flow_m3s,
        q_req: cl.supervisor.trace().q_req_m3s,
        q_cmd: v.flow_command_m3s,
        q_act: internals.actuator_flow_m3s,
        q_bypass: internals.bypass_flow_m3s,
        u: s.inputs.spool_voltage,
        spool_cmd: std::array::from_fn(|i| valves[i].spool_from_voltage(v.spool_voltage[i])),
        spool: f.spool_position_m,
        v_star: v.v_dc_star,
        v_cmd_rz: v_cmd,
        v_ach_rz: v_ach,
        v_ref_rz: if s.through_planner { [h.task_velocity[1], h.task_velocity[2]] } else { [0.0; 2] },
        at_rest,
        through_planner: s.through_planner,
    }
}

/// The file a figure is written to.
pub fn figure_path(dir: &Path, f: Figure) -> PathBuf {
    dir.join(f.file_name())
}
