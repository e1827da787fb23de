//! The in-process open-loop batch runner: drives a [`Plant`] with a [`Schedule`] at 1 kHz,
//! writes the CSV run log (docs/runlog.md: commands, measurements and truth of every tick) and
//! a PNG laid out like Fig. 4.15–4.20 (cylinder positions, pressures, flows, spools over time).
//! Also the step-size convergence study of the dynamic structure ([`convergence_study`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use henre_plot::{Panel, Series, panels_png};
use henre_runlog::csv::{CsvLogWriter, Group, LogRecord, RunLogError};
use henre_shared_types::{PlantInputs, SampleHeader, ServiceId, Stamper};

use crate::environment::Environment;
use crate::plant::{FaultCounters, Plant, TICK_S};
use crate::scenario::Schedule;

/// Errors of a batch run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Log(#[from] RunLogError),
    #[error("plot: {0}")]
    Plot(#[from] henre_plot::PlotError),
    #[error("duration {0} s is not in (0, 86400]")]
    Duration(f64),
}

/// What to run and where to write.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub duration_s: f64,
    /// CSV log path (`None`: no log).
    pub log: Option<PathBuf>,
    /// PNG plot path (`None`: no plot).
    pub plot: Option<PathBuf>,
    /// Title of the plot.
    pub title: String,
    /// The safety enable (watchdog half of the relay) held for the whole run.
    pub safety_enable: bool,
}

/// The result of a batch run.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub steps: u64,
    pub log: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    pub faults: FaultCounters,
    /// Final true actuator positions `[θ1, y2, y3, y4]`.
    pub final_actuators: [f64; 4],
    /// Lowest and highest supply pressure seen (Pa).
    pub supply_pressure_range_pa: (f64, f64),
}

/// Samples kept for the plot (every `PLOT_EVERY` ticks).
const PLOT_EVERY: u64 = 5;

#[derive(Default)]
struct PlotData {
    t: Vec<f64>,
    y: [Vec<f64>; 4],
    p: [Vec<f64>; 10],
    q: [Vec<f64>; 6],
    x: [Vec<f64>; 4],
}

/// Runs `schedule` on `plant` for `options.duration_s`.
pub fn run_open_loop(
    plant: &mut Plant,
    schedule: &Schedule,
    env: &mut dyn Environment,
    options: &RunOptions,
) -> Result<RunSummary, RunError> {
    if !(options.duration_s > 0.0 && options.duration_s <= 86_400.0) {
        return Err(RunError::Duration(options.duration_s));
    }
    let steps = (options.duration_s / TICK_S).round() as u64;
    let mut writer = match &options.log {
        Some(p) => Some(CsvLogWriter::create(p, &[Group::Truth])?),
        None => None,
    };
    let mut plot = PlotData::default();
    let mut stamp_in = Stamper::new(ServiceId::ValveIo);
    let mut stamp_out = Stamper::new(ServiceId::SimPlant);
    let mut record = LogRecord::nan();
    let mut p_range = (f64::INFINITY, f64::NEG_INFINITY);
    let start = Instant::now();
    for k in 0..steps {
        let t = k as f64 * TICK_S;
        let t_ns = k * 1_000_000;
        let mut inputs: PlantInputs = schedule.at(t);
        stamp_in.stamp(&mut inputs.header, k, t_ns, 0);
        let (mut sensors, mut truth) = plant.step(&inputs, options.safety_enable, env);
        let t_out = (k + 1) * 1_000_000;
        stamp_out.stamp(&mut sensors.header, k + 1, t_out, t_ns);
        truth.header = SampleHeader { ..sensors.header };
        p_range.0 = p_range.0.min(sensors.supply_pressure_pa);
        p_range.1 = p_range.1.max(sensors.supply_pressure_pa);
        if let Some(w) = writer.as_mut() {
            // one row per tick: the inputs applied during the tick and what the sensors read
            // at its end, stamped with the end time
            record.time_s = (k + 1) as f64 * TICK_S;
            record.inputs = inputs;
            record.sensors = sensors;
            record.truth = truth;
            w.write(&record)?;
        }
        if options.plot.is_some() && k % PLOT_EVERY == 0 {
            let i = plant.internals();
            plot.t.push((k + 1) as f64 * TICK_S);
            plot.y[0].push(sensors.position[0].to_degrees());
            for j in 1..4 {
                plot.y[j].push(sensors.position[j] * 100.0);
            }
            let mpa = |v: f64| v * 1e-6;
            plot.p[0].push(mpa(sensors.supply_pressure_pa));
            plot.p[1].push(mpa(sensors.load_sense_pressure_pa));
            for j in 0..4 {
                plot.p[2 + 2 * j].push(mpa(sensors.cap_pressure_pa[j]));
                plot.p[3 + 2 * j].push(mpa(sensors.rod_pressure_pa[j]));
            }
            let lpm = |v: f64| v * 60_000.0;
            plot.q[0].push(lpm(sensors.pump_flow_m3s));
            plot.q[1].push(lpm(i.bypass_flow_m3s));
            for j in 0..4 {
                plot.q[2 + j].push(lpm(i.actuator_flow_m3s[j]));
                plot.x[j].push(sensors.spool_position_m[j] * 1e3);
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    if let Some(w) = writer.as_mut() {
        w.flush()?;
    }
    if let Some(path) = &options.plot {
        write_plot(path, &options.title, &plot)?;
    }
    Ok(RunSummary {
        sim_seconds: steps as f64 * TICK_S,
        wall_seconds: wall,
        steps,
        log: options.log.clone(),
        plot: options.plot.clone(),
        faults: *plant.faults(),
        final_actuators: plant.actuators(),
        supply_pressure_range_pa: p_range,
    })
}

fn write_plot(path: &Path, title: &str, d: &PlotData) -> Result<(), RunError> {
    let t = &d.t;
    let pos = Panel::new(
        "Cylinder positions",
        "y (cm), θ1 (deg)",
        vec![
            Series::line("y2 boom", t, &d.y[1]),
            Series::line("y3 stick", t, &d.y[2]),
            Series::line("y4 bucket", t, &d.y[3]),
            Series::dashed("θ1 swing", t, &d.y[0]),
        ],
    );
    let names = ["P_s", "P_LS", "P_c1", "P_r1", "P_c2", "P_r2", "P_c3", "P_r3", "P_c4", "P_r4"];
    let mut ps: Vec<Series<'_>> = Vec::new();
    for (i, n) in names.iter().enumerate() {
        if i < 2 || d.p[i].iter().any(|v| (v - d.p[i][0]).abs() > 0.05) {
            ps.push(if i < 2 { Series::line(n, t, &d.p[i]) } else { Series::dashed(n, t, &d.p[i]) });
        }
    }
    let pressures = Panel::new("Pressures", "P (MPa)", ps);
    let flows = Panel::new(
        "Flows",
        "Q (L/min)",
        vec![
            Series::line("Q_pump (meter)", t, &d.q[0]),
            Series::dashed("Q_bypass", t, &d.q[1]),
            Series::line("Q1 swing", t, &d.q[2]),
            Series::line("Q2 boom", t, &d.q[3]),
            Series::line("Q3 stick", t, &d.q[4]),
            Series::line("Q4 bucket", t, &d.q[5]),
        ],
    );
    let spools = Panel::new(
        "Spool positions",
        "x_sp (mm)",
        vec![
            Series::line("swing", t, &d.x[0]),
            Series::line("boom", t, &d.x[1]),
            Series::line("stick", t, &d.x[2]),
            Series::line("bucket", t, &d.x[3]),
        ],
    );
    panels_png(path, title, "time (s)", &[pos, pressures, flows, spools], 1100, 260)?;
    Ok(())
}

/// One row of the step-size convergence study.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvergenceRow {
    pub substeps: u32,
    pub step_s: f64,
    /// Largest deviation from the finest run over the whole scenario.
    pub max_position_error_m: f64,
    pub max_pressure_error_pa: f64,
    /// Wall time per simulated second (s/s).
    pub wall_per_sim_s: f64,
}

/// Runs the same scenario with each sub-step count and compares to the finest (`reference`).
/// Positions are the actuator array (θ1 in rad counted as m), pressures every port and P_s.
pub fn convergence_study(
    make_plant: &dyn Fn(u32) -> Plant,
    schedule: &Schedule,
    duration_s: f64,
    substeps: &[u32],
    reference: u32,
) -> Vec<ConvergenceRow> {
    let steps = (duration_s / TICK_S).round() as usize;
    let run = |n: u32| -> (Vec<[f64; 13]>, f64) {
        let mut plant = make_plant(n);
        let mut env = crate::environment::NoEnvironment;
        let mut out = Vec::with_capacity(steps);
        let start = Instant::now();
        for k in 0..steps {
            let i = schedule.at(k as f64 * TICK_S);
            let (s, _) = plant.step(&i, true, &mut env);
            let a = plant.actuators();
            let st = plant.state();
            let mut row = [0.0; 13];
            row[..4].copy_from_slice(&a);
            row[4..8].copy_from_slice(&st.cap_pressure_pa);
            row[8..12].copy_from_slice(&st.rod_pressure_pa);
            row[12] = s.supply_pressure_pa;
            out.push(row);
        }
        (out, start.elapsed().as_secs_f64() / duration_s)
    };
    let (refr, _) = run(reference);
    substeps
        .iter()
        .map(|&n| {
            let (r, wall) = run(n);
            let (mut ep, mut epr) = (0.0f64, 0.0f64);
            for (a, b) in r.iter().zip(&refr) {
                for i in 0..4 {
                    ep = ep.max((a[i] - b[i]).abs());
                }
                for i in 4..13 {
                    epr = epr.max((a[i] - b[i]).abs());
                }
            }
            ConvergenceRow {
                substeps: n,
                step_s: TICK_S / f64::from(n),
                max_position_error_m: ep,
                max_pressure_error_pa: epr,
                wall_per_sim_s: wall,
            }
        })
        .collect()
}
