//! The plant's contract: enable semantics, bad input, determinism, state snapshots,
//! re-initialisation from measurements, stall, the batch runner and step-size convergence.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use henre_shared_types::{PlantInputs, sensor_bits};
use henre_sim_plant::runner::{self, RunOptions};
use henre_sim_plant::{Fidelity, MeasuredState, NoEnvironment, Plant, PlantConfig, Regulator};

fn both() -> Vec<(&'static str, Plant)> {
    vec![
        ("reduced", Plant::new(&PlantConfig::with_fidelity(Fidelity::Reduced), &machine(), 1).unwrap()),
        ("hifi", Plant::new(&PlantConfig::with_fidelity(Fidelity::Hifi), &machine(), 1).unwrap()),
    ]
}

#[test]
fn valves_are_powered_only_with_both_relay_halves() {
    for (name, p) in both() {
        let start = p.state();
        let mut p = p;
        for (enable, safety, moves) in [(1u32, true, true), (1, false, false), (0, true, false), (0, false, false)] {
            p.set_state(&start);
            let mut env = NoEnvironment;
            let mut i = inputs([N, 7.5, N, N], 7.0);
            i.enable = enable;
            let mut last = None;
            for _ in 0..300 {
                last = Some(p.step(&i, safety, &mut env));
            }
            let (s, t) = last.unwrap();
            let x = p.state().spools[1].x_m;
            assert_eq!(s.enable_line, u32::from(moves), "{name}");
            assert_eq!(t.valves_powered, u32::from(moves), "{name}");
            if moves {
                assert!(x > 2e-3, "{name}: powered spool follows the command: {x}");
            } else {
                assert!(x.abs() < 1e-9, "{name}: unpowered spool neutral: {x}");
            }
        }
        // dropping the relay mid-stroke springs the spool back at once (no delay)
        p.set_state(&start);
        let mut env = NoEnvironment;
        for _ in 0..300 {
            p.step(&inputs([N, 7.5, N, N], 7.0), true, &mut env);
        }
        for _ in 0..3 {
            p.step(&inputs([N, 7.5, N, N], 7.0), false, &mut env);
        }
        let x0 = p.state().spools[1].x_m;
        for _ in 0..200 {
            p.step(&inputs([N, 7.5, N, N], 7.0), false, &mut env);
        }
        assert!(x0 < 3.5e-3 - 2e-5, "{name}: already returning after 3 ms (no delay): {x0}");
        assert!(p.state().spools[1].x_m.abs() < 2e-5, "{name}");
    }
}

#[test]
fn invalid_inputs_are_neutral_and_counted_never_a_panic() {
    for (name, mut p) in both() {
        let mut env = NoEnvironment;
        let bad = [
            PlantInputs { spool_voltage: [f64::NAN, 15.0, -1.0, f64::INFINITY], ..inputs([N; 4], 7.0) },
            PlantInputs { relief_voltage: f64::NAN, pump_speed: 2.0, enable: 7, ..inputs([8.0; 4], 7.0) },
        ];
        for i in &bad {
            for _ in 0..200 {
                let (s, t) = p.step(i, true, &mut env);
                assert!(s.position.iter().chain(&s.cap_pressure_pa).all(|v| v.is_finite()), "{name}");
                assert!(t.joint_position.iter().all(|v| v.is_finite()));
            }
            let st = p.state();
            assert!(st.spools.iter().all(|s| s.x_m.abs() < 1e-4), "{name}: neutral {:?}", st.spools.map(|s| s.x_m));
        }
        let f = p.faults();
        assert_eq!(f.invalid_input_ticks, 400, "{name}");
        assert_eq!(f.invalid_spool_voltage, [200, 200, 200, 200]);
        assert_eq!((f.invalid_relief_voltage, f.invalid_pump_speed, f.invalid_enable), (200, 200, 200));
        assert_eq!(f.numeric_resets, 0);
    }
}

#[test]
fn same_seed_same_bytes_and_snapshots_continue_exactly() {
    let m = machine();
    let sched = henre_sim_plant::scenario::lookup("multi-step", &m).unwrap();
    let dir = std::env::temp_dir().join(format!("henre-sim-plant-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = |name: &str, seed: u64| {
        let mut p = Plant::new(&PlantConfig::default(), &m, seed).unwrap();
        let path = dir.join(name);
        let opts = RunOptions {
            duration_s: 1.0,
            log: Some(path.clone()),
            plot: None,
            title: String::new(),
            safety_enable: true,
        };
        runner::run_open_loop(&mut p, &sched, &mut NoEnvironment, &opts).unwrap();
        std::fs::read(path).unwrap()
    };
    let (a, b, c) = (log("a.csv", 5), log("b.csv", 5), log("c.csv", 6));
    assert_eq!(a, b, "same seed ⇒ same bytes");
    assert_ne!(a, c, "the noise depends on the seed");
    // the log reads back with every sensor channel and the truth
    let back = henre_runlog::csv::read_log_from(&a[..]).unwrap();
    assert_eq!(back.records.len(), 1000);
    assert!(back.require(henre_runlog::csv::REPLAY_COLUMNS).is_ok());
    assert!(back.report.has_group(henre_runlog::csv::Group::Truth));

    // snapshot and restore: the continuation is bit-identical
    let mut p = Plant::new(&PlantConfig::default(), &m, 9).unwrap();
    let mut env = NoEnvironment;
    for k in 0..700 {
        p.step(&sched.at(k as f64 * 1e-3), true, &mut env);
    }
    let snap = p.state();
    let cont = |p: &mut Plant| -> Vec<[f64; 4]> {
        let mut env = NoEnvironment;
        (700..1400).map(|k| p.step(&sched.at(k as f64 * 1e-3), true, &mut env).0.cap_pressure_pa).collect()
    };
    let first = cont(&mut p);
    p.set_state(&snap);
    let second = cont(&mut p);
    assert_eq!(first, second);
}

#[test]
fn reset_to_a_measured_state_reproduces_positions_pressures_and_spools() {
    let m = machine();
    let mut real = Plant::new(&PlantConfig::default(), &m, 2).unwrap();
    let mut env = NoEnvironment;
    let u = inputs([N, 4.8, 7.0, N], 7.0);
    let mut frame = None;
    let mut prev = real.actuators();
    let mut rates = [0.0; 4];
    for _ in 0..800 {
        let (s, _) = real.step(&u, true, &mut env);
        let a = real.actuators();
        rates = std::array::from_fn(|i| (a[i] - prev[i]) / 1e-3);
        prev = a;
        frame = Some(s);
    }
    let frame = frame.unwrap();
    let measured = MeasuredState { sensors: frame, actuator_rates: rates, inputs: u };
    for fid in [Fidelity::Reduced, Fidelity::Hifi] {
        let mut sim = Plant::new(&PlantConfig::with_fidelity(fid), &m, 3).unwrap();
        sim.reset_to(&measured).unwrap();
        let st = sim.state();
        let a = sim.actuators();
        for i in 0..4 {
            assert!((a[i] - frame.position[i]).abs() < 1e-9, "{fid:?} position {i}");
            assert_eq!(st.cap_pressure_pa[i], frame.cap_pressure_pa[i].max(0.0));
            assert_eq!(st.spools[i].x_m, frame.spool_position_m[i]);
        }
        assert_eq!(st.supply_pressure_pa, frame.supply_pressure_pa);
        // deterministic: resetting twice gives the same state; stepping on continues the motion
        let mut again = Plant::new(&PlantConfig::with_fidelity(fid), &m, 3).unwrap();
        again.reset_to(&measured).unwrap();
        assert_eq!(again.state(), st);
        let y0 = sim.actuators()[2];
        for _ in 0..100 {
            sim.step(&u, true, &mut env);
        }
        let v = (sim.actuators()[2] - y0) / 0.1;
        assert!((v - rates[2]).abs() < 0.25 * rates[2].abs(), "{fid:?}: stick keeps moving at {v} vs {}", rates[2]);
    }
    // positions are required
    let mut bad = measured;
    bad.sensors.valid &= !sensor_bits::POSITION;
    let mut sim = Plant::new(&PlantConfig::default(), &m, 3).unwrap();
    assert!(sim.reset_to(&bad).is_err());
}

#[test]
fn reduced_model_stalls_near_the_maximum_load_pressure() {
    // raising the boom needs ≈ 4 MPa on the rod side: it stalls with the relief at 2 MPa (3 V)
    // and moves with 8.6 MPa (7 V)
    let speed = |relief: f64| {
        let mut p = plant_with("none", Regulator::ElectroProportional, |_| {});
        let ticks = run(&mut p, 1.0, |_| inputs([N, 4.5, N, N], relief));
        rate(&ticks, 1, 0.5, 1.0)
    };
    let (low, high) = (speed(3.0), speed(7.0));
    assert!(high < -0.02, "moves at 8.6 MPa: {high}");
    assert!(low.abs() < 0.05 * high.abs(), "stalls at 2 MPa: {low}");
    // the hifi plant stalls too once P_s is below the holding pressure (1.07 MPa at 1 V; its
    // cap side drains through the meter-out orifice, so it still lifts at 2 MPa)
    let mut p = hifi("-sensor_noise", Regulator::ElectroProportional);
    let ticks = run(&mut p, 1.0, |_| inputs([N, 4.5, N, N], 1.0));
    let v = rate(&ticks, 1, 0.5, 1.0);
    assert!(v.abs() < 0.1 * high.abs(), "hifi stalls at 1 MPa: {v}");
}

#[test]
fn gravity_matches_the_machine_crate() {
    let m = machine();
    let p = Plant::new(&PlantConfig::default(), &m, 1).unwrap();
    let q = p.state().joints;
    let g = m.gravity_torques(&q);
    assert!(g[1..].iter().all(|t| t.abs() > 10.0), "the arm is loaded at rest: {g:?}");
    // the dynamics module agrees with Eq. B.43–B.46 as coded in henre-machine
    let arm = henre_sim_plant::dynamics::ArmParams::new(
        [m.dh.a1_m, m.dh.a2_m, m.dh.a3_m, m.dh.a4_m],
        std::array::from_fn(|i| m.links[i].mass_kg),
        std::array::from_fn(|i| m.links[i].centroid_l_m),
        std::array::from_fn(|i| m.links[i].centroid_gamma_rad),
        std::array::from_fn(|i| m.links[i].inertia_kgm2),
        henre_machine::GRAVITY_M_S2,
    );
    for q in [[0.0, 0.4, -1.2, -1.0], [0.5, -0.6, -2.0, 0.0], [-1.0, 1.0, -0.5, -2.5]] {
        let a = arm.terms(&q, &[0.0; 4]).g;
        let b = m.gravity_torques(&q);
        for i in 0..4 {
            assert!((a[i] - b[i]).abs() < 1e-9 * (1.0 + b[i].abs()), "{q:?}: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn hifi_starts_at_rest_in_equilibrium() {
    let mut p = hifi("-sensor_noise,-leakage", Regulator::ElectroProportional);
    let a0 = p.actuators();
    let ticks = run(&mut p, 1.0, |_| inputs([N; 4], 7.0));
    let a1 = ticks.last().unwrap().actuators;
    for i in 0..4 {
        assert!((a1[i] - a0[i]).abs() < 2e-5, "actuator {i} moved {} m at rest", a1[i] - a0[i]);
    }
}

/// The dynamic structure converges with the sub-step (the full study is `henre sim convergence`).
#[test]
fn step_size_convergence() {
    let m = machine();
    let sched = henre_sim_plant::scenario::lookup("boom-step", &m).unwrap();
    let mut base = PlantConfig::default();
    let mut e = base.effects().unwrap();
    e.apply_spec("-sensor_noise").unwrap();
    base.set_effects(&e);
    let make = |n: u32| {
        let mut c = base.clone();
        c.integration.substeps = n;
        Plant::new(&c, &m, 1).unwrap()
    };
    let rows = runner::convergence_study(&make, &sched, 1.2, &[5, 10, 20], 40);
    for w in rows.windows(2) {
        assert!(w[1].max_position_error_m < w[0].max_position_error_m, "{rows:?}");
        assert!(w[1].max_pressure_error_pa < w[0].max_pressure_error_pa, "{rows:?}");
    }
    let at10 = rows[1];
    assert!(at10.max_position_error_m < 1e-4, "10 sub-steps: {at10:?}");
    assert!(at10.max_pressure_error_pa < 0.3e6, "10 sub-steps: {at10:?}");
}

/// The load cells (Eq. 5.39–5.43): the moment the link GH carries about the bucket pin equals
/// the bucket cylinder's joint torque (four-bar transmission vs ∂y4/∂θ4 of the machine) and the
/// bucket's gravity torque at rest; the pin carries the rest of the bucket's weight.
#[test]
fn load_cells_balance_the_bucket() {
    let m = machine();
    let mut p = hifi("-sensor_noise,-leakage", Regulator::ElectroProportional);
    let ticks = run(&mut p, 1.0, |_| inputs([N; 4], 7.0));
    let k = ticks.last().unwrap();
    assert!(k.s.valid & sensor_bits::LOAD_CELL != 0);
    let q = k.truth.joint_position;
    let pins = m.bucket_pins(&q).unwrap();
    let rg = [pins.g[0] - pins.c3[0], pins.g[1] - pins.c3[1]];
    let f_gh = k.s.load_cell_n[2];
    let tau_link = f_gh * (rg[0] * pins.gh_unit[1] - rg[1] * pins.gh_unit[0]);
    let cyl = m.cylinder(henre_machine::CylinderId::Bucket);
    let d4 = m.actuator_jacobian(&q)[3];
    let tau_hyd = d4 * (cyl.cap_area_m2 * k.s.cap_pressure_pa[3] - cyl.rod_area_m2 * k.s.rod_pressure_pa[3]);
    let g4 = m.gravity_torques(&q)[3];
    assert!((tau_link - g4).abs() < 0.02 * g4.abs(), "link torque {tau_link} vs gravity {g4}");
    assert!((tau_hyd - g4).abs() < 0.05 * g4.abs(), "cylinder torque {tau_hyd} vs gravity {g4}");
    // force balance: pin + link + weight = 0 → |pin| ≥ |weight − link|
    let w = m.links[3].mass_kg * henre_machine::GRAVITY_M_S2;
    let pin = k.s.load_cell_n[0].hypot(k.s.load_cell_n[1]);
    let link = [f_gh * pins.gh_unit[0], f_gh * pins.gh_unit[1] - w];
    assert!((pin - link[0].hypot(link[1])).abs() < 1e-6 * pin.max(1.0), "pin {pin}");
}

/// Every registered scenario runs on both levels without a fault or a numerical reset, and the
/// identification runs move their joint back and forth without reaching a stop.
#[test]
fn every_scenario_runs_on_both_levels() {
    let m = machine();
    for spec in henre_sim_plant::scenario::SCENARIOS {
        let sched = henre_sim_plant::scenario::lookup(spec.name, &m).unwrap();
        for fid in [Fidelity::Reduced, Fidelity::Hifi] {
            let mut p = Plant::new(&PlantConfig::with_fidelity(fid), &m, 1).unwrap();
            let (lo, hi) = m.joint_stops();
            let mut env = NoEnvironment;
            let n = (sched.duration_s * 1000.0) as usize;
            let mut at_stop = false;
            for k in 0..n {
                let (s, t) = p.step(&sched.at(k as f64 * 1e-3), true, &mut env);
                assert!(s.validate_values(), "{} {fid:?}: non-finite output at {k}", spec.name);
                for j in 0..4 {
                    at_stop |= t.joint_position[j] <= lo[j] + 1e-6 || t.joint_position[j] >= hi[j] - 1e-6;
                }
            }
            let f = p.faults();
            assert_eq!((f.invalid_input_ticks, f.pves_faults, f.numeric_resets), (0, 0, 0), "{} {fid:?}", spec.name);
            if spec.name.starts_with("ident-") {
                assert!(!at_stop, "{} {fid:?} reached a stop", spec.name);
            }
        }
    }
}

trait Finite {
    fn validate_values(&self) -> bool;
}

impl Finite for henre_shared_types::SensorFrame {
    fn validate_values(&self) -> bool {
        let mut s = *self;
        s.header.seq = 1;
        s.header.schema_version = henre_shared_types::SCHEMA_VERSION;
        s.validate().is_ok()
    }
}

/// A plant (and a schedule) can move to another thread, e.g. one per fit window.
#[test]
fn plant_and_schedule_are_send() {
    fn send<T: Send>() {}
    fn sync<T: Sync>() {}
    send::<Plant>();
    send::<henre_sim_plant::PlantState>();
    send::<henre_sim_plant::scenario::Schedule>();
    sync::<henre_sim_plant::scenario::Schedule>();
}
