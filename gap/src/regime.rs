//! Operating regimes of each row (DESIGN §4 step 2), from the measured log and the commands:
//! one regime per actuator and row, chosen by priority (object contact, soil contact, γ < 1,
//! low P_s, direction reversal / dead-band crossing, start from rest, gravity-assisted
//! lowering, steady motion, rest).

use henre_machine::Machine;

use crate::data::Trace;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    ObjectContact = 0,
    SoilContact,
    FlowLimited,
    LowSupply,
    Reversal,
    StartFromRest,
    Lowering,
    Steady,
    Rest,
}

pub const N_REGIMES: usize = 9;

impl Regime {
    pub const ALL: [Regime; N_REGIMES] = [
        Regime::ObjectContact,
        Regime::SoilContact,
        Regime::FlowLimited,
        Regime::LowSupply,
        Regime::Reversal,
        Regime::StartFromRest,
        Regime::Lowering,
        Regime::Steady,
        Regime::Rest,
    ];

    /// Stable name (JSON `location.regime`).
    pub fn name(self) -> &'static str {
        match self {
            Self::ObjectContact => "object_contact",
            Self::SoilContact => "soil_contact",
            Self::FlowLimited => "flow_limited",
            Self::LowSupply => "low_supply_pressure",
            Self::Reversal => "direction_reversal",
            Self::StartFromRest => "start_from_rest",
            Self::Lowering => "gravity_lowering",
            Self::Steady => "steady_motion",
            Self::Rest => "rest",
        }
    }

    /// Words for the report.
    pub fn words(self) -> &'static str {
        match self {
            Self::ObjectContact => "in contact with an object",
            Self::SoilContact => "in soil contact",
            Self::FlowLimited => "while the flow limiter is active (γ < 1)",
            Self::LowSupply => "at low supply pressure (P_s < 3 MPa)",
            Self::Reversal => "during direction reversals / dead-band crossings",
            Self::StartFromRest => "when starting from rest",
            Self::Lowering => "during gravity-assisted (overrunning) lowering",
            Self::Steady => "in steady motion",
            Self::Rest => "at rest",
        }
    }
}

/// Speed below which an actuator counts as at rest (m/s, rad/s for the swing).
pub const REST_SPEED: [f64; 4] = [0.01, 0.004, 0.004, 0.004];
/// Command deviation from neutral below which a spool counts as centred (V).
pub const NEUTRAL_BAND_V: f64 = 0.15;
/// Half-length of the reversal window around a command sign change (s).
pub const REVERSAL_S: f64 = 0.25;
/// Length of the start window after ≥ 0.2 s at rest (s).
pub const START_S: f64 = 0.3;
/// P_s below which the supply is low (Pa) (pilot starvation below 2.76 MPa, §4.2.1).
pub const LOW_SUPPLY_PA: f64 = 3.0e6;

/// Regime of each actuator at each row: `out[k][i]`.
pub fn classify(trace: &Trace, machine: &Machine) -> Vec<[Regime; 4]> {
    let n = trace.len();
    let rate = trace.rate_hz.max(1.0);
    let rev_rows = (REVERSAL_S * rate).round() as usize;
    let start_rows = (START_S * rate).round() as usize;
    let rest_rows = (0.2 * rate).round().max(1.0) as usize;
    let mut out = vec![[Regime::Rest; 4]; n];
    let neutral = |i: usize| machine.valves[i].neutral_voltage_v();
    // per actuator: rows near a command sign change; rows after a rest period
    let mut near_rev = vec![[false; 4]; n];
    let mut after_rest = vec![[false; 4]; n];
    for i in 0..4 {
        let mut last_sign = 0i8;
        for k in 0..n {
            let u = trace.inputs[k].spool_voltage[i] - neutral(i);
            let s = if u > NEUTRAL_BAND_V {
                1
            } else if u < -NEUTRAL_BAND_V {
                -1
            } else {
                0
            };
            if s != 0 {
                if last_sign != 0 && s != last_sign {
                    for m in near_rev.iter_mut().take((k + rev_rows).min(n)).skip(k.saturating_sub(rev_rows)) {
                        m[i] = true;
                    }
                }
                last_sign = s;
            }
        }
        let mut rest_run = 0usize;
        let mut start_left = 0usize;
        for k in 0..n {
            let v = trace.rates[k][i];
            let still = v.is_finite() && v.abs() < REST_SPEED[i];
            if still {
                rest_run += 1;
                if rest_run >= rest_rows {
                    start_left = start_rows;
                }
            } else {
                if start_left > 0 {
                    after_rest[k][i] = true;
                    start_left -= 1;
                }
                rest_run = 0;
            }
        }
    }
    let area = |i: usize| -> (f64, f64) {
        let id = match i {
            1 => henre_machine::CylinderId::Boom,
            2 => henre_machine::CylinderId::Stick,
            _ => henre_machine::CylinderId::Bucket,
        };
        let c = machine.cylinder(id);
        (c.cap_area_m2, c.rod_area_m2)
    };
    let has_ports = trace.measured[9];
    for k in 0..n {
        let f = &trace.sensors[k];
        let global = if trace.object[k] {
            Some(Regime::ObjectContact)
        } else if trace.soil[k] {
            Some(Regime::SoilContact)
        } else if trace.gamma[k].is_finite() && trace.gamma[k] < 0.99 {
            Some(Regime::FlowLimited)
        } else if trace.measured[16] && f.supply_pressure_pa.is_finite() && f.supply_pressure_pa < LOW_SUPPLY_PA {
            Some(Regime::LowSupply)
        } else {
            None
        };
        for i in 0..4 {
            let v = trace.rates[k][i];
            let moving = v.is_finite() && v.abs() >= REST_SPEED[i];
            let u = trace.inputs[k].spool_voltage[i] - neutral(i);
            let commanded = u.abs() > NEUTRAL_BAND_V;
            out[k][i] = if let Some(g) = global.filter(|_| moving || commanded) {
                g
            } else if near_rev[k][i] {
                Regime::Reversal
            } else if after_rest[k][i] {
                Regime::StartFromRest
            } else if moving {
                let overrunning = if i == 0 {
                    false
                } else if has_ports && f.cap_pressure_pa[i].is_finite() && f.rod_pressure_pa[i].is_finite() {
                    let (ac, ar) = area(i);
                    let force = f.cap_pressure_pa[i] * ac - f.rod_pressure_pa[i] * ar;
                    force * v < 0.0
                } else {
                    i == 1 && v < 0.0
                };
                if overrunning { Regime::Lowering } else { Regime::Steady }
            } else if commanded {
                Regime::StartFromRest
            } else {
                Regime::Rest
            };
        }
    }
    out
}

/// The regime a channel sees at a row: its actuator's, or for P_s / pump flow the most
/// eventful (highest priority) of the four.
#[inline]
pub fn channel_regime(regimes: &[Regime; 4], actuator: Option<usize>) -> Regime {
    match actuator {
        Some(i) => regimes[i],
        None => *regimes.iter().min().unwrap_or(&Regime::Rest),
    }
}
