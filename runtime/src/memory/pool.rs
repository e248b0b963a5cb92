//! The fixed pool behind [`FixedMemory`]: one arena reserved at init, carved into
//! size-class blocks on first use and recycled through per-class free lists for ever after.
//!
//! Why this shape (design §8a): tract allocates a fresh tensor for every op on every run,
//! and some of its caches and per-thread buffers outlive a frame, so a reset-per-frame arena
//! would dangle. A never-returning size-class pool needs no knowledge of lifetimes: from the
//! second frame on, every request finds the block the previous frame freed. Every operation
//! is O(1): a class computation, a pop or push under a spin lock held for a few instructions.
//!
//! Free lists are kept per *lane*: each frame-path thread gets its own lane on its first
//! [`FixedScope`](super::FixedScope), and a freed block joins the freeing thread's lane. The
//! engine's two workers run concurrently, so with shared lists the number of blocks of a
//! class alive at once would depend on how the two interleave — and a rare interleaving
//! would carve new blocks thousands of frames later (measured: +26 KB between frame 1 000 and
//! 10 000 on the fixture graphs). Each worker's own sequence is the same every frame, so with
//! a lane each the blocks carved during warm-up are all it ever needs. Lanes never take
//! each other's blocks, so once an engine is warmed up, nothing another thread does can make
//! its frames run out (blocks keep their lane and class for ever; that is the price).
//!
//! Engines come and go (a camera reconfiguration, a rebuild after a poisoned handle), so
//! lanes are *leased*: an engine's worker holds a [`LaneLease`](super::LaneLease) taken when
//! it is spawned and given back after its thread has ended — having dropped its graph state
//! on its own thread, so every block it carved is back on its lane's lists. The next worker
//! takes the lane released longest ago (first in, first out: a new engine's depth worker gets
//! the last engine's depth lane) and finds its blocks there instead of carving new ones.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, UnsafeCell};
use std::ptr;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use super::size_class::{block_align, block_size, class_of, CLASSES};
use super::MemoryStats;

/// A global allocator that serves the allocations of frame-path threads (those inside a
/// [`FixedScope`](super::FixedScope): the engine's workers, a thread inside
/// `Engine::process`) from a fixed arena once [`reserve`](super::reserve) has been called,
/// and forwards everything else to `A` (the system allocator by default): other threads,
/// requests before the reservation, requests the arena cannot hold (counted as overflow).
/// Frees go back to whoever owns the address, whichever thread frees.
///
/// Install it in a binary (or a static library) with
/// `#[global_allocator] static ALLOC: FixedMemory = FixedMemory::system();`.
/// There is one pool per process, whatever the number of `FixedMemory` values.
#[derive(Debug, Default)]
pub struct FixedMemory<A = System> {
    upstream: A,
}

impl FixedMemory<System> {
    /// Over the system allocator.
    pub const fn system() -> Self {
        Self { upstream: System }
    }
}

impl<A> FixedMemory<A> {
    /// Over `upstream`, which provides the arena and serves what the pool does not
    /// (a counting allocator in the proofs).
    pub const fn new(upstream: A) -> Self {
        Self { upstream }
    }
}

/// A free block's first word: the next free block of its class.
struct FreeBlock {
    next: *mut FreeBlock,
}

/// What the lock protects.
struct Inner {
    /// Next uncarved byte of the arena.
    bump: usize,
    /// Free lists, one per lane and size class.
    free: [[*mut FreeBlock; CLASSES]; LANES],
    in_use: usize,
    peak_in_use: usize,
    served: u64,
    lanes: Lanes,
}

/// Which lanes are handed out: fresh ones in order, then released ones first in, first out.
struct Lanes {
    /// Lanes 1..next_fresh have been handed out at least once.
    next_fresh: usize,
    /// Released lanes, oldest first: `released[head..head + len]` modulo LANES.
    released: [usize; LANES],
    head: usize,
    len: usize,
    /// Round-robin counter once every lane is taken (lanes are then shared).
    shared: usize,
}

impl Lanes {
    const fn new() -> Self {
        Self { next_fresh: 1, released: [0; LANES], head: 0, len: 0, shared: 0 }
    }

    fn acquire(&mut self) -> usize {
        if self.len > 0 {
            let lane = self.released.get(self.head).copied().unwrap_or(1);
            self.head = (self.head + 1) % LANES;
            self.len -= 1;
            return lane;
        }
        if self.next_fresh < LANES {
            self.next_fresh += 1;
            return self.next_fresh - 1;
        }
        self.shared += 1;
        1 + self.shared % (LANES - 1)
    }

    fn release(&mut self, lane: usize) {
        let queued = (0..self.len).any(|i| self.released.get((self.head + i) % LANES) == Some(&lane));
        if lane == 0 || lane >= LANES || queued || self.len == LANES {
            return;
        }
        if let Some(slot) = self.released.get_mut((self.head + self.len) % LANES) {
            *slot = lane;
            self.len += 1;
        }
    }
}

pub(super) struct Pool {
    lock: AtomicBool,
    inner: UnsafeCell<Inner>,
    /// Arena bounds; zero until reserved. Read without the lock to tell pool blocks from
    /// upstream blocks on free.
    base: AtomicUsize,
    end: AtomicUsize,
    /// Budget asked for by `reserve`, picked up by the next allocation through the
    /// installed `FixedMemory` (only it knows the upstream allocator).
    requested: AtomicUsize,
    /// Set by the first call through an installed `FixedMemory`.
    installed: AtomicBool,
    overflows: AtomicU64,
}

/// Lane 0 is for threads outside any fixed scope that free pool blocks; frame-path threads
/// get lanes 1.., shared round-robin beyond 15 threads.
const LANES: usize = 16;

// SAFETY: `inner` is only touched with `lock` held; everything else is atomic.
unsafe impl Sync for Pool {}

pub(super) static POOL: Pool = Pool {
    lock: AtomicBool::new(false),
    inner: UnsafeCell::new(Inner {
        bump: 0,
        free: [[ptr::null_mut(); CLASSES]; LANES],
        in_use: 0,
        peak_in_use: 0,
        served: 0,
        lanes: Lanes::new(),
    }),
    base: AtomicUsize::new(0),
    end: AtomicUsize::new(0),
    requested: AtomicUsize::new(0),
    installed: AtomicBool::new(false),
    overflows: AtomicU64::new(0),
};

thread_local! {
    /// This thread's allocations come from the arena (a frame-path thread). Const-initialised
    /// and without a destructor, so reading it never allocates, even during thread exit.
    static FIXED: Cell<bool> = const { Cell::new(false) };
    /// This thread's lane (0 until its first fixed scope).
    static LANE: Cell<usize> = const { Cell::new(0) };
}

/// Sets whether this thread allocates from the arena; returns the previous setting. The
/// first time it is set on a thread without a leased lane, the thread gets a lane of its own
/// for its whole life.
pub(super) fn set_fixed(on: bool) -> bool {
    if on && LANE.try_with(Cell::get).unwrap_or(1) == 0 {
        let lane = POOL.acquire_lane();
        let _ = LANE.try_with(|l| l.set(lane));
    }
    FIXED.try_with(|b| b.replace(on)).unwrap_or(false)
}

/// Makes `lane` (from a lease) this thread's lane.
pub(super) fn set_lane(lane: usize) {
    let _ = LANE.try_with(|l| l.set(lane));
}

fn lane() -> usize {
    LANE.try_with(Cell::get).unwrap_or(0)
}

fn in_fixed_scope() -> bool {
    FIXED.try_with(Cell::get).unwrap_or(false)
}

const PAGE: usize = 4096;

/// Holds the pool's spin lock; the critical sections are a handful of instructions, so a
/// waiter spins briefly and then yields its core rather than sleeping.
struct Guard<'a>(&'a Pool);

impl Pool {
    fn lock(&self) -> Guard<'_> {
        let mut spins = 0u32;
        while self.lock.compare_exchange_weak(false, true, Ordering::Acquire, Ordering::Relaxed).is_err() {
            spins += 1;
            if spins < 64 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        Guard(self)
    }

    fn owns(&self, p: *mut u8) -> bool {
        let a = p as usize;
        a >= self.base.load(Ordering::Acquire) && a < self.end.load(Ordering::Acquire)
    }

    /// A lane for a new frame-path thread (no allocation, bounded).
    pub(super) fn acquire_lane(&self) -> usize {
        let g = self.lock();
        // SAFETY: the lock is held.
        unsafe { &mut *g.0.inner.get() }.lanes.acquire()
    }

    /// Gives a leased lane back once its thread has ended.
    pub(super) fn release_lane(&self, lane: usize) {
        let g = self.lock();
        // SAFETY: the lock is held.
        unsafe { &mut *g.0.inner.get() }.lanes.release(lane);
    }

    pub(super) fn request(&self, budget: usize) {
        self.requested.store(budget, Ordering::Release);
    }

    pub(super) fn is_installed(&self) -> bool {
        self.installed.load(Ordering::Acquire)
    }

    pub(super) fn overflows(&self) -> u64 {
        self.overflows.load(Ordering::Acquire)
    }

    pub(super) fn stats(&self) -> MemoryStats {
        let base = self.base.load(Ordering::Acquire);
        let reserved = self.end.load(Ordering::Acquire) - base;
        let g = self.lock();
        // SAFETY: the lock is held.
        let inner = unsafe { &*g.0.inner.get() };
        MemoryStats {
            installed: self.is_installed(),
            reserved_bytes: reserved,
            high_water_bytes: if base == 0 { 0 } else { inner.bump - base },
            in_use_bytes: inner.in_use,
            peak_in_use_bytes: inner.peak_in_use,
            pool_allocations: inner.served,
            overflow_allocations: self.overflows(),
        }
    }

    /// Creates the arena if `reserve` asked for one. Called on the allocation path, so the
    /// fast case is one atomic load.
    fn reserve_pending<A: GlobalAlloc>(&self, upstream: &A) {
        let budget = self.requested.load(Ordering::Acquire);
        if budget == 0 {
            return;
        }
        let g = self.lock();
        if self.requested.swap(0, Ordering::AcqRel) == 0 || self.base.load(Ordering::Acquire) != 0 {
            return;
        }
        let Ok(layout) = Layout::from_size_align(budget.div_ceil(PAGE) * PAGE, PAGE) else { return };
        // SAFETY: non-zero size, valid layout.
        let arena = unsafe { upstream.alloc(layout) };
        if arena.is_null() {
            return;
        }
        // Pre-fault every page now, so that no frame takes a page fault on first touch.
        for offset in (0..layout.size()).step_by(PAGE) {
            // SAFETY: inside the allocation just made.
            unsafe { ptr::write_volatile(arena.add(offset), 0) };
        }
        // SAFETY: the lock is held.
        let inner = unsafe { &mut *g.0.inner.get() };
        inner.bump = arena as usize;
        self.end.store(arena as usize + layout.size(), Ordering::Release);
        self.base.store(arena as usize, Ordering::Release);
    }

    /// A block for `layout` from the pool, or null when the pool is not reserved, this is
    /// not a frame-path thread, or the arena is full (then counted as an overflow).
    fn take(&self, layout: Layout) -> *mut u8 {
        if self.base.load(Ordering::Acquire) == 0 || !in_fixed_scope() {
            return ptr::null_mut();
        }
        let Some(class) = class_of(layout.size(), layout.align()) else {
            self.overflows.fetch_add(1, Ordering::AcqRel);
            return ptr::null_mut();
        };
        let size = block_size(class);
        let g = self.lock();
        // SAFETY: the lock is held.
        let inner = unsafe { &mut *g.0.inner.get() };
        let Some(slot) = inner.free.get_mut(lane()).and_then(|lists| lists.get_mut(class)) else {
            return ptr::null_mut();
        };
        let head = *slot;
        let block = if !head.is_null() {
            // SAFETY: free blocks hold a valid next pointer (written in `give_back`).
            *slot = unsafe { (*head).next };
            head.cast()
        } else if let Some(start) = carve(inner.bump, block_align(class), size, self.end.load(Ordering::Acquire)) {
            inner.bump = start + size;
            start as *mut u8
        } else {
            drop(g);
            self.overflows.fetch_add(1, Ordering::AcqRel);
            return ptr::null_mut();
        };
        inner.in_use += size;
        inner.peak_in_use = inner.peak_in_use.max(inner.in_use);
        inner.served += 1;
        block
    }

    /// Returns a pool block to its class's free list in this thread's lane.
    ///
    /// # Safety
    /// `p` was returned by `take` for a layout of the same class and is not used again.
    unsafe fn give_back(&self, p: *mut u8, layout: Layout) {
        let Some(class) = class_of(layout.size(), layout.align()) else { return };
        let g = self.lock();
        // SAFETY: the lock is held.
        let inner = unsafe { &mut *g.0.inner.get() };
        let Some(slot) = inner.free.get_mut(lane()).and_then(|lists| lists.get_mut(class)) else { return };
        let block = p.cast::<FreeBlock>();
        // SAFETY: the block is at least 16 bytes and aligned to at least 16.
        unsafe { block.write(FreeBlock { next: *slot }) };
        *slot = block;
        inner.in_use -= block_size(class);
    }
}

/// Where a new block of `size` aligned to `align` would start, if the arena holds it.
fn carve(bump: usize, align: usize, size: usize, end: usize) -> Option<usize> {
    let start = bump.checked_next_multiple_of(align)?;
    (start.checked_add(size)? <= end).then_some(start)
}

impl Drop for Guard<'_> {
    fn drop(&mut self) {
        self.0.lock.store(false, Ordering::Release);
    }
}

// SAFETY: pool blocks are carved from one live arena, never overlap (a block is either on a
// free list or handed out), and satisfy the layout (`class_of`/`block_align`); everything
// else is forwarded to `upstream` unchanged, and frees go back to whoever owns the address.
unsafe impl<A: GlobalAlloc> GlobalAlloc for FixedMemory<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !POOL.installed.load(Ordering::Relaxed) {
            POOL.installed.store(true, Ordering::Release);
        }
        POOL.reserve_pending(&self.upstream);
        let p = POOL.take(layout);
        if p.is_null() {
            // SAFETY: forwarded unchanged.
            unsafe { self.upstream.alloc(layout) }
        } else {
            p
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        POOL.reserve_pending(&self.upstream);
        let p = POOL.take(layout);
        if p.is_null() {
            // SAFETY: forwarded unchanged.
            unsafe { self.upstream.alloc_zeroed(layout) }
        } else {
            // SAFETY: the block holds at least `layout.size()` bytes.
            unsafe { ptr::write_bytes(p, 0, layout.size()) };
            p
        }
    }

    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        if POOL.owns(p) {
            // SAFETY: a pool block, freed with the layout it was allocated with.
            unsafe { POOL.give_back(p, layout) }
        } else {
            // SAFETY: an upstream block, forwarded unchanged.
            unsafe { self.upstream.dealloc(p, layout) }
        }
    }

    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let in_pool = POOL.owns(p);
        if in_pool && class_of(layout.size(), layout.align()) == class_of(new_size, layout.align()) {
            return p; // the block already holds the new size
        }
        if !in_pool && (POOL.base.load(Ordering::Acquire) == 0 || !in_fixed_scope()) {
            // SAFETY: an upstream block and the pool is not serving: forwarded unchanged.
            return unsafe { self.upstream.realloc(p, layout, new_size) };
        }
        // SAFETY: the caller guarantees a valid layout for `new_size`.
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        // SAFETY: non-zero size (realloc's contract).
        let q = unsafe { self.alloc(new_layout) };
        if !q.is_null() {
            // SAFETY: both blocks hold at least the copied length and do not overlap.
            unsafe {
                ptr::copy_nonoverlapping(p, q, layout.size().min(new_size));
                self.dealloc(p, layout);
            }
        }
        q
    }
}
