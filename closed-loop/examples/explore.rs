//! Developer tool: run one closed-loop scenario and print every metric on one line (used to
//! measure the figures in docs/hydraulic-control.md and the test comments).
//!
//! `cargo run -p henre-closed-loop --example explore -- SCENARIO reduced|hifi pi-lead|p-only
//! els|hydromech|constant OUT_DIR|- [nominal] [nolim] [qmin=L/MIN] [kflow=K] [kp=K] [kq=K] [uncomp]
//! [plant-nocomp] [eff=SPEC] [ts=on|off]` (`uncomp`: the supervisor's (Q, ΔP) → spool map; `plant-nocomp`:
//! sections without pressure compensators; `eff=` after `plant-nocomp`)
//! (`DIRDBG=1` / `DIR2=1` print the direction samples). Panics on bad arguments: not a user
//! command — `henre sim run` is.

use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, run_scenario};
use henre_machine::Machine;
use henre_sim_plant::Fidelity;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = &args[1];
    let fid = Fidelity::from_name(&args[2]).unwrap();
    let ctl = Controller::from_name(&args[3]).unwrap();
    let reg = RegulatorChoice::from_name(&args[4]).unwrap();
    let out = args.get(5).filter(|s| s.as_str() != "-").map(std::path::PathBuf::from);
    let m = Machine::jd47();
    let mut req = ScenarioRequest::new(name, fid, ctl, reg);
    let mut sup = henre_supervisor::SupervisorConfig::default();
    for a in args.iter().skip(6) {
        if a == "nominal" {
            sup.relief_map = Some(henre_supervisor::ReliefMap::nominal());
        }
        if a == "nolim" {
            sup.flow_limiter.enabled = false;
        }
        if let Some(v) = a.strip_prefix("qmin=") {
            sup.flow_limiter.q_min_m3s = v.parse::<f64>().unwrap() / 60000.0;
        }
        if let Some(v) = a.strip_prefix("kflow=") {
            req.k_flow = Some(v.parse().unwrap());
        }
        if let Some(v) = a.strip_prefix("kq=") {
            sup.compensator.k_q = v.parse().unwrap();
        }
        if let Some(v) = a.strip_prefix("kp=") {
            sup.k_p = v.parse().unwrap();
        }
        if let Some(v) = a.strip_prefix("ts=") {
            req.time_scaling = Some(v == "on");
        }
        if a == "uncomp" {
            // supervisor: (Q, ΔP) → spool through the orifice law (Fig. 4.27)
            sup.pressure_compensated = false;
        }
        if a == "plant-nocomp" {
            // plant: sections without pressure compensators (Fig. 4.26 without)
            let mut pc = req.plant.take().unwrap_or_else(|| henre_sim_plant::PlantConfig::with_fidelity(fid));
            pc.compensators = false;
            req.plant = Some(pc);
        }
        if let Some(v) = a.strip_prefix("eff=") {
            let mut pc = req.plant.take().unwrap_or_else(|| henre_sim_plant::PlantConfig::with_fidelity(fid));
            let mut e = pc.effects().unwrap();
            e.apply_spec(v).unwrap();
            pc.set_effects(&e);
            req.plant = Some(pc);
        }
    }
    req.supervisor = Some(sup);
    let (_, o) = run_scenario(&req, &m, 1, out).unwrap();
    let x = &o.metrics;
    let areas: Vec<(f64, f64)> =
        [henre_machine::CylinderId::Boom, henre_machine::CylinderId::Stick, henre_machine::CylinderId::Bucket]
            .iter()
            .map(|&id| {
                let c = m.cylinder(id);
                (c.cap_area_m2, c.rod_area_m2)
            })
            .collect();
    let mut best = (0.0, 0.0, [0.0; 3]);
    for smp in &o.samples {
        let mut q = [0.0; 3];
        for i in 0..3 {
            let v = smp.v_d[i + 1];
            q[i] = if v >= 0.0 { areas[i].0 * v } else { -areas[i].1 * v } * 60000.0;
        }
        let tot: f64 = q.iter().sum();
        if tot > best.0 {
            best = (tot, smp.t, q);
        }
    }
    if std::env::var("DIRDBG").is_ok() {
        for (k, smp) in o.samples.iter().enumerate().step_by(250) {
            if smp.t > 1.0 && smp.gamma < 1.0 {
                let a = smp.v_ach_rz;
                let c = smp.v_cmd_rz;
                println!(
                    "t {:.2} g {:.3} cmd {:.4?} ach {:.4?} vstar {:.4?} k{}",
                    smp.t, smp.gamma, c, a, smp.v_star, k
                );
            }
        }
    }
    if std::env::var("DIR2").is_ok() {
        let n = 200;
        let ss = &o.samples;
        let ang =
            |a: [f64; 2], b: [f64; 2]| (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]).abs().to_degrees();
        let mut cnt = 0;
        let mut tot = 0;
        for k in n..ss.len() {
            let s = &ss[k];
            if s.t < 1.0 || s.gamma >= 1.0 {
                continue;
            }
            let mut a = [0.0; 2];
            let mut c = [0.0; 2];
            for w in &ss[k + 1 - n..=k] {
                a[0] += w.v_ach_rz[0];
                a[1] += w.v_ach_rz[1];
                c[0] += w.v_cmd_rz[0];
                c[1] += w.v_cmd_rz[1];
            }
            a = [a[0] / n as f64, a[1] / n as f64];
            c = [c[0] / n as f64, c[1] / n as f64];
            if a[0].hypot(a[1]) > 0.01 && c[0].hypot(c[1]) > 0.01 && ang(ss[k - n].v_cmd_rz, s.v_cmd_rz) < 5.0 {
                tot += 1;
                let e = ang(a, c);
                if e > 5.0 {
                    cnt += 1;
                    if cnt % 50 == 1 {
                        println!("t {:.3} g {:.3} e {:.1} ach {:.4?} cmd {:.4?}", s.t, s.gamma, e, a, c);
                    }
                }
            }
        }
        println!("{cnt} of {tot} samples > 5 deg");
    }
    if name == "boom-ramp" {
        for j in 0..3 {
            let t0 = 0.5 + 4.0 * j as f64;
            println!("leg {j}: {:?}", henre_closed_loop::metrics::mean_error(&o.samples, 1, t0 + 2.0, t0 + 3.8));
        }
    }
    println!(
        "peak feed-forward pump-fed demand {:.1} L/min at t {:.2} (boom/stick/bucket {:.1?})",
        best.0, best.1, best.2
    );
    println!(
        "dir_p95 {:.2} dir_unlim {:.2} p95 {:.2} n {}; req mean {:.3} rms {:.3} MPa; dr {:.4} dz {:.4} dphi {:.4} dy {:.4?} rms_dy {:.4?} ps [{:.2} {:.2}] whole {:.2} gmin {:.3} gfrac {:.3} dir {:.3} dirref {:.3} peak {:?} rest_sc {:?} rest_err {:.5?} faults {:?} rtf {:.0} sigma_min {:.3} path_ratio {:.3} sim {:.2}",
        x.p95_direction_error_rad.to_degrees(),
        x.max_direction_error_unlimited_rad.to_degrees(),
        x.p95_direction_error_unlimited_rad.to_degrees(),
        x.direction_samples_unlimited,
        x.ps_minus_request_mean_pa * 1e-6,
        x.ps_minus_request_rms_pa * 1e-6,
        x.max_abs_dr_m,
        x.max_abs_dz_m,
        x.max_abs_dphi_rad.to_degrees(),
        x.max_abs_dy_m,
        x.rms_dy_m,
        x.min_ps_pa * 1e-6,
        x.max_ps_pa * 1e-6,
        x.min_ps_whole_run_pa * 1e-6,
        x.min_gamma,
        x.gamma_active_fraction,
        x.max_direction_error_rad.to_degrees(),
        x.max_direction_error_vs_reference_rad.to_degrees(),
        x.ps_peak,
        x.rest_spool_sign_changes,
        x.rest_max_abs_error,
        x.faults,
        x.real_time_factor,
        x.min_time_scale,
        x.path_time_ratio,
        x.sim_seconds
    );
}
