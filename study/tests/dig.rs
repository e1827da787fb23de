//! Small version of `henre dig` / the §7.3 study (the full one: `henre dig --study 1,2,3`, or the
//! ignored test below): one short trench per controller with the simulated operator on the
//! hifi plant, in process.

use henre_machine::Machine;
use henre_study::dig::{ShapingController, TrialConfig, run_study, run_trial};

fn short(controller: ShapingController) -> TrialConfig {
    TrialConfig { controller, seed: 2, cycles: 1, max_duration_s: 40.0, ..TrialConfig::default() }
}

#[test]
fn one_pass_per_controller_is_seeded_and_shaping_yields() {
    let m = Machine::jd47();
    let (half, _) = run_trial(&m, &short(ShapingController::Half)).unwrap();
    let (off, _) = run_trial(&m, &short(ShapingController::Off)).unwrap();
    let (again, _) = run_trial(&m, &short(ShapingController::Half)).unwrap();
    // same seed ⇒ same trial (wall time aside)
    let strip = |mut t: henre_study::dig::TrialMetrics| {
        t.wall_seconds = 0.0;
        format!("{t:?}")
    };
    assert_eq!(strip(half.clone()), strip(again));
    // the contract's figures exist and are sane
    for t in [&half, &off] {
        assert!(t.removed_m3 > 0.005, "{t:?}");
        assert!(t.productivity_m3_per_min > 0.0 && t.digging_peak_mean_n > 500.0, "{t:?}");
        assert!(t.haptic_force_mean_n > 0.0 && t.haptic_force_mean_n <= 3.3 + 1e-9, "{t:?}");
        assert!(t.object_largest_peak_n >= t.object_all_peaks_mean_n, "{t:?}");
        // no sensor or kinematic faults; the command faults are the operator's hand transient
        // right after engaging (task speed beyond max_task_speed for ≈ 0.17 s → Hold)
        assert_eq!((t.planner_fault_kinds[0], t.planner_fault_kinds[2]), (0, 0), "{t:?}");
        assert!(t.planner_fault_kinds[1] < 500, "{t:?}");
    }
    // shaping acted in the soil with "half", never with "off", and the digging force is lower
    assert!(half.beta_rz_mean_in_soil < 0.9 && off.beta_rz_mean_in_soil == 1.0, "{half:?} {off:?}");
    assert!(
        half.digging_peak_mean_n < off.digging_peak_mean_n,
        "{} vs {}",
        half.digging_peak_mean_n,
        off.digging_peak_mean_n
    );
}

/// Tables 7.4–7.6 ordering over twenty seeds (≈ 1.5–5 min): largest object peak, all object
/// peaks, digging peaks and productivity half < full < off (figures in docs/haptic-feedback.md).
/// Detection (Table 7.9) with the stiffness cue: the shaped controllers detect the object more
/// often than "off" (the thesis's 78 / 70 / 68 % are not reached with "off": without shaping
/// the object is not felt here), and few detections are false (none of the object contacts in
/// the last second: the person took soil for an object).
#[test]
#[ignore]
fn study_orders_half_full_off() {
    let m = Machine::jd47();
    let seeds: Vec<u64> = (1..=20).collect();
    let (_, s) = run_study(&m, &TrialConfig::default(), &seeds).unwrap();
    let (half, full, off) = (&s[0], &s[1], &s[2]);
    eprintln!("{s:#?}");
    let ordered = |name: &str, f: &dyn Fn(&henre_study::dig::ControllerSummary) -> f64| {
        assert!(f(half) < f(full) && f(full) < f(off), "{name}: half {} full {} off {}", f(half), f(full), f(off));
    };
    ordered("largest object peak", &|c| c.object_largest_peak_n);
    ordered("all object peaks", &|c| c.object_all_peaks_mean_n);
    ordered("digging peaks", &|c| c.digging_peak_mean_n);
    ordered("productivity", &|c| c.productivity_m3_per_min);
    // shaping limits the force on the object: full's largest peak well below off's
    assert!(full.object_largest_peak_n < 0.8 * off.object_largest_peak_n, "{s:?}");
    // detections that came from the object (all detections minus the false ones)
    let true_detections = |c: &henre_study::dig::ControllerSummary| {
        (c.detection_rate * c.trials as f64).round() as usize - c.false_detections
    };
    for c in [half, full, off] {
        eprintln!(
            "{}: detected {} / {} ({} false), cues per trench on the object {:.2}, in soil {:.2}",
            c.controller,
            (c.detection_rate * c.trials as f64).round(),
            c.trials,
            c.false_detections,
            c.cues_on_object_mean,
            c.cues_in_soil_mean
        );
        // the earlier stall rule made 14 false detections of 20 with "half" (soil stalls)
        assert!(c.false_detections <= 3, "{}: {} false detections", c.controller, c.false_detections);
    }
    assert!(true_detections(half) >= 10 && true_detections(full) >= 8, "{s:?}");
    assert!(true_detections(half) > true_detections(off) && true_detections(full) > true_detections(off), "{s:?}");
}
