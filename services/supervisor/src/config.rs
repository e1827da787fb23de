//! [`SupervisorConfig`]: every tunable of the supervisor, TOML via serde with
//! `deny_unknown_fields`, then [`SupervisorConfig::validate`] naming the field and the allowed
//! range. Defaults are the thesis's values: Table 4.1 as decoded in SPEC §4 (K_Q = 5,
//! lead 7 Hz / 20 Hz, PI zero 8 Hz, filter 20 Hz, K_p = 5 1/s, ζ = 1/√2), Δ_v = 1 mm/s
//! (Eq. 4.56), Q_min = 10 L/min (§4.3.3), P_margin = 1.05 MPa (Eq. 4.7), floor 3.5 MPa
//! (Fig. 4.19), P_max = 12 MPa (SPEC §1). Where the thesis gives no number (MWMF window, fall
//! rate) the value chosen is documented on the field.

use serde::{Deserialize, Serialize};

use crate::compensator::DoubleLeadPiParams;
use crate::relief_map::ReliefMap;

const LPM: f64 = 1e-3 / 60.0;
const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// How the supply pressure is regulated (§4.2.2, §4.3.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegulatorMode {
    /// The hydro-mechanical load-sensing valve governs (Eq. 4.5–4.7). The controller sends no
    /// pressure request: the electro-proportional relief valve is set to its *maximum* voltage
    /// so that it sits above the LS regulator's setting (of two relief paths the lower wins)
    /// and only acts as the safety relief.
    HydroMechanicalLs,
    /// Constant supply pressure [`SupervisorConfig::constant_pressure_pa`] through the relief map.
    ConstantPressure,
    /// Electronic load sensing with the MWMF (§4.3.4): P_sd from the port pressures selected by
    /// the sign of v*_dc, through the relief map at Q_min.
    ElectronicLs,
}

/// Double-lead-PI G_CQ (Eq. 4.55, Table 4.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensatorConfig {
    /// K_Q (1/s); 0 selects P-only control (§4.4.4). Range [0, 100].
    pub k_q: f64,
    /// Lead zeros ω_zL/2π (Hz): cancel the spool poles of Eq. 4.4. Range (0, 200].
    pub lead_zero_hz: f64,
    /// Lead poles ω_pL/2π (Hz). Range (0, 200].
    pub lead_pole_hz: f64,
    /// PI zero ω_PI/2π (Hz). Range (0, 200].
    pub pi_zero_hz: f64,
    /// ζ of the lead zeros and poles. Range (0, 2].
    pub zeta: f64,
}

impl Default for CompensatorConfig {
    fn default() -> Self {
        Self { k_q: 5.0, lead_zero_hz: 7.0, lead_pole_hz: 20.0, pi_zero_hz: 8.0, zeta: std::f64::consts::FRAC_1_SQRT_2 }
    }
}

impl CompensatorConfig {
    pub fn params(&self) -> DoubleLeadPiParams {
        DoubleLeadPiParams {
            k_q: self.k_q,
            omega_zl: TWO_PI * self.lead_zero_hz,
            omega_pl: TWO_PI * self.lead_pole_hz,
            omega_pi: TWO_PI * self.pi_zero_hz,
            zeta: self.zeta,
        }
    }
}

/// State filter G_f (Eq. 4.53–4.54).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateFilterConfig {
    /// ω_f/2π (Hz). Range (0, 200].
    pub cutoff_hz: f64,
    /// ζ. Range (0, 2].
    pub zeta: f64,
}

impl Default for StateFilterConfig {
    fn default() -> Self {
        Self { cutoff_hz: 20.0, zeta: std::f64::consts::FRAC_1_SQRT_2 }
    }
}

impl StateFilterConfig {
    pub fn omega_f_rad_s(&self) -> f64 {
        TWO_PI * self.cutoff_hz
    }
}

/// Input dead-zone (Eq. 4.56).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadZoneConfig {
    /// Δ_v for boom, stick, bucket (m/s); 0 disables. Range [0, 0.05].
    pub delta_v_m_s: f64,
    /// Δ for the swing (rad/s); absent → Δ_v divided by the larger swing-cylinder lever
    /// max(|∂y1a/∂θ1|, |∂y1b/∂θ1|) at θ1 = 0, i.e. the same 1 mm/s at the faster cylinder.
    /// Range [0, 0.5].
    pub delta_swing_rad_s: Option<f64>,
}

impl Default for DeadZoneConfig {
    fn default() -> Self {
        Self { delta_v_m_s: 1e-3, delta_swing_rad_s: None }
    }
}

/// Flow limiter (§4.3.3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowLimiterConfig {
    /// Off: γ = 1 always (the Fig. 4.15/4.17/4.18 "no flow limiter" runs).
    pub enabled: bool,
    /// Q_min, the bypass kept through the relief valve (m³/s). Default 10 L/min. Range [0, 1e-3].
    pub q_min_m3s: f64,
    /// Pump flow assumed when the flow meter is not valid in a frame (m³/s). Default 15 L/min,
    /// the low end of the tractor's pump range, so a missing meter errs towards limiting.
    /// Range [0, 2e-3].
    pub pump_flow_fallback_m3s: f64,
}

impl Default for FlowLimiterConfig {
    fn default() -> Self {
        Self { enabled: true, q_min_m3s: 10.0 * LPM, pump_flow_fallback_m3s: 15.0 * LPM }
    }
}

/// Electronic load sensing + MWMF (§4.3.4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadSenseConfig {
    /// P_margin added after the MWMF (Pa). Default 1.05 MPa, the hydro-mechanical margin of
    /// Eq. 4.7 (above the ≈ 1 MPa the compensators need, Fig. 4.26). Range [0, 5e6].
    pub margin_pa: f64,
    /// Floor of P_sd (Pa): keeps the PVES pilot pressurised (Fig. 4.19). Range [0, 12e6].
    pub floor_pa: f64,
    /// Maximum of P_sd (Pa): HEnRE's ≈ 12 MPa working maximum. Range [floor_pa, 25e6].
    pub max_pa: f64,
    /// MWMF window (s), 10 sub-intervals. The thesis asks only that it be longer than the
    /// period of any system oscillation; 0.5 s covers the ≈ 2–3 Hz pressure oscillation of
    /// Fig. 4.11 and the ripple of Fig. 4.23. Range [0.01, 10].
    pub window_s: f64,
    /// Rate limit on decreases of the filtered demand (Pa/s); the thesis gives no number:
    /// 10 MPa/s brings 12 MPa down to the floor in under a second. Range (0, 1e9].
    pub fall_rate_pa_s: f64,
}

impl Default for LoadSenseConfig {
    fn default() -> Self {
        Self { margin_pa: 1.05e6, floor_pa: 3.5e6, max_pa: 12e6, window_s: 0.5, fall_rate_pa_s: 10e6 }
    }
}

/// Every tunable of the supervisor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Control period (s). Default 1 ms (1 kHz). Range [1e-4, 0.01].
    pub period_s: f64,
    /// Position gain K_p of Eq. 4.49 (1/s); used in `Position` mode. Range [0, 100].
    pub k_p: f64,
    /// Largest |v_d| accepted per actuator `[swing (rad/s), boom, stick, bucket (m/s)]`; a larger
    /// command is rejected as invalid, and v_dc is saturated there. Ranges (0, 10].
    pub max_speed: [f64; 4],
    pub compensator: CompensatorConfig,
    pub state_filter: StateFilterConfig,
    pub dead_zone: DeadZoneConfig,
    pub flow_limiter: FlowLimiterConfig,
    pub load_sense: LoadSenseConfig,
    pub regulator: RegulatorMode,
    /// P_s request of [`RegulatorMode::ConstantPressure`] (Pa). Range [load_sense.floor_pa, load_sense.max_pa].
    pub constant_pressure_pa: f64,
    /// Pressure-compensated sections (Fig. 4.28): Q → spool from the flow characteristic alone.
    /// Without compensators (Fig. 4.27) the spool comes from (Q, ΔP) through the orifice K_q.
    pub pressure_compensated: bool,
    /// Smallest metering ΔP used to invert the orifice law without compensators (Pa): a lower
    /// measured ΔP would ask for an unbounded opening. Range (0, 5e6].
    pub min_orifice_dp_pa: f64,
    /// Overrunning-load gain schedule (boom/stick/bucket): below this meter-in port pressure
    /// (Pa) the flow error into G_CQ is divided by the meter-out orifice's excess flow gain
    /// (`supervisor::overrun_gain`). `None` (default) = off. Range (0, 5e6].
    pub overrun_gain_schedule_pa: Option<f64>,
    /// Overrunning-load flow gain (boom/stick/bucket): the valve input Q_in is divided by
    /// f̂ = max(1, (A_in/A_out)·√(P_L/ΔP_margin)), P_L the load pressure at the meter-out port
    /// from the port pressures low-passed with this time constant (s)
    /// (`supervisor::load_flow_gain`); needs `pressure_compensated` (the cap and rod pressures
    /// become required channels). `None` (default) = off. Range [0.005, 10] s.
    pub overrun_flow_gain_tau_s: Option<f64>,
    /// Dynamic pressure feedback while the load overruns (boom/stick/bucket, needs
    /// `overrun_flow_gain_tau_s`): ΔQ_in = −K · BP(P_L), P_L = P_c − P_r A_r/A_c, BP a first-order
    /// high-pass and low-pass at `overrun_pressure_feedback_band_hz` — a flow–pressure coefficient
    /// added at the meter-out-governed oil-column mode, none in steady state
    /// (`supervisor::PressureFeedback`). K in m³/(s·Pa); `None` (default) = off. Range (0, 1e-9].
    pub overrun_pressure_feedback_m3s_pa: Option<f64>,
    /// Corners [high-pass, low-pass] of the pressure feedback's band (Hz), 0.05 ≤ lo < hi ≤ 100.
    pub overrun_pressure_feedback_band_hz: [f64; 2],
    /// Dead-band search (boom/stick/bucket) for a true spool overlap wider than the machine
    /// file's (SPEC §3.1: up to 30 % of travel): from the start of each motion (v*_dc leaving 0
    /// or changing sign) the spool command carries an extra opening beyond the inverse dead band
    /// that grows at this rate (m/s of spool travel) until the filtered position has moved
    /// `dead_band_search_move_m` the commanded way, then is held until the motion ends; at most
    /// `dead_band_search_max_m`. While it searches G_CQ's flow error is held at 0 (no wind-up
    /// against a spool still inside the overlap) (`supervisor::DeadBandSearch`). `None` (default)
    /// = off. Range (0, 0.01] m/s.
    pub dead_band_search_m_s: Option<f64>,
    /// Displacement that ends the search (m). Range (0, 0.01].
    pub dead_band_search_move_m: f64,
    /// Largest extra opening (m). Range (0, 0.005].
    pub dead_band_search_max_m: f64,
    /// Relief-valve map; absent → [`ReliefMap::nominal`] (Fig. 4.13–4.14) until calibrated.
    pub relief_map: Option<ReliefMap>,
    /// The `henre-supervisor` process: a cylinder command older than this many cycles is not
    /// used (neutral valve command, state `Syncing`, so the watchdog holds). Default 3 (the
    /// cab); a bench without real-time scheduling may allow more. Range [1, 1000].
    pub command_stale_cycles: u32,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            period_s: 1e-3,
            k_p: 5.0,
            max_speed: [2.0, 1.0, 1.0, 1.0],
            compensator: CompensatorConfig::default(),
            state_filter: StateFilterConfig::default(),
            dead_zone: DeadZoneConfig::default(),
            flow_limiter: FlowLimiterConfig::default(),
            load_sense: LoadSenseConfig::default(),
            regulator: RegulatorMode::ElectronicLs,
            constant_pressure_pa: 8e6,
            pressure_compensated: true,
            min_orifice_dp_pa: 0.3e6,
            overrun_gain_schedule_pa: None,
            overrun_flow_gain_tau_s: None,
            overrun_pressure_feedback_m3s_pa: None,
            overrun_pressure_feedback_band_hz: [1.5, 5.0],
            dead_band_search_m_s: None,
            dead_band_search_move_m: 0.15e-3,
            dead_band_search_max_m: 0.6e-3,
            relief_map: None,
            command_stale_cycles: 3,
        }
    }
}

/// A configuration value outside its allowed range, or an unreadable file.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorConfigError {
    #[error("supervisor config: `{field}` = {value} is outside {range}")]
    OutOfRange { field: &'static str, value: f64, range: &'static str },
    #[error("supervisor config: relief_map: {0}")]
    ReliefMap(#[from] crate::relief_map::ReliefMapError),
    #[error("supervisor config TOML: {0}")]
    Toml(String),
}

fn check(field: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), SupervisorConfigError> {
    if value.is_finite() && ok { Ok(()) } else { Err(SupervisorConfigError::OutOfRange { field, value, range }) }
}

impl SupervisorConfig {
    /// The overrunning-load preset on top of this config: the opt-in pieces for a load that
    /// overruns its meter-out orifice (the boom lowering under its weight) and a spool overlap
    /// wider than the machine file's — the overrun flow gain from the load pressure low-passed
    /// over 0.3 s, the band-limited pressure feedback while the load overruns (2·10⁻¹¹ m³/(s·Pa),
    /// 1.5–5 Hz), the dead-band search (0.7 mm/s) — and the state filter G_f at 10 Hz instead of
    /// 20 Hz. Loop margins then GM 7.9 at 7.5 Hz, PM 82° at 0.8 Hz instead of Table 4.1's 8.7 at
    /// 10.9 Hz, 86°, so it is not the default. Needs pressure-compensated sections. In TOML:
    /// `overrun_flow_gain_tau_s = 0.3`, `overrun_pressure_feedback_m3s_pa = 2e-11`,
    /// `overrun_pressure_feedback_band_hz = [1.5, 5.0]`, `dead_band_search_m_s = 7e-4`,
    /// `[state_filter] cutoff_hz = 10`. docs/hydraulic-control.md measures it.
    pub fn with_overrunning_load_preset(mut self) -> Self {
        self.overrun_flow_gain_tau_s = Some(0.3);
        self.overrun_pressure_feedback_m3s_pa = Some(2e-11);
        self.overrun_pressure_feedback_band_hz = [1.5, 5.0];
        self.dead_band_search_m_s = Some(0.7e-3);
        self.state_filter.cutoff_hz = 10.0;
        self
    }

    /// Parse and validate.
    pub fn from_toml_str(s: &str) -> Result<Self, SupervisorConfigError> {
        let c: Self = toml::from_str(s).map_err(|e| SupervisorConfigError::Toml(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    pub fn to_toml_string(&self) -> Result<String, SupervisorConfigError> {
        toml::to_string(self).map_err(|e| SupervisorConfigError::Toml(e.to_string()))
    }

    /// The relief map in force.
    pub fn relief_map_or_nominal(&self) -> ReliefMap {
        self.relief_map.clone().unwrap_or_else(ReliefMap::nominal)
    }

    /// Every field against its range; the first violation is returned with its name.
    pub fn validate(&self) -> Result<(), SupervisorConfigError> {
        let p = self.period_s;
        check("period_s", p, (1e-4..=0.01).contains(&p), "[1e-4, 0.01] s")?;
        check("k_p", self.k_p, (0.0..=100.0).contains(&self.k_p), "[0, 100] 1/s")?;
        let cs = self.command_stale_cycles;
        check("command_stale_cycles", f64::from(cs), (1..=1000).contains(&cs), "[1, 1000] cycles")?;
        const SPEED: [&str; 4] = ["max_speed[0]", "max_speed[1]", "max_speed[2]", "max_speed[3]"];
        for (name, v) in SPEED.iter().zip(self.max_speed) {
            check(name, v, v > 0.0 && v <= 10.0, "(0, 10]")?;
        }
        let c = &self.compensator;
        check("compensator.k_q", c.k_q, (0.0..=100.0).contains(&c.k_q), "[0, 100] 1/s")?;
        // Frequencies must stay below Nyquist for Tustin to make sense.
        let nyq = 0.5 / p;
        let freq_ok = |f: f64| f > 0.0 && f <= 200.0 && f < 0.5 * nyq;
        check("compensator.lead_zero_hz", c.lead_zero_hz, freq_ok(c.lead_zero_hz), "(0, 200] Hz and < Nyquist/2")?;
        check("compensator.lead_pole_hz", c.lead_pole_hz, freq_ok(c.lead_pole_hz), "(0, 200] Hz and < Nyquist/2")?;
        check("compensator.pi_zero_hz", c.pi_zero_hz, freq_ok(c.pi_zero_hz), "(0, 200] Hz and < Nyquist/2")?;
        check("compensator.zeta", c.zeta, c.zeta > 0.0 && c.zeta <= 2.0, "(0, 2]")?;
        let f = &self.state_filter;
        check("state_filter.cutoff_hz", f.cutoff_hz, freq_ok(f.cutoff_hz), "(0, 200] Hz and < Nyquist/2")?;
        check("state_filter.zeta", f.zeta, f.zeta > 0.0 && f.zeta <= 2.0, "(0, 2]")?;
        let d = &self.dead_zone;
        check("dead_zone.delta_v_m_s", d.delta_v_m_s, (0.0..=0.05).contains(&d.delta_v_m_s), "[0, 0.05] m/s")?;
        if let Some(s) = d.delta_swing_rad_s {
            check("dead_zone.delta_swing_rad_s", s, (0.0..=0.5).contains(&s), "[0, 0.5] rad/s")?;
        }
        let l = &self.flow_limiter;
        check("flow_limiter.q_min_m3s", l.q_min_m3s, (0.0..=1e-3).contains(&l.q_min_m3s), "[0, 1e-3] m³/s")?;
        check(
            "flow_limiter.pump_flow_fallback_m3s",
            l.pump_flow_fallback_m3s,
            (0.0..=2e-3).contains(&l.pump_flow_fallback_m3s),
            "[0, 2e-3] m³/s",
        )?;
        let s = &self.load_sense;
        check("load_sense.margin_pa", s.margin_pa, (0.0..=5e6).contains(&s.margin_pa), "[0, 5e6] Pa")?;
        check("load_sense.floor_pa", s.floor_pa, (0.0..=12e6).contains(&s.floor_pa), "[0, 12e6] Pa")?;
        check(
            "load_sense.max_pa",
            s.max_pa,
            s.max_pa >= s.floor_pa && s.max_pa <= 25e6,
            "[load_sense.floor_pa, 25e6] Pa",
        )?;
        check("load_sense.window_s", s.window_s, (0.01..=10.0).contains(&s.window_s), "[0.01, 10] s")?;
        check(
            "load_sense.fall_rate_pa_s",
            s.fall_rate_pa_s,
            s.fall_rate_pa_s > 0.0 && s.fall_rate_pa_s <= 1e9,
            "(0, 1e9] Pa/s",
        )?;
        check(
            "constant_pressure_pa",
            self.constant_pressure_pa,
            self.constant_pressure_pa >= s.floor_pa && self.constant_pressure_pa <= s.max_pa,
            "[load_sense.floor_pa, load_sense.max_pa] Pa",
        )?;
        check(
            "min_orifice_dp_pa",
            self.min_orifice_dp_pa,
            self.min_orifice_dp_pa > 0.0 && self.min_orifice_dp_pa <= 5e6,
            "(0, 5e6] Pa",
        )?;
        if let Some(p) = self.overrun_gain_schedule_pa {
            check("overrun_gain_schedule_pa", p, p > 0.0 && p <= 5e6, "(0, 5e6] Pa")?;
        }
        if let Some(t) = self.overrun_flow_gain_tau_s {
            check("overrun_flow_gain_tau_s", t, (0.005..=10.0).contains(&t), "[0.005, 10] s")?;
            // the gain is derived for compensated sections (meter-in at ΔP_margin)
            check(
                "pressure_compensated",
                f64::from(u8::from(self.pressure_compensated)),
                self.pressure_compensated,
                "{true} while overrun_flow_gain_tau_s is set",
            )?;
        }
        if let Some(k) = self.overrun_pressure_feedback_m3s_pa {
            check("overrun_pressure_feedback_m3s_pa", k, k > 0.0 && k <= 1e-9, "(0, 1e-9] m³/(s·Pa)")?;
            let [lo, hi] = self.overrun_pressure_feedback_band_hz;
            check("overrun_pressure_feedback_band_hz[0]", lo, (0.05..=100.0).contains(&lo), "[0.05, 100] Hz")?;
            check("overrun_pressure_feedback_band_hz[1]", hi, hi > lo && hi <= 100.0, "(band[0], 100] Hz")?;
            check(
                "overrun_flow_gain_tau_s",
                self.overrun_flow_gain_tau_s.unwrap_or(f64::NAN),
                self.overrun_flow_gain_tau_s.is_some(),
                "set (the pressure feedback acts while its f̂ > 1)",
            )?;
        }
        if let Some(r) = self.dead_band_search_m_s {
            check("dead_band_search_m_s", r, r > 0.0 && r <= 0.01, "(0, 0.01] m/s")?;
            let mv = self.dead_band_search_move_m;
            check("dead_band_search_move_m", mv, mv > 0.0 && mv <= 0.01, "(0, 0.01] m")?;
            let mx = self.dead_band_search_max_m;
            check("dead_band_search_max_m", mx, mx > 0.0 && mx <= 0.005, "(0, 0.005] m")?;
        }
        if let Some(m) = &self.relief_map {
            m.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_staleness_is_validated_and_read() {
        let c = SupervisorConfig { command_stale_cycles: 0, ..SupervisorConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("command_stale_cycles"));
        assert_eq!(SupervisorConfig::default().command_stale_cycles, 3, "the cab's value");
        let t = SupervisorConfig::from_toml_str("command_stale_cycles = 10\n").unwrap();
        assert_eq!(t.command_stale_cycles, 10);
    }

    #[test]
    fn the_overrunning_load_preset_is_valid_and_its_toml_is_the_same() {
        let p = SupervisorConfig::default().with_overrunning_load_preset();
        p.validate().expect("the preset validates");
        assert_ne!(p, SupervisorConfig::default());
        let t = SupervisorConfig::from_toml_str(
            "overrun_flow_gain_tau_s = 0.3\noverrun_pressure_feedback_m3s_pa = 2e-11\n\
             overrun_pressure_feedback_band_hz = [1.5, 5.0]\ndead_band_search_m_s = 7e-4\n\
             [state_filter]\ncutoff_hz = 10\n",
        )
        .expect("the documented TOML parses");
        assert_eq!(t, p, "the doc's TOML must give the preset");
    }

    #[test]
    fn defaults_are_valid_and_the_thesis_values() {
        let c = SupervisorConfig::default();
        c.validate().unwrap();
        let p = c.compensator.params();
        assert_eq!(p.k_q, 5.0);
        assert!((p.omega_zl - 7.0 * TWO_PI).abs() < 1e-12 && (p.omega_pl - 20.0 * TWO_PI).abs() < 1e-12);
        assert!((c.flow_limiter.q_min_m3s * 60e3 - 10.0).abs() < 1e-9);
        assert_eq!((c.load_sense.floor_pa, c.load_sense.max_pa), (3.5e6, 12e6));
    }

    #[test]
    fn toml_round_trip_and_partial_files() {
        let c = SupervisorConfig { regulator: RegulatorMode::HydroMechanicalLs, ..Default::default() };
        let s = c.to_toml_string().unwrap();
        assert_eq!(SupervisorConfig::from_toml_str(&s).unwrap(), c);
        let partial = "regulator = \"constant-pressure\"\n[compensator]\nk_q = 0.0\n";
        let p = SupervisorConfig::from_toml_str(partial).unwrap();
        assert_eq!(
            (p.regulator, p.compensator.k_q, p.compensator.lead_zero_hz),
            (RegulatorMode::ConstantPressure, 0.0, 7.0)
        );
    }

    #[test]
    fn a_calibrated_relief_map_lives_in_the_config() {
        let c = SupervisorConfig { relief_map: Some(ReliefMap::nominal()), ..Default::default() };
        let s = c.to_toml_string().unwrap();
        assert!(s.contains("[relief_map]"), "{s}");
        assert_eq!(SupervisorConfig::from_toml_str(&s).unwrap(), c);
        // A broken table is caught by validate, naming the map's field.
        let mut bad = c.clone();
        if let Some(m) = bad.relief_map.as_mut() {
            m.voltage_nodes_v[3] = 0.0;
        }
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("voltage_nodes_v"), "{e}");
    }

    #[test]
    fn unknown_fields_and_out_of_range_values_are_named() {
        let e = SupervisorConfig::from_toml_str("k_pp = 5.0\n").unwrap_err();
        assert!(e.to_string().contains("k_pp"), "{e}");
        let e = SupervisorConfig::from_toml_str("[compensator]\nk_q = -1.0\n").unwrap_err();
        assert!(e.to_string().contains("compensator.k_q"), "{e}");
        let mut c = SupervisorConfig::default();
        c.load_sense.max_pa = 2e6;
        assert!(c.validate().unwrap_err().to_string().contains("load_sense.max_pa"));
        let mut c = SupervisorConfig::default();
        c.state_filter.cutoff_hz = f64::NAN;
        assert!(c.validate().unwrap_err().to_string().contains("state_filter.cutoff_hz"));
        let c = SupervisorConfig { constant_pressure_pa: 20e6, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("constant_pressure_pa"));
    }
}
