//! Test support for the "nothing on the 1 kHz cycle allocates" rule (CONTRIBUTING.md): a global
//! allocator that counts the allocations (and reallocations) made **on the calling thread** while
//! armed, so the test harness's own threads cannot disturb a count.
//!
//! Every crate's `tests/no_alloc.rs` installs it and measures a closure:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: henre_alloc_counter::CountingAllocator = henre_alloc_counter::CountingAllocator;
//!
//! let n = henre_alloc_counter::allocations_during(|| {
//!     planner.step(&frame, &command);
//! });
//! assert_eq!(n, 0);
//! ```
//!
//! Without the `#[global_allocator]` line nothing is counted (and [`allocations_during`] returns
//! 0 for everything): each test should first check that a `Vec` counts ([`counter_works`]).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting allocations on an armed thread.
pub struct CountingAllocator;

fn count_if_armed() {
    // `try_with`: the thread-locals may already be gone while a thread shuts down.
    if ARMED.try_with(|a| a.get()).unwrap_or(false) {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_if_armed();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_if_armed();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_if_armed();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations (and reallocations) made on this thread while `f` runs.
pub fn allocations_during(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    f();
    ARMED.with(|a| a.set(false));
    COUNT.with(|c| c.get())
}

/// Whether the counter is installed as the global allocator and counts: a boxed value must count.
pub fn counter_works() -> bool {
    allocations_during(|| drop(std::hint::black_box(Box::new(1u64)))) > 0
}
