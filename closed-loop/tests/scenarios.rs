//! Closed-loop scenarios of issue 5 (thesis §4.3–4.4) on the plant, in process: planner →
//! supervisor → valve-io gate → plant. Each run is deterministic for its seed; the hifi plant
//! runs ≈ 50–100× real time, so every scenario here takes well under a second.
//!
//! Figures quoted in comments were measured with these runs (seed 1) and are listed with their
//! commands in docs/hydraulic-control.md.

use henre_closed_loop::metrics::{self, Sample};
use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, run_scenario};
use henre_closed_loop::{Metrics, RunOutcome};
use henre_machine::Machine;
use henre_sim_plant::Fidelity;
use henre_supervisor::{ReliefMap, SupervisorConfig};

const CM: f64 = 0.01;

fn run_req(req: &ScenarioRequest) -> RunOutcome {
    let m = Machine::jd47();
    let (_, o) = run_scenario(req, &m, 1, None).unwrap_or_else(|e| panic!("{}: {e}", req.name));
    assert_eq!(o.metrics.faults, henre_closed_loop::LoopFaults::default(), "{}: faults", req.name);
    o
}

fn run(name: &str, fidelity: Fidelity, controller: Controller, regulator: RegulatorChoice) -> RunOutcome {
    run_req(&ScenarioRequest::new(name, fidelity, controller, regulator))
}

fn hifi(name: &str, controller: Controller) -> Metrics {
    run(name, Fidelity::Hifi, controller, RegulatorChoice::Els).metrics
}

/// A hifi PI-lead ELS run of `name` with Table 4.1's controller (`SupervisorConfig::default()`:
/// the `flow-*` cycles otherwise run with `scenario::overrunning_load_controller`).
fn hifi_table_4_1(name: &str, seed: u64) -> Metrics {
    let mut req = ScenarioRequest::new(name, Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    req.supervisor = Some(SupervisorConfig::default());
    run_seed(&req, seed).metrics
}

fn run_seed(req: &ScenarioRequest, seed: u64) -> RunOutcome {
    let m = Machine::jd47();
    let (_, o) = run_scenario(req, &m, seed, None).unwrap_or_else(|e| panic!("{} seed {seed}: {e}", req.name));
    assert_eq!(o.metrics.faults, henre_closed_loop::LoopFaults::default(), "{}: faults", req.name);
    o
}

/// The thesis's envelopes after the first second (Fig. 4.36–4.37).
fn assert_envelopes(name: &str, m: &Metrics, task_m: f64, phi_deg: f64, cyl_m: f64) {
    assert!(m.max_abs_dr_m <= task_m, "{name}: |Δr| {} m", m.max_abs_dr_m);
    assert!(m.max_abs_dz_m <= task_m, "{name}: |Δz| {} m", m.max_abs_dz_m);
    assert!(m.max_abs_dphi_rad.to_degrees() <= phi_deg, "{name}: |Δφ| {}°", m.max_abs_dphi_rad.to_degrees());
    for (i, e) in m.max_abs_dy_m.iter().enumerate() {
        assert!(*e <= cyl_m, "{name}: |ΔY{}| {e} m", i + 2);
    }
}

#[test]
fn arc_and_elbow_pi_lead_stay_within_the_thesis_envelopes_on_hifi() {
    // ELS + MWMF + flow limiter + pressure compensators, PI-lead. Measured (seed 1): arc
    // Δr 0.30, Δz 0.53 cm, Δφ 0.45°, ΔY ≤ 0.06 cm; elbow-slow Δr 0.19, Δz 0.66 cm, Δφ 0.36°,
    // ΔY ≤ 0.07 cm.
    for name in ["arc", "elbow-slow"] {
        let m = hifi(name, Controller::PiLead);
        assert_envelopes(name, &m, 2.0 * CM, 1.0, 0.5 * CM);
        assert!(m.min_gamma == 1.0 || name == "elbow-slow", "{name}: γ {}", m.min_gamma);
        // the pressure request never let P_s fall below the pilot floor (3.5 MPa) by more than
        // the relief's regulation error
        assert!(m.min_ps_pa > 3.4e6, "{name}: P_s {}", m.min_ps_pa);
    }
}

#[test]
fn the_reduced_plant_tracks_tighter() {
    for name in ["arc", "elbow-slow"] {
        let h = hifi(name, Controller::PiLead);
        let r = run(name, Fidelity::Reduced, Controller::PiLead, RegulatorChoice::Els).metrics;
        // measured: arc Δz 0.20 vs 0.53 cm, ΔY ≤ 0.02 vs 0.06 cm
        assert_envelopes(name, &r, 1.0 * CM, 0.5, 0.1 * CM);
        assert!(r.rms_dr_m < h.rms_dr_m && r.rms_dz_m < h.rms_dz_m, "{name}: {r:?} vs {h:?}");
        for i in 0..3 {
            assert!(r.rms_dy_m[i] < h.rms_dy_m[i], "{name}: ΔY{} {} vs {}", i + 2, r.rms_dy_m[i], h.rms_dy_m[i]);
        }
    }
}

#[test]
fn pi_lead_tracks_closer_than_p_only_on_hifi() {
    // The hifi plant's flow gains differ from the nominal ones (K_flow 1.10 extending, 0.93
    // retracting): P-only keeps an error proportional to speed, PI-lead removes it.
    // Measured rms ΔY2..4 (mm): arc 0.13/0.23/0.13 vs 0.85/0.72/0.66, elbow-slow
    // 0.16/0.17/0.14 vs 0.81/0.94/0.61.
    for name in ["arc", "elbow-slow"] {
        let pi = hifi(name, Controller::PiLead);
        let p = hifi(name, Controller::POnly);
        for i in 0..3 {
            assert!(
                pi.rms_dy_m[i] < 0.6 * p.rms_dy_m[i],
                "{name} ΔY{}: {} vs {}",
                i + 2,
                pi.rms_dy_m[i],
                p.rms_dy_m[i]
            );
        }
        assert!(pi.rms_dz_m < p.rms_dz_m, "{name}: Δz rms {} vs {}", pi.rms_dz_m, p.rms_dz_m);
        assert!(pi.max_abs_dphi_rad < p.max_abs_dphi_rad, "{name}");
    }
}

/// A scenario with path time-scaling switched on or off.
fn scaled(name: &str, fidelity: Fidelity, controller: Controller, on: bool) -> RunOutcome {
    let mut req = ScenarioRequest::new(name, fidelity, controller, RegulatorChoice::Els);
    req.time_scaling = Some(on);
    run_req(&req)
}

#[test]
fn the_spec_elbow_asks_for_more_than_the_pump_and_the_limiter_keeps_its_direction() {
    // Without path time-scaling: SPEC §4 Elbow, second leg 70 cm in 5 s: ≈ 31 L/min pump-fed at
    // its peak, more than the 25 L/min the limiter leaves at rated pump flow. γ falls to ≈ 0.37,
    // the motion slows along its direction (measured 4.5° max), P_s stays above the floor.
    let m = scaled("elbow", Fidelity::Hifi, Controller::PiLead, false).metrics;
    assert_eq!((m.min_time_scale, m.path_time_ratio), (1.0, 1.0), "the path at its own pace");
    assert!(m.min_gamma < 0.5, "γ {}", m.min_gamma);
    assert!(m.direction_samples > 100);
    assert!(m.max_direction_error_rad.to_degrees() <= 5.0, "direction {}°", m.max_direction_error_rad.to_degrees());
    assert!(m.min_ps_pa > 3.4e6, "P_s {}", m.min_ps_pa);
    // the error comes from the missing flow (γ < 1) — slow enough (elbow-slow) it is within
    // the envelope (test above); here Δr is several cm
    assert!(m.max_abs_dr_m > 2.0 * CM);
}

fn mean_errors(o: &RunOutcome) -> Vec<f64> {
    // boom-ramp: legs of 4 s from 0.5 s (+, −, +), the last 1.8 s of each leg
    (0..3)
        .map(|j| {
            let t0 = 0.5 + 4.0 * j as f64;
            metrics::mean_error(&o.samples, 1, t0 + 2.0, t0 + 3.8).unwrap().0
        })
        .collect()
}

#[test]
fn ramp_error_with_k_flow_0_8_eq_4_52() {
    // Fig. 4.33: K_flow = 0.8 (Δ = −0.2), 3 cm/s: P-only e = |Δ| v / ((1+Δ) K_p) = 1.5 mm.
    let expected = 0.2 * 0.03 / (0.8 * 5.0);
    let p = run("boom-ramp", Fidelity::Reduced, Controller::POnly, RegulatorChoice::Els);
    let pi = run("boom-ramp", Fidelity::Reduced, Controller::PiLead, RegulatorChoice::Els);
    for (e_p, e_pi) in mean_errors(&p).iter().zip(mean_errors(&pi)) {
        // measured 1.500 mm each leg (P-only), < 1e-4 mm (PI-lead)
        assert!((e_p.abs() / expected - 1.0).abs() < 0.05, "P-only ramp error {e_p} vs {expected}");
        assert!(e_pi.abs() < 0.02 * expected, "PI-lead ramp error {e_pi}");
    }
    // hifi (its own friction, leakage and compensator effects on top of K_flow = 0.8): PI-lead
    // still reaches zero steady ramp error (measured ≤ 0.05 mm), P-only does not (retracting
    // leg 2.0 mm; the extending legs happen to be compensated by the hifi's other effects)
    let p = run("boom-ramp", Fidelity::Hifi, Controller::POnly, RegulatorChoice::Els);
    let pi = run("boom-ramp", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let (ep, epi) = (mean_errors(&p), mean_errors(&pi));
    assert!(epi.iter().all(|e| e.abs() < 0.1e-3), "PI-lead {epi:?}");
    assert!(ep.iter().any(|e| e.abs() > 1e-3), "P-only {ep:?}");
}

#[test]
fn the_input_dead_zone_removes_the_limit_cycle_at_rest() {
    // Fig. 4.34: without the dead-zone the spool keeps changing sign at rest (measured 58
    // changes in 2 s of rest); with it none, and the error at rest is within Δ_v/K_p = 0.2 mm
    // plus the position sensor's noise and resolution (measured 0.35 mm).
    let with = hifi("direction-change", Controller::PiLead);
    let without = hifi("direction-change-no-dead-zone", Controller::PiLead);
    assert!(with.rest_seconds > 1.5 && without.rest_seconds > 1.5);
    assert!(without.rest_spool_sign_changes[1] >= 10, "no dead-zone: {:?}", without.rest_spool_sign_changes);
    assert_eq!(with.rest_spool_sign_changes, [0; 4]);
    assert!(with.rest_max_abs_error[1] <= 0.2e-3 + 0.2e-3, "rest error {}", with.rest_max_abs_error[1]);
}

fn ps_after(samples: &[Sample], t0: f64) -> Vec<f64> {
    samples.iter().filter(|s| s.t >= t0).map(|s| s.p_s).collect()
}

#[test]
fn boom_sine_under_each_regulator() {
    let hm = run("boom-sine-cl", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::HydroMech);
    let els = run("boom-sine-cl", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let cst = run("boom-sine-cl", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Constant);
    // hydro-mechanical LS: P_s follows the load to the LS minimum (≈ 1.2 MPa while lowering)
    assert!(hm.metrics.min_ps_pa < 2.0e6, "hydromech P_s {}", hm.metrics.min_ps_pa);
    assert!(hm.samples.iter().all(|s| s.p_sd_mwmf == 0.0), "no pressure request under hydro-mechanical LS");
    // electronic LS + MWMF: never below the floor (request ≥ 3.5 MPa; measured min 3.56 MPa,
    // 3.60 MPa over 10 ms means)
    assert!(els.metrics.min_ps_pa > 3.4e6, "ELS P_s {}", els.metrics.min_ps_pa);
    assert!(els.metrics.min_ps_smoothed_pa >= 3.5e6, "ELS P_s {}", els.metrics.min_ps_smoothed_pa);
    assert!(els.samples.iter().filter(|s| s.t >= 1.0).all(|s| s.p_sd_mwmf >= 3.5e6));
    // constant pressure: 8 MPa (measured 7.97–8.44 MPa)
    assert!(cst.metrics.min_ps_pa > 7.5e6 && cst.metrics.max_ps_pa < 9.0e6, "{:?}", cst.metrics);
    // all three track the sine (ΔY2 ≤ 1 cm; measured 0.90 / 0.19 / 0.20 cm)
    for (n, o) in [("hydromech", &hm), ("els", &els), ("constant", &cst)] {
        assert!(o.metrics.max_abs_dy_m[0] < 1.0 * CM, "{n}: ΔY2 {}", o.metrics.max_abs_dy_m[0]);
    }
    // the P_s ripple at the hydro-mechanical spectrum's peak (between 1 and 20 Hz): smaller
    // under ELS. On this plant the peak is the direction-switching square wave's 5th harmonic
    // (1.25 Hz), not a sustained oscillation — see docs/hydraulic-control.md.
    let dt = 1e-3;
    let f = hm.metrics.ps_peak.frequency_hz;
    let a_hm = metrics::amplitude_at(&ps_after(&hm.samples, 1.0), dt, f);
    let a_els = metrics::amplitude_at(&ps_after(&els.samples, 1.0), dt, f);
    eprintln!("P_s amplitude at {f:.2} Hz: hydromech {a_hm:.0} Pa, ELS {a_els:.0} Pa");
    // measured 0.36 MPa vs 0.08 MPa (4.7×; the issue asks 10× of a sustained oscillation)
    assert!(a_els < 0.3 * a_hm, "ELS {a_els} vs hydromech {a_hm} at {f} Hz");
}

#[test]
fn flow_limiter_at_idle_pump_flow() {
    // Fast diagonal wrist cycles in rate mode at 15 L/min of pump flow (Fig. 4.15–4.19).
    let with = run("flow-low", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els).metrics;
    let without = run("flow-low-no-limiter", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els).metrics;
    // without the limiter the bypass vanishes and P_s collapses (measured 2.23 MPa) ...
    assert!(without.min_ps_pa < 2.8e6, "no limiter: P_s {}", without.min_ps_pa);
    assert_eq!(without.min_gamma, 1.0);
    // ... with it γ < 1 for about half of the run (γ ≥ 0.40) and P_s stays at the floor:
    // ≥ 3.5 MPa over 10 ms means (measured 3.516 MPa; single noisy samples, σ = 15 kPa, 3.479)
    assert!(
        with.min_gamma < 0.6 && with.gamma_active_fraction > 0.3,
        "γ {} / {}",
        with.min_gamma,
        with.gamma_active_fraction
    );
    assert!(with.min_ps_pa > 3.4e6, "limiter: P_s {}", with.min_ps_pa);
    assert!(with.min_ps_smoothed_pa >= 3.5e6, "limiter: P_s {} (10 ms means)", with.min_ps_smoothed_pa);
    assert!(without.min_ps_smoothed_pa < 2.8e6, "no limiter: P_s {} (10 ms means)", without.min_ps_smoothed_pa);
    // direction while γ < 1 (0.2 s mean velocities, see `Metrics::max_direction_error_rad`):
    // within 5° on both plants with the flow cycles' controller (hifi: the test below, seeds
    // 1–10 measured 3.9–4.9°); the same cycles at rated pump flow (γ = 1 throughout) are the
    // baseline of the plant's own rate-mode direction error.
    let red = run("flow-low", Fidelity::Reduced, Controller::PiLead, RegulatorChoice::Els).metrics;
    assert!(red.direction_samples > 1000 && red.min_gamma < 0.6);
    assert!(red.max_direction_error_rad.to_degrees() <= 5.0, "reduced: {}°", red.max_direction_error_rad.to_degrees());
    assert!(with.direction_samples > 1000);
    assert!(with.max_direction_error_rad.to_degrees() <= 5.0, "hifi: {}°", with.max_direction_error_rad.to_degrees());
    let high = run("flow-high", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els).metrics;
    assert!(high.direction_samples_unlimited > 10_000);
    assert!(
        with.p95_direction_error_rad <= high.p95_direction_error_unlimited_rad,
        "limited {}° vs unlimited {}° (95th percentiles)",
        with.p95_direction_error_rad.to_degrees(),
        high.p95_direction_error_unlimited_rad.to_degrees()
    );
}

#[test]
fn flow_limiter_is_idle_at_rated_pump_flow() {
    let with = run("flow-high", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els).metrics;
    let without = run("flow-high-no-limiter", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els).metrics;
    assert_eq!(with.min_gamma, 1.0);
    assert!(with.min_ps_pa > 3.4e6 && without.min_ps_pa > 3.4e6);
    assert_eq!(with.max_abs_dr_m, without.max_abs_dr_m, "the limiter never acts: identical runs");
}

#[test]
fn the_calibrated_relief_map_in_the_loop_turns_requests_into_pressure() {
    // Constant 8 MPa request: with the nominal map (Fig. 4.13–4.14 read off the thesis) P_s sits
    // 0.58 MPa above the request, with the map `henre calibrate relief` measured on this plant
    // 0.19 MPa (the remainder: the bypass flow exceeds Q_min, where the map is inverted).
    let mut req = ScenarioRequest::new("boom-sine-cl", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Constant);
    let cal = run_req(&req).metrics;
    req.supervisor = Some(SupervisorConfig { relief_map: Some(ReliefMap::nominal()), ..SupervisorConfig::default() });
    let nom = run_req(&req).metrics;
    assert!(cal.ps_minus_request_mean_pa.abs() < 0.3e6, "calibrated: {}", cal.ps_minus_request_mean_pa);
    assert!(
        cal.ps_minus_request_rms_pa < 0.6 * nom.ps_minus_request_rms_pa,
        "calibrated {} vs nominal {}",
        cal.ps_minus_request_rms_pa,
        nom.ps_minus_request_rms_pa
    );
}

#[test]
fn same_seed_same_log_and_figures_are_written() {
    let m = Machine::jd47();
    let req = ScenarioRequest::new("direction-change", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let dir = std::env::temp_dir().join(format!("henre-cl-test-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    let (_, oa) = run_scenario(&req, &m, 7, Some(a.clone())).unwrap();
    let (_, ob) = run_scenario(&req, &m, 7, Some(b.clone())).unwrap();
    let la = std::fs::read(oa.log.as_ref().unwrap()).unwrap();
    let lb = std::fs::read(ob.log.as_ref().unwrap()).unwrap();
    assert!(la.len() > 10_000);
    assert!(la == lb, "same seed, different logs");
    assert_eq!(oa.plots.len(), 2);
    for p in &oa.plots {
        assert!(std::fs::metadata(p).unwrap().len() > 10_000, "{}", p.display());
    }
    // another seed: other sensor noise, another log
    let (_, oc) = run_scenario(&req, &m, 8, None).unwrap();
    assert_ne!(oa.samples, oc.samples);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_requests_are_errors() {
    let m = Machine::jd47();
    let req = ScenarioRequest::new("no-such", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let e = run_scenario(&req, &m, 1, None).err().unwrap().to_string();
    assert!(e.contains("no-such") && e.contains("elbow"), "{e}");
    let mut req = ScenarioRequest::new("boom-ramp", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    req.k_flow = Some(f64::NAN);
    assert!(run_scenario(&req, &m, 1, None).err().unwrap().to_string().contains("k_flow"));
}

#[test]
fn every_scenario_writes_its_log_and_figures() {
    // the rate-mode flow-limiter cycles here; the others in the ignored test below
    figures_of(&["flow-low"]);
}

#[test]
#[ignore = "all eleven scenarios with figures: ≈ 10 s"]
fn every_scenario_writes_its_log_and_figures_all() {
    figures_of(&henre_closed_loop::scenario::names());
}

fn figures_of(names: &[&str]) {
    let m = Machine::jd47();
    for name in names {
        let dir = std::env::temp_dir().join(format!("henre-cl-fig-{name}-{}", std::process::id()));
        let req = ScenarioRequest::new(name, Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
        let (sc, o) = run_scenario(&req, &m, 1, Some(dir.clone())).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(o.plots.len(), sc.figures.len(), "{name}");
        for p in o.plots.iter().chain(o.log.iter()) {
            assert!(std::fs::metadata(p).unwrap().len() > 10_000, "{name}: {}", p.display());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn electronic_ls_requests_the_windowed_max_plus_margin_and_p_s_follows() {
    // §4.3.4 on the hifi plant: P_sd = clamp(MWMF(max P_LSi) + 1.05 MPa, 3.5, 12 MPa), the MWMF
    // window at least (M−1)·L + 1 = 451 samples (0.5 s in 10 sub-intervals), decreases at most
    // 10 MPa/s; P_s follows the request (measured P_s − P_sd 0.16 MPa mean on the boom sine).
    let cfg = SupervisorConfig::default();
    let ls = cfg.load_sense;
    let min_window = 451;
    for name in ["boom-sine-cl", "elbow-slow"] {
        let o = run(name, Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
        let s = &o.samples;
        let mut below = 0usize;
        let mut n = 0usize;
        for k in min_window..s.len() {
            let window_max = s[k + 1 - min_window..=k].iter().map(|x| x.p_sd_raw).fold(0.0, f64::max);
            let floor = (window_max + ls.margin_pa).clamp(ls.floor_pa, ls.max_pa);
            assert!(s[k].p_sd_mwmf >= floor - 1.0, "{name} t {}: P_sd {} < {floor}", s[k].t, s[k].p_sd_mwmf);
            assert!(s[k].p_sd_mwmf <= ls.max_pa + 1.0 && s[k].p_sd_mwmf >= ls.floor_pa - 1.0);
            let fall = s[k - 1].p_sd_mwmf - s[k].p_sd_mwmf;
            assert!(fall <= ls.fall_rate_pa_s * 1e-3 + 1.0, "{name} t {}: fell {fall} Pa in one tick", s[k].t);
            if s[k].t >= 1.0 {
                n += 1;
                if s[k].p_s < s[k].p_sd_mwmf - 0.3e6 {
                    below += 1;
                }
            }
        }
        // P_s follows the request: allowed below it by more than 0.3 MPa on 1 % of the ticks
        // (while it rises after a step of the demand); measured: never
        assert!((below as f64) <= 0.01 * n as f64, "{name}: P_s < P_sd − 0.3 MPa on {below} of {n} ticks");
        let m = &o.metrics;
        assert!(m.ps_minus_request_mean_pa.abs() < 0.3e6, "{name}: {}", m.ps_minus_request_mean_pa);
        // the demand does rise above the floor (the load is sensed), so the test is not vacuous
        assert!(s.iter().any(|x| x.p_sd_mwmf > ls.floor_pa + 1e6), "{name}");
    }
}

#[test]
fn the_inverse_dead_band_opens_the_spool_at_once() {
    // Fig. 4.12/4.34: as soon as v*_dc ≠ 0 the commanded spool jumps past the overlap (inverse
    // dead band), so the measured spool leaves the dead band after the PVES's delay and
    // transient (SPEC §3.1: ≈ 50 ms with P_s > 2.76 MPa) and the cylinder moves.
    let m = Machine::jd47();
    let db = m.valves[1].dead_band_m;
    let o = run("direction-change", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    let s = &o.samples;
    let k0 = s.iter().position(|x| x.v_star[1] != 0.0).expect("the boom is commanded");
    assert!(s[k0].spool_cmd[1].abs() > db, "commanded spool {} inside the dead band {db}", s[k0].spool_cmd[1]);
    // the commanded spool is never inside the overlap: centred (no flow — also when the
    // anti-windup limits hold Q_in at 0 while the cylinder runs ahead of v*_dc) or past it
    for x in s {
        let u = x.spool_cmd[1].abs();
        assert!(u < 1e-9 || u > db, "t {}: commanded spool {u} inside the dead band {db}", x.t);
    }
    let k1 = (k0..s.len()).find(|&k| s[k].spool[1].abs() > db).expect("the spool opens");
    let t_open = s[k1].t - s[k0].t;
    let y0 = s[k0].y[1];
    let k2 = (k0..s.len()).find(|&k| (s[k].y[1] - y0).abs() > 0.5e-3).expect("the boom moves");
    let t_move = s[k2].t - s[k0].t;
    eprintln!(
        "spool out of the dead band after {:.0} ms, boom moved 0.5 mm after {:.0} ms",
        t_open * 1e3,
        t_move * 1e3
    );
    assert!(t_open > 0.0125 && t_open < 0.08, "spool left the dead band after {t_open} s");
    assert!(t_move < 0.25, "boom moved after {t_move} s");
}

/// Peak over the run of the pump-fed flow the planner's feed-forward cylinder velocities ask
/// for (cap area extending, rod area retracting; boom, stick, bucket — the Elbow does not use
/// the swing), with its time (m³/s, s).
fn peak_feed_forward_demand(m: &Machine, samples: &[Sample]) -> (f64, f64) {
    use henre_machine::CylinderId;
    let areas = [CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket].map(|id| {
        let c = m.cylinder(id);
        (c.cap_area_m2, c.rod_area_m2)
    });
    let mut best = (0.0, 0.0);
    for s in samples {
        let q: f64 = (0..3)
            .map(|i| {
                let v = s.v_d[i + 1];
                if v >= 0.0 { areas[i].0 * v } else { -areas[i].1 * v }
            })
            .sum();
        if q > best.0 {
            best = (q, s.t);
        }
    }
    best
}

#[test]
fn the_spec_elbow_asks_more_flow_than_the_limiter_leaves() {
    // SPEC §4 Elbow, second leg 70 cm in 5 s (minimum jerk: peak wrist speed 1.875 · 0.7 / 5 =
    // 0.26 m/s): the feed-forward alone asks ≈ 31.5 L/min of pump-fed flow (mostly the stick),
    // while at the pump's maximum (SPEC §1: 35 L/min) the limiter leaves 35 − Q_min = 25 L/min.
    // The demand scales with 1/T: the 7 s leg of `elbow-slow` asks 5/7 of it (≈ 22.5 L/min).
    // Reduced plant: the planner's feed-forward does not depend on the plant.
    let m = Machine::jd47();
    let lpm = 1.0 / 60_000.0;
    let available = m.hydraulics.pump_flow_rated_m3s - SupervisorConfig::default().flow_limiter.q_min_m3s;
    assert!((available / lpm - 25.0).abs() < 1e-9);
    let fast = scaled("elbow", Fidelity::Reduced, Controller::PiLead, false);
    let slow = scaled("elbow-slow", Fidelity::Reduced, Controller::PiLead, false);
    let (q_fast, t_fast) = peak_feed_forward_demand(&m, &fast.samples);
    let (q_slow, _) = peak_feed_forward_demand(&m, &slow.samples);
    eprintln!(
        "peak feed-forward demand: elbow {:.1} L/min at {t_fast:.2} s, elbow-slow {:.1} L/min",
        q_fast / lpm,
        q_slow / lpm
    );
    // measured 31.5 L/min at t = 7.13 s (in the second leg: the first takes 5 s) and 22.5 L/min
    assert!(q_fast > 1.2 * available && q_fast < 1.35 * available, "elbow {} L/min", q_fast / lpm);
    assert!(t_fast > 5.0 && t_fast < 11.5, "peak at {t_fast} s, not in the second leg");
    assert!(q_slow < 0.95 * available, "elbow-slow {} L/min", q_slow / lpm);
    assert!((q_slow / q_fast - 5.0 / 7.0).abs() < 0.02, "ratio {}", q_slow / q_fast);
    // so the limiter must act on the SPEC Elbow (γ < 1) and not on elbow-slow
    assert!(fast.metrics.min_gamma < 0.8, "elbow γ {}", fast.metrics.min_gamma);
    // with path time-scaling (the default) the planner's feed-forward stays within
    // margin · (Q_pump − Q_min) = 0.9 · 25 L/min (measured 22.5 L/min, σ ≥ 0.714 = 0.9 · 25/31.5)
    let ts = run("elbow", Fidelity::Reduced, Controller::PiLead, RegulatorChoice::Els);
    let (q_ts, _) = peak_feed_forward_demand(&m, &ts.samples);
    eprintln!("time-scaled: {:.1} L/min, σ_min {:.3}", q_ts / lpm, ts.metrics.min_time_scale);
    assert!(q_ts <= 0.9 * available * 1.02, "time-scaled elbow {} L/min", q_ts / lpm);
    assert!((ts.metrics.min_time_scale - 0.9 * available / q_fast).abs() < 0.03, "σ {}", ts.metrics.min_time_scale);
    assert_eq!(ts.metrics.min_gamma, 1.0);
}

/// Whether (r, z) lies on the SPEC Elbow's two legs (to 1 µm).
fn on_the_elbow(r: f64, z: f64) -> bool {
    let tol = 1e-6;
    ((r - 2.10).abs() < tol && (0.20 - tol..=0.60 + tol).contains(&z))
        || ((z - 0.20).abs() < tol && (1.40 - tol..=2.10 + tol).contains(&r))
}

#[test]
fn path_time_scaling_brings_the_spec_elbow_into_the_envelopes() {
    // SPEC Elbow (5 s legs) on hifi, ELS + MWMF + limiter + PI-lead, with path time-scaling:
    // the path is played at σ ≥ 0.69 (= 0.9 · (34 − 10)/31.5 with the hifi pump's 34 L/min
    // under load), 0.82 s longer (path time / run time 0.931), γ stays 1, and every envelope
    // holds against the time-scaled reference (measured Δr 0.23, Δz 0.66 cm, Δφ 0.32°,
    // ΔY ≤ 0.07 cm; without: Δr 7.69 cm, ΔY3 2.21 cm, γ 0.37).
    let on = scaled("elbow", Fidelity::Hifi, Controller::PiLead, true);
    let m = &on.metrics;
    assert_envelopes("elbow (time-scaled)", m, 2.0 * CM, 1.0, 0.5 * CM);
    assert!(m.min_gamma > 0.95, "γ {}", m.min_gamma);
    assert!(m.min_time_scale > 0.6 && m.min_time_scale < 0.8, "σ_min {}", m.min_time_scale);
    assert!(m.path_time_ratio > 0.9 && m.path_time_ratio < 0.97, "path/run time {}", m.path_time_ratio);
    assert!(m.min_ps_pa > 3.4e6, "P_s {}", m.min_ps_pa);
    // the whole path was played (to its final hold) and the reference never left its geometry:
    // the slowing changes the speed along the path, not the direction
    let (last, clock) = (on.samples.last().unwrap(), on.path_clock.last().unwrap());
    assert_eq!(on.path_clock.len(), on.samples.len());
    assert!(clock.path_time_s >= 11.0 && last.t > 11.5, "τ {} at t {}", clock.path_time_s, last.t);
    for s in on.samples.iter().filter(|s| s.through_planner) {
        assert!(
            on_the_elbow(s.x_ref[1], s.x_ref[2]),
            "t {}: reference ({}, {}) off the path",
            s.t,
            s.x_ref[1],
            s.x_ref[2]
        );
        let v = s.v_ref_rz;
        if v[0].hypot(v[1]) > 1e-3 {
            let vertical = (s.x_ref[1] - 2.10).abs() < 1e-6 && s.x_ref[2] > 0.20 + 1e-6;
            let along = if vertical { v[0].abs() / v[1].abs() } else { v[1].abs() / v[0].abs() };
            assert!(along < 1e-9, "t {}: velocity {v:?} not along the leg", s.t);
        }
    }
    let off = scaled("elbow", Fidelity::Hifi, Controller::PiLead, false).metrics;
    assert!(off.max_abs_dr_m > 2.0 * CM && off.min_gamma < 0.5, "off: Δr {} γ {}", off.max_abs_dr_m, off.min_gamma);
}

#[test]
fn the_overrun_gain_schedule_reduces_the_lowering_boom_ripple_under_the_limiter() {
    // flow-low on hifi (rate mode, 15 L/min, γ ≥ 0.40): with the boom lowering under its
    // weight the cap is ≈ 0 and the meter-out orifice sets the speed, ≈ 4/3 √(2.6 MPa / 1 MPa)
    // ≈ 2.2 × the compensated map's flow gain (thesis §4.4.4: "K_flow ≫ 1"). Dividing G_CQ's
    // flow error by that excess below 0.6 MPa of meter-in pressure: direction error while γ < 1
    // measured max 15.8° → 8.6°, 95th percentile 7.4° → 5.3° (seeds 2–4: 17–23° → 9–11° max,
    // 6.8–7.5° → 4.8–5.5° p95). Still above the 5° at its worst samples (documented).
    let base = hifi_table_4_1("flow-low", 1);
    let mut req = ScenarioRequest::new("flow-low", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    req.supervisor = Some(SupervisorConfig { overrun_gain_schedule_pa: Some(0.6e6), ..SupervisorConfig::default() });
    let sched = run_req(&req).metrics;
    let deg = |x: f64| x.to_degrees();
    eprintln!(
        "direction while γ < 1: max {:.2}° → {:.2}°, p95 {:.2}° → {:.2}°",
        deg(base.max_direction_error_rad),
        deg(sched.max_direction_error_rad),
        deg(base.p95_direction_error_rad),
        deg(sched.p95_direction_error_rad)
    );
    assert!(sched.direction_samples > 1000 && sched.min_gamma < 0.5, "the limiter acts: γ {}", sched.min_gamma);
    assert!(sched.max_direction_error_rad < 0.7 * base.max_direction_error_rad);
    assert!(sched.p95_direction_error_rad < 0.8 * base.p95_direction_error_rad);
    // P_s still held at the floor by the limiter
    assert!(sched.min_ps_smoothed_pa >= 3.5e6, "P_s {}", sched.min_ps_smoothed_pa);
}

/// `flow-low` on the hifi plant with an effect spec applied on top of the defaults.
fn flow_low_hifi_with(spec: &str) -> Metrics {
    let mut req = ScenarioRequest::new("flow-low", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
    req.supervisor = Some(SupervisorConfig::default());
    let mut pc = henre_sim_plant::PlantConfig::with_fidelity(Fidelity::Hifi);
    let mut e = pc.effects().unwrap();
    e.apply_spec(spec).unwrap();
    pc.set_effects(&e);
    req.plant = Some(pc);
    run_req(&req).metrics
}

#[test]
fn the_hifi_direction_error_under_the_limiter_comes_from_the_spool_stage_and_the_oil() {
    // Where the hifi plant's 15.8° (95th pct 7.4°) of `flow-low` comes from (measured, seed 1;
    // docs/hydraulic-control.md): the PVES's 40 Hz sample-and-hold (`spool_delay`: half a
    // period + 2 ms) replaced by a pure delay of the same mean (14.5 ms) gives 5.5° / 3.7°
    // (12.5 ms, Eq. 4.4: 5.1° / 3.3°); without the oil's compliance and the sensor noise
    // 1.7° / 0.7°. γ and the flows are the same in all three
    // (min γ 0.40–0.43): the limiter scales every command alike, the plant's ripple turns the
    // achieved direction. All with Table 4.1's controller.
    let base = hifi_table_4_1("flow-low", 1);
    let pure_delay = flow_low_hifi_with("spool_delay=pwm_hz:1000;delay_s:0.0145");
    let stiff = flow_low_hifi_with("-oil_compliance,-sensor_noise");
    for (n, m) in [("base", &base), ("pure delay", &pure_delay), ("stiff", &stiff)] {
        eprintln!(
            "{n}: direction while γ < 1 max {:.2}°, p95 {:.2}°, min γ {:.3}",
            m.max_direction_error_rad.to_degrees(),
            m.p95_direction_error_rad.to_degrees(),
            m.min_gamma
        );
        assert!(m.min_gamma < 0.5 && m.direction_samples > 1000, "{n}: γ {}", m.min_gamma);
    }
    assert!(base.p95_direction_error_rad.to_degrees() > 5.0);
    assert!(pure_delay.p95_direction_error_rad < 0.6 * base.p95_direction_error_rad);
    assert!(pure_delay.max_direction_error_rad < 0.5 * base.max_direction_error_rad);
    assert!(
        stiff.max_direction_error_rad.to_degrees() <= 5.0,
        "stiff: {}°",
        stiff.max_direction_error_rad.to_degrees()
    );
}

#[test]
fn the_flow_cycles_controller_keeps_the_direction_within_5_degrees_while_the_limiter_acts() {
    // flow-low on hifi (rate mode, 15 L/min): the achieved r–z velocity (plant truth, 0.2 s
    // means) against the commanded one while γ < 1. Table 4.1's controller: 15.8° (seed 1), the
    // boom lowering under its weight (meter-out-governed, ≈ 2.2 × the map's flow gain) rings on
    // its rod-side oil column, started by the surge after the spool clears the hifi valve's
    // wider overlap. `scenario::overrunning_load_controller` (the flow cycles' default): the
    // overrun flow gain, the band-limited pressure feedback, the dead-band search, G_f at 10 Hz
    // — measured max / 95th percentile 3.94° / 2.43° (seed 1), 3.97° / 2.68° (seed 3), seeds
    // 1–10 ≤ 4.85°.
    for seed in [1, 3] {
        let req = ScenarioRequest::new("flow-low", Fidelity::Hifi, Controller::PiLead, RegulatorChoice::Els);
        let m = run_seed(&req, seed).metrics;
        let (max, p95) = (m.max_direction_error_rad.to_degrees(), m.p95_direction_error_rad.to_degrees());
        eprintln!("seed {seed}: direction while γ < 1 max {max:.2}°, p95 {p95:.2}°, γ ≥ {:.3}", m.min_gamma);
        // the limiter acts for a real part of the run, down to γ ≈ 0.4
        assert!(m.min_gamma < 0.5 && m.gamma_active_fraction > 0.3, "γ {} / {}", m.min_gamma, m.gamma_active_fraction);
        assert!(m.direction_samples > 10_000, "{} direction samples", m.direction_samples);
        assert!(max <= 5.0, "seed {seed}: {max}°");
        assert!(m.min_ps_smoothed_pa >= 3.5e6, "P_s {}", m.min_ps_smoothed_pa);
    }
    let table = hifi_table_4_1("flow-low", 1);
    assert!(
        table.max_direction_error_rad.to_degrees() > 10.0,
        "Table 4.1: {}°",
        table.max_direction_error_rad.to_degrees()
    );
    // an empty supervisor config is Table 4.1's controller: the flow cycles' pieces are off
    let cfg = SupervisorConfig::from_toml_str("").unwrap();
    assert!(cfg.overrun_flow_gain_tau_s.is_none() && cfg.dead_band_search_m_s.is_none());
}
