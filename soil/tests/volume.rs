//! Soil geometry: the trench profile is cut by the tip, the swept volume fills the bucket up to
//! its capacity, dumping moves it to the pile (or back into the trench), and
//! removed = bucket + pile holds at every step.

mod common;

use common::*;
use henre_soil::{PlacementRegion, Soil, SoilConfig, TipKinematics, random_planes};
use proptest::prelude::*;

/// A drag fills the bucket with exactly the volume cut out of the profile.
#[test]
fn drag_cuts_the_profile_and_fills_the_bucket() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let depth = 0.1;
    // 0.5 m drag at 10 cm: 0.1 × 0.5 × 0.41 = 0.0205 m³ (under capacity).
    line(&mut soil, [2.6, GROUND - depth], [-0.1, 0.0], 0.0, 2.0, 5.0, DT);
    let expect = depth * 0.5 * bucket().width_m;
    let bin = soil.profile().bin_m();
    assert!(
        (soil.bucket_m3() - expect).abs() < 2.0 * depth * bin * bucket().width_m,
        "{} vs {expect}",
        soil.bucket_m3()
    );
    assert!(soil.volume_balance_error_m3().abs() < 1e-15);
    // The bins passed are at the cut depth, the others untouched.
    let p = soil.profile();
    for i in 0..henre_soil::PROFILE_BINS {
        let r = p.bin_centre_m(i);
        let z = p.surface()[i];
        if r > 2.11 && r < 2.59 {
            assert!((z - (GROUND - depth)).abs() < 1e-12, "bin at {r} m: {z}");
        } else if !(2.09..=2.61).contains(&r) {
            assert_eq!(z, GROUND, "bin at {r} m was touched");
        }
    }
    // The 256 × u8 export reads the dug depth, 255 = 2.311 m.
    let q = soil.depth_u8();
    let i = p.bin_of(2.3).unwrap();
    assert_eq!(q[i], (depth / cfg.ground.depth_full_scale_m * 255.0).round() as u8);
    assert_eq!(q[p.bin_of(1.5).unwrap()], 0);
}

#[test]
fn full_bucket_stops_filling_and_dumps_to_the_pile() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    line(&mut soil, [2.9, GROUND - 0.25], [-0.2, 0.0], 0.0, 2.0, 5.0, DT);
    assert!((soil.bucket_m3() - bucket().capacity_m3).abs() < 1e-15, "full: {}", soil.bucket_m3());
    let removed = soil.removed_m3();
    assert!((removed - bucket().capacity_m3).abs() < 1e-12, "no more soil leaves the trench once full");
    // Lift out, swing to the pile side (beyond the trench sector), curled in: nothing spills.
    let carry = TipKinematics::new([1.0, 2.0, 0.2, 0.8], [0.0; 4]);
    for _ in 0..2000 {
        soil.step(&carry, DT);
    }
    assert_eq!(soil.bucket_m3(), bucket().capacity_m3);
    // Curl open: it empties in dump.time_s onto the pile.
    let open = TipKinematics::new([1.0, 2.0, 0.2, 2.8], [0.0; 4]);
    let mut t_empty = None;
    for k in 0..2000 {
        soil.step(&open, DT);
        assert!(soil.volume_balance_error_m3().abs() < 1e-15);
        if t_empty.is_none() && soil.bucket_m3() == 0.0 {
            t_empty = Some((k + 1) as f64 * DT);
        }
    }
    let t = t_empty.expect("bucket empties");
    assert!((t - cfg.dump.time_s).abs() < 2.0 * DT, "emptied in {t} s");
    assert!((soil.pile_m3() - removed).abs() < 1e-15);
    assert_eq!(soil.removed_m3(), removed);
}

#[test]
fn dumping_over_the_trench_refills_it() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    line(&mut soil, [2.6, GROUND - 0.2], [-0.2, 0.0], 0.0, 2.0, 2.0, DT);
    let loaded = soil.bucket_m3();
    assert!(loaded > 0.03);
    let open = TipKinematics::new([0.0, 1.5, 0.2, 3.0], [0.0; 4]);
    for _ in 0..2000 {
        soil.step(&open, DT);
        assert!(soil.volume_balance_error_m3().abs() < 1e-15);
    }
    assert_eq!(soil.bucket_m3(), 0.0);
    assert_eq!(soil.pile_m3(), 0.0, "spilled over the trench, nothing reached the pile");
    assert!(soil.removed_m3().abs() < 1e-15, "all of it is back in the trench: {}", soil.removed_m3());
    let p = soil.profile();
    assert!(p.surface()[p.bin_of(1.5).unwrap()] > GROUND, "a mound where it fell");
}

#[test]
fn reset_restores_the_initial_site() {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes = random_planes(7, 3, &PlacementRegion::default());
    let fresh = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    line(&mut soil, [2.9, GROUND - 0.3], [-0.3, -0.1], 0.0, 2.0, 4.0, DT);
    assert!(soil.removed_m3() > 0.0);
    soil.reset();
    assert_eq!(soil.surface_z_m(), fresh.surface_z_m());
    assert_eq!((soil.bucket_m3(), soil.pile_m3(), soil.time_s()), (0.0, 0.0, 0.0));
    assert!(!soil.in_soil() && soil.episodes().count() == 0);
    assert_eq!(soil.object_stats(0), fresh.object_stats(0));
}

#[test]
fn outside_the_trench_sector_there_is_no_soil() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let s = line(&mut soil, [2.0, GROUND - 0.2], [-0.2, -0.1], 0.6, 2.0, 1.0, DT);
    assert!(s.iter().all(|x| !x.w.in_soil && x.w.total() == henre_soil::Wrench::ZERO));
    assert_eq!(soil.removed_m3(), 0.0);
}

fn waypoint() -> impl Strategy<Value = [f64; 4]> {
    (-0.5f64..1.2, 0.7f64..3.2, -1.4f64..0.3, 0.3f64..3.1).prop_map(|(t, r, z, p)| [t, r, z, p])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random bucket paths over a site with random buried planes: at every step the volume
    /// balances, the bucket stays within [0, V_max], the pile only grows, no soil is removed
    /// below an object, the output is finite.
    #[test]
    fn volume_is_conserved_along_random_paths(
        seed in 0u64..1000,
        wps in prop::collection::vec(waypoint(), 3..8),
        seg_s in 0.2f64..0.8,
    ) {
        let mut cfg = SoilConfig::default();
        cfg.objects.planes = random_planes(seed, 3, &PlacementRegion::default());
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let n_seg = (seg_s / DT) as usize;
        let mut pile_prev = 0.0;
        for w in wps.windows(2) {
            let (a, b) = (w[0], w[1]);
            let rate: [f64; 4] = core::array::from_fn(|j| (b[j] - a[j]) / seg_s);
            for k in 0..n_seg {
                let f = k as f64 / n_seg as f64;
                let pose: [f64; 4] = core::array::from_fn(|j| a[j] + f * (b[j] - a[j]));
                let out = soil.step(&TipKinematics::new(pose, rate), DT);
                prop_assert!(out.total().as_array().iter().all(|x| x.is_finite()));
                prop_assert!(soil.volume_balance_error_m3().abs() < 1e-12,
                    "balance {}", soil.volume_balance_error_m3());
                prop_assert!(soil.bucket_m3() >= 0.0 && soil.bucket_m3() <= bucket().capacity_m3 + 1e-15);
                prop_assert!(soil.pile_m3() >= pile_prev);
                pile_prev = soil.pile_m3();
            }
        }
        let p = soil.profile();
        for i in 0..henre_soil::PROFILE_BINS {
            prop_assert!(p.surface()[i] >= p.floor()[i].min(p.initial()[i]) - 1e-12,
                "bin {i} dug below an object");
        }
    }
}
