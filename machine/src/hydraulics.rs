//! Nominal datasheet values of the hydraulics (SPEC §1, §3; thesis §4.1–4.3) that the plant and
//! the controller share: pump, pressure regulation, and the four PVG-32/PVES valve sections with
//! small pure functions on a section — input voltage ↔ spool position (ratiometric PVES input),
//! nominal pressure-compensated flow from the spool (zero in the dead band) and its inverse (the
//! controller's inverse dead band, Fig. 4.30), and the orifice coefficient K_q(x) of the
//! uncompensated law Q = K_q(x) sign(ΔP) √|ΔP| (Eq. 4.1–4.3).
//!
//! Signs: a positive spool position and flow extend the cylinder (swing section: θ̇1 > 0).
//! Every function here is total: NaN input gives the safe value (neutral spool, zero flow), out of
//! range input saturates. None allocates.

/// Pump, relief and load-sensing constants (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hydraulics {
    /// Pump flow at rated engine speed (m³/s).
    pub pump_flow_rated_m3s: f64,
    /// Pump flow at idle (m³/s).
    pub pump_flow_idle_m3s: f64,
    /// Highest supply pressure used on HEnRE (Pa).
    pub max_pressure_pa: f64,
    /// Stock main relief (Pa).
    pub stock_relief_pa: f64,
    /// Load-sensing margin P_margin (Eq. 4.7) (Pa).
    pub ls_margin_pa: f64,
    /// τ_LS of the load-sense line (Eq. 4.6) (s).
    pub tau_ls_s: f64,
    /// τ_Ps of the supply pressure (Eq. 4.7) (s).
    pub tau_ps_s: f64,
    /// Pilot reducing valve set point (Pa).
    pub pilot_pressure_pa: f64,
    /// Supply pressure with every spool in its dead band (Pa).
    pub standby_pressure_pa: f64,
    /// Electro-proportional relief command range (V).
    pub relief_voltage_min_v: f64,
    pub relief_voltage_max_v: f64,
    /// Bypass flow above which the electro-proportional relief regulates (m³/s).
    pub relief_regulating_flow_m3s: f64,
}

/// Second-order-plus-delay spool position loop of the PVES (Eq. 4.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PvesDynamics {
    pub omega_n_rad_s: f64,
    pub zeta: f64,
    pub delay_s: f64,
}

/// One PVG-32 section with its PVES actuator (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValveSection {
    /// PVES supply U_DC (V).
    pub supply_voltage_v: f64,
    /// Neutral input as a fraction of U_DC (0.5).
    pub neutral_fraction: f64,
    /// Input fraction of U_DC for full negative (retract) stroke (0.25).
    pub full_retract_fraction: f64,
    /// Input fraction of U_DC for full positive (extend) stroke (0.75).
    pub full_extend_fraction: f64,
    /// Danfoss fault monitoring thresholds (fractions of U_DC) and reaction delay (s).
    pub fault_low_fraction: f64,
    pub fault_high_fraction: f64,
    pub fault_delay_s: f64,
    /// Spool travel to full stroke, each way (m).
    pub spool_travel_m: f64,
    /// Half-width of the dead band (spool overlap) (m).
    pub dead_band_m: f64,
    /// Compensated flow at full stroke (m³/s).
    pub rated_flow_m3s: f64,
    /// Metering ΔP held by the compensator; flow is constant above it (Pa).
    pub compensator_margin_pa: f64,
    pub dynamics: PvesDynamics,
}

impl ValveSection {
    /// Neutral input voltage (V).
    #[inline]
    pub fn neutral_voltage_v(&self) -> f64 {
        self.neutral_fraction * self.supply_voltage_v
    }

    /// Spool position commanded by an input voltage (ratiometric, piecewise linear about
    /// neutral), saturated at ±travel. NaN → 0 (neutral).
    #[inline]
    pub fn spool_from_voltage(&self, volts: f64) -> f64 {
        if !volts.is_finite() {
            return if volts.is_nan() { 0.0 } else { volts.signum() * self.spool_travel_m };
        }
        let f = volts / self.supply_voltage_v - self.neutral_fraction;
        let x = if f >= 0.0 {
            f / (self.full_extend_fraction - self.neutral_fraction)
        } else {
            f / (self.neutral_fraction - self.full_retract_fraction)
        };
        x.clamp(-1.0, 1.0) * self.spool_travel_m
    }

    /// Input voltage that commands a spool position (inverse of [`Self::spool_from_voltage`],
    /// saturated at full stroke). NaN → neutral voltage.
    #[inline]
    pub fn voltage_from_spool(&self, spool_m: f64) -> f64 {
        if spool_m.is_nan() {
            return self.neutral_voltage_v();
        }
        let x = (spool_m / self.spool_travel_m).clamp(-1.0, 1.0);
        let f = if x >= 0.0 {
            x * (self.full_extend_fraction - self.neutral_fraction)
        } else {
            x * (self.neutral_fraction - self.full_retract_fraction)
        };
        (self.neutral_fraction + f) * self.supply_voltage_v
    }

    /// Whether an input voltage would trip the Danfoss fault monitor (after `fault_delay_s`).
    #[inline]
    pub fn voltage_faults(&self, volts: f64) -> bool {
        let f = volts / self.supply_voltage_v;
        !(f >= self.fault_low_fraction && f <= self.fault_high_fraction)
    }

    /// Nominal pressure-compensated flow for a spool position: 0 inside the dead band, then
    /// linear to the rated flow at full stroke, saturated beyond (m³/s). NaN → 0.
    #[inline]
    pub fn nominal_flow(&self, spool_m: f64) -> f64 {
        if spool_m.is_nan() {
            return 0.0;
        }
        let a = spool_m.abs().min(self.spool_travel_m);
        if a <= self.dead_band_m {
            return 0.0;
        }
        spool_m.signum() * self.rated_flow_m3s * (a - self.dead_band_m) / (self.spool_travel_m - self.dead_band_m)
    }

    /// Spool position that gives a desired compensated flow: the inverse dead band (Fig. 4.30).
    /// Zero flow → neutral spool; any other flow → just outside the dead band plus the linear
    /// part; saturated at full stroke. NaN → 0.
    #[inline]
    pub fn spool_for_flow(&self, flow_m3s: f64) -> f64 {
        if flow_m3s.is_nan() || flow_m3s == 0.0 {
            return 0.0;
        }
        let frac = (flow_m3s.abs() / self.rated_flow_m3s).min(1.0);
        flow_m3s.signum() * (self.dead_band_m + frac * (self.spool_travel_m - self.dead_band_m))
    }

    /// Orifice coefficient K_q(x) ≥ 0 of the uncompensated metering law (m³/s/√Pa), scaled so
    /// that at ΔP = compensator margin the orifice passes exactly the nominal flow.
    #[inline]
    pub fn orifice_coefficient(&self, spool_m: f64) -> f64 {
        self.nominal_flow(spool_m).abs() / self.compensator_margin_pa.sqrt()
    }

    /// Q = K_q(x) sign(ΔP) √|ΔP| (Eq. 4.1) (m³/s). NaN ΔP → 0.
    #[inline]
    pub fn orifice_flow(&self, spool_m: f64, delta_p_pa: f64) -> f64 {
        if delta_p_pa.is_nan() {
            return 0.0;
        }
        self.orifice_coefficient(spool_m) * delta_p_pa.signum() * delta_p_pa.abs().sqrt()
    }

    /// Steady-state flow with the compensator: the nominal flow while the pressure drop available
    /// across the section exceeds the margin, the orifice law below it (compensator wide open),
    /// and no flow against a negative drop (load-holding check) (m³/s).
    #[inline]
    pub fn compensated_flow(&self, spool_m: f64, available_delta_p_pa: f64) -> f64 {
        if !(available_delta_p_pa > 0.0) {
            return 0.0;
        }
        let q = self.nominal_flow(spool_m);
        if available_delta_p_pa >= self.compensator_margin_pa {
            q
        } else {
            q * (available_delta_p_pa / self.compensator_margin_pa).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section() -> ValveSection {
        ValveSection {
            supply_voltage_v: 12.0,
            neutral_fraction: 0.5,
            full_retract_fraction: 0.25,
            full_extend_fraction: 0.75,
            fault_low_fraction: 0.15,
            fault_high_fraction: 0.85,
            fault_delay_s: 0.5,
            spool_travel_m: 0.007,
            dead_band_m: 0.0008,
            rated_flow_m3s: 25.0 / 60_000.0,
            compensator_margin_pa: 1.0e6,
            dynamics: PvesDynamics { omega_n_rad_s: 44.1, zeta: 0.703, delay_s: 0.0125 },
        }
    }

    #[test]
    fn voltage_spool_map() {
        let v = section();
        assert_eq!(v.spool_from_voltage(6.0), 0.0);
        assert!((v.spool_from_voltage(9.0) - 0.007).abs() < 1e-15);
        assert!((v.spool_from_voltage(3.0) + 0.007).abs() < 1e-15);
        assert!((v.spool_from_voltage(11.0) - 0.007).abs() < 1e-15, "saturates");
        assert_eq!(v.spool_from_voltage(f64::NAN), 0.0);
        for x in [-0.007, -0.003, 0.0, 0.0011, 0.007] {
            assert!((v.spool_from_voltage(v.voltage_from_spool(x)) - x).abs() < 1e-15);
        }
        assert!((v.voltage_from_spool(0.0035) - 7.5).abs() < 1e-12);
        assert!(
            !v.voltage_faults(6.0) && v.voltage_faults(1.0) && v.voltage_faults(10.5) && v.voltage_faults(f64::NAN)
        );
    }

    #[test]
    fn flow_dead_band_and_inverse() {
        let v = section();
        assert_eq!(v.nominal_flow(0.0008), 0.0);
        assert_eq!(v.nominal_flow(-0.0005), 0.0);
        assert!((v.nominal_flow(0.007) - v.rated_flow_m3s).abs() < 1e-18);
        assert!((v.nominal_flow(-0.009) + v.rated_flow_m3s).abs() < 1e-18);
        assert!(v.nominal_flow(0.001) > 0.0 && v.nominal_flow(-0.001) < 0.0);
        for q in [-v.rated_flow_m3s, -1e-5, 1e-7, 2e-4, v.rated_flow_m3s] {
            let x = v.spool_for_flow(q);
            assert!(x.abs() > v.dead_band_m);
            assert!((v.nominal_flow(x) - q).abs() < 1e-15, "{q} -> {x}");
        }
        assert_eq!(v.spool_for_flow(0.0), 0.0);
        assert_eq!(v.spool_for_flow(f64::NAN), 0.0);
        assert!((v.spool_for_flow(1.0) - 0.007).abs() < 1e-15);
    }

    #[test]
    fn orifice_law_matches_compensated_at_margin() {
        let v = section();
        let x = 0.005;
        let q = v.orifice_flow(x, v.compensator_margin_pa);
        assert!((q - v.nominal_flow(x)).abs() < 1e-15);
        assert!((v.orifice_flow(x, -4.0e6) + 2.0 * v.nominal_flow(x)).abs() < 1e-15);
        assert_eq!(v.orifice_coefficient(0.0005), 0.0);
        assert_eq!(v.compensated_flow(x, 3.0e6), v.nominal_flow(x));
        assert!((v.compensated_flow(x, 0.25e6) - 0.5 * v.nominal_flow(x)).abs() < 1e-15);
        assert_eq!(v.compensated_flow(x, -1.0), 0.0);
        assert_eq!(v.compensated_flow(x, f64::NAN), 0.0);
    }
}
