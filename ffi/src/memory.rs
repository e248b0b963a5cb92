//! `dfn_memory_stats_get`: the fixed-memory pool's footprint, for C callers (design §8).

use std::panic::catch_unwind;

use crate::types::dfn_memory_stats;
use dfinenet_abi::{dfn_status, DFN_STATUS_NULL_ARGUMENT, DFN_STATUS_OK, DFN_STATUS_PANIC};

/// Copies the fixed-memory pool's footprint into `*out`: bytes reserved, high-water mark,
/// in use, allocations served and overflowed. Callable any time, with or without an engine.
///
/// # Safety
/// `out` is NULL or writable for one `dfn_memory_stats`.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT` when `out` is NULL.
///
/// Real time: no allocation, bounded (takes the pool's spin lock briefly). Thread-safe.
#[no_mangle]
pub unsafe extern "C" fn dfn_memory_stats_get(out: *mut dfn_memory_stats) -> dfn_status {
    if out.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    catch_unwind(|| {
        let stats = dfn_memory_stats::from(dfinenet_runtime::memory::stats());
        // SAFETY: non-null and writable per the contract.
        unsafe { out.write(stats) };
        DFN_STATUS_OK
    })
    .unwrap_or(DFN_STATUS_PANIC)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_is_refused_and_stats_are_written() {
        // SAFETY: NULL is allowed and refused.
        assert_eq!(unsafe { dfn_memory_stats_get(std::ptr::null_mut()) }, DFN_STATUS_NULL_ARGUMENT);
        let mut m = dfn_memory_stats { reserved_bytes: u64::MAX, ..Default::default() };
        // SAFETY: a valid out-pointer.
        assert_eq!(unsafe { dfn_memory_stats_get(&mut m) }, DFN_STATUS_OK);
        assert_ne!(m.reserved_bytes, u64::MAX);
    }
}
