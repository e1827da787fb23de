//! The run log: what a run recorded, in two formats. `csv` is the documented column format that
//! the batch runner writes, `henre log export` produces and the gap diagnosis reads (also from a
//! user's own machine); `mcap` records the IPC topics at full rate (opens in Foxglove).

pub mod csv;
pub mod mcap;
