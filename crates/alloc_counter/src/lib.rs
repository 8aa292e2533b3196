//! A global allocator that counts allocations, for tests that prove a hot path
//! allocates nothing after set-up. Each test binary installs it once:
//!
//! ```text
//! #[global_allocator]
//! static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;
//!
//! let (_, n) = alloc_counter::count(|| hot_path());
//! assert_eq!(n, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Per thread: the test harness' own threads allocate while a test runs
    // (measured: a CI run counted 4 allocations on a hot path that makes
    // none), and a hot path runs on the thread that measures it. A const
    // initialiser and no destructor: reading it never allocates.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    // During the thread's teardown the slot may be gone: nothing to count then.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

/// Forwards to the system allocator and counts `alloc` and `realloc` calls
/// per thread.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator, which
// upholds the GlobalAlloc contract; the counter is a side effect only.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: the caller's layout is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr came from System.alloc (through this allocator) with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations so far on the calling thread.
pub fn allocations() -> usize {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// Runs `f` and returns its result with the number of allocations it made on
/// this thread. Only meaningful when [`CountingAllocator`] is the global
/// allocator; other threads' allocations are not counted.
pub fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = allocations();
    let r = f();
    (r, allocations() - before)
}
