//! The composed supervisor on the JD 47 machine file: safety on bad input, direction and
//! limiter behaviour, load sensing and regulator modes, and a small loop test (Eq. 4.52,
//! Eq. 4.57) against the test fixture actuator.

mod common;

use common::{LPM, TestActuator, command, frame, mid_pose};
use henre_machine::Machine;
use henre_machine::linkage::CylinderId;
use henre_shared_types::{CylinderMode, sensor_bits, valve_limits};
use henre_supervisor::config::{RegulatorMode, SupervisorConfig};
use henre_supervisor::relief_map::ReliefMap;
use henre_supervisor::supervisor::Supervisor;

fn supervisor(cfg: &SupervisorConfig) -> (Supervisor, Machine) {
    let m = Machine::jd47();
    (Supervisor::new(cfg, &m).expect("supervisor"), m)
}

fn neutral_spools(v: &[f64; 4]) -> bool {
    v.iter().all(|&x| x == valve_limits::SPOOL_NEUTRAL_V)
}

#[test]
fn builds_from_defaults_with_a_derived_swing_dead_zone() {
    let (s, m) = supervisor(&SupervisorConfig::default());
    let j = m.swing_cylinders(0.0).dlength_dtheta;
    let lever = j[0].abs().max(j[1].abs());
    assert!((s.swing_dead_zone_rad_s() - 1e-3 / lever).abs() < 1e-12);
    assert_eq!(s.faults().total(), 0);
}

#[test]
fn invalid_config_is_an_error_naming_the_field() {
    let mut c = SupervisorConfig::default();
    c.compensator.k_q = f64::NAN;
    let e = Supervisor::new(&c, &Machine::jd47()).err().expect("must fail");
    assert!(e.to_string().contains("compensator.k_q"), "{e}");
}

#[test]
fn bad_input_gives_neutral_and_counts_faults() {
    let (mut s, m) = supervisor(&SupervisorConfig::default());
    let y = mid_pose(&m);
    let cmd = command(y, [0.0, 0.05, 0.0, 0.0], CylinderMode::Rate);

    let mut f = frame(y);
    f.position[2] = f64::NAN;
    let out = s.step(&f, &cmd);
    assert!(neutral_spools(&out.spool_voltage) && out.relief_voltage == valve_limits::RELIEF_MIN_V);
    assert_eq!(s.faults().sensor, 1);

    // A required channel not flagged valid (ELS needs port pressures).
    let mut f = frame(y);
    f.valid &= !sensor_bits::CAP_PRESSURE;
    assert!(neutral_spools(&s.step(&f, &cmd).spool_voltage));
    assert_eq!(s.faults().sensor, 2);

    let mut bad = cmd;
    bad.velocity[1] = f64::INFINITY;
    assert!(neutral_spools(&s.step(&frame(y), &bad).spool_voltage));
    let mut bad = cmd;
    bad.mode[3] = 9;
    assert!(neutral_spools(&s.step(&frame(y), &bad).spool_voltage));
    let mut bad = cmd;
    bad.velocity[1] = 5.0; // beyond max_speed (1 m/s)
    assert!(neutral_spools(&s.step(&frame(y), &bad).spool_voltage));
    let mut bad = cmd;
    bad.header.schema_version = 77;
    assert!(neutral_spools(&s.step(&frame(y), &bad).spool_voltage));
    assert_eq!(s.faults().command, 4);

    // The next valid frame drives again, starting bumplessly (v_f = 0 at the measured pose).
    let out = s.step(&frame(y), &cmd);
    assert!(out.spool_voltage[1] > valve_limits::SPOOL_NEUTRAL_V);
    assert!(s.trace().v_f.iter().all(|v| v.abs() < 1e-9));
    assert!((s.trace().y_f[1] - y[1]).abs() < 1e-12);
    assert_eq!(s.faults().total(), 6);
}

#[test]
fn disabled_valves_give_neutral_without_a_fault() {
    let (mut s, m) = supervisor(&SupervisorConfig::default());
    let y = mid_pose(&m);
    let mut f = frame(y);
    f.enable_line = 0;
    let out = s.step(&f, &command(y, [0.0, 0.05, 0.0, 0.0], CylinderMode::Rate));
    assert!(neutral_spools(&out.spool_voltage));
    assert_eq!(s.faults().total(), 0);
}

#[test]
fn spool_direction_follows_the_command_and_hold_is_neutral() {
    let (mut s, m) = supervisor(&SupervisorConfig::default());
    let y = mid_pose(&m);
    let f = frame(y);
    let out = s.step(&f, &command(y, [0.2, 0.05, -0.05, 0.02], CylinderMode::Rate));
    assert!(out.spool_voltage[0] > 6.0 && out.spool_voltage[1] > 6.0, "{:?}", out.spool_voltage);
    assert!(out.spool_voltage[2] < 6.0 && out.spool_voltage[3] > 6.0, "{:?}", out.spool_voltage);
    assert!(out.spool_voltage.iter().all(|v| (valve_limits::SPOOL_MIN_V..=valve_limits::SPOOL_MAX_V).contains(v)));
    // Flow requests by direction: boom extends on the cap area, stick retracts on the rod area.
    let boom = m.cylinder(CylinderId::Boom);
    let stick = m.cylinder(CylinderId::Stick);
    let tr = *s.trace();
    assert!((tr.q_req_m3s[1] - boom.cap_area_m2 * tr.v_dc_star[1]).abs() < 1e-15);
    assert!((tr.q_req_m3s[2] - stick.rod_area_m2 * tr.v_dc_star[2]).abs() < 1e-15);
    let out = s.step(&f, &command(y, [0.2, 0.05, -0.05, 0.02], CylinderMode::Hold));
    assert!(neutral_spools(&out.spool_voltage));
    assert_eq!(out.v_dc_star, [0.0; 4]);
    // Position mode at the commanded pose: v_dc = 0 → inside the input dead-zone → neutral.
    let out = s.step(&f, &command(y, [0.0; 4], CylinderMode::Position));
    assert!(neutral_spools(&out.spool_voltage));
}

#[test]
fn flow_limiter_scales_every_request_by_one_gamma() {
    let (mut s, m) = supervisor(&SupervisorConfig::default());
    let y = mid_pose(&m);
    let mut f = frame(y);
    f.pump_flow_m3s = 15.0 * LPM;
    let out = s.step(&f, &command(y, [0.0, 0.1, -0.08, 0.1], CylinderMode::Rate));
    let tr = *s.trace();
    assert!(out.gamma < 1.0 && out.gamma > 0.0);
    let total: f64 = out.flow_command_m3s.iter().map(|q| q.abs()).sum();
    assert!((total - 5.0 * LPM).abs() < 1e-12, "bypass kept at Q_min: {}", total / LPM);
    for i in 1..4 {
        assert!((out.flow_command_m3s[i] - out.gamma * tr.q_req_m3s[i]).abs() < 1e-15);
    }
    // Without the meter the fallback (15 L/min) is assumed; with the limiter off γ = 1.
    f.valid &= !sensor_bits::PUMP_FLOW;
    f.pump_flow_m3s = f64::NAN;
    assert!((s.step(&f, &command(y, [0.0, 0.1, -0.08, 0.1], CylinderMode::Rate)).gamma - out.gamma).abs() < 1e-12);
    let mut cfg = SupervisorConfig::default();
    cfg.flow_limiter.enabled = false;
    let (mut s, _) = supervisor(&cfg);
    assert_eq!(s.step(&f, &command(y, [0.0, 0.1, -0.08, 0.1], CylinderMode::Rate)).gamma, 1.0);
}

#[test]
fn electronic_load_sensing_requests_the_driving_port_pressure() {
    let cfg = SupervisorConfig::default();
    let (mut s, m) = supervisor(&cfg);
    let y = mid_pose(&m);
    let mut f = frame(y);
    f.cap_pressure_pa[1] = 7e6;
    // Boom extends (cap 7 MPa), stick retracts (rod 5 MPa): P_sd,raw = 7 MPa.
    let cmd = command(y, [0.0, 0.05, -0.05, 0.0], CylinderMode::Rate);
    let out = s.step(&f, &cmd);
    assert_eq!(out.p_sd_raw_pa, 7e6);
    assert!((out.p_sd_mwmf_pa - (7e6 + cfg.load_sense.margin_pa)).abs() < 1e-6);
    let map = ReliefMap::nominal();
    assert!((out.relief_voltage - map.voltage_for(out.p_sd_mwmf_pa, cfg.flow_limiter.q_min_m3s)).abs() < 1e-12);
    // The motion stops: the raw demand drops to 0 at once, the MWMF holds the request.
    let stop = command(y, [0.0; 4], CylinderMode::Rate);
    let out = s.step(&f, &stop);
    assert_eq!(out.p_sd_raw_pa, 0.0);
    assert!((out.p_sd_mwmf_pa - (7e6 + cfg.load_sense.margin_pa)).abs() < 1e-6);
    // Long after: down to the floor.
    let mut out = out;
    for _ in 0..3000 {
        out = s.step(&f, &stop);
    }
    assert_eq!(out.p_sd_mwmf_pa, cfg.load_sense.floor_pa);
}

#[test]
fn regulator_modes() {
    let m = Machine::jd47();
    let y = mid_pose(&m);
    let f = frame(y);
    let cmd = command(y, [0.0, 0.05, 0.0, 0.0], CylinderMode::Rate);
    let mut cfg = SupervisorConfig { regulator: RegulatorMode::HydroMechanicalLs, ..Default::default() };
    let out = Supervisor::new(&cfg, &m).unwrap().step(&f, &cmd);
    assert_eq!((out.relief_voltage, out.p_sd_mwmf_pa), (valve_limits::RELIEF_MAX_V, 0.0));
    // Hydro-mechanical LS does not need the port pressures.
    let mut f2 = f;
    f2.valid &= !(sensor_bits::CAP_PRESSURE | sensor_bits::ROD_PRESSURE);
    assert!(Supervisor::new(&cfg, &m).unwrap().step(&f2, &cmd).spool_voltage[1] > 6.0);
    cfg.regulator = RegulatorMode::ConstantPressure;
    cfg.constant_pressure_pa = 9e6;
    let out = Supervisor::new(&cfg, &m).unwrap().step(&f, &cmd);
    assert_eq!(out.p_sd_mwmf_pa, 9e6);
    let v = ReliefMap::nominal().voltage_for(9e6, cfg.flow_limiter.q_min_m3s);
    assert!((out.relief_voltage - v).abs() < 1e-12 && v > 0.0 && v < 10.0);
}

#[test]
fn uncompensated_sections_open_less_with_a_larger_drop() {
    let m = Machine::jd47();
    let y = mid_pose(&m);
    let cfg = SupervisorConfig { pressure_compensated: false, ..Default::default() };
    let cmd = command(y, [0.0, 0.05, 0.0, 0.0], CylinderMode::Rate);
    let mut lo = frame(y);
    lo.supply_pressure_pa = 8e6;
    let mut hi = lo;
    hi.supply_pressure_pa = 12e6;
    let v_lo = Supervisor::new(&cfg, &m).unwrap().step(&lo, &cmd).spool_voltage[1];
    let v_hi = Supervisor::new(&cfg, &m).unwrap().step(&hi, &cmd).spool_voltage[1];
    assert!(v_lo > v_hi && v_hi > 6.0, "{v_lo} {v_hi}");
    // It needs the supply pressure.
    let mut f = lo;
    f.valid &= !sensor_bits::SUPPLY_PRESSURE;
    let mut s = Supervisor::new(&cfg, &m).unwrap();
    s.step(&f, &cmd);
    assert_eq!(s.faults().sensor, 1);
}

/// Track a boom ramp on the fixture actuator with flow gain K_flow; return the position error
/// y_d − y at the end of the ramp and after coming to rest.
fn boom_ramp(k_q: f64, k_flow: f64) -> (f64, f64) {
    let m = Machine::jd47();
    let mut cfg = SupervisorConfig::default();
    cfg.compensator.k_q = k_q;
    let mut s = Supervisor::new(&cfg, &m).unwrap();
    let boom = *m.cylinder(CylinderId::Boom);
    let y0 = mid_pose(&m);
    let mut act = TestActuator::new(m.valves[1], boom.cap_area_m2, boom.rod_area_m2, k_flow, y0[1]);
    let v = 0.02;
    let (ramp_s, rest_s) = (4.0, 2.0);
    let mut err_ramp = 0.0;
    let mut yd = y0[1];
    for k in 0..((ramp_s + rest_s) * 1000.0) as usize {
        let t = k as f64 * 1e-3;
        let vd = if t < ramp_s { v } else { 0.0 };
        let mut pos = y0;
        pos[1] = act.y;
        let mut cmd_pos = y0;
        cmd_pos[1] = yd;
        let out = s.step(&frame(pos), &command(cmd_pos, [0.0, vd, 0.0, 0.0], CylinderMode::Position));
        act.step(out.spool_voltage[1]);
        yd += vd * 1e-3;
        if k + 1 == (ramp_s * 1000.0) as usize {
            err_ramp = yd - act.y;
        }
    }
    assert_eq!(s.faults().total(), 0);
    (err_ramp, yd - act.y)
}

#[test]
fn pi_lead_removes_the_ramp_error_that_p_only_shows_eq_4_52() {
    // K_flow = 0.8 (Δ = −0.2): P-only settles at e = |Δ| v / ((1+Δ) K_p) = 0.2·0.02/(0.8·5) = 1 mm.
    let expected = 0.2 * 0.02 / (0.8 * 5.0);
    let (p_only, _) = boom_ramp(0.0, 0.8);
    assert!((p_only / expected - 1.0).abs() < 0.15, "P-only ramp error {p_only} vs {expected}");
    let (pi_lead, at_rest) = boom_ramp(5.0, 0.8);
    assert!(pi_lead.abs() < 0.1 * expected, "PI-lead ramp error {pi_lead}");
    // At rest the error is bounded by Δ_v/K_p = 0.2 mm (Eq. 4.57), plus the dead band's share.
    assert!(at_rest.abs() <= 0.2e-3 + 0.05e-3, "error at rest {at_rest}");
}

#[test]
fn limited_motion_keeps_its_task_space_direction() {
    use henre_machine::ControlPoint;
    let (mut s, m) = supervisor(&SupervisorConfig::default());
    let y = mid_pose(&m);
    let mut f = frame(y);
    f.pump_flow_m3s = 14.0 * LPM; // only 4 L/min for the valves
    let out = s.step(&f, &command(y, [0.0, 0.06, -0.05, 0.04], CylinderMode::Rate));
    assert!(out.gamma < 0.5, "limiter active: γ = {}", out.gamma);
    let joints = m.joints_from_actuators(&y).unwrap();
    let rates = |v: [f64; 4]| {
        let jr = m.joint_rates_from_actuator_rates(&joints, &v);
        let tv = m.jacobian(&joints, ControlPoint::Proximal).task_velocity(&jr);
        [tv[1], tv[2], tv[3]]
    };
    // Requested (v*_dc) and commanded (Q_cmd back through the direction's area) cylinder speeds.
    let tr = *s.trace();
    let mut v_cmd = [0.0; 4];
    for (i, id) in [(1, CylinderId::Boom), (2, CylinderId::Stick), (3, CylinderId::Bucket)] {
        let c = m.cylinder(id);
        let q = out.flow_command_m3s[i];
        v_cmd[i] = if q >= 0.0 { q / c.cap_area_m2 } else { q / c.rod_area_m2 };
    }
    let (a, b) = (rates(tr.v_dc_star), rates(v_cmd));
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let norm = |v: &[f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let angle = (dot / (norm(&a) * norm(&b))).clamp(-1.0, 1.0).acos();
    assert!(angle < 1e-9, "direction changed by {angle} rad");
    assert!((norm(&b) / norm(&a) - out.gamma).abs() < 1e-9);
}
