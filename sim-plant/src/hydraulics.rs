//! Small pure pieces of the hydraulic circuit shared by both plant structures:
//! - the orifice law Q = K sign(ΔP) √|ΔP| (Eq. 4.1–4.3) with a C¹ laminar region near ΔP = 0
//!   (so √ΔP has a finite slope for the implicit pressure update);
//! - the pressure compensator in series with the metering orifice (Eq. 4.46–4.48): the opening
//!   needed to hold ΔP_meter = F0/A_v, wide open below the margin, stuck at its minimum opening
//!   when it cannot throttle enough (flow gain > 1);
//! - the relief valve's regulated pressure with its bypass-flow dependence (Fig. 4.13–4.14);
//! - the dead-band map of the `deadband` effect.

/// Orifice flow per unit coefficient: sign(ΔP)√|ΔP| above `p_tr`, a cubic through 0 below it
/// that matches value and slope at ±p_tr. Returns (q, dq/dΔP).
#[inline]
pub fn orifice(dp: f64, p_tr: f64) -> (f64, f64) {
    let a = dp.abs();
    if a >= p_tr {
        let s = a.sqrt();
        (dp.signum() * s, 0.5 / s)
    } else {
        let sq = p_tr.sqrt();
        let u = dp / p_tr;
        (sq * (1.25 * u - 0.25 * u * u * u), (1.25 - 0.75 * u * u) / sq)
    }
}

/// Opening (0..1] a compensator must take to hold ΔP_meter = `dp_set` with metering
/// coefficient `k_meter` and full compensator coefficient `k_comp` when the whole section sees
/// `dp_avail`. 1 = wide open (not enough pressure to regulate).
#[inline]
pub fn compensator_opening_required(k_meter: f64, k_comp: f64, dp_set: f64, dp_avail: f64) -> f64 {
    if !(dp_avail > dp_set) {
        return 1.0;
    }
    if !(k_comp > 0.0) {
        return 1.0;
    }
    (k_meter * dp_set.sqrt() / (k_comp * (dp_avail - dp_set).sqrt())).min(1.0)
}

/// Effective coefficient of the metering orifice in series with the compensator at `opening`.
#[inline]
pub fn series_coefficient(k_meter: f64, k_comp: f64, opening: f64) -> f64 {
    let kc = k_comp * opening;
    if k_meter <= 0.0 || kc <= 0.0 {
        return 0.0;
    }
    k_meter * kc / (k_meter * k_meter + kc * kc).sqrt()
}

/// Parameters of the relief valve's bypass-flow dependence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BypassDependence {
    pub knee_m3s: f64,
    /// Relative rise per bypass flow above the knee (s/m³).
    pub rise_per_m3s: f64,
    pub exponent: f64,
}

impl BypassDependence {
    /// Regulated pressure for a setting (the pressure at the knee) and a bypass flow.
    #[inline]
    pub fn pressure(&self, setting_pa: f64, bypass_m3s: f64) -> f64 {
        let q = bypass_m3s.max(0.0);
        if q >= self.knee_m3s {
            setting_pa * (1.0 + self.rise_per_m3s * (q - self.knee_m3s))
        } else {
            let u = 1.0 - q / self.knee_m3s;
            setting_pa * (1.0 - u.powf(self.exponent))
        }
    }
}

/// The `deadband` effect: maps the true spool position to the spool position of the nominal
/// (machine-file) flow curve with the same opening: the true overlap is `scale`·nominal and the
/// neutral is shifted by `offset`; full stroke still gives full flow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeadbandMap {
    pub nominal_m: f64,
    pub true_m: f64,
    pub offset_m: f64,
    pub travel_m: f64,
}

impl DeadbandMap {
    pub fn identity(nominal_m: f64, travel_m: f64) -> Self {
        Self { nominal_m, true_m: nominal_m, offset_m: 0.0, travel_m }
    }

    #[inline]
    pub fn apply(&self, x: f64) -> f64 {
        if self.true_m == self.nominal_m && self.offset_m == 0.0 {
            return x;
        }
        let e = x - self.offset_m;
        let a = e.abs();
        if a <= self.true_m {
            return 0.0;
        }
        let open = (a - self.true_m) * (self.travel_m - self.nominal_m) / (self.travel_m - self.true_m);
        e.signum() * (self.nominal_m + open)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_is_c1_and_sqrt_outside() {
        let p = 5e4;
        for &dp in &[-2e6, -p, -p * 0.999, -1e3, 0.0, 1e3, p * 0.999, p, 3e6] {
            let (q, d) = orifice(dp, p);
            let h = 1.0;
            let fd = (orifice(dp + h, p).0 - orifice(dp - h, p).0) / (2.0 * h);
            assert!((d - fd).abs() < 1e-3 * d.abs() + 1e-9, "slope at {dp}: {d} vs {fd}");
            if dp.abs() >= p {
                assert!((q - dp.signum() * dp.abs().sqrt()).abs() < 1e-9);
            }
        }
        let (a, b) = (orifice(p * (1.0 - 1e-9), p), orifice(p * (1.0 + 1e-9), p));
        assert!((a.0 - b.0).abs() < 1e-3 && (a.1 - b.1).abs() < 1e-6);
    }

    #[test]
    fn compensator_holds_the_margin_or_saturates() {
        let (km, kc, dp) = (1e-7, 5e-7, 1e6);
        // regulating: the series orifice passes km √dp at any available drop above the margin
        for &avail in &[1.5e6, 4e6, 10e6] {
            let a = compensator_opening_required(km, kc, dp, avail);
            let q = series_coefficient(km, kc, a) * avail.sqrt();
            assert!((q - km * dp.sqrt()).abs() < 1e-9 * q, "{avail}");
        }
        // below the margin: wide open, flow below nominal
        assert_eq!(compensator_opening_required(km, kc, dp, 0.5e6), 1.0);
        // stuck at a minimum opening above the required one: more flow than nominal
        let a_req = compensator_opening_required(km, kc, dp, 10e6);
        let q = series_coefficient(km, kc, 2.0 * a_req) * 10e6f64.sqrt();
        assert!(q > 1.2 * km * dp.sqrt());
    }

    #[test]
    fn bypass_dependence_knee() {
        let b = BypassDependence { knee_m3s: 10.0 / 60_000.0, rise_per_m3s: 180.0, exponent: 3.0 };
        let set = 8e6;
        assert_eq!(b.pressure(set, b.knee_m3s), set);
        assert!(b.pressure(set, 2.0 * b.knee_m3s) > set && b.pressure(set, 2.0 * b.knee_m3s) < 1.05 * set);
        assert!(b.pressure(set, 0.3 * b.knee_m3s) < 0.7 * set);
        assert_eq!(b.pressure(set, 0.0), 0.0);
    }

    #[test]
    fn deadband_map_keeps_full_stroke() {
        let m = DeadbandMap { nominal_m: 0.8e-3, true_m: 1.0e-3, offset_m: 0.1e-3, travel_m: 7e-3 };
        assert_eq!(m.apply(1.05e-3), 0.0);
        assert!(m.apply(1.2e-3) > 0.8e-3);
        assert!((m.apply(7.1e-3) - 7e-3).abs() < 1e-12);
        assert_eq!(m.apply(-0.85e-3), 0.0);
        assert_eq!(DeadbandMap::identity(0.8e-3, 7e-3).apply(1.3e-3), 1.3e-3);
    }
}
