//! Closed-loop replay (DESIGN §4 step 1, second view): the logged per-actuator references
//! (`y_d*`, `v_d*`, `mode*`) go through the same supervisor and valve-io gate into the
//! simulator, from the log's first measured pose, without any re-initialisation — what a user
//! sees when the simulator runs the same job as the machine (Fig. 6.4–6.6).

use std::path::{Path, PathBuf};

use henre_closed_loop::source::{CommandSource, SourceCommand};
use henre_closed_loop::{ClosedLoop, LoopConfig};
use henre_machine::Machine;
use henre_shared_types::{CylinderCommand, CylinderMode, HapticFeedback, SampleHeader, SensorFrame, ServiceId};
use henre_sim_plant::{Effects, NoEnvironment};

use crate::GapError;
use crate::data::Trace;
use crate::diagnose::DiagnoseOptions;
use crate::replay::sim_config;

/// Replays the logged references (zero-order hold between rows).
struct LoggedReference<'a> {
    t: &'a [f64],
    reference: &'a [CylinderCommand],
    row: usize,
}

impl CommandSource for LoggedReference<'_> {
    fn name(&self) -> &str {
        "logged-reference"
    }
    fn duration_s(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }
    fn command(&mut self, t_s: f64, _s: &SensorFrame, _f: &HapticFeedback) -> SourceCommand {
        while self.row + 1 < self.t.len() && self.t[self.row + 1] <= t_s + 1e-9 {
            self.row += 1;
        }
        let mut c = self.reference[self.row];
        c.header = SampleHeader::new(ServiceId::Planner);
        for i in 0..4 {
            if !(c.position[i].is_finite() && c.velocity[i].is_finite()) {
                c.mode[i] = CylinderMode::Hold as u32;
                c.position[i] = if c.position[i].is_finite() { c.position[i] } else { 0.0 };
                c.velocity[i] = 0.0;
            }
        }
        SourceCommand::Cylinder(c)
    }
}

/// Positions of the closed-loop replays and their errors.
#[derive(Clone, Debug)]
pub struct ClosedView {
    pub t: Vec<f64>,
    pub measured: Vec<[f64; 4]>,
    pub before: Vec<[f64; 4]>,
    pub after: Vec<[f64; 4]>,
    /// RMS position error per actuator (rad, m): simulator as given, with the chosen effects.
    pub rms_before: [f64; 4],
    pub rms_after: [f64; 4],
    pub summary: String,
}

fn run_one(
    trace: &Trace,
    opts: &DiagnoseOptions,
    effects: &Effects,
    machine: &Machine,
) -> Result<Vec<[f64; 4]>, GapError> {
    let reference = trace.reference.as_ref().ok_or_else(|| GapError::Input("no reference columns".into()))?;
    let mut plant = sim_config(&opts.sim, effects);
    plant.initial.actuators = Some(trace.sensors[0].position);
    let config = LoopConfig { plant, ..LoopConfig::default() };
    let mut cl = ClosedLoop::new(&config, machine, 0).map_err(|e| GapError::Sim(e.to_string()))?;
    let mut src = LoggedReference { t: &trace.t, reference, row: 0 };
    let mut env = NoEnvironment;
    let mut out = Vec::with_capacity(trace.len());
    let mut tick = 0u64;
    for k in 0..trace.len() {
        while tick < trace.tick[k] {
            cl.step(&mut src, &mut env);
            tick += 1;
        }
        out.push(if tick == 0 { trace.sensors[0].position } else { cl.last().sensors.position });
    }
    Ok(out)
}

/// Runs the closed-loop view; `None` when the log has no references.
pub fn closed_view(
    trace: &Trace,
    opts: &DiagnoseOptions,
    after: &Effects,
    machine: &Machine,
) -> Result<Option<ClosedView>, GapError> {
    if trace.reference.is_none() {
        return Ok(None);
    }
    let before = run_one(trace, opts, &opts.sim_effects, machine)?;
    let aft = run_one(trace, opts, after, machine)?;
    let measured: Vec<[f64; 4]> = trace.sensors.iter().map(|f| f.position).collect();
    let rms = |s: &[[f64; 4]]| -> [f64; 4] {
        std::array::from_fn(|i| {
            let (mut e, mut n) = (0.0, 0.0);
            for (a, b) in s.iter().zip(&measured) {
                let d = a[i] - b[i];
                if d.is_finite() {
                    e += d * d;
                    n += 1.0;
                }
            }
            if n > 0.0 { (e / n).sqrt() } else { f64::NAN }
        })
    };
    let (rb, ra) = (rms(&before), rms(&aft));
    let names = ["swing (mrad)", "boom (mm)", "stick (mm)", "bucket (mm)"];
    let rows: Vec<String> = (0..4).map(|i| format!("{}: {:.1} → {:.1}", names[i], 1e3 * rb[i], 1e3 * ra[i])).collect();
    let summary = format!(
        "The logged references through the same supervisor into the simulator, from the first measured pose, no re-initialisation. RMS position error, simulator as given → with the chosen effects: {}.",
        rows.join("; ")
    );
    Ok(Some(ClosedView { t: trace.t.clone(), measured, before, after: aft, rms_before: rb, rms_after: ra, summary }))
}

/// `closed_loop.png`: measured vs closed-loop simulated positions.
pub fn plot(v: &ClosedView, dir: &Path) -> Result<Option<PathBuf>, GapError> {
    use henre_plot::{Panel, Series, panels_png};
    let names = ["swing θ1", "boom y2", "stick y3", "bucket y4"];
    let units = ["rad", "m", "m", "m"];
    let col = |s: &[[f64; 4]], i: usize| -> Vec<f64> { s.iter().map(|r| r[i]).collect() };
    let data: Vec<[Vec<f64>; 3]> = (0..4).map(|i| [col(&v.measured, i), col(&v.before, i), col(&v.after, i)]).collect();
    let panels: Vec<Panel> = (0..4)
        .map(|i| {
            Panel::new(
                names[i],
                units[i],
                vec![
                    Series::line("measured", &v.t, &data[i][0]),
                    Series::dashed("sim as given", &v.t, &data[i][1]),
                    Series::line("sim + chosen effects", &v.t, &data[i][2]),
                ],
            )
        })
        .collect();
    let p = dir.join("closed_loop.png");
    panels_png(&p, "Closed-loop replay of the logged references (held-out log)", "time (s)", &panels, 1100, 220)
        .map_err(|e| GapError::Plot(e.to_string()))?;
    Ok(Some(p))
}
