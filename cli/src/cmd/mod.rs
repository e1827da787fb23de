//! One module per `henre` subcommand.
pub mod kin;
pub mod sim;
pub mod sim_closed;
pub mod analyze;
pub mod calibrate;
pub mod identify;
pub mod up;
pub mod demo;
pub mod bench;
pub mod dig;
pub mod gap;
pub mod log;
