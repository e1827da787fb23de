//! The simulated plant: the reduced virtual backhoe (V-HEnRE, thesis §6.1) and a high-fidelity
//! hydraulic backhoe built from the same code with every phenomenon beyond the reduced model
//! as a named, switchable, parameterised **effect** ([`effects`]), plus the open-loop batch
//! runner ([`runner`], [`scenario`]).
//!
//! - [`Plant`] — `Plant::new(&PlantConfig, &Machine, seed)`, then
//!   `plant.step(&PlantInputs, safety_enable, &mut dyn Environment) -> (SensorFrame, PlantTruth)`
//!   once per 1 ms tick (headers are stamped by the caller). [`Plant::state`] /
//!   [`Plant::set_state`] snapshot and restore everything; [`Plant::reset_to`] re-initialises
//!   from a measured state (multiple shooting); [`Plant::set_effects`] swaps effect parameters
//!   in place (fitting).
//! - [`PlantConfig`] — fidelity (`reduced` = no effect, `hifi` = every effect), per-effect
//!   overrides, regulator hardware, relief-valve truth curve, initial state, sub-steps.
//! - [`Environment`] — what pushes on the bucket: [`TipState`] in, [`BucketWrench`] out
//!   ([`NoEnvironment`], [`StiffWall`] for tests; the soil crate plugs in here).
//! - [`dynamics`] — rigid-body M(Θ), V(Θ, Θ̇), G(Θ) (Appendix B), [`spool`] — PVES stage
//!   (Eq. 4.4), [`hydraulics`] — orifice, compensator, relief pieces.
//!
//! The model and its step sizes are described in `docs/plant.md`.

// `!(a > b)` is deliberate throughout: a NaN takes the safe branch. Index loops over the
// fixed arrays of four mirror the thesis's per-joint equations.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod config;
pub mod dig;
pub mod dynamics;
pub mod effects;
pub mod environment;
pub mod hydraulics;
pub mod plant;
pub mod runner;
pub mod scenario;
pub mod spool;

/// The soil crate (DiMaio soil, trench, buried objects), re-exported for the plant's users.
pub use henre_soil as soil;

pub use config::{ConfigError, Fidelity, PlantConfig, Regulator};
pub use effects::{EffectError, EffectId, EffectSpec, Effects, ParamSpec, REGISTRY};
pub use environment::{BucketWrench, Environment, NoEnvironment, StiffWall, TipState};
pub use plant::{FaultCounters, Internals, MeasuredState, Plant, PlantError, PlantState, TICK_S};
