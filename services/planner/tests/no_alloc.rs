//! Zero heap allocations per `Planner::step` after construction (counting allocator on this
//! test's thread), over synchronisation, tracking, the workspace edge, rate mode and faults.

mod common;

use common::{PHI, command, frame_at};
use henre_machine::Machine;
use henre_planner::{FixtureConfig, IkMethod, ObjectFixture, Planner, PlannerConfig, TrenchFixture};
use henre_shared_types::{MotionMode, haptic_flags};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn step_allocates_nothing() {
    let m = Machine::jd47();
    for ik in [IkMethod::Gradient, IkMethod::ClosedForm] {
        // shaping, fixtures and the force estimate on (pressures in the frame)
        let cfg = PlannerConfig {
            ik,
            fixtures: FixtureConfig {
                trench: Some(TrenchFixture {
                    floor_z_m: -0.1,
                    r_ref_m: 2.0,
                    grade: 0.05,
                    swing_rad: 0.0,
                    swing_half_width_rad: 0.5,
                }),
                objects: vec![ObjectFixture {
                    r_m: 2.4,
                    z_m: 0.0,
                    radius_m: 0.2,
                    swing_rad: 0.0,
                    swing_half_width_rad: 0.5,
                }],
            },
            ..PlannerConfig::default()
        };
        let mut p = Planner::new(&cfg, &m).unwrap();
        let mut f = frame_at(&m, 1.9, 0.4, PHI, 1);
        f.cap_pressure_pa = [0.0, 8e6, 6e6, 5e6];
        f.rod_pressure_pa = [0.0, 1e6, 2e6, 1e6];
        let mut bad = f;
        bad.position[1] = f64::NAN;
        let mut out = 0.0;
        let n = allocations_during(|| {
            for k in 0..3000u64 {
                let r = 1.9 + 1e-3 * k as f64 * 0.4; // runs out of the workspace at the end
                let mut h = command([0.0, r, 0.4, PHI], [0.0, 0.4, 0.0, 0.0], k > 10, k + 1);
                if k % 500 == 7 {
                    h.mode = MotionMode::Rate as u32;
                }
                if k % 700 == 9 {
                    h.task_velocity[2] = f64::NAN;
                }
                h.controller = (k % 3) as u32; // off, half, full
                if k % 2 == 0 {
                    h.flags |= haptic_flags::FORCE_FEEDFORWARD | haptic_flags::PASSIVITY;
                }
                h.task_position[2] -= 0.3e-3 * k as f64; // down through the trench fixture
                let frame = if k % 900 == 11 { &bad } else { &f };
                let (c, fb) = p.step(frame, &h);
                out += c.position[1] + fb.coupling_force[1];
            }
        });
        assert!(out.is_finite());
        assert_eq!(n, 0, "{ik:?}: {n} allocations in Planner::step");
        assert!(p.faults().total() > 0, "fault paths were exercised");
        assert!(p.trace().estimate_valid || p.estimator().faults().total() == 0);
    }
}
