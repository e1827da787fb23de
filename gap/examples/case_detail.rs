//! Development helper: one case of a blind evaluation, diagnosed, with every candidate row.
//! `cargo run -p henre-gap --example case_detail -- SEED K`

use henre_gap::data::load;
use henre_gap::diagnose::{Data, DiagnoseOptions, diagnose};
use henre_machine::Machine;

fn main() {
    let a: Vec<u64> = std::env::args().skip(1).map(|s| s.parse().expect("SEED K")).collect();
    let m = Machine::jd47();
    let (kind, effects, case_seed) = henre_gap::evaluate::draw_case(a[0], a[1] as usize);
    let dir = std::env::temp_dir().join(format!("henre-gap-detail-{}", std::process::id()));
    let out = henre_gap::synth::synth(&effects, true, &m, case_seed, ("excite-a", "excite-b"), &dir).expect("synth");
    let data =
        Data::new(load(&out.real, &m).unwrap(), Some(load(&out.holdout, &m).unwrap()), 0.6, "real", Some("hold"));
    let (d, _) = diagnose(&data, &m, &DiagnoseOptions::default()).expect("diagnose");
    println!("{kind:?} truth {}", effects.to_spec());
    println!(
        "offset {:?} applied {} notes {:?}",
        d.details.time_offset_estimated_s, d.details.time_offset_s, d.details.notes
    );
    for r in &d.details.candidates {
        println!(
            "r{} {:<26} train {:.4} hold {:.4} gain {:+.3} t {:+.2} sig {} {:?}",
            r.round, r.name, r.train_nrmse, r.heldout_nrmse, r.gain, r.t_stat, r.significant, r.params
        );
    }
    println!("chosen {:?}", d.effects.iter().map(|e| (&e.name, e.heldout_shrink)).collect::<Vec<_>>());
    println!("location {:?}", d.location);
    for r in d.details.ranking.iter().take(6) {
        println!("  {r:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
