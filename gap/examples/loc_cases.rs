//! Development helper: the location part of a blind evaluation only (no candidates are fitted:
//! the location is found before the attribution, so it is the same as in the full evaluation).
//! `cargo run -p henre-gap --example loc_cases -- SEED FIRST COUNT`.

use henre_gap::diagnose::DiagnoseOptions;
use henre_gap::evaluate::CaseKind;
use henre_machine::Machine;

fn main() {
    let a: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("SEED FIRST COUNT")).collect();
    let (seed, first, count) = (a[0], a[1] as usize, a[2] as usize);
    let m = Machine::jd47();
    let scratch = std::env::temp_dir().join(format!("henre-gap-loc-{}", std::process::id()));
    let opts = DiagnoseOptions { candidates: Vec::new(), ..DiagnoseOptions::default() };
    let (mut n, mut ok, mut top, mut ties) = (0, 0, 0, 0);
    for k in first..first + count {
        if henre_gap::evaluate::draw_case(seed, k).0 == CaseKind::Null {
            continue;
        }
        let r = henre_gap::evaluate::run_case(k, seed, &m, &opts, &scratch).expect("case");
        n += 1;
        ok += r.location_correct as usize;
        top += r.location_top_correct as usize;
        ties += r.location_alternative.is_some() as usize;
        println!(
            "case {} {:?} {:?} loc {:?} support {:.2} alt {:?} truth {:?} top-ok {} ok {}",
            r.index,
            r.kind,
            r.truth,
            r.location,
            r.location_support,
            r.location_alternative,
            r.truth_location,
            r.location_top_correct,
            r.location_correct
        );
    }
    println!("located {n}: right {ok} (top cell alone {top}), near-ties named {ties}");
    let _ = std::fs::remove_dir_all(&scratch);
}
