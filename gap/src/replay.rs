//! Open-loop replay with multiple shooting (DESIGN §4 step 1): the log is cut into windows of
//! `window_s`; at the start of each window the simulator is re-initialised from the measured
//! state ([`Plant::reset_to`]: positions, rates, pressures, spools, P_s, temperature) and then
//! driven by the logged commands; the residual sim − measurement is taken at the log's rows.
//! Velocities of both sides are differentiated with the same stencil inside the window, so the
//! comparison is like for like.

use henre_machine::Machine;
use henre_shared_types::{PlantInputs, SensorFrame};
use henre_sim_plant::spool::DELAY_CAPACITY;
use henre_sim_plant::{EffectId, Effects, MeasuredState, NoEnvironment, Plant, PlantConfig};

/// Ticks of logged commands put into the spool delay lines at each reset (≥ the longest
/// delay plus PWM hold `spool_delay` can fit: 50 ms + 100 ms).
pub const HISTORY_TICKS: usize = 160;

use crate::GapError;
use crate::data::{N_CHANNELS, Trace, channel_value, differentiate};

/// One shooting window: reset at row `a`, compare rows `a+1..=b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub a: usize,
    pub b: usize,
}

/// Windows of about `window_s` over rows `[from, to)`, never spanning an excluded row.
pub fn windows(trace: &Trace, window_s: f64, from: usize, to: usize) -> Vec<Window> {
    let mut out = Vec::new();
    let mut a = from;
    let to = to.min(trace.len());
    while a + 2 < to {
        if !trace.ok[a] {
            a += 1;
            continue;
        }
        let t_end = trace.t[a] + window_s;
        let mut b = a;
        while b + 1 < to && trace.t[b + 1] <= t_end + 1e-9 && trace.ok[b + 1] {
            b += 1;
        }
        if b >= a + 2 {
            out.push(Window { a, b });
        }
        a = b.max(a + 1);
    }
    out
}

/// Evenly spaced subset of `w` with at most `max_sim_s` of simulated time.
pub fn subsample(trace: &Trace, w: &[Window], max_sim_s: f64) -> Vec<Window> {
    let total: f64 = w.iter().map(|x| trace.t[x.b] - trace.t[x.a]).sum();
    if total <= max_sim_s || w.is_empty() {
        return w.to_vec();
    }
    let keep = ((w.len() as f64) * max_sim_s / total).ceil().max(1.0) as usize;
    (0..keep).map(|i| w[i * w.len() / keep]).collect()
}

/// Sums of normalised squared residuals.
#[derive(Clone, Debug, PartialEq)]
pub struct Residual {
    /// Σ r² per channel (SI², not normalised) and sample counts.
    pub ss: [f64; N_CHANNELS],
    pub n: [f64; N_CHANNELS],
    /// Per window: normalised energy Σ_c Σ_rows (r_c/s_c)² and the number of terms.
    pub window_energy: Vec<(f64, f64)>,
}

impl Residual {
    pub fn new() -> Self {
        Self { ss: [0.0; N_CHANNELS], n: [0.0; N_CHANNELS], window_energy: Vec::new() }
    }

    /// Mean over the measured channels of MSE_c / scale_c² (the objective).
    pub fn objective(&self, scales: &[f64; N_CHANNELS]) -> f64 {
        let (mut j, mut m) = (0.0, 0.0);
        for c in 0..N_CHANNELS {
            if self.n[c] > 0.0 {
                j += self.ss[c] / self.n[c] / (scales[c] * scales[c]);
                m += 1.0;
            }
        }
        if m > 0.0 { j / m } else { f64::NAN }
    }

    /// Normalised RMS error: √objective.
    pub fn nrmse(&self, scales: &[f64; N_CHANNELS]) -> f64 {
        self.objective(scales).sqrt()
    }

    /// Per-channel normalised RMS error (NaN where not measured).
    pub fn channel_nrmse(&self, scales: &[f64; N_CHANNELS]) -> [f64; N_CHANNELS] {
        std::array::from_fn(|c| if self.n[c] > 0.0 { (self.ss[c] / self.n[c]).sqrt() / scales[c] } else { f64::NAN })
    }
}

impl Default for Residual {
    fn default() -> Self {
        Self::new()
    }
}

/// Default time after a reset that is not compared (s): a spool re-initialised next to the
/// dead-band edge crosses it a few ms earlier or later than the machine's, and the quasi-static
/// port pressures of the reduced model jump with it.
pub const SETTLE_S: f64 = 0.02;

/// Time tolerance of the pressure and flow comparison (s): the residual is the difference to
/// the closest measured value within ± this time, so a dead-band crossing a few ms apart (where
/// the reduced model's port pressures switch sides) does not count as a pressure gap while a
/// persistent offset does.
pub const PRESSURE_TOLERANCE_S: f64 = 0.015;

/// Replays windows of a trace through one plant.
pub struct Replayer {
    plant: Plant,
    /// Command → measurement offset in ticks (positive: the measurement lags the commands).
    pub offset_ticks: i64,
    /// Rows within this time after a reset are not compared (the reset's own transient).
    pub settle_s: f64,
    /// [`PRESSURE_TOLERANCE_S`] unless changed.
    pub pressure_tolerance_s: f64,
    /// Σ over rows and sections of (simulated − measured spool position)² (m²) since the last
    /// reset of this field, where the log measures the spools.
    pub spool_ss: f64,
    /// When set (one entry per trace row), the simulated channel values are written here.
    pub capture: Option<Vec<[f64; N_CHANNELS]>>,
    sim: Vec<SensorFrame>,
    meas: Vec<SensorFrame>,
    times: Vec<f64>,
    ones: Vec<bool>,
}

/// The plant config of the simulator side for an effect set.
pub fn sim_config(base: &PlantConfig, effects: &Effects) -> PlantConfig {
    let mut c = base.clone();
    c.set_effects(effects);
    c
}

impl Replayer {
    pub fn new(base: &PlantConfig, effects: &Effects, machine: &Machine) -> Result<Self, GapError> {
        let plant = Plant::new(&sim_config(base, effects), machine, 0).map_err(|e| GapError::Sim(e.to_string()))?;
        Ok(Self {
            plant,
            offset_ticks: 0,
            settle_s: SETTLE_S,
            pressure_tolerance_s: PRESSURE_TOLERANCE_S,
            capture: None,
            spool_ss: 0.0,
            sim: Vec::new(),
            meas: Vec::new(),
            times: Vec::new(),
            ones: Vec::new(),
        })
    }

    pub fn set_effects(&mut self, effects: &Effects) -> Result<(), GapError> {
        self.plant.set_effects(effects).map_err(|e| GapError::Sim(e.to_string()))
    }

    pub fn effects(&self) -> &Effects {
        self.plant.effects()
    }

    pub fn is_dynamic(&self) -> bool {
        self.plant.is_dynamic()
    }

    /// Row whose inputs apply at tick `n` (first row with tick ≥ n), from `start`.
    #[inline]
    fn row_for_tick(trace: &Trace, n: i64, start: usize) -> usize {
        let mut k = start;
        if n <= trace.tick[0] as i64 {
            return 0;
        }
        while k + 1 < trace.len() && (trace.tick[k] as i64) < n {
            k += 1;
        }
        while k > 0 && trace.tick[k - 1] as i64 >= n {
            k -= 1;
        }
        k
    }

    fn inputs_at(trace: &Trace, row: usize) -> PlantInputs {
        trace.inputs[row]
    }

    /// After a reset the plant's spool delay lines hold the current command only (as in steady
    /// state), while the real valve is still acting on the commands of the last delay interval:
    /// each window would start with a spool that runs ahead of the data for one delay (12.5 ms
    /// nominal, up to ~60 ms with `spool_delay`), which taints every fit of a delay. The lines
    /// are filled from the logged commands of the [`HISTORY_TICKS`] ticks before the window
    /// start (through the PWM sample-and-hold when `spool_delay` is on, sampling at the log-absolute
    /// instants k / f_PWM). The measured spool position and rate stay as reset.
    fn fill_command_history(&mut self, trace: &Trace, a: usize, off: i64) {
        let eff = *self.plant.effects();
        let pwm_hz = if eff.is_on(EffectId::SpoolDelay) {
            eff.param(EffectId::SpoolDelay, "pwm_hz").unwrap_or(0.0)
        } else {
            0.0
        };
        let mut st = self.plant.state();
        let n_end = trace.tick[a] as i64;
        let h = HISTORY_TICKS as i64;
        let valves = &self.plant.machine().valves;
        let mut held = [f64::NAN; 4];
        let mut next = [0.0; 4];
        // the PWM samples at log-absolute instants k / pwm_hz (one phase for the whole log, as
        // on the machine; a plant started at the log's t = 0 samples exactly there), so the
        // emulation starts at the last sample instant before the history
        let dt = henre_sim_plant::TICK_S;
        let n0 = if pwm_hz > 0.0 {
            let k0 = (((n_end - h).max(0) as f64) * dt * pwm_hz).floor();
            ((k0 / (pwm_hz * dt) + 1e-9).floor() as i64 + 1).min(n_end - h + 1)
        } else {
            n_end - h + 1
        };
        let mut row = Self::row_for_tick(trace, n0 - off, a);
        for n in n0..=n_end {
            row = Self::row_for_tick(trace, n - off, row);
            let inp = &trace.inputs[row];
            let fill = n > n_end - h;
            for i in 0..4 {
                let v = inp.spool_voltage[i];
                let cmd = if inp.enable == 1 && v.is_finite() { valves[i].spool_from_voltage(v) } else { 0.0 };
                let x = if pwm_hz > 0.0 {
                    next[i] -= dt;
                    if next[i] <= 1e-12 {
                        held[i] = cmd;
                        next[i] += 1.0 / pwm_hz;
                    }
                    held[i]
                } else {
                    cmd
                };
                if fill {
                    let sp = &mut st.spools[i];
                    sp.head = (sp.head + 1) % DELAY_CAPACITY;
                    sp.line[sp.head] = x;
                }
            }
        }
        if pwm_hz > 0.0 {
            for i in 0..4 {
                st.spools[i].held_m = held[i];
                st.spools[i].next_sample_s = next[i].max(0.0);
            }
        }
        self.plant.set_state(&st);
    }

    /// Replays one window; `sink(row, residual)` gets sim − measurement per channel (NaN where
    /// not measured) for rows `a+1..=b`. Returns false if the reset failed (window skipped).
    pub fn run_window(&mut self, trace: &Trace, w: Window, sink: &mut dyn FnMut(usize, &[f64; N_CHANNELS])) -> bool {
        let off = self.offset_ticks;
        let first_input_row = Self::row_for_tick(trace, trace.tick[w.a] as i64 - off, w.a);
        let m = MeasuredState {
            sensors: trace.sensors[w.a],
            actuator_rates: sanitize(trace.rates[w.a]),
            inputs: Self::inputs_at(trace, first_input_row),
        };
        if self.plant.reset_to(&m).is_err() {
            return false;
        }
        self.fill_command_history(trace, w.a, off);
        self.sim.clear();
        self.meas.clear();
        self.times.clear();
        self.sim.push(trace.sensors[w.a]);
        self.meas.push(trace.sensors[w.a]);
        self.times.push(trace.t[w.a]);
        let mut env = NoEnvironment;
        let mut in_row = first_input_row;
        for k in w.a + 1..=w.b {
            let mut frame = SensorFrame::default();
            for n in trace.tick[k - 1] + 1..=trace.tick[k] {
                in_row = Self::row_for_tick(trace, n as i64 - off, in_row);
                let inp = Self::inputs_at(trace, in_row);
                frame = self.plant.step(&inp, true, &mut env).0;
            }
            self.sim.push(frame);
            self.meas.push(trace.sensors[k]);
            self.times.push(trace.t[k]);
        }
        self.ones.clear();
        self.ones.resize(self.sim.len(), true);
        let rs = differentiate(&self.times, &self.sim, &self.ones);
        let rm = differentiate(&self.times, &self.meas, &self.ones);
        let t_settle = trace.t[w.a] + self.settle_s;
        let last = self.sim.len() - 1;
        let spool_measured = trace.sensors[w.a].valid & henre_shared_types::sensor_bits::SPOOL_POSITION != 0;
        let tol = (self.pressure_tolerance_s * trace.rate_hz).round() as usize;
        for (j, k) in (w.a + 1..=w.b).enumerate() {
            let j = j + 1;
            if let Some(cap) = self.capture.as_mut() {
                if let Some(row) = cap.get_mut(k) {
                    *row = std::array::from_fn(|c| channel_value(&self.sim[j], &rs[j], c));
                }
            }
            if trace.t[k] < t_settle {
                continue;
            }
            if spool_measured {
                for i in 0..4 {
                    let d = self.sim[j].spool_position_m[i] - self.meas[j].spool_position_m[i];
                    if d.is_finite() {
                        self.spool_ss += d * d;
                    }
                }
            }
            let r: [f64; N_CHANNELS] = std::array::from_fn(|c| {
                if !trace.measured[c] {
                    return f64::NAN;
                }
                let sim = channel_value(&self.sim[j], &rs[j], c);
                if c < 8 || c >= 18 {
                    return sim - channel_value(&self.meas[j], &rm[j], c);
                }
                // pressures and flow: the closest measured value within ±tolerance (searched
                // only when the direct difference is not already small)
                let direct = sim - channel_value(&self.meas[j], &rm[j], c);
                if direct.abs() < if c == 17 { 1.0e-5 } else { 0.1e6 } {
                    return direct;
                }
                let mut best = direct;
                for q in j.saturating_sub(tol)..=(j + tol).min(last) {
                    let d = sim - channel_value(&self.meas[q], &rm[q], c);
                    if !(d.abs() >= best.abs()) {
                        best = d;
                    }
                }
                best
            });
            sink(k, &r);
        }
        true
    }

    /// Replays windows and accumulates the residual.
    pub fn residual(&mut self, trace: &Trace, ws: &[Window], scales: &[f64; N_CHANNELS]) -> Residual {
        let mut res = Residual::new();
        for &w in ws {
            let (mut e, mut m) = (0.0, 0.0);
            let ok = self.run_window(trace, w, &mut |_, r| {
                for c in 0..N_CHANNELS {
                    if r[c].is_finite() {
                        res.ss[c] += r[c] * r[c];
                        res.n[c] += 1.0;
                        e += (r[c] / scales[c]).powi(2);
                        m += 1.0;
                    }
                }
            });
            res.window_energy.push(if ok { (e, m) } else { (f64::NAN, 0.0) });
        }
        res
    }
}

fn sanitize(r: [f64; 4]) -> [f64; 4] {
    r.map(|x| if x.is_finite() { x } else { 0.0 })
}

/// Estimates the command → measurement offset (ticks) by replaying a subset of windows with
/// the inputs shifted by −200…+200 ms (10 ms, then 1 ms steps) and keeping the best. Where the
/// log measures the spool positions their residual decides (the spool follows the command
/// through the PVES dynamics only, so unmodelled flow effects do not bias the estimate);
/// otherwise the whole objective. Returns (offset, objective at it, objective at 0).
pub fn estimate_offset(
    rep: &mut Replayer,
    trace: &Trace,
    ws: &[Window],
    scales: &[f64; N_CHANNELS],
) -> (i64, f64, f64) {
    let sub = subsample(trace, ws, 8.0);
    let spool = trace.sensors.first().is_some_and(|f| f.valid & henre_shared_types::sensor_bits::SPOOL_POSITION != 0);
    let eval = |rep: &mut Replayer, o: i64| {
        rep.offset_ticks = o;
        rep.spool_ss = 0.0;
        let j = rep.residual(trace, &sub, scales).objective(scales);
        if spool { rep.spool_ss } else { j }
    };
    let j0 = eval(rep, 0);
    let mut best = (0_i64, j0);
    for o in (-200..=200).step_by(10) {
        let j = eval(rep, o);
        if j < best.1 {
            best = (o, j);
        }
    }
    let c = best.0;
    for o in c - 9..=c + 9 {
        if o % 10 == 0 {
            continue;
        }
        let j = eval(rep, o);
        if j < best.1 {
            best = (o, j);
        }
    }
    rep.offset_ticks = 0;
    (best.0, best.1, j0)
}
