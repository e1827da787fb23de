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
//!   half the top cell's share there; the same test passes for the near-tied alternative when the
//!   diagnosis named one (at most one: the set is never wider than two channels);
//!   `location_top_accuracy` scores the named cell alone, `location_tie_rate` says how often an
//!   alternative was named;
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
    /// The near-tied runner-up the diagnosis named with the location, if any.
    pub location_alternative: Option<(String, String)>,
    /// Bootstrap support of the named channel ([`crate::diagnose::Location::support`]).
    pub location_support: f64,
    pub truth_location: (String, String),
    /// The truth cell is the named cell or, on a near-tie, the named alternative.
    pub location_correct: bool,
    /// The named cell alone (alternatives ignored).
    pub location_top_correct: bool,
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
    /// Location right by the named cell alone (alternatives ignored).
    pub location_top_accuracy: f64,
    /// Fraction of the located cases whose location named a near-tied alternative.
    pub location_tie_rate: f64,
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

/// Scores a diagnosed location against the truth (the noise-free run's location and ranking):
/// (named cell alone right, right counting the near-tied alternative). A cell is right if it is
/// the truth cell, or on the truth channel with at least half the truth's top share there. Only
/// the first alternative counts: the set is never wider than two cells.
pub fn score_location(
    found: &crate::diagnose::Location,
    truth: &crate::diagnose::Location,
    truth_ranking: &[(String, String, f64)],
) -> (bool, bool) {
    let top = truth_ranking.first().map_or(0.0, |r| r.2);
    let matches = |ch: &str, rg: &str| -> bool {
        ch == truth.channel
            && (rg == truth.regime || truth_ranking.iter().any(|r| r.0 == ch && r.1 == rg && r.2 >= 0.5 * top))
    };
    let named = matches(&found.channel, &found.regime);
    let alt = found.alternatives.first().is_some_and(|a| matches(&a.channel, &a.regime));
    (named, named || alt)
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
    let alternative = d.location.alternatives.first().map(|a| (a.channel.clone(), a.regime.clone()));
    let (location_top_correct, location_correct) =
        score_location(&d.location, &truth_loc.location, &truth_loc.details.ranking);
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
        location_alternative: alternative,
        location_support: d.location.support,
        truth_location: tl,
        location_correct,
        location_top_correct,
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
    let frac = |f: &dyn Fn(&CaseResult) -> bool| -> f64 {
        if located.is_empty() {
            f64::NAN
        } else {
            located.iter().filter(|r| f(r)).count() as f64 / located.len() as f64
        }
    };
    let location_accuracy = frac(&|r| r.location_correct);
    let location_top_accuracy = frac(&|r| r.location_top_correct);
    let location_tie_rate = frac(&|r| r.location_alternative.is_some());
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
        location_top_accuracy,
        location_tie_rate,
        seed,
        single_cases: ns,
        pair_cases: np,
        null_cases: nn,
        confusion,
        pool: EVAL_POOL.iter().map(|e| e.name().to_string()).collect(),
        results,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::{Location, LocationAlternative};

    fn loc(ch: &str, rg: &str, alts: &[(&str, &str)]) -> Location {
        Location {
            channel: ch.into(),
            regime: rg.into(),
            share: 0.3,
            kind: "velocity".into(),
            statement: String::new(),
            support: 0.6,
            alternatives: alts
                .iter()
                .map(|(c, g)| LocationAlternative {
                    channel: (*c).into(),
                    regime: (*g).into(),
                    share: 0.2,
                    support: 0.3,
                })
                .collect(),
        }
    }

    fn rank(v: &[(&str, &str, f64)]) -> Vec<(String, String, f64)> {
        v.iter().map(|(c, g, s)| ((*c).into(), (*g).into(), *s)).collect()
    }

    #[test]
    fn the_named_cell_or_its_single_alternative_counts_and_nothing_wider() {
        let truth = loc("bucket_velocity", "flow_limited", &[]);
        let r = rank(&[
            ("bucket_velocity", "flow_limited", 0.30),
            ("swing_velocity", "flow_limited", 0.28),
            ("bucket_velocity", "steady_motion", 0.10),
            ("boom_velocity", "flow_limited", 0.05),
        ]);
        // exact, and a strong second regime on the truth channel
        assert_eq!(score_location(&loc("bucket_velocity", "flow_limited", &[]), &truth, &r), (true, true));
        assert_eq!(score_location(&loc("bucket_velocity", "rest", &[]), &truth, &r), (false, false));
        // a neighbour channel alone is wrong; with the truth as its near-tied alternative it counts
        assert_eq!(score_location(&loc("swing_velocity", "flow_limited", &[]), &truth, &r), (false, false));
        assert_eq!(
            score_location(&loc("swing_velocity", "flow_limited", &[("bucket_velocity", "flow_limited")]), &truth, &r),
            (false, true)
        );
        // the alternative must itself be right (channel and regime)
        assert_eq!(
            score_location(&loc("swing_velocity", "flow_limited", &[("bucket_velocity", "rest")]), &truth, &r),
            (false, false)
        );
        // only the first alternative counts: a wider set earns nothing
        assert_eq!(
            score_location(
                &loc(
                    "swing_velocity",
                    "flow_limited",
                    &[("boom_velocity", "flow_limited"), ("bucket_velocity", "flow_limited")]
                ),
                &truth,
                &r
            ),
            (false, false)
        );
    }
}
