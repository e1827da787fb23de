//! Cylinder space ↔ joint space (thesis §3.3, Appendix A; SPEC §2). The maps are decoupled per
//! joint:
//! - twin swing cylinders (Fig. 3.9, Eq. 3.66–3.72): both lengths and ∂y/∂θ1 from θ1; θ1 is
//!   measured and never inverted from the lengths (each cylinder passes over centre);
//! - boom and stick (Fig. 3.10–3.11, Eq. 3.73–3.92): one pin triangle each, law of cosines;
//! - bucket (Fig. 3.12, Eq. 3.93–3.122, Appendix A `sfun_bh_c2j.c`): the cylinder drives a
//!   four-bar; closed form in both directions and the derivative of Eq. 3.102–3.106.
//!
//! Force maps follow from power: τ_i = (∂y_i/∂θ_i) f_i (Eq. 3.77, 3.87, 3.108).

use std::f64::consts::PI;

use crate::kinematics::wrap_angle;

/// The five hydraulic cylinders.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CylinderId {
    SwingA,
    SwingB,
    Boom,
    Stick,
    Bucket,
}

impl CylinderId {
    pub const ALL: [CylinderId; 5] =
        [CylinderId::SwingA, CylinderId::SwingB, CylinderId::Boom, CylinderId::Stick, CylinderId::Bucket];
    pub fn name(self) -> &'static str {
        match self {
            CylinderId::SwingA => "swing_a",
            CylinderId::SwingB => "swing_b",
            CylinderId::Boom => "boom",
            CylinderId::Stick => "stick",
            CylinderId::Bucket => "bucket",
        }
    }
    pub(crate) fn index(self) -> usize {
        self as usize
    }
}

/// One double-acting cylinder: bore, rod, pin-to-pin lengths at the stops, derived areas.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderSpec {
    pub bore_m: f64,
    pub rod_m: f64,
    /// Pin-to-pin length fully retracted (m).
    pub min_length_m: f64,
    /// Pin-to-pin length fully extended (m).
    pub max_length_m: f64,
    /// Cap-side piston area A_c = π bore²/4 (m²).
    pub cap_area_m2: f64,
    /// Rod-side annulus area A_r = π (bore² − rod²)/4 (m²).
    pub rod_area_m2: f64,
}

impl CylinderSpec {
    pub fn new(bore_m: f64, rod_m: f64, min_length_m: f64, max_length_m: f64) -> Self {
        let cap = PI * bore_m * bore_m / 4.0;
        Self {
            bore_m,
            rod_m,
            min_length_m,
            max_length_m,
            cap_area_m2: cap,
            rod_area_m2: cap - PI * rod_m * rod_m / 4.0,
        }
    }
    pub fn stroke_m(&self) -> f64 {
        self.max_length_m - self.min_length_m
    }
    /// Net hydraulic force F_hydr = A_c P_c − A_r P_r (SPEC §5), positive extending (N).
    #[inline]
    pub fn hydraulic_force_n(&self, p_cap_pa: f64, p_rod_pa: f64) -> f64 {
        self.cap_area_m2 * p_cap_pa - self.rod_area_m2 * p_rod_pa
    }
    /// Flow into the cap side (extending, v > 0) or into the rod side (retracting, v < 0) that
    /// moves the rod at `velocity_m_s` (m³/s, signed like v).
    #[inline]
    pub fn flow_for_velocity_m3s(&self, velocity_m_s: f64) -> f64 {
        if velocity_m_s >= 0.0 { self.cap_area_m2 * velocity_m_s } else { self.rod_area_m2 * velocity_m_s }
    }
}

/// A cylinder between two pins on either side of a revolute joint (boom, stick): the joint angle
/// is θ = offset − ψ, with ψ the angle the two pin radii enclose at the joint
/// (boom: θ2 = π − θ01A − θA1B − θB12, Eq. 3.74; stick: θ3 = π − θ12C − θC2D − θD23, Eq. 3.84).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinTriangle {
    /// Joint to the first pin (R1A, R2C) (m).
    pub r_a_m: f64,
    /// Joint to the second pin (R1B, R2D) (m).
    pub r_b_m: f64,
    /// π − θ01A − θB12 (boom) or π − θ12C − θD23 (stick) (rad).
    pub offset_rad: f64,
}

impl PinTriangle {
    /// (y, ∂y/∂θ) for a joint angle (Eq. 3.78–3.80).
    #[inline]
    pub fn length_from_angle(&self, theta: f64) -> (f64, f64) {
        let psi = self.offset_rad - theta;
        let (s, c) = psi.sin_cos();
        let rr = self.r_a_m * self.r_b_m;
        let y = (self.r_a_m * self.r_a_m + self.r_b_m * self.r_b_m - 2.0 * rr * c).max(0.0).sqrt();
        (y, -rr * s / y)
    }

    /// (θ, ∂θ/∂y) for a cylinder length (Eq. 3.73–3.75); `None` if the triangle cannot close.
    #[inline]
    pub fn angle_from_length(&self, y: f64) -> Option<(f64, f64)> {
        let rr = self.r_a_m * self.r_b_m;
        let c = (self.r_a_m * self.r_a_m + self.r_b_m * self.r_b_m - y * y) / (2.0 * rr);
        if !(c > -1.0 && c < 1.0) {
            return None;
        }
        let psi = c.acos();
        let s = (1.0 - c * c).sqrt();
        Some((self.offset_rad - psi, -y / (rr * s)))
    }

    /// The shortest and longest lengths the triangle can take (|Ra − Rb|, Ra + Rb).
    pub fn closable_range(&self) -> (f64, f64) {
        ((self.r_a_m - self.r_b_m).abs(), self.r_a_m + self.r_b_m)
    }
}

/// The bucket four-bar of Fig. 3.12 in the thesis' stick frame at the bucket pin O3 (C3):
/// x along the stick from O3 towards O2, angles positive clockwise in the r–z plane (so the
/// linkage side, away from the tractor, is +y). Pins: E (cylinder base, on the stick),
/// F (rocker pivot on the stick, at (R3I, RFI)), H (cylinder rod, rocker and link meet),
/// G (link GH to the bucket), with E = F + R_EF (cos α, sin α) and G at angle π − θ4 − θG34
/// from O3 (Eq. 3.109–3.110).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BucketFourBar {
    pub r_ef_m: f64,
    pub r_fh_m: f64,
    pub r_hg_m: f64,
    pub r_3g_m: f64,
    pub r_3i_m: f64,
    pub r_fi_m: f64,
    pub alpha_rad: f64,
    pub theta_g34_rad: f64,
    /// Assembly branch of the F–G–H triangle used by the joint → cylinder direction (±1); set
    /// when the machine is loaded so that it agrees with the forward chain of Eq. 3.93–3.101.
    pub(crate) branch: f64,
}

/// Pin positions of the four-bar in the stick frame (see [`BucketFourBar`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FourBarPins {
    pub e: [f64; 2],
    pub f: [f64; 2],
    pub h: [f64; 2],
    pub g: [f64; 2],
}

impl BucketFourBar {
    #[allow(clippy::too_many_arguments)] // the eight lengths and angles of Fig. 3.12
    pub(crate) fn new(
        r_ef_m: f64,
        r_fh_m: f64,
        r_hg_m: f64,
        r_3g_m: f64,
        r_3i_m: f64,
        r_fi_m: f64,
        alpha_rad: f64,
        theta_g34_rad: f64,
    ) -> Self {
        Self { r_ef_m, r_fh_m, r_hg_m, r_3g_m, r_3i_m, r_fi_m, alpha_rad, theta_g34_rad, branch: 1.0 }
    }

    #[inline]
    fn e(&self) -> [f64; 2] {
        let (s, c) = self.alpha_rad.sin_cos();
        [self.r_3i_m + self.r_ef_m * c, self.r_fi_m + self.r_ef_m * s]
    }

    /// The forward chain of Appendix A for one cylinder length: (θ4, ∂θ4/∂y4, H).
    /// `None` if a triangle cannot close.
    #[inline]
    fn forward(&self, y4: f64) -> Option<(f64, f64, [f64; 2])> {
        let (ef, fh) = (self.r_ef_m, self.r_fh_m);
        let c_efh = (ef * ef + fh * fh - y4 * y4) / (2.0 * ef * fh);
        if !(c_efh > -1.0 && c_efh < 1.0) {
            return None;
        }
        let (s, c) = (self.alpha_rad + c_efh.acos()).sin_cos();
        let h = [self.r_3i_m + fh * c, self.r_fi_m + fh * s];
        let t23h = h[1].atan2(h[0]);
        let r3h = h[0].hypot(h[1]);
        let c_h3g = (r3h * r3h + self.r_3g_m * self.r_3g_m - self.r_hg_m * self.r_hg_m) / (2.0 * r3h * self.r_3g_m);
        if !(c_h3g > -1.0 && c_h3g < 1.0) {
            return None;
        }
        let theta4 = wrap_angle(PI - (t23h + c_h3g.acos() + self.theta_g34_rad));
        Some((theta4, self.derivative(y4, h), h))
    }

    /// ∂θ4/∂y4 at a cylinder length whose pin H is known (Eq. 3.102–3.106, Appendix A: wEFH,
    /// w23H, wH3G, C4), without further trigonometric calls.
    #[inline]
    fn derivative(&self, y4: f64, h: [f64; 2]) -> f64 {
        let (ef, fh) = (self.r_ef_m, self.r_fh_m);
        let c_efh = (ef * ef + fh * fh - y4 * y4) / (2.0 * ef * fh);
        let s_efh = (1.0 - c_efh * c_efh).max(0.0).sqrt();
        let (rc, rs) = (h[0] - self.r_3i_m, h[1] - self.r_fi_m);
        let r3h2 = h[0] * h[0] + h[1] * h[1];
        let r3h = r3h2.sqrt();
        let c_h3g = (r3h2 + self.r_3g_m * self.r_3g_m - self.r_hg_m * self.r_hg_m) / (2.0 * r3h * self.r_3g_m);
        let s_h3g = (1.0 - c_h3g * c_h3g).max(0.0).sqrt();
        let w_efh = y4 / (ef * fh * s_efh);
        let w_23h = (self.r_3i_m * rc + self.r_fi_m * rs + fh * fh) / r3h2 * w_efh;
        let w_h3g =
            (self.r_fi_m * rc - self.r_3i_m * rs) * (self.r_3g_m * c_h3g - r3h) / (r3h2 * self.r_3g_m * s_h3g) * w_efh;
        -w_23h - w_h3g
    }

    /// θ4 and ∂θ4/∂y4 from the bucket cylinder length (Eq. 3.93–3.107).
    #[inline]
    pub fn angle_from_length(&self, y4: f64) -> Option<(f64, f64)> {
        self.forward(y4).map(|(t, d, _)| (t, d))
    }

    /// G for a bucket angle, and the two H candidates (branch +1 and −1).
    #[inline]
    fn g_and_h(&self, theta4: f64, branch: f64) -> Option<([f64; 2], [f64; 2])> {
        let (s, c) = (PI - theta4 - self.theta_g34_rad).sin_cos();
        let g = [self.r_3g_m * c, self.r_3g_m * s];
        let v = [g[0] - self.r_3i_m, g[1] - self.r_fi_m];
        let fg = v[0].hypot(v[1]);
        let (fh, hg) = (self.r_fh_m, self.r_hg_m);
        let c_gfh = (fh * fh + fg * fg - hg * hg) / (2.0 * fh * fg);
        if !(c_gfh > -1.0 && c_gfh < 1.0) {
            return None;
        }
        let psi = v[1].atan2(v[0]) + branch * c_gfh.acos();
        let (sp, cp) = psi.sin_cos();
        Some((g, [self.r_3i_m + fh * cp, self.r_fi_m + fh * sp]))
    }

    /// y4 and ∂y4/∂θ4 from the bucket angle (Eq. 3.109–3.121).
    #[inline]
    pub fn length_from_angle(&self, theta4: f64) -> Option<(f64, f64)> {
        let (_, h) = self.g_and_h(theta4, self.branch)?;
        let e = self.e();
        let y4 = (h[0] - e[0]).hypot(h[1] - e[1]);
        Some((y4, 1.0 / self.derivative(y4, h)))
    }

    /// Pin positions for a bucket angle (stick frame).
    pub fn pins(&self, theta4: f64) -> Option<FourBarPins> {
        let (g, h) = self.g_and_h(theta4, self.branch)?;
        Some(FourBarPins { e: self.e(), f: [self.r_3i_m, self.r_fi_m], h, g })
    }

    /// Pick the F–G–H branch that reproduces the forward chain at `theta4` (load time).
    pub(crate) fn choose_branch(&mut self, theta4: f64) -> bool {
        for b in [1.0, -1.0] {
            if let Some((_, h)) = self.g_and_h(theta4, b) {
                let e = self.e();
                let y4 = (h[0] - e[0]).hypot(h[1] - e[1]);
                if let Some((t, _, _)) = self.forward(y4)
                    && wrap_angle(t - theta4).abs() < 1e-9
                {
                    self.branch = b;
                    return true;
                }
            }
        }
        false
    }

    /// Sines of the three transmission angles at a cylinder length: at F between E and H, at O3
    /// between H and G, and at H between the rocker and the link (near 0 = toggle).
    pub(crate) fn transmission_sines(&self, y4: f64) -> Option<[f64; 3]> {
        let (_, _, h) = self.forward(y4)?;
        let (ef, fh) = (self.r_ef_m, self.r_fh_m);
        let c_efh = (ef * ef + fh * fh - y4 * y4) / (2.0 * ef * fh);
        let r3h = h[0].hypot(h[1]);
        let c_h3g = (r3h * r3h + self.r_3g_m * self.r_3g_m - self.r_hg_m * self.r_hg_m) / (2.0 * r3h * self.r_3g_m);
        let t = self.angle_from_length(y4)?.0;
        let (g, _) = self.g_and_h(t, self.branch)?;
        let hf = [self.r_3i_m - h[0], self.r_fi_m - h[1]];
        let hg = [g[0] - h[0], g[1] - h[1]];
        let cross = hf[0] * hg[1] - hf[1] * hg[0];
        let s_h = cross.abs() / (hf[0].hypot(hf[1]) * hg[0].hypot(hg[1]));
        Some([(1.0 - c_efh * c_efh).sqrt(), (1.0 - c_h3g * c_h3g).sqrt(), s_h])
    }
}

/// One swing cylinder of Fig. 3.9: rod pin K on the swing casting at R0K from the swing axis
/// O0, base pin J on the main frame at R0J; the angle K–O0–J is θK0J = θK0J(0) + θ1
/// (Eq. 3.66: θK0J = θMJ0 + π/2 + θ1 − θ10K).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingCylinderGeometry {
    pub r0k_m: f64,
    pub r0j_m: f64,
    /// θK0J at θ1 = 0 (rad).
    pub theta_k0j_zero_rad: f64,
}

impl SwingCylinderGeometry {
    /// (y, ∂y/∂θ1) (Eq. 3.67–3.68, the sign follows from the law of cosines).
    #[inline]
    pub fn length(&self, theta1: f64) -> (f64, f64) {
        let (s, c) = (self.theta_k0j_zero_rad + theta1).sin_cos();
        let rr = self.r0k_m * self.r0j_m;
        let y = (self.r0k_m * self.r0k_m + self.r0j_m * self.r0j_m - 2.0 * rr * c).max(0.0).sqrt();
        (y, rr * s / y)
    }
}

/// Both swing cylinder lengths and their Jacobian ∂y/∂θ1 at one swing angle (Eq. 3.72).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwingCylinders {
    /// [y1a, y1b] (m).
    pub length_m: [f64; 2],
    /// [∂y1a/∂θ1, ∂y1b/∂θ1] (m/rad).
    pub dlength_dtheta: [f64; 2],
}

impl SwingCylinders {
    /// Cylinder rod speeds for a swing rate (Eq. 3.72) (m/s).
    #[inline]
    pub fn velocities(&self, theta1_rate: f64) -> [f64; 2] {
        [self.dlength_dtheta[0] * theta1_rate, self.dlength_dtheta[1] * theta1_rate]
    }
    /// Swing torque from the two cylinder forces: τ1 = Σ (∂y/∂θ1) f (N·m).
    #[inline]
    pub fn torque(&self, forces_n: &[f64; 2]) -> f64 {
        self.dlength_dtheta[0] * forces_n[0] + self.dlength_dtheta[1] * forces_n[1]
    }
}
