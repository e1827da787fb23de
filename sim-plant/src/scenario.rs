//! Open-loop valve-voltage scenarios for the batch runner: steps, ramps, sines, dead-band
//! crossings, relief and pump sweeps (Fig. 4.13–4.14) and the identification runs of SPEC §5
//! (one joint at a time at constant speed, several speeds, both directions). A scenario is a
//! schedule `t ↦ PlantInputs` built once (it may allocate); evaluating it does not.
//!
//! Closed-loop scenarios (elbow, arc, dig) live elsewhere: [`lookup`] returns `None` for them
//! and the CLI hands the name on.

use henre_machine::{CylinderId, Machine};
use henre_runlog::csv::RunLog;
use henre_shared_types::{PlantInputs, valve_limits};

/// A commanded input over time.
pub struct Schedule {
    f: Box<dyn Fn(f64) -> PlantInputs + Send + Sync>,
    /// Natural length of the scenario (s).
    pub duration_s: f64,
}

impl Schedule {
    pub fn new(duration_s: f64, f: impl Fn(f64) -> PlantInputs + Send + Sync + 'static) -> Self {
        Self { f: Box::new(f), duration_s }
    }

    /// The inputs at time `t` (s).
    #[inline]
    pub fn at(&self, t: f64) -> PlantInputs {
        (self.f)(t)
    }
}

/// An open-loop scenario of the registry.
#[derive(Clone, Copy, Debug)]
pub struct ScenarioSpec {
    pub name: &'static str,
    pub description: &'static str,
    pub default_duration_s: f64,
}

/// The registry (order of `henre sim scenarios`).
pub const SCENARIOS: &[ScenarioSpec] = &[
    ScenarioSpec {
        name: "hold",
        description: "all spools neutral, relief 7 V: closed-centre hold",
        default_duration_s: 5.0,
    },
    ScenarioSpec {
        name: "boom-step",
        description: "negative boom step 6 → 4.5 V at 0.5 s (boom up, cylinder retracts), neutral at 2.0 s (Fig. 4.7)",
        default_duration_s: 3.0,
    },
    ScenarioSpec {
        name: "boom-step-down",
        description: "positive boom step 6 → 7.5 V at 0.5 s (boom lowers, gravity assisted), neutral at 2.0 s",
        default_duration_s: 3.0,
    },
    ScenarioSpec {
        name: "boom-sine",
        description: "boom 6 ± 1.5 V sine at 0.5 Hz (Fig. 4.11 style)",
        default_duration_s: 6.0,
    },
    ScenarioSpec {
        name: "stick-ramp",
        description: "stick voltage ramps 6 → 8 → 4 → 6 V (triangle, 8 s)",
        default_duration_s: 8.0,
    },
    ScenarioSpec {
        name: "bucket-saw",
        description: "bucket saw-tooth 4 ↔ 8 V, 4 s period (Fig. 4.24-4.25 style)",
        default_duration_s: 8.0,
    },
    ScenarioSpec { name: "swing-sine", description: "swing 6 ± 1.2 V sine at 0.25 Hz", default_duration_s: 8.0 },
    ScenarioSpec {
        name: "multi-step",
        description: "boom, stick and bucket opened together (demand above the pump flow), then closed",
        default_duration_s: 4.0,
    },
    ScenarioSpec {
        name: "deadband-cross",
        description: "boom commanded just past the dead band, alternating direction every 0.5 s (Fig. 4.6)",
        default_duration_s: 3.0,
    },
    ScenarioSpec {
        name: "relief-sweep",
        description: "spools neutral, relief voltage 3, 5, 7, 10 V for 2 s each (Fig. 4.13-4.14)",
        default_duration_s: 8.0,
    },
    ScenarioSpec {
        name: "pump-sweep",
        description: "spools neutral, relief 7 V, pump speed ramps 1 → 0.1 (bypass sweep, Fig. 4.14)",
        default_duration_s: 10.0,
    },
    ScenarioSpec {
        name: "ident-swing",
        description: "identification run (SPEC §5): swing at three constant speeds, both directions",
        default_duration_s: 0.0,
    },
    ScenarioSpec {
        name: "ident-boom",
        description: "identification run (SPEC §5): boom at three constant speeds, both directions",
        default_duration_s: 0.0,
    },
    ScenarioSpec {
        name: "ident-stick",
        description: "identification run (SPEC §5): stick at three constant speeds, both directions",
        default_duration_s: 0.0,
    },
    ScenarioSpec {
        name: "ident-bucket",
        description: "identification run (SPEC §5): bucket at three constant speeds, both directions",
        default_duration_s: 0.0,
    },
];

/// Names of the open-loop scenarios.
pub fn names() -> Vec<&'static str> {
    SCENARIOS.iter().map(|s| s.name).collect()
}

const N: f64 = valve_limits::SPOOL_NEUTRAL_V;

fn inputs(v: [f64; 4], relief: f64) -> PlantInputs {
    PlantInputs { spool_voltage: v, relief_voltage: relief, pump_speed: 1.0, enable: 1, ..PlantInputs::default() }
}

/// Triangle wave in [−1, 1] with period `p`, starting at 0 going up.
fn triangle(t: f64, p: f64) -> f64 {
    let ph = (t / p).rem_euclid(1.0);
    if ph < 0.25 {
        4.0 * ph
    } else if ph < 0.75 {
        2.0 - 4.0 * ph
    } else {
        4.0 * ph - 4.0
    }
}

/// The schedule of an open-loop scenario, or `None` if the name is not an open-loop scenario.
pub fn lookup(name: &str, machine: &Machine) -> Option<Schedule> {
    let relief = 7.0;
    let s = match name {
        "hold" => Schedule::new(5.0, move |_| inputs([N; 4], relief)),
        "boom-step" => Schedule::new(3.0, move |t| {
            let b = if (0.5..2.0).contains(&t) { 4.5 } else { N };
            inputs([N, b, N, N], relief)
        }),
        "boom-step-down" => Schedule::new(3.0, move |t| {
            let b = if (0.5..2.0).contains(&t) { 7.5 } else { N };
            inputs([N, b, N, N], relief)
        }),
        "boom-sine" => Schedule::new(6.0, move |t| {
            inputs([N, N + 1.5 * (2.0 * std::f64::consts::PI * 0.5 * t).sin(), N, N], relief)
        }),
        "stick-ramp" => Schedule::new(8.0, move |t| inputs([N, N, N + 2.0 * triangle(t, 8.0), N], relief)),
        "bucket-saw" => Schedule::new(8.0, move |t| inputs([N, N, N, N + 2.0 * triangle(t, 4.0)], relief)),
        "swing-sine" => Schedule::new(8.0, move |t| {
            inputs([N + 1.2 * (2.0 * std::f64::consts::PI * 0.25 * t).sin(), N, N, N], relief)
        }),
        "multi-step" => Schedule::new(4.0, move |t| {
            let on = (0.5..2.5).contains(&t);
            if on { inputs([N, 7.8, 4.2, 7.8], relief) } else { inputs([N; 4], relief) }
        }),
        "deadband-cross" => {
            // a spool target 1.25 × the dead band: what the inverse dead band commands at low speed
            let v = &machine.valves[1];
            let x = 1.25 * v.dead_band_m;
            let (up, down) = (v.voltage_from_spool(x), v.voltage_from_spool(-x));
            Schedule::new(3.0, move |t| {
                let k = (t / 0.5).floor() as i64;
                let b = if t < 0.5 {
                    N
                } else if k % 2 == 1 {
                    up
                } else {
                    down
                };
                inputs([N, b, N, N], 5.0)
            })
        }
        "relief-sweep" => Schedule::new(8.0, move |t| {
            let v = match (t / 2.0).floor() as i64 {
                i64::MIN..=0 => 3.0,
                1 => 5.0,
                2 => 7.0,
                _ => 10.0,
            };
            inputs([N; 4], v)
        }),
        "pump-sweep" => Schedule::new(10.0, move |t| {
            let mut i = inputs([N; 4], relief);
            i.pump_speed = (1.0 - 0.9 * (t / 10.0)).clamp(0.1, 1.0);
            i
        }),
        "ident-swing" => ident(machine, 0),
        "ident-boom" => ident(machine, 1),
        "ident-stick" => ident(machine, 2),
        "ident-bucket" => ident(machine, 3),
        _ => return None,
    };
    Some(s)
}

/// SPEC §5 identification run for one section: from mid stroke, at three spool openings
/// (35 %, 60 %, 90 % of travel), move +0.15 of the range, −0.3, +0.15 (back to the middle on the
/// nominal flows; open loop, so a real flow gain makes it drift a little), each at
/// constant voltage, with 0.5 s pauses; durations from the nominal compensated flow.
fn ident(machine: &Machine, section: usize) -> Schedule {
    let v = machine.valves[section];
    // actuator range and "area" (m³ per unit of the actuator coordinate) at mid stroke
    let (range, area_ext, area_ret) = match section {
        0 => {
            let (lo, hi) = machine.joint_stops();
            let sw = machine.swing_cylinders(0.0);
            let a = machine.cylinder(CylinderId::SwingA);
            let b = machine.cylinder(CylinderId::SwingB);
            let da = sw.dlength_dtheta[0].abs();
            let db = sw.dlength_dtheta[1].abs();
            (hi[0] - lo[0], a.cap_area_m2 * da + b.rod_area_m2 * db, a.rod_area_m2 * da + b.cap_area_m2 * db)
        }
        _ => {
            let c = machine.cylinder([CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket][section - 1]);
            (c.stroke_m(), c.cap_area_m2, c.rod_area_m2)
        }
    };
    let mut segs: Vec<(f64, f64)> = Vec::new(); // (start time, voltage)
    let mut t = 0.5;
    segs.push((0.0, N));
    for &open in &[0.35, 0.6, 0.9] {
        let x = open * v.spool_travel_m;
        let q = v.nominal_flow(x);
        for (sign, frac) in [(1.0, 0.25), (-1.0, 0.5), (1.0, 0.25)] {
            let speed = q / if sign > 0.0 { area_ext } else { area_ret };
            let dur = (frac * 0.6 * range / speed).clamp(0.3, 8.0);
            segs.push((t, v.voltage_from_spool(sign * x)));
            t += dur;
            segs.push((t, N));
            t += 0.5;
        }
    }
    let end = t;
    Schedule::new(end, move |time| {
        let mut volt = N;
        for &(s, vv) in &segs {
            if time >= s {
                volt = vv;
            } else {
                break;
            }
        }
        let mut u = [N; 4];
        u[section] = volt;
        inputs(u, 8.0)
    })
}

/// A schedule from a command-input file (docs/runlog.md): the commands of each row held until
/// the next row; missing command columns take their defaults, `v_p_v` missing ⇒
/// `default_relief_v`.
pub fn from_log(log: &RunLog, default_relief_v: f64) -> Schedule {
    let relief_missing = log.report.missing.contains(&"v_p_v");
    let rows: Vec<(f64, PlantInputs)> = log
        .records
        .iter()
        .map(|r| {
            let mut i = r.inputs;
            if relief_missing {
                i.relief_voltage = default_relief_v;
            }
            (r.time_s, i)
        })
        .collect();
    let t0 = rows.first().map_or(0.0, |r| r.0);
    let duration = rows.last().map_or(0.0, |r| r.0 - t0);
    Schedule::new(duration, move |t| {
        let tt = t + t0;
        // rows are strictly increasing in time (checked by the reader): binary search
        let k = rows.partition_point(|r| r.0 <= tt);
        if k == 0 { rows.first().map(|r| r.1).unwrap_or_default() } else { rows[k - 1].1 }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_registered_scenario_builds_and_is_valid() {
        let m = Machine::jd47();
        for s in SCENARIOS {
            let sch = lookup(s.name, &m).unwrap_or_else(|| panic!("{} not built", s.name));
            assert!(sch.duration_s > 0.0, "{}", s.name);
            let mut t = 0.0;
            while t < sch.duration_s {
                let i = sch.at(t);
                for v in i.spool_voltage {
                    assert!(
                        (valve_limits::SPOOL_MIN_V..=valve_limits::SPOOL_MAX_V).contains(&v),
                        "{} at {t}: {v}",
                        s.name
                    );
                }
                assert!((0.0..=10.0).contains(&i.relief_voltage));
                t += 0.01;
            }
            if s.default_duration_s > 0.0 {
                assert_eq!(s.default_duration_s, sch.duration_s, "{}", s.name);
            }
        }
        assert!(lookup("elbow", &m).is_none());
    }

    #[test]
    fn ident_moves_one_joint_both_ways() {
        let m = Machine::jd47();
        let s = lookup("ident-stick", &m).unwrap();
        let (mut up, mut down) = (false, false);
        let mut t = 0.0;
        while t < s.duration_s {
            let i = s.at(t);
            assert_eq!([i.spool_voltage[0], i.spool_voltage[1], i.spool_voltage[3]], [N; 3]);
            up |= i.spool_voltage[2] > N + 0.5;
            down |= i.spool_voltage[2] < N - 0.5;
            t += 0.01;
        }
        assert!(up && down);
    }

    #[test]
    fn input_file_is_held_between_rows() {
        let text = "time_s,v_in2_v\n0.0,6.0\n0.5,7.0\n1.0,6.0\n";
        let log = henre_runlog::csv::read_log_from(text.as_bytes()).unwrap();
        let s = from_log(&log, 3.5);
        assert_eq!(s.duration_s, 1.0);
        assert_eq!(s.at(0.2).spool_voltage[1], 6.0);
        assert_eq!(s.at(0.5).spool_voltage[1], 7.0);
        assert_eq!(s.at(0.99).spool_voltage[1], 7.0);
        assert_eq!(s.at(0.7).relief_voltage, 3.5);
        assert_eq!(s.at(0.7).spool_voltage[0], 6.0);
        assert_eq!(s.at(5.0).spool_voltage[1], 6.0);
    }
}
