//! Allocation counting for tests that check that per-frame calls do not allocate.
//!
//! A test binary installs the counting allocator with
//! `sinew_testsupport::count_allocations!();` at its top level, then measures a closure
//! with [`allocations_during`]. The count is per thread, so tests running in parallel do
//! not disturb each other.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting every allocation and reallocation of the calling
/// thread. Install it with [`count_allocations!`](crate::count_allocations).
pub struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// counter is a thread-local `Cell` that never allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Installs [`CountingAllocator`] as the global allocator of the test binary that calls it.
#[macro_export]
macro_rules! count_allocations {
    () => {
        #[global_allocator]
        static SINEW_COUNTING_ALLOCATOR: $crate::allocations::CountingAllocator =
            $crate::allocations::CountingAllocator;
    };
}

/// How many allocations (including reallocations) `f` made on this thread. Meaningful
/// only in a binary that installed the counter with
/// [`count_allocations!`](crate::count_allocations); elsewhere it returns 0.
pub fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(|c| c.get());
    f();
    ALLOCATIONS.with(|c| c.get()) - before
}
