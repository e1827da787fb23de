//! Blind evaluation (DESIGN §4 step 4): `cases` random cases — single effects, pairs and null
//! cases (sensor noise only) — drawn from [`crate::synth::EVAL_POOL`] with a seed; each is
//! synthesised closed loop (training `excite-a`, held out `excite-b`), diagnosed without its
//! truth, and scored:
//!
//! - single: the first effect chosen is the true one;
//! - pair: both true effects are among the chosen ones;
//! - null: the verdict is `unexplained` or no effect was chosen;
//! - location: the diagnosed (channel, regime) equals the one found on a noise-free run of the
//!   same case (the truth location: same seed, sensor noise off), or its cell carries at least
//!   half the top cell's share there;
//! - held-out shrink: 1 − NRMSE after / before (non-null cases).
//!
//! Case k uses the seed stream `seed·1000 + k`; kinds cycle single, single, pair, null.

use std::collections::BTreeMap;
use std::path::Path;

use henre_machine::Machine;
use henre_sim_plant::{EffectId, Effects};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::GapError;
use crate::data::load;
use crate::diagnose::{Data, DiagnoseOptions, Verdict, diagnose};
use crate::synth::{EVAL_POOL, draw_effect, synth};

/// Kind of a case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CaseKind {
    Single,
    Pair,
    Null,
}

/// One scored case.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CaseResult {
    pub index: usize,
    pub seed: u64,
    pub kind: CaseKind,
    pub truth: Vec<String>,
    pub truth_spec: String,
    pub found: Vec<String>,
    pub verdict: Verdict,
    pub effect_correct: bool,
    pub location: (String, String),
    pub truth_location: (String, String),
    pub location_correct: bool,
    pub heldout_shrink: f64,
    pub wall_seconds: f64,
}

/// The evaluation's result (JSON contract: `cases`, `single_effect_accuracy`, `pair_accuracy`,
/// `location_accuracy`, `median_heldout_shrink`, `null_correct_rate`, `wall_seconds`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Evaluation {
    pub cases: usize,
    pub single_effect_accuracy: f64,
    pub pair_accuracy: f64,
    pub location_accuracy: f64,
    pub median_heldout_shrink: f64,
    pub null_correct_rate: f64,
    pub wall_seconds: f64,
    pub seed: u64,
    pub single_cases: usize,
    pub pair_cases: usize,
    pub null_cases: usize,
    /// truth effect → chosen first effect ("none" if nothing) → count (single cases; null cases
    /// under truth "none").
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
    pub pool: Vec<String>,
    pub results: Vec<CaseResult>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Draws case `k`: its kind and effect set.
pub fn draw_case(seed: u64, k: usize) -> (CaseKind, Effects, u64) {
    let case_seed = seed.wrapping_mul(1000).wrapping_add(k as u64);
    let mut rng = Pcg64Mcg::seed_from_u64(case_seed ^ 0x5eed_ca5e);
    let kind = match k % 4 {
        0 | 1 => CaseKind::Single,
        2 => CaseKind::Pair,
        _ => CaseKind::Null,
    };
    let mut e = Effects::none();
    let n = match kind {
        CaseKind::Single => 1,
        CaseKind::Pair => 2,
        CaseKind::Null => 0,
    };
    let mut picked: Vec<EffectId> = Vec::new();
    while picked.len() < n {
        let id = EVAL_POOL[rng.random_range(0..EVAL_POOL.len())];
        if !picked.contains(&id) {
            picked.push(id);
        }
    }
    for id in picked {
        draw_effect(&mut e, id, &mut rng);
    }
    (kind, e, case_seed)
}

/// Runs one case in `dir` (scratch).
pub fn run_case(
    k: usize,
    seed: u64,
    machine: &Machine,
    opts: &DiagnoseOptions,
    dir: &Path,
) -> Result<CaseResult, GapError> {
    let start = std::time::Instant::now();
    let (kind, effects, case_seed) = draw_case(seed, k);
    let cdir = dir.join(format!("case-{k:03}"));
    let out = synth(&effects, true, machine, case_seed, ("excite-a", "excite-b"), &cdir)?;
    let clean_dir = cdir.join("clean");
    let clean = synth(&effects, false, machine, case_seed, ("excite-a", "excite-b"), &clean_dir)?;
    let real = load(&out.real, machine)?;
    let hold = load(&out.holdout, machine)?;
    let data = Data::new(real, Some(hold), 0.6, "real.csv", Some("holdout.csv"));
    let (d, _) = diagnose(&data, machine, opts)?;
    // truth location on the noise-free run (localisation only: no candidates)
    let truth_loc = {
        let real = load(&clean.real, machine)?;
        let hold = load(&clean.holdout, machine)?;
        let data = Data::new(real, Some(hold), 0.6, "clean", Some("clean"));
        let o = DiagnoseOptions { candidates: Vec::new(), offset: crate::OffsetMode::Fixed(0.0), ..opts.clone() };
        diagnose(&data, machine, &o)?.0
    };
    let truth: Vec<String> = effects.enabled().map(|id| id.name().to_string()).collect();
    let found: Vec<String> = d.effects.iter().map(|e| e.name.clone()).collect();
    let effect_correct = match kind {
        CaseKind::Single => found.first() == truth.first() && d.verdict == Verdict::Explained,
        CaseKind::Pair => truth.iter().all(|t| found.contains(t)),
        CaseKind::Null => d.verdict == Verdict::Unexplained || found.is_empty(),
    };
    let loc = (d.location.channel.clone(), d.location.regime.clone());
    let tl = (truth_loc.location.channel.clone(), truth_loc.location.regime.clone());
    let location_correct = loc == tl
        || (loc.0 == tl.0 && {
            let top = truth_loc.details.ranking.first().map_or(0.0, |r| r.2);
            truth_loc.details.ranking.iter().any(|r| r.0 == loc.0 && r.1 == loc.1 && r.2 >= 0.5 * top)
        });
    let _ = std::fs::remove_dir_all(&cdir);
    Ok(CaseResult {
        index: k,
        seed: case_seed,
        kind,
        truth,
        truth_spec: effects.to_spec(),
        found,
        verdict: d.verdict,
        effect_correct,
        location: loc,
        truth_location: tl,
        location_correct,
        heldout_shrink: 1.0 - d.heldout_nrmse_after / d.heldout_nrmse_before,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Evaluates `cases` cases; `progress` is called after each.
pub fn evaluate(
    cases: usize,
    seed: u64,
    machine: &Machine,
    opts: &DiagnoseOptions,
    scratch: &Path,
    progress: &mut dyn FnMut(&CaseResult),
) -> Result<Evaluation, GapError> {
    evaluate_range(0, cases, seed, machine, opts, scratch, progress)
}

/// Cases `first..first + cases` (to re-run a single case).
pub fn evaluate_range(
    first: usize,
    cases: usize,
    seed: u64,
    machine: &Machine,
    opts: &DiagnoseOptions,
    scratch: &Path,
    progress: &mut dyn FnMut(&CaseResult),
) -> Result<Evaluation, GapError> {
    let start = std::time::Instant::now();
    let mut results = Vec::with_capacity(cases);
    for k in first..first + cases {
        let r = run_case(k, seed, machine, opts, scratch)?;
        progress(&r);
        results.push(r);
    }
    let rate = |kind: CaseKind| -> (f64, usize) {
        let v: Vec<&CaseResult> = results.iter().filter(|r| r.kind == kind).collect();
        let n = v.len();
        (if n > 0 { v.iter().filter(|r| r.effect_correct).count() as f64 / n as f64 } else { f64::NAN }, n)
    };
    let (single, ns) = rate(CaseKind::Single);
    let (pair, np) = rate(CaseKind::Pair);
    let (null, nn) = rate(CaseKind::Null);
    let located: Vec<&CaseResult> = results.iter().filter(|r| r.kind != CaseKind::Null).collect();
    let location_accuracy = if located.is_empty() {
        f64::NAN
    } else {
        located.iter().filter(|r| r.location_correct).count() as f64 / located.len() as f64
    };
    let median_heldout_shrink = median(located.iter().map(|r| r.heldout_shrink).collect());
    let mut confusion: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
    for r in &results {
        if r.kind == CaseKind::Pair {
            continue;
        }
        let t = r.truth.first().cloned().unwrap_or_else(|| "none".into());
        let f = if r.verdict == Verdict::Explained { r.found.first().cloned() } else { None }
            .unwrap_or_else(|| "none".into());
        *confusion.entry(t).or_default().entry(f).or_default() += 1;
    }
    Ok(Evaluation {
        cases,
        single_effect_accuracy: single,
        pair_accuracy: pair,
        location_accuracy,
        median_heldout_shrink,
        null_correct_rate: null,
        wall_seconds: start.elapsed().as_secs_f64(),
        seed,
        single_cases: ns,
        pair_cases: np,
        null_cases: nn,
        confusion,
        pool: EVAL_POOL.iter().map(|e| e.name().to_string()).collect(),
        results,
    })
}
