//! Virtual fixtures (thesis §7.4): regions the bucket tip is kept out of by editing the pose
//! and velocity the constrained IK is asked for (stage 4 of the planner). Because the virtual
//! coupling pulls the handle towards the *achievable* pose x_b, the operator feels a fixture
//! like the workspace edge (Fig. 7.15): a force pointing back to the surface and a path that
//! slides along it.
//!
//! - **Trench depth / grade**: the tip stays above the floor line z ≥ z_floor + grade (r − r_ref)
//!   within ±`swing_half_width_rad` of the trench's swing angle.
//! - **Known buried objects**: the tip stays outside a disc of radius ρ about (r_c, z_c) in the
//!   r–z plane, within ±`swing_half_width_rad` of the object's swing angle.
//!
//! A fixture moves the whole pose (wrist and tip together, φ unchanged) by the tip's
//! correction, and removes the part of the commanded velocity that points into the region.
//! The tip of a wrist-controlled pose is P03 − a4 (cos φ, sin φ) (Eq. 3.38–3.39).

use henre_machine::{ControlPoint, wrap_angle};
use serde::{Deserialize, Serialize};

/// Trench-floor fixture: a line in the r–z plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrenchFixture {
    /// Floor height at `r_ref_m` (m; z = 0 at the boom pin).
    pub floor_z_m: f64,
    /// Reference radius of the floor height (m).
    pub r_ref_m: f64,
    /// Grade dz/dr of the floor (m/m; positive rises away from the machine). Range [−1, 1].
    #[serde(default)]
    pub grade: f64,
    /// Swing angle of the trench (rad) and the half width of the sector the fixture acts in.
    #[serde(default)]
    pub swing_rad: f64,
    #[serde(default = "default_half_width")]
    pub swing_half_width_rad: f64,
}

/// Keep-out disc about a known buried object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectFixture {
    pub r_m: f64,
    pub z_m: f64,
    /// ρ (m). Range (0, 5].
    pub radius_m: f64,
    #[serde(default)]
    pub swing_rad: f64,
    #[serde(default = "default_half_width")]
    pub swing_half_width_rad: f64,
}

fn default_half_width() -> f64 {
    0.3
}

/// Every fixture of the planner.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixtureConfig {
    pub trench: Option<TrenchFixture>,
    pub objects: Vec<ObjectFixture>,
}

/// A field of the fixtures that is out of range: (name, value, range).
pub type FixtureFieldError = (&'static str, f64, &'static str);

impl FixtureConfig {
    pub fn validate(&self) -> Result<(), FixtureFieldError> {
        let fin = |n: &'static str, v: f64, ok: bool, range: &'static str| {
            if v.is_finite() && ok { Ok(()) } else { Err((n, v, range)) }
        };
        if let Some(t) = &self.trench {
            fin("fixtures.trench.floor_z_m", t.floor_z_m, t.floor_z_m.abs() <= 20.0, "[-20, 20] m")?;
            fin("fixtures.trench.r_ref_m", t.r_ref_m, t.r_ref_m.abs() <= 20.0, "[-20, 20] m")?;
            fin("fixtures.trench.grade", t.grade, t.grade.abs() <= 1.0, "[-1, 1]")?;
            fin("fixtures.trench.swing_rad", t.swing_rad, t.swing_rad.abs() <= 7.0, "[-7, 7] rad")?;
            let w = t.swing_half_width_rad;
            fin("fixtures.trench.swing_half_width_rad", w, (0.0..=std::f64::consts::PI).contains(&w), "[0, π] rad")?;
        }
        if self.objects.len() > 16 {
            return Err(("fixtures.objects (count)", self.objects.len() as f64, "at most 16"));
        }
        for o in &self.objects {
            fin("fixtures.objects.r_m", o.r_m, o.r_m.abs() <= 20.0, "[-20, 20] m")?;
            fin("fixtures.objects.z_m", o.z_m, o.z_m.abs() <= 20.0, "[-20, 20] m")?;
            fin("fixtures.objects.radius_m", o.radius_m, o.radius_m > 0.0 && o.radius_m <= 5.0, "(0, 5] m")?;
            fin("fixtures.objects.swing_rad", o.swing_rad, o.swing_rad.abs() <= 7.0, "[-7, 7] rad")?;
            let w = o.swing_half_width_rad;
            fin("fixtures.objects.swing_half_width_rad", w, (0.0..=std::f64::consts::PI).contains(&w), "[0, π] rad")?;
        }
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.trench.is_none() && self.objects.is_empty()
    }

    /// Apply every fixture to the pose `x` `[θ, r, z, φ]` of `point` and its velocity `v`
    /// `[θ̇, ṙ, ż, φ̇]`, in place. Returns whether any fixture acted. `a4_m` is the bucket length.
    pub fn apply(&self, x: &mut [f64; 4], v: &mut [f64; 4], point: ControlPoint, a4_m: f64) -> bool {
        let mut acted = false;
        // tip offset from the pose's point
        let (s, c) = x[3].sin_cos();
        let (dr, dz) = match point {
            ControlPoint::Distal => (0.0, 0.0),
            ControlPoint::Proximal => (-a4_m * c, -a4_m * s),
        };
        if let Some(t) = &self.trench
            && wrap_angle(x[0] - t.swing_rad).abs() <= t.swing_half_width_rad
        {
            let (tr, tz) = (x[1] + dr, x[2] + dz);
            let floor = t.floor_z_m + t.grade * (tr - t.r_ref_m);
            if tz < floor {
                x[2] += floor - tz;
                acted = true;
            }
            if tz <= floor + 1e-9 {
                // normal of the floor (−grade, 1)/√(1+grade²); remove the inward part
                let n = [-t.grade, 1.0];
                let nn = 1.0 + t.grade * t.grade;
                let vn = (v[1] * n[0] + v[2] * n[1]) / nn;
                if vn < 0.0 {
                    v[1] -= vn * n[0];
                    v[2] -= vn * n[1];
                    acted = true;
                }
            }
        }
        for o in &self.objects {
            if wrap_angle(x[0] - o.swing_rad).abs() > o.swing_half_width_rad {
                continue;
            }
            let (tr, tz) = (x[1] + dr, x[2] + dz);
            let (er, ez) = (tr - o.r_m, tz - o.z_m);
            let d = (er * er + ez * ez).sqrt();
            if d >= o.radius_m {
                continue;
            }
            // outward normal (straight up at the exact centre)
            let (nr, nz) = if d > 1e-12 { (er / d, ez / d) } else { (0.0, 1.0) };
            x[1] += (o.radius_m - d) * nr;
            x[2] += (o.radius_m - d) * nz;
            let vn = v[1] * nr + v[2] * nz;
            if vn < 0.0 {
                v[1] -= vn * nr;
                v[2] -= vn * nz;
            }
            acted = true;
        }
        acted
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trench_floor_lifts_the_tip_and_removes_the_downward_speed() {
        let f = FixtureConfig {
            trench: Some(TrenchFixture {
                floor_z_m: -1.0,
                r_ref_m: 3.0,
                grade: 0.1,
                swing_rad: 0.0,
                swing_half_width_rad: 0.3,
            }),
            objects: vec![],
        };
        f.validate().unwrap();
        let mut x = [0.0, 3.5, -1.2, 0.0];
        let mut v = [0.0, -0.2, -0.3, 0.0];
        assert!(f.apply(&mut x, &mut v, ControlPoint::Distal, 0.47));
        assert!((x[2] - (-1.0 + 0.05)).abs() < 1e-12, "{x:?}");
        // velocity now along the floor: dz/dr = grade
        assert!((v[2] - 0.1 * v[1]).abs() < 1e-12, "{v:?}");
        // above the floor, or outside the sector: untouched
        let mut x2 = [0.0, 3.5, -0.5, 0.0];
        let mut v2 = v;
        assert!(!f.apply(&mut x2, &mut v2, ControlPoint::Distal, 0.47));
        let mut x3 = [1.0, 3.5, -2.0, 0.0];
        assert!(!f.apply(&mut x3, &mut v2, ControlPoint::Distal, 0.47));
        // wrist control: the tip (a4 below the wrist at φ = π/2) is what is kept above the floor
        let mut x4 = [0.0, 3.0, -0.6, std::f64::consts::FRAC_PI_2];
        let mut v4 = [0.0; 4];
        assert!(f.apply(&mut x4, &mut v4, ControlPoint::Proximal, 0.47));
        assert!((x4[2] - 0.47 - (-1.0)).abs() < 1e-9, "{x4:?}");
    }

    #[test]
    fn object_disc_pushes_out_radially() {
        let f = FixtureConfig {
            trench: None,
            objects: vec![ObjectFixture {
                r_m: 3.0,
                z_m: -1.0,
                radius_m: 0.3,
                swing_rad: 0.0,
                swing_half_width_rad: 0.3,
            }],
        };
        f.validate().unwrap();
        let mut x = [0.0, 3.1, -1.0, 0.0];
        let mut v = [0.0, -0.2, 0.05, 0.0];
        assert!(f.apply(&mut x, &mut v, ControlPoint::Distal, 0.47));
        assert!((x[1] - 3.3).abs() < 1e-12 && (x[2] + 1.0).abs() < 1e-12, "{x:?}");
        assert!(v[1].abs() < 1e-12 && (v[2] - 0.05).abs() < 1e-12, "{v:?}");
        let bad = FixtureConfig { objects: vec![ObjectFixture { radius_m: 0.0, ..f.objects[0] }], ..f };
        assert_eq!(bad.validate().unwrap_err().0, "fixtures.objects.radius_m");
    }
}
