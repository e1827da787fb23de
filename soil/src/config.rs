//! The soil configuration (TOML via serde, then [`SoilConfig::validate`]): the soil's own
//! physics — DiMaio impedance, ground/trench, dumping, buried objects.
//!
//! Every value is SI. The defaults are the parameter set argued for in `docs/soil.md`
//! (the thesis gives none of them; SPEC §6 gives orders of magnitude); `config/default.toml`
//! in this crate spells the same set out as a file.
//!
//! The bucket's geometry (width, capacity, heel, a4) is **not** here: it is the machine's, from
//! the machine file's `[bucket]` section and `dh.a4_m` ([`henre_machine::BucketGeometry`]), and
//! [`crate::Soil::new`] takes it from the [`henre_machine::Machine`] it is given. A soil config
//! that still has a `[bucket]` table (the old schema) is rejected by [`SoilConfig::validate`]
//! with [`SoilError::MovedToMachine`] naming the field — never silently used or ignored.

use serde::{Deserialize, Serialize};

use crate::PROFILE_BINS;

/// Most buried planes one soil can hold (the thesis study used three per trench).
pub const MAX_OBJECTS: usize = 16;

/// A configuration value outside its allowed range, or a file that does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SoilError {
    /// A field is outside its allowed range (or not finite).
    #[error("soil config: {field} = {value} is outside the allowed range {range}")]
    OutOfRange {
        /// Dotted path of the field, e.g. `impedance.t_rt_s`.
        field: String,
        /// The offending value as written.
        value: String,
        /// The allowed range in words.
        range: String,
    },
    /// The TOML text does not parse into a [`SoilConfig`] (unknown field, wrong type, …).
    #[error("soil config does not parse: {0}")]
    Parse(String),
    /// The soil config sets bucket geometry, which moved to the machine file.
    #[error(
        "soil config: `{field}` is bucket geometry, which moved to the machine file ({to} in \
         deploy/machines/*.toml); remove it from the soil config — the soil takes its bucket from \
         the machine it is built with"
    )]
    MovedToMachine {
        /// Dotted path of the field in the soil config, e.g. `bucket.width_m`.
        field: String,
        /// Where it lives in the machine file, e.g. `[bucket] width_m`.
        to: String,
    },
    /// The machine's bucket geometry is not usable (a [`henre_machine::Machine`] whose public
    /// `bucket` was changed after loading without [`henre_machine::Machine::with_bucket`]).
    #[error("soil: the machine's bucket: {0}")]
    Bucket(henre_machine::MachineError),
}

fn check(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), SoilError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(SoilError::OutOfRange {
            field: field.to_owned(),
            value: format!("{value}"),
            range: format!("[{lo}, {hi}]"),
        })
    }
}

/// Everything the soil needs besides the bucket (which is the machine's): DiMaio impedance,
/// ground/trench, dumping, buried objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SoilConfig {
    /// DiMaio impedance parameters (Eq. 6.2–6.10).
    pub impedance: ImpedanceConfig,
    /// Ground surface, trench sector and the 256-bin profile along r.
    pub ground: GroundConfig,
    /// When and how fast the bucket's soil leaves it.
    pub dump: DumpConfig,
    /// Buried planes and their contact law.
    pub objects: ObjectsConfig,
    /// A `[bucket]` table of the old schema, kept only so that [`SoilConfig::validate`] can name
    /// its fields as moved to the machine file; never used. Not written back out.
    #[serde(rename = "bucket", skip_serializing_if = "Option::is_none")]
    moved_bucket: Option<toml::Table>,
}

/// Where each field of the old soil `[bucket]` table lives in the machine file.
fn machine_home(key: &str) -> &'static str {
    match key {
        "width_m" => "`[bucket] width_m`",
        "capacity_m3" => "`[bucket] capacity_m3`",
        "heel_in_chord_m" => "`[bucket] heel_in_chord_m`",
        "a4_m" => "`[dh] a4_m`",
        _ => "the `[bucket]` section",
    }
}

/// DiMaio impedance parameters (SPEC §6, thesis Eq. 6.2–6.10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImpedanceConfig {
    /// δ of Eq. 6.2, α = φ − π + δ (rad). Thesis: 0.425 rad = 24.3°.
    pub delta_rad: f64,
    /// Translational stiffness k about the stiffness centre (N/m), Eq. 6.5.
    pub stiffness_n_per_m: f64,
    /// Rotational stiffness k_α about the centre angle α_c (N·m/rad), Eq. 6.6.
    pub rot_stiffness_nm_per_rad: f64,
    /// Tangential damping per unit cutting area b_to (N·s/m per m² = N·s/m³), Eq. 6.3.
    pub damping_t_ns_per_m3: f64,
    /// Normal damping per unit cutting area b_no (N·s/m³), Eq. 6.3.
    pub damping_n_ns_per_m3: f64,
    /// Rotational damping per unit cutting area b_αo (N·m·s/rad per m²), Eq. 6.4.
    pub damping_alpha_nms_per_m2: f64,
    /// Sideways (swing-direction) damping per unit cutting area (N·s/m³). Not in the thesis's
    /// planar model; ours, so a bucket swung while buried meets resistance. 0 disables it.
    pub damping_swing_ns_per_m3: f64,
    /// Soil shear strength S (Pa) in the shear-off test f_n ≥ S·w·d_p, Eq. 6.7.
    pub shear_strength_pa: f64,
    /// Tangential time constant T_rt of the stiffness-centre low-pass (s), Eq. 6.8–6.9.
    pub t_rt_s: f64,
    /// Normal time constant T_rn (s), Eq. 6.8–6.9; must be ≥ T_rt.
    pub t_rn_s: f64,
    /// Time constant of the centre angle α_c (s). The thesis does not say how α_c moves; ours:
    /// the same low-pass as the position, reset at shear-off.
    pub t_alpha_s: f64,
}

impl Default for ImpedanceConfig {
    fn default() -> Self {
        Self {
            delta_rad: 0.425,
            stiffness_n_per_m: 1.0e5,
            rot_stiffness_nm_per_rad: 8.0e3,
            damping_t_ns_per_m3: 3.0e4,
            damping_n_ns_per_m3: 6.0e4,
            damping_alpha_nms_per_m2: 5.0e3,
            damping_swing_ns_per_m3: 6.0e4,
            shear_strength_pa: 4.0e4,
            t_rt_s: 0.1,
            t_rn_s: 0.3,
            t_alpha_s: 0.2,
        }
    }
}

/// The ground: a surface profile along r within a trench sector of swing angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// Height of the flat initial ground surface in task space (m); z = 0 is the boom pin,
    /// 14 in above the ground (SPEC §1), so −0.356 m.
    pub surface_z_m: f64,
    /// Optional explicit initial surface heights (m), exactly 256 values, bin 0 at `r_start_m`.
    /// Overrides `surface_z_m`.
    pub initial_surface_z_m: Option<Vec<f64>>,
    /// Radius where the 256-bin profile starts (m).
    pub r_start_m: f64,
    /// Radius where it ends (m).
    pub r_end_m: f64,
    /// Swing angle θ of the trench centre line (rad).
    pub trench_swing_rad: f64,
    /// Half width of the trench sector in swing angle (rad): soil (and buried objects) exist for
    /// |θ − θ_trench| ≤ this; outside it the bucket is in free air (the pile side).
    pub trench_half_angle_rad: f64,
    /// Dug depth that maps to 255 in the 256 × u8 export (m): the machine's 7 ft 7 in.
    pub depth_full_scale_m: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            surface_z_m: -0.356,
            initial_surface_z_m: None,
            r_start_m: 0.9,
            r_end_m: 3.0,
            trench_swing_rad: 0.0,
            trench_half_angle_rad: 0.25,
            depth_full_scale_m: 2.311,
        }
    }
}

/// Dumping: the bucket's soil leaves when the bucket is curled open out of the soil.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DumpConfig {
    /// The bucket spills when its opening faces this far down: cos φ ≤ cos(`phi_open_rad`),
    /// i.e. |φ| (folded into [0, π]) ≥ this angle (rad). φ = π/2 is the chord vertical
    /// (bucket hanging); larger is curled open.
    pub phi_open_rad: f64,
    /// Time to empty a full bucket (s); the spill rate is V_max / this.
    pub time_s: f64,
    /// Spilled over the trench sector, the soil falls back onto the profile over ± this
    /// distance around the tip (m). Outside the trench sector it goes to the pile.
    pub spill_half_width_m: f64,
}

impl Default for DumpConfig {
    fn default() -> Self {
        Self { phi_open_rad: 2.2, time_s: 0.8, spill_half_width_m: 0.25 }
    }
}

/// Buried objects: planes of limited extent, a stiff contact on the bucket.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectsConfig {
    /// Contact stiffness (N/m): 120 000 N/m, the backhoe against a concrete floor (§7.3.4),
    /// lumped into the object.
    pub stiffness_n_per_m: f64,
    /// Hunt–Crossley damping, force = k δ + c δ δ̇ (N·s/m²). Zero at first touch, so no jump.
    pub damping_ns_per_m2: f64,
    /// A contact episode ends after this long without contact (s), so a chattering touch
    /// counts as one hit.
    pub episode_gap_s: f64,
    /// The planes.
    pub planes: Vec<BuriedPlaneConfig>,
}

impl Default for ObjectsConfig {
    fn default() -> Self {
        Self { stiffness_n_per_m: 1.2e5, damping_ns_per_m2: 1.0e5, episode_gap_s: 0.05, planes: Vec::new() }
    }
}

/// One buried plane: a slab in the swing plane, given by the centre of its top face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuriedPlaneConfig {
    /// Radius of the centre of the top face (m).
    pub r_m: f64,
    /// Depth of that centre below the initial surface there (m).
    pub depth_m: f64,
    /// Inclination of the plane from horizontal (rad), positive rising with r; ±π/2 vertical.
    pub angle_rad: f64,
    /// Extent along the plane (m).
    pub length_m: f64,
    /// Thickness below the top face (m).
    #[serde(default = "default_thickness")]
    pub thickness_m: f64,
}

fn default_thickness() -> f64 {
    0.1
}

impl SoilConfig {
    /// Parse TOML text and validate it.
    pub fn from_toml_str(text: &str) -> Result<Self, SoilError> {
        let cfg: SoilConfig = toml::from_str(text).map_err(|e| SoilError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every field against its allowed range; the error names the field and the range.
    /// A config with a `[bucket]` table is rejected with [`SoilError::MovedToMachine`].
    pub fn validate(&self) -> Result<(), SoilError> {
        if let Some(b) = &self.moved_bucket {
            let (field, to) = match b.keys().next() {
                Some(k) => (format!("bucket.{k}"), machine_home(k)),
                None => ("bucket".to_owned(), "the `[bucket]` section"),
            };
            return Err(SoilError::MovedToMachine { field, to: to.to_owned() });
        }

        let i = &self.impedance;
        check("impedance.delta_rad", i.delta_rad, -std::f64::consts::PI, std::f64::consts::PI)?;
        check("impedance.stiffness_n_per_m", i.stiffness_n_per_m, 1e3, 1e7)?;
        check("impedance.rot_stiffness_nm_per_rad", i.rot_stiffness_nm_per_rad, 0.0, 1e6)?;
        check("impedance.damping_t_ns_per_m3", i.damping_t_ns_per_m3, 0.0, 1e7)?;
        check("impedance.damping_n_ns_per_m3", i.damping_n_ns_per_m3, 0.0, 1e7)?;
        check("impedance.damping_alpha_nms_per_m2", i.damping_alpha_nms_per_m2, 0.0, 1e6)?;
        check("impedance.damping_swing_ns_per_m3", i.damping_swing_ns_per_m3, 0.0, 1e7)?;
        check("impedance.shear_strength_pa", i.shear_strength_pa, 1e2, 1e7)?;
        check("impedance.t_rt_s", i.t_rt_s, 1e-3, 100.0)?;
        check("impedance.t_rn_s", i.t_rn_s, i.t_rt_s.max(1e-3), 100.0).map_err(|_| SoilError::OutOfRange {
            field: "impedance.t_rn_s".into(),
            value: format!("{}", i.t_rn_s),
            range: format!("[impedance.t_rt_s = {}, 100] (T_rt ≤ T_rn, Eq. 6.8)", i.t_rt_s),
        })?;
        check("impedance.t_alpha_s", i.t_alpha_s, 1e-3, 100.0)?;

        let g = &self.ground;
        check("ground.surface_z_m", g.surface_z_m, -3.0, 1.0)?;
        check("ground.r_start_m", g.r_start_m, 0.0, 5.0)?;
        check("ground.r_end_m", g.r_end_m, g.r_start_m + 0.5, 10.0)?;
        check("ground.trench_swing_rad", g.trench_swing_rad, -std::f64::consts::PI, std::f64::consts::PI)?;
        check("ground.trench_half_angle_rad", g.trench_half_angle_rad, 1e-3, std::f64::consts::PI)?;
        check("ground.depth_full_scale_m", g.depth_full_scale_m, 0.1, 10.0)?;
        if let Some(h) = &g.initial_surface_z_m {
            if h.len() != PROFILE_BINS {
                return Err(SoilError::OutOfRange {
                    field: "ground.initial_surface_z_m".into(),
                    value: format!("{} values", h.len()),
                    range: format!("exactly {PROFILE_BINS} values"),
                });
            }
            for (k, &z) in h.iter().enumerate() {
                check(&format!("ground.initial_surface_z_m[{k}]"), z, -5.0, 2.0)?;
            }
        }

        let d = &self.dump;
        check("dump.phi_open_rad", d.phi_open_rad, 1.0, std::f64::consts::PI)?;
        check("dump.time_s", d.time_s, 0.05, 30.0)?;
        check("dump.spill_half_width_m", d.spill_half_width_m, 0.0, 1.0)?;

        let o = &self.objects;
        check("objects.stiffness_n_per_m", o.stiffness_n_per_m, 1e3, 1e8)?;
        check("objects.damping_ns_per_m2", o.damping_ns_per_m2, 0.0, 1e8)?;
        check("objects.episode_gap_s", o.episode_gap_s, 0.0, 5.0)?;
        if o.planes.len() > MAX_OBJECTS {
            return Err(SoilError::OutOfRange {
                field: "objects.planes".into(),
                value: format!("{} planes", o.planes.len()),
                range: format!("at most {MAX_OBJECTS}"),
            });
        }
        for (k, p) in o.planes.iter().enumerate() {
            check(&format!("objects.planes[{k}].r_m"), p.r_m, g.r_start_m, g.r_end_m)?;
            check(&format!("objects.planes[{k}].depth_m"), p.depth_m, 0.0, 3.0)?;
            check(
                &format!("objects.planes[{k}].angle_rad"),
                p.angle_rad,
                -std::f64::consts::FRAC_PI_2,
                std::f64::consts::FRAC_PI_2,
            )?;
            check(&format!("objects.planes[{k}].length_m"), p.length_m, 0.02, 3.0)?;
            check(&format!("objects.planes[{k}].thickness_m"), p.thickness_m, 0.01, 1.0)?;
        }
        Ok(())
    }
}
