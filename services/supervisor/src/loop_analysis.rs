//! Loop analysis of the velocity/flow loop (Fig. 4.30–4.32): gain and phase margins, their
//! crossover frequencies and Bode data.
//!
//! The loop is broken at the flow error e_Q. Going round it: G_CQ (Eq. 4.55) → Q_in → inverse
//! dead band (cancels the spool dead band) → spool G_sp (Eq. 4.4 normalised to unit DC gain,
//! with its 12.5 ms delay) → flow K_flow · Q → cylinder speed Q/A → position 1/s (the plant of
//! Eq. 4.50 is K_flow e^{−τs}/(s(s²/ω_n² + 2ζ s/ω_n + 1))) → the state filter's velocity output
//! V_f/Y = s·G_fy (Eq. 4.54) → vel2flow (× A) → e_Q. The areas cancel and so do the plant's
//! integrator and the filter's differentiator:
//!
//! L(s) = K_flow · G_CQ(s) · G_sp(s) · G_fy(s),  G_fy = 1/(s²/ω_f² + 2ζ s/ω_f + 1).
//!
//! With Table 4.1 as decoded in SPEC §4 this gives PM = 85.7° at 0.80 Hz and GM = 8.72 at
//! 10.86 Hz; the thesis's Fig. 4.32 reports 85.6° @ 0.8 Hz and 8.78 @ 10.7 Hz. The phase is
//! summed factor by factor (each continuous in ω), so no unwrapping is needed.
//!
//! [`LoopModel::loop_gain_discrete`] evaluates the same loop with the *implemented* Tustin
//! filters (lead biquad, trapezoidal PI, state-filter biquad) at z = e^{jωT}, which checks the
//! code against the design.

use serde::Serialize;

use crate::compensator::DoubleLeadPiParams;
use crate::config::SupervisorConfig;
use crate::tustin::{Biquad, Complex, Tf2, TustinError};

/// Spool position loop of Eq. 4.4: X_sp/V_in = k ω_n² e^{−τs}/(s² + 2ζω_n s + ω_n²), here with
/// unit DC gain (the valve map inverts k).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpoolModel {
    /// ω_n² (rad²/s²): 1947 in Eq. 4.4.
    pub omega_n_sq: f64,
    /// 2ζω_n (rad/s): 62.1 in Eq. 4.4.
    pub two_zeta_omega_n: f64,
    /// Pure delay τ (s): 0.0125, half the 40 Hz PWM period.
    pub delay_s: f64,
}

impl SpoolModel {
    /// Eq. 4.4 (ω_n = 44.1 rad/s, ζ = 0.703, 12.5 ms).
    pub const EQ_4_4: SpoolModel = SpoolModel { omega_n_sq: 1947.0, two_zeta_omega_n: 62.1, delay_s: 0.0125 };

    fn rational(&self) -> Tf2 {
        Tf2 { num: [self.omega_n_sq, 0.0, 0.0], den: [self.omega_n_sq, self.two_zeta_omega_n, 1.0] }
    }
}

/// Everything in L(s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopModel {
    pub compensator: DoubleLeadPiParams,
    /// ω_f (rad/s) and ζ of the state filter.
    pub omega_f: f64,
    pub zeta_f: f64,
    pub spool: SpoolModel,
    /// K_flow (Eq. 4.51), 1 nominal.
    pub k_flow: f64,
    /// Control period (s), for the discrete evaluation.
    pub period_s: f64,
}

/// Stability margins. Serialises to exactly the `henre analyze loop --json` contract.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Margins {
    /// 1/|L| at the phase crossover (∠L = −180°), as a ratio (not dB).
    pub gain_margin: f64,
    pub gain_margin_hz: f64,
    /// 180° + ∠L at the gain crossover (|L| = 1).
    pub phase_margin_deg: f64,
    pub phase_margin_hz: f64,
}

/// One Bode sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BodePoint {
    pub hz: f64,
    pub magnitude_db: f64,
    /// Continuous (unwrapped) phase (deg).
    pub phase_deg: f64,
}

/// Why margins could not be found.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum LoopError {
    #[error("the loop gain never crosses 1 between {lo_hz} and {hi_hz} Hz (K_Q = {k_q}): no phase margin")]
    NoGainCrossover { lo_hz: f64, hi_hz: f64, k_q: f64 },
    #[error("the loop phase never crosses −180° between {lo_hz} and {hi_hz} Hz: no gain margin")]
    NoPhaseCrossover { lo_hz: f64, hi_hz: f64 },
    #[error("invalid loop model: {0}")]
    Invalid(&'static str),
    #[error(transparent)]
    Tustin(#[from] TustinError),
}

const F_LO_HZ: f64 = 1e-3;
const F_HI_HZ: f64 = 1e3;
const SCAN: usize = 6000;

fn quad_arg(c: &[f64; 3], w: f64) -> f64 {
    // arg of c0 − c2 ω² + j c1 ω with c1 ≥ 0: continuous in [0, π].
    (c[1] * w).atan2(c[0] - c[2] * w * w)
}

impl LoopModel {
    /// The loop as configured (Table 4.1 by default), K_flow = 1, Eq. 4.4 spool.
    pub fn from_config(cfg: &SupervisorConfig) -> Self {
        Self {
            compensator: cfg.compensator.params(),
            omega_f: cfg.state_filter.omega_f_rad_s(),
            zeta_f: cfg.state_filter.zeta,
            spool: SpoolModel::EQ_4_4,
            k_flow: 1.0,
            period_s: cfg.period_s,
        }
    }

    fn check(&self) -> Result<(), LoopError> {
        let p = &self.compensator;
        let all = [p.k_q, p.omega_zl, p.omega_pl, p.omega_pi, p.zeta, self.omega_f, self.zeta_f, self.k_flow];
        if all.iter().any(|x| !x.is_finite()) {
            return Err(LoopError::Invalid("a parameter is not finite"));
        }
        if p.k_q < 0.0 || self.k_flow < 0.0 || p.omega_pi <= 0.0 || self.omega_f <= 0.0 {
            return Err(LoopError::Invalid("K_Q, K_flow must be ≥ 0 and ω_PI, ω_f > 0"));
        }
        Ok(())
    }

    /// |L(jω)| and the continuous phase ∠L(jω) (rad).
    pub fn loop_gain_polar(&self, w: f64) -> (f64, f64) {
        let p = &self.compensator;
        let lead = p.lead_tf();
        let filt = Tf2::low_pass(self.omega_f, self.zeta_f);
        let spool = self.spool.rational();
        let mag = p.k_q * self.k_flow * lead.eval_jw(w).abs() * (1.0 + (w / p.omega_pi).powi(2)).sqrt() / w
            * spool.eval_jw(w).abs()
            * filt.eval_jw(w).abs();
        let phase = quad_arg(&lead.num, w) - quad_arg(&lead.den, w) + (w / p.omega_pi).atan()
            - std::f64::consts::FRAC_PI_2
            - quad_arg(&spool.den, w)
            - w * self.spool.delay_s
            - quad_arg(&filt.den, w);
        (mag, phase)
    }

    /// L(jω) as a complex number.
    pub fn loop_gain(&self, w: f64) -> Complex {
        let (m, ph) = self.loop_gain_polar(w);
        Complex::from_phase(ph).scale(m)
    }

    /// L with the implemented discrete compensator and state filter at z = e^{jωT} (spool and
    /// plant continuous).
    pub fn loop_gain_discrete(&self, w: f64) -> Result<Complex, LoopError> {
        let t = self.period_s;
        let p = &self.compensator;
        let lead = Biquad::tustin(&p.lead_tf(), t)?.eval_z(w, t);
        // Trapezoidal PI: K_Q (1/ω_PI + (T/2)(1 + z⁻¹)/(1 − z⁻¹)).
        let z1 = Complex::from_phase(-w * t);
        let integ = ((Complex::ONE + z1) / (Complex::ONE + z1.scale(-1.0))).scale(0.5 * t);
        let pi = (integ + Complex::new(1.0 / p.omega_pi, 0.0)).scale(p.k_q);
        let filt = Biquad::tustin(&Tf2::low_pass(self.omega_f, self.zeta_f), t)?.eval_z(w, t);
        let spool = self.spool.rational().eval_jw(w) * Complex::from_phase(-w * self.spool.delay_s);
        Ok((lead * pi * filt * spool).scale(self.k_flow))
    }

    /// Bode data on `n` log-spaced frequencies in [lo_hz, hi_hz].
    pub fn bode(&self, lo_hz: f64, hi_hz: f64, n: usize) -> Vec<BodePoint> {
        let n = n.max(2);
        (0..n)
            .map(|k| {
                let hz = lo_hz * (hi_hz / lo_hz).powf(k as f64 / (n - 1) as f64);
                let (m, ph) = self.loop_gain_polar(2.0 * std::f64::consts::PI * hz);
                BodePoint { hz, magnitude_db: 20.0 * m.log10(), phase_deg: ph.to_degrees() }
            })
            .collect()
    }

    /// First gain crossover and first phase crossover between 1 mHz and 1 kHz, each refined by
    /// bisection.
    pub fn margins(&self) -> Result<Margins, LoopError> {
        self.check()?;
        let two_pi = 2.0 * std::f64::consts::PI;
        let w_at = |k: usize| two_pi * F_LO_HZ * (F_HI_HZ / F_LO_HZ).powf(k as f64 / SCAN as f64);
        let find = |g: &dyn Fn(f64) -> f64| -> Option<f64> {
            // First sign change of g from + to − along the scan, then bisection on log ω.
            let mut prev = g(w_at(0));
            for k in 1..=SCAN {
                let cur = g(w_at(k));
                if prev > 0.0 && cur <= 0.0 {
                    let (mut a, mut b) = (w_at(k - 1).ln(), w_at(k).ln());
                    for _ in 0..60 {
                        let m = 0.5 * (a + b);
                        if g(m.exp()) > 0.0 { a = m } else { b = m }
                    }
                    return Some((0.5 * (a + b)).exp());
                }
                prev = cur;
            }
            None
        };
        let wc = find(&|w| self.loop_gain_polar(w).0.ln()).ok_or(LoopError::NoGainCrossover {
            lo_hz: F_LO_HZ,
            hi_hz: F_HI_HZ,
            k_q: self.compensator.k_q,
        })?;
        let wp = find(&|w| self.loop_gain_polar(w).1 + std::f64::consts::PI)
            .ok_or(LoopError::NoPhaseCrossover { lo_hz: F_LO_HZ, hi_hz: F_HI_HZ })?;
        Ok(Margins {
            gain_margin: 1.0 / self.loop_gain_polar(wp).0,
            gain_margin_hz: wp / two_pi,
            phase_margin_deg: 180.0 + self.loop_gain_polar(wc).1.to_degrees(),
            phase_margin_hz: wc / two_pi,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> LoopModel {
        LoopModel::from_config(&SupervisorConfig::default())
    }

    /// Thesis Fig. 4.32: Gm = 8.78 @ 10.7 Hz, Pm = 85.6° @ 0.8 Hz.
    #[test]
    fn table_4_1_margins_within_10_percent_of_the_thesis() {
        let m = model().margins().unwrap();
        let close = |a: f64, b: f64| (a / b - 1.0).abs() < 0.10;
        assert!(close(m.gain_margin, 8.78), "{m:?}");
        assert!(close(m.gain_margin_hz, 10.7), "{m:?}");
        assert!(close(m.phase_margin_deg, 85.6), "{m:?}");
        assert!(close(m.phase_margin_hz, 0.8), "{m:?}");
        // SPEC §4's own figures for the decoded table, to 0.5 %.
        assert!((m.phase_margin_deg - 85.7).abs() < 0.1, "{m:?}");
        assert!((m.gain_margin / 8.72 - 1.0).abs() < 0.005 && (m.gain_margin_hz / 10.86 - 1.0).abs() < 0.005, "{m:?}");
    }

    #[test]
    fn json_contract_has_exactly_the_four_keys() {
        let v = serde_json::to_value(model().margins().unwrap()).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["gain_margin", "gain_margin_hz", "phase_margin_deg", "phase_margin_hz"]);
        assert!(v.as_object().unwrap().values().all(|x| x.as_f64().is_some_and(f64::is_finite)));
    }

    #[test]
    fn polar_form_agrees_with_the_complex_product() {
        let m = model();
        let p = m.compensator;
        for hz in [0.05, 0.8, 7.0, 10.8, 30.0] {
            let w = 2.0 * std::f64::consts::PI * hz;
            let s_pi = Complex::new(1.0, w / p.omega_pi) / Complex::new(0.0, w);
            let lead = p.lead_tf().eval_jw(w);
            let spool = m.spool.rational().eval_jw(w) * Complex::from_phase(-w * m.spool.delay_s);
            let filt = Tf2::low_pass(m.omega_f, m.zeta_f).eval_jw(w);
            let direct = (lead * s_pi).scale(p.k_q) * spool * filt;
            let l = m.loop_gain(w);
            assert!((l.re - direct.re).abs() < 1e-9 * direct.abs() && (l.im - direct.im).abs() < 1e-9 * direct.abs());
        }
    }

    #[test]
    fn implemented_discrete_loop_is_close_to_the_design() {
        let m = model();
        for hz in [0.8, 5.0, 10.8] {
            let w = 2.0 * std::f64::consts::PI * hz;
            let c = m.loop_gain(w);
            let d = m.loop_gain_discrete(w).unwrap();
            assert!((d.abs() / c.abs() - 1.0).abs() < 0.03, "{hz} Hz: {} vs {}", d.abs(), c.abs());
            assert!((d / c).arg().abs() < 0.03, "{hz} Hz phase");
        }
    }

    #[test]
    fn higher_k_flow_and_k_q_shrink_the_gain_margin() {
        let base = model().margins().unwrap();
        let hot = LoopModel { k_flow: 1.5, ..model() }.margins().unwrap();
        assert!((hot.gain_margin * 1.5 / base.gain_margin - 1.0).abs() < 1e-6);
        let mut m = model();
        m.compensator.k_q = 20.0;
        assert!(m.margins().unwrap().phase_margin_deg < base.phase_margin_deg);
        m.compensator.k_q = 0.0;
        assert!(matches!(m.margins(), Err(LoopError::NoGainCrossover { .. })));
    }

    #[test]
    fn bode_is_log_spaced_and_matches_the_margins() {
        let m = model();
        let b = m.bode(0.01, 100.0, 401);
        assert_eq!(b.len(), 401);
        assert!((b[0].hz - 0.01).abs() < 1e-12 && (b[400].hz - 100.0).abs() < 1e-9);
        // Magnitude falls through 0 dB near 0.8 Hz and the phase passes −180° near 10.9 Hz.
        let cross = b.windows(2).find(|w| w[0].magnitude_db > 0.0 && w[1].magnitude_db <= 0.0).unwrap();
        assert!((cross[0].hz - 0.8).abs() < 0.05);
        let ph = b.windows(2).find(|w| w[0].phase_deg > -180.0 && w[1].phase_deg <= -180.0).unwrap();
        assert!((ph[0].hz - 10.86).abs() < 0.5);
    }
}
