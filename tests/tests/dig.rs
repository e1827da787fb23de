//! `henre dig` through the multi-process system (issue 7's contract): every service a process,
//! lockstep, the simulated operator in the haptic process and a buried object in the sim-plant
//! process's soil. A short trench (one controller, an object where the first cut reaches it)
//! gives every contract field, sane values and an object hit; a second run with the same seed
//! gives the same metrics. The three controllers on the full trench are the `#[ignore]`d test
//! (or `henre dig --controller full|half|off --seed 1 --json`, docs/haptic-feedback.md).

use std::path::PathBuf;

use henre_machine::Machine;
use henre_runtime::{ScopedPrefix, StopFlag};
use henre_sim_plant::soil::BuriedPlaneConfig;
use henre_study::dig::{ShapingController, TrialConfig, TrialMetrics};
use henre_study::dig_processes::{ProcessRun, run_trial_processes};

/// A slab right under the start of the first cut: the operator's first pass meets it (in
/// process at 2.9 s with seed 3).
fn early_object() -> BuriedPlaneConfig {
    BuriedPlaneConfig { r_m: 2.35, depth_m: 0.12, angle_rad: 0.0, length_m: 0.5, thickness_m: 0.1 }
}

fn run(tag: &str, cfg: &TrialConfig) -> anyhow::Result<(TrialMetrics, ProcessRun, PathBuf)> {
    let _serial = henre_system_tests::serial();
    let prefix = ScopedPrefix::new(tag);
    let dir = std::env::temp_dir().join(format!("henre-systest-dig-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (m, _, r) = run_trial_processes(&Machine::jd47(), cfg, &dir, prefix.as_str(), &StopFlag::new())?;
    Ok((m, r, dir))
}

fn json(m: &TrialMetrics) -> serde_json::Value {
    let mut v = serde_json::to_value(m).expect("metrics serialise");
    v.as_object_mut().expect("object").remove("wall_seconds");
    v
}

fn short(controller: ShapingController) -> TrialConfig {
    TrialConfig {
        controller,
        seed: 3,
        objects: vec![early_object()],
        cycles: 1,
        max_duration_s: 7.0,
        ..TrialConfig::default()
    }
}

#[test]
fn a_short_trench_through_the_processes_hits_the_object_and_repeats() -> anyhow::Result<()> {
    let cfg = short(ShapingController::Half);
    let (a, ra, dir_a) = run("dig_a", &cfg)?;
    println!("DIG processes {}", serde_json::to_string(&a)?);
    println!("DIG run {}", serde_json::to_string(&ra)?);
    let v = serde_json::to_value(&a)?;
    for k in [
        "object_largest_peak_n",
        "object_all_peaks_mean_n",
        "digging_peak_mean_n",
        "productivity_m3_per_min",
        "haptic_force_mean_n",
    ] {
        assert!(v[k].as_f64().is_some_and(|x| x.is_finite() && x >= 0.0), "{k}: {}", v[k]);
    }
    assert!(v["detected"].is_boolean());
    assert_eq!(ra.lockstep_stalls, 0, "no lockstep stall: the run depends on the seed only");
    assert!(a.duration_s > 6.9 && a.duration_s <= 7.0 + 1e-9, "ends at --max-s: {a:?}");
    assert!(a.object_hits >= 1 && a.first_contact_s.is_some(), "the object was hit: {a:?}");
    assert!(a.object_largest_peak_n > 1000.0, "a stiff object pushes back with kN: {a:?}");
    assert!(a.object_largest_peak_n >= a.object_all_peaks_mean_n);
    assert!(a.passes >= 1 && a.digging_peak_mean_n > 300.0, "the bucket dug: {a:?}");
    assert!(a.removed_m3 > 0.0 && a.productivity_m3_per_min > 0.0, "{a:?}");
    assert!(a.haptic_force_mean_n > 0.0 && a.haptic_force_mean_n <= 3.3 + 1e-9, "{a:?}");
    assert!(a.beta_rz_mean_in_soil < 1.0, "half shaping lowers β in soil: {a:?}");
    // the interface counts through the last tick, the recording two ticks less
    assert!(
        ra.display_saturated_ticks <= ra.haptic_saturated_cycles
            && ra.haptic_saturated_cycles <= ra.display_saturated_ticks + 2,
        "the display force is the interface's: {ra:?}"
    );
    let (b, rb, dir_b) = run("dig_b", &cfg)?;
    assert_eq!(rb.lockstep_stalls, 0);
    assert_eq!(ra.end_tick, rb.end_tick);
    assert_eq!(json(&a), json(&b), "same seed ⇒ same metrics through the processes");
    let _ = std::fs::remove_dir_all(dir_a);
    let _ = std::fs::remove_dir_all(dir_b);
    Ok(())
}

/// The full trench (3 cycles, the study's slab) with each controller on the hifi plant, printed
/// for docs/haptic-feedback.md ("Through the processes"). Minutes of wall time.
#[test]
#[ignore]
fn three_controllers_full_trench() -> anyhow::Result<()> {
    for c in [ShapingController::Half, ShapingController::Full, ShapingController::Off] {
        let cfg = TrialConfig { controller: c, seed: 1, ..TrialConfig::default() };
        let (m, r, dir) = run(&format!("dig_full_{}", henre_study::dig::controller_name(c)), &cfg)?;
        println!("DIG {} {}", serde_json::to_string(&m)?, serde_json::to_string(&r)?);
        assert_eq!(r.lockstep_stalls, 0);
        assert!(m.passes >= 1, "{m:?}");
        let _ = std::fs::remove_dir_all(dir);
    }
    Ok(())
}
