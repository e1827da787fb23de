//! The designed geometry reproduces the public facts of SPEC §1 and the thesis figures, and
//! makes the coordinated test paths of SPEC §4 reachable (numbers in machine/docs/geometry.md).

#![allow(clippy::needless_range_loop)]

use std::f64::consts::{FRAC_PI_2, PI};

use henre_machine::{ControlPoint, Machine, TaskPose};

const IN: f64 = 0.0254;

/// Extreme tip positions over a dense grid of the software joint range.
fn tip_extremes(m: &Machine) -> (f64, f64) {
    let l = m.limits;
    let (mut r_max, mut z_min) = (f64::NEG_INFINITY, f64::INFINITY);
    let n = 100;
    for i in 0..=n {
        for j in 0..=n {
            for k in 0..=40 {
                let q = [
                    0.0,
                    l.min[1] + (l.max[1] - l.min[1]) * i as f64 / n as f64,
                    l.min[2] + (l.max[2] - l.min[2]) * j as f64 / n as f64,
                    l.min[3] + (l.max[3] - l.min[3]) * k as f64 / 40.0,
                ];
                let p = m.forward(&q, ControlPoint::Distal);
                r_max = r_max.max(p.r);
                z_min = z_min.min(p.z);
            }
        }
    }
    (r_max, z_min)
}

#[test]
fn public_facts_reach_depth_swing_bucket() {
    let m = Machine::jd47();
    let (r_max, z_min) = tip_extremes(&m);
    // reach 114 in from the swing pivot (SPEC §1): within 2 %
    assert!((r_max / IN - 114.0).abs() < 0.02 * 114.0, "reach {} in", r_max / IN);
    assert!((r_max / IN - 112.4).abs() < 0.1, "documented reach 112.4 in, got {}", r_max / IN);
    // dig depth 7 ft 7 in with the boom pin 14 in above ground: within 2.5 %
    let depth = (-14.0 * IN - z_min) / IN;
    assert!((depth - 91.0).abs() < 0.025 * 91.0, "depth {depth} in");
    assert!((depth - 89.4).abs() < 0.1, "documented depth 89.4 in, got {depth}");
    // 180° swing arc and bucket rotation, set by the cylinder stops
    let (lo, hi) = m.joint_stops();
    let swing = (hi[0] - lo[0]).to_degrees();
    let bucket = (hi[3] - lo[3]).to_degrees();
    assert!((swing - 180.0).abs() < 1.0, "swing arc {swing} deg");
    assert!((bucket - 180.0).abs() < 2.0, "bucket rotation {bucket} deg");
    // software limits lie inside the stops
    for i in 0..4 {
        assert!(lo[i] < m.limits.min[i] && m.limits.max[i] < hi[i], "joint {i}: stops {lo:?} {hi:?}");
    }
}

#[test]
fn fig38_edge_is_where_the_thesis_draws_it() {
    // Fig. 3.8 shows the θ3max edge at r ≈ 240 cm, z ≈ 0.
    let m = Machine::jd47();
    let sol = m.constrained_inverse(&TaskPose::new(0.0, 3.0, 0.0, FRAC_PI_2), ControlPoint::Proximal).unwrap();
    assert_eq!(sol.region.name(), "R0+");
    assert!((sol.pose.r - 2.385).abs() < 0.005 && sol.pose.z.abs() < 1e-9, "{:?}", sol.pose);
}

fn elbow_and_arc() -> Vec<(f64, f64)> {
    let mut p = Vec::new();
    for i in 0..=200 {
        let s = i as f64 / 200.0;
        p.push((2.10, 0.60 - 0.40 * s)); // Elbow leg 1
        p.push((2.10 - 0.70 * s, 0.20)); // Elbow leg 2
        let a = s * FRAC_PI_2;
        p.push((1.70 + 0.40 * a.cos(), 0.20 + 0.40 * a.sin())); // Arc
    }
    p
}

#[test]
fn coordinated_test_paths_reachable_with_margin() {
    let m = Machine::jd47();
    let l = m.limits;
    let (mut s_min, mut s_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut margin = f64::INFINITY;
    for (r, z) in elbow_and_arc() {
        let q = m.inverse(&TaskPose::new(0.0, r, z, 0.0), ControlPoint::Proximal).unwrap();
        for i in 1..3 {
            margin = margin.min((q[i] - l.min[i]).min(l.max[i] - q[i]));
        }
        s_min = s_min.min(q[1] + q[2]);
        s_max = s_max.max(q[1] + q[2]);
        assert!(r >= l.r_min_m);
    }
    assert!(margin.to_degrees() > 5.0, "joint margin {} deg", margin.to_degrees());
    // φ feasible along both paths: θ4 = π + φ − (θ2 + θ3) within the bucket limits
    let phi_lo = l.min[3] - PI + s_max + 2.0 * PI;
    let phi_hi = l.max[3] - PI + s_min + 2.0 * PI;
    assert!((phi_lo.to_degrees() - 8.4).abs() < 0.1 && (phi_hi.to_degrees() - 132.6).abs() < 0.1, "{phi_lo} {phi_hi}");
    // and the constrained IK leaves every point of both paths untouched at φ = 70°
    for (r, z) in elbow_and_arc() {
        let target = TaskPose::new(0.0, r, z, 70f64.to_radians());
        let sol = m.constrained_inverse(&target, ControlPoint::Proximal).unwrap();
        assert_eq!(sol.active, 0, "({r}, {z}) limited: {}", sol.region.name());
        assert!((sol.pose.r - r).abs() < 1e-9 && (sol.pose.z - z).abs() < 1e-9);
        assert!((sol.pose.phi - target.phi).abs() < 1e-9);
    }
}

#[test]
fn gravity_parameters_match_table_5_2_cad() {
    let m = Machine::jd47();
    let g = m.gravity_parameters();
    let close = |a: f64, b: f64| (a - b).abs() < 0.01 * b.abs().max(1.0);
    assert!(close(g.bucket[0], 5.79) && close(g.bucket[1], 2.49), "{g:?}");
    assert!(close(g.stick[0], 45.2) && close(g.stick[1], 3.13), "{g:?}");
    assert!(close(g.boom[0], 115.0) && close(g.boom[1], 3.92), "{g:?}");
    let masses: Vec<f64> = m.links.iter().map(|l| l.mass_kg).collect();
    for (got, want) in masses[1..].iter().zip([80.0, 50.0, 30.0]) {
        assert!((got - want).abs() <= 0.12 * want, "mass {got} vs SPEC estimate {want}");
    }
}

#[test]
fn bucket_four_bar_stays_away_from_toggle() {
    // the documented worst transmission angle over the software range
    let m = Machine::jd47();
    let fb = m.bucket_linkage();
    let l = m.limits;
    let mut worst = f64::INFINITY;
    for i in 0..=400 {
        let t4 = l.min[3] + (l.max[3] - l.min[3]) * i as f64 / 400.0;
        let pins = fb.pins(t4).unwrap();
        let ang = |a: [f64; 2], o: [f64; 2], b: [f64; 2]| {
            let (u, v) = ([a[0] - o[0], a[1] - o[1]], [b[0] - o[0], b[1] - o[1]]);
            ((u[0] * v[1] - u[1] * v[0]).abs() / (u[0].hypot(u[1]) * v[0].hypot(v[1]))).asin()
        };
        worst = worst
            .min(ang(pins.e, pins.f, pins.h))
            .min(ang(pins.h, [0.0, 0.0], pins.g))
            .min(ang(pins.f, pins.h, pins.g));
    }
    eprintln!("worst transmission angle {:.1} deg", worst.to_degrees());
    assert!(worst.to_degrees() > 45.0, "worst transmission angle {} deg", worst.to_degrees());
}

#[test]
fn tip_force_at_12_mpa_is_of_the_published_order() {
    // SPEC §1: ≈ 5 kN at the bucket with boom and stick at 12 MPa. Digging pose: wrist 1.7 m
    // out, 0.5 m below the boom pin, bucket vertical; the largest horizontal pull towards the
    // tractor the weaker of boom and stick can hold with the other free.
    let m = Machine::jd47();
    let q = m.inverse(&TaskPose::new(0.0, 1.7, -0.5, FRAC_PI_2), ControlPoint::Distal).unwrap();
    let aj = m.actuator_jacobian(&q);
    let p = 12.0e6;
    let boom = m.cylinder(henre_machine::CylinderId::Boom);
    let stick = m.cylinder(henre_machine::CylinderId::Stick);
    let tau_boom = aj[1].abs() * boom.cap_area_m2.min(boom.rod_area_m2) * p;
    let tau_stick = aj[2].abs() * stick.cap_area_m2.min(stick.rod_area_m2) * p;
    // joint torque per unit horizontal tip force: column r of Jᵀ
    let j = m.jacobian(&q, ControlPoint::Distal);
    let t = j.joint_torques(&[0.0, 1.0, 0.0, 0.0]);
    let f = (tau_boom / t[1].abs()).min(tau_stick / t[2].abs());
    assert!(f > 2.5e3 && f < 12.0e3, "horizontal tip force {f} N");
}
