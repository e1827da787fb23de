//! Small versions of `henre identify friction`: a short plan on the hifi plant with only the
//! Eq. 5.3 friction (Coulomb and Stribeck off) recovers the true parameters; the load cell
//! reading of the plant, reduced by `LoadCell::stick_frame_force`, is the true bucket force;
//! the pressure estimate follows the truth while digging.

use henre_force::{ArmJoint, IdentPlanConfig, SegmentConfig};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, PlantConfig};
use henre_study::identify::{WindowSource, compare_while_digging, fit, run_plan};

fn plant(effects: &str) -> PlantConfig {
    let mut p = PlantConfig::with_fidelity(Fidelity::Hifi);
    let mut e = p.effects().unwrap();
    e.apply_spec(effects).unwrap();
    p.set_effects(&e);
    p
}

#[test]
fn identification_recovers_the_plants_gravity_and_friction() {
    let m = Machine::jd47();
    // the default plan (535 s simulated, ≈ 5 s): fewer speeds do not separate b_v from b_q
    let plan = IdentPlanConfig::default();
    let run = run_plan(&m, &plant("friction=coulomb_n:0;stribeck_n:0"), &plan, 3).unwrap();
    let t = fit(&m, &run, WindowSource::Segmented, &SegmentConfig::default()).unwrap();
    let truth = &run.truth;
    for (fit, name) in [(&t.sequential, "sequential"), (&t.concurrent, "concurrent")] {
        for j in [ArmJoint::Bucket, ArmJoint::Stick, ArmJoint::Boom] {
            let (a, b) = (fit.joint(j), truth.joint(j));
            let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
            assert!(rel(a.gravity_cos_kgm, b.gravity_cos_kgm) < 0.02, "{name} {j:?} cos: {a:?} vs {b:?}");
            // b_v and b_q trade off against each other within the speed range; the friction
            // force at the plan's speeds is what must be right
            for v in [-0.08, -0.045, 0.045, 0.08] {
                let (fa, fb) = (a.friction().force_n(v), b.friction().force_n(v));
                // the boom, the most loaded DOF and the last of the sequential chain, to 35 %
                let tol = if j == ArmJoint::Boom { 0.35 } else { 0.25 };
                assert!(rel(fa, fb) < tol, "{name} {j:?} F_f({v}) {fa} vs {fb}");
            }
        }
    }
    // the fit explains the data at least as well as the truth (what is left is noise/dynamics)
    for i in 0..3 {
        assert!(
            t.mse_concurrent_n2[i] <= t.mse_truth_n2.unwrap()[i] * 1.01,
            "{:?} {:?}",
            t.mse_concurrent_n2,
            t.mse_truth_n2
        );
    }
}

#[test]
fn load_cell_is_the_truth_and_the_estimate_follows_it_while_digging() {
    let m = Machine::jd47();
    let p = plant("friction=coulomb_n:0;stribeck_n:0");
    let truth = henre_study::identify::plant_truth(&m, &p.effects().unwrap()).unwrap();
    let d = compare_while_digging(&m, &p, &truth, 5, 12.0, 0.05).unwrap();
    assert!(d.samples > 1000, "{}", d.samples);
    assert!(d.load_cell_along.relative_error < 0.05 && d.load_cell_across.relative_error < 0.1, "{d:?}");
    assert!(d.along_motion.correlation > 0.8 && d.along_motion.relative_error < 0.3, "{:?}", d.along_motion);
}
