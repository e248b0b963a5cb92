//! Fixed memory (design §8): after init, the frame path makes no call into the system
//! allocator — not in our code, not inside tract.
//!
//! tract allocates a fresh output tensor for every op on every run. [`FixedMemory`], a
//! global allocator, serves the allocations of frame-path threads — threads inside a
//! [`FixedScope`]: the engine's two workers, and the caller's thread during
//! `Engine::process` — from one arena that [`reserve`] sets aside (and pre-faults) at init.
//! Every other thread keeps the system allocator, so unrelated work cannot fill the arena.
//! The engine runs warm-up frames inside `Engine::new`; they carve the blocks a frame needs,
//! and from then on every request finds a block the previous frame gave back ([`stats`]
//! shows the high-water mark). A request the arena cannot hold is served by the
//! system allocator *and counted* ([`MemoryStats::overflow_allocations`]); the engine turns
//! such a frame into [`EngineError::FixedMemoryExhausted`](crate::EngineError) — nothing falls
//! back silently.
//!
//! ```no_run
//! use dfinenet_runtime::memory::FixedMemory;
//! #[global_allocator]
//! static ALLOC: FixedMemory = FixedMemory::system();
//! ```
//!
//! [`CountingAllocator`] is the instrument the proofs use, as `FixedMemory`'s upstream.

mod counting;
mod pool;
mod size_class;

pub use counting::{AllocCounts, CountingAllocator};
pub use pool::FixedMemory;

use pool::POOL;

/// Budget the engine reserves unless told otherwise: several times what the shipped model's
/// warm-up carves (the census in `docs/fixed-memory.md`), leaving room for a second engine.
pub const DEFAULT_BUDGET_BYTES: usize = dfinenet_abi::DFN_DEFAULT_MEMORY_BUDGET as usize;

/// The pool's footprint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryStats {
    /// A [`FixedMemory`] is this process's global allocator.
    pub installed: bool,
    /// Size of the arena reserved at init (0: none).
    pub reserved_bytes: usize,
    /// Bytes of the arena carved into blocks so far: the high-water mark. Constant after
    /// warm-up when every frame finds its blocks on the free lists.
    pub high_water_bytes: usize,
    /// Bytes in blocks handed out now.
    pub in_use_bytes: usize,
    /// Most bytes handed out at once.
    pub peak_in_use_bytes: usize,
    /// Allocations served from the arena since it was reserved.
    pub pool_allocations: u64,
    /// Allocations the arena could not hold (served by the system allocator, counted so the
    /// engine can fail the frame).
    pub overflow_allocations: u64,
}

/// Why [`reserve`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MemoryError {
    /// The global allocator is not [`FixedMemory`].
    #[error(
        "fixed memory requested, but this binary's global allocator is not dfinenet_runtime::memory::FixedMemory \
         (install it with #[global_allocator], or configure the engine for the system allocator)"
    )]
    NotInstalled,
    /// An arena already exists and is smaller than asked (the first reservation fixes it).
    #[error(
        "fixed memory is already reserved with {reserved_bytes} bytes and {requested_bytes} were asked for: the arena \
         is one per process and sized by the first engine; ask for the larger budget in the first engine's config \
         (memory_budget_bytes), or ask for at most {reserved_bytes} bytes to share the existing arena"
    )]
    AlreadyReserved {
        /// The existing arena.
        reserved_bytes: usize,
        /// What was asked for.
        requested_bytes: usize,
    },
    /// The system allocator could not provide the arena.
    #[error("could not reserve {requested_bytes} bytes of fixed memory")]
    ReserveFailed {
        /// What was asked for.
        requested_bytes: usize,
    },
}

/// Reserves (and pre-faults) `budget_bytes` for the pool; from its return on, threads in a
/// [`FixedScope`] allocate from there. Idempotent: a later call succeeds if the arena is at least
/// `budget_bytes` (several engines share one pool).
///
/// # Errors
/// [`MemoryError`]: not installed, an existing smaller arena, or no memory.
pub fn reserve(budget_bytes: usize) -> Result<MemoryStats, MemoryError> {
    let before = POOL.stats();
    if before.reserved_bytes > 0 {
        return if before.reserved_bytes >= budget_bytes {
            Ok(before)
        } else {
            Err(MemoryError::AlreadyReserved { reserved_bytes: before.reserved_bytes, requested_bytes: budget_bytes })
        };
    }
    POOL.request(budget_bytes.max(1));
    // The arena is created by the installed allocator on its next call: make one.
    drop(std::hint::black_box(Box::new(0u64)));
    let after = POOL.stats();
    if after.reserved_bytes > 0 {
        log::info!("fixed memory: {} MiB reserved and pre-faulted", after.reserved_bytes >> 20);
        Ok(after)
    } else {
        POOL.request(0);
        Err(if after.installed {
            MemoryError::ReserveFailed { requested_bytes: budget_bytes }
        } else {
            MemoryError::NotInstalled
        })
    }
}

/// The pool's footprint now. Real time: no allocation, bounded.
pub fn stats() -> MemoryStats {
    POOL.stats()
}

/// Allocations the arena could not hold so far (cheap: one atomic load).
pub fn overflow_count() -> u64 {
    POOL.overflows()
}

/// While alive, this thread's allocations come from the fixed arena (once reserved).
/// The engine enters one on each worker and for the duration of `Engine::process`; a
/// service loop enters one for its whole life. Nested scopes restore the outer state.
#[derive(Debug)]
#[must_use = "the scope ends when this guard is dropped"]
pub struct FixedScope {
    was_fixed: bool,
    /// Thread-bound: dropping it on another thread would change that thread's state.
    _not_send: std::marker::PhantomData<*const ()>,
}

impl FixedScope {
    /// Enters the scope on this thread. Real time: no allocation, bounded.
    pub fn enter() -> Self {
        Self { was_fixed: pool::set_fixed(true), _not_send: std::marker::PhantomData }
    }

    /// Enters the scope on this thread with the lane of `lease` (an engine worker's).
    pub(crate) fn enter_leased(lease: LaneId) -> Self {
        pool::set_lane(lease.0);
        Self::enter()
    }
}

/// A lane of the pool, leased for the life of one engine worker thread: blocks freed on a lane
/// stay on it, and a released lane goes to the next worker spawned, so building engine after
/// engine reuses the blocks the last one carved (see `pool.rs`). Dropped after the thread ended.
#[derive(Debug)]
pub(crate) struct LaneLease(usize);

/// The lane of a [`LaneLease`], to hand to the thread that uses it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaneId(usize);

impl LaneLease {
    /// Takes the lane released longest ago, or a fresh one. No allocation.
    pub fn acquire() -> Self {
        Self(POOL.acquire_lane())
    }

    /// The lane, for [`FixedScope::enter_leased`] on the worker thread.
    pub fn id(&self) -> LaneId {
        LaneId(self.0)
    }
}

impl Drop for LaneLease {
    fn drop(&mut self) {
        POOL.release_lane(self.0);
    }
}

impl Drop for FixedScope {
    fn drop(&mut self) {
        pool::set_fixed(self.was_fixed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // This unit-test binary keeps the system allocator: asking for fixed memory must say so.
    #[test]
    fn reserving_without_the_allocator_installed_is_a_clear_error() {
        let err = reserve(1 << 20).unwrap_err();
        assert_eq!(err, MemoryError::NotInstalled);
        assert!(err.to_string().contains("#[global_allocator]"), "{err}");
        assert_eq!(stats().reserved_bytes, 0);
        let _scope = FixedScope::enter();
        drop(vec![0u8; 1024]); // allocations in a scope still work: nothing to serve them from the arena
        assert_eq!(overflow_count(), 0);
    }
}
