//! Figures of a closed-loop run, laid out like the thesis's (via `henre-plot`):
//!
//! - [`Figure::Tracking`] — Fig. 4.36–4.37: Δφ (°), Δr, Δz (cm), ΔY2–ΔY4 (cm) over time;
//! - [`Figure::Hydraulics`] — Fig. 4.11 / 4.15–4.20: Y and Y_d (cm), P_s / P_LS / P_c / P_r
//!   (MPa), Q_pump / Q_des / Q_com / Q_bypass (L/min) and γ;
//! - [`Figure::Pressure`] — Fig. 4.21 / 4.23: P_sd raw, P_sd after the MWMF and P_s (MPa) with
//!   the cylinder positions;
//! - [`Figure::DirectionChange`] — Fig. 4.34: cylinder position and desired (cm), spool command
//!   U (V) and measured spool (mm);
//! - [`Figure::Path`] — Fig. 4.35: reference and measured wrist path in the r–z plane (cm).

use std::path::Path;

use henre_plot::{Panel, PlotError, Series, panels_png, xy_png};

use crate::metrics::Sample;

/// A figure layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    Tracking,
    Hydraulics,
    Pressure,
    DirectionChange,
    Path,
}

impl Figure {
    pub fn file_name(self) -> &'static str {
        match self {
            Figure::Tracking => "tracking.png",
            Figure::Hydraulics => "hydraulics.png",
            Figure::Pressure => "pressure.png",
            Figure::DirectionChange => "direction.png",
            Figure::Path => "path.png",
        }
    }
}

const NAMES: [&str; 4] = ["swing", "boom", "stick", "bucket"];

/// Cylinders (boom, stick, bucket) that were commanded (position or rate mode) at some point.
fn moving(samples: &[Sample]) -> Vec<usize> {
    let hold = henre_shared_types::CylinderMode::Hold as u32;
    (1..4).filter(|&i| samples.iter().any(|s| s.mode[i] != hold)).collect()
}

fn series(samples: &[Sample], every: usize, f: impl Fn(&Sample) -> f64) -> Vec<f64> {
    samples.iter().step_by(every).map(f).collect()
}

/// Draw one figure of `samples` into `path`.
pub fn draw(fig: Figure, path: &Path, title: &str, samples: &[Sample]) -> Result<(), PlotError> {
    let every = if fig == Figure::DirectionChange { 1 } else { 5 };
    let t = series(samples, every, |s| s.t);
    let mov = moving(samples);
    match fig {
        Figure::Tracking => {
            let dphi = series(samples, every, |s| henre_machine::wrap_angle(s.x_ref[3] - s.x_meas[3]).to_degrees());
            let dr = series(samples, every, |s| (s.x_ref[1] - s.x_meas[1]) * 100.0);
            let dz = series(samples, every, |s| (s.x_ref[2] - s.x_meas[2]) * 100.0);
            let dy: Vec<Vec<f64>> = (1..4).map(|i| series(samples, every, |s| (s.y_d[i] - s.y[i]) * 100.0)).collect();
            let panels = [
                Panel::new("Δφ", "Δφ (deg)", vec![Series::line("Δφ", &t, &dphi)]).y_range(-1.5, 1.5),
                Panel::new("Δr", "Δr (cm)", vec![Series::line("Δr", &t, &dr)]).y_range(-3.0, 3.0),
                Panel::new("Δz", "Δz (cm)", vec![Series::line("Δz", &t, &dz)]).y_range(-3.0, 3.0),
                Panel::new("ΔY2 boom", "ΔY2 (cm)", vec![Series::line("ΔY2", &t, &dy[0])]).y_range(-0.75, 0.75),
                Panel::new("ΔY3 stick", "ΔY3 (cm)", vec![Series::line("ΔY3", &t, &dy[1])]).y_range(-0.75, 0.75),
                Panel::new("ΔY4 bucket", "ΔY4 (cm)", vec![Series::line("ΔY4", &t, &dy[2])]).y_range(-0.75, 0.75),
            ];
            panels_png(
                path,
                &format!("{title} — task and cylinder errors (Fig. 4.36–4.37)"),
                "time (s)",
                &panels,
                1000,
                170,
            )
        }
        Figure::Hydraulics => {
            let y: Vec<(Vec<f64>, Vec<f64>)> = mov
                .iter()
                .map(|&i| (series(samples, every, |s| s.y[i] * 100.0), series(samples, every, |s| s.y_d[i] * 100.0)))
                .collect();
            let labels: Vec<(String, String)> =
                mov.iter().map(|&i| (format!("Y{} {}", i + 1, NAMES[i]), format!("Y{}d", i + 1))).collect();
            let mut ys = Vec::new();
            for (k, (a, b)) in y.iter().enumerate() {
                ys.push(Series::line(&labels[k].0, &t, a));
                ys.push(Series::dashed(&labels[k].1, &t, b));
            }
            let main = mov.first().copied().unwrap_or(1);
            let mpa = |v: f64| v * 1e-6;
            let ps = series(samples, every, |s| mpa(s.p_s));
            let pls = series(samples, every, |s| mpa(s.p_ls));
            let pc = series(samples, every, |s| mpa(s.p_c[main]));
            let pr = series(samples, every, |s| mpa(s.p_r[main]));
            let lpm = |v: f64| v * 60_000.0;
            let qp = series(samples, every, |s| lpm(s.q_pump));
            let qd = series(samples, every, |s| lpm(pump_fed(&s.q_req)));
            let qc = series(samples, every, |s| lpm(pump_fed(&s.q_cmd)));
            let qb = series(samples, every, |s| lpm(s.q_bypass));
            let g = series(samples, every, |s| s.gamma);
            let pcl = format!("P_c{} {}", main + 1, NAMES[main]);
            let prl = format!("P_r{} {}", main + 1, NAMES[main]);
            let panels = [
                Panel::new("Cylinder positions", "Y (cm)", ys),
                Panel::new(
                    "Pressures",
                    "P (MPa)",
                    vec![
                        Series::line("P_s", &t, &ps),
                        Series::dashed("P_LS", &t, &pls),
                        Series::line(&pcl, &t, &pc),
                        Series::line(&prl, &t, &pr),
                    ],
                ),
                Panel::new(
                    "Flows (pump-fed, all cylinders)",
                    "Q (L/min)",
                    vec![
                        Series::line("Q_pump", &t, &qp),
                        Series::dashed("Q_des", &t, &qd),
                        Series::line("Q_com", &t, &qc),
                        Series::dashed("Q_bypass (truth)", &t, &qb),
                    ],
                ),
                Panel::new("Flow limiter", "γ", vec![Series::line("γ", &t, &g)]).y_range(0.0, 1.05),
            ];
            panels_png(path, &format!("{title} — Y, P, Q (Fig. 4.11, 4.15–4.20)"), "time (s)", &panels, 1000, 230)
        }
        Figure::Pressure => {
            let mpa = |v: f64| v * 1e-6;
            let raw = series(samples, every, |s| mpa(s.p_sd_raw));
            let mw = series(samples, every, |s| mpa(s.p_sd_mwmf));
            let ps = series(samples, every, |s| mpa(s.p_s));
            let y: Vec<Vec<f64>> = mov.iter().map(|&i| series(samples, every, |s| s.y[i] * 100.0)).collect();
            let labels: Vec<String> = mov.iter().map(|&i| format!("Y{} {}", i + 1, NAMES[i])).collect();
            let ys = y.iter().zip(&labels).map(|(v, l)| Series::line(l, &t, v)).collect();
            let panels = [
                Panel::new("Cylinder positions", "Y (cm)", ys),
                Panel::new(
                    "Supply pressure demand",
                    "P (MPa)",
                    vec![
                        Series::dashed("P_sd raw (max P_LSi)", &t, &raw),
                        Series::line("P_sd after MWMF", &t, &mw),
                        Series::line("P_s", &t, &ps),
                    ],
                ),
            ];
            panels_png(path, &format!("{title} — P_sd, MWMF, P_s (Fig. 4.21, 4.23)"), "time (s)", &panels, 1000, 300)
        }
        Figure::DirectionChange => {
            let i = mov.first().copied().unwrap_or(1);
            let y = series(samples, every, |s| s.y[i] * 100.0);
            let yd = series(samples, every, |s| s.y_d[i] * 100.0);
            let u = series(samples, every, |s| s.u[i]);
            let x = series(samples, every, |s| s.spool[i] * 1e3);
            let yl = format!("y{} {}", i + 1, NAMES[i]);
            let panels = [
                Panel::new(
                    "Cylinder position",
                    "y (cm)",
                    vec![Series::line(&yl, &t, &y), Series::dashed("desired", &t, &yd)],
                ),
                Panel::new("Spool command", "U (V)", vec![Series::line("U", &t, &u)]),
                Panel::new("Spool position (measured)", "x_sp (mm)", vec![Series::line("x_sp", &t, &x)]),
            ];
            panels_png(path, &format!("{title} — direction change (Fig. 4.34)"), "time (s)", &panels, 1000, 240)
        }
        Figure::Path => {
            let rr = series(samples, every, |s| s.x_ref[1] * 100.0);
            let zr = series(samples, every, |s| s.x_ref[2] * 100.0);
            let rm = series(samples, every, |s| s.x_meas[1] * 100.0);
            let zm = series(samples, every, |s| s.x_meas[2] * 100.0);
            xy_png(
                path,
                &format!("{title} — wrist path (Fig. 4.35)"),
                "r (cm)",
                "z (cm)",
                &[Series::dashed("desired", &rr, &zr), Series::line("measured", &rm, &zm)],
                (900, 600),
                true,
            )
        }
    }
}

/// Pump-fed flow of four signed section flows (each section takes |Q| from the pump).
fn pump_fed(q: &[f64; 4]) -> f64 {
    q.iter().map(|x| x.abs()).sum()
}
