//! The plant: one model whose structure and sub-models are chosen by the effect set.
//!
//! **Reduced structure** (`oil_compliance` off) — V-HEnRE (§6.1): valve flow depends on the
//! spool only (pressure compensated, machine-file curve with dead band), the spool follows
//! Eq. 6.1 with its delay, the pump's flow is the limit (all in-flows scaled by one factor when
//! they ask for more), the arm moves kinematically Θ̇_j = Q_j / (∂V_in/∂θ_j), and the speed
//! falls to zero over `stall_band_pa` below the highest pressure the regulator can deliver
//! (stall). Port pressures are quasi-static (the load G(Θ) − τ_env, plus friction/inertia
//! when those effects are on, carried by the port that meters in, the meter-out side at its
//! orifice back-pressure), P_LS and P_s follow the regulator laws (Eq. 4.5–4.7). One step per
//! 1 ms tick.
//!
//! **Dynamic structure** (`oil_compliance` on) — the hifi stand-in: every work port is a
//! compressible volume, Ṗ = β/V (Q_net − ∂V/∂θ θ̇) (Eq. 4.16–4.17), fed through the
//! compensated meter-in path from P_s and drained through the meter-out orifice to tank
//! (Eq. 4.14–4.15); the supply pressure is a state, Ṗ_s = min((P_reg − P_s)/τ_Ps,
//! β/V_s (Q_pump − ΣQ_in)) — the relief regulates with Eq. 4.5's dynamics while it bypasses
//! flow and closes (P_s falls, pump saturation, stall) when the valves take everything; the arm
//! follows M(Θ)Θ̈ + V + G = τ_hyd − τ_friction + J_dᵀ W_env ([`crate::dynamics`]), with the
//! swing frame behind its backlash when that effect is on. Integrated with `substeps` fixed
//! sub-steps per tick: semi-implicit Euler for the mechanics (friction damping implicit),
//! linearly implicit Euler for every pressure (its own orifice and leakage slopes implicit),
//! implicit Euler for the regulator lags. See docs/plant.md for the step-size study.
//!
//! Enable semantics: the PVE supply is powered only if `inputs.enable == 1` and the caller's
//! `safety_enable` (a fresh watchdog enable). Unpowered, every spool springs to neutral at once.
//! Invalid inputs (NaN, outside the electrical range) are treated as neutral/minimum and
//! counted ([`FaultCounters`]); nothing on the step path panics or allocates.

use henre_machine::{ControlPoint, CylinderId, Machine, ValveSection};
use henre_shared_types::{PlantInputs, PlantTruth, SensorFrame, sensor_bits, valve_limits};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

use crate::config::{PlantConfig, Regulator};
use crate::dynamics::{ArmParams, DynamicsTerms, solve_spd3};
use crate::effects::{EffectId, Effects};
use crate::environment::{BucketWrench, Environment, TipState};
use crate::hydraulics::{BypassDependence, DeadbandMap, compensator_opening_required, orifice, series_coefficient};
use crate::spool::{SecondOrder, SpoolParams, SpoolState, step_spool};

/// Control tick (s).
pub const TICK_S: f64 = 1.0e-3;

/// Errors creating a plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("plant: `{field}` = {value}: {reason}")]
    Invalid { field: &'static str, value: f64, reason: String },
    #[error("plant: the machine cannot assemble the initial pose: {0}")]
    Machine(#[from] henre_machine::MachineError),
}

/// Counters of bad input and numerical guards (since creation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounters {
    /// Ticks with at least one invalid input field.
    pub invalid_input_ticks: u64,
    /// Invalid fields: spool voltages (per section), relief voltage, pump speed, enable code.
    pub invalid_spool_voltage: [u64; 4],
    pub invalid_relief_voltage: u64,
    pub invalid_pump_speed: u64,
    pub invalid_enable: u64,
    /// Non-finite wrenches returned by the environment (treated as zero).
    pub invalid_wrench: u64,
    /// Sections latched by the Danfoss fault monitor (counted when the latch sets).
    pub pves_faults: u64,
    /// Steps where the state became non-finite and was restored (should stay 0).
    pub numeric_resets: u64,
}

/// The complete state of the plant: restoring it with [`Plant::set_state`] continues the run
/// bit-exactly (it includes the noise generator).
#[derive(Clone, Debug, PartialEq)]
pub struct PlantState {
    pub time_s: f64,
    pub ticks: u64,
    /// Θ (rad) and Θ̇ (rad/s); θ1 is the swing frame.
    pub joints: [f64; 4],
    pub joint_rates: [f64; 4],
    /// Swing drive (cylinder side of the backlash) angle and rate; equal to θ1 without it.
    pub swing_drive: [f64; 2],
    /// Work-port pressures (Pa): cap/rod; swing section ports A/B.
    pub cap_pressure_pa: [f64; 4],
    pub rod_pressure_pa: [f64; 4],
    pub supply_pressure_pa: f64,
    pub load_sense_pressure_pa: f64,
    pub pilot_pressure_pa: f64,
    pub spools: [SpoolState; 4],
    /// Compensator openings (0..1).
    pub compensator_opening: [f64; 4],
    /// Flow meter state (m³/s), relief flow seen by the relief's bypass dependence (m³/s).
    pub flow_meter_m3s: f64,
    pub relief_flow_m3s: f64,
    pub oil_temperature_c: f64,
    /// Joint rates of the previous tick (reduced inverse dynamics).
    pub previous_rates: [f64; 4],
    /// Last pump speed input that was valid.
    pub pump_speed: f64,
    pub rng: Pcg64Mcg,
}

/// A measured state to re-initialise the plant from (multiple shooting, DESIGN §4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasuredState {
    /// The sensor frame at the start of the window (positions, pressures, spools, P_s, P_LS,
    /// pump flow, temperature; channels not flagged valid are replaced by model values).
    pub sensors: SensorFrame,
    /// Actuator rates `[θ̇1, ẏ2, ẏ3, ẏ4]` (e.g. from differentiated positions).
    pub actuator_rates: [f64; 4],
    /// The inputs applied just before (fills the spool delay line, the PWM hold and the pump
    /// speed as if they had been applied for a long time).
    pub inputs: PlantInputs,
}

/// Model internals of the last tick (flows, regulator state) for plots and diagnosis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Internals {
    /// Flow from the supply into each section's meter-in port (m³/s, ≥ 0).
    pub inflow_m3s: [f64; 4],
    /// Flow from each section's meter-out port to tank (m³/s).
    pub outflow_m3s: [f64; 4],
    /// Signed actuator flow: + into the cap/A port (m³/s) (Q_in with the sign of the spool).
    pub actuator_flow_m3s: [f64; 4],
    /// True pump flow (m³/s).
    pub pump_flow_m3s: f64,
    /// Flow over the relief valve (bypass) (m³/s).
    pub bypass_flow_m3s: f64,
    /// Pressure the main regulator aims at (Pa).
    pub regulator_target_pa: f64,
    /// Relative spool bandwidth from the pilot pressure.
    pub spool_speed: f64,
    /// Reduced structure: stall factor per section (1 = free).
    pub stall: [f64; 4],
    /// Flow spool position after the dead-band map (m).
    pub flow_spool_m: [f64; 4],
    /// Wrench of the environment on the bucket.
    pub wrench: BucketWrench,
    /// Actuator rates `[θ̇1 (drive), ẏ2, ẏ3, ẏ4]`.
    pub actuator_rates: [f64; 4],
    /// Flow gain from temperature.
    pub temperature_gain: f64,
    pub valves_powered: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Friction {
    bv: [f64; 2], // extend, retract
    bq: [f64; 2],
    coulomb: f64,
    stribeck: f64,
    vs: f64,
}

impl Friction {
    /// Friction force opposing the rod velocity `v` (positive = opposes extension) and its
    /// slope dF/dv, for a cylinder whose cap area is `scale` × the boom's.
    #[inline]
    fn force(&self, v: f64, scale: f64) -> (f64, f64) {
        let i = if v >= 0.0 { 0 } else { 1 };
        let x = v / self.vs;
        let th = x.tanh();
        let ex = (-x * x).exp();
        let coul = (self.coulomb + self.stribeck * ex) * th;
        let dcoul = (self.coulomb + self.stribeck * ex) * (1.0 - th * th) / self.vs
            + self.stribeck * th * ex * (-2.0 * x / self.vs);
        let f = self.bv[i] * v + self.bq[i] * v.abs() * v + coul;
        let df = self.bv[i] + 2.0 * self.bq[i] * v.abs() + dcoul;
        (scale * f, scale * df.max(0.0))
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Compensator {
    margin_scale: f64,
    tau_s: f64,
    min_opening: f64,
    area_ratio: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Pilot {
    drop_pa: f64,
    exponent: f64,
    min_speed: f64,
    tau_s: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Backlash {
    gap: f64,
    k: f64,
    c: f64,
    inertia: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Compliance {
    beta: f64,
    v_line: f64,
    v_supply: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Meter {
    tau_s: f64,
    min: f64,
    max: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Noise {
    p: f64,
    y: f64,
    angle: f64,
    spool: f64,
    flow: f64,
    temp: f64,
    force: f64,
    levels: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Temperature {
    final_c: f64,
    tau_s: f64,
    gain_per_k: f64,
    reference_c: f64,
}

/// Typed parameters (nominal from the machine, effects from the config).
#[derive(Clone, Debug, PartialEq)]
struct Params {
    valves: [ValveSection; 4],
    spool: [SpoolParams; 4],
    deadband: [DeadbandMap; 4],
    gain: [f64; 2],
    cap_area: [f64; 5], // swing_a, swing_b, boom, stick, bucket
    rod_area: [f64; 5],
    y_min: [f64; 5],
    y_max: [f64; 5],
    stops_min: [f64; 4],
    stops_max: [f64; 4],
    boom_cap_area: f64,
    // hydraulics
    pump_rated: f64,
    p_max: f64,
    margin: f64,
    tau_ls: f64,
    tau_ps: f64,
    pilot_set: f64,
    p_ls_min: f64,
    regulator: Regulator,
    relief_curve: Vec<[f64; 2]>,
    constant_relief: f64,
    p_tank: f64,
    stall_band: f64,
    p_tr: f64,
    fade: f64,
    compensators: bool,
    low_side: f64,
    // effects
    pilot: Option<Pilot>,
    pump_loss: f64,
    priority_sharing: bool,
    comp: Option<Compensator>,
    friction: Option<Friction>,
    backlash: Option<Backlash>,
    compliance: Option<Compliance>,
    leak_piston: f64,
    leak_spool: f64,
    meter: Option<Meter>,
    relief_dep: Option<(BypassDependence, f64)>,
    rigid_body: bool,
    inertia_scale: f64,
    noise: Option<Noise>,
    temperature: Option<Temperature>,
    temperature_initial: f64,
    substeps: usize,
}

/// Per-section port geometry at one pose.
#[derive(Clone, Copy, Debug, Default)]
struct Ports {
    /// Chamber volumes (m³) — only meaningful with compliance.
    vol_c: [f64; 4],
    vol_r: [f64; 4],
    /// ∂V/∂θ of the cap/A and rod/B chambers (m³/rad).
    dvc: [f64; 4],
    dvr: [f64; 4],
    /// Cylinder ∂y/∂θ: swing [a, b], others [y', 0].
    dy: [[f64; 2]; 4],
    /// Sensor lengths `[θ1, y2, y3, y4]`.
    sensor: [f64; 4],
}

/// The simulated plant.
pub struct Plant {
    machine: Machine,
    config: PlantConfig,
    effects: Effects,
    p: Params,
    arm: ArmParams,
    state: PlantState,
    filters: [SecondOrder; 4],
    faults: FaultCounters,
    internals: Internals,
    last_bucket: (f64, f64),
    /// Port geometry of the pose in `ports_key` (joints, drive angle).
    ports_cache: Ports,
    ports_key: [f64; 5],
    /// Per-joint memo of the linkage maps (a joint that did not move costs nothing).
    memo: LinkageMemo,
}

/// Last argument and result of each linkage map.
#[derive(Default)]
struct LinkageMemo {
    swing: std::cell::Cell<[f64; 5]>,
    boom: std::cell::Cell<[f64; 3]>,
    stick: std::cell::Cell<[f64; 3]>,
    bucket: std::cell::Cell<[f64; 3]>,
    /// θ4 → bucket pins in the stick frame: [θ4, G, GH unit, tip, centroid].
    load_cell: std::cell::Cell<[f64; 9]>,
}

impl LinkageMemo {
    fn new() -> Self {
        Self {
            swing: std::cell::Cell::new([f64::NAN; 5]),
            boom: std::cell::Cell::new([f64::NAN; 3]),
            stick: std::cell::Cell::new([f64::NAN; 3]),
            bucket: std::cell::Cell::new([f64::NAN; 3]),
            load_cell: std::cell::Cell::new([f64::NAN; 9]),
        }
    }
}

const CAP_MIN_PA: f64 = 0.0;

fn lerp(a: f64, b: f64, f: f64) -> f64 {
    a + (b - a) * f
}

impl Plant {
    /// Builds the plant for a validated config on a machine; `seed` drives the sensor noise.
    pub fn new(config: &PlantConfig, machine: &Machine, seed: u64) -> Result<Plant, PlantError> {
        config.validate()?;
        let effects = config.effects()?;
        let p = Self::params(config, machine, &effects)?;
        let arm = Self::arm_params(machine, &p);
        let filters: [SecondOrder; 4] =
            std::array::from_fn(|i| SecondOrder::new(p.spool[i].omega_n, p.spool[i].zeta, TICK_S));
        let mut plant = Plant {
            machine: machine.clone(),
            config: config.clone(),
            effects,
            p,
            arm,
            state: PlantState {
                time_s: 0.0,
                ticks: 0,
                joints: [0.0; 4],
                joint_rates: [0.0; 4],
                swing_drive: [0.0; 2],
                cap_pressure_pa: [0.0; 4],
                rod_pressure_pa: [0.0; 4],
                supply_pressure_pa: 0.0,
                load_sense_pressure_pa: 0.0,
                pilot_pressure_pa: 0.0,
                spools: [SpoolState::at_rest(0.0); 4],
                compensator_opening: [1.0; 4],
                flow_meter_m3s: 0.0,
                relief_flow_m3s: 0.0,
                oil_temperature_c: 40.0,
                previous_rates: [0.0; 4],
                pump_speed: 1.0,
                rng: Pcg64Mcg::seed_from_u64(seed),
            },
            filters,
            faults: FaultCounters::default(),
            internals: Internals::default(),
            last_bucket: (0.0, 0.0),
            ports_cache: Ports::default(),
            ports_key: [f64::NAN; 5],
            memo: LinkageMemo::new(),
        };
        let joints = match config.initial.actuators {
            Some(a) => machine.joints_from_actuators(&a)?,
            None => {
                let mut mid = [0.0; 4];
                for i in 1..4 {
                    let c = [CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket][i - 1];
                    let cyl = machine.cylinder(c);
                    let y = 0.5 * (cyl.min_length_m + cyl.max_length_m);
                    mid[i] = y;
                }
                machine.joints_from_actuators(&mid)?
            }
        };
        for (i, v) in joints.iter().enumerate() {
            let (lo, hi) = plant.machine.joint_stops();
            if *v < lo[i] - 1e-9 || *v > hi[i] + 1e-9 {
                return Err(PlantError::Invalid {
                    field: "initial.actuators",
                    value: *v,
                    reason: format!("joint {} outside the stops [{}, {}] rad", i + 1, lo[i], hi[i]),
                });
            }
        }
        let mid4 = 0.5 * (plant.p.stops_min[3] + plant.p.stops_max[3]);
        plant.last_bucket = plant
            .machine
            .bucket_linkage()
            .length_from_angle(mid4)
            .unwrap_or((0.5 * (plant.p.y_min[4] + plant.p.y_max[4]), 0.1));
        plant.settle_at(joints, [0.0; 4]);
        Ok(plant)
    }

    fn arm_params(m: &Machine, p: &Params) -> ArmParams {
        let s = p.inertia_scale;
        ArmParams::new(
            [m.dh.a1_m, m.dh.a2_m, m.dh.a3_m, m.dh.a4_m],
            std::array::from_fn(|i| m.links[i].mass_kg),
            std::array::from_fn(|i| m.links[i].centroid_l_m),
            std::array::from_fn(|i| m.links[i].centroid_gamma_rad),
            std::array::from_fn(|i| s * m.links[i].inertia_kgm2),
            henre_machine::GRAVITY_M_S2,
        )
    }

    fn params(c: &PlantConfig, m: &Machine, e: &Effects) -> Result<Params, PlantError> {
        let g = |id: EffectId, name: &str| e.get(id, name);
        let on = |id: EffectId| e.is_on(id);
        let h = &m.hydraulics;
        let spool = std::array::from_fn(|i| {
            let v = &m.valves[i];
            let (delay, pwm) = if on(EffectId::SpoolDelay) {
                (g(EffectId::SpoolDelay, "delay_s"), g(EffectId::SpoolDelay, "pwm_hz"))
            } else {
                (v.dynamics.delay_s, 0.0)
            };
            SpoolParams {
                omega_n: v.dynamics.omega_n_rad_s,
                zeta: v.dynamics.zeta,
                delay_s: delay,
                pwm_hz: pwm,
                fault_low_v: v.fault_low_fraction * v.supply_voltage_v,
                fault_high_v: v.fault_high_fraction * v.supply_voltage_v,
                fault_delay_s: v.fault_delay_s,
            }
        });
        for (i, v) in m.valves.iter().enumerate() {
            if v.dynamics.delay_s > 0.2 || (on(EffectId::SpoolDelay) && g(EffectId::SpoolDelay, "delay_s") > 0.2) {
                return Err(PlantError::Invalid {
                    field: "valves.delay_s",
                    value: v.dynamics.delay_s,
                    reason: "delay line holds 0.2 s".into(),
                });
            }
            let scale = if on(EffectId::Deadband) { g(EffectId::Deadband, "width_scale") } else { 1.0 };
            if scale * v.dead_band_m >= 0.8 * v.spool_travel_m {
                return Err(PlantError::Invalid {
                    field: "effects.deadband.width_scale",
                    value: scale,
                    reason: format!("true dead band of section {i} would exceed 80 % of the spool travel"),
                });
            }
        }
        let deadband = std::array::from_fn(|i| {
            let v = &m.valves[i];
            if on(EffectId::Deadband) {
                DeadbandMap {
                    nominal_m: v.dead_band_m,
                    true_m: g(EffectId::Deadband, "width_scale") * v.dead_band_m,
                    offset_m: g(EffectId::Deadband, "offset_m"),
                    travel_m: v.spool_travel_m,
                }
            } else {
                DeadbandMap::identity(v.dead_band_m, v.spool_travel_m)
            }
        });
        let ids = [CylinderId::SwingA, CylinderId::SwingB, CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket];
        let cap_area = ids.map(|id| m.cylinder(id).cap_area_m2);
        let rod_area = ids.map(|id| m.cylinder(id).rod_area_m2);
        let y_min = ids.map(|id| m.cylinder(id).min_length_m);
        let y_max = ids.map(|id| m.cylinder(id).max_length_m);
        let (stops_min, stops_max) = m.joint_stops();
        Ok(Params {
            valves: m.valves,
            spool,
            deadband,
            gain: if on(EffectId::FlowGain) {
                [g(EffectId::FlowGain, "gain_extend"), g(EffectId::FlowGain, "gain_retract")]
            } else {
                [1.0, 1.0]
            },
            cap_area,
            rod_area,
            y_min,
            y_max,
            stops_min,
            stops_max,
            boom_cap_area: cap_area[2],
            pump_rated: h.pump_flow_rated_m3s,
            p_max: h.max_pressure_pa,
            margin: h.ls_margin_pa,
            tau_ls: h.tau_ls_s,
            tau_ps: h.tau_ps_s,
            pilot_set: h.pilot_pressure_pa,
            p_ls_min: (h.standby_pressure_pa - h.ls_margin_pa).max(0.0),
            regulator: c.regulator,
            relief_curve: c.relief_curve.clone(),
            constant_relief: c.constant_relief_pa,
            p_tank: c.tank_pressure_pa,
            stall_band: c.stall_band_pa,
            p_tr: c.laminar_dp_pa,
            fade: c.ideal_compensator_fade_pa,
            compensators: c.compensators,
            low_side: c.initial.low_side_pressure_pa,
            pilot: on(EffectId::PilotStarvation).then(|| Pilot {
                drop_pa: g(EffectId::PilotStarvation, "dp_reducer_pa"),
                exponent: g(EffectId::PilotStarvation, "exponent"),
                min_speed: g(EffectId::PilotStarvation, "min_speed"),
                tau_s: g(EffectId::PilotStarvation, "tau_s"),
            }),
            pump_loss: if on(EffectId::PumpSaturation) { g(EffectId::PumpSaturation, "efficiency_loss") } else { 0.0 },
            priority_sharing: on(EffectId::PumpSaturation),
            comp: on(EffectId::CompensatorSaturation).then(|| Compensator {
                margin_scale: g(EffectId::CompensatorSaturation, "margin_scale"),
                tau_s: g(EffectId::CompensatorSaturation, "tau_s"),
                min_opening: g(EffectId::CompensatorSaturation, "min_opening"),
                area_ratio: g(EffectId::CompensatorSaturation, "area_ratio"),
            }),
            friction: on(EffectId::Friction).then(|| Friction {
                bv: [g(EffectId::Friction, "bv_extend_ns_m"), g(EffectId::Friction, "bv_retract_ns_m")],
                bq: [g(EffectId::Friction, "bq_extend_ns2_m2"), g(EffectId::Friction, "bq_retract_ns2_m2")],
                coulomb: g(EffectId::Friction, "coulomb_n"),
                stribeck: g(EffectId::Friction, "stribeck_n"),
                vs: g(EffectId::Friction, "stribeck_velocity_m_s"),
            }),
            backlash: on(EffectId::Backlash).then(|| Backlash {
                gap: g(EffectId::Backlash, "gap_rad"),
                k: g(EffectId::Backlash, "stiffness_nm_rad"),
                c: g(EffectId::Backlash, "damping_nms_rad"),
                inertia: g(EffectId::Backlash, "drive_inertia_kgm2"),
            }),
            compliance: on(EffectId::OilCompliance).then(|| Compliance {
                beta: g(EffectId::OilCompliance, "bulk_modulus_pa"),
                v_line: g(EffectId::OilCompliance, "line_volume_m3"),
                v_supply: g(EffectId::OilCompliance, "supply_volume_m3"),
            }),
            leak_piston: if on(EffectId::Leakage) { g(EffectId::Leakage, "piston_m3s_pa") } else { 0.0 },
            leak_spool: if on(EffectId::Leakage) { g(EffectId::Leakage, "spool_m3s_pa") } else { 0.0 },
            meter: on(EffectId::FlowMeterLag).then(|| Meter {
                tau_s: g(EffectId::FlowMeterLag, "tau_s"),
                min: g(EffectId::FlowMeterLag, "min_m3s"),
                max: g(EffectId::FlowMeterLag, "max_m3s"),
            }),
            relief_dep: on(EffectId::ReliefBypassDependence).then(|| {
                (
                    BypassDependence {
                        knee_m3s: g(EffectId::ReliefBypassDependence, "knee_m3s"),
                        rise_per_m3s: g(EffectId::ReliefBypassDependence, "rise_per_m3s"),
                        exponent: g(EffectId::ReliefBypassDependence, "exponent"),
                    },
                    g(EffectId::ReliefBypassDependence, "tau_s"),
                )
            }),
            rigid_body: on(EffectId::RigidBody),
            inertia_scale: if on(EffectId::RigidBody) { g(EffectId::RigidBody, "inertia_scale") } else { 1.0 },
            noise: on(EffectId::SensorNoise).then(|| Noise {
                p: g(EffectId::SensorNoise, "pressure_sigma_pa"),
                y: g(EffectId::SensorNoise, "position_sigma_m"),
                angle: g(EffectId::SensorNoise, "angle_sigma_rad"),
                spool: g(EffectId::SensorNoise, "spool_sigma_m"),
                flow: g(EffectId::SensorNoise, "flow_sigma_m3s"),
                temp: g(EffectId::SensorNoise, "temperature_sigma_c"),
                force: g(EffectId::SensorNoise, "force_sigma_n"),
                levels: 2f64.powf(g(EffectId::SensorNoise, "adc_bits").round()),
            }),
            temperature: on(EffectId::Temperature).then(|| Temperature {
                final_c: g(EffectId::Temperature, "final_c"),
                tau_s: g(EffectId::Temperature, "tau_s"),
                gain_per_k: g(EffectId::Temperature, "gain_per_k"),
                reference_c: g(EffectId::Temperature, "reference_c"),
            }),
            temperature_initial: if on(EffectId::Temperature) {
                g(EffectId::Temperature, "initial_c")
            } else {
                g(EffectId::Temperature, "reference_c")
            },
            substeps: c.integration.substeps as usize,
        })
    }

    // ------------------------------------------------------------------ accessors

    pub fn config(&self) -> &PlantConfig {
        &self.config
    }
    pub fn machine(&self) -> &Machine {
        &self.machine
    }
    pub fn effects(&self) -> &Effects {
        &self.effects
    }
    pub fn faults(&self) -> &FaultCounters {
        &self.faults
    }
    pub fn internals(&self) -> &Internals {
        &self.internals
    }
    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.state.time_s
    }
    /// Whether the dynamic (compressible, rigid-body) structure is in use.
    pub fn is_dynamic(&self) -> bool {
        self.p.compliance.is_some()
    }
    /// Integration sub-step (s) of the dynamic structure (the tick for the reduced one).
    pub fn step_size_s(&self) -> f64 {
        if self.is_dynamic() { TICK_S / self.p.substeps as f64 } else { TICK_S }
    }

    /// A snapshot of the complete state.
    pub fn state(&self) -> PlantState {
        self.state.clone()
    }

    /// Restores a snapshot taken with [`Plant::state`] (continues bit-exactly).
    pub fn set_state(&mut self, state: &PlantState) {
        self.state = state.clone();
    }

    /// Changes the effect set and parameters in place, keeping the state (for a fit that
    /// re-runs windows with other parameters). The structure may change (`oil_compliance`).
    pub fn set_effects(&mut self, effects: &Effects) -> Result<(), PlantError> {
        effects.validate().map_err(|source| crate::config::ConfigError::Effect { effect: "*".into(), source })?;
        let p = Self::params(&self.config, &self.machine, effects)?;
        self.arm = Self::arm_params(&self.machine, &p);
        self.p = p;
        self.effects = *effects;
        self.ports_key = [f64::NAN; 5];
        Ok(())
    }

    /// Re-seeds the sensor noise.
    pub fn reseed(&mut self, seed: u64) {
        self.state.rng = Pcg64Mcg::seed_from_u64(seed);
    }

    // ------------------------------------------------------------------ initialisation

    /// Puts the plant at rest (or moving at `rates`) at `joints` with holding pressures,
    /// neutral spools, the regulator at its standby and the meters settled.
    fn settle_at(&mut self, joints: [f64; 4], rates: [f64; 4]) {
        let st = &mut self.state;
        st.joints = joints;
        st.joint_rates = rates;
        st.previous_rates = rates;
        st.swing_drive = [joints[0], rates[0]];
        st.spools = [SpoolState::at_rest(0.0); 4];
        st.compensator_opening = [self.p.comp.map_or(1.0, |c| c.min_opening); 4];
        st.oil_temperature_c = self.p.temperature_initial;
        st.time_s = 0.0;
        st.ticks = 0;
        let g = self.arm.terms(&joints, &[0.0; 4]).g;
        let ports = self.ports(&joints, joints[0]);
        for j in 0..4 {
            let (pc, pr) = self.hold_pressures(&ports, j, g[j], self.p.low_side, self.p.low_side);
            self.state.cap_pressure_pa[j] = pc;
            self.state.rod_pressure_pa[j] = pr;
        }
        let p_ls = self.p.p_ls_min;
        self.state.load_sense_pressure_pa = p_ls;
        let pump = self.pump_flow(self.state.pump_speed, 0.0);
        let target = self.regulator_target(p_ls, valve_limits::RELIEF_MIN_V, pump);
        self.state.supply_pressure_pa = target;
        self.state.relief_flow_m3s = pump;
        self.state.pilot_pressure_pa = self.pilot_target(target);
        self.state.flow_meter_m3s = pump;
    }

    /// Pressures that make port torques balance `tau` keeping the other side at `low`.
    fn hold_pressures(&self, ports: &Ports, j: usize, tau: f64, pc_prev: f64, pr_prev: f64) -> (f64, f64) {
        let (dvc, dvr) = (ports.dvc[j], ports.dvr[j]);
        let pt = self.p.p_tank;
        // τ = P_c dVc + P_r dVr. The loaded side is the one whose dV has the sign of τ.
        if tau * dvc >= 0.0 && dvc.abs() > 1e-12 {
            let pc = (tau - pr_prev * dvr) / dvc;
            if pc >= pt { (pc, pr_prev) } else { (pt, ((tau - pt * dvc) / dvr).max(pt)) }
        } else if dvr.abs() > 1e-12 {
            let pr = (tau - pc_prev * dvc) / dvr;
            if pr >= pt { (pc_prev, pr) } else { (((tau - pt * dvr) / dvc).max(pt), pt) }
        } else {
            (pc_prev, pr_prev)
        }
    }

    /// Re-initialises the plant from a measured state (multiple shooting): positions, rates,
    /// pressures, spools from the measurement; delay line, PWM hold, compensators, pilot, flow
    /// meter and pump speed consistent with `m.inputs` in steady state. Deterministic: the same
    /// measurement gives the same state (the noise generator is not touched; see [`Plant::reseed`]).
    pub fn reset_to(&mut self, m: &MeasuredState) -> Result<(), PlantError> {
        let s = &m.sensors;
        let valid = |bit: u32| s.valid & bit != 0;
        if !valid(sensor_bits::POSITION) || s.position.iter().any(|v| !v.is_finite()) {
            return Err(PlantError::Invalid {
                field: "sensors.position",
                value: f64::NAN,
                reason: "positions are required".into(),
            });
        }
        let (lo, hi) = self.machine.joint_stops();
        let mut joints = self.machine.joints_from_actuators(&s.position)?;
        for i in 0..4 {
            joints[i] = joints[i].clamp(lo[i], hi[i]);
        }
        let mut rates = self.machine.joint_rates_from_actuator_rates(&joints, &m.actuator_rates);
        for r in rates.iter_mut() {
            if !r.is_finite() {
                *r = 0.0;
            }
        }
        let keep_time = (self.state.time_s, self.state.ticks);
        let pump_speed = if m.inputs.pump_speed.is_finite() { m.inputs.pump_speed.clamp(0.0, 1.0) } else { 1.0 };
        self.state.pump_speed = pump_speed;
        self.settle_at(joints, rates);
        self.state.time_s = keep_time.0;
        self.state.ticks = keep_time.1;
        if valid(sensor_bits::CAP_PRESSURE) && valid(sensor_bits::ROD_PRESSURE) {
            for j in 0..4 {
                if s.cap_pressure_pa[j].is_finite() && s.rod_pressure_pa[j].is_finite() {
                    self.state.cap_pressure_pa[j] = s.cap_pressure_pa[j].max(CAP_MIN_PA);
                    self.state.rod_pressure_pa[j] = s.rod_pressure_pa[j].max(CAP_MIN_PA);
                }
            }
        }
        if valid(sensor_bits::SUPPLY_PRESSURE) && s.supply_pressure_pa.is_finite() {
            self.state.supply_pressure_pa = s.supply_pressure_pa.max(0.0);
            self.state.pilot_pressure_pa = self.pilot_target(self.state.supply_pressure_pa);
        }
        if valid(sensor_bits::LOAD_SENSE_PRESSURE) && s.load_sense_pressure_pa.is_finite() {
            self.state.load_sense_pressure_pa = s.load_sense_pressure_pa.max(0.0);
        }
        if valid(sensor_bits::OIL_TEMPERATURE) && s.oil_temperature_c.is_finite() {
            self.state.oil_temperature_c = s.oil_temperature_c;
        }
        if valid(sensor_bits::PUMP_FLOW) && s.pump_flow_m3s.is_finite() {
            self.state.flow_meter_m3s = s.pump_flow_m3s;
        }
        let powered = m.inputs.enable == 1;
        for i in 0..4 {
            let v = m.inputs.spool_voltage[i];
            let cmd = if powered && v.is_finite() { self.p.valves[i].spool_from_voltage(v) } else { 0.0 };
            let mut sp = SpoolState::at_rest(cmd);
            if valid(sensor_bits::SPOOL_POSITION) && s.spool_position_m[i].is_finite() {
                sp.x_m = s.spool_position_m[i];
            }
            self.state.spools[i] = sp;
        }
        // compensators at their steady opening for the measured pressures
        if let Some(c) = self.p.comp {
            for i in 0..4 {
                let x = self.p.deadband[i].apply(self.state.spools[i].x_m);
                let (k_m, k_c, dp_set) = self.meter_coefficients(i, x, c, self.temperature_gain());
                let p_in = if x >= 0.0 { self.state.cap_pressure_pa[i] } else { self.state.rod_pressure_pa[i] };
                let a = compensator_opening_required(k_m, k_c, dp_set, self.state.supply_pressure_pa - p_in);
                self.state.compensator_opening[i] = a.clamp(c.min_opening, 1.0);
            }
        }
        Ok(())
    }

    // ------------------------------------------------------------------ sub-models

    fn temperature_gain(&self) -> f64 {
        match self.p.temperature {
            Some(t) => (1.0 + t.gain_per_k * (self.state.oil_temperature_c - t.reference_c)).max(0.2),
            None => 1.0,
        }
    }

    fn pump_flow(&self, speed: f64, p_s: f64) -> f64 {
        let eta = 1.0 - self.p.pump_loss * (p_s / self.p.p_max).clamp(0.0, 1.5);
        self.p.pump_rated * speed * eta.max(0.0)
    }

    /// Regulated pressure of the main regulator before its lag, with the relief's bypass
    /// dependence applied to `relief_flow`.
    fn regulator_target(&self, p_ls: f64, relief_v: f64, relief_flow: f64) -> f64 {
        let setting = self.regulator_setting(p_ls, relief_v);
        match self.p.relief_dep {
            Some((d, _)) => d.pressure(setting, relief_flow),
            None => setting,
        }
    }

    /// The main regulator's setting (ample bypass), capped by the PVG's internal relief.
    fn regulator_setting(&self, p_ls: f64, relief_v: f64) -> f64 {
        let setting = match self.p.regulator {
            Regulator::LoadSensing => p_ls + self.p.margin,
            Regulator::ConstantRelief => self.p.constant_relief,
            Regulator::ElectroProportional => crate::config::relief_curve_eval(&self.p.relief_curve, relief_v),
        };
        setting.min(self.p.p_max)
    }

    fn pilot_target(&self, p_s: f64) -> f64 {
        match self.p.pilot {
            Some(pl) => (p_s - pl.drop_pa).clamp(0.0, self.p.pilot_set),
            None => p_s.min(self.p.pilot_set),
        }
    }

    fn spool_speed(&self) -> f64 {
        match self.p.pilot {
            Some(pl) => {
                let r = (self.state.pilot_pressure_pa / self.p.pilot_set).clamp(0.0, 1.0);
                r.powf(pl.exponent).max(pl.min_speed)
            }
            None => 1.0,
        }
    }

    /// Metering coefficient K_m(x), full compensator coefficient and the compensator's ΔP.
    #[inline]
    fn meter_coefficients(&self, i: usize, x_flow: f64, c: Compensator, tgain: f64) -> (f64, f64, f64) {
        let v = &self.p.valves[i];
        let dir = if x_flow >= 0.0 { self.p.gain[0] } else { self.p.gain[1] };
        let k_m = dir * tgain * v.orifice_coefficient(x_flow);
        let k_c = c.area_ratio * dir * tgain * v.rated_flow_m3s / v.compensator_margin_pa.sqrt();
        (k_m, k_c, c.margin_scale * v.compensator_margin_pa)
    }

    /// Port geometry at joints `q` with the swing cylinders at drive angle `theta_d`.
    #[inline]
    fn ports(&self, q: &[f64; 4], theta_d: f64) -> Ports {
        let p = &self.p;
        let v0 = p.compliance.map_or(0.0, |c| c.v_line);
        let mut o = Ports::default();
        let m = &self.memo;
        let mut sw = m.swing.get();
        if sw[0] != theta_d {
            let c = self.machine.swing_cylinders(theta_d);
            sw = [theta_d, c.length_m[0], c.length_m[1], c.dlength_dtheta[0], c.dlength_dtheta[1]];
            m.swing.set(sw);
        }
        let [_, ya, yb, da, db] = sw;
        let (ac, ar) = (p.cap_area[0], p.rod_area[0]);
        let (bc, br) = (p.cap_area[1], p.rod_area[1]);
        o.dvc[0] = ac * da - br * db;
        o.dvr[0] = -ar * da + bc * db;
        o.vol_c[0] = v0 + ac * (ya - p.y_min[0]).max(0.0) + br * (p.y_max[1] - yb).max(0.0);
        o.vol_r[0] = v0 + ar * (p.y_max[0] - ya).max(0.0) + bc * (yb - p.y_min[1]).max(0.0);
        o.dy[0] = [da, db];
        o.sensor[0] = q[0];
        let memo = |cell: &std::cell::Cell<[f64; 3]>, th: f64, f: &dyn Fn(f64) -> (f64, f64)| -> (f64, f64) {
            let v = cell.get();
            if v[0] == th {
                (v[1], v[2])
            } else {
                let (y, d) = f(th);
                cell.set([th, y, d]);
                (y, d)
            }
        };
        let (y2, d2) = memo(&m.boom, q[1], &|t| self.machine.boom_linkage().length_from_angle(t));
        let (y3, d3) = memo(&m.stick, q[2], &|t| self.machine.stick_linkage().length_from_angle(t));
        let (y4, d4) =
            memo(&m.bucket, q[3], &|t| self.machine.bucket_linkage().length_from_angle(t).unwrap_or(self.last_bucket));
        for (j, (y, d)) in [(y2, d2), (y3, d3), (y4, d4)].into_iter().enumerate() {
            let k = j + 2; // cylinder index
            let i = j + 1; // section index
            o.dvc[i] = p.cap_area[k] * d;
            o.dvr[i] = -p.rod_area[k] * d;
            o.vol_c[i] = v0 + p.cap_area[k] * (y - p.y_min[k]).max(0.0);
            o.vol_r[i] = v0 + p.rod_area[k] * (p.y_max[k] - y).max(0.0);
            o.dy[i] = [d, 0.0];
            o.sensor[i] = y;
        }
        o
    }

    /// [`Plant::ports`] of the current pose, computed once per pose.
    #[inline]
    fn current_ports(&mut self) -> Ports {
        let q = self.state.joints;
        let key = [q[0], q[1], q[2], q[3], self.state.swing_drive[0]];
        if key != self.ports_key {
            self.ports_cache = self.ports(&q, key[4]);
            self.ports_key = key;
        }
        self.ports_cache
    }

    /// Friction torque on joint section `j` at drive rate `w` and its slope.
    #[inline]
    fn friction_torque(&self, ports: &Ports, j: usize, w: f64) -> (f64, f64) {
        let Some(f) = self.p.friction else { return (0.0, 0.0) };
        let (mut t, mut d) = (0.0, 0.0);
        let cyls: &[usize] = if j == 0 { &[0, 1] } else { &[j + 1] };
        for (n, &k) in cyls.iter().enumerate() {
            let dy = ports.dy[j][n];
            let scale = self.p.cap_area[k] / self.p.boom_cap_area;
            let (fv, df) = f.force(dy * w, scale);
            t += dy * fv;
            d += dy * dy * df;
        }
        (t, d)
    }

    fn tip_and_torques(&mut self, env: &mut dyn Environment, q: &[f64; 4], qd: &[f64; 4], dt: f64) -> [f64; 4] {
        if !env.is_active() {
            self.internals.wrench = BucketWrench::ZERO;
            return [0.0; 4];
        }
        let (pose, jac) = self.machine.forward_and_jacobian(q, ControlPoint::Distal);
        let tip = TipState { pose: [pose.theta, pose.r, pose.z, pose.phi], rate: jac.task_velocity(qd) };
        let mut w = env.wrench(&tip, dt);
        if !w.is_finite() {
            self.faults.invalid_wrench += 1;
            w = BucketWrench::ZERO;
        }
        self.internals.wrench = w;
        jac.joint_torques(&w.as_array())
    }

    // ------------------------------------------------------------------ the step

    /// Advances the plant by one 1 ms tick. Returns what the sensors read and the truth; the
    /// caller stamps the headers.
    pub fn step(
        &mut self,
        inputs: &PlantInputs,
        safety_enable: bool,
        env: &mut dyn Environment,
    ) -> (SensorFrame, PlantTruth) {
        // ---- decode inputs
        let mut bad = false;
        let enable_ok = inputs.enable <= 1;
        if !enable_ok {
            self.faults.invalid_enable += 1;
            bad = true;
        }
        let powered = enable_ok && inputs.enable == 1 && safety_enable;
        let mut commands = [0.0; 4];
        let mut volts = [valve_limits::SPOOL_NEUTRAL_V; 4];
        for i in 0..4 {
            let v = inputs.spool_voltage[i];
            if v.is_finite() && (0.0..=12.0).contains(&v) {
                commands[i] = self.p.valves[i].spool_from_voltage(v);
                volts[i] = v;
            } else {
                self.faults.invalid_spool_voltage[i] += 1;
                bad = true;
                volts[i] = f64::NAN;
            }
        }
        let relief_v = if inputs.relief_voltage.is_finite()
            && (valve_limits::RELIEF_MIN_V..=valve_limits::RELIEF_MAX_V).contains(&inputs.relief_voltage)
        {
            inputs.relief_voltage
        } else {
            self.faults.invalid_relief_voltage += 1;
            bad = true;
            valve_limits::RELIEF_MIN_V
        };
        if inputs.pump_speed.is_finite() && (0.0..=1.0).contains(&inputs.pump_speed) {
            self.state.pump_speed = inputs.pump_speed;
        } else {
            self.faults.invalid_pump_speed += 1;
            bad = true;
        }
        if bad {
            self.faults.invalid_input_ticks += 1;
        }
        self.internals.valves_powered = powered;

        // ---- slow states: temperature, pilot
        if let Some(t) = self.p.temperature {
            let a = TICK_S / (t.tau_s + TICK_S);
            self.state.oil_temperature_c += a * (t.final_c - self.state.oil_temperature_c);
        }
        let tgain = self.temperature_gain();
        self.internals.temperature_gain = tgain;
        let speed = self.spool_speed();
        self.internals.spool_speed = speed;

        // ---- spools (one exact step per tick)
        let x_old: [f64; 4] = std::array::from_fn(|i| self.state.spools[i].x_m);
        for i in 0..4 {
            let was = self.state.spools[i].faulted;
            step_spool(
                &mut self.state.spools[i],
                &self.p.spool[i],
                &mut self.filters[i],
                commands[i],
                volts[i],
                powered,
                speed,
                TICK_S,
            );
            if self.state.spools[i].faulted && !was {
                self.faults.pves_faults += 1;
            }
        }
        let x_new: [f64; 4] = std::array::from_fn(|i| self.state.spools[i].x_m);

        let snapshot = self.state.clone_numeric();
        let rates_before = self.state.joint_rates;
        if self.p.compliance.is_some() {
            self.step_dynamic(&x_old, &x_new, relief_v, tgain, env);
        } else {
            self.step_reduced(&x_new, relief_v, tgain, env);
        }
        if !self.state.is_finite() {
            // Never propagate a NaN: restore the last good state at rest.
            self.faults.numeric_resets += 1;
            self.state.restore_numeric(&snapshot);
            self.state.joint_rates = [0.0; 4];
        }

        // ---- pilot line (after P_s moved)
        let target = self.pilot_target(self.state.supply_pressure_pa);
        let tau_p = self.p.pilot.map_or(0.01, |p| p.tau_s);
        self.state.pilot_pressure_pa += TICK_S / (tau_p + TICK_S) * (target - self.state.pilot_pressure_pa);

        // ---- flow meter
        let q_pump = self.internals.pump_flow_m3s;
        match self.p.meter {
            Some(m) => self.state.flow_meter_m3s += TICK_S / (m.tau_s + TICK_S) * (q_pump - self.state.flow_meter_m3s),
            None => self.state.flow_meter_m3s = q_pump,
        }
        self.state.time_s = (self.state.ticks + 1) as f64 * TICK_S;
        self.state.ticks += 1;
        self.state.previous_rates = rates_before;
        self.outputs(env)
    }

    /// Reduced structure: kinematic arm, quasi-static pressures, one step per tick.
    fn step_reduced(&mut self, x: &[f64; 4], relief_v: f64, tgain: f64, env: &mut dyn Environment) {
        let dt = TICK_S;
        let q = self.state.joints;
        let qd = self.state.joint_rates;
        let ports = self.current_ports();
        let tau_env = self.tip_and_torques(env, &q, &qd, dt);
        // load torque the actuators must supply: τ = G + [M Θ̈ + V] − τ_env (+ friction below)
        let mut tau = [0.0; 4];
        let g = self.arm.gravity(&q);
        for j in 0..4 {
            tau[j] = g[j] - tau_env[j];
        }
        let drive_rates = [self.state.swing_drive[1], qd[1], qd[2], qd[3]];
        for j in 0..4 {
            tau[j] += self.friction_torque(&ports, j, drive_rates[j]).0;
        }
        // inverse dynamics of the flow-imposed motion: reported in the pressures, not fed back
        // into the stall rule (the kinematic structure has no inertia to decelerate)
        let mut tau_inertial = [0.0; 4];
        if self.p.rigid_body {
            let terms = self.arm.terms(&q, &qd);
            let acc: [f64; 4] = std::array::from_fn(|j| (qd[j] - self.state.previous_rates[j]) / dt);
            tau_inertial[0] = terms.m11 * acc[0] + terms.v[0];
            for r in 0..3 {
                let mut s = terms.v[r + 1];
                for c in 0..3 {
                    s += terms.m_arm[r][c] * acc[c + 1];
                }
                tau_inertial[r + 1] = s;
            }
        }
        let p_s = self.state.supply_pressure_pa;
        let ceiling = match self.p.regulator {
            Regulator::LoadSensing => self.p.p_max - self.p.margin,
            _ => p_s,
        };
        let pt = self.p.p_tank;
        // demanded flows, quasi-static port pressures, stall
        let mut q_in = [0.0; 4];
        let mut dir = [0i8; 4];
        let mut p_in = [0.0; 4];
        for j in 0..4 {
            let xf = self.p.deadband[j].apply(x[j]);
            self.internals.flow_spool_m[j] = xf;
            let v = &self.p.valves[j];
            let g = if xf >= 0.0 { self.p.gain[0] } else { self.p.gain[1] };
            let qn = g * tgain * v.nominal_flow(xf);
            let (pc_prev, pr_prev) = (self.state.cap_pressure_pa[j], self.state.rod_pressure_pa[j]);
            if qn == 0.0 {
                let (pc, pr) = self.hold_pressures(&ports, j, tau[j] + tau_inertial[j], pc_prev, pr_prev);
                self.state.cap_pressure_pa[j] = pc;
                self.state.rod_pressure_pa[j] = pr;
                self.internals.stall[j] = 1.0;
                continue;
            }
            dir[j] = if qn > 0.0 { 1 } else { -1 };
            let (dv_in, dv_out) = if qn > 0.0 { (ports.dvc[j], ports.dvr[j]) } else { (ports.dvr[j], ports.dvc[j]) };
            // meter-out back pressure of the demanded flow: Q_out = Q_in |∂V_out/∂V_in| through
            // K_q(x) = Q_nom(x)/√Δp_nom, so (Q_out/K_q)² = Δp_nom (∂V_out/∂V_in)²
            let ratio = if dv_in.abs() > 1e-12 { dv_out / dv_in } else { 0.0 };
            let p_out = pt + v.compensator_margin_pa * ratio * ratio;
            let split = |tau: f64| {
                let pi = (tau - p_out * dv_out) / dv_in;
                if pi >= pt { (pi, p_out) } else { (pt, ((tau - pt * dv_in) / dv_out).max(pt)) }
            };
            p_in[j] = split(tau[j]).0;
            let (pi, po) = split(tau[j] + tau_inertial[j]);
            if qn > 0.0 {
                self.state.cap_pressure_pa[j] = pi;
                self.state.rod_pressure_pa[j] = po;
            } else {
                self.state.rod_pressure_pa[j] = pi;
                self.state.cap_pressure_pa[j] = po;
            }
            let mut qa = qn.abs();
            // compensator (effect) or the ideal V-HEnRE stall rule
            match self.p.comp {
                Some(c) if self.p.compensators => {
                    let (k_m, k_c, dp_set) = self.meter_coefficients(j, xf, c, tgain);
                    let avail = p_s - p_in[j];
                    let a_req = compensator_opening_required(k_m, k_c, dp_set, avail).clamp(c.min_opening, 1.0);
                    let a = &mut self.state.compensator_opening[j];
                    *a += dt / (c.tau_s + dt) * (a_req - *a);
                    let k = series_coefficient(k_m, k_c, *a);
                    qa = k * orifice(avail, self.p.p_tr).0.max(0.0);
                    self.internals.stall[j] = if qn != 0.0 { qa / qn.abs() } else { 1.0 };
                }
                _ if !self.p.compensators => {
                    let k = g * tgain * v.orifice_coefficient(xf);
                    qa = k * orifice(p_s - p_in[j], self.p.p_tr).0.max(0.0);
                    self.internals.stall[j] = qa / qn.abs();
                }
                _ => {
                    let s = ((ceiling - p_in[j]) / self.p.stall_band).clamp(0.0, 1.0);
                    qa *= s;
                    self.internals.stall[j] = s;
                }
            }
            q_in[j] = qa;
        }
        // pump limit: even scaling (V-HEnRE) or lowest pressure first (pump_saturation)
        let q_pump = self.pump_flow(self.state.pump_speed, p_s);
        let demand: f64 = q_in.iter().sum();
        if demand > q_pump {
            if self.p.priority_sharing {
                let mut order = [0usize, 1, 2, 3];
                order.sort_unstable_by(|a, b| p_in[*a].total_cmp(&p_in[*b]));
                let mut left = q_pump;
                for &j in &order {
                    let take = q_in[j].min(left);
                    q_in[j] = take;
                    left -= take;
                }
            } else {
                let s = if demand > 0.0 { q_pump / demand } else { 0.0 };
                for qj in q_in.iter_mut() {
                    *qj *= s;
                }
            }
        }
        let used: f64 = q_in.iter().sum();
        // kinematic motion Θ̇ = Q / (∂V_in/∂θ), leakage drift while holding
        let mut rates = [0.0; 4];
        for j in 0..4 {
            let (dv_in, dv_out) = match dir[j] {
                1 => (ports.dvc[j], ports.dvr[j]),
                -1 => (ports.dvr[j], ports.dvc[j]),
                _ => (0.0, 0.0),
            };
            if dir[j] != 0 && dv_in.abs() > 1e-12 {
                rates[j] = q_in[j] / dv_in;
                self.internals.outflow_m3s[j] = (rates[j] * dv_out).abs();
            } else {
                self.internals.outflow_m3s[j] = 0.0;
                if self.p.leak_spool > 0.0 {
                    // closed spool: the loaded port leaks to tank, the other refills from tank
                    // (anti-cavitation), so the actuator drifts at the loaded port's leak rate
                    let (pc, pr) = (self.state.cap_pressure_pa[j], self.state.rod_pressure_pa[j]);
                    let (qleak, dv) = if pc >= pr {
                        (self.p.leak_spool * (pc - pt), ports.dvc[j])
                    } else {
                        (self.p.leak_spool * (pr - pt), ports.dvr[j])
                    };
                    if dv.abs() > 1e-12 {
                        rates[j] = -qleak / dv;
                    }
                }
            }
            self.internals.inflow_m3s[j] = q_in[j];
            self.internals.actuator_flow_m3s[j] = f64::from(dir[j]) * q_in[j];
        }
        // backlash in the swing: the frame follows the drive only once the gap is closed
        let (lo, hi) = (self.p.stops_min, self.p.stops_max);
        let mut drive = self.state.swing_drive[0] + rates[0] * dt;
        let mut drive_rate = rates[0];
        if drive < lo[0] || drive > hi[0] {
            drive = drive.clamp(lo[0], hi[0]);
            drive_rate = 0.0;
        }
        let mut qn = q;
        let mut rn = rates;
        match self.p.backlash {
            Some(b) => {
                let half = 0.5 * b.gap;
                let t1 = q[0].clamp(drive - half, drive + half);
                rn[0] = (t1 - q[0]) / dt;
                qn[0] = t1;
            }
            None => {
                qn[0] = drive;
                rn[0] = drive_rate;
            }
        }
        for j in 1..4 {
            qn[j] = q[j] + rates[j] * dt;
            if qn[j] < lo[j] || qn[j] > hi[j] {
                qn[j] = qn[j].clamp(lo[j], hi[j]);
                rn[j] = (qn[j] - q[j]) / dt;
            }
        }
        self.state.swing_drive = [drive, drive_rate];
        self.state.joints = qn;
        self.state.joint_rates = rn;
        // load sensing (Eq. 4.6) and the regulator (Eq. 4.5, 4.7) as first-order lags
        let mut p_lsi = self.p.p_ls_min;
        for j in 0..4 {
            match dir[j] {
                1 => p_lsi = p_lsi.max(self.state.cap_pressure_pa[j]),
                -1 => p_lsi = p_lsi.max(self.state.rod_pressure_pa[j]),
                _ => {}
            }
        }
        self.state.load_sense_pressure_pa += dt / (self.p.tau_ls + dt) * (p_lsi - self.state.load_sense_pressure_pa);
        let bypass = (q_pump - used).max(0.0);
        if let Some((_, tau)) = self.p.relief_dep {
            self.state.relief_flow_m3s += dt / (tau + dt) * (bypass - self.state.relief_flow_m3s);
        } else {
            self.state.relief_flow_m3s = bypass;
        }
        let mut target = self.regulator_target(self.state.load_sense_pressure_pa, relief_v, self.state.relief_flow_m3s);
        if used > 0.0 {
            // without bypass the pump still pushes into the lowest receiving port
            let lowest = (0..4).filter(|&j| q_in[j] > 0.0).map(|j| p_in[j]).fold(f64::INFINITY, f64::min);
            if lowest.is_finite() && bypass <= 0.0 {
                let cap = self.regulator_setting(self.state.load_sense_pressure_pa, relief_v);
                target = target.max((lowest + self.p.margin).min(cap));
            }
        }
        self.state.supply_pressure_pa += dt / (self.p.tau_ps + dt) * (target - self.state.supply_pressure_pa);
        self.internals.pump_flow_m3s = q_pump;
        self.internals.bypass_flow_m3s = bypass;
        self.internals.regulator_target_pa = target;
        self.internals.actuator_rates = self.actuator_rates(&ports, &self.state.joint_rates.clone());
    }

    fn actuator_rates(&self, ports: &Ports, rates: &[f64; 4]) -> [f64; 4] {
        [self.state.swing_drive[1], ports.dy[1][0] * rates[1], ports.dy[2][0] * rates[2], ports.dy[3][0] * rates[3]]
    }

    /// Dynamic structure: compressible ports, supply pressure state, rigid-body arm; `substeps`
    /// fixed sub-steps per tick.
    fn step_dynamic(
        &mut self,
        x_old: &[f64; 4],
        x_new: &[f64; 4],
        relief_v: f64,
        tgain: f64,
        env: &mut dyn Environment,
    ) {
        let n = self.p.substeps;
        let h = TICK_S / n as f64;
        let comp = self.p.compliance.unwrap_or(Compliance { beta: 1e9, v_line: 1e-4, v_supply: 1e-3 });
        let beta = comp.beta;
        let pt = self.p.p_tank;
        let p_tr = self.p.p_tr;
        let (lo, hi) = (self.p.stops_min, self.p.stops_max);
        let q_pump_speed = self.state.pump_speed;
        let mut acc_in = [0.0; 4];
        let mut acc_out = [0.0; 4];
        let mut acc_pump = 0.0;
        let mut acc_relief = 0.0;
        let mut target = 0.0;
        for k in 0..n {
            let f = (k as f64 + 0.5) / n as f64;
            let q = self.state.joints;
            let qd = self.state.joint_rates;
            let theta_d = self.state.swing_drive[0];
            let wd = self.state.swing_drive[1];
            let ports = self.ports(&q, theta_d);
            let tau_env = self.tip_and_torques(env, &q, &qd, h);
            let p_s = self.state.supply_pressure_pa;
            // ---- valve flows at the current pressures
            let mut q_c = [0.0; 4]; // net flow into cap/A
            let mut q_r = [0.0; 4];
            let mut dq_c = [0.0; 4]; // ∂(net)/∂P_own (≤ 0)
            let mut dq_r = [0.0; 4];
            let mut q_valves = 0.0;
            let mut dq_valves_dps = 0.0;
            let mut p_lsi = self.p.p_ls_min;
            for j in 0..4 {
                let xs = lerp(x_old[j], x_new[j], f);
                let xf = self.p.deadband[j].apply(xs);
                self.internals.flow_spool_m[j] = xf;
                let v = &self.p.valves[j];
                let g = if xf >= 0.0 { self.p.gain[0] } else { self.p.gain[1] };
                let k_m = g * tgain * v.orifice_coefficient(xf);
                let (pc, pr) = (self.state.cap_pressure_pa[j], self.state.rod_pressure_pa[j]);
                // leakage: across the piston(s), and from each port through the spool to tank
                let cp = if j == 0 { 2.0 * self.p.leak_piston } else { self.p.leak_piston };
                let leak = cp * (pc - pr);
                q_c[j] -= leak + self.p.leak_spool * (pc - pt);
                q_r[j] += leak - self.p.leak_spool * (pr - pt);
                dq_c[j] -= cp + self.p.leak_spool;
                dq_r[j] -= cp + self.p.leak_spool;
                self.internals.actuator_flow_m3s[j] = 0.0;
                if k_m <= 0.0 {
                    // spool in the dead band: the section's LS port is drained, its
                    // compensator closes
                    if let Some(c) = self.p.comp {
                        let a = &mut self.state.compensator_opening[j];
                        *a += h / (c.tau_s + h) * (c.min_opening - *a);
                    }
                    continue;
                }
                let (p_in, p_out) = if xf > 0.0 { (pc, pr) } else { (pr, pc) };
                let avail = p_s - p_in;
                // meter-in: compensated from the supply (check valve: no back flow)
                let (qi, dqi) = if !self.p.compensators {
                    let (o, d) = orifice(avail, p_tr);
                    if o > 0.0 { (k_m * o, k_m * d) } else { (0.0, 0.0) }
                } else if let Some(c) = self.p.comp {
                    let (_, k_c, dp_set) = self.meter_coefficients(j, xf, c, tgain);
                    let a_req = compensator_opening_required(k_m, k_c, dp_set, avail).clamp(c.min_opening, 1.0);
                    let a = &mut self.state.compensator_opening[j];
                    *a += h / (c.tau_s + h) * (a_req - *a);
                    let ks = series_coefficient(k_m, k_c, *a);
                    let (o, d) = orifice(avail, p_tr);
                    if o > 0.0 { (ks * o, ks * d) } else { (0.0, 0.0) }
                } else {
                    // ideal compensator: the nominal flow, faded out over the last `fade` Pa
                    let qn = k_m * v.compensator_margin_pa.sqrt();
                    if avail >= self.p.fade {
                        (qn, 0.0)
                    } else if avail > 0.0 {
                        (qn * avail / self.p.fade, qn / self.p.fade)
                    } else {
                        (0.0, 0.0)
                    }
                };
                // meter-out to tank
                let (o, d) = orifice(p_out - pt, p_tr);
                let (qo, dqo) = (k_m * o, k_m * d);
                if xf > 0.0 {
                    q_c[j] += qi;
                    dq_c[j] -= dqi;
                    q_r[j] -= qo;
                    dq_r[j] -= dqo;
                    p_lsi = p_lsi.max(pc);
                } else {
                    q_r[j] += qi;
                    dq_r[j] -= dqi;
                    q_c[j] -= qo;
                    dq_c[j] -= dqo;
                    p_lsi = p_lsi.max(pr);
                }
                q_valves += qi;
                dq_valves_dps += dqi;
                acc_in[j] += qi / n as f64;
                acc_out[j] += qo / n as f64;
                self.internals.actuator_flow_m3s[j] = if xf > 0.0 { qi } else { -qi };
            }
            // ---- mechanics: M Θ̈ = τ_hyd − τ_f − V − G + τ_env
            let terms: DynamicsTerms = if self.p.rigid_body {
                self.arm.terms(&q, &qd)
            } else {
                let mut t = self.arm.terms(&q, &[0.0; 4]);
                for r in 0..3 {
                    for c in 0..3 {
                        if r != c {
                            t.m_arm[r][c] = 0.0;
                        }
                    }
                }
                t
            };
            let mut tau_h = [0.0; 4];
            let mut damp = [0.0; 4];
            for j in 0..4 {
                let w = if j == 0 { wd } else { qd[j] };
                let (tf, df) = self.friction_torque(&ports, j, w);
                tau_h[j] =
                    self.state.cap_pressure_pa[j] * ports.dvc[j] + self.state.rod_pressure_pa[j] * ports.dvr[j] - tf;
                damp[j] = df;
            }
            // swing: drive and frame through the backlash, or one rigid joint
            let (new_w1, new_wd);
            match self.p.backlash {
                Some(b) => {
                    let rel = theta_d - q[0];
                    let half = 0.5 * b.gap;
                    let pen = if rel > half {
                        rel - half
                    } else if rel < -half {
                        rel + half
                    } else {
                        0.0
                    };
                    let tb = if pen != 0.0 { b.k * pen + b.c * (wd - qd[0]) } else { 0.0 };
                    let cb = if pen != 0.0 { b.c } else { 0.0 };
                    let a1 = (tb - terms.v[0] + tau_env[0]) / terms.m11;
                    new_w1 = qd[0] + h * a1;
                    let ad = (tau_h[0] - tb) / b.inertia;
                    new_wd = (wd + h * ad) / (1.0 + h * (damp[0] + cb) / b.inertia);
                }
                None => {
                    let rhs = tau_h[0] - terms.v[0] + tau_env[0];
                    new_w1 = (qd[0] + h * (rhs + damp[0] * qd[0]) / terms.m11) / (1.0 + h * damp[0] / terms.m11);
                    new_wd = new_w1;
                }
            }
            // arm: (M + h D) Θ̇⁺ = M Θ̇ + h (τ − V − G + τ_env + D Θ̇)
            let mut a = terms.m_arm;
            let mut b = [0.0; 3];
            for r in 0..3 {
                a[r][r] += h * damp[r + 1];
                let mut mq = 0.0;
                for c in 0..3 {
                    mq += terms.m_arm[r][c] * qd[c + 1];
                }
                b[r] = mq
                    + h * (tau_h[r + 1] - terms.v[r + 1] - terms.g[r + 1] + tau_env[r + 1] + damp[r + 1] * qd[r + 1]);
            }
            let w_arm = solve_spd3(&a, &b).unwrap_or([qd[1], qd[2], qd[3]]);
            let mut qn = q;
            let mut rn = [new_w1, w_arm[0], w_arm[1], w_arm[2]];
            for j in 0..4 {
                qn[j] = q[j] + h * rn[j];
            }
            let mut dn = theta_d + h * new_wd;
            let mut wdn = new_wd;
            // end stops: inelastic (the drive hits the cylinder stops; the frame can overrun
            // them by the backlash gap)
            let gap = self.p.backlash.map_or(0.0, |b| b.gap);
            if qn[0] < lo[0] - gap || qn[0] > hi[0] + gap {
                qn[0] = qn[0].clamp(lo[0] - gap, hi[0] + gap);
                rn[0] = 0.0;
            }
            if self.p.backlash.is_some() {
                if dn < lo[0] || dn > hi[0] {
                    dn = dn.clamp(lo[0], hi[0]);
                    wdn = 0.0;
                }
            } else {
                dn = qn[0];
                wdn = rn[0];
            }
            for j in 1..4 {
                if qn[j] < lo[j] || qn[j] > hi[j] {
                    qn[j] = qn[j].clamp(lo[j], hi[j]);
                    rn[j] = 0.0;
                }
            }
            self.state.joints = qn;
            self.state.joint_rates = rn;
            self.state.swing_drive = [dn, wdn];
            // ---- port pressures with the new rates (linearly implicit in their own slope)
            let w_now = [wdn, rn[1], rn[2], rn[3]];
            for j in 0..4 {
                let cc = beta / ports.vol_c[j].max(1e-6);
                let cr = beta / ports.vol_r[j].max(1e-6);
                let pc = self.state.cap_pressure_pa[j];
                let pr = self.state.rod_pressure_pa[j];
                let fc = q_c[j] - ports.dvc[j] * w_now[j];
                let fr = q_r[j] - ports.dvr[j] * w_now[j];
                let pc_n = pc + h * cc * fc / (1.0 - h * cc * dq_c[j]);
                let pr_n = pr + h * cr * fr / (1.0 - h * cr * dq_r[j]);
                self.state.cap_pressure_pa[j] = pc_n.max(CAP_MIN_PA);
                self.state.rod_pressure_pa[j] = pr_n.max(CAP_MIN_PA);
            }
            // ---- load sense and supply
            let ls = &mut self.state.load_sense_pressure_pa;
            *ls = (*ls + h / self.p.tau_ls * p_lsi) / (1.0 + h / self.p.tau_ls);
            let q_pump = self.pump_flow(q_pump_speed, p_s);
            target = self.regulator_target(self.state.load_sense_pressure_pa, relief_v, self.state.relief_flow_m3s);
            let cs = beta / comp.v_supply;
            let q_bal = q_pump - q_valves;
            let p_relief = (p_s + h / self.p.tau_ps * target) / (1.0 + h / self.p.tau_ps);
            let p_closed = p_s + h * cs * q_bal / (1.0 + h * cs * dq_valves_dps);
            let p_new = p_relief.min(p_closed).max(0.0);
            let q_relief = (q_bal - (p_new - p_s) / (h * cs)).max(0.0);
            self.state.supply_pressure_pa = p_new;
            match self.p.relief_dep {
                Some((_, tau)) => self.state.relief_flow_m3s += h / (tau + h) * (q_relief - self.state.relief_flow_m3s),
                None => self.state.relief_flow_m3s = q_relief,
            }
            acc_pump += q_pump / n as f64;
            acc_relief += q_relief / n as f64;
            if k == n - 1 {
                self.internals.actuator_rates = self.actuator_rates(&ports, &rn);
            }
        }
        self.internals.inflow_m3s = acc_in;
        self.internals.outflow_m3s = acc_out;
        self.internals.pump_flow_m3s = acc_pump;
        self.internals.bypass_flow_m3s = acc_relief;
        self.internals.regulator_target_pa = target;
        self.internals.stall = [1.0; 4];
    }

    // ------------------------------------------------------------------ outputs

    fn outputs(&mut self, env: &mut dyn Environment) -> (SensorFrame, PlantTruth) {
        let ports = self.current_ports();
        let st = &self.state;
        let mut s = SensorFrame {
            position: ports.sensor,
            cap_pressure_pa: st.cap_pressure_pa,
            rod_pressure_pa: st.rod_pressure_pa,
            spool_position_m: std::array::from_fn(|i| st.spools[i].x_m),
            supply_pressure_pa: st.supply_pressure_pa,
            load_sense_pressure_pa: st.load_sense_pressure_pa,
            pump_flow_m3s: st.flow_meter_m3s,
            oil_temperature_c: st.oil_temperature_c,
            load_cell_n: [f64::NAN; 3],
            valid: sensor_bits::ALL & !sensor_bits::LOAD_CELL,
            enable_line: u32::from(self.internals.valves_powered),
            ..SensorFrame::default()
        };
        if let Some(lc) = self.load_cell(&self.state.joints, &self.internals.wrench) {
            s.load_cell_n = lc;
            s.valid |= sensor_bits::LOAD_CELL;
        }
        if let Some(m) = self.p.meter {
            let q = s.pump_flow_m3s;
            s.pump_flow_m3s = if q < m.min { 0.0 } else { q.min(m.max) };
        }
        if let Some(nz) = self.p.noise {
            let rng = &mut self.state.rng;
            let mut n = |sigma: f64| -> f64 {
                let z: f64 = StandardNormal.sample(rng);
                sigma * z
            };
            let quant = |v: f64, lo: f64, hi: f64| -> f64 {
                let lsb = (hi - lo) / nz.levels;
                (lo + ((v - lo) / lsb).round() * lsb).clamp(lo, hi)
            };
            let pmax = 34.5e6;
            s.position[0] = quant(s.position[0] + n(nz.angle), -std::f64::consts::PI, std::f64::consts::PI);
            for i in 1..4 {
                let k = i + 1;
                let (lo, hi) = (self.p.y_min[k] - 0.05, self.p.y_max[k] + 0.05);
                s.position[i] = quant(s.position[i] + n(nz.y), lo, hi);
            }
            for i in 0..4 {
                s.cap_pressure_pa[i] = quant(s.cap_pressure_pa[i] + n(nz.p), 0.0, pmax);
                s.rod_pressure_pa[i] = quant(s.rod_pressure_pa[i] + n(nz.p), 0.0, pmax);
                s.spool_position_m[i] = quant(s.spool_position_m[i] + n(nz.spool), -8e-3, 8e-3);
            }
            s.supply_pressure_pa = quant(s.supply_pressure_pa + n(nz.p), 0.0, pmax);
            s.load_sense_pressure_pa = quant(s.load_sense_pressure_pa + n(nz.p), 0.0, pmax);
            s.pump_flow_m3s = quant(s.pump_flow_m3s + n(nz.flow), 0.0, 1.0e-3);
            s.oil_temperature_c = quant(s.oil_temperature_c + n(nz.temp), -20.0, 120.0);
            if s.valid & sensor_bits::LOAD_CELL != 0 {
                for f in s.load_cell_n.iter_mut() {
                    *f = quant(*f + n(nz.force), -2.0e4, 2.0e4);
                }
            }
        }
        let w = self.internals.wrench;
        let mut t = PlantTruth {
            joint_position: self.state.joints,
            joint_velocity: self.state.joint_rates,
            bucket_force: [-w.f_r_n, -w.f_z_n, -w.tau_phi_nm],
            valves_powered: u32::from(self.internals.valves_powered),
            ..PlantTruth::default()
        };
        env.fill_truth(&mut t);
        (s, t)
    }

    /// The bucket load cells (Eq. 5.39–5.43): the 2-axis load pin at C3 and the axial force of
    /// the two-force link GH, from the quasi-static balance of the bucket (its weight, the
    /// environment wrench at the tip, the link force at G and the pin reaction at C3; bucket
    /// inertia neglected as in the thesis's load-cell reduction). Returns
    /// `[F_x, F_y, F_GH]`: the force of the bucket on the pin in the stick frame (x from O3
    /// towards O2, y = x turned clockwise) and the link force (tension > 0).
    fn load_cell(&self, q: &[f64; 4], w: &BucketWrench) -> Option<[f64; 3]> {
        // Work in the stick frame (x from O3 towards O2, y = x turned clockwise): the bucket's
        // pins, tip and centroid there depend on θ4 only (memoised); r–z vectors map with the
        // reflection A = [[−c23, −s23], [−s23, c23]] (A⁻¹ = A), under which moments change sign.
        let m = &self.memo;
        let mut b = m.load_cell.get();
        if b[0] != q[3] {
            let pins = self.machine.bucket_linkage().pins(q[3])?;
            let link = &self.machine.links[3];
            let (gx, gy) = (pins.g[0], pins.g[1]);
            let (hx, hy) = (pins.h[0] - gx, pins.h[1] - gy);
            let n = hx.hypot(hy);
            if !(n > 0.0) {
                return None;
            }
            let (s4, c4) = q[3].sin_cos();
            let (sg, cg) = (q[3] + link.centroid_gamma_rad).sin_cos();
            let a4 = self.machine.dh.a4_m;
            let l4 = link.centroid_l_m;
            b = [q[3], gx, gy, hx / n, hy / n, -a4 * c4, a4 * s4, -l4 * cg, l4 * sg];
            m.load_cell.set(b);
        }
        let [_, gx, gy, ux, uy, tx, ty, cx, cy] = b;
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let to_stick = |v: [f64; 2]| [-(v[0] * c23 + v[1] * s23), -v[0] * s23 + v[1] * c23];
        let weight = self.machine.links[3].mass_kg * henre_machine::GRAVITY_M_S2;
        let fg = to_stick([0.0, -weight]);
        let fe = to_stick([w.f_r_n, w.f_z_n]);
        let cross = |a: [f64; 2], b: [f64; 2]| a[0] * b[1] - a[1] * b[0];
        let d = cross([gx, gy], [ux, uy]);
        if d.abs() < 1e-9 {
            return None;
        }
        let f_gh = (w.tau_phi_nm - cross([cx, cy], fg) - cross([tx, ty], fe)) / d;
        // the bucket pushes on the pin with −(reaction) = link + weight + environment
        Some([f_gh * ux + fg[0] + fe[0], f_gh * uy + fg[1] + fe[1], f_gh])
    }

    /// Kinetic energy of the arm (and the swing drive behind the backlash) (J).
    pub fn kinetic_energy(&self) -> f64 {
        let mut e = self.arm.kinetic_energy(&self.state.joints, &self.state.joint_rates);
        if let Some(b) = self.p.backlash {
            e += 0.5 * b.inertia * self.state.swing_drive[1].powi(2);
        }
        e
    }

    /// Total mechanical energy KE + PE of the arm (J) (for conservation tests).
    pub fn mechanical_energy(&self) -> f64 {
        let q = &self.state.joints;
        let mut e = self.arm.kinetic_energy(q, &self.state.joint_rates) + self.arm.potential_energy(q);
        if let Some(b) = self.p.backlash {
            e += 0.5 * b.inertia * self.state.swing_drive[1].powi(2);
            let rel = self.state.swing_drive[0] - q[0];
            let half = 0.5 * b.gap;
            let pen = if rel > half {
                rel - half
            } else if rel < -half {
                rel + half
            } else {
                0.0
            };
            e += 0.5 * b.k * pen * pen;
        }
        e
    }

    /// Energy stored in the compressed oil of the work ports (J), for the dynamic structure:
    /// with dP = −β dV/V (closed port), E = −∫ P dV from the reference state
    /// (`reference` = (P0, V0) per port from [`Plant::port_reference`]).
    pub fn oil_energy(&self, reference: &[[(f64, f64); 2]; 4]) -> f64 {
        let Some(c) = self.p.compliance else { return 0.0 };
        let ports = self.ports(&self.state.joints, self.state.swing_drive[0]);
        let mut e = 0.0;
        for j in 0..4 {
            for (side, v) in [(0, ports.vol_c[j]), (1, ports.vol_r[j])] {
                let (p0, v0) = reference[j][side];
                // −∫_{V0}^{V} (P0 − β ln(v/V0)) dv
                e -= p0 * (v - v0) - c.beta * (v * (v / v0).ln() - v + v0);
            }
        }
        e
    }

    /// (pressure, volume) of every work port now: the reference for [`Plant::oil_energy`].
    pub fn port_reference(&self) -> [[(f64, f64); 2]; 4] {
        let ports = self.ports(&self.state.joints, self.state.swing_drive[0]);
        std::array::from_fn(|j| {
            [(self.state.cap_pressure_pa[j], ports.vol_c[j]), (self.state.rod_pressure_pa[j], ports.vol_r[j])]
        })
    }

    /// Sets the work-port pressures directly (tests, studies).
    pub fn set_port_pressures(&mut self, cap_pa: [f64; 4], rod_pa: [f64; 4]) {
        self.state.cap_pressure_pa = cap_pa;
        self.state.rod_pressure_pa = rod_pa;
    }

    /// The cylinder lengths `[θ1, y2, y3, y4]` of the true pose.
    pub fn actuators(&self) -> [f64; 4] {
        self.ports(&self.state.joints, self.state.swing_drive[0]).sensor
    }
}

/// The numeric part of the state that a NaN guard restores.
#[derive(Clone, Copy)]
struct NumericSnapshot {
    joints: [f64; 4],
    rates: [f64; 4],
    drive: [f64; 2],
    pc: [f64; 4],
    pr: [f64; 4],
    ps: f64,
    pls: f64,
    relief: f64,
}

impl PlantState {
    fn clone_numeric(&self) -> NumericSnapshot {
        NumericSnapshot {
            joints: self.joints,
            rates: self.joint_rates,
            drive: self.swing_drive,
            pc: self.cap_pressure_pa,
            pr: self.rod_pressure_pa,
            ps: self.supply_pressure_pa,
            pls: self.load_sense_pressure_pa,
            relief: self.relief_flow_m3s,
        }
    }

    fn restore_numeric(&mut self, s: &NumericSnapshot) {
        self.joints = s.joints;
        self.joint_rates = s.rates;
        self.swing_drive = s.drive;
        self.cap_pressure_pa = s.pc;
        self.rod_pressure_pa = s.pr;
        self.supply_pressure_pa = s.ps;
        self.load_sense_pressure_pa = s.pls;
        self.relief_flow_m3s = s.relief;
    }

    fn is_finite(&self) -> bool {
        self.joints.iter().chain(&self.joint_rates).chain(&self.swing_drive).all(|v| v.is_finite())
            && self.cap_pressure_pa.iter().chain(&self.rod_pressure_pa).all(|v| v.is_finite())
            && self.supply_pressure_pa.is_finite()
            && self.load_sense_pressure_pa.is_finite()
            && self.relief_flow_m3s.is_finite()
    }
}
