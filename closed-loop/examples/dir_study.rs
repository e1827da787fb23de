//! Developer tool: where the direction error of a task-space run comes from (issue 5,
//! docs/hydraulic-control.md). Prints one line of metrics on stderr and, every 0.1 s while
//! γ < 1, the 0.2 s windows the direction metric uses: the angle between achieved and commanded
//! r–z velocity, γ·v*_dc and the measured cylinder speeds (and their ratio), P_s, P_c and P_r of
//! the boom.
//!
//! `cargo run -p henre-closed-loop --example dir_study -- SCENARIO [kq=K] [wf=HZ] [zeta=Z] [kp=K]
//! [ponly] [ovr=PA] [lff=TAU] [dpf=K] [dbs=M_S] [dpfband=LO,HI] [step=TICKS] [seed=N] [pump=FRACTION [hydromech]] [nolim] [reduced]`
//! (`ovr=`: `overrun_gain_schedule_pa`; `lff=`: `overrun_flow_gain_tau_s`; `dpf=`:
//! `overrun_pressure_feedback_m3s_pa`; `dbs=`: `dead_band_search_m_s`; `step=`: window stride,
//! default 100 ticks; `pump=`: engine speed as a fraction of rated, `hydromech`: the PVG's LS
//! regulator with it). Panics on bad arguments.
use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, run_scenario};
use henre_machine::Machine;
use henre_sim_plant::Fidelity;
mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let m = Machine::jd47();
    let fidelity = if args.iter().any(|a| a == "reduced") { Fidelity::Reduced } else { Fidelity::Hifi };
    let mut req = ScenarioRequest::new(&args[1], fidelity, Controller::PiLead, RegulatorChoice::Els);
    let mut sup = henre_supervisor::SupervisorConfig::default();
    common::supervisor_overrides(&args[2..], &mut sup);
    if args.iter().any(|a| a == "ponly") {
        req.controller = Controller::POnly;
    }
    req.supervisor = Some(sup);
    let seed = args.iter().find_map(|a| a.strip_prefix("seed=")).map_or(1, |v| v.parse().unwrap());
    let pump: Option<f64> = args.iter().find_map(|a| a.strip_prefix("pump=")).map(|v| v.parse().unwrap());
    let o = match pump {
        None => run_scenario(&req, &m, seed, None).unwrap().1,
        Some(p) => {
            if args.iter().any(|a| a == "hydromech") {
                req.regulator = RegulatorChoice::HydroMech;
            }
            let mut sc = henre_closed_loop::scenario::build(&req, &m).unwrap();
            sc.config.valve_io.pump_speed = p;
            let opts = henre_closed_loop::RunOptions { settle_s: 1.0, ..Default::default() };
            henre_closed_loop::run::run(
                &sc.config,
                &m,
                seed,
                sc.source.as_mut(),
                &mut henre_sim_plant::NoEnvironment,
                &opts,
            )
            .unwrap()
        }
    };
    let pk = &o.metrics.ps_peak;
    eprintln!("P_s peak {:.3} MPa @ {:.2} Hz", pk.amplitude * 1e-6, pk.frequency_hz);
    let x = &o.metrics;
    eprintln!(
        "dir max {:.2} p95 {:.2} n {} | unlimited max {:.2} p95 {:.2} | gmin {:.3} ps {:.3}/{:.3} dy {:.4?} dr {:.4} dz {:.4}",
        x.max_direction_error_rad.to_degrees(),
        x.p95_direction_error_rad.to_degrees(),
        x.direction_samples,
        x.max_direction_error_unlimited_rad.to_degrees(),
        x.p95_direction_error_unlimited_rad.to_degrees(),
        x.min_gamma,
        x.min_ps_pa * 1e-6,
        x.min_ps_smoothed_pa * 1e-6,
        x.max_abs_dy_m,
        x.max_abs_dr_m,
        x.max_abs_dz_m
    );
    let s = &o.samples;
    let n = 200;
    let ang = |a: [f64; 2], b: [f64; 2]| (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]).to_degrees();
    let stride: usize = args.iter().find_map(|a| a.strip_prefix("step=")).map_or(100, |v| v.parse().unwrap());
    let mut k = n;
    while k < s.len() {
        let x = &s[k];
        if x.t > 1.0 && x.gamma < 1.0 {
            let w = &s[k + 1 - n..=k];
            let mut vc = [0.0; 2];
            let mut va = [0.0; 2];
            let mut vs = [0.0; 4];
            let mut g = 0.0;
            for q in w {
                for i in 0..2 {
                    vc[i] += q.v_cmd_rz[i] / n as f64;
                    va[i] += q.v_ach_rz[i] / n as f64;
                }
                for i in 0..4 {
                    vs[i] += q.gamma * q.v_star[i] / n as f64;
                }
                g += q.gamma / n as f64;
            }
            let dy: Vec<f64> = (1..4).map(|i| (w[n - 1].y[i] - w[0].y[i]) / ((n - 1) as f64 * 1e-3)).collect();
            println!(
                "t {:6.2} g {:.2} err {:6.1} | gv* [{:7.4} {:7.4} {:7.4}] ydot [{:7.4} {:7.4} {:7.4}] ratio [{:.2} {:.2} {:.2}] ps {:.2} pc1 {:.2} pr1 {:.2}",
                x.t,
                g,
                ang(vc, va),
                vs[1],
                vs[2],
                vs[3],
                dy[0],
                dy[1],
                dy[2],
                dy[0] / vs[1],
                dy[1] / vs[2],
                dy[2] / vs[3],
                x.p_s * 1e-6,
                x.p_c[1] * 1e-6,
                x.p_r[1] * 1e-6
            );
        }
        k += stride;
    }
}
