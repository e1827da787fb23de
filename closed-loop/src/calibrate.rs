//! `henre calibrate relief` in process: the supervisor crate's [`ReliefCalibration`] sweep
//! (V_p × bypass flow, §4.3.4, Fig. 4.13–4.14) driven through the same valve-io gate and
//! `PlantInputs` interface as every other run (it stands in for the supervisor process, as it
//! would on a real machine), then the fit ([`ReliefMap::fit_with_holdout`]) with its held-out
//! error, and a figure of the measured points and the fitted map laid out like Fig. 4.14.

use std::path::Path;

use henre_machine::Machine;
use henre_plot::{Series, xy_png};
use henre_sim_plant::{NoEnvironment, PlantConfig, Regulator};
use henre_supervisor::relief_calibration::{CalibrationPlan, PlanError, ReliefCalibration};
use henre_supervisor::relief_map::{FitReport, ReliefMapError};
use henre_supervisor::{ReliefGrid, ReliefMap, ReliefPoint};

use crate::chain::{ClosedLoop, LoopConfig, LoopError};

/// Errors of a calibration run.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Loop(#[from] LoopError),
    #[error(transparent)]
    Fit(#[from] ReliefMapError),
    #[error("plot: {0}")]
    Plot(#[from] henre_plot::PlotError),
}

/// What a calibration produced.
#[derive(Clone, Debug)]
pub struct CalibrationOutcome {
    pub points: Vec<ReliefPoint>,
    pub map: ReliefMap,
    pub report: FitReport,
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub skipped_points: usize,
    /// Measured points below [`FIT_MIN_BYPASS_FRACTION`] · Q_min, not fitted.
    pub excluded_low_bypass: usize,
    pub fit_min_bypass_m3s: f64,
}

/// Every `HOLDOUT_EVERY`-th fitted point is held out of the fit.
pub const HOLDOUT_EVERY: usize = 5;

/// Points with a bypass flow below this fraction of the regulating flow Q_min are measured and
/// plotted but not fitted. There the relief valve barely opens and does not regulate: P_s is
/// set by the loads the diverted flow meets, not by (V_p, Q_bypass) — on the hifi plant at
/// V_p = 10 V, 3.8 L/min of bypass gave 12.0 MPa and 4.3 L/min gave 6.6 MPa — and fitting those
/// points bends the lattice cells next to Q_min, the only bypass flow the supervisor inverts
/// the map at (§4.3.4). Measured on the default sweep (seed 1): fitting everything gave a
/// held-out error of 632 kPa RMS on the points at Q ≥ Q_min, fitting Q ≥ Q_min/2 gave 12 kPa.
pub const FIT_MIN_BYPASS_FRACTION: f64 = 0.5;

/// Sweep `plan` on a plant built from `plant` (its regulator is set to the electro-proportional
/// relief that is being calibrated) and fit the map.
pub fn calibrate_relief(
    plant: &PlantConfig,
    machine: &Machine,
    seed: u64,
    plan: &CalibrationPlan,
) -> Result<CalibrationOutcome, CalibrationError> {
    let mut plant = plant.clone();
    plant.regulator = Regulator::ElectroProportional;
    let cfg = LoopConfig { plant, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&cfg, machine, seed)?;
    let mut cal = ReliefCalibration::new(plan, machine)?;
    let start = std::time::Instant::now();
    let mut env = NoEnvironment;
    // one extra tick per point boundary is harmless; bound the loop by the plan's length
    let max_ticks = (plan.duration_s() / plan.period_s).ceil() as u64 + 10;
    let mut ticks = 0;
    while !cal.finished() && ticks < max_ticks {
        cl.step_valve(&mut |t, f| cal.step(t, f), &mut env);
        ticks += 1;
    }
    let wall = start.elapsed().as_secs_f64();
    let points = cal.points().to_vec();
    let q_min = machine.hydraulics.relief_regulating_flow_m3s;
    let fit_min = FIT_MIN_BYPASS_FRACTION * q_min;
    let fitted: Vec<ReliefPoint> = points.iter().copied().filter(|p| p.bypass_m3s >= fit_min).collect();
    let (map, report) = ReliefMap::fit_with_holdout(&fitted, &ReliefGrid::default(), HOLDOUT_EVERY, q_min)?;
    Ok(CalibrationOutcome {
        excluded_low_bypass: points.len() - fitted.len(),
        fit_min_bypass_m3s: fit_min,
        points,
        map,
        report,
        sim_seconds: ticks as f64 * plan.period_s,
        wall_seconds: wall,
        skipped_points: cal.skipped_points(),
    })
}

/// One voltage's measured points and fitted curve: (label, Q, P, label, Q, P).
type Curves = (String, Vec<f64>, Vec<f64>, String, Vec<f64>, Vec<f64>);

/// P_s over Q_bypass per V_p (Fig. 4.14): the measured points and the fitted map's curves.
pub fn plot_calibration(path: &Path, title: &str, out: &CalibrationOutcome) -> Result<(), CalibrationError> {
    let lpm = 60_000.0;
    let mut voltages: Vec<f64> = out.points.iter().map(|p| p.voltage_v).collect();
    voltages.sort_by(f64::total_cmp);
    voltages.dedup();
    // the thesis's curves (3, 5, 7, 10 V and 2 V) if swept, else up to five spread over the sweep
    let preferred: Vec<f64> = voltages.iter().copied().filter(|v| [2.0, 3.0, 5.0, 7.0, 10.0].contains(v)).collect();
    let shown: Vec<f64> = if preferred.len() >= 3 || voltages.len() <= 5 {
        if preferred.len() >= 3 { preferred } else { voltages.clone() }
    } else {
        (0..5).map(|k| voltages[k * (voltages.len() - 1) / 4]).collect()
    };
    let q_max = out.map.bypass_nodes_m3s.last().copied().unwrap_or(35.0 / lpm);
    let mut data: Vec<Curves> = Vec::new();
    for &v in &shown {
        let (px, py): (Vec<f64>, Vec<f64>) =
            out.points.iter().filter(|p| p.voltage_v == v).map(|p| (p.bypass_m3s * lpm, p.pressure_pa * 1e-6)).unzip();
        let (fx, fy): (Vec<f64>, Vec<f64>) = (0..=70)
            .map(|k| {
                let q = q_max * k as f64 / 70.0;
                (q * lpm, out.map.pressure_pa(v, q) * 1e-6)
            })
            .unzip();
        data.push((format!("V_p = {v} V measured"), px, py, format!("V_p = {v} V map"), fx, fy));
    }
    let mut series = Vec::new();
    for d in &data {
        series.push(Series::points(&d.0, &d.1, &d.2));
        series.push(Series::line(&d.3, &d.4, &d.5));
    }
    xy_png(path, title, "Q_bypass (L/min)", "P_s (MPa)", &series, (1000, 650), false)?;
    Ok(())
}
