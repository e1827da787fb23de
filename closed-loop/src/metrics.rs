//! What a run measured: the per-tick [`Sample`] series kept by the runner and the [`Metrics`]
//! computed from it — the tracking envelopes of Fig. 4.36–4.37 (Δr, Δz, Δφ, ΔY2–4 after the
//! first second), the supply-pressure range and the flow-limiter gain, the spectral peak of P_s
//! (the sustained oscillation of Fig. 4.11), the direction of coordinated motion while γ < 1
//! (§4.3.3), spool sign changes and the position error at rest (Fig. 4.34, Eq. 4.57) and the
//! steady ramp error (Fig. 4.33, Eq. 4.52).

use std::f64::consts::PI;

use serde::Serialize;

use crate::chain::LoopFaults;

/// The quantities of one tick the metrics and plots need (SI).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    pub t: f64,
    /// Task reference x_h and measured task pose x_m `[θ, r, z, φ]` (NaN without the planner).
    pub x_ref: [f64; 4],
    pub x_meas: [f64; 4],
    /// Measured and desired actuators `[θ1, y2, y3, y4]`, desired velocity, cylinder modes.
    pub y: [f64; 4],
    pub y_d: [f64; 4],
    pub v_d: [f64; 4],
    pub mode: [u32; 4],
    pub p_s: f64,
    pub p_ls: f64,
    pub p_c: [f64; 4],
    pub p_r: [f64; 4],
    pub p_sd_raw: f64,
    pub p_sd_mwmf: f64,
    pub gamma: f64,
    pub q_pump: f64,
    /// Supervisor Q_req (before γ) and Q_cmd (after γ) (m³/s).
    pub q_req: [f64; 4],
    pub q_cmd: [f64; 4],
    /// True actuator flow into the cap/A side (m³/s) and true bypass over the relief.
    pub q_act: [f64; 4],
    pub q_bypass: f64,
    /// Spool command (V) and measured spool (m); commanded spool from the voltage (m).
    pub u: [f64; 4],
    pub spool_cmd: [f64; 4],
    pub spool: [f64; 4],
    pub v_star: [f64; 4],
    /// Task velocity in the r–z plane the supervisor commands (J · v*_dc mapped) and the one
    /// achieved (true joint rates), and the source's v_h (m/s).
    pub v_cmd_rz: [f64; 2],
    pub v_ach_rz: [f64; 2],
    pub v_ref_rz: [f64; 2],
    pub at_rest: bool,
    pub through_planner: bool,
}

/// A peak of an amplitude spectrum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SpectralPeak {
    pub frequency_hz: f64,
    /// Amplitude of the sinusoid at that frequency (Pa for P_s).
    pub amplitude: f64,
}

/// Amplitude of the component at `f_hz` of `x` sampled every `dt` (Hann window, mean removed,
/// amplitude-corrected so a pure sinusoid of amplitude A gives A).
pub fn amplitude_at(x: &[f64], dt: f64, f_hz: f64) -> f64 {
    let n = x.len();
    if n < 4 {
        return 0.0;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let w = 2.0 * PI * f_hz * dt;
    let (mut re, mut im, mut wsum) = (0.0, 0.0, 0.0);
    for (k, &v) in x.iter().enumerate() {
        let hann = 0.5 - 0.5 * (2.0 * PI * k as f64 / (n - 1) as f64).cos();
        let a = w * k as f64;
        re += hann * (v - mean) * a.cos();
        im += hann * (v - mean) * a.sin();
        wsum += hann;
    }
    2.0 * re.hypot(im) / wsum
}

/// The largest amplitude between `f_lo` and `f_hi` on a grid of `df` (Hz).
pub fn spectral_peak(x: &[f64], dt: f64, f_lo: f64, f_hi: f64, df: f64) -> SpectralPeak {
    let mut best = SpectralPeak::default();
    let mut f = f_lo;
    while f <= f_hi {
        let a = amplitude_at(x, dt, f);
        if a > best.amplitude {
            best = SpectralPeak { frequency_hz: f, amplitude: a };
        }
        f += df;
    }
    best
}

/// Metrics of a run. Errors are reference − measured; everything marked "after settle" is
/// taken from `settle_s` (1 s) on. NaN (JSON `null`) where a quantity does not apply (task
/// errors of a cylinder-space run).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    pub sim_seconds: f64,
    pub wall_seconds: f64,
    pub real_time_factor: f64,
    pub settle_s: f64,
    /// Largest |Δr|, |Δz| (m), |Δφ| (rad) after settle (Fig. 4.36–4.37).
    pub max_abs_dr_m: f64,
    pub max_abs_dz_m: f64,
    pub max_abs_dphi_rad: f64,
    /// Largest |ΔY| of cylinders 2–4 (m) after settle, over ticks in position mode.
    pub max_abs_dy_m: [f64; 3],
    pub rms_dr_m: f64,
    pub rms_dz_m: f64,
    pub rms_dy_m: [f64; 3],
    /// Supply pressure range and lowest γ after settle; P_s minimum over the whole run.
    pub min_ps_pa: f64,
    pub max_ps_pa: f64,
    pub min_gamma: f64,
    pub min_ps_whole_run_pa: f64,
    /// Lowest P_s after settle averaged over [`PS_SMOOTHING_TICKS`] ticks (Pa): the supply
    /// pressure without the transducer's noise (hifi: σ = 15 kPa), for the floor comparisons.
    pub min_ps_smoothed_pa: f64,
    /// Fraction of the ticks after settle with γ < 1.
    pub gamma_active_fraction: f64,
    /// Largest angle between the achieved and the commanded (J · v*_dc) r–z velocity while
    /// γ < 1, both exceed 1 cm/s and the commanded direction has been steady (within 5°) for
    /// [`DIRECTION_STEADY_S`] (rad); NaN if never; the same against the source's v_h.
    pub max_direction_error_rad: f64,
    pub max_direction_error_vs_reference_rad: f64,
    pub direction_samples: u64,
    /// 95th percentile of the direction error samples while γ < 1 (rad; NaN if none).
    pub p95_direction_error_rad: f64,
    /// The same direction error over the ticks with γ = 1 (the plant's own direction error
    /// without the limiter acting; starts from rest count here too): max, 95th percentile and
    /// count — the baseline the limited motion compares with.
    pub max_direction_error_unlimited_rad: f64,
    pub p95_direction_error_unlimited_rad: f64,
    pub direction_samples_unlimited: u64,
    /// P_s spectrum after settle: the peak between 1 and 20 Hz.
    pub ps_peak: SpectralPeak,
    /// P_s − requested P_sd after settle over the ticks with a pressure request (electronic LS,
    /// constant pressure): mean and RMS (Pa); NaN under hydro-mechanical LS. How well the relief
    /// map in the loop turns a request into a pressure.
    pub ps_minus_request_mean_pa: f64,
    pub ps_minus_request_rms_pa: f64,
    /// Spool command sign changes (outside the nominal dead band) per actuator while the
    /// reference is at rest (after REST_SETTLE_S into each rest), and the largest |y_d − y| then (m).
    pub rest_spool_sign_changes: [u64; 4],
    pub rest_max_abs_error: [f64; 4],
    pub rest_seconds: f64,
    /// Path time-scaling (crate::time_scaling): the smallest σ = dτ/dt over the run, and path
    /// time over run time at the end of the run (1 for a path played at its own pace; < 1 when
    /// the path was slowed under the flow limiter — the errors above are then against the
    /// slowed reference the planner was sent). NaN for sources without a path clock. Set by the
    /// runner from [`crate::RunOutcome::path_clock`].
    pub min_time_scale: f64,
    pub path_time_ratio: f64,
    pub faults: LoopFaults,
}

/// The commanded direction must have been steady this long for a direction sample (s).
pub const DIRECTION_STEADY_S: f64 = 0.2;

/// Length of the moving mean behind [`Metrics::min_ps_smoothed_pa`] (ticks).
pub const PS_SMOOTHING_TICKS: usize = 10;

/// Time into a rest period before the at-rest metrics count (s).
pub const REST_SETTLE_S: f64 = 1.0;

/// Compute the metrics of a sample series. `dead_band_m` per section: a spool command inside
/// it is "closed" (no sign).
pub fn compute(samples: &[Sample], settle_s: f64, dead_band_m: [f64; 4], dt: f64) -> Metrics {
    let mut m = Metrics {
        settle_s,
        max_abs_dr_m: f64::NAN,
        max_abs_dz_m: f64::NAN,
        max_abs_dphi_rad: f64::NAN,
        max_abs_dy_m: [f64::NAN; 3],
        rms_dr_m: f64::NAN,
        rms_dz_m: f64::NAN,
        rms_dy_m: [f64::NAN; 3],
        min_ps_pa: f64::INFINITY,
        max_ps_pa: f64::NEG_INFINITY,
        min_gamma: f64::INFINITY,
        min_ps_whole_run_pa: f64::INFINITY,
        min_ps_smoothed_pa: f64::INFINITY,
        max_direction_error_rad: f64::NAN,
        max_direction_error_vs_reference_rad: f64::NAN,
        max_direction_error_unlimited_rad: f64::NAN,
        p95_direction_error_rad: f64::NAN,
        p95_direction_error_unlimited_rad: f64::NAN,
        ps_minus_request_mean_pa: f64::NAN,
        ps_minus_request_rms_pa: f64::NAN,
        min_time_scale: f64::NAN,
        path_time_ratio: f64::NAN,
        ..Metrics::default()
    };

    let (mut n_req, mut s_req, mut s2_req) = (0u64, 0.0, 0.0);
    let (mut dir_limited, mut dir_unlimited) = (Vec::new(), Vec::new());
    let nanmax = |a: f64, b: f64| if a.is_nan() || b > a { b } else { a };
    let (mut n_task, mut s_dr, mut s_dz) = (0u64, 0.0, 0.0);
    let mut n_y = [0u64; 3];
    let mut s_y = [0.0; 3];
    let mut n_after = 0u64;
    let mut n_gamma = 0u64;
    let mut ps_series = Vec::with_capacity(samples.len());
    let mut last_sign = [0i8; 4];
    let mut rest_since: Option<f64> = None;
    let ang = |a: [f64; 2], b: [f64; 2]| (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]).abs();
    let steady_ticks = (DIRECTION_STEADY_S / dt).round() as usize;
    for (idx, s) in samples.iter().enumerate() {
        m.min_ps_whole_run_pa = m.min_ps_whole_run_pa.min(s.p_s);
        // rest metrics
        if s.at_rest {
            let since = *rest_since.get_or_insert(s.t);
            if s.t - since >= REST_SETTLE_S {
                m.rest_seconds += dt;
                for i in 0..4 {
                    let x = s.spool_cmd[i];
                    let sign = if x > dead_band_m[i] {
                        1
                    } else if x < -dead_band_m[i] {
                        -1
                    } else {
                        0
                    };
                    if sign != 0 {
                        if last_sign[i] != 0 && sign != last_sign[i] {
                            m.rest_spool_sign_changes[i] += 1;
                        }
                        last_sign[i] = sign;
                    }
                    if s.mode[i] == 1 {
                        m.rest_max_abs_error[i] = m.rest_max_abs_error[i].max((s.y_d[i] - s.y[i]).abs());
                    }
                }
            }
        } else {
            rest_since = None;
            last_sign = [0; 4];
        }
        if s.t < settle_s {
            continue;
        }
        n_after += 1;
        ps_series.push(s.p_s);
        m.min_ps_pa = m.min_ps_pa.min(s.p_s);
        m.max_ps_pa = m.max_ps_pa.max(s.p_s);
        m.min_gamma = m.min_gamma.min(s.gamma);
        if s.gamma < 1.0 {
            n_gamma += 1;
        }
        if s.p_sd_mwmf > 0.0 {
            let d = s.p_s - s.p_sd_mwmf;
            n_req += 1;
            s_req += d;
            s2_req += d * d;
        }
        if s.through_planner {
            let dr = s.x_ref[1] - s.x_meas[1];
            let dz = s.x_ref[2] - s.x_meas[2];
            let dphi = henre_machine::wrap_angle(s.x_ref[3] - s.x_meas[3]);
            m.max_abs_dr_m = nanmax(m.max_abs_dr_m, dr.abs());
            m.max_abs_dz_m = nanmax(m.max_abs_dz_m, dz.abs());
            m.max_abs_dphi_rad = nanmax(m.max_abs_dphi_rad, dphi.abs());
            s_dr += dr * dr;
            s_dz += dz * dz;
            n_task += 1;
        }
        for i in 0..3 {
            if s.mode[i + 1] == 1 {
                let e = s.y_d[i + 1] - s.y[i + 1];
                m.max_abs_dy_m[i] = nanmax(m.max_abs_dy_m[i], e.abs());
                s_y[i] += e * e;
                n_y[i] += 1;
            }
        }
        // the commanded direction must have been steady (within 5°) for DIRECTION_STEADY_S:
        // the valves need that long to turn the motion (spool dynamics, dead band)
        let steady = idx >= steady_ticks && {
            let past = samples[idx - steady_ticks].v_cmd_rz;
            past[0].hypot(past[1]) > 0.01 && ang(past, s.v_cmd_rz) < 5f64.to_radians()
        };
        if steady {
            // directions of the motion over the last DIRECTION_STEADY_S (mean velocities), so
            // that the ripple of a slow cylinder does not count as a change of direction
            let window = &samples[idx + 1 - steady_ticks..=idx];
            let mean = |f: &dyn Fn(&Sample) -> [f64; 2]| {
                let mut a = [0.0; 2];
                for w in window {
                    let v = f(w);
                    a[0] += v[0] / steady_ticks as f64;
                    a[1] += v[1] / steady_ticks as f64;
                }
                a
            };
            let v_ach = mean(&|w| w.v_ach_rz);
            let v_cmd = mean(&|w| w.v_cmd_rz);
            let v_ref = mean(&|w| w.v_ref_rz);
            let ach = v_ach[0].hypot(v_ach[1]);
            let cmd = v_cmd[0].hypot(v_cmd[1]);
            if ach > 0.01 && cmd > 0.01 && s.gamma >= 1.0 {
                let e = ang(v_ach, v_cmd);
                m.max_direction_error_unlimited_rad = nanmax(m.max_direction_error_unlimited_rad, e);
                dir_unlimited.push(e);
                m.direction_samples_unlimited += 1;
            } else if ach > 0.01 && cmd > 0.01 {
                let e = ang(v_ach, v_cmd);
                m.max_direction_error_rad = nanmax(m.max_direction_error_rad, e);
                dir_limited.push(e);
                if v_ref[0].hypot(v_ref[1]) > 0.01 {
                    m.max_direction_error_vs_reference_rad =
                        nanmax(m.max_direction_error_vs_reference_rad, ang(v_ach, v_ref));
                }
                m.direction_samples += 1;
            }
        }
    }
    m.p95_direction_error_rad = percentile(&mut dir_limited, 0.95);
    m.p95_direction_error_unlimited_rad = percentile(&mut dir_unlimited, 0.95);
    if n_req > 0 {
        m.ps_minus_request_mean_pa = s_req / n_req as f64;
        m.ps_minus_request_rms_pa = (s2_req / n_req as f64).sqrt();
    }
    if n_task > 0 {
        m.rms_dr_m = (s_dr / n_task as f64).sqrt();
        m.rms_dz_m = (s_dz / n_task as f64).sqrt();
    }
    for i in 0..3 {
        if n_y[i] > 0 {
            m.rms_dy_m[i] = (s_y[i] / n_y[i] as f64).sqrt();
        }
    }
    for w in ps_series.windows(PS_SMOOTHING_TICKS) {
        m.min_ps_smoothed_pa = m.min_ps_smoothed_pa.min(w.iter().sum::<f64>() / PS_SMOOTHING_TICKS as f64);
    }
    if !m.min_ps_smoothed_pa.is_finite() {
        m.min_ps_smoothed_pa = f64::NAN;
    }
    if n_after > 0 {
        m.gamma_active_fraction = n_gamma as f64 / n_after as f64;
        m.ps_peak = spectral_peak(&ps_series, dt, 1.0, 20.0, 0.05);
    } else {
        m.min_ps_pa = f64::NAN;
        m.max_ps_pa = f64::NAN;
        m.min_gamma = f64::NAN;
    }
    m
}

/// The `q`-quantile (nearest rank) of `x` (sorted in place); NaN if empty.
fn percentile(x: &mut [f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_by(f64::total_cmp);
    let k = ((q * x.len() as f64).ceil() as usize).clamp(1, x.len()) - 1;
    x[k]
}

/// Mean error y_d − y of `actuator` over [t0, t1] (s) and the mean desired velocity there:
/// the steady ramp error of Fig. 4.33 (Eq. 4.52 for P-only control: e = Δ v / ((1 + Δ) K_p)).
pub fn mean_error(samples: &[Sample], actuator: usize, t0: f64, t1: f64) -> Option<(f64, f64)> {
    let (mut n, mut e, mut v) = (0u64, 0.0, 0.0);
    for s in samples.iter().filter(|s| s.t >= t0 && s.t <= t1) {
        e += s.y_d[actuator] - s.y[actuator];
        v += s.v_d[actuator];
        n += 1;
    }
    (n > 0).then(|| (e / n as f64, v / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn amplitude_of_a_sinusoid() {
        let dt = 1e-3;
        let x: Vec<f64> = (0..8000).map(|k| 3.0 + 0.7 * (2.0 * PI * 4.0 * k as f64 * dt).sin()).collect();
        assert!((amplitude_at(&x, dt, 4.0) - 0.7).abs() < 0.01);
        assert!(amplitude_at(&x, dt, 9.0) < 0.01);
        let p = spectral_peak(&x, dt, 1.0, 20.0, 0.05);
        assert!((p.frequency_hz - 4.0).abs() < 0.06 && (p.amplitude - 0.7).abs() < 0.01, "{p:?}");
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let mut x = (1..=100).rev().map(f64::from).collect::<Vec<_>>();
        assert_eq!(percentile(&mut x, 0.95), 95.0);
        assert_eq!(percentile(&mut [3.0], 0.95), 3.0);
        assert!(percentile(&mut [], 0.5).is_nan());
    }

    #[test]
    fn rest_sign_changes_ignore_the_dead_band() {
        let mk = |t: f64, x: f64| Sample { t, spool_cmd: [0.0, x, 0.0, 0.0], at_rest: true, ..Sample::default() };
        let mut s = vec![];
        // before REST_SETTLE_S (1 s) nothing counts; then +, 0, −, +, 0, + → 2 changes
        let xs = [1e-3, -1e-3, 1e-3, 2e-3, 0.0, -2e-3, 2e-3, 0.0, 2e-3];
        for (k, x) in xs.iter().enumerate() {
            let t = if k < 3 { 0.3 * k as f64 } else { 1.1 + 0.01 * k as f64 };
            s.push(mk(t, *x));
        }
        let m = compute(&s, 0.0, [0.8e-3; 4], 0.01);
        assert_eq!(m.rest_spool_sign_changes, [0, 2, 0, 0]);
    }
}
