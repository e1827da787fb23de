//! State filter G_f (Eq. 4.53–4.54): the test-bed measures only positions, so one second-order
//! filter estimates both the filtered position and the velocity of each actuator:
//!
//! Y_f/Y = 1/(s²/ω_f² + 2ζ s/ω_f + 1),   V_f/Y = s/(s²/ω_f² + 2ζ s/ω_f + 1),
//!
//! with ω_f = 20·2π rad/s and ζ = 1/√2 (Table 4.1), discretised by Tustin at 1 kHz. The
//! velocity estimate v_f closes the velocity/flow loop through vel2flow (Fig. 4.30).

use crate::tustin::{Biquad, Tf2, TustinError};

/// Filtered position and velocity estimate of one actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateFilter {
    position: Biquad,
    velocity: Biquad,
}

/// One output sample of the state filter.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct FilteredState {
    /// y_f: filtered position (m, rad for swing).
    pub position: f64,
    /// v_f: estimated velocity (m/s, rad/s for swing).
    pub velocity: f64,
}

impl StateFilter {
    /// Filter with cut-off `omega_f_rad_s` and damping `zeta`, stepped every `period_s`.
    pub fn new(omega_f_rad_s: f64, zeta: f64, period_s: f64) -> Result<Self, TustinError> {
        Ok(Self {
            position: Biquad::tustin(&Tf2::low_pass(omega_f_rad_s, zeta), period_s)?,
            velocity: Biquad::tustin(&Tf2::differentiator(omega_f_rad_s, zeta), period_s)?,
        })
    }

    /// Feed one position measurement.
    #[inline]
    pub fn step(&mut self, y: f64) -> FilteredState {
        FilteredState { position: self.position.step(y), velocity: self.velocity.step(y) }
    }

    /// Rest at position `y` (y_f = y, v_f = 0): bumpless (re)start from the measured pose.
    pub fn reset(&mut self, y: f64) {
        self.position.reset_steady(y);
        self.velocity.reset_steady(y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tustin::rad_s;

    fn filter() -> StateFilter {
        StateFilter::new(rad_s(20.0), 0.5f64.sqrt(), 1e-3).unwrap()
    }

    #[test]
    fn ramp_gives_its_slope_and_lags_by_2_zeta_over_omega() {
        let mut f = filter();
        f.reset(0.5);
        let slope = 0.05; // 5 cm/s
        let mut out = FilteredState::default();
        for k in 1..=1000 {
            out = f.step(0.5 + slope * k as f64 * 1e-3);
        }
        assert!((out.velocity - slope).abs() < 1e-6, "v_f = {}", out.velocity);
        // Position lag of a ramp through the low pass: slope · 2ζ/ω_f.
        let lag = slope * 2.0 * 0.5f64.sqrt() / rad_s(20.0);
        let y = 0.5 + slope;
        assert!((y - out.position - lag).abs() < 1e-6, "lag {} vs {}", y - out.position, lag);
    }

    #[test]
    fn reset_is_bumpless() {
        let mut f = filter();
        f.reset(0.8);
        let s = f.step(0.8);
        assert!((s.position - 0.8).abs() < 1e-12 && s.velocity.abs() < 1e-9);
    }

    #[test]
    fn velocity_frequency_response_matches_eq_4_54() {
        let tf = Tf2::differentiator(rad_s(20.0), 0.5f64.sqrt());
        let mut f = filter();
        // Drive with a 3 Hz sine and compare the steady amplitude with |G_fv(j·2π·3)|.
        let w = rad_s(3.0);
        let mut peak: f64 = 0.0;
        for k in 0..4000 {
            let s = f.step((w * k as f64 * 1e-3).sin());
            if k > 2000 {
                peak = peak.max(s.velocity.abs());
            }
        }
        let expected = tf.eval_jw(w).abs();
        assert!((peak / expected - 1.0).abs() < 0.01, "{peak} vs {expected}");
    }
}
