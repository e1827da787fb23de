//! Double-lead-PI velocity/flow compensator G_CQ (Eq. 4.55, Fig. 4.30):
//!
//! G_CQ(s) = K_Q · (s²/ω_zL² + 2ζ s/ω_zL + 1)/(s²/ω_pL² + 2ζ s/ω_pL + 1) · (s/ω_PI + 1)/s.
//!
//! The lead zeros cancel the spool poles of Eq. 4.4 (≈ 7 Hz, ζ ≈ 0.7); the pole at zero of the
//! PI part drives the steady velocity (flow) error to zero, which also removes the ramp error
//! Δ/((1+Δ)K_p) of Eq. 4.52 caused by a flow gain K_flow = 1 + Δ ≠ 1. Table 4.1 as decoded in
//! SPEC §4: K_Q = 5 (1/s), ω_zL = 7·2π, ω_pL = 20·2π, ω_PI = 8·2π rad/s, ζ = 1/√2.
//!
//! Discretisation: Tustin at 1 kHz, the PI part separated from and placed *after* the lead so
//! that the anti-windup acts on the integrator alone (§4.4.2). With x the lead output, the PI
//! part is K_Q (x/ω_PI + ∫x dt); its trapezoidal integral is exactly Tustin's map of 1/s.
//!
//! Anti-windup (our reading of "modifying the saturation points of the nonlinearity in the
//! anti-windup algorithm depending on the sign of v*_dc", §4.4.3): the valve input
//! Q_in = Q_cmd + G_CQ e_Q is limited to `[0, Q_max⁺]` while v*_dc > 0, to `[−Q_max⁻, 0]`
//! while v*_dc < 0 and to `[0, 0]` while v*_dc = 0 — the compensator may slow a motion but
//! never reverse the flow the operator asked for, and the integrator is reset while the
//! cylinder is asked to stand still. The integrator is clamped to the headroom left between the
//! feed-forward plus proportional part and the active limit (never pushed past zero by the
//! clamp), so leaving saturation is immediate. K_Q = 0 gives the P-only controller.

use crate::tustin::{Biquad, Tf2, TustinError};

/// Parameters of Eq. 4.55.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoubleLeadPiParams {
    /// K_Q (1/s). 0 selects P-only control (Q_in = Q_cmd).
    pub k_q: f64,
    /// ω_zL: lead zeros (rad/s).
    pub omega_zl: f64,
    /// ω_pL: lead poles (rad/s).
    pub omega_pl: f64,
    /// ω_PI: PI zero (rad/s).
    pub omega_pi: f64,
    /// ζ of the lead zeros and poles.
    pub zeta: f64,
}

impl DoubleLeadPiParams {
    /// The continuous lead part (without K_Q and PI).
    pub fn lead_tf(&self) -> Tf2 {
        Tf2::double_lead(self.omega_zl, self.omega_pl, self.zeta)
    }
}

/// The flow interval the valve input Q_in may take in this cycle (m³/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowLimits {
    pub lo: f64,
    pub hi: f64,
}

impl FlowLimits {
    /// Sign-dependent saturation points from v*_dc and the valve's rated flows (both > 0).
    #[inline]
    pub fn for_direction(v_dc_star: f64, q_max_extend: f64, q_max_retract: f64) -> Self {
        if v_dc_star > 0.0 {
            Self { lo: 0.0, hi: q_max_extend }
        } else if v_dc_star < 0.0 {
            Self { lo: -q_max_retract, hi: 0.0 }
        } else {
            Self { lo: 0.0, hi: 0.0 }
        }
    }
}

/// One actuator's G_CQ with its anti-windup.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoubleLeadPi {
    params: DoubleLeadPiParams,
    lead: Biquad,
    /// K_Q · T / 2, the trapezoidal integrator gain.
    half_kt: f64,
    /// K_Q / ω_PI, the proportional gain of the PI part.
    kp_pi: f64,
    integrator: f64,
    last_lead: f64,
    saturated: bool,
}

impl DoubleLeadPi {
    pub fn new(params: DoubleLeadPiParams, period_s: f64) -> Result<Self, TustinError> {
        let lead = Biquad::tustin(&params.lead_tf(), period_s)?;
        Ok(Self {
            params,
            lead,
            half_kt: 0.5 * params.k_q * period_s,
            kp_pi: params.k_q / params.omega_pi,
            integrator: 0.0,
            last_lead: 0.0,
            saturated: false,
        })
    }

    pub fn params(&self) -> &DoubleLeadPiParams {
        &self.params
    }

    /// One cycle: flow error `e_q` = Q_cmd − vel2flow(v_f), feed-forward `q_cmd`, and the
    /// limits of Q_in. Returns Q_in = Q_cmd + G_CQ e_Q within `limits`.
    #[inline]
    pub fn step(&mut self, e_q: f64, q_cmd: f64, limits: FlowLimits) -> f64 {
        let x = self.lead.step(e_q);
        let p = self.kp_pi * x;
        if limits.lo == 0.0 && limits.hi == 0.0 {
            // v*_dc = 0: integrator reset (§4.4.3).
            self.integrator = 0.0;
            self.last_lead = x;
            self.saturated = true;
            return 0.0;
        }
        let mut i = self.integrator + self.half_kt * (x + self.last_lead);
        self.last_lead = x;
        let base = q_cmd + p;
        let i_lo = (limits.lo - base).min(0.0);
        let i_hi = (limits.hi - base).max(0.0);
        let u_free = base + i;
        self.saturated = u_free < limits.lo || u_free > limits.hi;
        i = i.clamp(i_lo, i_hi);
        self.integrator = i;
        (base + i).clamp(limits.lo, limits.hi)
    }

    /// The integrator state K_Q ∫x dt (m³/s).
    pub fn integrator(&self) -> f64 {
        self.integrator
    }

    /// Whether the last output was limited.
    pub fn saturated(&self) -> bool {
        self.saturated
    }

    /// Zero every state (bumpless restart from rest).
    pub fn reset(&mut self) {
        self.lead.reset_steady(0.0);
        self.integrator = 0.0;
        self.last_lead = 0.0;
        self.saturated = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tustin::rad_s;

    const T: f64 = 1e-3;
    const WIDE: FlowLimits = FlowLimits { lo: -1.0, hi: 1.0 };

    fn table_4_1() -> DoubleLeadPiParams {
        DoubleLeadPiParams {
            k_q: 5.0,
            omega_zl: rad_s(7.0),
            omega_pl: rad_s(20.0),
            omega_pi: rad_s(8.0),
            zeta: 0.5f64.sqrt(),
        }
    }

    /// G_CQ(jω) of Eq. 4.55.
    fn g_cq(p: &DoubleLeadPiParams, w: f64) -> crate::tustin::Complex {
        let pi = crate::tustin::Complex::new(1.0, w / p.omega_pi) / crate::tustin::Complex::new(0.0, w);
        (p.lead_tf().eval_jw(w) * pi).scale(p.k_q)
    }

    #[test]
    fn sine_response_matches_eq_4_55() {
        let p = table_4_1();
        for hz in [0.5, 2.0, 7.0, 15.0] {
            let mut c = DoubleLeadPi::new(p, T).unwrap();
            let w = rad_s(hz);
            // In steady state the output of sin(ωt) is |G| sin(ωt + ∠G) plus the constant the
            // integrator picked up from the start; remove it by a full-period mean.
            let n = 8000;
            let per = (1.0 / (hz * T)).round() as usize;
            let mut ys = Vec::with_capacity(n);
            for k in 0..n {
                ys.push(c.step((w * k as f64 * T).sin(), 0.0, FlowLimits { lo: -1e9, hi: 1e9 }));
            }
            let tail = &ys[n - per..];
            let mean = tail.iter().sum::<f64>() / per as f64;
            let amp = tail.iter().map(|y| (y - mean).abs()).fold(0.0, f64::max);
            let g = g_cq(&p, w).abs();
            assert!((amp / g - 1.0).abs() < 0.02, "{hz} Hz: amplitude {amp} vs |G_CQ| {g}");
        }
    }

    #[test]
    fn step_response_ramps_with_k_q_after_the_lead_transient() {
        // For a unit step e_Q, G_CQ/s → K_Q t + K_Q/ω_PI + K_Q·(lead's first moment) as t → ∞.
        let p = table_4_1();
        let mut c = DoubleLeadPi::new(p, T).unwrap();
        let (mut y, n) = (0.0, 2000);
        for _ in 0..n {
            y = c.step(1.0, 0.0, FlowLimits { lo: -100.0, hi: 100.0 });
        }
        // Lead first moment: d/ds of (N/D) at 0 = 2ζ/ω_z − 2ζ/ω_p.
        let z = p.zeta;
        let lead_moment = 2.0 * z / p.omega_zl - 2.0 * z / p.omega_pl;
        // The trapezoidal integral of a step sampled from k = 0 is T·(k + ½).
        let t = (n as f64 - 0.5) * T;
        let expected = p.k_q * (t + 1.0 / p.omega_pi + lead_moment);
        assert!((y - expected).abs() < 1e-3, "{y} vs {expected}");
    }

    #[test]
    fn p_only_passes_the_feed_forward() {
        let mut p = table_4_1();
        p.k_q = 0.0;
        let mut c = DoubleLeadPi::new(p, T).unwrap();
        for k in 0..100 {
            let q = 1e-4 * k as f64;
            assert_eq!(c.step(0.3, q, WIDE), q);
        }
    }

    #[test]
    fn anti_windup_leaves_saturation_at_once() {
        let p = table_4_1();
        let lim = FlowLimits { lo: 0.0, hi: 5e-4 };
        let mut aw = DoubleLeadPi::new(p, T).unwrap();
        // A plain PI on the same lead output, without clamping, for comparison.
        let mut lead = Biquad::tustin(&p.lead_tf(), T).unwrap();
        let (mut free_i, mut last) = (0.0, 0.0);
        // 2 s of a large positive error (cylinder stalled): the output saturates at hi.
        for _ in 0..2000 {
            assert!(aw.step(2e-4, 3e-4, lim) <= lim.hi);
            let x = lead.step(2e-4);
            free_i += 0.5 * p.k_q * T * (x + last);
            last = x;
        }
        assert!(aw.saturated());
        assert!(aw.integrator() <= lim.hi, "integrator {}", aw.integrator());
        assert!(free_i > 3.0 * lim.hi, "the unclamped integrator winds up: {free_i}");
        // The error reverses: the clamped output leaves the limit within 20 ms, the unclamped PI
        // only after it has integrated its excess away (> 1 s).
        let mut left = None;
        let mut free_left = None;
        for k in 0..3000 {
            let u = aw.step(-2e-4, 3e-4, lim);
            if left.is_none() && u < lim.hi - 1e-6 {
                left = Some(k);
            }
            let x = lead.step(-2e-4);
            free_i += 0.5 * p.k_q * T * (x + last);
            last = x;
            if free_left.is_none() && 3e-4 + p.k_q / p.omega_pi * x + free_i < lim.hi - 1e-6 {
                free_left = Some(k);
            }
        }
        assert!(matches!(left, Some(k) if k < 20), "left saturation after {left:?} ms");
        assert!(matches!(free_left, Some(k) if k > 1000), "unclamped left after {free_left:?} ms");
    }

    #[test]
    fn direction_limits_reset_the_integrator_and_never_reverse_flow() {
        let p = table_4_1();
        let mut c = DoubleLeadPi::new(p, T).unwrap();
        let ext = FlowLimits::for_direction(0.01, 5e-4, 4e-4);
        for _ in 0..500 {
            c.step(1e-4, 2e-4, ext);
        }
        assert!(c.integrator() > 0.0);
        // A large negative error while extension is requested: output held at 0, not reversed.
        let u = c.step(-1.0, 2e-4, ext);
        assert_eq!(u, 0.0);
        // v*_dc = 0: limits [0, 0] reset the integrator.
        assert_eq!(c.step(1e-3, 0.0, FlowLimits::for_direction(0.0, 5e-4, 4e-4)), 0.0);
        assert_eq!(c.integrator(), 0.0);
        let ret = FlowLimits::for_direction(-0.01, 5e-4, 4e-4);
        assert_eq!((ret.lo, ret.hi), (-4e-4, 0.0));
        assert!(c.step(-1.0, -1.0, ret) >= -4e-4);
    }
}
