//! Environment-port passivity (§7.5) in the real chain: a hand (device units: 0.3 kg, a soft
//! lightly damped grip) holds the handle of the real `HapticInterface` (mapping s_v = 25,
//! s_f = 10 000, display saturation, observer + β1), which drives planner → supervisor →
//! valve-io gate → hifi plant into a stiff wall; the planner adds the direct force term
//! (Eq. 7.5, from the pressure estimate) to the coupling. Passivity off: both energy observers
//! go negative and the contact bounces. On (PASSIVITY + FORCE_FEEDFORWARD, α = 0.5): β1 on the
//! handle and the planner's β2 on the rod speeds share the deficit; V_s ≥ −ε on both sides and
//! the contact is held. Without the interface (`iface_alpha = None`) the hand drives the
//! command directly and only β2 acts.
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
    let p = Params {
        k_hand: ev("KH", 600.0),
        zeta: ev("ZH", 0.25),
        m_hand: ev("MH", 0.3),
        wall_n_m: ev("KW", WALL_N_M),
        goal_m: ev("GOAL", 0.3),
        beta2_max: ev("B2", 1e-2),
        end_effector: ev("EE", 0.0) > 0.0,
    };
    run(&p, passivity, feedforward, ramp_s, iface_alpha, t_end_s)
}

fn simulate_with(passivity: bool, alpha: Option<f64>, k_hand: f64, zeta: f64, wall_n_m: f64, ramp_s: f64) -> Contact {
    let p = Params { k_hand, zeta, m_hand: 0.3, wall_n_m, goal_m: 0.3, beta2_max: 1e-2, end_effector: false };
    run(&p, passivity, true, ramp_s, alpha, 8.0)
}

struct Params {
    k_hand: f64,
    zeta: f64,
    m_hand: f64,
    wall_n_m: f64,
    goal_m: f64,
    beta2_max: f64,
    end_effector: bool,
}

fn run(
    prm: &Params,
    passivity: bool,
    feedforward: bool,
    ramp_s: f64,
    iface_alpha: Option<f64>,
    t_end_s: f64,
) -> Contact {
    let m = Machine::jd47();
    let (phi, r0, z0) = (1.2, 2.2, 0.4);
    let q0 = m.constrained_inverse(&TaskPose::new(0.0, r0, z0, phi), ControlPoint::Proximal).unwrap().joints;
    let mut plant = PlantConfig::with_fidelity(Fidelity::Hifi);
    plant.initial.actuators = Some(m.actuators_from_joints(&q0));
    let mut cfg = LoopConfig { plant, ..LoopConfig::default() };
    cfg.planner.passivity.beta2_max = prm.beta2_max;
    if prm.end_effector {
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
    let mut env = Wall { wall_m: tip_r0 + 0.05, k_n_m: prm.wall_n_m, force_n: 0.0 };
    // the hand, in device units: 0.3 kg, 600 N/m, lightly damped, aiming 1 cm (25 cm at the bucket) past the wall
    let (s_v, s_f) = (25.0, 1.0e4);
    let (m_h, k_hand) = (prm.m_hand, prm.k_hand);
    let b_hand = 2.0 * prm.zeta * (k_hand * m_h).sqrt();
    let goal = prm.goal_m / s_v;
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

/// The case of the tests (scan others with the ignored `scan` test and the env variables
/// KH, ZH, MH, KW, GOAL, RAMP, ALPHA, B2, EE): a soft, lightly damped grip (200 N/m, ζ = 0.05)
/// ramping its aim 30 cm (bucket units) past a 3 MN/m wall in 0.5 s.
fn case(passivity: bool, alpha: Option<f64>) -> Contact {
    simulate_with(passivity, alpha, 200.0, 0.05, 3.0e6, 0.5)
}

#[test]
fn feedforward_on_a_stiff_wall_real_interface_and_planner_share_the_damping() {
    let off = case(false, Some(0.5));
    let on = case(true, Some(0.5));
    eprintln!("off: {off:?}");
    eprintln!("on:  {on:?}");
    assert_eq!((off.mismatches, on.mismatches), (0, 0), "the shadow planner is the chain's");
    // off: both observers go negative and the contact bounces
    assert!(off.haptic_min_energy_j < -100.0 && off.min_energy_j < -100.0, "{off:?}");
    assert!(off.losses >= 5 && off.late_pp_n > 2000.0, "contact oscillates: {off:?}");
    // on: β1 on the handle (α = 0.5) and β2 in the planner (1 − α); V_s ≥ −ε on both sides
    assert!(on.damped_cycles > 0, "the planner's β2 acted: {on:?}");
    assert!(on.haptic_min_energy_j >= -5.0 && on.min_energy_j >= -5.0, "V_s ≥ −ε: {on:?}");
    assert!(on.losses <= 1, "at most the first impact bounces: {on:?}");
    assert!(on.late_pp_n < 0.1 * off.late_pp_n && on.late_pp_n < 500.0, "settled: {on:?}");
    assert!(on.late_mean_n > 1000.0, "still pushing on the wall: {on:?}");
}

/// Documented limit: in the real chain the environment port alone (α = 0: β2 only, no β1)
/// does not settle this contact — the rod-speed reductions follow the oscillating cylinder
/// forces and the deficit arises while the handle is pushed back by the direct force term;
/// the human port alone (α = 1) does.
#[test]
fn beta2_alone_does_not_settle_the_contact_beta1_alone_does() {
    let b2 = case(true, Some(0.0));
    let b1 = case(true, Some(1.0));
    eprintln!("β2 only: {b2:?}");
    eprintln!("β1 only: {b1:?}");
    assert!(b2.damped_cycles > 0 && b2.losses >= 3, "{b2:?}");
    assert!(b1.losses <= 1 && b1.late_pp_n < 500.0 && b1.haptic_min_energy_j >= -5.0, "{b1:?}");
}

/// Exploration (not a check): `KH=200 ZH=0.05 KW=3e6 RAMP=0.5 ALPHA=0.5 cargo test -p henre-study
/// --test passivity scan -- --ignored --nocapture` prints off / on for any hand, wall and split
/// (ALPHA unset: the hand drives the command directly, no interface, β2 only).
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
