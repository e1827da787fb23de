//! Development helper: re-runs cases of a blind evaluation and prints each result.
//! `cargo run -p henre-gap --example eval_cases -- SEED FIRST COUNT` (same as
//! `henre gap evaluate --seed SEED --first FIRST --cases COUNT`, without the CLI).

use henre_gap::diagnose::DiagnoseOptions;
use henre_machine::Machine;

fn main() {
    let a: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("SEED FIRST COUNT")).collect();
    let (seed, first, count) = (a[0], a[1] as usize, a[2] as usize);
    let m = Machine::jd47();
    let scratch = std::env::temp_dir().join(format!("henre-gap-ex-{}", std::process::id()));
    let ev =
        henre_gap::evaluate::evaluate_range(first, count, seed, &m, &DiagnoseOptions::default(), &scratch, &mut |r| {
            println!(
                "case {} {:?} truth {:?} found {:?} {:?} ok {} loc {:?} truth-loc {:?} ok {} shrink {:.3} {:.0} s",
                r.index,
                r.kind,
                r.truth,
                r.found,
                r.verdict,
                r.effect_correct,
                r.location,
                r.truth_location,
                r.location_correct,
                r.heldout_shrink,
                r.wall_seconds
            );
        })
        .expect("evaluation");
    println!(
        "single {:.3} pairs {:.3} null {:.3} location {:.3} shrink {:.3}",
        ev.single_effect_accuracy,
        ev.pair_accuracy,
        ev.null_correct_rate,
        ev.location_accuracy,
        ev.median_heldout_shrink
    );
    let _ = std::fs::remove_dir_all(&scratch);
}
