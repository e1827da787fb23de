//! Sim-to-real gap diagnosis (DESIGN §4, SPEC §9, issue 8): where a simulator disagrees with a
//! machine's log, which unmodelled effect of the plant's effect library causes it, and how far
//! adding it shrinks the gap on held-out data.
//!
//! | module | what |
//! |---|---|
//! | [`data`] | CSV / MCAP log → [`data::Trace`] on the 1 ms tick grid; checks, exclusions, channels |
//! | [`replay`] | open-loop multiple-shooting replay, residuals, command → measurement offset |
//! | [`regime`] | operating regime of each row and actuator |
//! | [`diagnose`] | localise (channel × regime × time) and attribute (fit, held-out rank, greedy selection, verdict) |
//! | [`closed`] | closed-loop replay of the logged references through the same supervisor |
//! | [`report`] | Markdown report with plots |
//! | [`synth`] | synthetic withheld-effect logs (closed loop) and their truth file |
//! | [`evaluate`] | blind evaluation over random cases |
//!
//! Method and criteria: `docs/gap.md`.

// `!(a > b)` is deliberate: a NaN takes the safe branch. Index loops mirror the per-channel and
// per-actuator arrays.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop, clippy::too_many_arguments)]

pub mod closed;
pub mod data;
pub mod diagnose;
pub mod evaluate;
pub mod regime;
pub mod replay;
pub mod report;
pub mod synth;

pub use data::{Trace, load};
pub use diagnose::{Data, DiagnoseOptions, Diagnosis, OffsetMode, Verdict, diagnose};

/// Errors of the gap diagnosis.
#[derive(Debug, thiserror::Error)]
pub enum GapError {
    #[error("log: {0}")]
    Log(String),
    #[error("input: {0}")]
    Input(String),
    #[error("simulator: {0}")]
    Sim(String),
    #[error("io: {0}")]
    Io(String),
    #[error("plot: {0}")]
    Plot(String),
}
