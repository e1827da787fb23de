//! `ClosedLoop::step` (planner → supervisor → valve-io gate → hifi plant) allocates nothing per
//! tick after construction, with a task-space source and with a cylinder-space source — the
//! claim of the chain's module docs. Counted by a global allocator wrapper on this test's
//! thread only.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use henre_closed_loop::ClosedLoop;
use henre_closed_loop::scenario::{Controller, RegulatorChoice, ScenarioRequest, build};
use henre_machine::Machine;
use henre_sim_plant::{Fidelity, NoEnvironment};

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_counter_counts() {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
    ARMED.with(|a| a.set(false));
    drop(v);
    assert_eq!(COUNT.with(|c| c.get()), 1);
}

#[test]
fn closed_loop_step_never_allocates() {
    let m = Machine::jd47();
    for (name, reg) in [
        ("elbow", RegulatorChoice::Els),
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
        COUNT.with(|c| c.set(0));
        ARMED.with(|a| a.set(true));
        for _ in 0..3000 {
            cl.step(sc.source.as_mut(), &mut env);
        }
        ARMED.with(|a| a.set(false));
        let n = COUNT.with(|c| c.get());
        assert_eq!(n, 0, "{name}: {n} allocations in 3000 ticks");
        assert!(cl.ticks() == 3500 && cl.faults().supervisor == 0, "{name}");
    }
}
