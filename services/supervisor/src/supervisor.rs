//! The supervisor: four actuator controllers (Fig. 4.29–4.30), the shared flow limiter
//! (§4.3.3), electronic load sensing with the MWMF (§4.3.4) and the relief-valve map, stepped
//! once per 1 kHz cycle with a [`SensorFrame`] and a [`CylinderCommand`].
//!
//! Per actuator i (`[swing, boom, stick, bucket]`; swing in joint space θ1, the others in
//! cylinder space y2–y4):
//! 1. y_f, v_f from the state filter G_f (Eq. 4.53–4.54) on the measured position;
//! 2. v_dc = v_d + K_p (y_d − y) in `Position` mode (Eq. 4.49), v_d in `Rate` mode, 0 in
//!    `Hold`; saturated at `max_speed`;
//! 3. v*_dc from the input dead-zone (Eq. 4.56);
//! 4. Q_req = vel2flow(v*_dc) (cap or rod area; swing through both cylinders' ∂y/∂θ1);
//! 5. γ = flow limiter(Q_req, Q_pump) shared by all four; Q_cmd = γ Q_req;
//! 6. e_Q = Q_cmd − vel2flow(v_f); Q_in = Q_cmd + G_CQ e_Q (Eq. 4.55) within the
//!    direction-dependent anti-windup limits; P-only when K_Q = 0;
//! 7. spool voltage from Q_in through the machine's valve characteristic (inverse dead band).
//!
//! Opt-in for loads that overrun the meter-out orifice and valves whose true overlap differs
//! from the machine file's (all off by default; the closed loop's hifi `flow-*` cycles turn them
//! on, docs/hydraulic-control.md): the overrunning-load gain schedule on G_CQ's error
//! (`overrun_gain`), the overrun flow gain on Q_in (`load_flow_gain`), the band-limited
//! pressure feedback while the load overruns (`PressureFeedback`) and the dead-band search
//! (`DeadBandSearch`).
//!
//! Pressure: P_LSi from the sign of v*_dc and the port pressures, P_sd,raw = max P_LSi, MWMF,
//! fall-rate limit, + margin, clamp to [floor, max]; V_p from the relief map at Q_min. Under
//! hydro-mechanical LS the relief voltage is at its maximum (no request); under constant
//! pressure P_sd is the configured constant.
//!
//! Output fields: `p_sd_raw_pa` = max P_LSi (no margin, Fig. 4.21's P_sd); `p_sd_mwmf_pa` = the
//! supply pressure actually requested (after MWMF, rate limit, margin, clamp; the constant in
//! constant-pressure mode; 0 under hydro-mechanical LS); `flow_command_m3s` = Q_cmd (after γ).
//! The swing section's port A (`cap_pressure_pa[0]`) is the one fed for θ̇1 > 0.
//!
//! Safety: an invalid frame or command (schema, NaN in a channel the supervisor uses, a channel
//! it needs not flagged valid, an unknown mode, |v_d| beyond `max_speed`) yields the neutral
//! command (spools centred, relief at its minimum), a counted fault and a bumpless
//! re-initialisation from the next valid frame. With the PVE enable line open (valves unpowered)
//! the output is neutral and the controllers are held reset — integrators cannot wind up
//! against a machine that cannot move — without counting a fault. `step` never panics and never
//! allocates.

use henre_machine::Machine;
use henre_machine::linkage::CylinderId;
use henre_shared_types::{
    CylinderCommand, CylinderMode, SampleHeader, SensorFrame, ServiceId, ValveCommand, sensor_bits, valve_limits,
};

use crate::compensator::{DoubleLeadPi, FlowLimits};
use crate::config::{RegulatorMode, SupervisorConfig, SupervisorConfigError};
use crate::dead_zone::InputDeadZone;
use crate::flow_limiter::FlowLimiter;
use crate::load_sense::{LoadSense, LoadSenseError, LoadSenseParams, p_ls};
use crate::relief_map::ReliefMap;
use crate::state_filter::StateFilter;
use crate::tustin::TustinError;
use crate::valve_map::FlowToSpool;
use crate::vel2flow::{CylinderAreas, Vel2Flow};

/// Why a supervisor could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    #[error(transparent)]
    Config(#[from] SupervisorConfigError),
    #[error(transparent)]
    LoadSense(#[from] LoadSenseError),
    #[error("discretising a filter: {0}")]
    Tustin(#[from] TustinError),
    #[error("machine data: `{field}` = {value} is invalid ({why})")]
    Machine { field: &'static str, value: f64, why: &'static str },
}

/// Faults counted since construction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Sensor frames rejected (schema, NaN, required channel missing).
    pub sensor: u64,
    /// Cylinder commands rejected (schema, NaN, unknown mode, speed out of range).
    pub command: u64,
    /// Cycles whose computed output was not finite (defensive; never expected).
    pub numeric: u64,
}

impl FaultCounts {
    pub fn total(&self) -> u64 {
        self.sensor + self.command + self.numeric
    }
}

/// Internals of the last cycle, per actuator, for tests, logs and plots.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CycleTrace {
    pub v_dc: [f64; 4],
    pub v_dc_star: [f64; 4],
    /// State-filter outputs y_f, v_f.
    pub y_f: [f64; 4],
    pub v_f: [f64; 4],
    pub q_req_m3s: [f64; 4],
    pub q_cmd_m3s: [f64; 4],
    /// Valve input flow Q_in after G_CQ and anti-windup.
    pub q_in_m3s: [f64; 4],
    pub spool_m: [f64; 4],
    pub p_ls_pa: [f64; 4],
    pub gamma: f64,
    pub pump_flow_m3s: f64,
}

struct Actuator {
    filter: StateFilter,
    dead_zone: InputDeadZone,
    vel2flow: Vel2Flow,
    compensator: DoubleLeadPi,
    map: FlowToSpool,
    max_speed: f64,
    rated_flow_m3s: f64,
    /// P_r A_r − P_c A_c low-passed (N): the load force the oil holds (overrun flow gain).
    load_force_n: f64,
    /// Band-passed load pressure for the overrun pressure feedback.
    pressure_feedback: PressureFeedback,
    /// Extra spool opening found at the start of the current motion.
    search: DeadBandSearch,
}

/// Dead-band search (config `dead_band_search_m_s`). The inverse dead band opens the spool to the
/// machine file's overlap at once (Fig. 4.12), but the true overlap of a section may be wider or
/// shifted (the hifi plant: 1.25 × and +0.1 mm): the cylinder then stands while G_CQ integrates
/// the whole commanded flow, and once the spool clears the overlap that stored integral drives
/// it past its command (a surge that rings on the oil column). Instead, from the start of each
/// motion an extra opening grows at a fixed rate until the cylinder has moved a set distance the
/// commanded way, then is held for the rest of the motion; while searching, the flow error into
/// G_CQ is held at 0. O(1), no memory; reset when v*_dc returns to 0 or changes sign.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct DeadBandSearch {
    /// Sign of the motion searched for (0 at rest).
    dir: f64,
    /// Filtered position at the start of the motion (m).
    y0_m: f64,
    /// Extra opening (m, ≥ 0).
    offset_m: f64,
    searching: bool,
}

impl DeadBandSearch {
    /// One cycle with v*_dc and the filtered position; returns whether it is still searching.
    #[inline]
    fn step(&mut self, v_star: f64, y_f: f64, step_m: f64, move_m: f64, max_m: f64) -> bool {
        let dir = if v_star > 0.0 {
            1.0
        } else if v_star < 0.0 {
            -1.0
        } else {
            0.0
        };
        if dir != self.dir {
            *self = Self { dir, y0_m: y_f, offset_m: 0.0, searching: dir != 0.0 };
        }
        if self.searching {
            if !y_f.is_finite() || (y_f - self.y0_m) * dir > move_m {
                self.searching = false;
            } else {
                self.offset_m = (self.offset_m + step_m).min(max_m);
            }
        }
        self.searching
    }
}

/// Dynamic pressure feedback (config `overrun_pressure_feedback_m3s_pa`): the driving load
/// pressure P_L = P_c − P_r A_r/A_c through a first-order high-pass (no steady-state action: the
/// static load is the feed-forward's, `load_flow_gain`) and a first-order low-pass (the sensor
/// noise and the spool stage's 40 Hz hold stay out). While the load overruns, the meter-out
/// orifice alone sets the speed and damps the mass on the rod-side oil column only through its
/// flow–pressure coefficient ∂Q/∂P = Q/(2P); ΔQ_in = −K · BP(P_L) adds K to it in the band of
/// that mode (≈ 2–3 Hz on the JD 47 boom), classic dynamic pressure feedback. O(1), no memory.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PressureFeedback {
    hp_coeff: f64,
    lp_coeff: f64,
    last_pa: f64,
    hp_pa: f64,
    band_pa: f64,
}

impl PressureFeedback {
    fn new(band_hz: [f64; 2], period_s: f64) -> Self {
        let tau_hp = 1.0 / (2.0 * std::f64::consts::PI * band_hz[0]);
        let tau_lp = 1.0 / (2.0 * std::f64::consts::PI * band_hz[1]);
        Self {
            hp_coeff: tau_hp / (tau_hp + period_s),
            lp_coeff: period_s / (tau_lp + period_s),
            last_pa: 0.0,
            hp_pa: 0.0,
            band_pa: 0.0,
        }
    }

    /// Start from a steady P_L (no output).
    fn reset(&mut self, p_l: f64) {
        self.last_pa = if p_l.is_finite() { p_l } else { 0.0 };
        self.hp_pa = 0.0;
        self.band_pa = 0.0;
    }

    /// One sample; a non-finite P_L is skipped. Returns the band-passed P_L (Pa).
    #[inline]
    fn step(&mut self, p_l: f64) -> f64 {
        if p_l.is_finite() {
            self.hp_pa = self.hp_coeff * (self.hp_pa + p_l - self.last_pa);
            self.last_pa = p_l;
            self.band_pa += self.lp_coeff * (self.hp_pa - self.band_pa);
        }
        self.band_pa
    }
}

/// The hydraulic supervisor. See the module docs.
pub struct Supervisor {
    machine: Machine,
    actuators: [Actuator; 4],
    limiter: Option<FlowLimiter>,
    pump_flow_fallback_m3s: f64,
    load_sense: LoadSense,
    relief: ReliefMap,
    q_min_m3s: f64,
    regulator: RegulatorMode,
    constant_pressure_pa: f64,
    compensated: bool,
    k_p: f64,
    /// Meter-in pressure below which the overrunning-load gain schedule acts (off if `None`).
    overrun_pa: Option<f64>,
    /// Low-pass coefficient T/(τ + T) of the load force for the overrun flow gain (off if `None`).
    overrun_ff_alpha: Option<f64>,
    /// Gain K of the overrun pressure feedback (off if `None`).
    pressure_feedback_k: Option<f64>,
    /// Dead-band search: spool step per cycle, move that ends it, largest opening (m).
    search: Option<(f64, f64, f64)>,
    needs_init: bool,
    faults: FaultCounts,
    trace: CycleTrace,
}

/// Overrunning-load gain schedule (config `overrun_gain_schedule_pa`): the factor by which the
/// section's effective flow gain exceeds the compensated nominal one when the load pulls the
/// cylinder (the boom lowering under its weight). With the meter-in port near zero pressure the
/// speed is set by the meter-out orifice through the same K_q(x), Q_out = K_q(x) √(P_out − 0):
/// against the compensated meter-in Q_in = K_q(x) √ΔP_margin the cylinder moves
/// f = (A_in/A_out) √(P_out/ΔP_margin) times faster for the same spool (≈ 2.2 for the JD 47 boom
/// at P_r ≈ 2.6 MPa) — the "K_flow ≫ 1" by which thesis §4.4.4 explains the boom's ripple with
/// PI-lead. The flow error is divided by 1 + w (f − 1), w = 1 − P_in/threshold ∈ [0, 1], so the
/// loop gain K_flow · K_Q stays near its design value; 1 otherwise (f ≤ 1, at rest, P_in above).
#[inline]
fn overrun_gain(v_star: f64, p_cap: f64, p_rod: f64, ar: CylinderAreas, margin_pa: f64, threshold_pa: f64) -> f64 {
    if v_star == 0.0 || threshold_pa.is_nan() || threshold_pa <= 0.0 || margin_pa.is_nan() || margin_pa <= 0.0 {
        return 1.0;
    }
    let (p_in, p_out, ratio) =
        if v_star > 0.0 { (p_cap, p_rod, ar.cap_m2 / ar.rod_m2) } else { (p_rod, p_cap, ar.rod_m2 / ar.cap_m2) };
    let f = ratio * (p_out.max(0.0) / margin_pa).sqrt();
    let w = (1.0 - p_in / threshold_pa).clamp(0.0, 1.0);
    if f > 1.0 && f.is_finite() { 1.0 + w * (f - 1.0) } else { 1.0 }
}

/// Overrunning-load flow gain (config `overrun_flow_gain_tau_s`): with the load force the oil
/// holds, F = P_r A_r − P_c A_c (low-passed), a cylinder moving with the load (extending with
/// F > 0, retracting with F < 0) empties its meter-out chamber against P_L = |F|/A_out while the
/// meter-in port sits near 0 once the load overruns. Steady state of the two orifices of the same
/// K_q(x): the meter-in alone would give A_in v = K_q(x)√ΔP_margin, the meter-out gives
/// A_out v = K_q(x)√P_L, so the cylinder moves f = max(1, (A_in/A_out)√(P_L/ΔP_margin)) times
/// faster than the compensated map assumes. The valve input is divided by f̂ so the loop sees its
/// design gain; the load force is low-passed so the orifice's own damping of the oil-column
/// mode (∂Q/∂P) is kept — an instantaneous f would make the meter-out an ideal flow source.
#[inline]
fn load_flow_gain(v_star: f64, load_force_n: f64, ar: CylinderAreas, margin_pa: f64) -> f64 {
    if v_star == 0.0 || margin_pa.is_nan() || margin_pa <= 0.0 || !load_force_n.is_finite() {
        return 1.0;
    }
    let (p_l, ratio) = if v_star > 0.0 {
        (load_force_n / ar.rod_m2, ar.cap_m2 / ar.rod_m2)
    } else {
        (-load_force_n / ar.cap_m2, ar.rod_m2 / ar.cap_m2)
    };
    let f = ratio * (p_l.max(0.0) / margin_pa).sqrt();
    if f > 1.0 && f.is_finite() { f } else { 1.0 }
}

fn machine_err(field: &'static str, value: f64, why: &'static str) -> SupervisorError {
    SupervisorError::Machine { field, value, why }
}

fn areas(machine: &Machine, id: CylinderId, field: &'static str) -> Result<CylinderAreas, SupervisorError> {
    let c = machine.cylinder(id);
    if !(c.cap_area_m2 > 0.0 && c.rod_area_m2 > 0.0 && c.rod_area_m2 <= c.cap_area_m2) {
        return Err(machine_err(field, c.rod_area_m2, "cylinder areas must satisfy 0 < A_r ≤ A_c"));
    }
    Ok(CylinderAreas { cap_m2: c.cap_area_m2, rod_m2: c.rod_area_m2 })
}

impl Supervisor {
    /// Build from a validated config and the machine description. May allocate; `step` won't.
    pub fn new(config: &SupervisorConfig, machine: &Machine) -> Result<Self, SupervisorError> {
        config.validate()?;
        let t = config.period_s;
        let swing = Vel2Flow::Swing([
            areas(machine, CylinderId::SwingA, "cylinders.swing_a")?,
            areas(machine, CylinderId::SwingB, "cylinders.swing_b")?,
        ]);
        let v2f = [
            swing,
            Vel2Flow::Cylinder(areas(machine, CylinderId::Boom, "cylinders.boom")?),
            Vel2Flow::Cylinder(areas(machine, CylinderId::Stick, "cylinders.stick")?),
            Vel2Flow::Cylinder(areas(machine, CylinderId::Bucket, "cylinders.bucket")?),
        ];
        // Swing dead-zone: the same Δ_v at the cylinders, through the larger lever at θ1 = 0.
        let delta_swing = match config.dead_zone.delta_swing_rad_s {
            Some(d) => d,
            None => {
                let j = machine.swing_cylinders(0.0).dlength_dtheta;
                let lever = j[0].abs().max(j[1].abs());
                if !(lever.is_finite() && lever > 1e-4) {
                    return Err(machine_err(
                        "linkage.swing",
                        lever,
                        "swing lever ∂y/∂θ1 at θ1 = 0 must be > 0.1 mm/rad",
                    ));
                }
                config.dead_zone.delta_v_m_s / lever
            }
        };
        const VALVE_FIELDS: [&str; 4] = [
            "valves.swing.rated_flow",
            "valves.boom.rated_flow",
            "valves.stick.rated_flow",
            "valves.bucket.rated_flow",
        ];
        let build = |i: usize| -> Result<Actuator, SupervisorError> {
            let valve = machine.valves[i];
            if !(valve.rated_flow_m3s.is_finite() && valve.rated_flow_m3s > 0.0) {
                return Err(machine_err(VALVE_FIELDS[i], valve.rated_flow_m3s, "must be > 0"));
            }
            let delta = if i == 0 { delta_swing } else { config.dead_zone.delta_v_m_s };
            Ok(Actuator {
                filter: StateFilter::new(config.state_filter.omega_f_rad_s(), config.state_filter.zeta, t)?,
                dead_zone: InputDeadZone::new(delta).ok_or(machine_err(
                    "dead_zone.delta_swing_rad_s",
                    delta,
                    "must be finite and ≥ 0",
                ))?,
                vel2flow: v2f[i],
                compensator: DoubleLeadPi::new(config.compensator.params(), t)?,
                map: FlowToSpool::new(valve, config.pressure_compensated, config.min_orifice_dp_pa),
                max_speed: config.max_speed[i],
                rated_flow_m3s: valve.rated_flow_m3s,
                load_force_n: 0.0,
                pressure_feedback: PressureFeedback::new(config.overrun_pressure_feedback_band_hz, t),
                search: DeadBandSearch::default(),
            })
        };
        let actuators = [build(0)?, build(1)?, build(2)?, build(3)?];
        let ls = &config.load_sense;
        let load_sense = LoadSense::new(
            LoadSenseParams {
                margin_pa: ls.margin_pa,
                floor_pa: ls.floor_pa,
                max_pa: ls.max_pa,
                window_s: ls.window_s,
                fall_rate_pa_s: ls.fall_rate_pa_s,
            },
            t,
        )?;
        let relief = config.relief_map_or_nominal();
        relief.validate().map_err(SupervisorConfigError::from)?;
        Ok(Self {
            machine: machine.clone(),
            actuators,
            limiter: if config.flow_limiter.enabled { FlowLimiter::new(config.flow_limiter.q_min_m3s) } else { None },
            pump_flow_fallback_m3s: config.flow_limiter.pump_flow_fallback_m3s,
            load_sense,
            relief,
            q_min_m3s: config.flow_limiter.q_min_m3s,
            regulator: config.regulator,
            constant_pressure_pa: config.constant_pressure_pa,
            compensated: config.pressure_compensated,
            k_p: config.k_p,
            overrun_pa: config.overrun_gain_schedule_pa,
            overrun_ff_alpha: config.overrun_flow_gain_tau_s.map(|tau| t / (tau + t)),
            pressure_feedback_k: config.overrun_pressure_feedback_m3s_pa,
            search: config
                .dead_band_search_m_s
                .map(|r| (r * t, config.dead_band_search_move_m, config.dead_band_search_max_m)),
            needs_init: true,
            faults: FaultCounts::default(),
            trace: CycleTrace::default(),
        })
    }

    /// Faults counted since construction.
    pub fn faults(&self) -> FaultCounts {
        self.faults
    }

    /// Internals of the last cycle.
    pub fn trace(&self) -> &CycleTrace {
        &self.trace
    }

    /// The swing dead-zone Δ in use (rad/s).
    pub fn swing_dead_zone_rad_s(&self) -> f64 {
        self.actuators[0].dead_zone.delta()
    }

    /// Bumpless restart: forget the filter, compensator and MWMF history; the next valid frame
    /// re-initialises the state filters at the measured pose with zero velocity.
    pub fn reset(&mut self) {
        self.needs_init = true;
        self.load_sense.reset();
        for a in &mut self.actuators {
            a.compensator.reset();
            a.search = DeadBandSearch::default();
        }
    }

    /// The safe output: spools centred, relief valve at its minimum.
    pub fn neutral_command(&self) -> ValveCommand {
        let mut c = ValveCommand::neutral(ServiceId::Supervisor);
        for (v, a) in c.spool_voltage.iter_mut().zip(&self.actuators) {
            *v = a.map.neutral().voltage_v;
        }
        c
    }

    fn required_bits(&self) -> u32 {
        let mut bits = sensor_bits::POSITION;
        if self.regulator == RegulatorMode::ElectronicLs || !self.compensated {
            bits |= sensor_bits::CAP_PRESSURE | sensor_bits::ROD_PRESSURE;
        }
        if !self.compensated {
            bits |= sensor_bits::SUPPLY_PRESSURE;
        }
        if self.overrun_ff_alpha.is_some() {
            bits |= sensor_bits::CAP_PRESSURE | sensor_bits::ROD_PRESSURE;
        }
        bits
    }

    fn command_ok(&self, command: &CylinderCommand) -> bool {
        if command.validate().is_err() {
            return false;
        }
        (0..4).all(|i| command.velocity[i].abs() <= self.actuators[i].max_speed)
    }

    fn fault(&mut self, sensor: bool) -> ValveCommand {
        if sensor {
            self.faults.sensor += 1;
        } else {
            self.faults.command += 1;
        }
        self.reset();
        self.neutral_command()
    }

    /// One 1 kHz cycle. The header is left for the caller to stamp.
    pub fn step(&mut self, sensors: &SensorFrame, command: &CylinderCommand) -> ValveCommand {
        let required = self.required_bits();
        if sensors.validate().is_err() || sensors.valid & required != required {
            return self.fault(true);
        }
        if !self.command_ok(command) {
            return self.fault(false);
        }
        if sensors.enable_line == 0 {
            self.reset();
            return self.neutral_command();
        }
        if self.needs_init {
            for (i, a) in self.actuators.iter_mut().enumerate() {
                a.filter.reset(sensors.position[i]);
                a.compensator.reset();
                a.load_force_n = match a.vel2flow {
                    Vel2Flow::Cylinder(ar) => {
                        let f = sensors.rod_pressure_pa[i] * ar.rod_m2 - sensors.cap_pressure_pa[i] * ar.cap_m2;
                        if f.is_finite() { f } else { 0.0 }
                    }
                    Vel2Flow::Swing(_) => 0.0,
                };
                if let Vel2Flow::Cylinder(ar) = a.vel2flow {
                    a.pressure_feedback
                        .reset(sensors.cap_pressure_pa[i] - sensors.rod_pressure_pa[i] * ar.rod_m2 / ar.cap_m2);
                }
            }
            self.needs_init = false;
        }
        let out = self.control(sensors, command);
        let finite = out.spool_voltage.iter().all(|v| v.is_finite())
            && out.relief_voltage.is_finite()
            && out.gamma.is_finite()
            && out.flow_command_m3s.iter().all(|v| v.is_finite())
            && out.v_dc_star.iter().all(|v| v.is_finite())
            && out.p_sd_raw_pa.is_finite()
            && out.p_sd_mwmf_pa.is_finite();
        if finite {
            out
        } else {
            self.faults.numeric += 1;
            self.reset();
            self.neutral_command()
        }
    }

    fn control(&mut self, sensors: &SensorFrame, command: &CylinderCommand) -> ValveCommand {
        let sw = self.machine.swing_cylinders(sensors.position[0]);
        let jac = (sw.dlength_dtheta[0], sw.dlength_dtheta[1]);
        let mut tr = CycleTrace::default();
        for (i, a) in self.actuators.iter_mut().enumerate() {
            let y = sensors.position[i];
            let fs = a.filter.step(y);
            let v_dc = match CylinderMode::from_u32(command.mode[i]) {
                Some(CylinderMode::Position) => command.velocity[i] + self.k_p * (command.position[i] - y),
                Some(CylinderMode::Rate) => command.velocity[i],
                Some(CylinderMode::Hold) | None => 0.0,
            }
            .clamp(-a.max_speed, a.max_speed);
            let v_star = a.dead_zone.apply(v_dc);
            tr.v_dc[i] = v_dc;
            tr.v_dc_star[i] = v_star;
            tr.y_f[i] = fs.position;
            tr.v_f[i] = fs.velocity;
            tr.q_req_m3s[i] = a.vel2flow.flow(v_star, jac);
            tr.p_ls_pa[i] = p_ls(v_star, sensors.cap_pressure_pa[i], sensors.rod_pressure_pa[i]);
        }
        let pump = if sensors.valid & sensor_bits::PUMP_FLOW != 0 && sensors.pump_flow_m3s >= 0.0 {
            sensors.pump_flow_m3s
        } else {
            self.pump_flow_fallback_m3s
        };
        let gamma = match &self.limiter {
            Some(l) => l.gamma(&tr.q_req_m3s, pump),
            None => 1.0,
        };
        tr.gamma = gamma;
        tr.pump_flow_m3s = pump;
        let mut out = ValveCommand::neutral(ServiceId::Supervisor);
        out.header = SampleHeader::new(ServiceId::Supervisor);
        for (i, a) in self.actuators.iter_mut().enumerate() {
            let q_cmd = gamma * tr.q_req_m3s[i];
            let mut e_q = q_cmd - a.vel2flow.flow(tr.v_f[i], jac);
            if let (Some(th), Vel2Flow::Cylinder(ar)) = (self.overrun_pa, a.vel2flow) {
                e_q /= overrun_gain(
                    tr.v_dc_star[i],
                    sensors.cap_pressure_pa[i],
                    sensors.rod_pressure_pa[i],
                    ar,
                    a.map.valve().compensator_margin_pa,
                    th,
                );
            }
            let limits = FlowLimits::for_direction(tr.v_dc_star[i], a.rated_flow_m3s, a.rated_flow_m3s);
            if let (Some((step_m, move_m, max_m)), Vel2Flow::Cylinder(_)) = (self.search, a.vel2flow)
                && a.search.step(tr.v_dc_star[i], tr.y_f[i], step_m, move_m, max_m)
            {
                e_q = 0.0;
            }
            let q_in = a.compensator.step(e_q, q_cmd, limits);
            let mut q_valve = q_in;
            if let (Some(alpha), Vel2Flow::Cylinder(ar)) = (self.overrun_ff_alpha, a.vel2flow) {
                let f_now = sensors.rod_pressure_pa[i] * ar.rod_m2 - sensors.cap_pressure_pa[i] * ar.cap_m2;
                if f_now.is_finite() {
                    a.load_force_n += alpha * (f_now - a.load_force_n);
                }
                let f = load_flow_gain(tr.v_dc_star[i], a.load_force_n, ar, a.map.valve().compensator_margin_pa);
                if let Some(k) = self.pressure_feedback_k {
                    let band = a
                        .pressure_feedback
                        .step(sensors.cap_pressure_pa[i] - sensors.rod_pressure_pa[i] * ar.rod_m2 / ar.cap_m2);
                    if f > 1.0 && limits.hi > limits.lo && q_valve != 0.0 {
                        // never closes a section G_CQ holds open: at most back to the dead-band edge
                        let q = (q_valve - k * band).clamp(limits.lo, limits.hi);
                        q_valve = if q == 0.0 { 1e-12 * q_valve.signum() } else { q };
                    }
                }
                q_valve /= f;
            }
            let mut sc = a.map.command(
                q_valve,
                sensors.supply_pressure_pa,
                sensors.cap_pressure_pa[i],
                sensors.rod_pressure_pa[i],
            );
            if self.search.is_some() && q_valve != 0.0 && a.search.offset_m > 0.0 {
                sc.spool_m += a.search.dir * a.search.offset_m;
                sc.voltage_v = a
                    .map
                    .valve()
                    .voltage_from_spool(sc.spool_m)
                    .clamp(valve_limits::SPOOL_MIN_V, valve_limits::SPOOL_MAX_V);
            }
            tr.q_cmd_m3s[i] = q_cmd;
            tr.q_in_m3s[i] = q_in;
            tr.spool_m[i] = sc.spool_m;
            out.spool_voltage[i] = sc.voltage_v;
            out.flow_command_m3s[i] = q_cmd;
            out.v_dc_star[i] = tr.v_dc_star[i];
        }
        let demand = self.load_sense.step(&tr.p_ls_pa);
        let (p_request, relief_v) = match self.regulator {
            RegulatorMode::HydroMechanicalLs => (0.0, valve_limits::RELIEF_MAX_V),
            RegulatorMode::ConstantPressure => {
                (self.constant_pressure_pa, self.relief.voltage_for(self.constant_pressure_pa, self.q_min_m3s))
            }
            RegulatorMode::ElectronicLs => (demand.p_sd_pa, self.relief.voltage_for(demand.p_sd_pa, self.q_min_m3s)),
        };
        out.relief_voltage = relief_v.clamp(valve_limits::RELIEF_MIN_V, valve_limits::RELIEF_MAX_V);
        out.gamma = gamma;
        out.p_sd_raw_pa = demand.raw_pa;
        out.p_sd_mwmf_pa = p_request;
        self.trace = tr;
        out
    }
}

#[cfg(test)]
mod overrun_tests {
    use super::*;

    #[test]
    fn overrun_gain_is_the_meter_out_excess_only_when_the_load_pulls() {
        // JD 47 boom: 3.0 × 1.5 in, A_c/A_r = 4/3; ΔP_margin 1 MPa
        let m = Machine::jd47();
        let c = m.cylinder(CylinderId::Boom);
        let ar = CylinderAreas { cap_m2: c.cap_area_m2, rod_m2: c.rod_area_m2 };
        let th = 0.6e6;
        // lowering under its weight: cap at 0, weight on the rod oil at 2.6 MPa → f = 4/3 √2.6
        let f = overrun_gain(0.01, 0.0, 2.6e6, ar, 1e6, th);
        assert!((f - 4.0 / 3.0 * 2.6f64.sqrt()).abs() < 1e-9, "{f}");
        // blended out as the meter-in pressure rises to the threshold
        let half = overrun_gain(0.01, 0.3e6, 2.6e6, ar, 1e6, th);
        assert!((half - (1.0 + 0.5 * (f - 1.0))).abs() < 1e-9, "{half}");
        assert_eq!(overrun_gain(0.01, 0.6e6, 2.6e6, ar, 1e6, th), 1.0);
        // at rest, a driving load (meter-in pressurised), a low back pressure (f ≤ 1): no change
        assert_eq!(overrun_gain(0.0, 0.0, 2.6e6, ar, 1e6, th), 1.0);
        assert_eq!(overrun_gain(-0.01, 0.0, 2.0e6, ar, 1e6, th), 1.0, "retracting, rod side pressurised");
        assert_eq!(overrun_gain(0.01, 0.0, 0.3e6, ar, 1e6, th), 1.0);
        // retracting with the load pulling in (rod side at 0, cap holding): A_r/A_c √(P_c/ΔP)
        let g = overrun_gain(-0.01, 4.0e6, 0.0, ar, 1e6, th);
        assert!((g - 0.75 * 2.0).abs() < 1e-9, "{g}");
        // non-finite pressures never give a non-finite divisor
        assert!(overrun_gain(0.01, f64::NAN, f64::NAN, ar, 1e6, th).is_finite());
    }

    #[test]
    fn load_flow_gain_is_the_meter_out_excess_from_the_load_pressure() {
        let m = Machine::jd47();
        let c = m.cylinder(CylinderId::Boom);
        let ar = CylinderAreas { cap_m2: c.cap_area_m2, rod_m2: c.rod_area_m2 };
        // boom at rest holding its weight with trapped pressures P_c 1.3, P_r 4.6 MPa: the load
        // pressure referred to the rod, P_r − P_c A_c/A_r = 4.6 − 1.3·4/3 ≈ 2.87 MPa, is what the
        // rod holds once it lowers with the cap at 0 — the same gain at rest and moving
        let at_rest = 4.6e6 * ar.rod_m2 - 1.3e6 * ar.cap_m2;
        let moving = (4.6e6 - 1.3e6 * ar.cap_m2 / ar.rod_m2) * ar.rod_m2 - 0.0 * ar.cap_m2;
        assert!((at_rest - moving).abs() < 1e-6 * at_rest.abs());
        let f = load_flow_gain(0.01, at_rest, ar, 1e6);
        let p_l = 4.6 - 1.3 * ar.cap_m2 / ar.rod_m2;
        assert!((f - ar.cap_m2 / ar.rod_m2 * p_l.sqrt()).abs() < 1e-9, "{f}");
        assert!(f > 2.0 && f < 2.5);
        // raising (retracting, the rod side lifts the weight: the load opposes) and at rest: 1
        assert_eq!(load_flow_gain(-0.01, at_rest, ar, 1e6), 1.0);
        assert_eq!(load_flow_gain(0.0, at_rest, ar, 1e6), 1.0);
        // a load pressure below ΔP_margin (A_r/A_c)² the meter-in governs: 1
        let small = 0.5e6 * (ar.rod_m2 / ar.cap_m2).powi(2) * ar.rod_m2;
        assert_eq!(load_flow_gain(0.01, small, ar, 1e6), 1.0);
        // retracting with the load pulling in (cap holds it): (A_r/A_c)√(P_c/ΔP)
        let pulled_in = -4.0e6 * ar.cap_m2;
        assert!((load_flow_gain(-0.01, pulled_in, ar, 1e6) - 0.75 * 2.0).abs() < 1e-9);
        assert_eq!(load_flow_gain(0.01, f64::NAN, ar, 1e6), 1.0);
        assert_eq!(load_flow_gain(0.01, at_rest, ar, 0.0), 1.0);
    }

    #[test]
    fn overrun_flow_gain_is_validated() {
        let mut c = SupervisorConfig { overrun_flow_gain_tau_s: Some(0.0), ..SupervisorConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("overrun_flow_gain_tau_s"));
        c.overrun_flow_gain_tau_s = Some(f64::NAN);
        assert!(c.validate().is_err());
        c.overrun_flow_gain_tau_s = Some(0.3);
        assert!(c.validate().is_ok());
        c.pressure_compensated = false;
        assert!(c.validate().unwrap_err().to_string().contains("pressure_compensated"));
        let t = SupervisorConfig::from_toml_str("overrun_flow_gain_tau_s = 0.3\n").unwrap();
        assert_eq!(t.overrun_flow_gain_tau_s, Some(0.3));
    }

    #[test]
    fn pressure_feedback_passes_the_mode_band_only() {
        // amplitude of the band-passed response to a sinusoid of P_L (steady state)
        let gain = |hz: f64| {
            let mut pf = PressureFeedback::new([1.5, 5.0], 1e-3);
            pf.reset(3e6);
            let mut peak: f64 = 0.0;
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                let y = pf.step(3e6 + 1e5 * (2.0 * std::f64::consts::PI * hz * t).sin());
                if t > 15.0 {
                    peak = peak.max(y.abs());
                }
            }
            peak / 1e5
        };
        let (dc, mode, noise) = (gain(0.05), gain(2.5), gain(40.0));
        assert!(dc < 0.05, "static load passes: {dc}");
        assert!(mode > 0.5 && mode < 0.9, "mode band: {mode}");
        assert!(noise < 0.15, "40 Hz: {noise}");
        // a step of the static load decays to nothing; a NaN sample is skipped
        let mut pf = PressureFeedback::new([1.5, 5.0], 1e-3);
        pf.reset(2e6);
        for _ in 0..5000 {
            pf.step(3e6);
        }
        assert!(pf.step(f64::NAN).abs() < 1.0 && pf.step(3e6).abs() < 1.0);
    }

    #[test]
    fn pressure_feedback_is_validated() {
        let mut c = SupervisorConfig { overrun_pressure_feedback_m3s_pa: Some(2e-11), ..SupervisorConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("overrun_flow_gain_tau_s"), "needs the flow gain");
        c.overrun_flow_gain_tau_s = Some(0.3);
        assert!(c.validate().is_ok());
        c.overrun_pressure_feedback_band_hz = [5.0, 1.5];
        assert!(c.validate().unwrap_err().to_string().contains("band_hz[1]"));
        c.overrun_pressure_feedback_band_hz = [1.5, 5.0];
        c.overrun_pressure_feedback_m3s_pa = Some(-1e-11);
        assert!(c.validate().unwrap_err().to_string().contains("overrun_pressure_feedback_m3s_pa"));
    }

    #[test]
    fn dead_band_search_opens_until_the_cylinder_moves_and_resets_with_the_motion() {
        let mut s = DeadBandSearch::default();
        let (step, mv, max) = (0.5e-3 * 1e-3, 0.15e-3, 0.6e-3);
        // at rest: nothing
        assert!(!s.step(0.0, 0.3, step, mv, max));
        assert_eq!(s.offset_m, 0.0);
        // extending from y = 0.3 m: the opening grows 0.5 µm per cycle while the cylinder stands
        for _ in 0..400 {
            assert!(s.step(0.01, 0.3, step, mv, max));
        }
        assert!((s.offset_m - 0.2e-3).abs() < 1e-9, "{}", s.offset_m);
        // moving the wrong way (noise, a load pulling back) does not end it
        assert!(s.step(0.01, 0.3 - 0.2e-3, step, mv, max));
        // 0.15 mm the commanded way ends it; the opening is then held
        assert!(!s.step(0.01, 0.3 + 0.16e-3, step, mv, max));
        let held = s.offset_m;
        for _ in 0..1000 {
            assert!(!s.step(0.02, 0.31, step, mv, max));
        }
        assert_eq!(s.offset_m, held);
        // bounded by max
        let mut t = DeadBandSearch::default();
        for _ in 0..5000 {
            t.step(-0.01, 0.5, step, mv, max);
        }
        assert_eq!(t.offset_m, max);
        // a reversal or a stop starts afresh
        assert!(s.step(-0.01, 0.31, step, mv, max));
        assert!(s.offset_m <= step && s.dir == -1.0);
        assert!(!s.step(0.0, 0.31, step, mv, max));
        assert_eq!(s.offset_m, 0.0);
        // a non-finite position ends the search instead of opening further
        let mut u = DeadBandSearch::default();
        u.step(0.01, 0.3, step, mv, max);
        assert!(!u.step(0.01, f64::NAN, step, mv, max));
    }

    #[test]
    fn dead_band_search_is_validated() {
        let mut c = SupervisorConfig { dead_band_search_m_s: Some(0.0), ..SupervisorConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("dead_band_search_m_s"));
        c.dead_band_search_m_s = Some(0.5e-3);
        assert!(c.validate().is_ok());
        c.dead_band_search_max_m = 0.1;
        assert!(c.validate().unwrap_err().to_string().contains("dead_band_search_max_m"));
        c.dead_band_search_max_m = 0.6e-3;
        c.dead_band_search_move_m = f64::NAN;
        assert!(c.validate().unwrap_err().to_string().contains("dead_band_search_move_m"));
    }

    #[test]
    fn overrun_schedule_threshold_is_validated() {
        let mut c = SupervisorConfig { overrun_gain_schedule_pa: Some(-1.0), ..SupervisorConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("overrun_gain_schedule_pa"));
        c.overrun_gain_schedule_pa = Some(f64::NAN);
        assert!(c.validate().is_err());
        c.overrun_gain_schedule_pa = Some(0.6e6);
        assert!(c.validate().is_ok());
        let t = SupervisorConfig::from_toml_str("overrun_gain_schedule_pa = 6e5\n").unwrap();
        assert_eq!(t.overrun_gain_schedule_pa, Some(6e5));
    }
}
