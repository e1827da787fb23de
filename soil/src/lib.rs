//! The soil: DiMaio impedance soil model on the bucket (Eq. 6.2–6.10), trench profile, bucket
//! fill, pile, buried objects (thesis §6.2–6.3, SPEC §6).
//!
//! A pure model with no dependency on the plant: the plant calls [`Soil::step`] every step with
//! the bucket tip's cylindrical task-space state ([`TipKinematics`]: θ, r, z, φ and rates) and
//! applies the returned [`SoilWrench`] (force and torque on the bucket at its tip, split into
//! soil and object parts) to the bucket. The load-cell measurement (Eq. 5.39–5.43) needs the
//! bucket linkage and is the plant's: the wrench (point of application = tip) is all it needs.
//!
//! - [`dimaio`]: damping, stiffness about a low-passed stiffness centre, shear-off, the
//!   accumulation factor λ (Eq. 6.2–6.10).
//! - [`profile`]: the 256-bin trench profile along r, cut by the tip, refilled by spills; the
//!   256 × u8 export of Appendix D.
//! - [`objects`]: buried planes (120 000 N/m contact, §7.3.4), contact episodes for the study
//!   metrics (SPEC §7.1), seeded random placement.
//! - [`Soil`]: all of it stepped together, with the bucket fill V_load, dumping and the pile, so
//!   that removed = bucket + pile at all times.
//!
//! Parameter choices and their reasoning: `docs/soil.md`.
//!
//! ```
//! use henre_machine::Machine;
//! use henre_soil::{Soil, SoilConfig, TipKinematics};
//! // the soil's physics from its config, the bucket (width, capacity, heel) from the machine file
//! let mut soil = Soil::new(&SoilConfig::default(), &Machine::jd47()).unwrap();
//! // Tip 10 cm below the ground (z = −0.356 m), pushed down at 0.1 m/s.
//! let tip = TipKinematics::new([0.0, 2.0, -0.456, 2.0], [0.0, 0.0, -0.1, 0.0]);
//! let w = soil.step(&tip, 1e-3);
//! assert!(w.in_soil && w.total().f_z_n > 0.0);
//! ```

pub mod config;
pub mod dimaio;
pub mod objects;
pub mod profile;
mod soil;
mod types;

/// Bins of the trench profile (the thesis stored 256 × u8).
pub const PROFILE_BINS: usize = 256;

pub use config::{
    BuriedPlaneConfig, DumpConfig, GroundConfig, ImpedanceConfig, MAX_OBJECTS, ObjectsConfig, SoilConfig, SoilError,
};
pub use dimaio::{StiffnessCentre, accumulation_lambda, bucket_axes};
/// The bucket geometry the soil uses, from the machine file (`henre-machine`).
pub use henre_machine::BucketGeometry;
pub use objects::{BuriedPlane, ContactEpisode, EPISODE_LOG_LEN, ObjectContactStats, PlacementRegion, random_planes};
pub use profile::TrenchProfile;
pub use soil::{MAX_STEP_S, Soil};
pub use types::{SoilWrench, TipKinematics, Wrench};
