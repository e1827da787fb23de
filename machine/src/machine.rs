//! [`Machine`]: the validated machine file (geometry, limits, mass properties, hydraulics) and
//! the kinematic maps between task, joint and cylinder space on it.

use std::f64::consts::PI;
use std::path::Path;
use std::sync::LazyLock;

use crate::constrained::WorkspaceGeometry;
use crate::error::{IkError, MachineError};
use crate::file::{self, MachineFile};
use crate::hydraulics::{Hydraulics, PvesDynamics, ValveSection};
use crate::inertia::{self, GravityParameters, LinkInertia};
use crate::kinematics::{self, ControlPoint, DhParameters, TaskJacobian, TaskPose};
use crate::linkage::{BucketFourBar, CylinderId, CylinderSpec, PinTriangle, SwingCylinderGeometry, SwingCylinders};

/// The machine file of the thesis machine, embedded so that nothing needs a path.
pub const JD47_TOML: &str = include_str!("../../deploy/machines/jd47.toml");

const DEG: f64 = PI / 180.0;
const LPM: f64 = 1.0 / 60_000.0;
const MPA: f64 = 1.0e6;
const MM: f64 = 1.0e-3;

/// Software joint limits (rad), `[swing, boom, stick, bucket]`, and the minimum radius of the
/// control point r_min (m) (§3.2.4, Fig. 3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub min: [f64; 4],
    pub max: [f64; 4],
    pub r_min_m: f64,
}

impl JointLimits {
    /// Whether every joint is within its limits (inclusive, with `tol` rad slack).
    pub fn contains(&self, joints: &[f64; 4], tol: f64) -> bool {
        (0..4).all(|i| joints[i] >= self.min[i] - tol && joints[i] <= self.max[i] + tol)
    }
    /// Each joint clamped into its limits.
    pub fn clamp(&self, joints: &[f64; 4]) -> [f64; 4] {
        let mut out = *joints;
        for i in 0..4 {
            out[i] = out[i].clamp(self.min[i], self.max[i]);
        }
        out
    }
}

/// The bucket's own geometry, from the machine file's `[bucket]` section: what a soil model
/// needs besides the tip (the tip is O4 of the DH chain, a4 = [`DhParameters::a4_m`] from the
/// bucket pin O3). The machine file is the one source of these values: `henre-soil` takes
/// them from the [`Machine`] it is built with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BucketGeometry {
    /// Bucket width w across the swing plane (m): the shear limit S·w·d_p (Eq. 6.7), the
    /// cutting area S_p and the swept volume.
    pub width_m: f64,
    /// Heaped capacity V_max (m³).
    pub capacity_m3: f64,
    /// The heel, i.e. the rear end of the cutting face (bottom plate), from the tip in the chord
    /// frame `[u, v]` (m): `u` along the tip→wrist chord (direction φ), `v` across it,
    /// positive to the left of the chord (direction φ + π/2). The cutting face tip→heel gives
    /// the cutting area S_p, and the heel is the second object-contact point ("edge").
    pub heel_in_chord_m: [f64; 2],
}

impl BucketGeometry {
    /// Heaped capacity of the JD 47 bucket (m³), the default of a machine file without
    /// `bucket.capacity_m3`.
    pub const JD47_CAPACITY_M3: f64 = 0.07;
    /// Heel of the JD 47 bucket in the chord frame (m), the default of a machine file without
    /// `bucket.heel_in_chord_m`.
    pub const JD47_HEEL_IN_CHORD_M: [f64; 2] = [0.17, -0.24];

    /// Check every field against its allowed range for a bucket whose tip is `a4_m` from its
    /// pin: width in [0.1, 2] m, capacity in [0.001, 2] m³, each heel coordinate within ±a4
    /// and the cutting face |heel| in [0.02 m, a4] (the face stays inside the bucket). The
    /// error names the machine-file field (`bucket.…`).
    pub fn validate(&self, a4_m: f64) -> Result<(), MachineError> {
        within("bucket.width_m", self.width_m, 0.1, 2.0, "m")?;
        within("bucket.capacity_m3", self.capacity_m3, 1e-3, 2.0, "m³")?;
        let a4 = positive("dh.a4_m", a4_m)?;
        within("bucket.heel_in_chord_m[0]", self.heel_in_chord_m[0], -a4, a4, "m (±dh.a4_m)")?;
        within("bucket.heel_in_chord_m[1]", self.heel_in_chord_m[1], -a4, a4, "m (±dh.a4_m)")?;
        let face = self.heel_in_chord_m[0].hypot(self.heel_in_chord_m[1]);
        if !(0.02..=a4).contains(&face) {
            return Err(MachineError::invalid(
                "bucket.heel_in_chord_m",
                format!("the cutting face tip→heel is {face} m long; it must be in [0.02, dh.a4_m = {a4}] m"),
            ));
        }
        Ok(())
    }
}

/// Bucket pins in the r–z plane of the arm (m) at one pose: what the load-cell model of
/// Eq. 5.39–5.43 and a soil model need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BucketPins {
    /// Bucket pin O3 = C3, the 2-axis load pin.
    pub c3: [f64; 2],
    /// Bucket tip O4.
    pub tip: [f64; 2],
    /// Bucket cylinder base pin E (on the stick).
    pub e: [f64; 2],
    /// Rocker pivot F (on the stick).
    pub f: [f64; 2],
    /// Cylinder rod / rocker / link pin H.
    pub h: [f64; 2],
    /// Link pin G on the bucket.
    pub g: [f64; 2],
    /// Unit vector from G to H along the two-force link GH (the axial load cell).
    pub gh_unit: [f64; 2],
    /// Angle at G between G→C3 and G→H (θ3GH of Eq. 5.39–5.41) (rad).
    pub theta_3gh_rad: f64,
    /// |C3 G| (m), the moment arm length of Eq. 5.41.
    pub r_3g_m: f64,
    /// θ43G of Eq. 5.42: angle from O3→O4 to O3→G, fixed in the bucket (rad).
    pub theta_43g_rad: f64,
}

/// The backhoe: geometry, limits, mass properties and hydraulics of one machine file, validated.
///
/// The public fields are read-only by convention: they are checked together when the file is
/// loaded (and [`Machine::constrained_inverse`] uses values derived from `dh` and `limits`), so
/// build a changed machine with [`Machine::from_toml_str`] or [`Machine::with_limits`].
#[derive(Clone, Debug)]
pub struct Machine {
    pub name: String,
    pub dh: DhParameters,
    pub limits: JointLimits,
    /// `[swing casting, boom, stick, bucket]`.
    pub links: [LinkInertia; 4],
    /// `[swing, boom, stick, bucket]` valve sections.
    pub valves: [ValveSection; 4],
    pub hydraulics: Hydraulics,
    pub bucket: BucketGeometry,
    cylinders: [CylinderSpec; 5],
    swing: [SwingCylinderGeometry; 2],
    boom: PinTriangle,
    stick: PinTriangle,
    four_bar: BucketFourBar,
    stops_min: [f64; 4],
    stops_max: [f64; 4],
    pub(crate) ws: WorkspaceGeometry,
}

static JD47: LazyLock<Machine> = LazyLock::new(|| match Machine::from_toml_str(JD47_TOML) {
    Ok(m) => m,
    // The embedded file is validated by the test `embedded_jd47_is_valid`.
    Err(e) => panic!("embedded deploy/machines/jd47.toml is invalid: {e}"),
});

fn finite(field: &str, v: f64) -> Result<f64, MachineError> {
    if v.is_finite() { Ok(v) } else { Err(MachineError::invalid(field, format!("must be a finite number, got {v}"))) }
}

fn positive(field: &str, v: f64) -> Result<f64, MachineError> {
    finite(field, v)?;
    if v > 0.0 { Ok(v) } else { Err(MachineError::invalid(field, format!("must be > 0, got {v}"))) }
}

fn within(field: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, MachineError> {
    finite(field, v)?;
    if v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(MachineError::invalid(field, format!("must be in [{lo}, {hi}] {unit}, got {v}")))
    }
}

fn cylinder(name: &str, c: &file::CylinderFile) -> Result<CylinderSpec, MachineError> {
    let f = |k: &str| format!("cylinders.{name}.{k}");
    let bore = positive(&f("bore_m"), c.bore_m)?;
    let rod = positive(&f("rod_m"), c.rod_m)?;
    if rod >= bore {
        return Err(MachineError::invalid(f("rod_m"), format!("rod {rod} m must be smaller than the bore {bore} m")));
    }
    let lo = positive(&f("min_length_m"), c.min_length_m)?;
    let hi = positive(&f("max_length_m"), c.max_length_m)?;
    if hi <= lo {
        return Err(MachineError::invalid(
            f("max_length_m"),
            format!("must exceed min_length_m = {lo} m (no stroke), got {hi}"),
        ));
    }
    Ok(CylinderSpec::new(bore, rod, lo, hi))
}

fn link(name: &str, l: &file::LinkFile) -> Result<LinkInertia, MachineError> {
    let f = |k: &str| format!("links.{name}.{k}");
    let mass = positive(&f("mass_kg"), l.mass_kg)?;
    let inertia = positive(&f("inertia_kgm2"), l.inertia_kgm2)?;
    let lc = within(&f("centroid_l_m"), l.centroid_l_m, 0.0, 3.0, "m")?;
    let gamma = within(&f("centroid_gamma_deg"), l.centroid_gamma_deg, -180.0, 180.0, "deg")? * DEG;
    let k = (inertia / mass).sqrt();
    if k > 3.0 {
        return Err(MachineError::invalid(
            f("inertia_kgm2"),
            format!("radius of gyration √(I/m) = {k:.2} m is larger than the machine: not physical"),
        ));
    }
    Ok(LinkInertia { mass_kg: mass, centroid_l_m: lc, centroid_gamma_rad: gamma, inertia_kgm2: inertia })
}

fn valve(name: &str, v: &file::ValveFile) -> Result<ValveSection, MachineError> {
    let f = |k: &str| format!("valves.{name}.{k}");
    let supply = positive(&f("supply_voltage_v"), v.supply_voltage_v)?;
    let lo = within(&f("full_retract_fraction"), v.full_retract_fraction, 0.0, 1.0, "of U_DC")?;
    let mid = within(&f("neutral_fraction"), v.neutral_fraction, 0.0, 1.0, "of U_DC")?;
    let hi = within(&f("full_extend_fraction"), v.full_extend_fraction, 0.0, 1.0, "of U_DC")?;
    if !(lo < mid && mid < hi) {
        return Err(MachineError::invalid(
            f("neutral_fraction"),
            format!("need full_retract_fraction < neutral_fraction < full_extend_fraction, got {lo}, {mid}, {hi}"),
        ));
    }
    let fl = within(&f("fault_low_fraction"), v.fault_low_fraction, 0.0, 1.0, "of U_DC")?;
    let fh = within(&f("fault_high_fraction"), v.fault_high_fraction, 0.0, 1.0, "of U_DC")?;
    if !(fl < lo && hi < fh) {
        return Err(MachineError::invalid(
            f("fault_low_fraction"),
            format!("the fault band [{fl}, {fh}] must contain the full-stroke range [{lo}, {hi}]"),
        ));
    }
    let travel = positive(&f("spool_travel_mm"), v.spool_travel_mm)? * MM;
    let db = within(&f("dead_band_mm"), v.dead_band_mm, 0.0, v.spool_travel_mm, "mm")? * MM;
    if db >= travel {
        return Err(MachineError::invalid(f("dead_band_mm"), "must be smaller than the spool travel"));
    }
    Ok(ValveSection {
        supply_voltage_v: supply,
        neutral_fraction: mid,
        full_retract_fraction: lo,
        full_extend_fraction: hi,
        fault_low_fraction: fl,
        fault_high_fraction: fh,
        fault_delay_s: within(&f("fault_delay_s"), v.fault_delay_s, 0.0, 10.0, "s")?,
        spool_travel_m: travel,
        dead_band_m: db,
        rated_flow_m3s: positive(&f("rated_flow_lpm"), v.rated_flow_lpm)? * LPM,
        compensator_margin_pa: positive(&f("compensator_margin_mpa"), v.compensator_margin_mpa)? * MPA,
        dynamics: PvesDynamics {
            omega_n_rad_s: positive(&f("omega_n_rad_s"), v.omega_n_rad_s)?,
            zeta: positive(&f("zeta"), v.zeta)?,
            delay_s: within(&f("delay_s"), v.delay_s, 0.0, 1.0, "s")?,
        },
    })
}

fn hydraulics(h: &file::HydraulicsFile) -> Result<Hydraulics, MachineError> {
    let p = |k: &str| format!("hydraulics.{k}");
    let rated = positive(&p("pump_flow_rated_lpm"), h.pump_flow_rated_lpm)?;
    let idle = positive(&p("pump_flow_idle_lpm"), h.pump_flow_idle_lpm)?;
    if idle > rated {
        return Err(MachineError::invalid(
            p("pump_flow_idle_lpm"),
            format!("idle flow {idle} L/min exceeds the rated flow {rated} L/min"),
        ));
    }
    let pmax = positive(&p("max_pressure_mpa"), h.max_pressure_mpa)?;
    let relief = positive(&p("stock_relief_mpa"), h.stock_relief_mpa)?;
    if pmax > relief {
        return Err(MachineError::invalid(
            p("max_pressure_mpa"),
            format!("{pmax} MPa is above the stock relief {relief} MPa"),
        ));
    }
    let standby = positive(&p("standby_pressure_mpa"), h.standby_pressure_mpa)?;
    if standby >= pmax {
        return Err(MachineError::invalid(p("standby_pressure_mpa"), "must be below max_pressure_mpa"));
    }
    let vmin = within(&p("relief_voltage_min_v"), h.relief_voltage_min_v, 0.0, 48.0, "V")?;
    let vmax = within(&p("relief_voltage_max_v"), h.relief_voltage_max_v, 0.0, 48.0, "V")?;
    if vmax <= vmin {
        return Err(MachineError::invalid(p("relief_voltage_max_v"), "must exceed relief_voltage_min_v"));
    }
    Ok(Hydraulics {
        pump_flow_rated_m3s: rated * LPM,
        pump_flow_idle_m3s: idle * LPM,
        max_pressure_pa: pmax * MPA,
        stock_relief_pa: relief * MPA,
        ls_margin_pa: positive(&p("ls_margin_mpa"), h.ls_margin_mpa)? * MPA,
        tau_ls_s: positive(&p("tau_ls_s"), h.tau_ls_s)?,
        tau_ps_s: positive(&p("tau_ps_s"), h.tau_ps_s)?,
        pilot_pressure_pa: positive(&p("pilot_pressure_mpa"), h.pilot_pressure_mpa)? * MPA,
        standby_pressure_pa: standby * MPA,
        relief_voltage_min_v: vmin,
        relief_voltage_max_v: vmax,
        relief_regulating_flow_m3s: positive(&p("relief_regulating_flow_lpm"), h.relief_regulating_flow_lpm)? * LPM,
    })
}

/// Validate a boom or stick pin triangle against its joint range and its cylinder; returns the
/// joint angles at the cylinder stops (at min length, at max length).
fn check_triangle(
    name: &str,
    tri: &PinTriangle,
    cyl: &CylinderSpec,
    lo_field: &str,
    lo: f64,
    hi_field: &str,
    hi: f64,
) -> Result<(f64, f64), MachineError> {
    let field = format!("linkage.{name}");
    let (ymin_c, ymax_c) = tri.closable_range();
    if cyl.min_length_m <= ymin_c || cyl.max_length_m >= ymax_c {
        return Err(MachineError::invalid(
            field,
            format!(
                "the {name} cylinder stroke [{:.4}, {:.4}] m cannot close the pin triangle (triangle inequality: \
                 lengths must lie strictly inside [{ymin_c:.4}, {ymax_c:.4}] m)",
                cyl.min_length_m, cyl.max_length_m
            ),
        ));
    }
    // the enclosed angle must stay inside (0, π) over the joint range: no toggle
    for (f, th) in [(lo_field, lo), (hi_field, hi)] {
        let psi = tri.offset_rad - th;
        if !(psi > 0.0 && psi < PI) {
            return Err(MachineError::invalid(
                f,
                format!("the {name} pin triangle folds flat (enclosed angle {:.1} deg) at this joint limit", psi / DEG),
            ));
        }
    }
    for (f, th) in [(lo_field, lo), (hi_field, hi)] {
        let (y, _) = tri.length_from_angle(th);
        if y < cyl.min_length_m || y > cyl.max_length_m {
            return Err(MachineError::invalid(
                f,
                format!(
                    "the {name} cylinder stroke [{:.4}, {:.4}] m cannot reach this joint limit ({:.2} deg needs {y:.4} m)",
                    cyl.min_length_m,
                    cyl.max_length_m,
                    th / DEG
                ),
            ));
        }
    }
    let a = tri.angle_from_length(cyl.min_length_m).map(|x| x.0).unwrap_or(f64::NAN);
    let b = tri.angle_from_length(cyl.max_length_m).map(|x| x.0).unwrap_or(f64::NAN);
    Ok((a, b))
}

impl Machine {
    /// The embedded default machine (`deploy/machines/jd47.toml`).
    pub fn jd47() -> Machine {
        JD47.clone()
    }

    /// Parse and validate a machine file.
    pub fn from_toml_str(s: &str) -> Result<Machine, MachineError> {
        let f: MachineFile = toml::from_str(s).map_err(|e| MachineError::Parse(e.to_string()))?;
        Self::from_parsed(f)
    }

    /// Read, parse and validate a machine file.
    pub fn from_file(path: &Path) -> Result<Machine, MachineError> {
        let s = std::fs::read_to_string(path)
            .map_err(|e| MachineError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&s).map_err(|e| match e {
            MachineError::Parse(m) => MachineError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The machine a deployment names (`Some(file)`) or the embedded JD 47 (`None`).
    pub fn from_file_or_jd47(path: Option<&Path>) -> Result<Machine, MachineError> {
        path.map_or_else(|| Ok(Machine::jd47()), Machine::from_file)
    }

    /// The same machine with other software limits, validated again.
    pub fn with_limits(&self, limits: JointLimits) -> Result<Machine, MachineError> {
        let mut m = self.clone();
        m.limits = limits;
        m.finish()
    }

    /// The same machine with another bucket, validated ([`BucketGeometry::validate`] against
    /// this machine's a4).
    pub fn with_bucket(&self, bucket: BucketGeometry) -> Result<Machine, MachineError> {
        bucket.validate(self.dh.a4_m)?;
        let mut m = self.clone();
        m.bucket = bucket;
        Ok(m)
    }

    fn from_parsed(f: MachineFile) -> Result<Machine, MachineError> {
        if f.name.trim().is_empty() {
            return Err(MachineError::invalid("name", "must not be empty"));
        }
        let dh = DhParameters {
            a1_m: positive("dh.a1_m", f.dh.a1_m)?,
            a2_m: positive("dh.a2_m", f.dh.a2_m)?,
            a3_m: positive("dh.a3_m", f.dh.a3_m)?,
            a4_m: positive("dh.a4_m", f.dh.a4_m)?,
        };
        let l = &f.limits;
        let limits = JointLimits {
            min: [
                within("limits.swing_min_deg", l.swing_min_deg, -180.0, 180.0, "deg")? * DEG,
                within("limits.boom_min_deg", l.boom_min_deg, -179.0, 179.0, "deg")? * DEG,
                within("limits.stick_min_deg", l.stick_min_deg, -179.0, -1.0, "deg")? * DEG,
                within("limits.bucket_min_deg", l.bucket_min_deg, -180.0, 180.0, "deg")? * DEG,
            ],
            max: [
                within("limits.swing_max_deg", l.swing_max_deg, -180.0, 180.0, "deg")? * DEG,
                within("limits.boom_max_deg", l.boom_max_deg, -179.0, 179.0, "deg")? * DEG,
                within("limits.stick_max_deg", l.stick_max_deg, -179.0, -1.0, "deg")? * DEG,
                within("limits.bucket_max_deg", l.bucket_max_deg, -180.0, 180.0, "deg")? * DEG,
            ],
            r_min_m: positive("limits.r_min_m", l.r_min_m)?,
        };
        let c = &f.cylinders;
        let cylinders = [
            cylinder("swing_a", &c.swing_a)?,
            cylinder("swing_b", &c.swing_b)?,
            cylinder("boom", &c.boom)?,
            cylinder("stick", &c.stick)?,
            cylinder("bucket", &c.bucket)?,
        ];
        let sw = &f.linkage.swing;
        let r0k = positive("linkage.swing.r0k_m", sw.r0k_m)?;
        let r0j = positive("linkage.swing.r0j_m", sw.r0j_m)?;
        let swing = [
            SwingCylinderGeometry {
                r0k_m: r0k,
                r0j_m: r0j,
                theta_k0j_zero_rad: finite("linkage.swing.theta_k0j_a_deg", sw.theta_k0j_a_deg)? * DEG,
            },
            SwingCylinderGeometry {
                r0k_m: r0k,
                r0j_m: r0j,
                theta_k0j_zero_rad: finite("linkage.swing.theta_k0j_b_deg", sw.theta_k0j_b_deg)? * DEG,
            },
        ];
        let b = &f.linkage.boom;
        let boom = PinTriangle {
            r_a_m: positive("linkage.boom.r1a_m", b.r1a_m)?,
            r_b_m: positive("linkage.boom.r1b_m", b.r1b_m)?,
            offset_rad: PI
                - finite("linkage.boom.theta_01a_deg", b.theta_01a_deg)? * DEG
                - finite("linkage.boom.theta_b12_deg", b.theta_b12_deg)? * DEG,
        };
        let s = &f.linkage.stick;
        let stick = PinTriangle {
            r_a_m: positive("linkage.stick.r2c_m", s.r2c_m)?,
            r_b_m: positive("linkage.stick.r2d_m", s.r2d_m)?,
            offset_rad: PI
                - finite("linkage.stick.theta_12c_deg", s.theta_12c_deg)? * DEG
                - finite("linkage.stick.theta_d23_deg", s.theta_d23_deg)? * DEG,
        };
        let k = &f.linkage.bucket;
        let four_bar = BucketFourBar::new(
            positive("linkage.bucket.r_ef_m", k.r_ef_m)?,
            positive("linkage.bucket.r_fh_m", k.r_fh_m)?,
            positive("linkage.bucket.r_hg_m", k.r_hg_m)?,
            positive("linkage.bucket.r_3g_m", k.r_3g_m)?,
            finite("linkage.bucket.r_3i_m", k.r_3i_m)?,
            finite("linkage.bucket.r_fi_m", k.r_fi_m)?,
            finite("linkage.bucket.alpha_deg", k.alpha_deg)? * DEG,
            finite("linkage.bucket.theta_g34_deg", k.theta_g34_deg)? * DEG,
        );
        let links = [
            link("swing", &f.links.swing)?,
            link("boom", &f.links.boom)?,
            link("stick", &f.links.stick)?,
            link("bucket", &f.links.bucket)?,
        ];
        let v = &f.valves;
        let valves = [
            valve("swing", &v.swing)?,
            valve("boom", &v.boom)?,
            valve("stick", &v.stick)?,
            valve("bucket", &v.bucket)?,
        ];
        let bucket = BucketGeometry {
            width_m: f.bucket.width_m,
            capacity_m3: f.bucket.capacity_m3,
            heel_in_chord_m: f.bucket.heel_in_chord_m,
        };
        bucket.validate(dh.a4_m)?;
        let m = Machine {
            name: f.name,
            dh,
            limits,
            links,
            valves,
            hydraulics: hydraulics(&f.hydraulics)?,
            bucket,
            cylinders,
            swing,
            boom,
            stick,
            four_bar,
            stops_min: [f64::NAN; 4],
            stops_max: [f64::NAN; 4],
            ws: WorkspaceGeometry::default(),
        };
        m.finish()
    }

    /// Cross-checks between limits, linkages and cylinders; derived values.
    fn finish(mut self) -> Result<Machine, MachineError> {
        const NAMES: [&str; 4] = ["swing", "boom", "stick", "bucket"];
        for i in 0..4 {
            let (lo, hi) = (self.limits.min[i], self.limits.max[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(MachineError::invalid(
                    format!("limits.{}_max_deg", NAMES[i]),
                    format!("must exceed {}_min_deg ({:.2} deg), got {:.2} deg", NAMES[i], lo / DEG, hi / DEG),
                ));
            }
        }
        if !(self.limits.max[2] < 0.0 && self.limits.min[2] > -PI) {
            return Err(MachineError::invalid("limits.stick_max_deg", "the stick range must lie inside (-180, 0) deg"));
        }
        // swing: both cylinders inside their strokes over the whole swing range
        let (lo, hi) = (self.limits.min[0], self.limits.max[0]);
        for i in 0..=720 {
            let th = lo + (hi - lo) * i as f64 / 720.0;
            for (k, g) in self.swing.iter().enumerate() {
                let cyl = &self.cylinders[k];
                let (y, _) = g.length(th);
                if y < cyl.min_length_m || y > cyl.max_length_m {
                    let name = ["swing_a", "swing_b"][k];
                    return Err(MachineError::invalid(
                        "linkage.swing",
                        format!(
                            "the {name} cylinder stroke [{:.4}, {:.4}] m cannot reach the swing range: at θ1 = {:.2} deg it \
                             would be {y:.4} m",
                            cyl.min_length_m,
                            cyl.max_length_m,
                            th / DEG
                        ),
                    ));
                }
            }
        }
        let (bmin, bmax) = check_triangle(
            "boom",
            &self.boom,
            &self.cylinders[CylinderId::Boom.index()],
            "limits.boom_min_deg",
            self.limits.min[1],
            "limits.boom_max_deg",
            self.limits.max[1],
        )?;
        let (smin, smax) = check_triangle(
            "stick",
            &self.stick,
            &self.cylinders[CylinderId::Stick.index()],
            "limits.stick_min_deg",
            self.limits.min[2],
            "limits.stick_max_deg",
            self.limits.max[2],
        )?;
        let (kmin, kmax) = self.check_four_bar()?;
        let (wmin, wmax) = self.swing_stops();
        self.stops_min = [wmin, bmax.min(bmin), smax.min(smin), kmax.min(kmin)];
        self.stops_max = [wmax, bmax.max(bmin), smax.max(smin), kmax.max(kmin)];
        self.ws = WorkspaceGeometry::new(&self.dh, &self.limits);
        if self.ws.max_radius_m() <= self.limits.r_min_m + self.dh.a4_m {
            return Err(MachineError::invalid(
                "limits.r_min_m",
                format!(
                    "{} m leaves no workspace: the wrist reaches at most r = {:.3} m (must exceed r_min + a4)",
                    self.limits.r_min_m,
                    self.ws.max_radius_m()
                ),
            ));
        }
        Ok(self)
    }

    /// Four-bar checks: assembles over the whole stroke, monotonic, away from toggle over the
    /// software range, and the stroke reaches both bucket limits. Returns θ4 at the stops.
    fn check_four_bar(&mut self) -> Result<(f64, f64), MachineError> {
        let cyl = self.cylinders[CylinderId::Bucket.index()];
        let (lo, hi) = (self.limits.min[3], self.limits.max[3]);
        if !self.four_bar.choose_branch(0.5 * (lo + hi)) {
            return Err(MachineError::invalid(
                "linkage.bucket",
                format!("the four-bar cannot assemble at the mid bucket angle {:.1} deg", 0.5 * (lo + hi) / DEG),
            ));
        }
        let n = 400;
        let mut sign = 0.0;
        for i in 0..=n {
            let y = cyl.min_length_m + cyl.stroke_m() * i as f64 / n as f64;
            let Some((_, d)) = self.four_bar.angle_from_length(y) else {
                return Err(MachineError::invalid(
                    "linkage.bucket",
                    format!("the four-bar cannot close at bucket cylinder length {y:.4} m (triangle inequality)"),
                ));
            };
            if !d.is_finite() || d == 0.0 || (sign != 0.0 && d.signum() != sign) {
                return Err(MachineError::invalid(
                    "linkage.bucket",
                    format!("θ4 is not monotonic in the cylinder length (toggle near {y:.4} m)"),
                ));
            }
            sign = d.signum();
        }
        for (field, th) in [("limits.bucket_min_deg", lo), ("limits.bucket_max_deg", hi)] {
            let ok = self.four_bar.length_from_angle(th).filter(|(y, _)| {
                *y >= cyl.min_length_m
                    && *y <= cyl.max_length_m
                    && self
                        .four_bar
                        .angle_from_length(*y)
                        .is_some_and(|(t, _)| kinematics::wrap_angle(t - th).abs() < 1e-9)
            });
            if ok.is_none() {
                return Err(MachineError::invalid(
                    field,
                    format!(
                        "the bucket cylinder stroke [{:.4}, {:.4}] m cannot reach this joint limit ({:.2} deg)",
                        cyl.min_length_m,
                        cyl.max_length_m,
                        th / DEG
                    ),
                ));
            }
        }
        let min_sine = (10.0 * DEG).sin();
        for i in 0..=100 {
            let th = lo + (hi - lo) * i as f64 / 100.0;
            let y = self.four_bar.length_from_angle(th).map(|x| x.0).unwrap_or(f64::NAN);
            let s = self.four_bar.transmission_sines(y);
            if !s.is_some_and(|s| s.iter().all(|v| *v >= min_sine)) {
                return Err(MachineError::invalid(
                    "linkage.bucket",
                    format!(
                        "a transmission angle of the four-bar falls below 10 deg at θ4 = {:.1} deg (toggle)",
                        th / DEG
                    ),
                ));
            }
        }
        let a = self.four_bar.angle_from_length(cyl.min_length_m).map(|x| x.0).unwrap_or(f64::NAN);
        let b = self.four_bar.angle_from_length(cyl.max_length_m).map(|x| x.0).unwrap_or(f64::NAN);
        Ok((a, b))
    }

    /// Swing angles at which the first cylinder reaches a stop, scanning out from θ1 = 0.
    fn swing_stops(&self) -> (f64, f64) {
        let inside = |th: f64| {
            self.swing.iter().enumerate().all(|(k, g)| {
                let y = g.length(th).0;
                y >= self.cylinders[k].min_length_m && y <= self.cylinders[k].max_length_m
            })
        };
        let scan = |dir: f64| {
            let step = 0.05 * DEG;
            let mut th = 0.0;
            while (th * dir) < PI && inside(th + dir * step) {
                th += dir * step;
            }
            // bisect the last step
            let (mut a, mut b) = (th, th + dir * step);
            for _ in 0..40 {
                let m = 0.5 * (a + b);
                if inside(m) { a = m } else { b = m }
            }
            a
        };
        (scan(-1.0), scan(1.0))
    }

    /// Physical joint stops (rad) implied by the cylinder strokes: (min, max). Swing stops are
    /// where the first swing cylinder reaches an end of its stroke.
    pub fn joint_stops(&self) -> ([f64; 4], [f64; 4]) {
        (self.stops_min, self.stops_max)
    }

    // ---------------------------------------------------------------- task ↔ joint

    /// Forward kinematics (Eq. 3.5–3.9).
    pub fn forward(&self, joints: &[f64; 4], point: ControlPoint) -> TaskPose {
        kinematics::forward(&self.dh, joints, point)
    }

    /// Cylindrical Jacobian (Eq. 3.31 / 3.36) with its closed-form inverse.
    pub fn jacobian(&self, joints: &[f64; 4], point: ControlPoint) -> TaskJacobian {
        kinematics::jacobian(&self.dh, joints, point)
    }

    /// Forward kinematics and Jacobian from one set of trigonometric evaluations.
    pub fn forward_and_jacobian(&self, joints: &[f64; 4], point: ControlPoint) -> (TaskPose, TaskJacobian) {
        kinematics::forward_and_jacobian(&self.dh, joints, point)
    }

    /// Unconstrained closed-form inverse kinematics (Eq. 3.38–3.46); no joint limits applied.
    pub fn inverse(&self, pose: &TaskPose, point: ControlPoint) -> Result<[f64; 4], IkError> {
        kinematics::inverse(&self.dh, pose, point)
    }

    // ---------------------------------------------------------------- joint ↔ cylinder

    /// The actuator array `[θ1, y2, y3, y4]` (rad, m, m, m) for a joint array. An entry whose
    /// linkage cannot assemble at that joint angle (bucket far outside its range) is NaN; use
    /// [`Machine::try_actuators_from_joints`] to get an error instead.
    pub fn actuators_from_joints(&self, joints: &[f64; 4]) -> [f64; 4] {
        let y4 = self.four_bar.length_from_angle(joints[3]).map(|x| x.0).unwrap_or(f64::NAN);
        [joints[0], self.boom.length_from_angle(joints[1]).0, self.stick.length_from_angle(joints[2]).0, y4]
    }

    /// [`Machine::actuators_from_joints`] with non-finite input and non-assembling linkages as errors.
    pub fn try_actuators_from_joints(&self, joints: &[f64; 4]) -> Result<[f64; 4], MachineError> {
        for (field, v) in ["theta1", "theta2", "theta3", "theta4"].into_iter().zip(joints) {
            if !v.is_finite() {
                return Err(MachineError::NonFinite { field, value: *v });
            }
        }
        let a = self.actuators_from_joints(joints);
        if !a[3].is_finite() {
            return Err(MachineError::OutOfRange {
                field: "theta4",
                value: joints[3],
                min: self.stops_min[3],
                max: self.stops_max[3],
            });
        }
        Ok(a)
    }

    /// Joint angles from the actuator array `[θ1, y2, y3, y4]` (Eq. 3.73–3.107). θ1 passes
    /// through (it is measured). Errors name the entry that is not finite or cannot assemble.
    pub fn joints_from_actuators(&self, actuators: &[f64; 4]) -> Result<[f64; 4], MachineError> {
        for (field, v) in ["theta1", "y2", "y3", "y4"].into_iter().zip(actuators) {
            if !v.is_finite() {
                return Err(MachineError::NonFinite { field, value: *v });
            }
        }
        let oor = |field, value, (min, max): (f64, f64)| MachineError::OutOfRange { field, value, min, max };
        let t2 = self
            .boom
            .angle_from_length(actuators[1])
            .ok_or_else(|| oor("y2", actuators[1], self.boom.closable_range()))?;
        let t3 = self
            .stick
            .angle_from_length(actuators[2])
            .ok_or_else(|| oor("y3", actuators[2], self.stick.closable_range()))?;
        let c4 = &self.cylinders[CylinderId::Bucket.index()];
        let t4 = self
            .four_bar
            .angle_from_length(actuators[3])
            .ok_or_else(|| oor("y4", actuators[3], (c4.min_length_m, c4.max_length_m)))?;
        Ok([actuators[0], t2.0, t3.0, t4.0])
    }

    /// [`Machine::actuators_from_joints`] and [`Machine::actuator_jacobian`] from one evaluation
    /// of each linkage (what a 1 kHz loop needs).
    pub fn actuators_and_jacobian(&self, joints: &[f64; 4]) -> ([f64; 4], [f64; 4]) {
        let (y2, d2) = self.boom.length_from_angle(joints[1]);
        let (y3, d3) = self.stick.length_from_angle(joints[2]);
        let (y4, d4) = self.four_bar.length_from_angle(joints[3]).unwrap_or((f64::NAN, f64::NAN));
        ([joints[0], y2, y3, y4], [1.0, d2, d3, d4])
    }

    /// `[1, ∂y2/∂θ2, ∂y3/∂θ3, ∂y4/∂θ4]` (m/rad) (Eq. 3.80, 3.90, 3.120). NaN where the
    /// bucket linkage cannot assemble.
    pub fn actuator_jacobian(&self, joints: &[f64; 4]) -> [f64; 4] {
        let d4 = self.four_bar.length_from_angle(joints[3]).map(|x| x.1).unwrap_or(f64::NAN);
        [1.0, self.boom.length_from_angle(joints[1]).1, self.stick.length_from_angle(joints[2]).1, d4]
    }

    /// Actuator rates `[θ̇1, ẏ2, ẏ3, ẏ4]` for joint rates.
    pub fn actuator_rates_from_joint_rates(&self, joints: &[f64; 4], joint_rates: &[f64; 4]) -> [f64; 4] {
        let j = self.actuator_jacobian(joints);
        [joint_rates[0], j[1] * joint_rates[1], j[2] * joint_rates[2], j[3] * joint_rates[3]]
    }

    /// Joint rates for actuator rates `[θ̇1, ẏ2, ẏ3, ẏ4]` (Eq. 3.76, 3.86, 3.107).
    pub fn joint_rates_from_actuator_rates(&self, joints: &[f64; 4], actuator_rates: &[f64; 4]) -> [f64; 4] {
        let j = self.actuator_jacobian(joints);
        [actuator_rates[0], actuator_rates[1] / j[1], actuator_rates[2] / j[2], actuator_rates[3] / j[3]]
    }

    /// Joint torques from actuator efforts `[τ1, f2, f3, f4]` (N·m, N, N, N):
    /// τ_i = (∂y_i/∂θ_i) f_i (Eq. 3.77, 3.87, 3.108).
    pub fn joint_torques_from_actuator_forces(&self, joints: &[f64; 4], efforts: &[f64; 4]) -> [f64; 4] {
        let j = self.actuator_jacobian(joints);
        [efforts[0], j[1] * efforts[1], j[2] * efforts[2], j[3] * efforts[3]]
    }

    /// Actuator efforts `[τ1, f2, f3, f4]` that produce joint torques (Eq. 3.82, 3.92, 3.122).
    pub fn actuator_forces_from_joint_torques(&self, joints: &[f64; 4], torques: &[f64; 4]) -> [f64; 4] {
        let j = self.actuator_jacobian(joints);
        [torques[0], torques[1] / j[1], torques[2] / j[2], torques[3] / j[3]]
    }

    /// Both swing cylinder lengths and ∂y/∂θ1 (Eq. 3.66–3.72).
    pub fn swing_cylinders(&self, theta1: f64) -> SwingCylinders {
        let (ya, da) = self.swing[0].length(theta1);
        let (yb, db) = self.swing[1].length(theta1);
        SwingCylinders { length_m: [ya, yb], dlength_dtheta: [da, db] }
    }

    /// All five cylinder lengths `[y1a, y1b, y2, y3, y4]` (m).
    pub fn cylinder_lengths(&self, joints: &[f64; 4]) -> [f64; 5] {
        let s = self.swing_cylinders(joints[0]);
        let a = self.actuators_from_joints(joints);
        [s.length_m[0], s.length_m[1], a[1], a[2], a[3]]
    }

    /// One cylinder's specification.
    pub fn cylinder(&self, id: CylinderId) -> &CylinderSpec {
        &self.cylinders[id.index()]
    }

    /// The boom pin triangle (Fig. 3.10).
    pub fn boom_linkage(&self) -> &PinTriangle {
        &self.boom
    }
    /// The stick pin triangle (Fig. 3.11).
    pub fn stick_linkage(&self) -> &PinTriangle {
        &self.stick
    }
    /// The bucket four-bar (Fig. 3.12).
    pub fn bucket_linkage(&self) -> &BucketFourBar {
        &self.four_bar
    }
    /// The two swing cylinder geometries (Fig. 3.9).
    pub fn swing_linkage(&self) -> &[SwingCylinderGeometry; 2] {
        &self.swing
    }

    /// Bucket pins (C3, G, H, E, F, tip) in the r–z plane at one pose, for the load-cell model
    /// (Eq. 5.39–5.43) and soil contact. `None` if the four-bar cannot assemble at θ4.
    pub fn bucket_pins(&self, joints: &[f64; 4]) -> Option<BucketPins> {
        let p = self.four_bar.pins(joints[3])?;
        let t = kinematics::Terms::new(&self.dh, joints, self.dh.a4_m);
        let o3 = [self.dh.a1_m + t.ac2 + t.ac3, t.as2 + t.as3];
        let (s23, c23) = (joints[1] + joints[2]).sin_cos();
        // stick frame at O3: x towards O2, y = x turned clockwise (away from the tractor)
        let to_rz = |q: [f64; 2]| [o3[0] - q[0] * c23 - q[1] * s23, o3[1] - q[0] * s23 + q[1] * c23];
        let (g, h) = (to_rz(p.g), to_rz(p.h));
        let gh = [h[0] - g[0], h[1] - g[1]];
        let n = gh[0].hypot(gh[1]);
        let g3 = [o3[0] - g[0], o3[1] - g[1]];
        let cos3gh = ((gh[0] * g3[0] + gh[1] * g3[1]) / (n * g3[0].hypot(g3[1]))).clamp(-1.0, 1.0);
        Some(BucketPins {
            c3: o3,
            tip: [o3[0] + t.ac4, o3[1] + t.as4],
            e: to_rz(p.e),
            f: to_rz(p.f),
            h,
            g,
            gh_unit: [gh[0] / n, gh[1] / n],
            theta_3gh_rad: cos3gh.acos(),
            r_3g_m: self.four_bar.r_3g_m,
            theta_43g_rad: self.four_bar.theta_g34_rad,
        })
    }

    // ---------------------------------------------------------------- mass properties

    /// Gravity torques G(Θ) (Eq. B.43–B.46) (N·m).
    pub fn gravity_torques(&self, joints: &[f64; 4]) -> [f64; 4] {
        inertia::gravity_torques(&self.dh, &self.links, joints)
    }

    /// The lumped gravity parameters of Table 5.2 (kg·m).
    pub fn gravity_parameters(&self) -> GravityParameters {
        inertia::gravity_parameters(&self.dh, &self.links)
    }
}
