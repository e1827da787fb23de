//! The DiMaio model's behaviour (issue 4 "What it must show"): force builds with penetration and
//! relieves at shear; the stiffness centre follows the tip; λ stops tangential relief as the
//! bucket fills; no energy from nothing; stable and consistent at 1 ms and at a 0.1 ms substep.

mod common;

use common::*;
use henre_soil::{Soil, SoilConfig, TipKinematics};

#[test]
fn force_builds_with_penetration_and_relieves_at_shear() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let phi = phi_aligned(&cfg); // e_n = +z: pushing down is a normal penetration
    let s = line(&mut soil, [2.0, GROUND - 1e-3], [0.0, -0.05], 0.0, phi, 4.0, DT);
    let limit = |d: f64| cfg.impedance.shear_strength_pa * bucket().width_m * d;
    let shears: Vec<usize> = (1..s.len()).filter(|&k| s[k].w.sheared).collect();
    assert!(shears.len() >= 3, "expected repeated shear-off, got {}", shears.len());
    let mut pre_shear_peaks = Vec::new();
    for w in shears.windows(2) {
        let (a, b) = (w[0], w[1]);
        // Between two shears the (upward) resisting force only builds.
        for k in a + 2..b {
            assert!(s[k].w.soil.f_z_n >= s[k - 1].w.soil.f_z_n - 1e-9, "force fell without shear at t = {}", s[k].t);
        }
        let before = s[b - 1].w.soil.f_z_n;
        // It built up to the shear limit S·w·d_p (within one step's increment k·v·dt) ...
        let step_inc = cfg.impedance.stiffness_n_per_m * 0.05 * DT;
        assert!(
            before > limit(s[b].w.depth_m) - 2.0 * step_inc,
            "pre-shear {before} N vs limit {}",
            limit(s[b].w.depth_m)
        );
        assert!(before < limit(s[b - 1].w.depth_m) + 1e-9);
        // ... and the shear relieved it (only damping is left).
        assert!(s[b].w.soil.f_z_n < 0.25 * before, "after shear {} N of {before} N", s[b].w.soil.f_z_n);
        pre_shear_peaks.push(before);
    }
    // Deeper, stronger soil: later breakouts take more force.
    assert!(pre_shear_peaks.last().unwrap() > &(2.0 * pre_shear_peaks[0]));
    // A slow push saturates below the limit once deep (lag k·v·T_rn): no more shear there.
    let last_shear_depth = s[*shears.last().unwrap()].w.depth_m;
    let k_v_t = cfg.impedance.stiffness_n_per_m * 0.05 * cfg.impedance.t_rn_s;
    assert!(limit(last_shear_depth) < 1.2 * k_v_t, "last shear at {last_shear_depth} m");

    // Breakout forces of a few kN for a brisk 0.1 m/s push to 0.3 m (SPEC §6; thesis
    // digging-force peaks 3–6 kN).
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let s = line(&mut soil, [2.0, GROUND - 1e-3], [0.0, -0.1], 0.0, phi, 3.0, DT);
    let peak = s.iter().map(|x| x.w.total().planar_force_n()).fold(0.0, f64::max);
    assert!((2000.0..6000.0).contains(&peak), "peak {peak} N");
}

#[test]
fn stiffness_centre_follows_the_tip_faster_tangentially() {
    let cfg = SoilConfig::default();
    let phi = phi_aligned(&cfg);
    let v = 0.02;
    let start = [2.0, GROUND - 0.3];
    // Tangential (+e_t, t > t_c so λ = 1) for 15 T_rt, normal (−e_n) for 8 T_rn.
    let lag = |vel: [f64; 2], time_s: f64| {
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let s = line(&mut soil, start, vel, 0.0, phi, time_s, DT);
        let last = s.last().unwrap();
        let c = soil.stiffness_centre().expect("in soil");
        assert_eq!(soil.shear_count(), 0);
        if vel[0] > 0.0 {
            assert!(s.iter().all(|x| x.w.lambda == 1.0), "moving along +e_t, λ = 1");
        }
        (last.tip.pose[1] - c.r_m, last.tip.pose[2] - c.z_m)
    };
    let (lt_r, lt_z) = lag([v, 0.0], 15.0 * cfg.impedance.t_rt_s);
    let (ln_r, ln_z) = lag([0.0, -v], 8.0 * cfg.impedance.t_rn_s);
    // First-order lag: the centre trails the tip by v·T along the motion, nothing across it.
    let expect_t = v * cfg.impedance.t_rt_s;
    let expect_n = v * cfg.impedance.t_rn_s;
    assert!((lt_r - expect_t).abs() < 0.02 * expect_t, "tangential lag {lt_r} vs {expect_t}");
    assert!(lt_z.abs() < 1e-12);
    assert!((-ln_z - expect_n).abs() < 0.02 * expect_n, "normal lag {ln_z} vs {expect_n}");
    assert!(ln_r.abs() < 1e-12);
    assert!(lt_r < -ln_z, "T_rt < T_rn: the tangential lag must be the smaller");
}

#[test]
fn accumulation_stops_tangential_relief_so_force_builds() {
    let cfg = SoilConfig::default();
    let phi = phi_aligned(&cfg);
    let (v, depth, time_s) = (0.1, 0.2, 10.0);
    let start = [2.9, GROUND - depth];
    // Reference: the same drag with a bucket that never fills noticeably (λ ≈ 1).
    let jd47 = Machine::jd47();
    let big = jd47.with_bucket(henre_soil::BucketGeometry { capacity_m3: 2.0, ..jd47.bucket }).unwrap();
    let mut soil_ref = Soil::new(&cfg, &big).unwrap();
    let r = line(&mut soil_ref, start, [-v, 0.0], 0.0, phi, 2.0, DT);
    let f_ref = r.last().unwrap().w.soil.f_r_n;
    let k_v_t = cfg.impedance.stiffness_n_per_m * v * cfg.impedance.t_rt_s;
    assert!(f_ref > 0.95 * k_v_t && f_ref < 1.5 * k_v_t, "empty drag {f_ref} N vs k·v·T_rt = {k_v_t} N");

    // Forward (−e_t, teeth first): the bucket fills, λ → 0, the force builds.
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let s = line(&mut soil, start, [-v, 0.0], 0.0, phi, time_s, DT);
    let full = s.iter().position(|x| x.v_load >= bucket().capacity_m3).expect("bucket fills");
    let at_full = s[full].w.soil.f_r_n;
    assert!(at_full > 3.0 * f_ref, "force when full {at_full} N vs empty {f_ref} N");
    assert_eq!(s[full + 1].w.lambda, 0.0);
    // With λ = 0 the centre stops tangentially: the force rises at k·v.
    let k1 = full + 100;
    let k2 = full + 600;
    let slope = (s[k2].w.soil.f_r_n - s[k1].w.soil.f_r_n) / (s[k2].t - s[k1].t);
    let expect = cfg.impedance.stiffness_n_per_m * v;
    assert!((slope - expect).abs() < 0.02 * expect, "slope {slope} N/s vs k·v = {expect} N/s");
    // Beyond capacity no more soil enters: it is pushed.
    assert!((soil.bucket_m3() - bucket().capacity_m3).abs() < 1e-15);

    // Backwards (+e_t): λ stays 1, the force stays at the empty level although the bucket fills.
    let mut soil_b = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let b = line(&mut soil_b, [1.2, GROUND - depth], [v, 0.0], 0.0, phi, time_s, DT);
    assert!(soil_b.bucket_m3() >= bucket().capacity_m3 - 1e-15);
    let worst = b.iter().map(|x| x.w.soil.f_r_n.abs()).fold(0.0, f64::max);
    assert!(worst < 1.1 * f_ref, "backward drag {worst} N vs {f_ref} N");
    assert!(b.iter().all(|x| x.w.lambda == 1.0));
}

/// Work by the soil on a tip moved round closed loops through the soil, starting and ending
/// out of it, is ≤ 0, with the power taken at the sample (the plant's explicit convention) —
/// for several postures, speeds and with the bucket angle moving too.
#[test]
fn no_energy_from_nothing_on_closed_loops() {
    let cfg = SoilConfig::default();
    for (phi0, radius, period, dphi) in
        [(2.0, 0.15, 2.0, 0.0), (2.72, 0.2, 1.0, 0.3), (1.2, 0.1, 0.5, 0.5), (2.4, 0.25, 3.0, 0.2)]
    {
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let w = std::f64::consts::TAU / period;
        // A circle centred at the ground surface: the lower half is in the soil.
        let centre = [2.0, GROUND];
        let s = path(
            &mut soil,
            |t| {
                let a = w * t;
                TipKinematics::new(
                    [0.0, centre[0] + radius * a.cos(), centre[1] + radius * a.sin(), phi0 + dphi * a.sin()],
                    [0.0, -radius * w * a.sin(), radius * w * a.cos(), dphi * w * a.cos()],
                )
            },
            3.0 * period,
            DT,
        );
        let work_soil = work(&s, DT, |x| x.soil);
        let dissipated: f64 = s.iter().map(|x| x.w.soil.power_w(&x.tip).abs() * DT).sum();
        assert!(s.iter().any(|x| x.w.in_soil));
        assert!(work_soil < 0.0, "phi {phi0}: soil did {work_soil} J of work on the bucket");
        assert!(work_soil < -0.5 * dissipated, "phi {phi0}: mostly dissipative ({work_soil} of {dissipated} J)");
    }
}

/// A tip held still in the soil is never pushed: the force only decays once it stops.
#[test]
fn held_still_the_force_only_decays() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let phi = 2.0;
    let s = line(&mut soil, [2.0, GROUND - 1e-3], [-0.05, -0.1], 0.0, phi, 1.5, DT);
    let end = s.last().unwrap().tip.pose;
    let f0 = s.last().unwrap().w.soil.planar_force_n();
    assert!(f0 > 200.0, "loaded {f0} N");
    let held = TipKinematics::new(end, [0.0; 4]);
    let mut prev = f64::INFINITY;
    for _ in 0..3000 {
        let f = soil.step(&held, DT).soil.planar_force_n();
        assert!(f <= prev + 1e-9, "force grew on a still tip: {f} N after {prev} N");
        prev = f;
    }
    assert!(prev < 0.01 * f0, "after 10 T_rn the force is gone ({prev} N of {f0} N)");
}

/// A free point mass (30 kg, the bucket alone) in the soil under the soil force only: released
/// loaded, its energy (kinetic + soil spring) never grows; released relaxed, it stays at rest.
/// At the 1 ms plant step and at a 0.1 ms substep.
#[test]
fn free_mass_in_soil_is_stable_at_1ms_and_substep() {
    let cfg = SoilConfig::default();
    let k = cfg.impedance.stiffness_n_per_m;
    let m = 30.0;
    let phi = 2.0;
    for dt in [1e-3, 1e-4] {
        for hold_s in [0.0, 3.0] {
            let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
            // Load the soil: a quick 4 cm push down and sideways from 10 cm deep.
            let load = line(&mut soil, [2.0, GROUND - 0.1], [0.2, -0.2], 0.0, phi, 0.2, dt);
            let mut p = [load.last().unwrap().tip.pose[1], load.last().unwrap().tip.pose[2]];
            let held = TipKinematics::new([0.0, p[0], p[1], phi], [0.0; 4]);
            for _ in 0..(hold_s / dt) as usize {
                soil.step(&held, dt);
            }
            let energy = |soil: &Soil, p: [f64; 2], v: [f64; 2]| {
                let c = soil.stiffness_centre().map_or([p[0], p[1]], |c| [c.r_m, c.z_m]);
                0.5 * m * (v[0] * v[0] + v[1] * v[1]) + 0.5 * k * ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2))
            };
            let mut v = [0.0f64; 2];
            let e0 = energy(&soil, p, v);
            let mut e_max: f64 = e0;
            let mut v_max: f64 = 0.0;
            for _ in 0..(2.0 / dt) as usize {
                let w = soil.step(&TipKinematics::new([0.0, p[0], p[1], phi], [0.0, v[0], v[1], 0.0]), dt).total();
                v = [v[0] + w.f_r_n / m * dt, v[1] + w.f_z_n / m * dt];
                p = [p[0] + v[0] * dt, p[1] + v[1] * dt];
                e_max = e_max.max(energy(&soil, p, v));
                v_max = v_max.max(v[0].hypot(v[1]));
                assert!(v[0].is_finite() && v[1].is_finite());
            }
            if hold_s > 0.0 {
                assert!(v_max < 1e-3, "dt {dt}: a relaxed, still bucket was pushed to {v_max} m/s");
            } else {
                assert!(e0 > 1.0, "loaded with {e0} J");
                assert!(e_max <= 1.02 * e0, "dt {dt}: energy grew from {e0} J to {e_max} J");
                let e_end = energy(&soil, p, v);
                assert!(e_end < 0.05 * e0, "dt {dt}: {e_end} J of {e0} J left after 2 s");
            }
        }
    }
}

/// The same drag (with shear-offs and filling) at the 1 ms step and at a 0.1 ms substep gives
/// the same forces and fill: the model converges, it does not depend on the step.
#[test]
fn step_size_consistency() {
    let cfg = SoilConfig::default();
    let run = |dt: f64| {
        let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
        let s = line(&mut soil, [2.8, GROUND - 0.05], [-0.2, -0.05], 0.0, 2.0, 3.0, dt);
        let mean = s.iter().map(|x| x.w.total().planar_force_n()).sum::<f64>() / s.len() as f64;
        (mean, soil.bucket_m3(), soil.removed_m3())
    };
    let (f1, v1, r1) = run(1e-3);
    let (f2, v2, r2) = run(1e-4);
    assert!((f1 - f2).abs() < 0.03 * f2, "mean force {f1} N at 1 ms vs {f2} N at 0.1 ms");
    assert!((v1 - v2).abs() < 0.01 * v2, "fill {v1} vs {v2} m³");
    assert!((r1 - r2).abs() < 0.01 * r2);
}

/// Swinging a buried bucket meets sideways resistance (ours: damping only, so it only
/// dissipates), and swinging out of the trench sector leaves the soil.
#[test]
fn swinging_in_the_soil_resists_and_leaving_the_sector_ends_the_pass() {
    let cfg = SoilConfig::default();
    let mut soil = Soil::new(&cfg, &Machine::jd47()).unwrap();
    let r = 2.0;
    let omega = 0.2; // rad/s → v_θ = r·ω
    let s =
        path(&mut soil, |t| TipKinematics::new([omega * t, r, GROUND - 0.2, 2.0], [r * omega, 0.0, 0.0, 0.0]), 2.0, DT);
    let inside: Vec<_> = s.iter().filter(|x| x.tip.pose[0] <= cfg.ground.trench_half_angle_rad).collect();
    assert!(inside.iter().skip(1).all(|x| x.w.in_soil && x.w.soil.f_swing_n < 0.0));
    assert!(inside.iter().all(|x| x.w.soil.power_w(&x.tip) <= 1e-12));
    let outside = s.iter().filter(|x| x.tip.pose[0] > cfg.ground.trench_half_angle_rad + 1e-9);
    assert!(
        outside.clone().count() > 100
            && outside.into_iter().all(|x| !x.w.in_soil && x.w.soil == henre_soil::Wrench::ZERO)
    );
}
