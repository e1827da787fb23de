//! The PVES spool stage of one valve section (thesis §4.2.1, Fig. 4.3–4.6): input voltage →
//! commanded spool position (ratiometric, from the machine file's `ValveSection`), the pure
//! delay of Eq. 4.4 (or, with the `spool_delay` effect, the 40 Hz PWM sample-and-hold that
//! causes it plus a residual transport delay), and the second-order position loop
//! X_sp/V_in = ω_n² e^{−τs}/(s² + 2ζω_n s + ω_n²) (Eq. 4.4/6.1) integrated exactly for a
//! command held over the tick. With `pilot_starvation` the bandwidth is scaled by the pilot
//! pressure (Fig. 4.6). The Danfoss fault monitor (signal outside 15–85 % of U_DC for more than
//! 500 ms) latches the section neutral until the enable relay drops; when the PVE supply is
//! off the spool springs to neutral with no delay.

/// Capacity of the delay line in ticks (1 ms each): delays up to 0.25 s.
pub const DELAY_CAPACITY: usize = 256;

/// Exact discretisation of ẍ = ω²(u − x) − 2ζω ẋ over one step `dt` with u held.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SecondOrder {
    omega: f64,
    zeta: f64,
    dt: f64,
    /// [e; v]_{k+1} = Φ [e; v]_k with e = x − u
    phi: [[f64; 2]; 2],
}

impl SecondOrder {
    pub fn new(omega: f64, zeta: f64, dt: f64) -> Self {
        let mut s = Self { omega: f64::NAN, zeta, dt, phi: [[1.0, 0.0], [0.0, 1.0]] };
        s.retune(omega);
        s
    }

    /// Recomputes Φ for a new bandwidth (only if it changed).
    pub fn retune(&mut self, omega: f64) {
        if omega == self.omega {
            return;
        }
        self.omega = omega;
        let (w, z, t) = (omega, self.zeta, self.dt);
        if z < 0.999 {
            let sigma = z * w;
            let wd = w * (1.0 - z * z).sqrt();
            let ex = (-sigma * t).exp();
            let (s, c) = (wd * t).sin_cos();
            self.phi = [[ex * (c + sigma / wd * s), ex * s / wd], [-ex * w * w / wd * s, ex * (c - sigma / wd * s)]];
        } else {
            // (near-)critically damped or overdamped: RK4 on the unit vectors, 20 sub-steps
            let n = 20;
            let h = t / n as f64;
            let f = |e: f64, v: f64| (v, -w * w * e - 2.0 * z * w * v);
            let mut cols = [[1.0, 0.0], [0.0, 1.0]];
            for col in cols.iter_mut() {
                let (mut e, mut v) = (col[0], col[1]);
                for _ in 0..n {
                    let k1 = f(e, v);
                    let k2 = f(e + 0.5 * h * k1.0, v + 0.5 * h * k1.1);
                    let k3 = f(e + 0.5 * h * k2.0, v + 0.5 * h * k2.1);
                    let k4 = f(e + h * k3.0, v + h * k3.1);
                    e += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                    v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                }
                *col = [e, v];
            }
            self.phi = [[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]];
        }
    }

    #[inline]
    pub fn step(&self, x: &mut f64, v: &mut f64, u: f64) {
        let e = *x - u;
        let e1 = self.phi[0][0] * e + self.phi[0][1] * *v;
        let v1 = self.phi[1][0] * e + self.phi[1][1] * *v;
        *x = u + e1;
        *v = v1;
    }
}

/// Parameters of one spool stage (nominal from the machine file, effects from the config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SpoolParams {
    pub omega_n: f64,
    pub zeta: f64,
    /// Pure delay (s) of the delay line.
    pub delay_s: f64,
    /// PWM sample-and-hold frequency (Hz), 0 = none.
    pub pwm_hz: f64,
    /// Fault monitor window (V) and delay (s).
    pub fault_low_v: f64,
    pub fault_high_v: f64,
    pub fault_delay_s: f64,
}

/// State of one spool stage (plain data: part of the plant state snapshot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpoolState {
    /// Spool position (m) and velocity (m/s).
    pub x_m: f64,
    pub v_m_s: f64,
    /// Delay line of commanded spool positions (m), one per tick, `head` = newest.
    pub line: [f64; DELAY_CAPACITY],
    pub head: usize,
    /// Sample-and-hold value (m) and the time until the next PWM sample (s).
    pub held_m: f64,
    pub next_sample_s: f64,
    /// Time the input has been outside the fault window (s), and the latched fault.
    pub out_of_window_s: f64,
    pub faulted: bool,
}

impl SpoolState {
    /// At rest at `x_m`, with every delayed command equal to `x_m`.
    pub fn at_rest(x_m: f64) -> Self {
        Self {
            x_m,
            v_m_s: 0.0,
            line: [x_m; DELAY_CAPACITY],
            head: 0,
            held_m: x_m,
            next_sample_s: 0.0,
            out_of_window_s: 0.0,
            faulted: false,
        }
    }

    /// The command `d` ticks ago with linear interpolation between ticks.
    #[inline]
    fn delayed(&self, ticks: f64) -> f64 {
        let d = ticks.clamp(0.0, (DELAY_CAPACITY - 2) as f64);
        let i = d.floor();
        let frac = d - i;
        let i = i as usize;
        let a = self.line[(self.head + DELAY_CAPACITY - i) % DELAY_CAPACITY];
        let b = self.line[(self.head + DELAY_CAPACITY - i - 1) % DELAY_CAPACITY];
        a + frac * (b - a)
    }
}

/// One tick of a spool stage. `command_m`: spool position commanded by the (valid) input,
/// `volts`: the raw input for the fault monitor (NaN = invalid), `powered`: the PVE supply,
/// `speed`: relative bandwidth (pilot pressure), `dt`: tick length.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn step_spool(
    s: &mut SpoolState,
    p: &SpoolParams,
    filt: &mut SecondOrder,
    command_m: f64,
    volts: f64,
    powered: bool,
    speed: f64,
    dt: f64,
) {
    // Danfoss fault monitor: latched until the supply is cycled.
    if !powered {
        s.faulted = false;
        s.out_of_window_s = 0.0;
    } else if !(volts >= p.fault_low_v && volts <= p.fault_high_v) {
        s.out_of_window_s += dt;
        if s.out_of_window_s > p.fault_delay_s {
            s.faulted = true;
        }
    } else {
        s.out_of_window_s = 0.0;
    }
    let cmd = if powered && !s.faulted && command_m.is_finite() { command_m } else { 0.0 };
    // sample-and-hold at the PWM rate
    let sampled = if p.pwm_hz > 0.0 {
        s.next_sample_s -= dt;
        if s.next_sample_s <= 1e-12 {
            s.held_m = cmd;
            s.next_sample_s += 1.0 / p.pwm_hz;
        }
        s.held_m
    } else {
        cmd
    };
    s.head = (s.head + 1) % DELAY_CAPACITY;
    s.line[s.head] = sampled;
    let target = if powered && !s.faulted {
        // the command reaching the spool: delay measured from the middle of the tick
        s.delayed(p.delay_s / dt - 0.5)
    } else {
        0.0 // relay open or fault: the return spring centres the spool at once
    };
    filt.retune(p.omega_n * speed);
    filt.step(&mut s.x_m, &mut s.v_m_s, target);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> SpoolParams {
        SpoolParams {
            omega_n: 44.1,
            zeta: 0.703,
            delay_s: 0.0125,
            pwm_hz: 0.0,
            fault_low_v: 1.8,
            fault_high_v: 10.2,
            fault_delay_s: 0.5,
        }
    }

    #[test]
    fn exact_discretisation_matches_fine_rk4() {
        for &z in &[0.3, 0.703, 1.0, 1.5] {
            let f = SecondOrder::new(44.1, z, 1e-3);
            let (mut x, mut v) = (0.0, 0.0);
            for _ in 0..50 {
                f.step(&mut x, &mut v, 1.0);
            }
            // fine explicit reference
            let (mut xr, mut vr) = (0.0f64, 0.0f64);
            let h = 1e-6;
            for _ in 0..50_000 {
                let a = 44.1f64.powi(2) * (1.0 - xr) - 2.0 * z * 44.1 * vr;
                vr += h * a;
                xr += h * vr;
            }
            assert!((x - xr).abs() < 1e-4 && (v - vr).abs() < 1e-2, "ζ={z}: {x} vs {xr}");
        }
    }

    /// Gain and phase of the spool loop at a few frequencies match Eq. 4.4 (Fig. 4.5).
    #[test]
    fn frequency_response_matches_eq_4_4() {
        let p = params();
        for &f_hz in &[0.5, 2.0, 5.0, 7.0, 10.0] {
            let mut s = SpoolState::at_rest(0.0);
            let mut filt = SecondOrder::new(p.omega_n, p.zeta, 1e-3);
            let w = 2.0 * std::f64::consts::PI * f_hz;
            let amp = 1e-3;
            let n = (20.0 / f_hz * 1000.0) as usize; // 20 periods
            let (mut c, mut sn) = (0.0, 0.0);
            let mut count = 0.0;
            for k in 0..n {
                let t = k as f64 * 1e-3;
                let u = amp * (w * t).sin();
                step_spool(&mut s, &p, &mut filt, u, 6.0, true, 1.0, 1e-3);
                if k >= n / 2 {
                    // x at the end of tick k, t_end = t + dt; the command was held from t.
                    let te = t + 1e-3;
                    c += s.x_m * (w * te).cos();
                    sn += s.x_m * (w * te).sin();
                    count += 1.0;
                }
            }
            let (re, im) = (2.0 * sn / count / amp, 2.0 * c / count / amp);
            let gain = re.hypot(im);
            let phase = im.atan2(re);
            // model: ω²/(ω² − w² + 2jζωw) · e^{−jwτ} (the tick's hold is inside τ)
            let (wn, z) = (p.omega_n, p.zeta);
            let (dr, di) = (wn * wn - w * w, 2.0 * z * wn * w);
            let g_model = wn * wn / dr.hypot(di);
            let ph_model = -di.atan2(dr) - w * p.delay_s;
            assert!((gain / g_model - 1.0).abs() < 0.03, "{f_hz} Hz gain {gain} vs {g_model}");
            let dph =
                (phase - ph_model + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            assert!(
                dph.abs() < 3f64.to_radians(),
                "{f_hz} Hz phase {} vs {}",
                phase.to_degrees(),
                ph_model.to_degrees()
            );
        }
    }

    #[test]
    fn delay_and_pwm_hold() {
        let p = params();
        let mut s = SpoolState::at_rest(0.0);
        let mut filt = SecondOrder::new(p.omega_n, p.zeta, 1e-3);
        let mut first_move = None;
        for k in 0..40 {
            step_spool(&mut s, &p, &mut filt, 1e-3, 6.0, true, 1.0, 1e-3);
            if first_move.is_none() && s.x_m > 1e-9 {
                first_move = Some(k);
            }
        }
        // command at tick 0, 12.5 ms delay: the spool starts moving in tick 12 or 13
        let k = first_move.unwrap();
        assert!((12..=13).contains(&k), "{k}");
        // PWM 40 Hz: the command is held in 25 ms steps
        let pw = SpoolParams { pwm_hz: 40.0, delay_s: 0.0, ..p };
        let mut s = SpoolState::at_rest(0.0);
        s.next_sample_s = 0.010; // next sample 10 ms after the command
        let mut first = None;
        for k in 0..40 {
            step_spool(&mut s, &pw, &mut filt, 1e-3, 6.0, true, 1.0, 1e-3);
            if first.is_none() && s.x_m > 1e-9 {
                first = Some(k);
            }
        }
        assert!((9..=10).contains(&first.unwrap()), "{first:?}");
    }

    #[test]
    fn unpowered_and_faulted_spool_goes_neutral() {
        let p = params();
        let mut s = SpoolState::at_rest(5e-3);
        let mut filt = SecondOrder::new(p.omega_n, p.zeta, 1e-3);
        for _ in 0..300 {
            step_spool(&mut s, &p, &mut filt, 5e-3, 8.0, false, 1.0, 1e-3);
        }
        assert!(s.x_m.abs() < 1e-6, "{}", s.x_m);
        // out-of-window signal (1.0 V) is followed for 0.5 s, then the section faults
        let mut s = SpoolState::at_rest(0.0);
        let mut at_400ms = 0.0;
        for k in 0..1500 {
            step_spool(&mut s, &p, &mut filt, -7e-3, 1.0, true, 1.0, 1e-3);
            if k == 400 {
                at_400ms = s.x_m;
            }
        }
        assert!(at_400ms < -6e-3, "followed before the fault delay: {at_400ms}");
        assert!(s.faulted && s.x_m.abs() < 1e-5, "latched neutral: {}", s.x_m);
        // back in the window: stays faulted until the supply is cycled
        for _ in 0..100 {
            step_spool(&mut s, &p, &mut filt, 2e-3, 7.0, true, 1.0, 1e-3);
        }
        assert!(s.faulted);
        step_spool(&mut s, &p, &mut filt, 2e-3, 7.0, false, 1.0, 1e-3);
        for _ in 0..300 {
            step_spool(&mut s, &p, &mut filt, 2e-3, 7.0, true, 1.0, 1e-3);
        }
        assert!(!s.faulted && (s.x_m - 2e-3).abs() < 1e-5);
    }
}
