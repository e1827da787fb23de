//! One test per effect: switched on alone over the reduced model, it changes the response the
//! way its physics says (and the reduced model does not show it).
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use henre_sim_plant::{EffectId, Regulator, StiffWall};

fn reduced() -> henre_sim_plant::Plant {
    plant_with("none", Regulator::ElectroProportional, |_| {})
}

fn alone(name: &str) -> henre_sim_plant::Plant {
    plant_with(name, Regulator::ElectroProportional, |_| {})
}

fn boom_step(volts: f64) -> impl Fn(f64) -> henre_shared_types::PlantInputs {
    move |t| inputs([N, if (0.3..1.3).contains(&t) { volts } else { N }, N, N], 7.0)
}

#[test]
fn flow_gain_scales_steady_speed_per_direction() {
    for (volts, key) in [(7.5, "gain_extend"), (4.5, "gain_retract")] {
        let r = run(&mut reduced(), 1.3, boom_step(volts));
        let mut p = alone("flow_gain");
        let g = p.effects().param(EffectId::FlowGain, key).unwrap();
        let e = run(&mut p, 1.3, boom_step(volts));
        let ratio = rate(&e, 1, 0.7, 1.2) / rate(&r, 1, 0.7, 1.2);
        assert!((ratio - g).abs() < 0.01, "{key}: speed ratio {ratio} vs K_flow {g}");
    }
}

#[test]
fn deadband_wider_overlap_swallows_a_small_command() {
    // the deadband-cross scenario commands 1.25 × the nominal overlap: the reduced model moves,
    // a 1.25 × wider true overlap (plus offset) leaves one direction without flow
    let m = machine();
    let s = henre_sim_plant::scenario::lookup("deadband-cross", &m).unwrap();
    let r = run(&mut reduced(), 3.0, |t| s.at(t));
    let e = run(&mut alone("deadband"), 3.0, |t| s.at(t));
    let travel = |ticks: &[Tick]| ticks.windows(2).map(|w| (w[1].actuators[1] - w[0].actuators[1]).abs()).sum::<f64>();
    let (tr, te) = (travel(&r), travel(&e));
    assert!(tr > 5e-3, "reduced moves {tr} m");
    assert!(te < 0.6 * tr, "with the wider dead band the boom moves less: {te} vs {tr}");
}

#[test]
fn spool_delay_pwm_hold_quantises_the_command_timing() {
    // onset of spool motion after a step at several phases: a fixed 12.5 ms in the reduced
    // model, 2 ms + 0–25 ms (the 40 Hz sample-and-hold) with the effect
    let onsets = |mut p: henre_sim_plant::Plant| -> Vec<f64> {
        let mut out = Vec::new();
        let start = p.state();
        for i in 0..6 {
            p.set_state(&start);
            let t0 = 0.1 + 0.004 * i as f64;
            let ticks = run(&mut p, 0.25, |t| inputs([N, if t >= t0 && t < t0 + 0.1 { 7.5 } else { N }, N, N], 7.0));
            let on = ticks.iter().find(|k| k.t > t0 && k.spool[1] > 1e-6).unwrap().t;
            out.push(on - t0);
        }
        out
    };
    let r = onsets(reduced());
    let e = onsets(alone("spool_delay"));
    let spread =
        |v: &[f64]| v.iter().fold(f64::NEG_INFINITY, |a, b| a.max(*b)) - v.iter().fold(f64::INFINITY, |a, b| a.min(*b));
    assert!(spread(&r) < 1.5e-3 && (r[0] - 0.0135).abs() < 1.5e-3, "reduced onsets {r:?}");
    assert!(spread(&e) > 0.012, "PWM hold spreads the onset over its period: {e:?}");
    assert!(e.iter().all(|d| *d > 0.002 && *d < 0.030), "{e:?}");
}

#[test]
fn pilot_starvation_slows_the_spool_at_low_supply_pressure() {
    let rise = |spec: &str, regulator: Regulator| {
        let mut p = plant_with(spec, regulator, |_| {});
        let ticks = run(&mut p, 0.6, |t| inputs([N, if t >= 0.2 { 7.0 } else { N }, N, N], 7.0));
        // time for the spool to reach 90 % of its command (2.33 mm)
        ticks.iter().find(|k| k.t > 0.2 && k.spool[1] > 0.9 * 2.333e-3).unwrap().t - 0.2
    };
    let base = rise("none", Regulator::LoadSensing);
    let starved = rise("pilot_starvation", Regulator::LoadSensing);
    let fed = rise("pilot_starvation", Regulator::ElectroProportional); // P_s = 8.6 MPa
    assert!(starved > 1.4 * base, "at LS standby the starved spool is slower: {starved} vs {base}");
    assert!((fed - base).abs() < 0.003, "with P_s high the pilot is fed: {fed} vs {base}");
}

#[test]
fn pump_saturation_feeds_the_lowest_pressure_first() {
    let m = machine();
    let s = henre_sim_plant::scenario::lookup("multi-step", &m).unwrap();
    let share = |mut p: henre_sim_plant::Plant| -> [f64; 4] {
        let ticks = run(&mut p, 2.0, |t| s.at(t));
        let w: Vec<&Tick> = window(&ticks, 1.2, 1.8).collect();
        std::array::from_fn(|j| mean(w.iter().map(|k| k.inflow[j])))
    };
    let r = share(reduced());
    let e = share(alone("pump_saturation"));
    let nominal: [f64; 4] = std::array::from_fn(|j| {
        let v = &m.valves[j];
        let volts = s.at(1.5).spool_voltage[j];
        v.nominal_flow(v.spool_from_voltage(volts)).abs()
    });
    // reduced: every section gets the same fraction of its demand
    let frac_r: Vec<f64> = (1..4).map(|j| r[j] / nominal[j]).collect();
    assert!(frac_r.iter().all(|f| (f - frac_r[0]).abs() < 0.02 && *f < 0.95), "even share {frac_r:?}");
    // effect: someone gets all it asks, someone less than the even share; and the pump gives less
    let frac_e: Vec<f64> = (1..4).map(|j| e[j] / nominal[j]).collect();
    assert!(frac_e.iter().any(|f| *f > 0.98) && frac_e.iter().any(|f| *f < frac_r[0] - 0.05), "priority {frac_e:?}");
    let (tr, te): (f64, f64) = (r.iter().sum(), e.iter().sum());
    assert!(te < tr, "volumetric efficiency: {te} < {tr}");
}

#[test]
fn compensator_saturation_gives_gain_above_one_at_high_supply_and_small_opening() {
    // boom lowering (gravity assisted, low load pressure) with a small spool opening at 13 MPa
    let step = |t: f64| inputs([N, if (0.3..1.3).contains(&t) { 6.6 } else { N }, N, N], 10.0);
    let r = run(&mut reduced(), 1.3, step);
    let e = run(&mut alone("compensator_saturation"), 1.3, step);
    let ratio = rate(&e, 1, 0.7, 1.2) / rate(&r, 1, 0.7, 1.2);
    assert!(ratio > 1.15, "saturated compensator lets more than the nominal flow through: {ratio}");
    // at a moderate supply the compensator regulates: same speed as the ideal one
    let mid = |t: f64| inputs([N, if (0.3..1.3).contains(&t) { 7.5 } else { N }, N, N], 5.0);
    let r = run(&mut reduced(), 1.3, mid);
    let e = run(&mut alone("compensator_saturation"), 1.3, mid);
    let ratio = rate(&e, 1, 0.7, 1.2) / rate(&r, 1, 0.7, 1.2);
    assert!((ratio - 1.0).abs() < 0.03, "regulating: {ratio}");
}

#[test]
fn friction_adds_force_against_the_motion() {
    let m = machine();
    let boom = m.cylinder(henre_machine::CylinderId::Boom);
    let force = |ticks: &[Tick]| {
        mean(
            window(ticks, 0.8, 1.2)
                .map(|k| boom.cap_area_m2 * k.s.cap_pressure_pa[1] - boom.rod_area_m2 * k.s.rod_pressure_pa[1]),
        )
    };
    for volts in [4.5, 7.5] {
        let r = run(&mut reduced(), 1.3, boom_step(volts));
        let mut p = alone("friction");
        let e = run(&mut p, 1.3, boom_step(volts));
        let v = rate(&e, 1, 0.8, 1.2);
        let d = force(&e) - force(&r);
        // expected: b_v v + b_q |v| v + Coulomb (the boom is the reference cylinder)
        let get = |k| p.effects().param(EffectId::Friction, k).unwrap();
        let (bv, bq) = if v > 0.0 {
            (get("bv_extend_ns_m"), get("bq_extend_ns2_m2"))
        } else {
            (get("bv_retract_ns_m"), get("bq_retract_ns2_m2"))
        };
        let want = bv * v + bq * v.abs() * v + get("coulomb_n") * v.signum();
        assert!((d - want).abs() < 0.15 * want.abs(), "v {v}: hydraulic force changes by {d} N, friction {want} N");
    }
}

#[test]
fn backlash_lets_the_swing_frame_lag_the_cylinders_at_reversal() {
    let m = machine();
    let s = henre_sim_plant::scenario::lookup("swing-sine", &m).unwrap();
    let r = run(&mut reduced(), 6.0, |t| s.at(t));
    let mut p = alone("backlash");
    let gap = p.effects().param(EffectId::Backlash, "gap_rad").unwrap();
    let e = run(&mut p, 6.0, |t| s.at(t));
    let lag = |ticks: &[Tick]| ticks.iter().map(|k| (k.s.position[0] - k.drive).abs()).fold(0.0, f64::max);
    assert!(lag(&r) < 1e-12, "no backlash in the reduced model");
    let l = lag(&e);
    assert!((l - 0.5 * gap).abs() < 0.05 * gap, "frame lags the drive by half the gap: {l} vs {}", 0.5 * gap);
    // the swing still follows overall
    let moved = e.iter().map(|k| k.s.position[0]).fold(0.0, |a: f64, b| a.max(b.abs()));
    assert!(moved > 0.1, "swing amplitude {moved} rad");
}

#[test]
fn oil_compliance_delays_motion_until_pressure_builds_and_rings_after_a_stop() {
    let r = run(&mut reduced(), 2.0, boom_step(4.5));
    let e = run(&mut alone("oil_compliance"), 2.0, boom_step(4.5));
    // motion starts later: pressure must first build in the rod side
    let start = |ticks: &[Tick]| ticks.iter().find(|k| k.actuators[1] < ticks[0].actuators[1] - 2e-4).unwrap().t;
    assert!(start(&e) > start(&r) + 0.003, "{} vs {}", start(&e), start(&r));
    // after the stop the rod pressure rings on the oil spring; the reduced model just holds
    let ring = |ticks: &[Tick]| {
        let p: Vec<f64> = window(ticks, 1.35, 1.8).map(|k| k.s.rod_pressure_pa[1]).collect();
        p.iter().fold(0.0f64, |a, b| a.max(*b)) - p.iter().fold(f64::INFINITY, |a, b| a.min(*b))
    };
    assert!(ring(&r) < 1e3, "reduced holds steady: {}", ring(&r));
    assert!(ring(&e) > 0.2e6, "oil spring rings: {}", ring(&e));
}

#[test]
fn leakage_makes_a_loaded_cylinder_drift() {
    let hold = |_t: f64| inputs([N; 4], 7.0);
    let r = run(&mut reduced(), 5.0, hold);
    let e = run(&mut alone("leakage"), 5.0, hold);
    let d = |ticks: &[Tick]| ticks.last().unwrap().actuators[1] - ticks[0].actuators[1];
    assert_eq!(d(&r), 0.0, "reduced holds exactly");
    // the boom is held by its rod side: it leaks, the boom sinks, the cylinder extends
    assert!(d(&e) > 1e-5, "boom drift {} m in 5 s", d(&e));
    let _ = hold(0.0);
}

#[test]
fn flow_meter_lag_filters_a_pump_flow_step() {
    let step = |t: f64| {
        let mut i = inputs([N; 4], 7.0);
        i.pump_speed = if t < 0.2 { 1.0 } else { 0.5 };
        i
    };
    let r = run(&mut reduced(), 0.6, step);
    let mut p = alone("flow_meter_lag");
    let tau = p.effects().param(EffectId::FlowMeterLag, "tau_s").unwrap();
    let e = run(&mut p, 0.6, step);
    let q0 = r[150].s.pump_flow_m3s;
    let q1 = r.last().unwrap().s.pump_flow_m3s;
    assert!((r[205].s.pump_flow_m3s - q1).abs() < 1e-9, "the reduced meter reads the pump at once");
    let target = q0 - 0.632 * (q0 - q1);
    let t63 = e.iter().find(|k| k.t > 0.2 && k.s.pump_flow_m3s < target).unwrap().t - 0.2;
    assert!((t63 - tau).abs() < 0.15 * tau, "63 % after {t63} s (τ = {tau})");
}

#[test]
fn relief_bypass_dependence_loses_pressure_at_low_pump_flow() {
    let m = machine();
    let s = henre_sim_plant::scenario::lookup("pump-sweep", &m).unwrap();
    let r = run(&mut reduced(), 10.0, |t| s.at(t));
    let e = run(&mut alone("relief_bypass_dependence"), 10.0, |t| s.at(t));
    let ps = |ticks: &[Tick], t: f64| ticks.iter().find(|k| k.t >= t).unwrap().s.supply_pressure_pa;
    assert!((ps(&r, 1.0) - ps(&r, 9.9)).abs() < 1e3, "reduced: P_s independent of the bypass");
    // speed 0.91 at 1 s (32 L/min), 0.11 at 9.9 s (≈ 4 L/min)
    assert!(ps(&e, 1.0) > ps(&r, 1.0), "above the knee P_s rises slightly with flow");
    assert!(ps(&e, 9.9) < 0.6 * ps(&r, 9.9), "below the knee it falls off: {}", ps(&e, 9.9));
}

#[test]
fn rigid_body_adds_inertial_load_during_acceleration() {
    // boom raised: the rod pressure carries gravity; the effect adds M Θ̈ + V while the boom
    // accelerates and nothing once it moves steadily
    let r = run(&mut reduced(), 1.3, boom_step(3.5));
    let e = run(&mut alone("rigid_body"), 1.3, boom_step(3.5));
    let steady = mean(window(&r, 0.9, 1.2).map(|k| k.s.rod_pressure_pa[1]));
    let diff = |a: f64, b: f64| {
        window(&e, a, b)
            .zip(window(&r, a, b))
            .map(|(x, y)| (x.s.rod_pressure_pa[1] - y.s.rod_pressure_pa[1]).abs())
            .fold(0.0, f64::max)
    };
    assert!(diff(0.3, 0.5) > 0.05 * steady, "inertial pressure while accelerating: {} of {steady}", diff(0.3, 0.5));
    // steady cylinder speed still accelerates the joint a little (the lever ∂y/∂θ changes)
    assert!(diff(0.9, 1.2) < 0.3 * diff(0.3, 0.5), "steady motion: {} vs {}", diff(0.9, 1.2), diff(0.3, 0.5));
}

#[test]
fn sensor_noise_is_seeded_gaussian_and_quantised() {
    let run_seed = |seed: u64| {
        let mut e = henre_sim_plant::Effects::none();
        e.apply_spec("sensor_noise").unwrap();
        let mut c = henre_sim_plant::PlantConfig::default();
        c.set_effects(&e);
        let mut p = henre_sim_plant::Plant::new(&c, &machine(), seed).unwrap();
        run(&mut p, 1.2, |_| inputs([N; 4], 7.0)).iter().skip(200).map(|k| k.s.supply_pressure_pa).collect::<Vec<f64>>()
    };
    let (a, b, c) = (run_seed(3), run_seed(3), run_seed(4));
    assert_eq!(a, b, "same seed, same readings");
    assert_ne!(a, c, "another seed, other readings");
    let clean = run(&mut reduced(), 1.0, |_| inputs([N; 4], 7.0)).last().unwrap().s.supply_pressure_pa;
    let m = mean(a.iter().copied());
    let sd = (mean(a.iter().map(|x| (x - m).powi(2)))).sqrt();
    let sigma = henre_sim_plant::EffectId::SensorNoise.spec().params[0].default;
    assert!((m - clean).abs() < 5.0 * sigma / (a.len() as f64).sqrt() + 5e3, "unbiased: {m} vs {clean}");
    assert!((sd / sigma - 1.0).abs() < 0.3, "σ {sd} vs {sigma}");
    let lsb = 34.5e6 / 4096.0;
    assert!(a.iter().all(|x| ((x / lsb) - (x / lsb).round()).abs() < 1e-6), "readings on the ADC grid");
}

#[test]
fn temperature_warms_the_oil_and_raises_the_flow() {
    let mut p = plant_with("temperature=initial_c:60;final_c:70;tau_s:5", Regulator::ElectroProportional, |_| {});
    let r = run(&mut reduced(), 1.3, boom_step(7.5));
    let e = run(&mut p, 1.3, boom_step(7.5));
    let k = p.effects().param(EffectId::Temperature, "gain_per_k").unwrap();
    let ratio = rate(&e, 1, 0.7, 1.2) / rate(&r, 1, 0.7, 1.2);
    let t_mid = mean(window(&e, 0.7, 1.2).map(|k| k.s.oil_temperature_c));
    let want = 1.0 + k * (t_mid - 40.0);
    assert!((ratio - want).abs() < 0.01, "hot oil: speed ratio {ratio} vs {want}");
    let t_end = e.last().unwrap().s.oil_temperature_c;
    assert!(t_end > 61.5 && t_end < 70.0, "warming towards 70 °C: {t_end}");
    assert_eq!(r.last().unwrap().s.oil_temperature_c, 40.0, "reduced at the reference temperature");
}

/// The soil crate's model plugs in as the environment: digging down into the ground meets
/// resistance, fills the truth's soil flags, and the reduced and hifi plants both run with it.
#[test]
fn soil_environment_resists_digging_on_both_levels() {
    let m = machine();
    // start with the tip 15 cm above the ground (surface at z = −0.356 m), bucket teeth down
    let pose = henre_machine::TaskPose::new(0.0, 2.0, -0.2, 1.9);
    let joints = m.inverse(&pose, henre_machine::ControlPoint::Distal).unwrap();
    let start = m.actuators_from_joints(&joints);
    for spec in ["none", "all,-sensor_noise"] {
        let mut p = plant_with(spec, Regulator::ElectroProportional, |c| c.initial.actuators = Some(start));
        let mut soil = henre_soil::Soil::new(&henre_soil::SoilConfig::default(), &m).unwrap();
        // boom down (cylinder extends) pushes the bucket into the ground
        let ticks = run_env(&mut p, 3.0, |_| inputs([N, 7.5, N, N], 8.0), &mut soil);
        assert_eq!(ticks[0].truth.soil_contact, 0, "{spec}: starts above the ground");
        let first = ticks.iter().find(|k| k.truth.soil_contact == 1).map(|k| k.t);
        assert!(first.is_some(), "{spec}: the bucket reaches the soil");
        let last = ticks.last().unwrap();
        assert!(last.truth.soil_contact == 1, "{spec}: still in the soil");
        assert!(
            last.truth.bucket_force[1] < -500.0,
            "{spec}: the bucket pushes down on the soil: {:?}",
            last.truth.bucket_force
        );
        let free = rate(&ticks, 1, 0.3, 0.5);
        let end = rate(&ticks, 1, 2.5, 3.0);
        assert!(end < 0.5 * free, "{spec}: the soil slows the boom: {end} vs {free}");
    }
}

/// Both plant levels accept an environment: pressing the bucket into a stiff wall raises the
/// contact force until the cylinders stall; the truth reports the force on the environment.
#[test]
fn both_levels_push_against_a_wall_until_stall() {
    for spec in ["none", "all,-sensor_noise"] {
        let mut p = plant_with(spec, Regulator::ElectroProportional, |_| {});
        let pose = p.machine().forward(&p.state().joints, henre_machine::ControlPoint::Distal);
        let mut wall = StiffWall::wall(pose.r + 0.01);
        // stick out (cylinder retracts: θ3 grows, the tip moves out) into the wall
        let ticks = run_env(&mut p, 3.0, |_| inputs([N, N, 4.5, N], 7.0), &mut wall);
        let f = ticks.last().unwrap().truth.bucket_force[0];
        assert!(f > 500.0, "{spec}: the bucket pushes the wall outwards: {f} N");
        let free = rate(&ticks, 2, 0.1, 0.2).abs();
        let v = rate(&ticks, 2, 2.5, 3.0).abs();
        assert!(v < 0.05 * free, "{spec}: stalled against the wall: {v} m/s (free {free} m/s)");
        assert!(wall.peak_force_n > 500.0 && wall.peak_force_n < 5e4, "{spec}: peak {}", wall.peak_force_n);
    }
}
