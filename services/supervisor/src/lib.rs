//! The hydraulic supervisor (thesis Chapter 4, §4.3–4.4): per-cylinder velocity/flow control
//! (Fig. 4.29–4.30), the flow limiter (§4.3.3), electronic load sensing with the
//! Moving-Window-Max-Filter (§4.3.4, Eq. 4.44) and the relief-valve map, composed into one
//! [`Supervisor`] stepped at 1 kHz with [`henre_shared_types`] samples.
//!
//! Pure library: no IPC, no clock, no allocation on the cycle. The process wrapper is
//! `src/main.rs`.

pub mod compensator;
pub mod config;
pub mod dead_zone;
pub mod flow_limiter;
pub mod load_sense;
pub mod loop_analysis;
pub mod relief_map;
pub mod state_filter;
pub mod supervisor;
pub mod tustin;
pub mod valve_map;
pub mod vel2flow;

pub use config::{RegulatorMode, SupervisorConfig, SupervisorConfigError};
pub use relief_map::{ReliefGrid, ReliefMap, ReliefPoint};
pub use supervisor::{CycleTrace, FaultCounts, Supervisor, SupervisorError};
