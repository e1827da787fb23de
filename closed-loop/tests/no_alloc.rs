//! `ClosedLoop::step` (planner → supervisor → valve-io gate → hifi plant) allocates nothing per
//! tick after construction, with a task-space source and with a cylinder-space source — the
//! claim of the chain's module docs. Counted by a global allocator wrapper on this test's
//! thread only.

use henre_closed_loop::ClosedLoop;
use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, build};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, NoEnvironment};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn the_counter_counts() {
    assert!(henre_alloc_counter::counter_works());
}

#[test]
fn closed_loop_step_never_allocates() {
    let m = Machine::jd47();
    for (name, reg) in [
        ("elbow", RegulatorChoice::Els), // time-scaled path (the default)
        ("flow-low", RegulatorChoice::Els),
        ("boom-sine-cl", RegulatorChoice::HydroMech),
        ("direction-change", RegulatorChoice::Constant),
    ] {
        let req = ScenarioRequest::new(name, Fidelity::Hifi, Controller::PiLead, reg);
        let mut sc = build(&req, &m).unwrap();
        let mut cl = ClosedLoop::new(&sc.config, &m, 1).unwrap();
        let mut env = NoEnvironment;
        // a first stretch (engagement, first motion) outside the count, then 3 s counted
        for _ in 0..500 {
            cl.step(sc.source.as_mut(), &mut env);
        }
        let n = allocations_during(|| {
            for _ in 0..3000 {
                cl.step(sc.source.as_mut(), &mut env);
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 3000 ticks");
        assert!(cl.ticks() == 3500 && cl.faults().supervisor == 0, "{name}");
    }
}
