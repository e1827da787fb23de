//! Helpers shared by the plant integration tests.
#![allow(dead_code)]

use henre_machine::Machine;
use henre_shared_types::{PlantInputs, PlantTruth, SensorFrame};
use henre_sim_plant::{Effects, Environment, NoEnvironment, Plant, PlantConfig, Regulator};

pub const N: f64 = 6.0;

pub fn machine() -> Machine {
    Machine::jd47()
}

/// A plant with exactly `effects` (a spec applied on top of none), a regulator and a tweak.
pub fn plant_with(spec: &str, regulator: Regulator, tweak: impl FnOnce(&mut PlantConfig)) -> Plant {
    let mut e = Effects::none();
    e.apply_spec(spec).unwrap();
    let mut c = PlantConfig::default();
    c.set_effects(&e);
    c.regulator = regulator;
    tweak(&mut c);
    Plant::new(&c, &machine(), 1).unwrap()
}

/// The hifi plant (every effect), optionally with some switched off (`-name,…`).
pub fn hifi(minus: &str, regulator: Regulator) -> Plant {
    plant_with(&format!("all,{minus}"), regulator, |_| {})
}

pub fn inputs(v: [f64; 4], relief: f64) -> PlantInputs {
    PlantInputs { spool_voltage: v, relief_voltage: relief, pump_speed: 1.0, enable: 1, ..PlantInputs::default() }
}

/// One tick record.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    pub t: f64,
    pub s: SensorFrame,
    pub truth: PlantTruth,
    pub spool: [f64; 4],
    pub actuators: [f64; 4],
    pub inflow: [f64; 4],
    pub bypass: f64,
    pub pump: f64,
    pub drive: f64,
}

/// Runs `f(t)` for `duration` s and records every tick.
pub fn run(plant: &mut Plant, duration: f64, f: impl Fn(f64) -> PlantInputs) -> Vec<Tick> {
    run_env(plant, duration, f, &mut NoEnvironment)
}

pub fn run_env(
    plant: &mut Plant,
    duration: f64,
    f: impl Fn(f64) -> PlantInputs,
    env: &mut dyn Environment,
) -> Vec<Tick> {
    let n = (duration * 1000.0).round() as usize;
    let t0 = plant.time_s();
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = t0 + k as f64 * 1e-3;
        let (s, truth) = plant.step(&f(t - t0), true, env);
        let st = plant.state();
        let i = plant.internals();
        out.push(Tick {
            t: t + 1e-3 - t0,
            s,
            truth,
            spool: std::array::from_fn(|j| st.spools[j].x_m),
            actuators: plant.actuators(),
            inflow: i.inflow_m3s,
            bypass: i.bypass_flow_m3s,
            pump: i.pump_flow_m3s,
            drive: st.swing_drive[0],
        });
    }
    out
}

/// Ticks with t in [a, b).
pub fn window(ticks: &[Tick], a: f64, b: f64) -> impl Iterator<Item = &Tick> {
    ticks.iter().filter(move |k| k.t >= a && k.t < b)
}

pub fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0.0);
    for x in v {
        s += x;
        n += 1.0;
    }
    s / n
}

/// Mean rate of actuator `j` over [a, b) from the true positions.
pub fn rate(ticks: &[Tick], j: usize, a: f64, b: f64) -> f64 {
    let w: Vec<&Tick> = window(ticks, a, b).collect();
    let (first, last) = (w[0], w[w.len() - 1]);
    (last.actuators[j] - first.actuators[j]) / (last.t - first.t)
}
