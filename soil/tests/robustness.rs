//! Bad input never panics (zero wrench + a counted fault, state untouched), config errors name
//! the field and range, and runs are deterministic.

mod common;

use common::*;
use henre_soil::{PlacementRegion, Soil, SoilConfig, SoilError, TipKinematics, random_planes};

fn scripted(soil: &mut Soil) -> Vec<Sample> {
    // Penetrate, drag with a curl, lift, swing out, dump, come back: a whole little cycle.
    path(
        soil,
        |t| {
            let (theta, r, z, phi, rates) = if t < 1.0 {
                (0.0, 2.6, GROUND + 0.05 - 0.3 * t, 2.2, [0.0, 0.0, -0.3, 0.0])
            } else if t < 4.0 {
                let u = t - 1.0;
                (0.0, 2.6 - 0.25 * u, GROUND - 0.25, 2.2 - 0.3 * u, [0.0, -0.25, 0.0, -0.3])
            } else if t < 5.0 {
                let u = t - 4.0;
                (0.0, 1.85, GROUND - 0.25 + 0.6 * u, 1.3, [0.0, 0.0, 0.6, 0.0])
            } else {
                // Swing out and curl open; the swing rate is the tangential speed r·θ̇.
                let u = (t - 5.0).min(1.0);
                let rates = if t < 6.0 { [1.85, 0.0, 0.0, 1.6] } else { [0.0; 4] };
                (u, 1.85, GROUND + 0.35, 1.3 + 1.6 * u, rates)
            };
            TipKinematics::new([theta, r, z, phi], rates)
        },
        7.0,
        DT,
    )
}

#[test]
fn deterministic_and_reset_replays_exactly() {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes = random_planes(3, 3, &PlacementRegion::default());
    let mut a = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let mut b = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let sa = scripted(&mut a);
    let sb = scripted(&mut b);
    assert!(a.pile_m3() > 0.0, "the script digs and dumps");
    for (x, y) in sa.iter().zip(sb.iter()) {
        assert_eq!(x.w, y.w);
        assert_eq!(x.w.total().f_r_n.to_bits(), y.w.total().f_r_n.to_bits());
    }
    assert_eq!(a.surface_z_m(), b.surface_z_m());
    a.reset();
    let sa2 = scripted(&mut a);
    assert!(sa.iter().zip(sa2.iter()).all(|(x, y)| x.w == y.w));
    assert_eq!(a.surface_z_m(), b.surface_z_m());
    assert_eq!(a.pile_m3().to_bits(), b.pile_m3().to_bits());
}

#[test]
fn non_finite_tip_or_bad_step_gives_zero_force_and_a_fault() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    line(&mut soil, [2.6, GROUND - 0.2], [-0.2, 0.0], 0.0, 2.0, 1.0, DT);
    let (v, surf, centre, t) = (soil.bucket_m3(), *soil.surface_z_m(), soil.stiffness_centre(), soil.time_s());
    let good = TipKinematics::new([0.0, 2.4, GROUND - 0.2, 2.0], [0.0, -0.2, 0.0, 0.0]);
    let mut bad_tips = Vec::new();
    for j in 0..8 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut tip = good;
            if j < 4 {
                tip.pose[j] = bad;
            } else {
                tip.rate[j - 4] = bad;
            }
            bad_tips.push(tip);
        }
    }
    for tip in &bad_tips {
        let w = soil.step(tip, DT);
        assert!(!w.valid_input && w.total() == henre_soil::Wrench::ZERO && !w.in_soil);
    }
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY, 0.5] {
        let w = soil.step(&good, dt);
        assert!(!w.valid_input && w.total() == henre_soil::Wrench::ZERO);
    }
    assert_eq!(soil.fault_count(), bad_tips.len() as u64 + 5);
    assert_eq!((soil.bucket_m3(), *soil.surface_z_m(), soil.stiffness_centre(), soil.time_s()), (v, surf, centre, t));
    // And it carries on normally.
    let w = soil.step(&good, DT);
    assert!(w.valid_input && w.in_soil && w.total().f_r_n > 0.0);
}

#[test]
fn an_overflowing_contact_force_is_zeroed_and_counted() {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes =
        vec![henre_soil::BuriedPlaneConfig { r_m: 2.0, depth_m: 0.4, angle_rad: 0.0, length_m: 0.6, thickness_m: 0.1 }];
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let phi = phi_aligned(&cfg);
    line(&mut soil, [2.0, -0.74], [0.0, -0.1], 0.0, phi, 0.3, DT);
    assert!(soil.last().object_contact());
    // Still latched, teleported absurdly deep at an absurd speed: k·δ + c·δ·δ̇ overflows.
    let w = soil.step(&TipKinematics::new([0.0, 2.0, -1e300, phi], [0.0, 0.0, -1e300, 0.0]), DT);
    assert!(w.total() == henre_soil::Wrench::ZERO && w.valid_input);
    assert_eq!(soil.fault_count(), 1);
}

#[test]
fn config_errors_name_the_field_and_range() {
    let mut cfg = SoilConfig::default();
    cfg.impedance.t_rn_s = 0.05; // below T_rt = 0.1
    let e = Soil::new(&cfg, &Machine::jd47()).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("impedance.t_rn_s") && msg.contains("T_rt"), "{msg}");

    // a machine whose public bucket was broken after loading: the soil checks it again
    let mut broken = Machine::jd47();
    broken.bucket.capacity_m3 = f64::NAN;
    let e = Soil::new(&SoilConfig::default(), &broken).unwrap_err();
    assert!(
        matches!(&e, SoilError::Bucket(henre_machine::MachineError::Invalid { field, .. }) if field == "bucket.capacity_m3"),
        "{e}"
    );
    broken.bucket = Machine::jd47().bucket;
    broken.bucket.heel_in_chord_m = [0.6, 0.0];
    assert!(Soil::new(&SoilConfig::default(), &broken).unwrap_err().to_string().contains("bucket.heel_in_chord_m"));

    let mut cfg = SoilConfig::default();
    cfg.ground.initial_surface_z_m = Some(vec![-0.3; 100]);
    assert!(Soil::new(&cfg, &Machine::jd47()).unwrap_err().to_string().contains("exactly 256"));

    let mut cfg = SoilConfig::default();
    cfg.objects.planes = random_planes(1, 3, &PlacementRegion::default());
    cfg.objects.planes[2].angle_rad = 2.0;
    assert!(cfg.validate().unwrap_err().to_string().contains("objects.planes[2].angle_rad"));

    let e = SoilConfig::from_toml_str("[impedance]\nstiffnes_n_per_m = 1e5\n").unwrap_err();
    assert!(matches!(e, SoilError::Parse(ref m) if m.contains("stiffnes_n_per_m")), "{e}");
    let e = SoilConfig::from_toml_str("[impedance]\nshear_strength_pa = -3\n").unwrap_err();
    assert!(e.to_string().contains("impedance.shear_strength_pa"));
}

#[test]
fn the_shipped_default_file_is_the_default() {
    let text = include_str!("../config/default.toml");
    assert_eq!(SoilConfig::from_toml_str(text).unwrap(), SoilConfig::default());
    // A partial file takes the defaults for the rest.
    let cfg = SoilConfig::from_toml_str(
        "[dump]\ntime_s = 1.5\n[[objects.planes]]\nr_m = 2.0\ndepth_m = 0.3\nangle_rad = 0.1\nlength_m = 0.5\n",
    )
    .unwrap();
    assert_eq!(cfg.dump.time_s, 1.5);
    assert_eq!(cfg.dump.phi_open_rad, SoilConfig::default().dump.phi_open_rad);
    assert_eq!(cfg.objects.planes[0].thickness_m, 0.1);
    assert_eq!(cfg.impedance, SoilConfig::default().impedance);
}

/// The old schema's `[bucket]` (bucket geometry in the soil config) is rejected, naming the
/// field and where it lives now; it is never used or silently ignored.
#[test]
fn bucket_geometry_in_the_soil_config_is_rejected_as_moved() {
    for (text, field, to) in [
        ("[bucket]\nwidth_m = 0.41\n", "bucket.width_m", "`[bucket] width_m`"),
        ("[bucket]\ncapacity_m3 = 0.07\n", "bucket.capacity_m3", "`[bucket] capacity_m3`"),
        ("[bucket]\nheel_in_chord_m = [0.17, -0.24]\n", "bucket.heel_in_chord_m", "`[bucket] heel_in_chord_m`"),
        ("[bucket]\na4_m = 0.47\n", "bucket.a4_m", "`[dh] a4_m`"),
        ("[bucket]\n", "bucket", "the `[bucket]` section"),
    ] {
        // rejected even when the value agrees with the machine
        let e = SoilConfig::from_toml_str(text).unwrap_err();
        assert_eq!(e, SoilError::MovedToMachine { field: field.into(), to: to.into() }, "{text}");
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains("machine file") && msg.contains(to), "{msg}");
    }
    // the old default file, bucket and all: the first bucket field is named
    let old = format!(
        "[bucket]\nwidth_m = 0.41\ncapacity_m3 = 0.07\na4_m = 0.47\nheel_in_chord_m = [0.17, -0.24]\n\n{}",
        include_str!("../config/default.toml")
    );
    let e = SoilConfig::from_toml_str(&old).unwrap_err();
    assert!(matches!(&e, SoilError::MovedToMachine { field, .. } if field.starts_with("bucket.")), "{e}");
    // a config parsed without validate() is still refused by the soil
    let cfg: SoilConfig = toml::from_str("[bucket]\nwidth_m = 0.6\n").unwrap();
    assert!(matches!(Soil::new(&cfg, &Machine::jd47()), Err(SoilError::MovedToMachine { .. })));
    // and a valid config written back out has no bucket table
    let text = toml::to_string(&SoilConfig::default()).unwrap();
    assert!(!text.contains("bucket"), "{text}");
    assert_eq!(SoilConfig::from_toml_str(&text).unwrap(), SoilConfig::default());
}

/// The soil digs with the machine's bucket: a wider bucket (machine file) cuts a wider trench
/// and meets a proportionally higher shear limit.
#[test]
fn the_bucket_comes_from_the_machine() {
    let cfg = SoilConfig::default();
    let jd47 = Machine::jd47();
    let soil = Soil::new(&cfg, &jd47).unwrap();
    assert_eq!(*soil.bucket(), jd47.bucket);
    assert_eq!(soil.capacity_m3(), jd47.bucket.capacity_m3);
    let text = henre_machine::JD47_TOML.replacen("width_m = 0.41 ", "width_m = 0.82 ", 1);
    let wide = Machine::from_toml_str(&text).unwrap();
    let mut narrow_soil = Soil::new(&cfg, &jd47).unwrap();
    let mut wide_soil = Soil::new(&cfg, &wide).unwrap();
    assert_eq!(wide_soil.bucket().width_m, 0.82);
    let a = line(&mut narrow_soil, [2.6, GROUND - 0.05], [-0.1, 0.0], 0.0, 2.0, 1.0, DT);
    let b = line(&mut wide_soil, [2.6, GROUND - 0.05], [-0.1, 0.0], 0.0, 2.0, 1.0, DT);
    let (va, vb) = (narrow_soil.removed_m3(), wide_soil.removed_m3());
    assert!(va > 0.0 && (vb / va - 2.0).abs() < 1e-9, "removed {va} vs {vb} m³");
    let (aa, ab) = (a.last().unwrap().w.cutting_area_m2, b.last().unwrap().w.cutting_area_m2);
    assert!(aa > 0.0 && (ab / aa - 2.0).abs() < 1e-9, "cutting area {aa} vs {ab} m²");
}

#[test]
fn random_planes_are_seeded_and_in_range() {
    let region = PlacementRegion::default();
    let a = random_planes(42, 3, &region);
    assert_eq!(a, random_planes(42, 3, &region));
    assert_ne!(a, random_planes(43, 3, &region));
    for p in &a {
        assert!(p.r_m >= region.r_m[0] && p.r_m < region.r_m[1]);
        assert!(p.depth_m >= region.depth_m[0] && p.depth_m < region.depth_m[1]);
        assert!(p.angle_rad >= region.angle_rad[0] && p.angle_rad < region.angle_rad[1]);
        assert!(p.length_m >= region.length_m[0] && p.length_m < region.length_m[1]);
    }
    let mut cfg = SoilConfig::default();
    cfg.objects.planes = a;
    assert!(Soil::new(&cfg, &Machine::jd47()).is_ok());
}

fn wild() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![-5.0f64..5.0, -1e6f64..1e6, Just(1e300), Just(-1e300), Just(0.0), Just(f64::NAN), Just(f64::INFINITY)]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Any input, however wild, gives a finite wrench (zero and a fault if not finite) and
    /// keeps the volume balance.
    #[test]
    fn wild_inputs_never_panic_or_go_non_finite(
        seq in proptest::collection::vec((proptest::array::uniform4(wild()), proptest::array::uniform4(wild()), 1e-5f64..2e-3), 1..200),
    ) {
        let mut cfg = SoilConfig::default();
        cfg.objects.planes = random_planes(11, 3, &PlacementRegion::default());
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        for (pose, rate, dt) in seq {
            let tip = TipKinematics::new(pose, rate);
            let w = soil.step(&tip, dt);
            proptest::prop_assert!(w.total().as_array().iter().all(|x| x.is_finite()));
            proptest::prop_assert_eq!(w.valid_input, tip.is_finite());
            proptest::prop_assert!(soil.volume_balance_error_m3().abs() < 1e-9);
        }
    }
}
