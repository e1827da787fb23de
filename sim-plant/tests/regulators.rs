//! Issue 3 items not covered elsewhere: the constant relief regulator, the pump flow from the
//! engine speed, and the end stops (both levels).

mod common;

use common::*;
use henre_sim_plant::Regulator;

/// The constant relief (§4.2.2) holds its setting with the spools neutral and while a section
/// takes less than the pump flow minus the relief's regulating bypass.
#[test]
fn constant_relief_holds_its_setting() {
    let mut p = plant_with("all,-sensor_noise", Regulator::ConstantRelief, |c| c.constant_relief_pa = 6.0e6);
    let ticks = run(&mut p, 2.5, |t| inputs([N, if t >= 1.0 { 6.6 } else { N }, N, N], 0.0));
    let idle = mean(window(&ticks, 0.7, 1.0).map(|k| k.s.supply_pressure_pa));
    assert!((idle - 6.0e6).abs() < 0.1 * 6.0e6, "neutral: P_s {idle}");
    let moving: Vec<&Tick> = window(&ticks, 2.0, 2.5).collect();
    let ps = mean(moving.iter().map(|k| k.s.supply_pressure_pa));
    let bypass = mean(moving.iter().map(|k| k.bypass)) * 60_000.0;
    assert!(bypass > 10.0, "the relief still bypasses {bypass} L/min");
    assert!((ps - 6.0e6).abs() < 0.1 * 6.0e6, "boom moving: P_s {ps}");
    assert!(rate(&ticks, 1, 2.0, 2.5) > 0.005, "the boom moves");
    // the same machine on the electro-proportional relief at 0 V sits near its 0.6 MPa floor
    let mut ep = plant_with("all,-sensor_noise", Regulator::ElectroProportional, |_| {});
    let e = run(&mut ep, 1.0, |_| inputs([N; 4], 0.0));
    let ps_ep = mean(window(&e, 0.7, 1.0).map(|k| k.s.supply_pressure_pa));
    assert!(ps_ep < 1.5e6, "EP relief at 0 V: {ps_ep}");
}

/// Constant-displacement pump: flow ∝ engine speed (reduced: exactly; hifi: minus the
/// pressure-dependent volumetric loss of `pump_saturation`).
#[test]
fn pump_flow_follows_engine_speed() {
    for (spec, tol) in [("none", 1e-12), ("all,-sensor_noise", 0.08)] {
        let mut q = Vec::new();
        for speed in [1.0, 0.5, 0.25] {
            let mut p = plant_with(spec, Regulator::ElectroProportional, |_| {});
            let ticks = run(&mut p, 0.5, |_| {
                let mut i = inputs([N; 4], 3.0);
                i.pump_speed = speed;
                i
            });
            q.push(ticks.last().unwrap().pump);
        }
        let rated = machine().hydraulics.pump_flow_rated_m3s;
        assert!((q[0] - rated).abs() <= tol * rated, "{spec}: full speed {} vs rated {rated}", q[0]);
        assert!((q[1] / q[0] - 0.5).abs() <= tol, "{spec}: half speed {q:?}");
        assert!((q[2] / q[0] - 0.25).abs() <= tol, "{spec}: quarter speed {q:?}");
    }
}

/// End stops: a cylinder driven into its end stops there (inelastic: position at the stop,
/// rate zero), pressures stay finite and the plant carries on; on both levels.
#[test]
fn end_stops_hold_the_cylinder_at_its_stroke_end() {
    let m = machine();
    let (lo, hi) = m.joint_stops();
    for spec in ["none", "all,-sensor_noise"] {
        // bucket cylinder fully extended for 6 s: θ4 runs into a stop
        let mut p = plant_with(spec, Regulator::ElectroProportional, |_| {});
        let ticks = run(&mut p, 6.0, |_| inputs([N, N, N, 9.0], 7.0));
        let last = ticks.last().unwrap();
        let q4 = last.truth.joint_position[3];
        let at = (q4 - lo[3]).abs().min((q4 - hi[3]).abs());
        assert!(at < 1e-6, "{spec}: θ4 = {q4}, stops {} / {}", lo[3], hi[3]);
        assert!(last.truth.joint_velocity[3].abs() < 1e-9, "{spec}: rate {}", last.truth.joint_velocity[3]);
        let late: Vec<&Tick> = window(&ticks, 5.0, 6.0).collect();
        let y = late
            .iter()
            .map(|k| k.actuators[3])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v), a.1.max(v)));
        assert!(y.1 - y.0 < 1e-6, "{spec}: held at the stop {y:?}");
        assert!(late.iter().all(|k| k.s.cap_pressure_pa[3].is_finite() && k.s.rod_pressure_pa[3].is_finite()));
        assert_eq!(p.faults().invalid_input_ticks, 0);
        // and it leaves the stop when commanded back
        let back = run(&mut p, 1.0, |_| inputs([N, N, N, 3.0], 7.0));
        assert!(rate(&back, 3, 0.5, 1.0) < -0.01, "{spec}: retracts off the stop");
    }
}
