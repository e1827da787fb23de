//! Flow → spool voltage (Fig. 4.12, Fig. 4.30): the inverse dead band and the look-up from the
//! desired flow to the PVES input voltage, output clamped to the valve's electrical range.
//!
//! The valve characteristic is **not** re-implemented here: every map calls the machine
//! crate's [`ValveSection`] (nominal compensated flow with dead band and its inverse, the
//! orifice coefficient K_q, voltage ↔ spool).
//!
//! - With pressure compensators (Fig. 4.28) the metering ΔP is held near the compensator margin,
//!   so Q → x_sp is the section's inverse of its nominal flow, `spool_for_flow` — zero flow gives
//!   the neutral spool, any other flow a position just outside the dead band plus the linear part
//!   (the inverse dead band).
//! - Without compensators (Fig. 4.27) the flow depends on the metering drop,
//!   Q = K_q(x) √ΔP (Eq. 4.1–4.3), ΔP = P_s − P_port of the port receiving pump flow. The machine
//!   crate defines K_q(x) = Q_nom(x)/√ΔP_margin, so the spool is the compensated inverse of
//!   Q·√(ΔP_margin/ΔP); the unit test checks the result against `orifice_flow` itself. ΔP is
//!   floored at `min_dp_pa` so a collapsed drop does not ask for an unbounded opening.

use henre_machine::hydraulics::ValveSection;
use henre_shared_types::valve_limits;

/// The flow → voltage map of one section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowToSpool {
    valve: ValveSection,
    compensated: bool,
    min_dp_pa: f64,
}

/// Output of the map.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SpoolCommand {
    /// Commanded spool position (m).
    pub spool_m: f64,
    /// PVES input (V), within [`valve_limits::SPOOL_MIN_V`, `valve_limits::SPOOL_MAX_V`].
    pub voltage_v: f64,
}

impl FlowToSpool {
    pub fn new(valve: ValveSection, compensated: bool, min_dp_pa: f64) -> Self {
        Self { valve, compensated, min_dp_pa }
    }

    pub fn valve(&self) -> &ValveSection {
        &self.valve
    }

    /// Spool and voltage for the valve input flow `q_in` (signed, + extends / + θ1).
    /// `p_supply_pa`, `p_cap_pa`, `p_rod_pa` are used only without compensators.
    #[inline]
    pub fn command(&self, q_in: f64, p_supply_pa: f64, p_cap_pa: f64, p_rod_pa: f64) -> SpoolCommand {
        let q_equiv = if self.compensated || q_in == 0.0 {
            q_in
        } else {
            let p_port = if q_in > 0.0 { p_cap_pa } else { p_rod_pa };
            let dp = (p_supply_pa - p_port).max(self.min_dp_pa);
            q_in * (self.valve.compensator_margin_pa / dp).sqrt()
        };
        let spool_m = self.valve.spool_for_flow(q_equiv);
        let voltage_v =
            self.valve.voltage_from_spool(spool_m).clamp(valve_limits::SPOOL_MIN_V, valve_limits::SPOOL_MAX_V);
        SpoolCommand { spool_m, voltage_v }
    }

    /// The neutral command (spool centred).
    pub fn neutral(&self) -> SpoolCommand {
        let v = self.valve.voltage_from_spool(0.0).clamp(valve_limits::SPOOL_MIN_V, valve_limits::SPOOL_MAX_V);
        SpoolCommand { spool_m: 0.0, voltage_v: v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use henre_machine::hydraulics::PvesDynamics;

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
    fn compensated_map_inverts_the_nominal_flow_with_the_inverse_dead_band() {
        let m = FlowToSpool::new(section(), true, 0.3e6);
        assert_eq!(m.command(0.0, 0.0, 0.0, 0.0), m.neutral());
        assert_eq!(m.neutral().voltage_v, 6.0);
        for q in [-4e-4, -1e-6, 1e-6, 1e-4, 4e-4] {
            let c = m.command(q, 0.0, 0.0, 0.0);
            assert!(c.spool_m.abs() > section().dead_band_m, "inverse dead band: {q} → {}", c.spool_m);
            assert!((section().nominal_flow(c.spool_m) - q).abs() < 1e-15);
            assert!((section().spool_from_voltage(c.voltage_v) - c.spool_m).abs() < 1e-12);
        }
        // A tiny flow already jumps the dead band: the voltage leaves neutral by 0.8/7 × 3 V.
        let jump = m.command(1e-9, 0.0, 0.0, 0.0).voltage_v - 6.0;
        assert!((jump - 3.0 * 0.8 / 7.0).abs() < 1e-3, "{jump}");
    }

    #[test]
    fn output_is_clamped_to_the_valve_range() {
        let m = FlowToSpool::new(section(), true, 0.3e6);
        assert_eq!(m.command(1.0, 0.0, 0.0, 0.0).voltage_v, valve_limits::SPOOL_MAX_V);
        assert_eq!(m.command(-1.0, 0.0, 0.0, 0.0).voltage_v, valve_limits::SPOOL_MIN_V);
        assert_eq!(m.command(f64::NAN, 0.0, 0.0, 0.0).voltage_v, 6.0);
    }

    #[test]
    fn uncompensated_map_inverts_the_orifice_law() {
        let m = FlowToSpool::new(section(), false, 0.3e6);
        let v = section();
        // Extending against 4 MPa with 10 MPa supply: ΔP = 6 MPa, smaller opening than compensated.
        let q = 2e-4;
        let c = m.command(q, 10e6, 4e6, 1e6);
        assert!((v.orifice_flow(c.spool_m, 6e6) - q).abs() < 1e-12, "{}", v.orifice_flow(c.spool_m, 6e6));
        assert!(c.spool_m < FlowToSpool::new(v, true, 0.3e6).command(q, 0.0, 0.0, 0.0).spool_m);
        // Retracting uses the rod port (the machine's orifice law gives the magnitude, signed by
        // ΔP; the spool sign gives the direction).
        let c = m.command(-q, 10e6, 4e6, 1e6);
        assert!(c.spool_m < 0.0 && (v.orifice_flow(c.spool_m, 9e6) - q).abs() < 1e-12);
        // Collapsed drop: floored, saturates at full stroke rather than dividing by zero.
        let c = m.command(q, 4e6, 4e6, 0.0);
        assert!(c.spool_m.is_finite() && c.voltage_v <= valve_limits::SPOOL_MAX_V);
    }
}
