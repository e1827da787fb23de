//! The 1 kHz step allocates nothing (CONTRIBUTING: buffers are sized in `new`): a counting
//! global allocator around 1000 ticks of the reduced and the hifi plant, in free air and
//! against a wall. One test in this binary so no other test allocates meanwhile.

use henre_machine::Machine;
use henre_shared_types::PlantInputs;
use henre_sim_plant::{Environment, Fidelity, NoEnvironment, Plant, PlantConfig, StiffWall};

use henre_alloc_counter::allocations_during;

#[global_allocator]
static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;

#[test]
fn step_does_not_allocate() {
    assert!(henre_alloc_counter::counter_works());
    let m = Machine::jd47();
    let sched = henre_sim_plant::scenario::lookup("multi-step", &m).unwrap();
    let inputs: Vec<PlantInputs> = (0..1000).map(|k| sched.at(k as f64 * 1e-3)).collect();
    for fid in [Fidelity::Reduced, Fidelity::Hifi] {
        let mut p = Plant::new(&PlantConfig::with_fidelity(fid), &m, 1).unwrap();
        let pose = p.machine().forward(&p.state().joints, henre_machine::ControlPoint::Distal);
        let mut wall = StiffWall::wall(pose.r + 0.02);
        let mut free = NoEnvironment;
        for env in [&mut free as &mut dyn Environment, &mut wall] {
            let mut acc = 0.0;
            let n = allocations_during(|| {
                for i in &inputs {
                    acc += p.step(i, true, env).0.position[1];
                }
            });
            assert!(acc.is_finite());
            assert_eq!(n, 0, "{fid:?}: {n} allocations in 1000 steps");
        }
    }
}
