//! Second-order continuous transfer functions and their Tustin (bilinear) discretisation at the
//! 1 kHz control rate — the building block of the state filter (Eq. 4.53–4.54) and of the
//! double-lead compensator (Eq. 4.55). The thesis implements every controller transfer function
//! "digitally using Tustin's method" (§4.4.2); no pre-warping is applied, as in the thesis.
//!
//! [`Tf2`] is the continuous-time description (also evaluated on the jω axis by the loop
//! analysis), [`Biquad`] the discrete filter stepped on the cycle (direct form II transposed,
//! three multiplies-adds per coefficient row, no allocation).

use std::f64::consts::PI;

/// Complex number for frequency responses (the supervisor has no complex-number dependency; the
/// analysis needs only multiply, divide, magnitude and phase).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    pub const ONE: Complex = Complex { re: 1.0, im: 0.0 };

    pub const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    /// e^{jθ}.
    pub fn from_phase(theta: f64) -> Self {
        Self { re: theta.cos(), im: theta.sin() }
    }
    pub fn scale(self, k: f64) -> Complex {
        Complex { re: self.re * k, im: self.im * k }
    }
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
    /// Principal phase in (−π, π].
    pub fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }
}

/// H(s) = (b2 s² + b1 s + b0) / (a2 s² + a1 s + a0), continuous time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tf2 {
    /// Numerator `[b0, b1, b2]` (ascending powers of s).
    pub num: [f64; 3],
    /// Denominator `[a0, a1, a2]` (ascending powers of s).
    pub den: [f64; 3],
}

impl Tf2 {
    /// The normalised second-order polynomial s²/ω² + 2ζ s/ω + 1 as `[c0, c1, c2]`.
    pub fn quadratic(omega: f64, zeta: f64) -> [f64; 3] {
        [1.0, 2.0 * zeta / omega, 1.0 / (omega * omega)]
    }

    /// (s²/ω_z² + 2ζ s/ω_z + 1) / (s²/ω_p² + 2ζ s/ω_p + 1): the double lead of Eq. 4.55.
    pub fn double_lead(omega_z: f64, omega_p: f64, zeta: f64) -> Self {
        Self { num: Self::quadratic(omega_z, zeta), den: Self::quadratic(omega_p, zeta) }
    }

    /// 1 / (s²/ω² + 2ζ s/ω + 1): unit-DC-gain low pass (Eq. 4.53).
    pub fn low_pass(omega: f64, zeta: f64) -> Self {
        Self { num: [1.0, 0.0, 0.0], den: Self::quadratic(omega, zeta) }
    }

    /// s / (s²/ω² + 2ζ s/ω + 1): band-limited differentiator (Eq. 4.54).
    pub fn differentiator(omega: f64, zeta: f64) -> Self {
        Self { num: [0.0, 1.0, 0.0], den: Self::quadratic(omega, zeta) }
    }

    /// Value at s = jω.
    pub fn eval_jw(&self, omega: f64) -> Complex {
        let poly = |c: &[f64; 3]| Complex::new(c[0] - c[2] * omega * omega, c[1] * omega);
        poly(&self.num) / poly(&self.den)
    }

    /// Static gain H(0) (infinite for a pole at the origin).
    pub fn dc_gain(&self) -> f64 {
        self.num[0] / self.den[0]
    }
}

/// Discrete biquad y/x = (n0 + n1 z⁻¹ + n2 z⁻²)/(1 + d1 z⁻¹ + d2 z⁻²) in direct form II
/// transposed. Stepping is allocation- and branch-free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    n: [f64; 3],
    d: [f64; 2],
    s1: f64,
    s2: f64,
}

/// Why a transfer function could not be discretised.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum TustinError {
    #[error("sample period {0} s must be finite and > 0")]
    Period(f64),
    #[error("transfer-function coefficients must be finite")]
    NotFinite,
    #[error("the bilinear transform of the denominator vanishes (pole at s = 2/T)")]
    Degenerate,
}

impl Biquad {
    /// Tustin's method: s = (2/T)(z − 1)/(z + 1).
    pub fn tustin(tf: &Tf2, period_s: f64) -> Result<Self, TustinError> {
        if !(period_s.is_finite() && period_s > 0.0) {
            return Err(TustinError::Period(period_s));
        }
        if tf.num.iter().chain(tf.den.iter()).any(|c| !c.is_finite()) {
            return Err(TustinError::NotFinite);
        }
        let k = 2.0 / period_s;
        let k2 = k * k;
        let map = |c: &[f64; 3]| [c[2] * k2 + c[1] * k + c[0], 2.0 * (c[0] - c[2] * k2), c[2] * k2 - c[1] * k + c[0]];
        let n = map(&tf.num);
        let d = map(&tf.den);
        if d[0].abs() < f64::MIN_POSITIVE || !d[0].is_finite() {
            return Err(TustinError::Degenerate);
        }
        Ok(Self { n: [n[0] / d[0], n[1] / d[0], n[2] / d[0]], d: [d[1] / d[0], d[2] / d[0]], s1: 0.0, s2: 0.0 })
    }

    /// One sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.n[0] * x + self.s1;
        self.s1 = self.n[1] * x - self.d[0] * y + self.s2;
        self.s2 = self.n[2] * x - self.d[1] * y;
        y
    }

    /// The discrete static gain H(z = 1).
    pub fn dc_gain(&self) -> f64 {
        (self.n[0] + self.n[1] + self.n[2]) / (1.0 + self.d[0] + self.d[1])
    }

    /// Put the filter at rest with constant input `x` (output = DC gain · x): bumpless start.
    pub fn reset_steady(&mut self, x: f64) {
        let y = self.dc_gain() * x;
        self.s2 = self.n[2] * x - self.d[1] * y;
        self.s1 = self.n[1] * x - self.d[0] * y + self.s2;
    }

    /// Value of the discrete transfer function at z = e^{jωT}.
    pub fn eval_z(&self, omega: f64, period_s: f64) -> Complex {
        let z1 = Complex::from_phase(-omega * period_s);
        let z2 = z1 * z1;
        let num = Complex::new(self.n[0], 0.0) + z1.scale(self.n[1]) + z2.scale(self.n[2]);
        let den = Complex::ONE + z1.scale(self.d[0]) + z2.scale(self.d[1]);
        num / den
    }
}

impl std::ops::Add for Complex {
    type Output = Complex;
    fn add(self, o: Complex) -> Complex {
        Complex { re: self.re + o.re, im: self.im + o.im }
    }
}

impl std::ops::Mul for Complex {
    type Output = Complex;
    fn mul(self, o: Complex) -> Complex {
        Complex { re: self.re * o.re - self.im * o.im, im: self.re * o.im + self.im * o.re }
    }
}

impl std::ops::Div for Complex {
    type Output = Complex;
    fn div(self, o: Complex) -> Complex {
        let d = o.re * o.re + o.im * o.im;
        Complex { re: (self.re * o.re + self.im * o.im) / d, im: (self.im * o.re - self.re * o.im) / d }
    }
}

/// Hz → rad/s.
pub fn rad_s(hz: f64) -> f64 {
    2.0 * PI * hz
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 1e-3;

    #[test]
    fn rejects_bad_period_and_coefficients() {
        let tf = Tf2::low_pass(rad_s(20.0), 0.7);
        assert_eq!(Biquad::tustin(&tf, 0.0), Err(TustinError::Period(0.0)));
        assert!(Biquad::tustin(&tf, f64::NAN).is_err());
        let bad = Tf2 { num: [f64::NAN, 0.0, 0.0], den: tf.den };
        assert_eq!(Biquad::tustin(&bad, T), Err(TustinError::NotFinite));
    }

    #[test]
    fn dc_gain_is_preserved() {
        let tf = Tf2::double_lead(rad_s(7.0), rad_s(20.0), 0.5f64.sqrt());
        let b = Biquad::tustin(&tf, T).unwrap();
        assert!((b.dc_gain() - 1.0).abs() < 1e-12);
        let d = Biquad::tustin(&Tf2::differentiator(rad_s(20.0), 0.7), T).unwrap();
        assert!(d.dc_gain().abs() < 1e-12);
    }

    #[test]
    fn frequency_response_matches_continuous_below_nyquist() {
        // Tustin maps jω to jω_d with ω = (2/T) tan(ω_d T/2): the warping is < 1 % below 50 Hz.
        let tf = Tf2::double_lead(rad_s(7.0), rad_s(20.0), 0.5f64.sqrt());
        let b = Biquad::tustin(&tf, T).unwrap();
        for hz in [0.1, 1.0, 5.0, 7.0, 12.0, 20.0, 40.0] {
            let w = rad_s(hz);
            let c = tf.eval_jw(w);
            let d = b.eval_z(w, T);
            assert!((d.abs() / c.abs() - 1.0).abs() < 0.02, "{hz} Hz: {} vs {}", d.abs(), c.abs());
            assert!((d.arg() - c.arg()).abs() < 0.02, "{hz} Hz phase");
        }
    }

    #[test]
    fn step_response_of_low_pass_matches_analytic() {
        // Unit step of ω²/(s² + 2ζωs + ω²), ζ < 1: 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t).
        let (w, z) = (rad_s(20.0), 0.5f64.sqrt());
        let mut b = Biquad::tustin(&Tf2::low_pass(w, z), T).unwrap();
        let wd = w * (1.0 - z * z).sqrt();
        let mut max_err: f64 = 0.0;
        for k in 0..300 {
            let y = b.step(1.0);
            // The trapezoidal rule integrates the sampled step as if it began half a sample
            // earlier: output k approximates the continuous response at t = (k + ½)T.
            let t = (k as f64 + 0.5) * T;
            let exact = 1.0 - (-z * w * t).exp() * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin());
            max_err = max_err.max((y - exact).abs());
        }
        assert!(max_err < 0.003, "max error {max_err}");
    }

    #[test]
    fn reset_steady_holds_a_constant_input() {
        let mut b = Biquad::tustin(&Tf2::low_pass(rad_s(20.0), 0.7), T).unwrap();
        b.reset_steady(0.85);
        for _ in 0..100 {
            assert!((b.step(0.85) - 0.85).abs() < 1e-12);
        }
    }
}
