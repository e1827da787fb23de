//! Shared by the developer examples (`dir_study`, `dir_trace`): the `key=value` supervisor
//! overrides on their command lines. Panics on a bad value (developer tools).

use henre_supervisor::SupervisorConfig;

/// Apply every known override in `args` to `sup`: `kq=` K_Q, `wf=` G_f cutoff (Hz), `zeta=` G_f ζ,
/// `kp=` K_p, `nolim` (no flow limiter), `ovr=` overrun gain schedule (Pa), `lff=` overrun flow
/// gain τ (s), `dpf=` pressure feedback K, `dpfband=LO,HI` its band (Hz), `dbs=` dead-band
/// search rate (m/s). Other arguments are left to the caller.
pub fn supervisor_overrides(args: &[String], sup: &mut SupervisorConfig) {
    for a in args {
        let num = |v: &str| -> f64 { v.parse().unwrap_or_else(|e| panic!("{a}: {e}")) };
        if let Some(v) = a.strip_prefix("kq=") {
            sup.compensator.k_q = num(v);
        } else if let Some(v) = a.strip_prefix("wf=") {
            sup.state_filter.cutoff_hz = num(v);
        } else if let Some(v) = a.strip_prefix("zeta=") {
            sup.state_filter.zeta = num(v);
        } else if let Some(v) = a.strip_prefix("kp=") {
            sup.k_p = num(v);
        } else if a == "nolim" {
            sup.flow_limiter.enabled = false;
        } else if let Some(v) = a.strip_prefix("ovr=") {
            sup.overrun_gain_schedule_pa = Some(num(v));
        } else if let Some(v) = a.strip_prefix("lff=") {
            sup.overrun_flow_gain_tau_s = Some(num(v));
        } else if let Some(v) = a.strip_prefix("dpfband=") {
            let (lo, hi) = v.split_once(',').unwrap_or_else(|| panic!("{a}: expected LO,HI"));
            sup.overrun_pressure_feedback_band_hz = [num(lo), num(hi)];
        } else if let Some(v) = a.strip_prefix("dpf=") {
            sup.overrun_pressure_feedback_m3s_pa = Some(num(v));
        } else if let Some(v) = a.strip_prefix("dbs=") {
            sup.dead_band_search_m_s = Some(num(v));
        }
    }
}
