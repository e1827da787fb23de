//! The hydraulic supervisor (thesis Chapter 4, §4.3–4.4): per-cylinder velocity/flow control
//! (Fig. 4.29–4.30), the flow limiter (§4.3.3), electronic load sensing with the
//! Moving-Window-Max-Filter (§4.3.4, Eq. 4.44) and the relief-valve map, composed into one
//! [`Supervisor`] stepped at 1 kHz with [`henre_shared_types`] samples.
//!
//! Pure library: no IPC, no clock, no allocation on the cycle. The process wrapper is
//! `src/main.rs`.
//!
//! | module | what | thesis |
//! |---|---|---|
//! | [`tustin`] | second-order transfer functions, Tustin biquads | §4.4.2 |
//! | [`state_filter`] | y_f, v_f from the measured position | Eq. 4.53–4.54 |
//! | [`dead_zone`] | input dead-zone v*_dc | Eq. 4.56–4.57 |
//! | [`vel2flow`] | velocity → pump-fed flow by direction, twin swing cylinders | Fig. 4.30, Eq. 3.72 |
//! | [`compensator`] | double-lead-PI G_CQ with direction-dependent anti-windup | Eq. 4.55, Table 4.1 |
//! | [`valve_map`] | inverse dead band, Q (or Q, ΔP) → spool → PVES voltage | Fig. 4.12, Eq. 4.1 |
//! | [`flow_limiter`] | shared γ keeping Q_bypass ≥ Q_min | §4.3.3 |
//! | [`load_sense`] | P_LSi, MWMF with sub-intervals, fall-rate limit, P_sd | §4.3.4, Eq. 4.44 |
//! | [`relief_map`] | P_s(V_p, Q_bypass) fit, inverse, TOML | §4.3.4, Fig. 4.13–4.14 |
//! | [`relief_calibration`] | the V_p × Q_bypass calibration run (SensorFrame → ValveCommand) | §4.3.4, Fig. 4.13 |
//! | [`config`] | [`SupervisorConfig`], regulator modes | Table 4.1, §4.2.2 |
//! | [`supervisor`] | the composed 1 kHz [`Supervisor`] | Fig. 4.30 |
//! | [`loop_analysis`] | margins and Bode data of the velocity loop | Fig. 4.32 |

pub mod compensator;
pub mod config;
pub mod dead_zone;
pub mod flow_limiter;
pub mod load_sense;
pub mod loop_analysis;
pub mod relief_calibration;
pub mod relief_map;
pub mod state_filter;
pub mod supervisor;
pub mod tustin;
pub mod valve_map;
pub mod vel2flow;

pub use config::{RegulatorMode, SupervisorConfig, SupervisorConfigError};
pub use relief_map::{ReliefGrid, ReliefMap, ReliefPoint};
pub use supervisor::{CycleTrace, FaultCounts, Supervisor, SupervisorError};
