//! Bucket force from pressures on a simulated plant, where the truth is known (thesis Ch. 5,
//! SPEC §5): the identification runs of [`henre_force::IdentPlan`] executed through the
//! in-process chain (supervisor → valve-io gate → plant, planner bypassed: the plan is a
//! cylinder-space reference), sequential and concurrent LLS (Tables 5.1–5.2) against the
//! plant's true parameters, and then the online estimate F̂_e in the planner during scripted
//! digging in soil, compared with the load cell and the true wrench along and across the
//! direction of motion (Fig. 5.7–5.8).
//!
//! The plant's true Eq. 5.3 parameters ([`plant_truth`]) are the machine file's mass
//! properties and the plant's `friction` effect (values for the boom, scaled by cap area for
//! stick and bucket). The plant also has Coulomb + Stribeck friction, which Eq. 5.3 does not
//! model (the thesis leaves it out: not orthogonal enough to gravity) — part of what the MSE
//! shows.

use std::time::Instant;

use henre_closed_loop::{ClosedLoop, LoopConfig, LoopError, SourceCommand};
use henre_force::{
    ArmJoint, ForceError, ForceParams, FrictionParams, IdentPlan, IdentPlanConfig, IdentTick, Identification,
    LlsMethod, LoadCell, ParameterRow, SegmentConfig, Window, identify, mse_per_dof, parameter_table,
    samples_from_windows, segment_windows,
};
use henre_machine::{ControlPoint, CylinderId, Machine};
use henre_planner::PlannerConfig;
use henre_runlog::csv::{CsvLogWriter, LogRecord, RunLog};
use henre_shared_types::{HapticCommand, MotionMode, SampleHeader, ServiceId, haptic_flags};
use henre_sim_plant::dig::{DigParams, DigScript, start_actuators};
use henre_sim_plant::soil::{Soil, SoilConfig};
use henre_sim_plant::{EffectId, Effects, NoEnvironment, PlantConfig};
use serde::Serialize;

/// Errors of the identification study.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error(transparent)]
    Force(#[from] ForceError),
    #[error("plant effects: {0}")]
    Effects(String),
    #[error("dig script: {0}")]
    Dig(String),
    #[error("soil: {0}")]
    Soil(String),
    #[error("run log: {0}")]
    Log(String),
}

/// Where the constant-speed windows come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WindowSource {
    /// The plan's exact windows (trimmed).
    Plan,
    /// Found in the log by [`segment_windows`] (as for a recorded log without a plan).
    Segmented,
}

/// The true Eq. 5.3 parameters of a plant: mass properties of the machine file, friction of the
/// plant's `friction` effect (zero when it is off).
pub fn plant_truth(machine: &Machine, effects: &Effects) -> Result<ForceParams, IdentifyError> {
    let mut fr = [FrictionParams::default(); 3];
    if effects.is_on(EffectId::Friction) {
        let g = |n: &str| effects.param(EffectId::Friction, n).map_err(|e| IdentifyError::Effects(e.to_string()));
        let base = FrictionParams {
            bv_extend_ns_m: g("bv_extend_ns_m")?,
            bv_retract_ns_m: g("bv_retract_ns_m")?,
            bq_extend_ns2_m2: g("bq_extend_ns2_m2")?,
            bq_retract_ns2_m2: g("bq_retract_ns2_m2")?,
        };
        let boom = machine.cylinder(CylinderId::Boom).cap_area_m2;
        for (i, id) in [CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket].into_iter().enumerate() {
            fr[i] = base.scaled(machine.cylinder(id).cap_area_m2 / boom);
        }
    }
    let mut p = ForceParams::from_machine(machine, fr);
    p.description = format!("true values of the simulated plant ({} friction effect)", machine.name);
    Ok(p)
}

/// One identification run's log.
pub struct IdentRun {
    pub plan: IdentPlan,
    pub ticks: Vec<IdentTick>,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub truth: ForceParams,
    pub loop_faults: henre_closed_loop::LoopFaults,
}

/// Execute the identification plan on the plant in process (planner bypassed).
pub fn run_plan(
    machine: &Machine,
    plant: &PlantConfig,
    plan_cfg: &IdentPlanConfig,
    seed: u64,
) -> Result<IdentRun, IdentifyError> {
    let plan = IdentPlan::new(machine, plan_cfg)?;
    let mut plant = plant.clone();
    plant.initial.actuators = Some(plan.reference(0.0).position);
    let cfg = LoopConfig { plant, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&cfg, machine, seed)?;
    let truth = plant_truth(machine, cl.plant.effects())?;
    let steps = (plan.duration_s() / henre_closed_loop::chain::PERIOD_S).ceil() as u64;
    let mut ticks = Vec::with_capacity(steps as usize);
    let mut env = NoEnvironment;
    let start = Instant::now();
    for _ in 0..steps {
        let mut cmd = |t: f64, _: &_, _: &_| SourceCommand::Cylinder(plan.command(t));
        let s = cl.step_with(&mut cmd, &mut env);
        ticks.push(IdentTick {
            time_s: s.time_s,
            position: s.sensors.position,
            cap_pressure_pa: s.sensors.cap_pressure_pa,
            rod_pressure_pa: s.sensors.rod_pressure_pa,
        });
    }
    Ok(IdentRun {
        sim_seconds: steps as f64 * henre_closed_loop::chain::PERIOD_S,
        wall_seconds: start.elapsed().as_secs_f64(),
        plan,
        ticks,
        truth,
        loop_faults: cl.faults(),
    })
}

/// Tables 5.1–5.2 from one run.
#[derive(Clone, Debug, Serialize)]
pub struct IdentTables {
    pub windows: WindowSource,
    pub window_count: usize,
    /// Samples per DOF `[boom, stick, bucket]`.
    pub samples: [usize; 3],
    /// Table 5.1: MSE of F̂_hydr per DOF `[boom, stick, bucket]` (N²), each method, and of
    /// the true parameters on the same samples (what Eq. 5.3 cannot explain: Coulomb,
    /// dynamics, noise).
    pub mse_sequential_n2: [f64; 3],
    pub mse_concurrent_n2: [f64; 3],
    pub mse_truth_n2: Option<[f64; 3]>,
    /// Table 5.2.
    pub parameters: Vec<ParameterRow>,
    #[serde(skip)]
    pub sequential: ForceParams,
    #[serde(skip)]
    pub concurrent: ForceParams,
    pub unidentified: Vec<String>,
}

/// Fit both LLS variants to the run.
pub fn fit(
    machine: &Machine,
    run: &IdentRun,
    windows: WindowSource,
    seg: &SegmentConfig,
) -> Result<IdentTables, IdentifyError> {
    let w = match windows {
        WindowSource::Plan => run.plan.windows(),
        WindowSource::Segmented => segment_windows(&run.ticks, seg),
    };
    fit_ticks(machine, &run.ticks, &w, windows, Some(&run.truth), seg)
}

/// Fit both LLS variants to the windows `w` of a log (`truth` when known).
pub fn fit_ticks(
    machine: &Machine,
    ticks: &[IdentTick],
    w: &[Window],
    windows: WindowSource,
    truth: Option<&ForceParams>,
    seg: &SegmentConfig,
) -> Result<IdentTables, IdentifyError> {
    let samples = samples_from_windows(machine, ticks, w, seg);
    let seq: Identification = identify(&samples, LlsMethod::Sequential)?;
    let con: Identification = identify(&samples, LlsMethod::Concurrent)?;
    let mut unidentified = seq.unidentified.clone();
    unidentified.extend(con.unidentified.iter().cloned());
    let mut sp = seq.params.clone();
    sp.description = format!("sequential LLS on {} constant-speed windows", w.len());
    let mut cp = con.params.clone();
    cp.description = format!("concurrent LLS on {} constant-speed windows", w.len());
    Ok(IdentTables {
        windows,
        window_count: w.len(),
        samples: seq.samples,
        mse_sequential_n2: seq.mse_n2,
        mse_concurrent_n2: con.mse_n2,
        mse_truth_n2: truth.map(|t| mse_per_dof(t, &samples)),
        parameters: parameter_table(&seq.params, &con.params, truth),
        sequential: sp,
        concurrent: cp,
        unidentified,
    })
}

/// The identification channels of a CSV run log (docs/runlog.md): time, positions, pressures.
pub fn ticks_from_log(log: &RunLog) -> Result<Vec<IdentTick>, IdentifyError> {
    log.require(&[
        "time_s",
        "theta1_rad",
        "y2_m",
        "y3_m",
        "y4_m",
        "p_c2_pa",
        "p_c3_pa",
        "p_c4_pa",
        "p_r2_pa",
        "p_r3_pa",
        "p_r4_pa",
    ])
    .map_err(|e| IdentifyError::Log(e.to_string()))?;
    Ok(log
        .records
        .iter()
        .map(|r| IdentTick {
            time_s: r.time_s,
            position: r.sensors.position,
            cap_pressure_pa: r.sensors.cap_pressure_pa,
            rod_pressure_pa: r.sensors.rod_pressure_pa,
        })
        .collect())
}

/// Write the identification channels of a run as a CSV run log (the other sensor columns NaN).
pub fn write_ticks_log(path: &std::path::Path, ticks: &[IdentTick]) -> Result<(), IdentifyError> {
    let err = |e: henre_runlog::csv::RunLogError| IdentifyError::Log(e.to_string());
    let mut w = CsvLogWriter::create(path, &[]).map_err(err)?;
    let mut rec = LogRecord::nan();
    rec.sensors.valid = henre_shared_types::sensor_bits::POSITION
        | henre_shared_types::sensor_bits::CAP_PRESSURE
        | henre_shared_types::sensor_bits::ROD_PRESSURE;
    for t in ticks {
        rec.time_s = t.time_s;
        rec.sensors.position = t.position;
        rec.sensors.cap_pressure_pa = t.cap_pressure_pa;
        rec.sensors.rod_pressure_pa = t.rod_pressure_pa;
        w.write(&rec).map_err(err)?;
    }
    w.flush().map_err(err)
}

/// Agreement of one force source with the reference along and across the motion.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct AxisAgreement {
    /// RMS of (estimate − reference) projected on the axis (N).
    pub rms_error_n: f64,
    /// RMS of the reference projected on the axis (N).
    pub rms_reference_n: f64,
    /// rms_error / rms_reference.
    pub relative_error: f64,
    /// Pearson correlation of the two projections.
    pub correlation: f64,
}

/// F̂_e against the reference during digging (Fig. 5.7–5.8).
#[derive(Clone, Debug, Serialize)]
pub struct DigComparison {
    pub sim_seconds: f64,
    /// Ticks used: bucket in soil, tip speed ≥ `min_speed_m_s`, load cell not saturated.
    pub samples: usize,
    /// Ticks left out because a load-cell reading was at the end of its range.
    pub load_cell_saturated: usize,
    pub min_speed_m_s: f64,
    /// Pressure estimate vs the true wrench of the soil on the bucket.
    pub along_motion: AxisAgreement,
    pub across_motion: AxisAgreement,
    /// The load cell (the plant's stick-frame readings, bucket weight removed) vs the true wrench:
    /// how good the reference the thesis had is.
    pub load_cell_along: AxisAgreement,
    pub load_cell_across: AxisAgreement,
    /// Pressure estimate vs the load cell (the thesis's comparison).
    pub estimate_vs_load_cell_along: AxisAgreement,
    pub estimate_vs_load_cell_across: AxisAgreement,
    /// Series for the figure (every 10th tick): t, F̂_e, load cell, truth (r, z), along/across.
    #[serde(skip)]
    pub series: DigSeries,
}

#[derive(Clone, Debug, Default)]
pub struct DigSeries {
    pub t: Vec<f64>,
    pub estimate: [Vec<f64>; 2],
    pub load_cell: [Vec<f64>; 2],
    pub truth: [Vec<f64>; 2],
    pub est_along: Vec<f64>,
    pub true_along: Vec<f64>,
    pub est_across: Vec<f64>,
    pub true_across: Vec<f64>,
}

#[derive(Default)]
struct Acc {
    n: f64,
    se: f64,
    sr: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
}

impl Acc {
    fn add(&mut self, est: f64, reference: f64) {
        self.n += 1.0;
        self.se += (est - reference).powi(2);
        self.sr += reference * reference;
        self.sx += est;
        self.sy += reference;
        self.sxx += est * est;
        self.syy += reference * reference;
        self.sxy += est * reference;
    }
    fn done(&self) -> AxisAgreement {
        if self.n < 2.0 {
            return AxisAgreement::default();
        }
        let rms_e = (self.se / self.n).sqrt();
        let rms_r = (self.sr / self.n).sqrt();
        let cov = self.sxy / self.n - self.sx * self.sy / (self.n * self.n);
        let vx = self.sxx / self.n - (self.sx / self.n).powi(2);
        let vy = self.syy / self.n - (self.sy / self.n).powi(2);
        AxisAgreement {
            rms_error_n: rms_e,
            rms_reference_n: rms_r,
            relative_error: rms_e / rms_r.max(1e-9),
            correlation: cov / (vx * vy).sqrt().max(1e-12),
        }
    }
}

/// A load-cell reading this large is taken as saturated (the plant quantises them to ±20 kN).
pub const LOAD_CELL_SATURATION_N: f64 = 19_900.0;

/// Scripted digging (the plant's dig script as the handle, tip control, position mode) in soil
/// through planner → supervisor → gate → plant, with the planner's estimator using `params`.
pub fn compare_while_digging(
    machine: &Machine,
    plant: &PlantConfig,
    params: &ForceParams,
    seed: u64,
    duration_s: f64,
    min_speed_m_s: f64,
) -> Result<DigComparison, IdentifyError> {
    let dig = DigParams::default();
    let mut plant = plant.clone();
    plant.initial.actuators = Some(start_actuators(machine, &dig).map_err(|e| IdentifyError::Dig(e.to_string()))?);
    let planner = PlannerConfig { force_params: Some(params.clone()), ..PlannerConfig::default() };
    let cfg = LoopConfig { plant, planner, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&cfg, machine, seed)?;
    let mut soil = Soil::new(&SoilConfig::default(), machine).map_err(|e| IdentifyError::Soil(e.to_string()))?;
    let mut script = DigScript::new(&dig, &soil);
    let lc = LoadCell::new(machine);
    let steps = (duration_s / henre_closed_loop::chain::PERIOD_S).round() as u64;
    let (mut a_est, mut c_est, mut a_lc, mut c_lc, mut a_el, mut c_el) =
        (Acc::default(), Acc::default(), Acc::default(), Acc::default(), Acc::default(), Acc::default());
    let mut series = DigSeries::default();
    let mut used = 0usize;
    let mut saturated = 0usize;
    for k in 0..steps {
        let t = k as f64 * henre_closed_loop::chain::PERIOD_S;
        script.update(t, &soil);
        let x = script.target(t + henre_closed_loop::chain::PERIOD_S).to_array();
        let x2 = script.target(t + 2.0 * henre_closed_loop::chain::PERIOD_S).to_array();
        let v: [f64; 4] = std::array::from_fn(|i| (x2[i] - x[i]) / henre_closed_loop::chain::PERIOD_S);
        let h = HapticCommand {
            header: SampleHeader::new(ServiceId::Haptic),
            task_position: x,
            task_velocity: v,
            mode: MotionMode::Position as u32,
            flags: haptic_flags::ENGAGED | haptic_flags::DISTAL,
            ..HapticCommand::default()
        };
        let mut cmd = |_: f64, _: &_, _: &_| SourceCommand::Task(h);
        let s = *cl.step_with(&mut cmd, &mut soil);
        let tr = cl.planner.trace();
        if !tr.estimate_valid || s.truth.soil_contact == 0 {
            continue;
        }
        // direction of motion of the tip (truth) in r–z
        let q = s.truth.joint_position;
        let tv = machine.jacobian(&q, ControlPoint::Distal).task_velocity(&s.truth.joint_velocity);
        let speed = tv[1].hypot(tv[2]);
        if !(speed >= min_speed_m_s) {
            continue;
        }
        let along = [tv[1] / speed, tv[2] / speed];
        let across = [-along[1], along[0]];
        let est = tr.force_estimate;
        let truth = s.truth.bucket_force;
        // load cell (the plant's stick-frame readings), bucket weight removed; a reading at the
        // end of its range (±20 kN in the plant) is saturated and not a reference
        if s.sensors.load_cell_n.iter().any(|v| v.abs() >= LOAD_CELL_SATURATION_N) {
            saturated += 1;
            continue;
        }
        let Some(cell) = lc.stick_frame_force(&tr.measured_joints, &s.sensors.load_cell_n) else { continue };
        let dot = |f: &[f64], u: [f64; 2]| f[0] * u[0] + f[1] * u[1];
        a_est.add(dot(&est, along), dot(&truth, along));
        c_est.add(dot(&est, across), dot(&truth, across));
        a_lc.add(dot(&cell, along), dot(&truth, along));
        c_lc.add(dot(&cell, across), dot(&truth, across));
        a_el.add(dot(&est, along), dot(&cell, along));
        c_el.add(dot(&est, across), dot(&cell, across));
        used += 1;
        if k % 10 == 0 {
            series.t.push(t);
            for i in 0..2 {
                series.estimate[i].push(est[i]);
                series.load_cell[i].push(cell[i]);
                series.truth[i].push(truth[i]);
            }
            series.est_along.push(dot(&est, along));
            series.true_along.push(dot(&truth, along));
            series.est_across.push(dot(&est, across));
            series.true_across.push(dot(&truth, across));
        }
    }
    Ok(DigComparison {
        sim_seconds: steps as f64 * henre_closed_loop::chain::PERIOD_S,
        samples: used,
        load_cell_saturated: saturated,
        min_speed_m_s,
        along_motion: a_est.done(),
        across_motion: c_est.done(),
        load_cell_along: a_lc.done(),
        load_cell_across: c_lc.done(),
        estimate_vs_load_cell_along: a_el.done(),
        estimate_vs_load_cell_across: c_el.done(),
        series,
    })
}

/// Which joints the identification covers, for reports.
pub fn joint_names() -> [&'static str; 3] {
    [ArmJoint::Boom.name(), ArmJoint::Stick.name(), ArmJoint::Bucket.name()]
}
