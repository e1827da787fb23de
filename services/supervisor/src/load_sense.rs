//! Electronic load sensing with the Moving-Window-Max-Filter (§4.3.4, Eq. 4.44, Fig. 4.21–4.23).
//!
//! - P_LSi is computed in the controller from the **desired** flow direction, the output v*_dc of
//!   the input dead-zone (§4.4.3): extending → P_c, retracting → P_r, v*_dc = 0 → 0 (cf. the
//!   hydro-mechanical Eq. 4.5, where the spool position decides and a centred spool gives P_min).
//!   The pressure therefore builds while the spool is still crossing its dead band.
//! - P_sd,raw = max_i P_LSi (Fig. 4.21's dotted line, without margin).
//! - P_MWMF(k) = max{P_sd,raw(k), …, P_sd,raw(k − N)} (Eq. 4.44): rises at once, holds at the
//!   crest of an oscillation. Implemented with `M` sub-intervals of `L` samples: the maximum of
//!   each finished sub-interval is kept in a ring; when the current sub-interval is full the
//!   oldest is dropped and a new one starts, so the window spans between (M−1)·L + 1 and M·L
//!   samples ("this causes the exact length of the window to vary"). Per sample: one compare for
//!   the open sub-interval and one with the cached max of the finished ones; once per L samples
//!   an M-entry rescan. Memory is the fixed array `[f64; M]`.
//! - A rate limiter lets decreases through at most at `fall_rate` (Pa/s); increases pass at once.
//! - P_sd = clamp(P_MWMF + P_margin, P_floor, P_max): the floor keeps the PVES pilot stage
//!   pressurised (≥ 3.5 MPa, Fig. 4.19), the maximum is the machine's 12 MPa.

/// Load-sense pressure request of one actuator from its v*_dc and its port pressures (Pa).
#[inline]
pub fn p_ls(v_dc_star: f64, cap_pressure_pa: f64, rod_pressure_pa: f64) -> f64 {
    if v_dc_star > 0.0 {
        cap_pressure_pa
    } else if v_dc_star < 0.0 {
        rod_pressure_pa
    } else {
        0.0
    }
}

/// Moving-window maximum over `M` sub-intervals of `sub_len` samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mwmf<const M: usize> {
    /// Maxima of the finished sub-intervals, a ring; `NEG_INFINITY` = empty.
    finished: [f64; M],
    /// Ring slot of the oldest finished sub-interval.
    oldest: usize,
    /// Max over `finished`.
    finished_max: f64,
    /// Max and sample count of the open sub-interval.
    open_max: f64,
    open_len: usize,
    sub_len: usize,
}

impl<const M: usize> Mwmf<M> {
    /// `sub_len` ≥ 1 samples per sub-interval; `M` ≥ 1 (the open one included), so the finished
    /// ring holds M − 1 entries in use.
    pub fn new(sub_len: usize) -> Option<Self> {
        if sub_len == 0 || M == 0 {
            return None;
        }
        Some(Self {
            finished: [f64::NEG_INFINITY; M],
            oldest: 0,
            finished_max: f64::NEG_INFINITY,
            open_max: f64::NEG_INFINITY,
            open_len: 0,
            sub_len,
        })
    }

    /// Sub-intervals (including the open one).
    pub const fn sub_intervals(&self) -> usize {
        M
    }

    pub fn sub_len(&self) -> usize {
        self.sub_len
    }

    /// Shortest and longest window in samples once it has filled.
    pub fn window_bounds(&self) -> (usize, usize) {
        ((M - 1) * self.sub_len + 1, M * self.sub_len)
    }

    /// Feed one sample, return the window maximum including it.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if self.open_len == self.sub_len {
            self.close_open_interval();
        }
        if x > self.open_max || self.open_len == 0 {
            self.open_max = x;
        }
        self.open_len += 1;
        if self.open_max > self.finished_max { self.open_max } else { self.finished_max }
    }

    fn close_open_interval(&mut self) {
        if M > 1 {
            // The slot of the oldest finished interval takes the one just closed.
            self.finished[self.oldest] = self.open_max;
            self.oldest = (self.oldest + 1) % (M - 1);
            let mut m = f64::NEG_INFINITY;
            for v in &self.finished[..M - 1] {
                if *v > m {
                    m = *v;
                }
            }
            self.finished_max = m;
        }
        self.open_max = f64::NEG_INFINITY;
        self.open_len = 0;
    }

    /// Forget the history.
    pub fn reset(&mut self) {
        self.finished = [f64::NEG_INFINITY; M];
        self.oldest = 0;
        self.finished_max = f64::NEG_INFINITY;
        self.open_max = f64::NEG_INFINITY;
        self.open_len = 0;
    }
}

/// Lets a signal rise at once and fall at most at `fall_rate` per second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FallRateLimiter {
    max_drop: f64,
    last: Option<f64>,
}

impl FallRateLimiter {
    /// `fall_rate` (units/s, > 0) at a step of `period_s`.
    pub fn new(fall_rate: f64, period_s: f64) -> Option<Self> {
        (fall_rate.is_finite() && fall_rate > 0.0 && period_s.is_finite() && period_s > 0.0)
            .then_some(Self { max_drop: fall_rate * period_s, last: None })
    }

    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = match self.last {
            Some(l) if x < l - self.max_drop => l - self.max_drop,
            _ => x,
        };
        self.last = Some(y);
        y
    }

    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Number of MWMF sub-intervals used by the supervisor.
pub const MWMF_SUB_INTERVALS: usize = 10;

/// Parameters of the electronic load sensing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadSenseParams {
    /// P_margin added after the MWMF (Pa).
    pub margin_pa: f64,
    /// Lower clamp of P_sd (Pa): keeps the pilot pressurised.
    pub floor_pa: f64,
    /// Upper clamp of P_sd (Pa): the machine's maximum working pressure.
    pub max_pa: f64,
    /// MWMF window length (s), split into [`MWMF_SUB_INTERVALS`] sub-intervals.
    pub window_s: f64,
    /// Rate limit on decreases of P_MWMF (Pa/s).
    pub fall_rate_pa_s: f64,
}

/// P_sd of one cycle with its intermediate values.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PressureDemand {
    /// max_i P_LSi (Pa).
    pub raw_pa: f64,
    /// After the MWMF and the fall-rate limiter (Pa), no margin.
    pub filtered_pa: f64,
    /// P_sd = clamp(filtered + margin, floor, max) (Pa).
    pub p_sd_pa: f64,
}

/// max P_LSi → MWMF → fall-rate limit → + margin → clamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadSense {
    params: LoadSenseParams,
    mwmf: Mwmf<MWMF_SUB_INTERVALS>,
    fall: FallRateLimiter,
}

/// Invalid load-sense parameters (the field is named).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("load sensing: `{field}` = {value} is invalid")]
pub struct LoadSenseError {
    pub field: &'static str,
    pub value: f64,
}

impl LoadSense {
    pub fn new(params: LoadSenseParams, period_s: f64) -> Result<Self, LoadSenseError> {
        let err = |field, value| LoadSenseError { field, value };
        let sub_len = (params.window_s / period_s / MWMF_SUB_INTERVALS as f64).round();
        if !(1.0..1e7).contains(&sub_len) {
            return Err(err("window_s", params.window_s));
        }
        let mwmf = Mwmf::new(sub_len as usize).ok_or(err("window_s", params.window_s))?;
        let fall = FallRateLimiter::new(params.fall_rate_pa_s, period_s)
            .ok_or(err("fall_rate_pa_s", params.fall_rate_pa_s))?;
        if !(params.floor_pa.is_finite() && params.max_pa.is_finite() && params.floor_pa <= params.max_pa) {
            return Err(err("floor_pa", params.floor_pa));
        }
        if !params.margin_pa.is_finite() {
            return Err(err("margin_pa", params.margin_pa));
        }
        Ok(Self { params, mwmf, fall })
    }

    pub fn params(&self) -> &LoadSenseParams {
        &self.params
    }

    pub fn mwmf(&self) -> &Mwmf<MWMF_SUB_INTERVALS> {
        &self.mwmf
    }

    /// One cycle from the four P_LSi (Pa).
    #[inline]
    pub fn step(&mut self, p_ls: &[f64; 4]) -> PressureDemand {
        let raw = p_ls[0].max(p_ls[1]).max(p_ls[2]).max(p_ls[3]).max(0.0);
        let filtered = self.fall.step(self.mwmf.step(raw));
        let p_sd = (filtered + self.params.margin_pa).clamp(self.params.floor_pa, self.params.max_pa);
        PressureDemand { raw_pa: raw, filtered_pa: filtered, p_sd_pa: p_sd }
    }

    pub fn reset(&mut self) {
        self.mwmf.reset();
        self.fall.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn p_ls_follows_the_desired_direction() {
        assert_eq!(p_ls(0.01, 5e6, 2e6), 5e6);
        assert_eq!(p_ls(-0.01, 5e6, 2e6), 2e6);
        assert_eq!(p_ls(0.0, 5e6, 2e6), 0.0);
    }

    #[test]
    fn sub_interval_bookkeeping() {
        // M = 3 sub-intervals of 4 samples: window between 9 and 12 samples.
        let mut f = Mwmf::<3>::new(4).unwrap();
        assert_eq!(f.window_bounds(), (9, 12));
        // A spike at k = 0 is held while its sub-interval is one of the M − 1 finished ones
        // or the open one: it leaves when the sub-interval [0, 4) is dropped, at k = 12.
        let mut out = Vec::new();
        for k in 0..20 {
            out.push(f.step(if k == 0 { 10.0 } else { 1.0 }));
        }
        assert!(out[..12].iter().all(|&v| v == 10.0), "{out:?}");
        assert!(out[12..].iter().all(|&v| v == 1.0), "{out:?}");
        // A spike late in a sub-interval is held for ≥ (M−1)·L + 1 samples.
        let mut f = Mwmf::<3>::new(4).unwrap();
        let held = (0..30).map(|k| f.step(if k == 3 { 10.0 } else { 0.0 })).filter(|&v| v == 10.0).count();
        assert_eq!(held, 9);
        assert!(Mwmf::<3>::new(0).is_none());
    }

    #[test]
    fn holds_the_crest_of_an_oscillation() {
        // A 3 Hz oscillation of ±1 MPa around 6 MPa through a 0.5 s window (≥ 0.451 s, longer
        // than the 0.333 s period): the output stays at the crest.
        let mut ls = LoadSense::new(
            LoadSenseParams { margin_pa: 0.0, floor_pa: 0.0, max_pa: 12e6, window_s: 0.5, fall_rate_pa_s: 10e6 },
            1e-3,
        )
        .unwrap();
        let mut lo = f64::INFINITY;
        for k in 0..5000 {
            let p = 6e6 + 1e6 * (2.0 * std::f64::consts::PI * 3.0 * k as f64 * 1e-3).sin();
            let d = ls.step(&[0.0, p, 0.0, 0.0]);
            if k > 1000 {
                lo = lo.min(d.filtered_pa);
            }
        }
        assert!(lo > 6.99e6, "filtered dipped to {lo}");
    }

    #[test]
    fn falls_at_the_rate_limit_and_clamps() {
        let params =
            LoadSenseParams { margin_pa: 1e6, floor_pa: 3.5e6, max_pa: 12e6, window_s: 0.1, fall_rate_pa_s: 10e6 };
        let mut ls = LoadSense::new(params, 1e-3).unwrap();
        for _ in 0..10 {
            ls.step(&[0.0, 9e6, 0.0, 0.0]);
        }
        // The demand disappears at k = 10: the MWMF (10 sub-intervals of 10 samples) holds 9 MPa
        // until the first sub-interval leaves the window at k = 100, then the limiter lets it
        // fall at 10 MPa/s (10 kPa per sample).
        let mut d = PressureDemand::default();
        for _ in 10..100 {
            d = ls.step(&[0.0; 4]);
        }
        assert_eq!(d.filtered_pa, 9e6);
        let mut prev = d.filtered_pa;
        for _ in 0..200 {
            d = ls.step(&[0.0; 4]);
            assert!(prev - d.filtered_pa <= 10e3 + 1e-6);
            prev = d.filtered_pa;
        }
        assert!(d.filtered_pa < 9e6 - 1e6);
        // Clamps: no demand → floor; huge demand → max.
        for _ in 0..2000 {
            d = ls.step(&[0.0; 4]);
        }
        assert_eq!((d.raw_pa, d.p_sd_pa), (0.0, 3.5e6));
        assert_eq!(ls.step(&[0.0, 0.0, 20e6, 0.0]).p_sd_pa, 12e6);
    }

    #[test]
    fn rejects_bad_parameters() {
        let ok = LoadSenseParams { margin_pa: 1e6, floor_pa: 3.5e6, max_pa: 12e6, window_s: 0.5, fall_rate_pa_s: 1e7 };
        assert!(LoadSense::new(ok, 1e-3).is_ok());
        let e = LoadSense::new(LoadSenseParams { window_s: 0.0, ..ok }, 1e-3).unwrap_err();
        assert_eq!(e.field, "window_s");
        let e = LoadSense::new(LoadSenseParams { fall_rate_pa_s: -1.0, ..ok }, 1e-3).unwrap_err();
        assert_eq!(e.field, "fall_rate_pa_s");
        let e = LoadSense::new(LoadSenseParams { floor_pa: 13e6, ..ok }, 1e-3).unwrap_err();
        assert_eq!(e.field, "floor_pa");
    }

    /// Brute-force reference of the sub-interval window: sample k belongs to sub-interval
    /// k / L; the output covers the open sub-interval and the M − 1 before it.
    fn brute(xs: &[f64], m: usize, l: usize) -> Vec<f64> {
        (0..xs.len())
            .map(|k| {
                let first_sub = (k / l).saturating_sub(m - 1);
                xs[first_sub * l..=k].iter().copied().fold(f64::NEG_INFINITY, f64::max)
            })
            .collect()
    }

    proptest! {
        #[test]
        fn matches_brute_force(xs in proptest::collection::vec(0.0f64..1.0e7, 1..400), l in 1usize..12) {
            let mut f = Mwmf::<4>::new(l).unwrap();
            let got: Vec<f64> = xs.iter().map(|&x| f.step(x)).collect();
            prop_assert_eq!(got, brute(&xs, 4, l));
        }

        #[test]
        fn window_contains_eq_4_44_minimum_window(xs in proptest::collection::vec(0.0f64..1.0e7, 1..300)) {
            // Output ≥ the max over the last (M−1)·L + 1 samples, ≤ the max over the last M·L.
            let (m, l) = (MWMF_SUB_INTERVALS, 5);
            let mut f = Mwmf::<MWMF_SUB_INTERVALS>::new(l).unwrap();
            for (k, &x) in xs.iter().enumerate() {
                let y = f.step(x);
                let max_over = |n: usize| xs[(k + 1).saturating_sub(n)..=k].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                prop_assert!(y >= max_over((m - 1) * l + 1));
                prop_assert!(y <= max_over(m * l));
            }
        }
    }
}
