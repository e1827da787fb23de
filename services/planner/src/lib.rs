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
//! | [`planner`] | the 1 kHz [`Planner`] pipeline: measure + force estimate, interpret, synchronise, fixtures, constrain, shaping, cylinder space, coupling (+ feed-forward, saturation) | Eq. 3.47–3.65, 4.49, 5.36–5.38, 7.2, 7.5 |
//! | [`shaping`] | impedance shaping: stall curve, β for (r, z) and φ, controllers full/half/off | Eq. 7.9–7.11 |
//! | [`fixtures`] | virtual fixtures: trench depth/grade, known-object keep-out discs | §7.4, Fig. 7.15 |
//!
//! Passivity (§7.5): β1 (human port) acts on the haptic side (`henre-haptic`); the planner runs
//! the same `henre_haptic::passivity::PassivityObserver` on the environment port (cylinder or
//! end-effector power, [`EnvPassivityConfig`]) and applies β2 to the rod speed commands.

pub mod config;
pub mod fixtures;
pub mod planner;
pub mod shaping;

pub use config::{
    CouplingTarget, CylinderLaw, EnvPassivityConfig, GradientConfig, IkMethod, PassivityPort, PlannerConfig,
    PlannerConfigError,
};
pub use fixtures::{FixtureConfig, ObjectFixture, TrenchFixture};
pub use planner::{Planner, PlannerError, PlannerFaults, PlannerState, PlannerTrace, saturate_coupling};
pub use shaping::{ControllerChoice, ForceSource, ShapingConfig, beta, shaping_factors, stall_force};
