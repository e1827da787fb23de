//! In-process closed loop: command source → planner → supervisor → valve-io gate → plant →
//! sensor frame, at 1 kHz, for batch scenarios and studies; deterministic for a seed.
//!
//! The same components as the multi-process system, stamped as the processes would stamp
//! them, so a batch log compares with a lockstep multi-process recording (ARCHITECTURE.md).
//!
//! | module | what | thesis |
//! |---|---|---|
//! | [`chain`] | [`ClosedLoop`]: one tick of the whole chain, stamping like lockstep | DESIGN §1–2 |
//! | [`source`] | [`CommandSource`] trait; Elbow/Arc minimum-jerk paths; single-cylinder profiles | SPEC §4, Fig. 4.33–4.35 |
//! | [`time_scaling`] | [`time_scaling::TimeScaledPath`]: a path slowed to the flow the limiter leaves (dτ = σ dt) | §4.3.3 |
//! | [`run`] | [`run::run`]: (config, seed, source, environment) → CSV log + figures + metrics | — |
//! | [`metrics`] | envelopes, P_s range and spectrum, γ, direction, rest limit cycle | Fig. 4.11, 4.19, 4.34, 4.36–4.37 |
//! | [`plots`] | figures laid out like the thesis's | Fig. 4.11, 4.15–4.23, 4.34–4.37 |
//! | [`scenario`] | the named scenarios of issue 5 | §4.3–4.4 |
//! | [`calibrate`] | the relief-valve calibration sweep through the valve-io gate | §4.3.4, Fig. 4.13–4.14 |

pub mod calibrate;
pub mod chain;
pub mod metrics;
pub mod plots;
pub mod run;
pub mod scenario;
pub mod source;
pub mod time_scaling;

pub use chain::{ClosedLoop, LoopConfig, LoopError, LoopFaults, TickSamples};
pub use metrics::{Metrics, Sample, SpectralPeak};
pub use run::{RunError, RunOptions, RunOutcome};
pub use scenario::{Controller, RegulatorChoice, ScenarioRequest};
pub use source::{CommandSource, CylinderProfile, CylinderSource, SourceCommand, TaskPath};
