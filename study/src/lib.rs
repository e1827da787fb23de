//! Studies of issue 7 that need the whole in-process chain (`henre-closed-loop`) together with
//! the force crate, the soil and the simulated operator: kept out of the libraries they use so
//! that none of those depends on the plant or on each other.
//!
//! | module | what | thesis |
//! |---|---|---|
//! | [`identify`] | identification runs on a plant, sequential/concurrent LLS vs truth, F̂_e vs load cell while digging | Ch. 5, Tables 5.1–5.2, Fig. 5.7–5.8 |
//! | [`dig`] | the human-factors study: simulated operator digs a trench with a buried object per controller (full/half/off) | §7.3, Tables 7.4–7.6 |
//! | [`trench_metrics`] | the per-tick metrics of one trench, shared by the in-process trial and `henre dig` through the processes | Tables 7.4–7.6 |
//! | [`dig_processes`] | one trench through the multi-process system (lockstep): deployment, launch, metrics from the recording | §7.3 |

pub mod dig;
pub mod dig_processes;
pub mod identify;
pub mod trench_metrics;
