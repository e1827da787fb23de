//! The DiMaio impedance soil model on the bucket tip (DiMaio et al. 1998 as modified in the
//! thesis §6.2, Eq. 6.2–6.10; SPEC §6).
//!
//! Bucket frame: α = φ − π + δ (Eq. 6.2); R(α) is the rotation taking bucket-frame (t, n) to
//! (r, z), so the tangential axis is e_t = (cos α, sin α) and the normal axis
//! e_n = (−sin α, cos α).
//!
//! - Damping (Eq. 6.3–6.4): (f_t, f_n) = −diag(S_p b_to, S_p b_no)·Rᵀ(α)(ṙ, ż),
//!   τ_b = −S_p b_αo α̇ (α̇ = φ̇).
//! - Stiffness about the stiffness centre (Eq. 6.5–6.6): (f_t, f_n) = k·Rᵀ(α)(r_c − r, z_c − z),
//!   τ_k = k_α (α_c − α). The printed Eq. 6.5 carries an extra minus sign; with it the spring
//!   would push the tip *away* from the centre (a negative stiffness that makes energy), so the
//!   restoring sign is the one implemented — the force here is always the force *on the bucket*.
//! - Shear-off (Eq. 6.7): when |f_n| (total normal force, stiffness + damping) ≥ S·w·d_p the
//!   centre resets to the tip (r_c, z_c, α_c) = (r, z, α). The magnitude is used because the
//!   printed sign of n depends on a figure convention that the text does not fix.
//! - The centre follows the tip through a low-pass filter, faster tangentially (Eq. 6.8), written
//!   in the bucket frame (Eq. 6.9): ṫ_c = −(λ/T_rt)(t_c − t), ṅ_c = −(1/T_rn)(n_c − n), integrated
//!   exactly over a step (exponential decay of the offset), so any step size is stable.
//! - Accumulation factor (Eq. 6.10): λ = 0 if t < t_c and V_load ≥ V_max;
//!   (V_max − V_load)/V_max if t < t_c and 0 < V_load < V_max; 1 otherwise. t and t_c are the
//!   tangential coordinates of the tip and of the centre: t < t_c means the tip is ahead of the
//!   centre against e_t — the bucket is being driven forward, with its teeth (t points into
//!   the bucket, opposite the teeth), through the soil, so filling the bucket stops the
//!   tangential relief and the force builds until the hydraulics stall.
//!
//! Energy: with U = ½k|p − p_c|², the soil's power on the tip is −dU/dt − k(p − p_c)·ṗ_c, and
//! the centre update makes the last term ≥ 0 (a positive semi-definite rate matrix); shear-off
//! and leaving the soil drop U to 0. So the soil never does net work on a tip over a closed
//! path that starts unloaded: it cannot push a bucket held still into motion.

use crate::config::ImpedanceConfig;
use crate::types::Wrench;

/// What the DiMaio model needs from the rest of the soil for one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CutState {
    /// Depth of the tip below the surface it cuts, d_p (m).
    pub depth_m: f64,
    /// Cutting area S_p (m²).
    pub area_m2: f64,
    /// V_load (m³).
    pub v_load_m3: f64,
    /// V_max (m³).
    pub v_max_m3: f64,
    /// Bucket width w (m).
    pub width_m: f64,
}

/// The stiffness centre (r_c, z_c, α_c) while the tip is in the soil.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StiffnessCentre {
    /// r_c (m).
    pub r_m: f64,
    /// z_c (m).
    pub z_m: f64,
    /// α_c (rad).
    pub alpha_rad: f64,
}

/// Result of one DiMaio step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DimaioOut {
    pub wrench: Wrench,
    pub sheared: bool,
    pub lambda: f64,
}

/// Wrap an angle difference into (−π, π].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    if a > -std::f64::consts::PI && a <= std::f64::consts::PI {
        return a;
    }
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// α of Eq. 6.2.
pub(crate) fn alpha_of(phi_rad: f64, delta_rad: f64) -> f64 {
    phi_rad - std::f64::consts::PI + delta_rad
}

/// Accumulation factor λ (Eq. 6.10). `ahead` is t < t_c.
pub fn accumulation_lambda(ahead: bool, v_load_m3: f64, v_max_m3: f64) -> f64 {
    if !ahead {
        1.0
    } else if v_load_m3 >= v_max_m3 {
        0.0
    } else if v_load_m3 > 0.0 {
        (v_max_m3 - v_load_m3) / v_max_m3
    } else {
        1.0
    }
}

/// A tip entering the soil: the centre is where it enters.
pub(crate) fn centre_at(r: f64, z: f64, alpha: f64) -> StiffnessCentre {
    StiffnessCentre { r_m: r, z_m: z, alpha_rad: alpha }
}

/// One step in the soil: move the centre (Eq. 6.9–6.10), compute damping and stiffness
/// (Eq. 6.3–6.6), test shear-off (Eq. 6.7). `tip` = [θ, r, z, φ], `rate` = [v_θ, ṙ, ż, φ̇].
pub(crate) fn step(
    p: &ImpedanceConfig,
    centre: &mut StiffnessCentre,
    tip: &[f64; 4],
    rate: &[f64; 4],
    cut: &CutState,
    dt_s: f64,
) -> DimaioOut {
    let (r, z) = (tip[1], tip[2]);
    let alpha = alpha_of(tip[3], p.delta_rad);
    let (s, c) = alpha.sin_cos();
    // Offset of the tip from the centre in the bucket frame: (t − t_c, n − n_c).
    let (er, ez) = (r - centre.r_m, z - centre.z_m);
    let e_t = c * er + s * ez;
    let e_n = -s * er + c * ez;
    let lambda = accumulation_lambda(e_t < 0.0, cut.v_load_m3, cut.v_max_m3);
    // Exact first-order decay of the offset over the step (Eq. 6.9).
    let e_t = e_t * (-lambda * dt_s / p.t_rt_s).exp();
    let e_n = e_n * (-dt_s / p.t_rn_s).exp();
    let e_a = wrap_pi(alpha - centre.alpha_rad) * (-dt_s / p.t_alpha_s).exp();
    centre.r_m = r - (c * e_t - s * e_n);
    centre.z_m = z - (s * e_t + c * e_n);
    centre.alpha_rad = alpha - e_a;

    // Rates in the bucket frame.
    let v_t = c * rate[1] + s * rate[2];
    let v_n = -s * rate[1] + c * rate[2];
    let sp = cut.area_m2;
    let fb_t = -sp * p.damping_t_ns_per_m3 * v_t;
    let fb_n = -sp * p.damping_n_ns_per_m3 * v_n;
    let tau_b = -sp * p.damping_alpha_nms_per_m2 * rate[3];
    let f_swing = -sp * p.damping_swing_ns_per_m3 * rate[0];

    let mut fk_t = -p.stiffness_n_per_m * e_t;
    let mut fk_n = -p.stiffness_n_per_m * e_n;
    let mut tau_k = -p.rot_stiffness_nm_per_rad * e_a;

    let limit = p.shear_strength_pa * cut.width_m * cut.depth_m;
    let sheared = (fk_n + fb_n).abs() >= limit;
    if sheared {
        *centre = centre_at(r, z, alpha);
        fk_t = 0.0;
        fk_n = 0.0;
        tau_k = 0.0;
    }
    let f_t = fk_t + fb_t;
    let f_n = fk_n + fb_n;
    DimaioOut {
        wrench: Wrench {
            f_swing_n: f_swing,
            f_r_n: c * f_t - s * f_n,
            f_z_n: s * f_t + c * f_n,
            tau_phi_nm: tau_k + tau_b,
        },
        sheared,
        lambda,
    }
}

/// Unit tangential and normal axes (e_t, e_n) in (r, z) for bucket angle φ (Eq. 6.2).
pub fn bucket_axes(phi_rad: f64, delta_rad: f64) -> ([f64; 2], [f64; 2]) {
    let (s, c) = alpha_of(phi_rad, delta_rad).sin_cos();
    ([c, s], [-s, c])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_pi_lands_in_the_half_open_interval() {
        for a in [0.0, 1.0, -1.0, PI, -PI, 3.5, -3.5, 7.0 * PI, -7.0 * PI + 0.1, 100.0] {
            let w = wrap_pi(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12, "{a} → {w}");
            assert!(((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs() < 1e-9);
        }
        assert_eq!(wrap_pi(-PI), PI);
    }

    #[test]
    fn lambda_follows_eq_6_10() {
        assert_eq!(accumulation_lambda(true, 0.07, 0.07), 0.0);
        assert_eq!(accumulation_lambda(true, 0.08, 0.07), 0.0);
        assert!((accumulation_lambda(true, 0.0175, 0.07) - 0.75).abs() < 1e-15);
        assert_eq!(accumulation_lambda(true, 0.0, 0.07), 1.0);
        assert_eq!(accumulation_lambda(false, 0.07, 0.07), 1.0);
    }
}
