//! The direct bucket force measurement of §5.2: a 2-axis load pin at the bucket pin C3 and an
//! axial load cell in the two-force link GH (Fig. 5.4–5.6), rotated into task space
//! (Eq. 5.39–5.43), and the bucket-only dynamics that separate the bucket's own gravity,
//! inertia and pin friction from it (Eq. 5.44–5.61).
//!
//! Conventions (the figure that fixes them is a drawing; these are ours, checked by statics in
//! the tests):
//! - the readings are `SensorFrame::load_cell_n = [P_x, P_y, P_L]`: the force of the stick on
//!   the bucket through the pin, in the pin frame (x', y'), and the force of the link on the
//!   bucket at G along G→H (positive = the link pulls, tension);
//! - the pin frame is fixed in the bucket: y' points from G to C3, x' is y' turned by −90°, so
//!   x' is at angle θ' = θ2 + θ3 + θ4 + θ43G + π/2 from +r (Eq. 5.42), θ43G being the angle from
//!   O3→O4 to O3→G;
//! - θ3GH is the signed angle at G from G→C3 to G→H measured from y' towards x', so
//!   G→H = cos θ3GH y' + sin θ3GH x' and Eq. 5.39–5.41 read as printed:
//!   F_x' = P_x + P_L sin θ3GH, F_y' = P_y + P_L cos θ3GH, τ' = P_L r3G sin θ3GH;
//! - the result `[F_r, F_z, τ_φ]` is the wrench of the arm on the bucket, τ_φ about C3 (the
//!   wrist P03). With the bucket's weight and inertia neglected (as in §5.3) it equals the
//!   force of the bucket on the environment F_e with its moment about the wrist;
//!   [`shift_moment`] moves the moment to the tip.
//!
//! Bucket-only dynamics (stick still, bucket turning about O3 by θ24 = θ2 + θ3 + θ4):
//! F_r = m4 r̈_c4, F_z − m4 g = m4 z̈_c4, τ_φ − b θ̇24 − m4 g l4 cos(θ24 + γ4) = J4 θ̈24
//! (Eq. 5.44–5.48), linear in Φ = [J4, m4 l4 cos γ4, m4 l4 sin γ4, m4, b] (Eq. 5.58–5.61), J4
//! about O3.

use std::f64::consts::FRAC_PI_2;

use henre_machine::{GRAVITY_M_S2, Machine};
use nalgebra::{DMatrix, DVector};

use crate::ForceError;

/// Geometry of the load-cell transform at one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadCellGeometry {
    /// θ' of Eq. 5.42 (rad): direction of the pin axis x' from +r.
    pub theta_prime_rad: f64,
    /// Signed θ3GH (rad), see the module docs.
    pub theta_3gh_rad: f64,
    /// r3G = |C3 G| (m).
    pub r_3g_m: f64,
    /// C3 and the tip in the r–z plane (m).
    pub c3: [f64; 2],
    pub tip: [f64; 2],
}

/// The load-cell model of a machine.
#[derive(Clone, Debug)]
pub struct LoadCell {
    machine: Machine,
}

/// sin θ3GH below this: the link GH points through C3 and carries no moment (toggle).
const TOGGLE_SIN: f64 = 1e-3;

impl LoadCell {
    pub fn new(machine: &Machine) -> Self {
        Self { machine: machine.clone() }
    }

    /// The transform's geometry at `joints`; `None` if the bucket linkage cannot assemble.
    pub fn geometry(&self, joints: &[f64; 4]) -> Option<LoadCellGeometry> {
        let pins = self.machine.bucket_pins(joints)?;
        let theta_prime = joints[1] + joints[2] + joints[3] + pins.theta_43g_rad + FRAC_PI_2;
        let (s, c) = theta_prime.sin_cos();
        let x = [c, s];
        let y = [-s, c];
        let gh = pins.gh_unit;
        let sin_t = gh[0] * x[0] + gh[1] * x[1];
        let cos_t = gh[0] * y[0] + gh[1] * y[1];
        Some(LoadCellGeometry {
            theta_prime_rad: theta_prime,
            theta_3gh_rad: sin_t.atan2(cos_t),
            r_3g_m: pins.r_3g_m,
            c3: pins.c3,
            tip: pins.tip,
        })
    }

    /// Eq. 5.39–5.43: readings `[P_x, P_y, P_L]` (N) → `[F_r, F_z, τ_φ]` of the arm on the
    /// bucket (N, N, N·m about C3). `None` if the linkage cannot assemble or a reading is not
    /// finite.
    pub fn wrench(&self, joints: &[f64; 4], readings: &[f64; 3]) -> Option<[f64; 3]> {
        if !readings.iter().all(|v| v.is_finite()) {
            return None;
        }
        let g = self.geometry(joints)?;
        let [px, py, pl] = *readings;
        let (st, ct) = g.theta_3gh_rad.sin_cos();
        let fx = px + pl * st; // Eq. 5.39
        let fy = py + pl * ct; // Eq. 5.40
        let tau = pl * g.r_3g_m * st; // Eq. 5.41
        let (s, c) = g.theta_prime_rad.sin_cos();
        Some([c * fx - s * fy, s * fx + c * fy, tau]) // Eq. 5.43
    }

    /// The inverse of [`wrench`](Self::wrench): what the load pin and the link cell read when the
    /// arm holds the bucket with `wrench` `[F_r, F_z, τ_φ about C3]` — a synthetic sensor for
    /// simulation. `None` if the linkage cannot assemble or is at its toggle (the link's moment
    /// arm about C3 vanishes, so no finite link force makes the moment).
    pub fn readings(&self, joints: &[f64; 4], wrench: &[f64; 3]) -> Option<[f64; 3]> {
        if !wrench.iter().all(|v| v.is_finite()) {
            return None;
        }
        let g = self.geometry(joints)?;
        let (st, ct) = g.theta_3gh_rad.sin_cos();
        if st.abs() < TOGGLE_SIN {
            return None;
        }
        let pl = wrench[2] / (g.r_3g_m * st);
        let (s, c) = g.theta_prime_rad.sin_cos();
        let fx = c * wrench[0] + s * wrench[1];
        let fy = -s * wrench[0] + c * wrench[1];
        Some([fx - pl * st, fy - pl * ct, pl])
    }
}

/// Readings in the simulated plant's convention (`henre-sim-plant`: `[F_x, F_y]` the force of
/// the bucket on the pin in the *stick* frame — x from O3 towards O2, y = x turned clockwise —
/// and `F_GH` the link force, tension > 0, bucket inertia neglected) → the force of the bucket
/// on the environment `[F_r, F_z]` (N), the bucket's static weight removed:
/// the pin balance P = F_GH u_GH + A (0, −m4 g) + A W_env solved for W_env (the environment's
/// force on the bucket), F_e = −W_env; A is the stick-frame reflection
/// `[[−c23, −s23], [−s23, c23]]` (A⁻¹ = A).
/// `None` if the linkage cannot assemble or a reading is not finite.
impl LoadCell {
    pub fn stick_frame_force(&self, joints: &[f64; 4], readings: &[f64; 3]) -> Option<[f64; 2]> {
        if !readings.iter().all(|v| v.is_finite()) {
            return None;
        }
        let pins = self.machine.bucket_linkage().pins(joints[3])?;
        let (hx, hy) = (pins.h[0] - pins.g[0], pins.h[1] - pins.g[1]);
        let n = hx.hypot(hy);
        if !(n > 0.0) {
            return None;
        }
        let (ux, uy) = (hx / n, hy / n);
        let (s23, c23) = (joints[1] + joints[2]).sin_cos();
        let [px, py, t] = *readings;
        // environment's share of the pin reading, in the stick frame, then in r–z
        let (ex, ey) = (px - t * ux, py - t * uy);
        let w_r = -(ex * c23 + ey * s23);
        let w_z = -ex * s23 + ey * c23;
        let weight = self.machine.links[3].mass_kg * GRAVITY_M_S2;
        // (w_r, w_z) is the environment's force on the bucket plus the weight; F_e is its negative
        Some([-w_r, -(w_z + weight)])
    }
}

/// Moves the moment of a planar wrench `[F_r, F_z, τ]` from point `from` to point `to` (r–z):
/// τ_to = τ_from + (from − to) × F.
#[inline]
pub fn shift_moment(wrench: &[f64; 3], from: [f64; 2], to: [f64; 2]) -> [f64; 3] {
    let d = [from[0] - to[0], from[1] - to[1]];
    [wrench[0], wrench[1], wrench[2] + d[0] * wrench[1] - d[1] * wrench[0]]
}

/// One sample for the bucket-only dynamics fit: θ24 and its rates, and the load-cell wrench
/// `[F_r, F_z, τ_φ about C3]` of the arm on the bucket.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BucketDynamicsSample {
    pub theta24_rad: f64,
    pub rate_rad_s: f64,
    pub accel_rad_s2: f64,
    pub wrench: [f64; 3],
}

/// Φ of Eq. 5.61.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BucketDynamics {
    /// J4 about O3 (kg·m²).
    pub inertia_o3_kgm2: f64,
    /// m4 l4 cos γ4 (kg·m).
    pub ml_cos_kgm: f64,
    /// m4 l4 sin γ4 (kg·m).
    pub ml_sin_kgm: f64,
    /// m4 (kg).
    pub mass_kg: f64,
    /// Pin friction b (N·m·s/rad).
    pub pin_damping_nms: f64,
    /// RMS of the residual over all rows (N and N·m mixed, as fitted).
    pub residual_rms: f64,
}

impl BucketDynamics {
    pub fn to_vector(&self) -> [f64; 5] {
        [self.inertia_o3_kgm2, self.ml_cos_kgm, self.ml_sin_kgm, self.mass_kg, self.pin_damping_nms]
    }
}

/// The three rows of W (Eq. 5.59) for one sample.
pub fn bucket_dynamics_rows(s: &BucketDynamicsSample) -> [[f64; 5]; 3] {
    let g = GRAVITY_M_S2;
    let (sn, cs) = s.theta24_rad.sin_cos();
    let w2 = s.rate_rad_s * s.rate_rad_s;
    let a = s.accel_rad_s2;
    [
        [0.0, -(w2 * cs + a * sn), w2 * sn - a * cs, 0.0, 0.0],
        [0.0, -w2 * sn + a * cs, -(w2 * cs + a * sn), g, 0.0],
        [a, g * cs, -g * sn, 0.0, s.rate_rad_s],
    ]
}

/// LLS of Eq. 5.58–5.61 (column-scaled normal solution by SVD).
pub fn fit_bucket_dynamics(samples: &[BucketDynamicsSample]) -> Result<BucketDynamics, ForceError> {
    let rows: Vec<&BucketDynamicsSample> = samples
        .iter()
        .filter(|s| [s.theta24_rad, s.rate_rad_s, s.accel_rad_s2].iter().chain(&s.wrench).all(|v| v.is_finite()))
        .collect();
    if rows.len() < 2 {
        return Err(ForceError::TooFewSamples { joint: "bucket", found: rows.len(), needed: 2 });
    }
    let n = 3 * rows.len();
    let mut w = DMatrix::zeros(n, 5);
    let mut b = DVector::zeros(n);
    for (i, s) in rows.iter().enumerate() {
        let r = bucket_dynamics_rows(s);
        for k in 0..3 {
            for c in 0..5 {
                w[(3 * i + k, c)] = r[k][c];
            }
            b[3 * i + k] = s.wrench[k];
        }
    }
    let mut scale = [0.0; 5];
    for c in 0..5 {
        let nrm = w.column(c).norm();
        if !(nrm > 0.0) {
            return Err(ForceError::NoExcitation);
        }
        scale[c] = 1.0 / nrm;
        w.column_mut(c).scale_mut(scale[c]);
    }
    let svd = w.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let x = svd.solve(&b, smax * 1e-10).map_err(|e| ForceError::Solver(e.to_string()))?;
    let res = &w * &x - &b;
    let phi: [f64; 5] = core::array::from_fn(|c| x[c] * scale[c]);
    if !phi.iter().all(|v| v.is_finite()) {
        return Err(ForceError::Solver("non-finite solution".into()));
    }
    Ok(BucketDynamics {
        inertia_o3_kgm2: phi[0],
        ml_cos_kgm: phi[1],
        ml_sin_kgm: phi[2],
        mass_kg: phi[3],
        pin_damping_nms: phi[4],
        residual_rms: (res.norm_squared() / n as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
        a[0] * b[1] - a[1] * b[0]
    }

    #[test]
    fn pin_frame_follows_the_bucket_geometry() {
        // θ' − π/2 of Eq. 5.42 is the direction C3→G; θ3GH the angle between G→C3 and G→H.
        let m = Machine::jd47();
        let lc = LoadCell::new(&m);
        for q in [[0.0, 0.6, -1.2, -0.9], [0.0, 0.3, -1.9, -1.6], [0.0, 0.9, -1.0, 0.0]] {
            let g = lc.geometry(&q).unwrap();
            let pins = m.bucket_pins(&q).unwrap();
            let dir = (pins.g[1] - pins.c3[1]).atan2(pins.g[0] - pins.c3[0]);
            let d = henre_machine::wrap_angle(g.theta_prime_rad - FRAC_PI_2 - dir);
            assert!(d.abs() < 1e-9, "θ' off by {d} at {q:?}");
            assert!((g.theta_3gh_rad.abs() - pins.theta_3gh_rad).abs() < 1e-9);
            let r = ((pins.g[0] - pins.c3[0]).powi(2) + (pins.g[1] - pins.c3[1]).powi(2)).sqrt();
            assert!((r - g.r_3g_m).abs() < 1e-9);
        }
    }

    /// Statics of the bucket: an environment force at the tip is balanced by the pin and the
    /// link; the load-cell transform of those member forces gives back minus that force, with
    /// its moment about C3.
    #[test]
    fn transform_agrees_with_bucket_statics() {
        let m = Machine::jd47();
        let lc = LoadCell::new(&m);
        let q = [0.0, 0.6, -1.3, -1.0];
        let pins = m.bucket_pins(&q).unwrap();
        let geo = lc.geometry(&q).unwrap();
        let f_env = [-2000.0, 1500.0]; // soil on the bucket at the tip
        // moment balance about C3: link force × its arm + tip force × its arm = 0
        let arm_tip = [pins.tip[0] - pins.c3[0], pins.tip[1] - pins.c3[1]];
        let arm_g = [pins.g[0] - pins.c3[0], pins.g[1] - pins.c3[1]];
        let pl = -cross(arm_tip, f_env) / cross(arm_g, pins.gh_unit);
        let f_link = [pl * pins.gh_unit[0], pl * pins.gh_unit[1]];
        let f_pin = [-f_env[0] - f_link[0], -f_env[1] - f_link[1]]; // force balance
        let (s, c) = geo.theta_prime_rad.sin_cos();
        let readings = [c * f_pin[0] + s * f_pin[1], -s * f_pin[0] + c * f_pin[1], pl];
        let w = lc.wrench(&q, &readings).unwrap();
        let expect = [-f_env[0], -f_env[1], -cross(arm_tip, f_env)];
        for k in 0..3 {
            assert!((w[k] - expect[k]).abs() < 1e-6, "{w:?} vs {expect:?}");
        }
        // the inverse reproduces the member forces
        let back = lc.readings(&q, &w).unwrap();
        for k in 0..3 {
            assert!((back[k] - readings[k]).abs() < 1e-6);
        }
        // moved to the tip, the moment of a pure tip force is zero
        let at_tip = shift_moment(&w, pins.c3, pins.tip);
        assert!(at_tip[2].abs() < 1e-6);
    }

    /// Synthetic bucket swinging about a fixed O3; the wrench comes from Newton–Euler with
    /// the centroid acceleration by finite differences (not from Eq. 5.47–5.48); the LLS
    /// recovers Φ of Eq. 5.61.
    #[test]
    fn bucket_dynamics_lls_recovers_parameters() {
        let (m4, l4, g4, jc, b) = (28.0, 0.3, 0.4, 0.8, 40.0);
        let jo3 = jc + m4 * l4 * l4;
        let g = GRAVITY_M_S2;
        let theta = |t: f64| -2.0 + 0.9 * (1.3 * t).sin() + 0.3 * (3.1 * t).sin();
        let h = 1e-4;
        let mut samples = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let th = theta(t);
            let w = (theta(t + h) - theta(t - h)) / (2.0 * h);
            let a = (theta(t + h) - 2.0 * th + theta(t - h)) / (h * h);
            let pc = |t: f64| [l4 * (theta(t) + g4).cos(), l4 * (theta(t) + g4).sin()];
            let (p0, pp, pm) = (pc(t), pc(t + h), pc(t - h));
            let acc = [(pp[0] - 2.0 * p0[0] + pm[0]) / (h * h), (pp[1] - 2.0 * p0[1] + pm[1]) / (h * h)];
            let f = [m4 * acc[0], m4 * acc[1] + m4 * g];
            // about O3: τ_arm + r×(m g) − b ω = d/dt(J_c ω + r × m v) = J_c α + r × m a
            let tau = jc * a + cross(p0, [m4 * acc[0], m4 * acc[1]]) - cross(p0, [0.0, -m4 * g]) + b * w;
            samples.push(BucketDynamicsSample {
                theta24_rad: th,
                rate_rad_s: w,
                accel_rad_s2: a,
                wrench: [f[0], f[1], tau],
            });
        }
        let fit = fit_bucket_dynamics(&samples).unwrap();
        let expect = [jo3, m4 * l4 * g4.cos(), m4 * l4 * g4.sin(), m4, b];
        for (got, want) in fit.to_vector().iter().zip(expect) {
            assert!((got - want).abs() < 1e-3 * (1.0 + want.abs()), "{:?} vs {expect:?}", fit.to_vector());
        }
    }
}
