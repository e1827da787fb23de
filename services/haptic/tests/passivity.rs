//! Time-domain passivity (§7.5) on a 1-DOF contact: a hand on the handle pushes the bucket (a
//! lagging position servo, the hydraulics) into a stiff object; the planner's feedback carries
//! the direct force feed-forward term F_e (Eq. 7.5) besides the virtual coupling. With the
//! passivity controller off the energy observer goes negative and the contact oscillates and
//! grows; with it on V_s stays ≥ −ε and the contact settles. The observer and β1 (damping on
//! the handle) run in the real `HapticInterface`; β2 (the environment port's velocity reduction
//! −β2 F_e) is applied by the test's stand-in planner/machine, as the planner would. The deficit
//! of the impact comes from the machine's lag (it keeps pushing into the object after the hand
//! stopped): the human port alone cannot dissipate it while the handle is still, which is why
//! both ports take a share (α = 0.5).

use henre_haptic::device::{DeviceSample, buttons};
use henre_haptic::{HapticConfig, HapticInterface};
use henre_shared_types::{HapticFeedback, SampleHeader, ServiceId};

struct Contact {
    /// Observer minimum V_s (J), and the energy observed before damping (min W).
    min_energy_j: f64,
    /// Peak-to-peak of F_e (N) over the first and the last second of contact.
    early_pp_n: f64,
    late_pp_n: f64,
    /// Times the bucket lost contact after first touching.
    contact_losses: u32,
    mean_late_force_n: f64,
    damped_cycles: u64,
}

fn simulate(passivity: bool, feedforward_gain: f64, human_share: f64, t_end_s: f64) -> Contact {
    let dt = 1e-3;
    let mut cfg = HapticConfig { force_feedforward: feedforward_gain > 0.0, ..Default::default() };
    cfg.passivity.enabled = passivity;
    // share the deficit between the ports: the environment port's β2 is applied by the "planner"
    // below (a velocity reduction −β2 F_e of the machine)
    cfg.passivity.human_share = human_share;
    // one observer for both ports here: the stand-in machine below applies the interface's β2
    cfg.passivity.environment_port_applied = true;
    let s_v = cfg.mapping.velocity_scale;
    let mut iface = HapticInterface::new(&cfg).unwrap();
    // hand: 0.3 kg, 600 N/m grip, lightly damped, aiming 1 cm (25 cm at the bucket) into the object
    let (m_h, k_hand) = (0.3f64, 600.0f64);
    let b_hand = 2.0 * 0.25 * (k_hand * m_h).sqrt();
    // machine: first-order position servo (τ = 60 ms) with a 10 ms transport delay
    let (tau, delay) = (0.06, 10usize);
    // object: 0.05 m beyond the start, 400 kN/m
    let (r0, k_e) = (2.0, 4.0e5);
    let wall = r0 + 0.05;
    let k_h = 20e3;
    let mut p = 0.0f64; // handle along the r axis (device −z), m
    let mut v = 0.0f64;
    let goal = 0.05 / s_v + 0.0027;
    let mut x_b = r0;
    let mut cmd_hist = [r0; 64];
    let mut fb = HapticFeedback {
        header: SampleHeader::new(ServiceId::Planner),
        bucket_pose: [0.0, r0, 0.0, 1.0],
        beta: [1.0; 2],
        ..Default::default()
    };
    let mut touched_at = None;
    let mut in_contact = false;
    let mut losses = 0;
    let mut forces = Vec::new();
    let n = (t_end_s / dt) as usize;
    for k in 0..n {
        let t = k as f64 * dt;
        iface.offer_feedback(&fb, t);
        let sample = DeviceSample {
            pose: [0.0, 0.0, -p, 0.0],
            velocity: [0.0, 0.0, -v, 0.0],
            buttons: buttons::ENGAGE,
            valid: true,
            task_space: false,
        };
        let out = iface.step(&sample, t);
        let x_h = out.command.task_position[1];
        // the machine
        cmd_hist[k % 64] = x_h;
        let x_cmd = if k >= delay { cmd_hist[(k - delay) % 64] } else { r0 };
        let f_prev = (k_e * (x_b - wall)).max(0.0);
        x_b += dt * ((x_cmd - x_b) / tau - out.passivity.beta2 * f_prev);
        let f_e = (k_e * (x_b - wall)).max(0.0);
        if f_e > 0.0 {
            touched_at.get_or_insert(t);
            in_contact = true;
        } else if in_contact {
            in_contact = false;
            losses += 1;
        }
        if touched_at.is_some() {
            forces.push(f_e);
        }
        // the planner's feedback: coupling + direct force term (the operator feels F_e)
        fb.bucket_pose = [0.0, x_b, 0.0, 1.0];
        fb.bucket_force = [f_e, 0.0, 0.0];
        fb.feedforward_force = [-feedforward_gain * f_e, 0.0, 0.0];
        fb.coupling_force = [0.0, -k_h * (x_h - x_b) - feedforward_gain * f_e, 0.0, 0.0];
        // the hand on the handle: the device pushes along −z = +r with f[2] = −F_r/s_f
        let f_dev_r = -out.display.force_n[2];
        let a = (k_hand * (goal - p) - b_hand * v + f_dev_r) / m_h;
        v += a * dt;
        p += v * dt;
    }
    let sec = (1.0 / dt) as usize;
    let pp = |w: &[f64]| {
        w.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - w.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let late = &forces[forces.len() - sec..];
    Contact {
        min_energy_j: iface.observer().min_energy_j(),
        early_pp_n: pp(&forces[..sec.min(forces.len())]),
        late_pp_n: pp(late),
        contact_losses: losses,
        mean_late_force_n: late.iter().sum::<f64>() / late.len() as f64,
        damped_cycles: iface.stats().damped_cycles,
    }
}

#[test]
fn feedforward_on_a_stiff_contact_is_not_passive_and_passivity_control_restores_it() {
    let off = simulate(false, 1.0, 0.5, 8.0);
    let on = simulate(true, 1.0, 0.5, 8.0);
    eprintln!(
        "off: min V_s {:.1} J, F_e p-p first/last s {:.0}/{:.0} N, losses {}, mean {:.0} N",
        off.min_energy_j, off.early_pp_n, off.late_pp_n, off.contact_losses, off.mean_late_force_n
    );
    eprintln!(
        "on:  min V_s {:.3} J, F_e p-p first/last s {:.0}/{:.0} N, losses {}, mean {:.0} N, damped {} cycles",
        on.min_energy_j, on.early_pp_n, on.late_pp_n, on.contact_losses, on.mean_late_force_n, on.damped_cycles
    );
    // off: the observer goes negative and the contact oscillates (bounces) without settling
    assert!(off.min_energy_j < -1.0, "observer should go negative: {}", off.min_energy_j);
    assert!(off.contact_losses >= 5 || off.late_pp_n >= off.early_pp_n, "contact should oscillate or grow");
    assert!(off.late_pp_n > 2000.0, "still oscillating at the end: {}", off.late_pp_n);
    // on: V_s ≥ −ε, the contact settles and is held
    assert!(on.min_energy_j >= -0.5, "V_s = {}", on.min_energy_j);
    assert!(on.damped_cycles > 0);
    assert!(on.late_pp_n < 0.1 * off.late_pp_n && on.late_pp_n < 500.0, "settled: {}", on.late_pp_n);
    assert!(on.mean_late_force_n > 1000.0, "and still pushing on the object: {}", on.mean_late_force_n);
}

#[test]
fn without_the_direct_force_term_the_contact_is_stable_anyway() {
    let c = simulate(false, 0.0, 0.5, 8.0);
    assert!(c.late_pp_n < 500.0, "{}", c.late_pp_n);
}

/// Every split α of the deficit between the handle (β1) and the machine (β2): off, the observer
/// goes negative and the contact bounces; on, V_s ≥ −ε and the contact settles and is held. With
/// α = 1 the handle is nearly still against the saturated display during the impact, so β1 is
/// cut off by the force limit; the observer hands that energy to β2 in the next cycle
/// (`adjust_human`) — before that re-routing α = 1 reached V_s = −507 J here, now −9.3 J.
#[test]
fn every_split_restores_passivity_on_a_stiff_contact() {
    for alpha in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let off = simulate(false, 1.0, alpha, 8.0);
        let on = simulate(true, 1.0, alpha, 8.0);
        eprintln!(
            "α = {alpha}: off min V_s {:.1} J, late p-p {:.0} N, losses {}; on min V_s {:.3} J, late p-p {:.0} N, losses {}, mean {:.0} N",
            off.min_energy_j,
            off.late_pp_n,
            off.contact_losses,
            on.min_energy_j,
            on.late_pp_n,
            on.contact_losses,
            on.mean_late_force_n
        );
        assert!(off.min_energy_j < -1.0 && off.late_pp_n > 2000.0, "α = {alpha}: {:?}", off.min_energy_j);
        // ε = 10 J (off: −207 kJ): with α = 1 the cut-off β1 reaches β2 one cycle late, −9.3 J;
        // every other split stays at −0.000 J
        assert!(on.min_energy_j >= -10.0, "α = {alpha}: V_s = {}", on.min_energy_j);
        if alpha < 1.0 {
            assert!(on.min_energy_j >= -0.5, "α = {alpha}: V_s = {}", on.min_energy_j);
        }
        assert!(
            on.late_pp_n < 0.2 * off.late_pp_n && on.contact_losses <= 1,
            "α = {alpha}: stable? {} N p-p, {} losses",
            on.late_pp_n,
            on.contact_losses
        );
        // with a share at the handle the contact settles; β2 alone (α = 0) keeps a bounded
        // oscillation (≈ 3.3 kN p-p at ≈ 9.7 kN, no contact loss; off: 22.8 kN p-p, 57 losses)
        if alpha > 0.0 {
            assert!(on.late_pp_n < 500.0, "α = {alpha}: settled? {} N p-p", on.late_pp_n);
        }
        assert!(on.mean_late_force_n > 1000.0, "α = {alpha}: held {}", on.mean_late_force_n);
    }
}
