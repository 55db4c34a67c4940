//! A global allocator that counts allocations per thread, for the tests that show a
//! hot path allocates nothing. Included with `#[path]` by the test crates that want
//! it (a crate has one global allocator, so it is not part of `common`).

use std::cell::Cell;

struct Counting;

thread_local! { static ALLOCS: Cell<u64> = const { Cell::new(0) }; }

unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        // `try_with`: the thread's counter may already be gone while it exits.
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        std::alloc::System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        std::alloc::System.dealloc(p, l)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made so far by this thread.
pub fn allocations() -> u64 {
    ALLOCS.with(|c| c.get())
}
