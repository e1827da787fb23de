//! The coordinated-motion planner (thesis §3.2.4, §4.4.4, §7.1): the operator's task-space
//! command → constrained inverse kinematics in the loop → cylinder-space command for the
//! supervisor, and the virtual-coupling feedback for the operator.
//!
//! Pure library (no IPC, no clock, no allocation on the cycle); the process wrapper is
//! `src/main.rs`.
//!
//! | module | what | thesis |
//! |---|---|---|
//! | [`config`] | [`PlannerConfig`]: IK method and budget, cylinder law, sync speed, k_h | §3.2.4, Eq. 7.2 |
//! | [`planner`] | the 1 kHz [`Planner`] pipeline: measure, interpret, synchronise, (fixtures), constrain, (shaping), cylinder space, coupling | Eq. 3.47–3.65, 4.49, 7.2 |
//!
//! Impedance shaping (Eq. 7.9–7.11), virtual fixtures (§7.4), the pressure-based bucket force
//! estimate (Ch. 5) and passivity (§7.5) come with issue 7; their places in the pipeline are
//! marked in [`planner`].

pub mod config;
pub mod planner;

pub use config::{CylinderLaw, GradientConfig, IkMethod, PlannerConfig, PlannerConfigError};
pub use planner::{Planner, PlannerError, PlannerFaults, PlannerState, PlannerTrace};
