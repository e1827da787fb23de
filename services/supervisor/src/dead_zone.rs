//! Input dead-zone (Eq. 4.56, §4.4.3): a small dead-zone on the corrected cylinder velocity
//! v_dc before the inverse dead band, which removes the limit cycle of a dead band sandwiched
//! between the spool dynamics and the controller's inverse dead band (Fig. 4.34):
//!
//! v*_dc = 0                                           for |v_dc| ≤ Δ_v,
//! v*_dc = v_dc − sign(v_dc) · Δ_v · e^{−(|v_dc| − Δ_v)/Δ_v}   beyond it,
//!
//! with Δ_v = 1 mm/s. The printed exponent is garbled in the extraction; this is the intended
//! shape (SPEC §4): continuous at ±Δ_v (v*_dc = 0 there), strictly increasing beyond it and
//! → v_dc at higher speed. The position error at zero velocity is bounded by Δ_v/K_p (Eq. 4.57).
//! While v*_dc = 0 the cylinder's load-sense request is 0 and its integrator is reset.

/// The nonlinearity of Eq. 4.56 for one actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputDeadZone {
    delta: f64,
}

impl InputDeadZone {
    /// `delta` (Δ_v, m/s or rad/s for swing) must be finite and ≥ 0; 0 disables the dead-zone.
    pub fn new(delta: f64) -> Option<Self> {
        (delta.is_finite() && delta >= 0.0).then_some(Self { delta })
    }

    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// v*_dc from v_dc.
    #[inline]
    pub fn apply(&self, v_dc: f64) -> f64 {
        let d = self.delta;
        let a = v_dc.abs();
        if d == 0.0 {
            return v_dc;
        }
        if a <= d {
            return 0.0;
        }
        v_dc - v_dc.signum() * d * (-(a - d) / d).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const DV: f64 = 1e-3;

    #[test]
    fn zero_inside_and_continuous_at_the_edges() {
        let dz = InputDeadZone::new(DV).unwrap();
        assert_eq!(dz.apply(0.0), 0.0);
        assert_eq!(dz.apply(0.9e-3), 0.0);
        assert_eq!(dz.apply(-DV), 0.0);
        let eps = 1e-9;
        assert!(dz.apply(DV + eps).abs() < 3.0 * eps);
        assert!(dz.apply(-DV - eps).abs() < 3.0 * eps);
    }

    #[test]
    fn vanishing_effect_at_speed() {
        let dz = InputDeadZone::new(DV).unwrap();
        // At 2 cm/s the correction is Δ_v e^{−19}: negligible.
        assert!((dz.apply(0.02) - 0.02).abs() < 1e-10);
        assert!((dz.apply(-0.02) + 0.02).abs() < 1e-10);
    }

    #[test]
    fn invalid_delta_is_rejected() {
        assert!(InputDeadZone::new(-1e-3).is_none());
        assert!(InputDeadZone::new(f64::NAN).is_none());
        assert_eq!(InputDeadZone::new(0.0).unwrap().apply(1e-5), 1e-5);
    }

    proptest! {
        #[test]
        fn odd_monotone_and_bounded(a in -0.2f64..0.2, b in -0.2f64..0.2) {
            let dz = InputDeadZone::new(DV).unwrap();
            prop_assert!((dz.apply(a) + dz.apply(-a)).abs() < 1e-15);
            if a < b { prop_assert!(dz.apply(a) <= dz.apply(b)); }
            // |v*| ≤ |v| and same sign: the dead-zone never reverses the desired direction.
            prop_assert!(dz.apply(a).abs() <= a.abs());
            prop_assert!(dz.apply(a) * a >= 0.0);
            prop_assert!((dz.apply(a) - a).abs() <= DV + 1e-15);
        }
    }
}
