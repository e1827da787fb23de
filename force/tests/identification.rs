//! The LLS of §5.1.2 on synthetic identification data generated from known parameters along
//! the generated identification plan: exact data are recovered exactly; with measurement
//! noise the concurrent LLS never has a larger total residual than the sequential one, the
//! sequential errors grow from the bucket towards the base, and the concurrent gravity
//! parameters are at least as close to the truth.

use henre_force::{
    ArmJoint, ForceParams, FrictionParams, IdentPlan, IdentPlanConfig, IdentSample, LlsMethod, identify,
    parameter_table,
};
use henre_machine::Machine;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64Mcg;

fn truth(m: &Machine) -> ForceParams {
    // the sim-plant's default friction (boom values, others scaled by cap area)
    let boom = FrictionParams {
        bv_extend_ns_m: 2500.0,
        bv_retract_ns_m: 3500.0,
        bq_extend_ns2_m2: 1.5e4,
        bq_retract_ns2_m2: 2e4,
    };
    let a = |c| m.cylinder(c).cap_area_m2 / m.cylinder(henre_machine::CylinderId::Boom).cap_area_m2;
    ForceParams::from_machine(
        m,
        [boom, boom.scaled(a(henre_machine::CylinderId::Stick)), boom.scaled(a(henre_machine::CylinderId::Bucket))],
    )
}

/// Samples every 20 ms of every constant-speed window of the plan, F_hydr from the model plus
/// Gaussian noise of `sigma_n` on each cylinder force.
fn synthetic(m: &Machine, p: &ForceParams, plan: &IdentPlan, sigma_n: f64, seed: u64) -> Vec<IdentSample> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma_n.max(1e-300)).unwrap();
    let mut out = Vec::new();
    for w in plan.windows() {
        let mut t = w.t0_s;
        while t <= w.t1_s {
            let r = plan.reference(t);
            let q = m.joints_from_actuators(&r.position).unwrap();
            let jac = m.actuator_jacobian(&q);
            let g = p.gravity_torques(&q);
            let ff = p.friction_forces(&r.velocity);
            let mut f = [0.0; 4];
            for i in 1..4 {
                f[i] = g[i] / jac[i] + ff[i] + if sigma_n > 0.0 { noise.sample(&mut rng) } else { 0.0 };
            }
            out.push(IdentSample::new(m, w.joint, q, r.velocity, f));
            t += 0.02;
        }
    }
    out
}

fn plan(m: &Machine) -> IdentPlan {
    IdentPlan::new(m, &IdentPlanConfig::default()).unwrap()
}

#[test]
fn exact_data_are_recovered_by_both_methods() {
    let m = Machine::jd47();
    let p = truth(&m);
    let samples = synthetic(&m, &p, &plan(&m), 0.0, 1);
    for method in [LlsMethod::Sequential, LlsMethod::Concurrent] {
        let id = identify(&samples, method).unwrap();
        assert!(id.unidentified.is_empty(), "{:?}", id.unidentified);
        for j in ArmJoint::ALL {
            let (a, b) = (id.params.joint(j).to_vector(), p.joint(j).to_vector());
            for k in 0..6 {
                assert!((a[k] - b[k]).abs() < 1e-6 * (1.0 + b[k].abs()), "{method:?} {j:?} {k}: {a:?} vs {b:?}");
            }
        }
        assert!(id.mse_n2.iter().all(|e| *e < 1e-12), "{:?}", id.mse_n2);
    }
}

fn gravity_error(id: &henre_force::Identification, p: &ForceParams) -> [f64; 3] {
    core::array::from_fn(|i| {
        let j = ArmJoint::ALL[i];
        let (a, b) = (id.params.joint(j), p.joint(j));
        (a.gravity_cos_kgm - b.gravity_cos_kgm).hypot(a.gravity_sin_kgm - b.gravity_sin_kgm)
    })
}

/// Only the bucket data are disturbed (noise and an unmodelled 100 N offset, like a Coulomb
/// force); the stick and boom data are exact. The sequential LLS carries the bucket's error into
/// the stick and on into the boom (Eq. 5.25, 5.32 subtract the estimated distal gravity), so their
/// exact data are no longer fitted exactly; the concurrent LLS, which sees the bucket's gravity
/// terms in the stick and boom rows too, stays closer for every joint.
#[test]
fn sequential_errors_propagate_towards_the_base_and_concurrent_does_better() {
    let m = Machine::jd47();
    let p = truth(&m);
    let pl = plan(&m);
    for seed in 0..4 {
        let mut samples = synthetic(&m, &p, &pl, 0.0, seed);
        let noisy = synthetic(&m, &p, &pl, 300.0, seed);
        for (s, n) in samples.iter_mut().zip(&noisy) {
            if s.joint == ArmJoint::Bucket {
                *s = *n;
                s.hydraulic_force_n[3] += 100.0;
            }
        }
        let s = identify(&samples, LlsMethod::Sequential).unwrap();
        let c = identify(&samples, LlsMethod::Concurrent).unwrap();
        let (es, ec) = (gravity_error(&s, &p), gravity_error(&c, &p));
        // the bucket's error reaches the stick and the boom, whose own data are exact
        assert!(es[2] > 0.2 && es[1] > 0.1 && es[0] > 0.2, "seed {seed}: {es:?}");
        assert!(s.mse_n2[0] > 10.0 && s.mse_n2[1] > 10.0, "seed {seed}: {:?}", s.mse_n2);
        // concurrent: smaller gravity errors on every joint, smaller total residual
        for k in 0..3 {
            assert!(ec[k] < 0.7 * es[k], "seed {seed} joint {k}: concurrent {ec:?} vs sequential {es:?}");
        }
        assert!(c.torque_sse <= s.torque_sse * (1.0 + 1e-12), "seed {seed}");
    }
}

/// Noise on every cylinder force (300 N): both methods stay near the truth (gravity within
/// 1 kg·m, i.e. ≲ 1 % of the boom and stick terms), and the concurrent total residual is never
/// larger (it minimises it over the same parameters).
#[test]
fn noisy_data_stay_near_the_truth_and_concurrent_residual_is_not_larger() {
    let m = Machine::jd47();
    let p = truth(&m);
    let pl = plan(&m);
    for seed in 10..13 {
        let samples = synthetic(&m, &p, &pl, 300.0, seed);
        let s = identify(&samples, LlsMethod::Sequential).unwrap();
        let c = identify(&samples, LlsMethod::Concurrent).unwrap();
        assert!(c.torque_sse <= s.torque_sse * (1.0 + 1e-12), "seed {seed}");
        for id in [&s, &c] {
            let e = gravity_error(id, &p);
            assert!(e.iter().all(|x| *x < 1.0), "{:?} seed {seed}: {e:?}", id.method);
            // the MSE is the noise variance (300² N²) within a few percent
            assert!(id.mse_n2.iter().all(|x| (x / 9.0e4 - 1.0).abs() < 0.06), "{:?}", id.mse_n2);
        }
        assert_eq!(s.samples, c.samples);
    }
    // Table 5.2 layout: 18 rows, bucket first, friction in kN
    let samples = synthetic(&m, &p, &pl, 300.0, 1);
    let s = identify(&samples, LlsMethod::Sequential).unwrap();
    let c = identify(&samples, LlsMethod::Concurrent).unwrap();
    let table = parameter_table(&s.params, &c.params, Some(&p));
    assert_eq!(table.len(), 18);
    assert_eq!(table[0].name, "m4 l4 cos γ4");
    assert_eq!(table[2].unit, "kN·s/m");
    assert!((table[2].truth.unwrap() - p.bucket.bv_extend_ns_m * 1e-3).abs() < 1e-12);
}

#[test]
fn missing_direction_is_reported_not_invented() {
    let m = Machine::jd47();
    let p = truth(&m);
    let samples: Vec<IdentSample> = synthetic(&m, &p, &plan(&m), 0.0, 1)
        .into_iter()
        .filter(|s| !(s.joint == ArmJoint::Stick && s.actuator_rates[2] < 0.0))
        .collect();
    let id = identify(&samples, LlsMethod::Sequential).unwrap();
    assert!(id.unidentified.contains(&"stick.bv_retract_ns_m".to_string()), "{:?}", id.unidentified);
    assert_eq!(id.params.stick.bv_retract_ns_m, 0.0);
    // the rest is still exact
    assert!((id.params.stick.gravity_cos_kgm - p.stick.gravity_cos_kgm).abs() < 1e-6);
    // too few samples is an error naming the joint
    let few: Vec<IdentSample> = samples.iter().filter(|s| s.joint != ArmJoint::Boom).copied().collect();
    let err = identify(&few, LlsMethod::Concurrent).unwrap_err().to_string();
    assert!(err.contains("boom"), "{err}");
}
