//! Developer tool (issue 5(b)): per-10 ms trace of the boom and stick while a `flow-*` run is
//! between T0 and T1 — γ, v*_dc, true rates, v_f, Q_cmd, Q_in, spool, P_c, P_r, P_s.
//! `cargo run -p henre-closed-loop --example dir_trace -- SCENARIO T0 T1 [ovr=PA] [lff=TAU] [dpf=K] [dbs=M_S]
//! [wf=HZ] [seed=N]` and the other overrides of `common::supervisor_overrides` (hifi, PI-lead, ELS).
//! Panics on bad arguments.
use henre_closed_loop::chain::ClosedLoop;
use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, build};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, NoEnvironment};
mod common;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let m = Machine::jd47();
    let mut req = ScenarioRequest::new(&args[1], Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let t0: f64 = args[2].parse().unwrap();
    let t1: f64 = args[3].parse().unwrap();
    let mut sup = henre_supervisor::SupervisorConfig::default();
    common::supervisor_overrides(&args[4..], &mut sup);
    req.supervisor = Some(sup);
    let seed = args.iter().find_map(|a| a.strip_prefix("seed=")).map_or(1, |v| v.parse().unwrap());
    let mut sc = build(&req, &m).unwrap();
    let mut cl = ClosedLoop::new(&sc.config, &m, seed).unwrap();
    let steps = (t1 * 1000.0) as usize;
    for k in 1..=steps {
        let s = *cl.step(sc.source.as_mut(), &mut NoEnvironment);
        let t = s.time_s;
        if t >= t0 && k % 10 == 0 {
            let tr = cl.supervisor.trace();
            let r = cl.plant.internals().actuator_rates;
            let f = &s.sensors;
            println!(
                "t {:6.2} g {:.3} v* {:7.4} {:7.4} yd {:7.4} {:7.4} vf {:7.4} {:7.4} qc {:6.2} {:6.2} qi {:6.2} {:6.2} sp {:6.3} {:6.3} pc {:5.2} {:5.2} pr {:5.2} {:5.2} ps {:5.2}",
                t,
                tr.gamma,
                tr.v_dc_star[1],
                tr.v_dc_star[2],
                r[1],
                r[2],
                tr.v_f[1],
                tr.v_f[2],
                tr.q_cmd_m3s[1] * 6e4,
                tr.q_cmd_m3s[2] * 6e4,
                tr.q_in_m3s[1] * 6e4,
                tr.q_in_m3s[2] * 6e4,
                tr.spool_m[1] * 1e3,
                tr.spool_m[2] * 1e3,
                f.cap_pressure_pa[1] * 1e-6,
                f.cap_pressure_pa[2] * 1e-6,
                f.rod_pressure_pa[1] * 1e-6,
                f.rod_pressure_pa[2] * 1e-6,
                f.supply_pressure_pa * 1e-6,
            );
        }
    }
}
