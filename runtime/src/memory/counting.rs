//! [`CountingAllocator`]: the instrument behind the no-allocation proofs and the allocation
//! census — it counts calls into the allocator it wraps while armed.
//!
//! Arming is process-wide, not per thread: tract runs on the engine's worker threads, so a
//! thread-local flag would be blind exactly where the allocations are. The proofs run it in
//! test binaries with one test each (no harness threads), so everything counted is the
//! frame path's.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Forwards every call to `A` unchanged, counting them while [`armed`](CountingAllocator::arm).
/// As upstream of [`FixedMemory`](super::FixedMemory) it counts what reaches the system
/// allocator; installed on its own it counts every allocation.
#[derive(Debug, Default)]
pub struct CountingAllocator<A = System> {
    inner: A,
}

/// Calls counted since the last [`CountingAllocator::arm`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AllocCounts {
    /// `alloc`, `alloc_zeroed` and `realloc` calls.
    pub allocs: u64,
    /// `dealloc` calls.
    pub frees: u64,
    /// Bytes requested by those allocations.
    pub bytes: u64,
}

static ARMED: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
static FREES: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

impl<A> CountingAllocator<A> {
    /// Over `inner`.
    pub const fn new(inner: A) -> Self {
        Self { inner }
    }
}

/// The counters are process-wide, shared by every `CountingAllocator`; they are reached
/// through the plain name (`CountingAllocator::arm()`).
impl CountingAllocator<System> {
    /// Over the system allocator.
    pub const fn system() -> Self {
        Self { inner: System }
    }

    /// Starts counting from zero (all threads).
    pub fn arm() {
        ALLOCS.store(0, Ordering::SeqCst);
        FREES.store(0, Ordering::SeqCst);
        BYTES.store(0, Ordering::SeqCst);
        ARMED.store(true, Ordering::SeqCst);
    }

    /// Stops counting; returns the counts since [`arm`](Self::arm).
    pub fn disarm() -> AllocCounts {
        ARMED.store(false, Ordering::SeqCst);
        Self::counts()
    }

    /// The counts so far, armed or not.
    pub fn counts() -> AllocCounts {
        AllocCounts {
            allocs: ALLOCS.load(Ordering::SeqCst),
            frees: FREES.load(Ordering::SeqCst),
            bytes: BYTES.load(Ordering::SeqCst),
        }
    }
}

fn count_alloc(size: usize) {
    if ARMED.load(Ordering::Relaxed) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(size as u64, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to `inner`.
unsafe impl<A: GlobalAlloc> GlobalAlloc for CountingAllocator<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_alloc(layout.size());
        // SAFETY: forwarded unchanged.
        unsafe { self.inner.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_alloc(layout.size());
        // SAFETY: forwarded unchanged.
        unsafe { self.inner.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if ARMED.load(Ordering::Relaxed) {
            FREES.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged.
        unsafe { self.inner.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_alloc(new_size);
        // SAFETY: forwarded unchanged.
        unsafe { self.inner.realloc(ptr, layout, new_size) }
    }
}
