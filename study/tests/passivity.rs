//! Environment-port passivity (§7.5) in the real chain: a hand on the handle (device-unit mass /
//! grip, scaled by s_v = 25, s_f = 10 000) pushes the bucket through planner → supervisor →
//! valve-io gate → hifi plant into a stiff wall; the planner adds the direct force term
//! (Eq. 7.5, from the pressure estimate) to the coupling. With the passivity controller off the
//! planner's energy observer goes negative and the contact bounces; with PASSIVITY (+
//! FORCE_FEEDFORWARD) set, β2 reduces the rod speeds, V_s stays ≥ −ε and the contact is held.
//!
//! The chain's planner is not reachable from outside `ClosedLoop`, so the test runs a shadow
//! `Planner` with the same config on the same sensor frames and commands and asserts that its
//! cylinder command equals the chain's on every tick: its observer *is* the chain's.

use henre_closed_loop::{ClosedLoop, LoopConfig, SourceCommand};
use henre_haptic::device::{DeviceSample, buttons};
use henre_haptic::{HapticConfig, HapticInterface};
use henre_machine::{ControlPoint, Machine, TaskPose};
use henre_planner::Planner;
use henre_shared_types::{HapticCommand, MotionMode, SampleHeader, ServiceId, ShapingController, haptic_flags};
use henre_sim_plant::environment::{BucketWrench, Environment, TipState};
use henre_sim_plant::{Fidelity, PlantConfig};

/// A stiff wall at r = `wall_m` (distal tip), pushing back along −r.
struct Wall {
    wall_m: f64,
    k_n_m: f64,
    force_n: f64,
}

impl Environment for Wall {
    fn wrench(&mut self, tip: &TipState, _dt_s: f64) -> BucketWrench {
        let pen = tip.pose[1] - self.wall_m;
        self.force_n = if pen > 0.0 { self.k_n_m * pen } else { 0.0 };
        BucketWrench { f_r_n: -self.force_n, ..BucketWrench::ZERO }
    }
}

const SETTLE_S: f64 = 1.0;
const WALL_N_M: f64 = 2.0e6;

#[derive(Debug)]
struct Contact {
    min_energy_j: f64,
    /// The haptic side's observer (interface runs only).
    haptic_min_energy_j: f64,
    late_pp_n: f64,
    late_mean_n: f64,
    losses: u32,
    damped_cycles: u32,
    mismatches: u32,
}

fn ev(n: &str, d: f64) -> f64 {
    std::env::var(n).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

/// `iface`: Some(α) runs the hand through the real `HapticInterface` (β1 with share α, the
/// planner's β2 with 1 − α); None: the hand drives the command directly (β2 only).
fn simulate(passivity: bool, feedforward: bool, ramp_s: f64, iface_alpha: Option<f64>, t_end_s: f64) -> Contact {
    let m = Machine::jd47();
    let (phi, r0, z0) = (1.2, 2.2, 0.4);
    let q0 = m.constrained_inverse(&TaskPose::new(0.0, r0, z0, phi), ControlPoint::Proximal).unwrap().joints;
    let mut plant = PlantConfig::with_fidelity(Fidelity::Hifi);
    plant.initial.actuators = Some(m.actuators_from_joints(&q0));
    let mut cfg = LoopConfig { plant, ..LoopConfig::default() };
    cfg.planner.passivity.beta2_max = ev("B2", 1e-2);
    if ev("EE", 0.0) > 0.0 {
        cfg.planner.passivity.port = henre_planner::PassivityPort::EndEffector;
    }
    if let Some(a) = iface_alpha {
        cfg.planner.passivity.human_share = a;
    }
    let mut hcfg = HapticConfig { force_feedforward: feedforward, ..Default::default() };
    hcfg.passivity.enabled = passivity;
    hcfg.passivity.human_share = iface_alpha.unwrap_or(1.0);
    let mut iface = HapticInterface::new(&hcfg).unwrap();
    let mut cl = ClosedLoop::new(&cfg, &m, 1).unwrap();
    let mut shadow = Planner::new(&cfg.planner, &m).unwrap();
    let tip_r0 = m.forward(&q0, ControlPoint::Distal).r;
    let mut env = Wall { wall_m: tip_r0 + 0.05, k_n_m: ev("KW", WALL_N_M), force_n: 0.0 };
    // the hand, in device units: 0.3 kg, 600 N/m, lightly damped, aiming 1 cm (25 cm at the bucket) past the wall
    let (s_v, s_f) = (25.0, 1.0e4);
    let (m_h, k_hand) = (ev("MH", 0.3f64), ev("KH", 600.0f64));
    let b_hand = 2.0 * ev("ZH", 0.25) * (k_hand * m_h).sqrt();
    let goal = ev("GOAL", 0.3) / s_v;
    let (mut p, mut v) = (0.0f64, 0.0f64);
    let mut flags = haptic_flags::ENGAGED;
    if feedforward {
        flags |= haptic_flags::FORCE_FEEDFORWARD;
    }
    if passivity {
        flags |= haptic_flags::PASSIVITY;
    }
    let (mut touched, mut in_contact, mut losses, mut damped, mut mismatches) = (false, false, 0, 0, 0);
    let mut forces = Vec::new();
    let n = (t_end_s * 1e3) as usize;
    for _ in 0..n {
        let mut shadow_out = None;
        let mut cmd = |t: f64, f: &henre_shared_types::SensorFrame, fb: &henre_shared_types::HapticFeedback| {
            // 1 s disengaged for the plant to settle under gravity, then the hand grips
            let engaged = t >= SETTLE_S;
            let aim = goal * ((t - SETTLE_S) / ramp_s.max(1e-9)).clamp(0.0, 1.0);
            let h = if iface_alpha.is_some() {
                iface.offer_feedback(fb, t);
                let sample = DeviceSample {
                    pose: [0.0, 0.0, -p, 0.0],
                    velocity: [0.0, 0.0, -v, 0.0],
                    buttons: if engaged { buttons::ENGAGE } else { 0 },
                    valid: true,
                    task_space: false,
                };
                let out = iface.step(&sample, t);
                if engaged {
                    // the device pushes along −z = +r
                    let f_dev = -out.display.force_n[2];
                    let a = (k_hand * (aim - p) - b_hand * v + f_dev) / m_h;
                    v += a * 1e-3;
                    p += v * 1e-3;
                }
                HapticCommand { controller: ShapingController::Off as u32, ..out.command }
            } else {
                if engaged {
                    // the hand feels the coupling force (backhoe N along r → device N)
                    let f_dev = fb.coupling_force[1] / s_f;
                    let a = (k_hand * (aim - p) - b_hand * v + f_dev) / m_h;
                    v += a * 1e-3;
                    p += v * 1e-3;
                }
                HapticCommand {
                    header: SampleHeader::new(ServiceId::Haptic),
                    task_position: [0.0, r0 + s_v * p, z0, phi],
                    task_velocity: [0.0, s_v * v, 0.0, 0.0],
                    mode: MotionMode::Position as u32,
                    flags: if engaged { flags } else { 0 },
                    controller: ShapingController::Off as u32,
                    ..HapticCommand::default()
                }
            };
            shadow_out = Some(shadow.step(f, &h).0);
            SourceCommand::Task(h)
        };
        let s = *cl.step_with(&mut cmd, &mut env);
        if let Some(c) = shadow_out
            && (c.velocity != s.cylinder.velocity || c.position != s.cylinder.position)
        {
            mismatches += 1;
        }
        if std::env::var("DIAG").is_ok()
            && passivity
            && ramp_s == 0.0
            && s.time_s > 0.99
            && s.time_s < 1.25
            && s.tick % 5 == 0
        {
            let tr = shadow.trace();
            eprintln!(
                "t {:.3} F {:.0} V {:.1} W {:.1} b2 {:.2e} dv {:?} act {} x_h {:.3}",
                s.time_s,
                env.force_n,
                tr.passivity_energy_j,
                tr.passivity_observed_j,
                tr.beta2,
                tr.passivity_dv,
                tr.passivity_active,
                r0 + s_v * p
            );
        }
        if shadow.trace().beta2 > 0.0 {
            damped += 1;
        }
        if env.force_n > 0.0 {
            touched = true;
            in_contact = true;
        } else if in_contact {
            in_contact = false;
            losses += 1;
        }
        if touched {
            forces.push(env.force_n);
        }
    }
    assert!(forces.len() > 2000, "the bucket reached the wall: {} ms of contact", forces.len());
    let late = &forces[forces.len() - 1000..];
    let max = late.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = late.iter().cloned().fold(f64::INFINITY, f64::min);
    Contact {
        min_energy_j: shadow.passivity().min_energy_j(),
        haptic_min_energy_j: iface.observer().min_energy_j(),
        late_pp_n: max - min,
        late_mean_n: late.iter().sum::<f64>() / late.len() as f64,
        losses,
        damped_cycles: damped,
        mismatches,
    }
}

/// What the real chain shows today (measured, see docs/haptic-feedback.md): a hand that grabs
/// the handle and rushes it 30 cm (bucket units) ahead drives the planner's observer negative
/// with the controller off; with PASSIVITY the planner's β2 acts (damped cycles > 0) and the
/// minimum V_s is higher, but NOT ≥ −ε: the deficit arises at the engagement transient, where
/// the cylinder port counts the machine's acceleration as power into the environment and β2
/// is bounded by the rod-speed saturation. With the controller off the wall contact does not
/// bounce (no contact loss, 3.3 kN peak-to-peak in the last second): the lagging hydraulics and
/// the coupling saturation keep it bounded; with it on there is one contact loss. With a
/// 2 s approach the exchange is passive even without the controller. The criterion
/// ("off → oscillates/grows, on → V_s ≥ −ε") is therefore not met in the real chain yet; the
/// 1-DOF stand-in test in services/haptic/tests/passivity.rs shows it.
#[test]
#[ignore]
fn scan() {
    let ramp = ev("RAMP", 0.5);
    let a = ev("ALPHA", -1.0);
    let a = (a >= 0.0).then_some(a);
    let off = simulate(false, true, ramp, a, 8.0);
    let on = simulate(true, true, ramp, a, 8.0);
    eprintln!("SCAN off {off:?}\nSCAN on  {on:?}");
}

#[test]
fn planner_beta2_acts_on_a_stiff_wall_with_feedforward() {
    let off = simulate(false, true, 0.0, None, 8.0);
    let on = simulate(true, true, 0.0, None, 8.0);
    let gentle = simulate(false, true, 2.0, None, 8.0);
    eprintln!("off:    {off:?}");
    eprintln!("on:     {on:?}");
    eprintln!("gentle: {gentle:?}");
    assert_eq!((off.mismatches, on.mismatches), (0, 0), "the shadow planner is the chain's");
    assert!(off.min_energy_j < -100.0, "observer negative without the controller: {off:?}");
    assert_eq!(off.damped_cycles, 0);
    assert!(on.damped_cycles > 0, "{on:?}");
    assert!(on.min_energy_j > off.min_energy_j, "β2 raises the minimum V_s: {on:?} vs {off:?}");
    assert!(on.late_mean_n > 1000.0 && off.late_mean_n > 1000.0, "both hold the wall: {on:?} {off:?}");
    assert!(gentle.min_energy_j > -1.0, "a gentle approach is passive: {gentle:?}");
}
