//! The thesis phenomena on the hifi plant (issue 3, "What it must show"): Fig. 4.7, 4.13–4.14,
//! 4.6, 4.26, 4.5, energy conservation and the closed-centre hold.

mod common;

use common::*;
use henre_sim_plant::{PlantConfig, Regulator};

/// Fig. 4.7: a negative boom step under hydro-mechanical load sensing. P_LS jumps up to P_r
/// (the boom rises: the rod side carries the load), P_s builds up to P_LS + margin, and P_s is
/// reproduced from P_LS by the first-order model of Eq. 4.5 (the figure's bottom panel).
#[test]
fn fig_4_7_load_sensing_pressure_follows_the_loaded_port() {
    let mut p = hifi("-sensor_noise", Regulator::LoadSensing);
    let h = p.machine().hydraulics;
    let ticks = run(&mut p, 1.6, |t| inputs([N, if t >= 0.3 { 4.5 } else { N }, N, N], 0.0));
    // before the step: standby, P_LS at its minimum
    let pre: Vec<&Tick> = window(&ticks, 0.2, 0.3).collect();
    let ps0 = mean(pre.iter().map(|k| k.s.supply_pressure_pa));
    assert!((0.9e6..1.6e6).contains(&ps0), "standby P_s {ps0}");
    // moving: P_LS ≈ P_r of the boom, P_s ≈ P_LS + margin
    let mov: Vec<&Tick> = window(&ticks, 1.0, 1.5).collect();
    let pls = mean(mov.iter().map(|k| k.s.load_sense_pressure_pa));
    let pr = mean(mov.iter().map(|k| k.s.rod_pressure_pa[1]));
    let ps = mean(mov.iter().map(|k| k.s.supply_pressure_pa));
    assert!(pr > 2.0e6, "the rod side carries the boom: P_r = {pr}");
    assert!((pls - pr).abs() < 0.05 * pr, "P_LS {pls} vs P_r {pr}");
    assert!((ps - pls - h.ls_margin_pa).abs() < 0.3e6, "P_s − P_LS = {} vs margin {}", ps - pls, h.ls_margin_pa);
    assert!(rate(&ticks, 1, 1.0, 1.5) < -0.01, "the boom cylinder retracts");
    // Eq. 4.5 with τ_Ps from P_LS: the model P_s tracks the plant's P_s through the transient
    let dt = 1e-3;
    let mut model = ps0;
    let mut err2 = 0.0;
    let mut n = 0.0;
    let mut offset = 0.0;
    for k in window(&ticks, 0.95, 1.0) {
        offset = k.s.supply_pressure_pa - k.s.load_sense_pressure_pa - h.ls_margin_pa; // bypass-flow rise
    }
    for k in &ticks {
        let target = k.s.load_sense_pressure_pa + h.ls_margin_pa + offset;
        model += dt / (h.tau_ps_s + dt) * (target - model);
        if k.t >= 0.3 && k.t < 1.0 {
            err2 += (model - k.s.supply_pressure_pa).powi(2);
            n += 1.0;
        }
    }
    let rms = (err2 / n).sqrt();
    assert!(rms < 0.25e6, "Eq. 4.5 model vs plant P_s: rms {rms} Pa");
    // P_LS rises with τ_LS once the spool opens: 63 % of the jump within 2.5 τ_LS of the start
    let start = ticks.iter().find(|k| k.s.load_sense_pressure_pa > ps0 - h.ls_margin_pa + 0.2e6).unwrap().t;
    let t63 = ticks.iter().find(|k| k.s.load_sense_pressure_pa > 0.63 * pls).unwrap().t;
    assert!(t63 - start < 0.08, "P_LS rise {} s", t63 - start);
}

/// Fig. 4.13–4.14: at a constant relief voltage P_s holds for bypass flow above ≈ 10 L/min
/// (rising slightly with flow) and falls off sharply below.
#[test]
fn fig_4_13_14_relief_pressure_needs_bypass_flow() {
    let lpm = 1.0 / 60_000.0;
    let mut p = hifi("-sensor_noise", Regulator::ElectroProportional);
    let start = p.state();
    let cfg = PlantConfig::default();
    for &v in &[3.0, 5.0, 7.0, 10.0] {
        let mut curve = Vec::new();
        for &speed in &[0.12, 0.2, 0.35, 0.55, 0.8, 1.0] {
            p.set_state(&start);
            let ticks = run(&mut p, 0.6, |_| {
                let mut i = inputs([N; 4], v);
                i.pump_speed = speed;
                i
            });
            let last: Vec<&Tick> = window(&ticks, 0.5, 0.6).collect();
            let q = mean(last.iter().map(|k| k.bypass));
            let ps = mean(last.iter().map(|k| k.s.supply_pressure_pa));
            curve.push((q / lpm, ps));
        }
        let set = cfg.relief_pressure(v);
        let above: Vec<&(f64, f64)> = curve.iter().filter(|c| c.0 > 12.0).collect();
        let below: Vec<&(f64, f64)> = curve.iter().filter(|c| c.0 < 6.0).collect();
        assert!(above.len() >= 3 && !below.is_empty(), "{curve:?}");
        for w in above.windows(2) {
            assert!(w[1].1 >= w[0].1, "P_s rises slightly with bypass flow at {v} V: {curve:?}");
        }
        for c in &above {
            assert!((c.1 - set).abs() < 0.1 * set, "{v} V, {:.1} L/min: {} vs setting {set}", c.0, c.1);
        }
        for c in &below {
            assert!(c.1 < 0.75 * set, "{v} V, {:.1} L/min: {} should fall off (setting {set})", c.0, c.1);
        }
    }
}

/// Fig. 4.6: the spool crosses its dead band in ≈ 50 ms with P_s > 2.76 MPa and in 100 ms or
/// more with P_s < 2.07 MPa (pilot pressure starved).
#[test]
fn fig_4_6_dead_band_crossing_time_depends_on_supply_pressure() {
    let crossing = |regulator: Regulator, relief: f64| -> (f64, f64) {
        let mut p = hifi("-sensor_noise", regulator);
        let v = p.machine().valves[1];
        let width = p.effects().param(henre_sim_plant::EffectId::Deadband, "width_scale").unwrap() * v.dead_band_m;
        let offset = p.effects().param(henre_sim_plant::EffectId::Deadband, "offset_m").unwrap();
        // a command just past the true dead band, as the inverse dead band gives at low speed
        let target = offset + 1.3 * width;
        let volts = v.voltage_from_spool(target);
        let mut times = Vec::new();
        let mut ps = 0.0;
        for phase in 0..5 {
            let t_cmd = 0.4 + 0.005 * phase as f64;
            let ticks =
                run(&mut p, 0.7, |t| inputs([N, if t >= t_cmd && t < t_cmd + 0.25 { volts } else { N }, N, N], relief));
            let pre: Vec<&Tick> = window(&ticks, t_cmd - 0.05, t_cmd).collect();
            ps = mean(pre.iter().map(|k| k.s.supply_pressure_pa));
            let out =
                ticks.iter().find(|k| k.t > t_cmd && k.spool[1] - offset > width).map(|k| k.t).unwrap_or(f64::NAN);
            times.push(out - t_cmd);
        }
        (mean(times.iter().copied()), ps)
    };
    let (fast, ps_high) = crossing(Regulator::ElectroProportional, 5.0);
    let (slow, ps_low) = crossing(Regulator::LoadSensing, 0.0);
    eprintln!("dead-band crossing: {fast} s at {ps_high} Pa, {slow} s at {ps_low} Pa");
    assert!(ps_high > 2.76e6 && ps_low < 2.07e6, "P_s {ps_high} / {ps_low}");
    assert!((0.035..0.075).contains(&fast), "crossing at high P_s: {fast} s");
    assert!((0.095..0.16).contains(&slow), "crossing at low P_s: {slow} s");
}

/// Fig. 4.26: with the pressure compensator the flow is nearly constant for ΔP above ≈ 1 MPa;
/// without it the flow is ∝ √ΔP (bucket extending at 7 V and 8 V).
#[test]
fn fig_4_26_compensated_flow_is_flat_uncompensated_follows_sqrt() {
    let measure = |compensators: bool, volts: f64| -> Vec<(f64, f64)> {
        let mut p = plant_with("all,-sensor_noise,-flow_meter_lag", Regulator::ElectroProportional, |c| {
            c.compensators = compensators;
        });
        let start = p.state();
        let mut pts = Vec::new();
        for &relief in &[2.2, 3.0, 4.0, 5.5, 7.0, 8.5] {
            p.set_state(&start);
            let _ = run(&mut p, 0.3, |_| inputs([N; 4], relief)); // pressure up first
            let ticks = run(&mut p, 0.6, |_| inputs([N, N, N, volts], relief));
            let w: Vec<&Tick> = window(&ticks, 0.35, 0.55).collect();
            let q = mean(w.iter().map(|k| k.inflow[3]));
            let dp = mean(w.iter().map(|k| k.s.supply_pressure_pa - k.s.cap_pressure_pa[3]));
            pts.push((dp, q));
        }
        pts
    };
    for &volts in &[7.0, 8.0] {
        let with = measure(true, volts);
        let flat: Vec<&(f64, f64)> = with.iter().filter(|c| c.0 > 1.3e6).collect();
        assert!(flat.len() >= 4, "{with:?}");
        let (lo, hi) = flat.iter().fold((f64::INFINITY, 0.0f64), |a, c| (a.0.min(c.1), a.1.max(c.1)));
        assert!(hi / lo < 1.1, "{volts} V with compensator: flow varies {lo}..{hi} over ΔP > 1.3 MPa: {with:?}");
        let without = measure(false, volts);
        let k: Vec<f64> = without.iter().filter(|c| c.0 > 0.3e6).map(|c| c.1 / c.0.sqrt()).collect();
        let (klo, khi) = k.iter().fold((f64::INFINITY, 0.0f64), |a, c| (a.0.min(*c), a.1.max(*c)));
        assert!(khi / klo < 1.1, "{volts} V without compensator: Q/√ΔP {k:?}");
        let qmin = without.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
        let qmax = without.iter().map(|c| c.1).fold(0.0, f64::max);
        assert!(qmax > 1.5 * qmin, "without compensator the flow grows with ΔP: {without:?}");
    }
}

/// Fig. 4.5: for P_s > 2 MPa the spool follows Eq. 4.4 (gain and phase at a few frequencies).
#[test]
fn fig_4_5_spool_response_matches_eq_4_4() {
    let mut p = hifi("-sensor_noise", Regulator::ElectroProportional);
    let v = p.machine().valves[2];
    let dynm = v.dynamics;
    let start = p.state();
    for &f_hz in &[0.5, 2.0, 5.0] {
        p.set_state(&start);
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let amp_v = 1.0; // ±1 V about neutral: ±2.33 mm, outside the dead band most of the time
        let gain_v = v.spool_travel_m / (v.full_extend_fraction - v.neutral_fraction) / v.supply_voltage_v;
        let periods = 6.0;
        let dur = 0.5 + periods / f_hz;
        let ticks = run(&mut p, dur, |t| inputs([N, N, N + amp_v * (w * t).sin(), N], 5.0));
        let (mut c, mut s, mut n) = (0.0, 0.0, 0.0);
        for k in window(&ticks, dur - periods / f_hz, dur) {
            c += k.spool[2] * (w * k.t).cos();
            s += k.spool[2] * (w * k.t).sin();
            n += 1.0;
        }
        let (re, im) = (2.0 * s / n, 2.0 * c / n);
        let gain = re.hypot(im) / (amp_v * gain_v);
        let phase = im.atan2(re);
        let (wn, z) = (dynm.omega_n_rad_s, dynm.zeta);
        let (dr, di) = (wn * wn - w * w, 2.0 * z * wn * w);
        let g_model = wn * wn / dr.hypot(di);
        let ph_model = -di.atan2(dr) - w * dynm.delay_s;
        let min_ps = ticks.iter().skip(300).map(|k| k.s.supply_pressure_pa).fold(f64::INFINITY, f64::min);
        assert!(min_ps > 2.0e6, "P_s {min_ps}");
        assert!((gain / g_model - 1.0).abs() < 0.06, "{f_hz} Hz: gain {gain} vs {g_model}");
        let dph = (phase - ph_model).to_degrees();
        assert!(dph.abs() < 8.0, "{f_hz} Hz: phase {} vs {} deg", phase.to_degrees(), ph_model.to_degrees());
    }
}

fn energy_drift(substeps: u32) -> (f64, f64) {
    let mut p = plant_with(
        "all,-friction,-leakage,-sensor_noise,-backlash,-temperature",
        Regulator::ElectroProportional,
        |c| {
            c.integration.substeps = substeps;
            c.initial.low_side_pressure_pa = 3.0e6; // no port near cavitation
        },
    );
    // kick the boom and the stick off their equilibrium: they oscillate on the oil springs
    let st = p.state();
    let mut cap = st.cap_pressure_pa;
    let mut rod = st.rod_pressure_pa;
    rod[1] += 1.5e6;
    cap[2] += 1.0e6;
    p.set_port_pressures(cap, rod);
    let reference = p.port_reference();
    let e0 = p.mechanical_energy() + p.oil_energy(&reference);
    let mut max_dev: f64 = 0.0;
    let mut max_ke: f64 = 0.0;
    for _ in 0..1000 {
        p.step(&inputs([N; 4], 5.0), true, &mut henre_sim_plant::NoEnvironment);
        let e = p.mechanical_energy() + p.oil_energy(&reference);
        max_dev = max_dev.max((e - e0).abs());
        max_ke = max_ke.max(p.kinetic_energy());
    }
    (max_dev, max_ke)
}

/// With friction and leakage off and the valves closed, the arm oscillating on the oil springs
/// conserves mechanical + compressed-oil energy to integration accuracy, and the error shrinks
/// with the sub-step.
#[test]
fn energy_is_conserved_with_friction_and_leakage_off() {
    let (dev10, ke) = energy_drift(10);
    let (dev40, _) = energy_drift(40);
    eprintln!("energy: error {dev10} J (10 sub-steps), {dev40} J (40), max KE {ke} J");
    assert!(ke > 0.5, "the arm must actually oscillate: max KE {ke} J");
    assert!(dev10 < 0.05 * ke, "energy error {dev10} J vs kinetic energy exchanged {ke} J");
    assert!(dev40 < 0.5 * dev10, "error shrinks with the step: {dev10} → {dev40}");
}

/// Closed-centre valves: with the spools neutral and no leakage a loaded cylinder holds after a
/// motion; with leakage it drifts.
#[test]
fn closed_centre_valves_hold_a_loaded_cylinder() {
    let drift = |spec: &str| {
        let mut p = plant_with(spec, Regulator::ElectroProportional, |_| {});
        let _ = run(&mut p, 1.5, |t| inputs([N, if t < 0.8 { 4.5 } else { N }, N, N], 7.0));
        let ticks = run(&mut p, 4.0, |_| inputs([N; 4], 7.0));
        let y: Vec<f64> = window(&ticks, 1.5, 4.0).map(|k| k.actuators[1]).collect();
        let pr = ticks.last().unwrap().s.rod_pressure_pa[1];
        (y[y.len() - 1] - y[0], pr)
    };
    let (d, pr) = drift("all,-leakage,-sensor_noise");
    assert!(pr > 1.0e6, "the boom is held by its rod side: {pr}");
    assert!(d.abs() < 2e-6, "drift {d} m in 2.5 s");
    let (dl, _) = drift("all,-sensor_noise");
    assert!(dl.abs() > 10.0 * d.abs().max(1e-7), "leakage drift {dl} m");
}
