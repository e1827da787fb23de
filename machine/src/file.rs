//! The machine-file schema (`deploy/machines/*.toml`): plain serde structs with
//! `deny_unknown_fields`, in the units of the file (angles in degrees, pressures in MPa, flows in
//! L/min, spool in mm). [`crate::Machine::from_toml_str`] converts them to SI and validates.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MachineFile {
    pub name: String,
    pub dh: DhFile,
    pub limits: LimitsFile,
    pub linkage: LinkageFile,
    pub cylinders: CylindersFile,
    pub links: LinksFile,
    pub bucket: BucketFile,
    pub hydraulics: HydraulicsFile,
    pub valves: ValvesFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DhFile {
    pub a1_m: f64,
    pub a2_m: f64,
    pub a3_m: f64,
    pub a4_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LimitsFile {
    pub swing_min_deg: f64,
    pub swing_max_deg: f64,
    pub boom_min_deg: f64,
    pub boom_max_deg: f64,
    pub stick_min_deg: f64,
    pub stick_max_deg: f64,
    pub bucket_min_deg: f64,
    pub bucket_max_deg: f64,
    pub r_min_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LinkageFile {
    pub swing: SwingFile,
    pub boom: BoomFile,
    pub stick: StickFile,
    pub bucket: BucketLinkageFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SwingFile {
    pub r0k_m: f64,
    pub r0j_m: f64,
    pub theta_k0j_a_deg: f64,
    pub theta_k0j_b_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BoomFile {
    pub r1a_m: f64,
    pub r1b_m: f64,
    pub theta_01a_deg: f64,
    pub theta_b12_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StickFile {
    pub r2c_m: f64,
    pub r2d_m: f64,
    pub theta_12c_deg: f64,
    pub theta_d23_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BucketLinkageFile {
    pub r_ef_m: f64,
    pub r_fh_m: f64,
    pub r_hg_m: f64,
    pub r_3g_m: f64,
    pub r_3i_m: f64,
    pub r_fi_m: f64,
    pub alpha_deg: f64,
    pub theta_g34_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CylinderFile {
    pub bore_m: f64,
    pub rod_m: f64,
    pub min_length_m: f64,
    pub max_length_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CylindersFile {
    pub swing_a: CylinderFile,
    pub swing_b: CylinderFile,
    pub boom: CylinderFile,
    pub stick: CylinderFile,
    pub bucket: CylinderFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LinkFile {
    pub mass_kg: f64,
    pub centroid_l_m: f64,
    pub centroid_gamma_deg: f64,
    pub inertia_kgm2: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LinksFile {
    pub swing: LinkFile,
    pub boom: LinkFile,
    pub stick: LinkFile,
    pub bucket: LinkFile,
}

/// `[bucket]`: the bucket's own geometry (the tip O4 is at a4 = `dh.a4_m` from the bucket pin
/// O3). `capacity_m3` and `heel_in_chord_m` were added after the first machine files; a file
/// without them gets the JD 47 bucket's values ([`crate::BucketGeometry::JD47_CAPACITY_M3`],
/// [`crate::BucketGeometry::JD47_HEEL_IN_CHORD_M`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BucketFile {
    pub width_m: f64,
    #[serde(default = "jd47_capacity")]
    pub capacity_m3: f64,
    #[serde(default = "jd47_heel")]
    pub heel_in_chord_m: [f64; 2],
}

fn jd47_capacity() -> f64 {
    crate::BucketGeometry::JD47_CAPACITY_M3
}

fn jd47_heel() -> [f64; 2] {
    crate::BucketGeometry::JD47_HEEL_IN_CHORD_M
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct HydraulicsFile {
    pub pump_flow_rated_lpm: f64,
    pub pump_flow_idle_lpm: f64,
    pub max_pressure_mpa: f64,
    pub stock_relief_mpa: f64,
    pub ls_margin_mpa: f64,
    pub tau_ls_s: f64,
    pub tau_ps_s: f64,
    pub pilot_pressure_mpa: f64,
    pub standby_pressure_mpa: f64,
    pub relief_voltage_min_v: f64,
    pub relief_voltage_max_v: f64,
    pub relief_regulating_flow_lpm: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ValveFile {
    pub supply_voltage_v: f64,
    pub neutral_fraction: f64,
    pub full_retract_fraction: f64,
    pub full_extend_fraction: f64,
    pub fault_low_fraction: f64,
    pub fault_high_fraction: f64,
    pub fault_delay_s: f64,
    pub spool_travel_mm: f64,
    pub dead_band_mm: f64,
    pub rated_flow_lpm: f64,
    pub compensator_margin_mpa: f64,
    pub omega_n_rad_s: f64,
    pub zeta: f64,
    pub delay_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ValvesFile {
    pub swing: ValveFile,
    pub boom: ValveFile,
    pub stick: ValveFile,
    pub bucket: ValveFile,
}
