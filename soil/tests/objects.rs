//! Buried objects: contact force ≈ 120 kN/m × penetration along the plane normal, never
//! removed, never passed through, never a source of energy; contact episodes for the metrics.

mod common;

use common::*;
use henre_soil::{BuriedPlaneConfig, Soil, SoilConfig, TipKinematics};

fn site(angle_rad: f64) -> SoilConfig {
    let mut cfg = SoilConfig::default();
    cfg.objects.planes = vec![BuriedPlaneConfig { r_m: 2.0, depth_m: 0.4, angle_rad, length_m: 0.6, thickness_m: 0.1 }];
    cfg
}

/// Move the tip from `a` to `b` (r, z) in `time_s`, then hold it there `hold` steps.
fn press(soil: &mut Soil, a: [f64; 2], b: [f64; 2], phi: f64, time_s: f64, hold: usize) -> henre_soil::SoilWrench {
    let vel = [(b[0] - a[0]) / time_s, (b[1] - a[1]) / time_s];
    line(soil, a, vel, 0.0, phi, time_s, DT);
    let held = TipKinematics::new([0.0, b[0], b[1], phi], [0.0; 4]);
    let mut w = soil.step(&held, DT);
    for _ in 0..hold {
        w = soil.step(&held, DT);
    }
    w
}

#[test]
fn contact_force_is_stiffness_times_penetration_along_the_normal() {
    for angle in [0.0, 0.5, -0.4] {
        let cfg = site(angle);
        let k = cfg.objects.stiffness_n_per_m;
        let phi = phi_aligned(&cfg); // heel well above the tip: only the tip touches
        for delta in [0.005, 0.02, 0.04] {
            let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
            let plane = soil.objects()[0];
            let n = plane.normal;
            let c = plane.top_centre_m;
            let outside = [c[0] + 0.1 * n[0], c[1] + 0.1 * n[1]];
            let inside = [c[0] - delta * n[0], c[1] - delta * n[1]];
            let w = press(&mut soil, outside, inside, phi, 0.5, 10);
            assert!(w.object_contact());
            let f = w.object;
            let mag = f.f_r_n.hypot(f.f_z_n);
            assert!((mag - k * delta).abs() < 1e-6 * k * delta, "angle {angle}, δ {delta}: {mag} N vs {} N", k * delta);
            // Along the plane's outward normal.
            assert!((f.f_r_n / mag - n[0]).abs() < 1e-9 && (f.f_z_n / mag - n[1]).abs() < 1e-9);
        }
    }
}

#[test]
fn the_bucket_cannot_pass_through() {
    let cfg = site(0.0);
    let k = cfg.objects.stiffness_n_per_m;
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let top = soil.objects()[0].top_centre_m[1];
    // Driven 0.2 m down through a 0.1 m slab: the top face stays latched and keeps pushing.
    let s = line(&mut soil, [2.0, top + 0.05], [0.0, -0.25 / 2.0], 0.0, phi_aligned(&cfg), 2.0, DT);
    let mut prev = 0.0;
    for x in s.iter().filter(|x| x.tip.pose[2] < top) {
        let f = x.w.object.f_z_n;
        assert!(f > prev, "contact lost or weakened at z = {}", x.tip.pose[2]);
        let delta = top - x.tip.pose[2];
        let rate = 0.125;
        let expect = k * delta + cfg.objects.damping_ns_per_m2 * delta * rate;
        assert!((f - expect).abs() < 1e-6 * expect);
        prev = f;
    }
    assert!(prev > k * 0.19);
}

#[test]
fn an_object_is_not_dug_out_and_each_hit_is_an_episode() {
    let cfg = site(0.2);
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let plane = soil.objects()[0];
    let phi = 2.0;
    let (a, n, c) = (plane.along, plane.normal, plane.top_centre_m);
    // A point 1 cm into the top face, `u` along the plane from its centre.
    let on_top = |u: f64| [c[0] + u * a[0] - 0.01 * n[0], c[1] + u * a[1] - 0.01 * n[1]];
    // Five passes: down onto the object, scrape 0.25 m along its top, lift out, dump aside.
    for pass in 0..5 {
        let p0 = on_top(0.15);
        let p1 = on_top(-0.1);
        line(&mut soil, [p0[0], GROUND + 0.05], [0.0, (p0[1] - GROUND - 0.05) / 1.0], 0.0, phi, 1.0, DT);
        line(&mut soil, p0, [(p1[0] - p0[0]) / 1.0, (p1[1] - p0[1]) / 1.0], 0.0, phi, 1.0, DT);
        line(&mut soil, p1, [0.0, 1.0], 0.0, phi, 1.0, DT);
        let dump = TipKinematics::new([1.0, 2.0, 0.3, 2.9], [0.0; 4]);
        for _ in 0..1000 {
            soil.step(&dump, DT);
        }
        assert_eq!(soil.object_stats(0).unwrap().episodes as usize, pass + 1);
        assert!(soil.volume_balance_error_m3().abs() < 1e-12);
    }
    // The object is still where it was; the soil over it is dug down to its top, not beyond.
    assert_eq!(soil.objects()[0], plane);
    let p = soil.profile();
    let mut scraped = 0;
    for i in 0..henre_soil::PROFILE_BINS {
        let lo = p.r_start_m() + i as f64 * p.bin_m();
        if let Some(top) = plane.top_over(lo, lo + p.bin_m()) {
            assert!(p.surface()[i] >= top - 1e-12, "bin {i} dug below the object's top");
            let r = p.bin_centre_m(i);
            if r > on_top(-0.09)[0] && r < on_top(0.14)[0] {
                assert!((p.surface()[i] - top).abs() < 1e-12, "bin {i}: the soil above the object is dug");
                scraped += 1;
            }
        }
    }
    assert!(scraped > 20, "{scraped} bins scraped");
    // Driven (kinematically, through any force) right under the object: still not removed.
    line(&mut soil, [2.5, GROUND - 0.85], [-0.3, 0.0], 0.0, phi, 3.0, DT);
    line(&mut soil, [1.6, GROUND - 0.85], [0.0, 1.0], 0.0, phi, 1.2, DT);
    for _ in 0..1000 {
        soil.step(&TipKinematics::new([1.0, 2.0, 0.3, 2.9], [0.0; 4]), DT);
    }
    let p = soil.profile();
    for i in 0..henre_soil::PROFILE_BINS {
        assert!(p.surface()[i] >= p.floor()[i].min(p.initial()[i]) - 1e-12);
    }
    assert_eq!(soil.object_stats(0).unwrap().episodes, 6);
    // Episodes: six finished (the dump pauses are longer than the gap), each with its peak.
    let eps: Vec<_> = soil.episodes().copied().collect();
    assert_eq!(eps.len(), 6);
    let stats = soil.object_stats(0).unwrap();
    for e in &eps {
        assert!(e.peak_force_n > 1000.0 && e.end_s > e.start_s);
        assert!(e.peak_force_n <= stats.max_peak_n);
    }
    assert_eq!(stats.first_contact_s, Some(eps[0].start_s));
    assert!(eps.iter().any(|e| e.peak_force_n == stats.max_peak_n));
}

#[test]
fn contact_chatter_within_the_gap_is_one_episode() {
    let cfg = site(0.0);
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let top = soil.objects()[0].top_centre_m[1];
    // Tap the top 10 times at 50 Hz (20 ms between taps < 50 ms gap).
    let phi = phi_aligned(&cfg);
    let s = path(
        &mut soil,
        |t| {
            let w = std::f64::consts::TAU * 50.0;
            TipKinematics::new(
                [0.0, 2.0, top + 0.002 * (w * t).cos(), phi],
                [0.0, 0.0, -0.002 * w * (w * t).sin(), 0.0],
            )
        },
        0.2,
        DT,
    );
    let touches = s.windows(2).filter(|w| !w[0].w.object_contact() && w[1].w.object_contact()).count();
    assert!(touches >= 9, "{touches} touches");
    assert_eq!(soil.object_stats(0).unwrap().episodes, 1);
}

/// An object never does net work on the bucket over a contact (in, slide, out).
#[test]
fn objects_are_passive() {
    for angle in [0.0, 0.4] {
        let cfg = site(angle);
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let plane = soil.objects()[0];
        let (n, a, c) = (plane.normal, plane.along, plane.top_centre_m);
        // An ellipse through the top face: 3 cm deep at the bottom, 0.4 m along it.
        let s = path(
            &mut soil,
            |t| {
                let w = std::f64::consts::TAU / 1.0;
                let (u, v) = (0.2 * (w * t).cos(), 0.01 - 0.04 * (w * t).sin());
                let (du, dv) = (-0.2 * w * (w * t).sin(), -0.04 * w * (w * t).cos());
                TipKinematics::new(
                    [0.0, c[0] + u * a[0] + v * n[0], c[1] + u * a[1] + v * n[1], 2.0],
                    [0.0, du * a[0] + dv * n[0], du * a[1] + dv * n[1], 0.0],
                )
            },
            3.0,
            DT,
        );
        assert!(s.iter().filter(|x| x.w.object_contact()).count() > 500);
        let w_obj = work(&s, DT, |x| x.object);
        assert!(w_obj < 0.0, "angle {angle}: object did {w_obj} J on the bucket");
    }
}

#[test]
fn the_heel_touches_too_and_makes_a_torque() {
    let cfg = site(0.0);
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let top = soil.objects()[0].top_centre_m[1];
    // Bucket curled so the heel (rear of the cutting face) is below the tip: φ = 0.3 puts the
    // heel at (0.17·cos − (−0.24)·sin, 0.17·sin + (−0.24)·cos) ≈ (0.23, −0.18) from the tip.
    let phi: f64 = 0.3;
    let [hu, hv] = bucket().heel_in_chord_m;
    let d = [hu * phi.cos() - hv * phi.sin(), hu * phi.sin() + hv * phi.cos()];
    assert!(d[1] < -0.1);
    let tip_r = 2.0 - d[0];
    let tip_z = top - d[1] - 0.01; // heel 1 cm into the object, tip well above it
    let w = press(&mut soil, [tip_r, tip_z + 0.1], [tip_r, tip_z], phi, 0.5, 5);
    assert!(w.object_contact());
    let f = w.object;
    assert!((f.f_z_n - cfg.objects.stiffness_n_per_m * 0.01).abs() < 1e-6);
    // Torque about the tip of an upward force at the heel, offset d: d_r·F_z.
    assert!((f.tau_phi_nm - d[0] * f.f_z_n).abs() < 1e-9);
}
