//! Localise and attribute (DESIGN §4 steps 2–3).
//!
//! **Localise**: the baseline residual (simulator as given, multiple shooting) over all data,
//! normalised per channel by the measured standard deviation ([`Trace::scales`]), summed per
//! channel × regime × time bin. The location is stated within the channel kind (position,
//! velocity, pressure, flow) with the largest normalised residual: the channel with the largest
//! share of that kind's residual energy and the regime with the largest share of it. Each
//! channel's noise floor (at rest and in motion) is taken off first; a bootstrap over the time
//! bins gives the named channel's support and names at most one near-tied runner-up
//! ([`Location::alternatives`]).
//!
//! **Attribute**: every candidate effect of the plant's effect library (all but `sensor_noise`,
//! which is a property of the measurement, not of the model) is switched on over the current
//! model and its `fit` parameters ([`henre_sim_plant::ParamSpec::fit`]) are fitted on the
//! training data by a bounded coordinate search (a coarse scan per parameter, then pattern
//! steps halving from 0.2 of the normalised range); the held-out residual ranks them. Greedy
//! forward selection: the best candidate (held-out NRMSE; significant candidates within 2 % of the
//! best are a tie, decided by the training fit) is added while its held-out gain is **significant**:
//! the held-out objective falls by at least `min_gain` (default 5 %) *and* the paired per-window
//! improvement has a t statistic ≥ `min_t` (default 2) over the held-out windows *and* the
//! NRMSE drop is at least `min_share` (default 3 %) of the simulator's original NRMSE. The verdict is
//! `explained` if at least one effect was added and the held-out NRMSE shrank by at least
//! `explained_shrink` (default 25 %: the rest is typically the floor of sensor noise and
//! quantisation, NRMSE ≈ 0.03–0.05 on the synthetic logs); otherwise `unexplained`, with the location. After the first
//! round only the `later_rounds_top` (6) candidates with the best held-out result of round 1,
//! and those whose round-1 fit lowered the training objective by ≥ 1 %, are refitted (speed; an
//! effect that does not even fit the training data alone rarely matters in a pair).

use std::collections::BTreeMap;

use henre_machine::Machine;
use henre_sim_plant::{EffectId, Effects, ParamSpec, PlantConfig};
use rayon::prelude::*;

use crate::GapError;
use crate::data::{CHANNEL_NAMES, ChannelKind, N_CHANNELS, Trace, channel_actuator, channel_kind};
use crate::regime::{N_REGIMES, Regime, channel_regime, classify};
use crate::replay::{Replayer, Residual, Window, estimate_offset, subsample, windows};

/// How the command → measurement offset is handled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OffsetMode {
    /// Estimated; applied when it lies outside what `spool_delay` can explain and what noise
    /// makes of a zero offset ([−10, 50] ms) and lowers the training objective by ≥ 5 %.
    Auto,
    /// Given (s).
    Fixed(f64),
}

/// Settings of a diagnosis.
#[derive(Clone, Debug)]
pub struct DiagnoseOptions {
    /// The simulator: plant config (its effect overrides are replaced by `sim_effects`).
    pub sim: PlantConfig,
    pub sim_effects: Effects,
    /// Shooting window (s).
    pub window_s: f64,
    /// Without a held-out log: the first `train_fraction` of the log trains, the rest is held out.
    pub train_fraction: f64,
    pub candidates: Vec<EffectId>,
    pub max_effects: usize,
    pub min_gain: f64,
    pub min_t: f64,
    /// Least share of the original gap an added effect must take (Δ NRMSE / NRMSE as given).
    pub min_share: f64,
    pub explained_shrink: f64,
    pub offset: OffsetMode,
    /// Simulated seconds of training windows per fit evaluation (reduced / dynamic structure).
    pub train_budget_s: f64,
    pub dynamic_budget_s: f64,
    /// Evaluations per fitted parameter (coarse scan + pattern search).
    pub evals_per_param: usize,
    /// Significant candidates whose held-out NRMSE is within this fraction of the best are a
    /// tie, decided by the training objective.
    pub tie_band: f64,
    /// After the first round only this many candidates (best held-out objective of round 1)
    /// are refitted.
    pub later_rounds_top: usize,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        Self {
            sim: PlantConfig::with_fidelity(henre_sim_plant::Fidelity::Reduced),
            sim_effects: Effects::none(),
            window_s: 0.5,
            train_fraction: 0.6,
            candidates: EffectId::ALL.into_iter().filter(|&e| e != EffectId::SensorNoise).collect(),
            max_effects: 3,
            min_gain: 0.05,
            min_t: 2.0,
            min_share: 0.03,
            explained_shrink: 0.25,
            offset: OffsetMode::Auto,
            train_budget_s: 16.0,
            dynamic_budget_s: 4.0,
            evals_per_param: 12,
            later_rounds_top: 6,
            tie_band: 0.02,
        }
    }
}

impl DiagnoseOptions {
    pub fn validate(&self) -> Result<(), GapError> {
        let bad = |f: &str, v: f64, r: &str| Err(GapError::Input(format!("{f} = {v}: must be {r}")));
        if !(self.window_s >= 0.05 && self.window_s <= 30.0) {
            return bad("window", self.window_s, "in [0.05, 30] s");
        }
        if !(self.train_fraction > 0.1 && self.train_fraction < 0.95) {
            return bad("train fraction", self.train_fraction, "in (0.1, 0.95)");
        }
        if !(self.min_gain >= 0.0 && self.min_gain < 1.0) {
            return bad("min_gain", self.min_gain, "in [0, 1)");
        }
        if !(self.min_t >= 0.0 && self.min_t.is_finite()) {
            return bad("min_t", self.min_t, "≥ 0");
        }
        if let OffsetMode::Fixed(o) = self.offset {
            if !(o.abs() <= 1.0) {
                return bad("time offset", o, "within ±1 s");
            }
        }
        self.sim.validate().map_err(|e| GapError::Input(format!("sim config: {e}")))?;
        Ok(())
    }
}

/// Where the gap lies.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Location {
    pub channel: String,
    pub regime: String,
    pub share: f64,
    /// Kind of the channel and the statement in words.
    pub kind: String,
    pub statement: String,
    /// How often the named channel carries the most residual of its kind over bootstrap
    /// resamples of the 0.5 s time bins ([`LOCATION_BOOTSTRAP`] resamples, fixed seed).
    pub support: f64,
    /// At most one near-tied runner-up channel (same kind, its own largest regime): listed when
    /// it carries the most residual in at least [`LOCATION_TIE_SUPPORT`] of the resamples — the
    /// data cannot tell the two apart. Empty when the named channel is clearly first.
    pub alternatives: Vec<LocationAlternative>,
}

/// A near-tied runner-up of the location (see [`Location::alternatives`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LocationAlternative {
    pub channel: String,
    pub regime: String,
    /// The cell's share of the kind's residual energy.
    pub share: f64,
    /// Fraction of the bootstrap resamples in which this channel carries the most residual.
    pub support: f64,
}

/// Bootstrap resamples of the time bins behind [`Location::support`].
pub const LOCATION_BOOTSTRAP: usize = 400;
/// A runner-up channel that is first in at least this fraction of the resamples is named as an
/// alternative (a near-tie).
pub const LOCATION_TIE_SUPPORT: f64 = 0.10;

/// An effect the selection added.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ChosenEffect {
    pub name: String,
    pub params: BTreeMap<String, f64>,
    /// Its share of the held-out gap: (NRMSE before adding it − after) / NRMSE of the simulator as given.
    pub heldout_shrink: f64,
}

/// One candidate of one selection round.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CandidateRow {
    pub round: usize,
    pub name: String,
    pub params: BTreeMap<String, f64>,
    pub train_nrmse: f64,
    pub heldout_nrmse: f64,
    /// 1 − held-out NRMSE / NRMSE at the start of the round.
    pub heldout_shrink: f64,
    /// Relative drop of the held-out objective and the paired t statistic.
    pub gain: f64,
    pub t_stat: f64,
    pub significant: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Explained,
    Unexplained,
}

/// Everything a diagnosis found (the JSON contract's fields first).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Diagnosis {
    pub location: Location,
    pub effects: Vec<ChosenEffect>,
    pub verdict: Verdict,
    pub heldout_nrmse_before: f64,
    pub heldout_nrmse_after: f64,
    pub details: Details,
}

/// The rest of the report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Details {
    pub sim: String,
    pub window_s: f64,
    pub train: String,
    pub heldout: String,
    pub time_offset_s: f64,
    pub time_offset_estimated_s: Option<f64>,
    pub notes: Vec<String>,
    pub measured_channels: Vec<String>,
    pub criterion: String,
    pub candidates: Vec<CandidateRow>,
    /// Cumulative table: after each added effect, the held-out NRMSE and total shrink.
    pub cumulative: Vec<(String, f64, f64)>,
    pub channel_nrmse_before: Vec<(String, f64)>,
    pub channel_nrmse_after: Vec<(String, f64)>,
    /// Residual energy share of each (channel, regime) within its kind, largest first (top 12).
    pub ranking: Vec<(String, String, f64)>,
    pub kind_nrmse: Vec<(String, f64)>,
    pub train_windows: usize,
    pub heldout_windows: usize,
    pub wall_seconds: f64,
    /// The final effect set as `--effects` text.
    pub effects_spec: String,
}

/// Residual maps for the report's plots.
#[derive(Clone, Debug, Default)]
pub struct Maps {
    /// Normalised residual energy per time bin (rows: channels).
    pub time_bins_s: f64,
    pub time_map: Vec<Vec<f64>>,
    pub duration_s: f64,
}

/// The data a diagnosis works on.
pub struct Data {
    pub train: Trace,
    pub hold: Trace,
    pub train_name: String,
    pub hold_name: String,
}

impl Data {
    /// One log split in time, or two logs.
    pub fn new(
        real: Trace,
        holdout: Option<Trace>,
        train_fraction: f64,
        real_name: &str,
        hold_name: Option<&str>,
    ) -> Self {
        match holdout {
            Some(h) => Self {
                train: real,
                hold: h,
                train_name: real_name.to_string(),
                hold_name: hold_name.unwrap_or("holdout").to_string(),
            },
            None => {
                let cut =
                    real.t.iter().position(|&t| t >= train_fraction * real.duration_s()).unwrap_or(real.len() / 2);
                let (a, b) = (real.slice(0, cut), real.slice(cut, real.len()));
                Self {
                    train: a,
                    hold: b,
                    train_name: format!("{real_name} (first {:.0} %)", 100.0 * train_fraction),
                    hold_name: format!("{real_name} (last {:.0} %)", 100.0 * (1.0 - train_fraction)),
                }
            }
        }
    }
}

/// Normalised parameter mapping u ∈ [0, 1] ↔ value (log-like for ranges over decades).
fn to_value(p: &ParamSpec, u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    let v = if p.min > 0.0 && p.max / p.min > 50.0 {
        p.min * (p.max / p.min).powf(u)
    } else if p.min == 0.0 && p.default > 0.0 && p.max / p.default > 20.0 {
        let k = (p.max / p.default).log10().clamp(1.0, 6.0) + 1.0;
        p.max * (10f64.powf(k * u) - 1.0) / (10f64.powf(k) - 1.0)
    } else {
        p.min + (p.max - p.min) * u
    };
    v.clamp(p.min, p.max)
}

fn to_unit(p: &ParamSpec, v: f64) -> f64 {
    // invert by bisection (monotone mapping)
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let m = 0.5 * (lo + hi);
        if to_value(p, m) < v { lo = m } else { hi = m }
    }
    0.5 * (lo + hi)
}

struct Fit {
    effects: Effects,
    train_j: f64,
}

fn set_fit(e: &mut Effects, id: EffectId, specs: &[&'static ParamSpec], u: &[f64]) {
    for (p, &x) in specs.iter().zip(u) {
        let _ = e.set_param(id, p.name, to_value(p, x));
    }
}

/// Fits candidate `id` over `base` on the training windows.
fn fit_candidate(
    base: &Effects,
    id: EffectId,
    opts: &DiagnoseOptions,
    machine: &Machine,
    train: &Trace,
    train_ws: &[Window],
    scales: &[f64; N_CHANNELS],
    offset: i64,
) -> Result<Fit, GapError> {
    let mut e = *base;
    e.enable(id, true);
    let mut rep = Replayer::new(&opts.sim, &e, machine)?;
    rep.offset_ticks = offset;
    let ws = subsample(train, train_ws, if rep.is_dynamic() { opts.dynamic_budget_s } else { opts.train_budget_s });
    let specs: Vec<&'static ParamSpec> = id.spec().fit_params().collect();
    let mut u: Vec<f64> =
        specs.iter().map(|p| to_unit(p, e.settings(id).params[id.spec().param_index(p.name).unwrap_or(0)])).collect();
    let eval = |u: &[f64], rep: &mut Replayer| -> f64 {
        let mut trial = e;
        set_fit(&mut trial, id, &specs, u);
        if rep.set_effects(&trial).is_err() {
            return f64::INFINITY;
        }
        let j = rep.residual(train, &ws, scales).objective(scales);
        if j.is_finite() { j } else { f64::INFINITY }
    };
    if id == EffectId::SpoolDelay {
        return fit_spool_delay(e, opts, &mut rep, train, &ws, scales);
    }
    let mut best = eval(&u, &mut rep);
    let budget = opts.evals_per_param * specs.len().max(1);
    let mut used = 1;
    // coarse scan per parameter
    for d in 0..specs.len() {
        for g in [0.0, 0.25, 0.5, 0.75, 1.0] {
            let mut t = u.clone();
            t[d] = g;
            let j = eval(&t, &mut rep);
            used += 1;
            if j < best {
                best = j;
                u = t;
            }
        }
    }
    // pattern search
    let mut step = 0.125;
    while used < budget && step > 0.004 {
        let mut improved = false;
        for d in 0..specs.len() {
            for s in [step, -step] {
                if used >= budget {
                    break;
                }
                let mut t = u.clone();
                t[d] = (t[d] + s).clamp(0.0, 1.0);
                if t[d] == u[d] {
                    continue;
                }
                let j = eval(&t, &mut rep);
                used += 1;
                if j < best {
                    best = j;
                    u = t;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    set_fit(&mut e, id, &specs, &u);
    Ok(Fit { effects: e, train_j: best })
}

/// Upper end of the mean spool delay (`delay_s` + half a PWM period) that [`fit_spool_delay`]
/// searches (s): the registry's `delay_s` maximum plus half a 40 Hz period.
pub const SPOOL_DELAY_MAX_MEAN_S: f64 = 0.0625;

/// `spool_delay` parameters for a mean delay `mean_s`: a pure transport delay (the PWM at the
/// registry maximum, its hold ≈ 0.5 ms) while `delay_s` reaches, beyond that the longest
/// `delay_s` plus the PWM period that makes up the rest.
pub fn spool_delay_for_mean(mean_s: f64) -> (f64, f64) {
    let spec = EffectId::SpoolDelay.spec();
    let range = |n: &str| spec.params.iter().find(|p| p.name == n).map_or((0.0, 0.05), |p| (p.min, p.max));
    let (f_min, f_max) = range("pwm_hz");
    let (_, d_max) = range("delay_s");
    let hold_min = 0.5 / f_max;
    if mean_s <= d_max + hold_min {
        (f_max, (mean_s - hold_min).max(0.0))
    } else {
        ((0.5 / (mean_s - d_max)).clamp(f_min, f_max), d_max)
    }
}

/// Fits `spool_delay` by its mean delay only (a 1-D search over [0, [`SPOOL_DELAY_MAX_MEAN_S`]]:
/// a 9-point scan, then halving steps; `2 · evals_per_param` evaluations in all).
///
/// The PWM sample-and-hold's timing against the log (its phase) is not identifiable: a real
/// machine's PWM is not synchronised with its logger, and fitting `pwm_hz` freely makes the
/// training objective rugged — a few hertz move the sample instants by a whole period after
/// 20 s, and the fit lands on a frequency whose instants happen to suit the training events
/// (development case 4242/13: 18.8 Hz + 8.7 ms, held-out NRMSE 0.057 against 0.058 as given;
/// a pure delay of 30 ms gives 0.041, the true 43.6 Hz + 22 ms 0.036). What a transport delay
/// and a hold have in common, and what tells them from a slower spool (`pilot_starvation`:
/// the same lag only at low P_s, and a slower rise rather than a shifted one), is the mean
/// delay; that is what is fitted.
fn fit_spool_delay(
    mut e: Effects,
    opts: &DiagnoseOptions,
    rep: &mut Replayer,
    train: &Trace,
    ws: &[Window],
    scales: &[f64; N_CHANNELS],
) -> Result<Fit, GapError> {
    let id = EffectId::SpoolDelay;
    let set = |e: &mut Effects, mean: f64| {
        let (f, d) = spool_delay_for_mean(mean);
        let _ = e.set_param(id, "pwm_hz", f);
        let _ = e.set_param(id, "delay_s", d);
    };
    let mut eval = |mean: f64| -> f64 {
        let mut trial = e;
        set(&mut trial, mean);
        if rep.set_effects(&trial).is_err() {
            return f64::INFINITY;
        }
        let j = rep.residual(train, ws, scales).objective(scales);
        if j.is_finite() { j } else { f64::INFINITY }
    };
    let budget = 2 * opts.evals_per_param.max(5);
    let (mut best_u, mut best) = (0.0, f64::INFINITY);
    let mut used = 0;
    for i in 0..9 {
        let u = i as f64 / 8.0;
        let j = eval(u * SPOOL_DELAY_MAX_MEAN_S);
        used += 1;
        if j < best {
            best = j;
            best_u = u;
        }
    }
    let mut step = 1.0 / 16.0;
    while used < budget && step > 0.002 {
        let mut improved = false;
        for s in [step, -step] {
            let u = (best_u + s).clamp(0.0, 1.0);
            if u == best_u || used >= budget {
                continue;
            }
            let j = eval(u * SPOOL_DELAY_MAX_MEAN_S);
            used += 1;
            if j < best {
                best = j;
                best_u = u;
                improved = true;
                break;
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    set(&mut e, best_u * SPOOL_DELAY_MAX_MEAN_S);
    Ok(Fit { effects: e, train_j: best })
}

/// Parameters of `id` that a diagnosis fits, with their values in `e`.
pub fn fitted_params(e: &Effects, id: EffectId) -> BTreeMap<String, f64> {
    id.spec().fit_params().map(|p| (p.name.to_string(), e.param(id, p.name).unwrap_or(f64::NAN))).collect()
}

/// Paired comparison of per-window energies: relative gain of the total and t statistic.
///
/// The t statistic is taken over the per-window log ratios ln((E_before + f) / (E_after + f))
/// of the per-term window energies (f: a tenth of the median before-energy, so quiet windows
/// at the noise floor count as "no change"). An effect that acts only at some events (a
/// spool delay at reversals, a dead band at crossings) changes a few windows by a lot and the
/// rest not at all; the raw energy differences are then heavy-tailed and their t statistic
/// stays small even for a large, consistent improvement — the log ratios are not dominated by
/// the few largest windows, while an effect that helps nowhere on held-out data still gives
/// ratios scattered around zero.
fn paired(before: &[(f64, f64)], after: &[(f64, f64)]) -> (f64, f64) {
    let mut pairs = Vec::new();
    let (mut sb, mut sa) = (0.0, 0.0);
    for (b, a) in before.iter().zip(after) {
        if b.0.is_finite() && a.0.is_finite() && b.1 > 0.0 {
            pairs.push((b.0 / b.1, a.0 / b.1));
            sb += b.0;
            sa += a.0;
        }
    }
    let n = pairs.len() as f64;
    if n < 2.0 || sb <= 0.0 {
        return (0.0, 0.0);
    }
    let mut eb: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    eb.sort_by(f64::total_cmp);
    let f = (0.1 * eb[eb.len() / 2]).max(1e-300);
    let d: Vec<f64> = pairs.iter().map(|&(b, a)| ((b + f) / (a + f)).ln()).collect();
    let mean = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let t = if var > 0.0 {
        mean / (var / n).sqrt()
    } else if mean > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    (1.0 - sa / sb, t)
}

/// Sample counts per class (at rest, moving) × channel × time bin.
type ClassBins = [Vec<Vec<f64>>; 2];

/// Localises a residual over traces (baseline model).
pub fn localise(
    parts: &[(&Trace, Vec<Window>)],
    rep: &mut Replayer,
    machine: &Machine,
    scales: &[f64; N_CHANNELS],
    bin_s: f64,
) -> (Location, Vec<(String, String, f64)>, Vec<(String, f64)>, Maps) {
    let mut cell = [[0.0; N_REGIMES]; N_CHANNELS];
    let mut cell_n = [[0.0; N_REGIMES]; N_CHANNELS];
    let mut count = [0.0; N_CHANNELS];
    // mean normalised energy of each well-filled time bin, per channel and per class of its
    // samples (0: at rest, 1: moving) — for the noise floors
    let mut bin_means: Vec<[Vec<f64>; 2]> = vec![[Vec::new(), Vec::new()]; N_CHANNELS];
    let mut maps = Maps { time_bins_s: bin_s, ..Maps::default() };
    // per part: each channel's energy and sample count per time bin (for the bootstrap)
    let mut part_bins: Vec<(Vec<Vec<f64>>, ClassBins)> = Vec::new();
    let mut t_base = 0.0;
    for (trace, ws) in parts {
        let regimes = classify(trace, machine);
        let nb = (trace.duration_s() / bin_s).ceil() as usize + 1;
        let mut tm = vec![vec![0.0; nb]; N_CHANNELS];
        let mut tn = vec![vec![0.0; nb]; N_CHANNELS];
        let mut tmc = [vec![vec![0.0; nb]; N_CHANNELS], vec![vec![0.0; nb]; N_CHANNELS]];
        let mut tnc = [vec![vec![0.0; nb]; N_CHANNELS], vec![vec![0.0; nb]; N_CHANNELS]];
        for &w in ws {
            rep.run_window(trace, w, &mut |k, r| {
                let bin = ((trace.t[k] / bin_s) as usize).min(nb - 1);
                for c in 0..N_CHANNELS {
                    if r[c].is_finite() {
                        let e = (r[c] / scales[c]).powi(2);
                        let g = channel_regime(&regimes[k], channel_actuator(c));
                        cell[c][g as usize] += e;
                        cell_n[c][g as usize] += 1.0;
                        count[c] += 1.0;
                        tm[c][bin] += e;
                        tn[c][bin] += 1.0;
                        let m = motion_class(g);
                        tmc[m][c][bin] += e;
                        tnc[m][c][bin] += 1.0;
                    }
                }
            });
        }
        for c in 0..N_CHANNELS {
            if maps.time_map.len() < N_CHANNELS {
                maps.time_map.push(Vec::new());
            }
            let full = tn[c].iter().copied().fold(0.0, f64::max);
            for b in 0..nb {
                maps.time_map[c].push(if tn[c][b] > 0.0 { (tm[c][b] / tn[c][b]).sqrt() } else { 0.0 });
                for m in 0..2 {
                    if tnc[m][c][b] >= 0.3 * full && tnc[m][c][b] > 0.0 {
                        bin_means[c][m].push(tmc[m][c][b] / tnc[m][c][b]);
                    }
                }
            }
        }
        t_base += nb as f64 * bin_s;
        part_bins.push((tm, tnc));
    }
    maps.duration_s = t_base;
    // Energy above each channel's noise floor: the floor is the mean energy of the channel's
    // quietest time bins (10th percentile of the bin means) — sensor noise is stationary, the
    // model's gap is not. Without the floor a noisy sensor (the 12-bit swing encoder) or a
    // channel with a larger noise/scale ratio takes the location from the channel where the
    // model is actually wrong. Two floors per channel, at rest and moving (a bin's samples of
    // either class, when they fill ≥ 30 % of it): ADC quantisation of a position differentiated
    // into a rate is noise only while the position changes, so the floor of the quiet (resting)
    // bins understates it in motion; a class with < 5 such bins takes the other's floor.
    let mut floors = [[0.0; 2]; N_CHANNELS];
    for c in 0..N_CHANNELS {
        let mut f = [None, None];
        for m in 0..2 {
            let v = &mut bin_means[c][m];
            if v.len() >= 5 {
                v.sort_by(f64::total_cmp);
                f[m] = Some(v[v.len() / 10]);
            }
        }
        floors[c] = match f {
            [Some(a), Some(b)] => [a, b],
            [Some(a), None] | [None, Some(a)] => [a, a],
            [None, None] => [0.0, 0.0],
        };
        for g in Regime::ALL {
            let i = g as usize;
            cell[c][i] = (cell[c][i] - floors[c][motion_class(g)] * cell_n[c][i]).max(0.0);
        }
    }
    // kind with the largest mean normalised energy
    let kinds =
        [ChannelKind::Position, ChannelKind::Velocity, ChannelKind::Pressure, ChannelKind::Flow, ChannelKind::Spool];
    let mut kind_nrmse = Vec::new();
    let mut best_kind = (ChannelKind::Velocity, -1.0);
    for k in kinds {
        let (mut e, mut m) = (0.0, 0.0);
        for c in 0..N_CHANNELS {
            if channel_kind(c) == k && count[c] > 0.0 {
                e += cell[c].iter().sum::<f64>() / count[c];
                m += 1.0;
            }
        }
        if m > 0.0 {
            let v = (e / m).sqrt();
            kind_nrmse.push((k.name().to_string(), v));
            if v > best_kind.1 {
                best_kind = (k, v);
            }
        }
    }
    let kind = best_kind.0;
    let kind_total: f64 =
        (0..N_CHANNELS).filter(|&c| channel_kind(c) == kind).map(|c| cell[c].iter().sum::<f64>()).sum();
    let mut ranking = Vec::new();
    for c in 0..N_CHANNELS {
        for g in Regime::ALL {
            let e = cell[c][g as usize];
            if e > 0.0 {
                let total: f64 = (0..N_CHANNELS)
                    .filter(|&d| channel_kind(d) == channel_kind(c))
                    .map(|d| cell[d].iter().sum::<f64>())
                    .sum();
                ranking.push((c, g, e / total.max(1e-300)));
            }
        }
    }
    ranking.sort_by(|a, b| b.2.total_cmp(&a.2));
    let (mut ch, mut rg, mut share) = (0, Regime::Rest, 0.0);
    let mut ch_e = -1.0;
    for c in 0..N_CHANNELS {
        if channel_kind(c) == kind {
            let e = cell[c].iter().sum::<f64>();
            if e > ch_e {
                ch_e = e;
                ch = c;
            }
        }
    }
    for g in Regime::ALL {
        let s = cell[ch][g as usize] / kind_total.max(1e-300);
        if s > share {
            share = s;
            rg = g;
        }
    }
    let ch_share = ch_e / kind_total.max(1e-300);
    // How stable is the top channel? Bootstrap over the time bins (energy above the floor).
    let kind_channels: Vec<usize> = (0..N_CHANNELS).filter(|&c| channel_kind(c) == kind && count[c] > 0.0).collect();
    let mut bins: Vec<Vec<f64>> = Vec::new();
    for (tm, tnc) in &part_bins {
        for b in 0..tm.first().map_or(0, Vec::len) {
            if kind_channels.iter().any(|&c| tnc[0][c][b] + tnc[1][c][b] > 0.0) {
                bins.push(
                    kind_channels
                        .iter()
                        .map(|&c| tm[c][b] - floors[c][0] * tnc[0][c][b] - floors[c][1] * tnc[1][c][b])
                        .collect(),
                );
            }
        }
    }
    let wins = bootstrap_wins(&bins, kind_channels.len(), LOCATION_BOOTSTRAP);
    let support_of = |c: usize| -> f64 {
        kind_channels.iter().position(|&d| d == c).map_or(0.0, |i| wins[i] as f64 / LOCATION_BOOTSTRAP as f64)
    };
    let support = support_of(ch);
    let mut alternatives = Vec::new();
    if let Some(&alt) = kind_channels
        .iter()
        .filter(|&&c| c != ch)
        .max_by(|&&a, &&b| {
            support_of(a).total_cmp(&support_of(b)).then(cell[a].iter().sum::<f64>().total_cmp(&cell[b].iter().sum()))
        })
        .filter(|&&a| support_of(a) >= LOCATION_TIE_SUPPORT)
    {
        let (mut ag, mut ashare) = (Regime::Rest, 0.0);
        for g in Regime::ALL {
            let s = cell[alt][g as usize] / kind_total.max(1e-300);
            if s > ashare {
                ashare = s;
                ag = g;
            }
        }
        alternatives.push(LocationAlternative {
            channel: CHANNEL_NAMES[alt].to_string(),
            regime: ag.name().to_string(),
            share: ashare,
            support: support_of(alt),
        });
    }
    let mut statement = format!(
        "{:.0} % of the {} residual is on {} {} ({:.0} % is on {} in all regimes)",
        100.0 * share,
        kind.name(),
        CHANNEL_NAMES[ch].replace('_', " "),
        rg.words(),
        100.0 * ch_share,
        CHANNEL_NAMES[ch].replace('_', " "),
    );
    if let Some(a) = alternatives.first() {
        statement.push_str(&format!(
            "; near-tie with {} {} ({:.0} %): first in {:.0} % of the bootstrap resamples against {:.0} %",
            a.channel.replace('_', " "),
            Regime::ALL.iter().find(|g| g.name() == a.regime).map_or(a.regime.as_str(), |g| g.words()),
            100.0 * a.share,
            100.0 * a.support,
            100.0 * support,
        ));
    }
    let loc = Location {
        channel: CHANNEL_NAMES[ch].to_string(),
        regime: rg.name().to_string(),
        share,
        kind: kind.name().to_string(),
        statement,
        support,
        alternatives,
    };
    let ranking = ranking
        .into_iter()
        .filter(|r| channel_kind(r.0) == kind)
        .take(12)
        .map(|(c, g, s)| (CHANNEL_NAMES[c].to_string(), g.name().to_string(), s))
        .collect();
    (loc, ranking, kind_nrmse, maps)
}

/// Noise-floor class of a regime: 0 at rest, 1 moving.
fn motion_class(g: Regime) -> usize {
    usize::from(g != Regime::Rest)
}

/// Resamples the time bins (rows: bins, columns: channels) `n` times with replacement (fixed
/// seed: same data ⇒ same result) and counts how often each channel has the largest total.
fn bootstrap_wins(bins: &[Vec<f64>], channels: usize, n: usize) -> Vec<usize> {
    use rand::{RngExt, SeedableRng};
    let mut wins = vec![0usize; channels];
    if bins.is_empty() || channels == 0 {
        return wins;
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0x0010_ca7e);
    let mut tot = vec![0.0; channels];
    for _ in 0..n {
        tot.iter_mut().for_each(|t| *t = 0.0);
        for _ in 0..bins.len() {
            let b = &bins[rng.random_range(0..bins.len())];
            for (t, e) in tot.iter_mut().zip(b) {
                *t += e;
            }
        }
        let best = (0..channels).max_by(|&a, &b| tot[a].total_cmp(&tot[b])).unwrap_or(0);
        wins[best] += 1;
    }
    wins
}

/// Runs the whole diagnosis.
pub fn diagnose(data: &Data, machine: &Machine, opts: &DiagnoseOptions) -> Result<(Diagnosis, Maps), GapError> {
    opts.validate()?;
    let start = std::time::Instant::now();
    let scales = data.train.scales();
    let train_ws = windows(&data.train, opts.window_s, 0, data.train.len());
    let hold_ws = windows(&data.hold, opts.window_s, 0, data.hold.len());
    if train_ws.len() < 2 || hold_ws.len() < 2 {
        return Err(GapError::Input(format!(
            "too little usable data: {} training and {} held-out windows of {} s (need ≥ 2 each)",
            train_ws.len(),
            hold_ws.len(),
            opts.window_s
        )));
    }
    let mut notes = data.train.notes.clone();
    for n in &data.hold.notes {
        if !notes.contains(n) {
            notes.push(format!("held-out: {n}"));
        }
    }
    let mut base = Replayer::new(&opts.sim, &opts.sim_effects, machine)?;
    // time offset
    let (offset, estimated) = match opts.offset {
        OffsetMode::Fixed(s) => ((s / henre_sim_plant::TICK_S).round() as i64, None),
        OffsetMode::Auto => {
            let (o, j_best, j0) = estimate_offset(&mut base, &data.train, &train_ws, &scales);
            let s = o as f64 * henre_sim_plant::TICK_S;
            let apply = !(-10..=50).contains(&o) && j_best < 0.95 * j0;
            if apply {
                notes.push(format!("command → measurement offset estimated at {:.0} ms and applied", 1e3 * s));
            } else if o != 0 {
                notes.push(format!(
                    "the best command → measurement shift is {:.0} ms, within [−10, 50] ms (noise, or what spool_delay explains): not applied, left to the attribution",
                    1e3 * s
                ));
            }
            (if apply { o } else { 0 }, Some(s))
        }
    };
    base.offset_ticks = offset;
    // localise on all data with the simulator as given
    let parts = [(&data.train, train_ws.clone()), (&data.hold, hold_ws.clone())];
    let (location, ranking, kind_nrmse, maps) = localise(&parts, &mut base, machine, &scales, 0.5);
    let hold0 = base.residual(&data.hold, &hold_ws, &scales);
    let nrmse0 = hold0.nrmse(&scales);
    let train0 = base.residual(&data.train, &subsample(&data.train, &train_ws, opts.train_budget_s), &scales);
    let train0_j = train0.objective(&scales);
    // greedy forward selection
    let mut current = opts.sim_effects;
    let mut cur_hold = hold0.clone();
    let mut chosen: Vec<ChosenEffect> = Vec::new();
    let mut rows = Vec::new();
    let mut cumulative = vec![("simulator as given".to_string(), nrmse0, 0.0)];
    let mut remaining: Vec<EffectId> = opts.candidates.iter().copied().filter(|&id| !current.is_on(id)).collect();
    for round in 1..=opts.max_effects {
        if remaining.is_empty() {
            break;
        }
        let cur_nrmse = cur_hold.nrmse(&scales);
        let results: Vec<Result<(EffectId, Fit, Residual), GapError>> = remaining
            .par_iter()
            .map(|&id| {
                let fit = fit_candidate(&current, id, opts, machine, &data.train, &train_ws, &scales, offset)?;
                let mut rep = Replayer::new(&opts.sim, &fit.effects, machine)?;
                rep.offset_ticks = offset;
                let hold = rep.residual(&data.hold, &hold_ws, &scales);
                Ok((id, fit, hold))
            })
            .collect();
        let mut sig: Vec<(EffectId, Effects, Residual, f64, f64)> = Vec::new();
        for r in results {
            let (id, fit, hold) = r?;
            let hn = hold.nrmse(&scales);
            let (gain, t) = paired(&cur_hold.window_energy, &hold.window_energy);
            let share = (cur_nrmse - hn) / nrmse0;
            let significant = gain >= opts.min_gain && t >= opts.min_t && share >= opts.min_share;
            rows.push(CandidateRow {
                round,
                name: id.name().to_string(),
                params: fitted_params(&fit.effects, id),
                train_nrmse: fit.train_j.sqrt(),
                heldout_nrmse: hn,
                heldout_shrink: 1.0 - hn / cur_nrmse,
                gain,
                t_stat: t,
                significant,
            });
            if significant {
                sig.push((id, fit.effects, hold, hn, fit.train_j));
            }
        }
        // best held-out NRMSE; a tie within `tie_band` of it goes to the better training fit
        let best_h = sig.iter().map(|c| c.3).fold(f64::INFINITY, f64::min);
        let best = sig.into_iter().filter(|c| c.3 <= best_h * (1.0 + opts.tie_band)).min_by(|a, b| a.4.total_cmp(&b.4));
        if round == 1 {
            let mut r1: Vec<(EffectId, f64)> = rows
                .iter()
                .filter(|r| r.round == 1)
                .filter_map(|r| EffectId::from_name(&r.name).map(|id| (id, r.heldout_nrmse)))
                .collect();
            r1.sort_by(|a, b| a.1.total_cmp(&b.1));
            let top: Vec<EffectId> = r1.iter().take(opts.later_rounds_top).map(|r| r.0).collect();
            // … and every candidate whose fit lowered the training objective by ≥ 1 %: an
            // effect masked by a stronger one (a spool delay under a flow-gain error) can make
            // the held-out data worse alone and still be the missing second effect.
            let improved: Vec<EffectId> = rows
                .iter()
                .filter(|r| r.round == 1 && r.train_nrmse.powi(2) < 0.99 * train0_j)
                .filter_map(|r| EffectId::from_name(&r.name))
                .collect();
            remaining.retain(|id| top.contains(id) || improved.contains(id));
        }
        let Some((id, eff, hold, hn, _)) = best else { break };
        chosen.push(ChosenEffect {
            name: id.name().to_string(),
            params: fitted_params(&eff, id),
            heldout_shrink: (cur_nrmse - hn) / nrmse0,
        });
        cumulative.push((format!("+ {}", id.name()), hn, 1.0 - hn / nrmse0));
        current = eff;
        cur_hold = hold;
        remaining.retain(|&r| r != id);
    }
    let after = cur_hold.nrmse(&scales);
    let shrink = 1.0 - after / nrmse0;
    let verdict =
        if !chosen.is_empty() && shrink >= opts.explained_shrink { Verdict::Explained } else { Verdict::Unexplained };
    let measured: Vec<String> =
        (0..N_CHANNELS).filter(|&c| data.train.measured[c]).map(|c| CHANNEL_NAMES[c].to_string()).collect();
    let cn = |r: &Residual| -> Vec<(String, f64)> {
        let v = r.channel_nrmse(&scales);
        (0..N_CHANNELS).filter(|&c| v[c].is_finite()).map(|c| (CHANNEL_NAMES[c].to_string(), v[c])).collect()
    };
    let details = Details {
        sim: format!("{} + [{}]", opts.sim.fidelity.name(), opts.sim_effects.to_spec()),
        window_s: opts.window_s,
        train: data.train_name.clone(),
        heldout: data.hold_name.clone(),
        time_offset_s: offset as f64 * henre_sim_plant::TICK_S,
        time_offset_estimated_s: estimated,
        notes,
        measured_channels: measured,
        criterion: format!(
            "add the best candidate while its held-out objective falls by ≥ {:.0} %, the paired per-window t ≥ {} \
             and it takes ≥ {:.0} % of the original held-out NRMSE; explained if ≥ 1 effect added and the held-out \
             NRMSE shrank by ≥ {:.0} %",
            100.0 * opts.min_gain,
            opts.min_t,
            100.0 * opts.min_share,
            100.0 * opts.explained_shrink
        ),
        candidates: rows,
        cumulative,
        channel_nrmse_before: cn(&hold0),
        channel_nrmse_after: cn(&cur_hold),
        ranking,
        kind_nrmse,
        train_windows: train_ws.len(),
        heldout_windows: hold_ws.len(),
        wall_seconds: start.elapsed().as_secs_f64(),
        effects_spec: current.to_spec(),
    };
    Ok((
        Diagnosis {
            location,
            effects: chosen,
            verdict,
            heldout_nrmse_before: nrmse0,
            heldout_nrmse_after: after,
            details,
        },
        maps,
    ))
}

/// The final effect set of a diagnosis (the simulator's plus the chosen ones).
pub fn final_effects(opts: &DiagnoseOptions, d: &Diagnosis) -> Effects {
    let mut e = Effects::none();
    match e.apply_spec(&d.details.effects_spec) {
        Ok(()) => e,
        Err(_) => opts.sim_effects,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Time bins × channels with per-bin energies; `spread` is each bin's random scatter.
    fn bins(means: &[f64], spread: f64, n: usize, seed: u64) -> Vec<Vec<f64>> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        (0..n).map(|_| means.iter().map(|m| m + spread * rng.random_range(-1.0..1.0)).collect()).collect()
    }

    #[test]
    fn a_clearly_first_channel_has_full_support() {
        let w = bootstrap_wins(&bins(&[1.0, 2.0, 0.5], 0.3, 70, 1), 3, LOCATION_BOOTSTRAP);
        assert_eq!(w.iter().sum::<usize>(), LOCATION_BOOTSTRAP);
        assert_eq!(w[1], LOCATION_BOOTSTRAP, "{w:?}");
    }

    #[test]
    fn two_channels_the_data_cannot_separate_share_the_support() {
        // equal means, bins dominated by scatter: both are first often, so both get named
        let w = bootstrap_wins(&bins(&[1.0, 1.0, 0.1], 1.0, 70, 2), 3, LOCATION_BOOTSTRAP);
        let tie = (LOCATION_TIE_SUPPORT * LOCATION_BOOTSTRAP as f64) as usize;
        assert!(w[0] >= tie && w[1] >= tie, "{w:?}");
        assert_eq!(w[2], 0, "{w:?}");
        // same data ⇒ same result
        assert_eq!(w, bootstrap_wins(&bins(&[1.0, 1.0, 0.1], 1.0, 70, 2), 3, LOCATION_BOOTSTRAP));
    }

    #[test]
    fn an_event_in_one_bin_is_not_a_stable_location() {
        // channel 1 wins on the total only through one large bin; resampling often drops it
        let mut b = bins(&[1.0, 0.9, 0.0], 0.05, 40, 3);
        b[7][1] += 6.0;
        let w = bootstrap_wins(&b, 3, LOCATION_BOOTSTRAP);
        let tie = (LOCATION_TIE_SUPPORT * LOCATION_BOOTSTRAP as f64) as usize;
        assert!(w[1] > w[0] && w[0] >= tie, "{w:?}");
    }
}
