//! Faulting shared memory in at start-up, so that the first frames do not pay for it (design
//! §8): a new POSIX shared-memory segment reads as zeros but has no pages yet, and iceoryx2
//! creates its data segments without touching them. Given any address inside a segment (a
//! loaned sample), [`populate_mapping_of`] finds its mapping in `/proc/self/maps` and asks the
//! kernel to map every page (`MADV_POPULATE_WRITE` / `_READ`, Linux ≥ 5.14), which does not
//! change the contents — safe while other processes use the segment.

/// What could not be pre-faulted (the service and clients log it and go on).
#[derive(Debug, thiserror::Error)]
pub enum PrefaultError {
    /// `/proc/self/maps` unreadable (not Linux, or no procfs).
    #[error("cannot read /proc/self/maps: {0}")]
    Maps(std::io::Error),
    /// No mapping holds the address.
    #[error("no mapping holds address {0:#x}")]
    NotMapped(usize),
    /// madvise refused (kernel older than 5.14, or a mapping that cannot be populated).
    #[error("madvise(MADV_POPULATE_*) on {len} bytes: {source}")]
    Madvise {
        /// Bytes of the mapping.
        len: usize,
        /// The OS error.
        source: std::io::Error,
    },
}

/// The `[start, end)` range of the mapping holding `addr`, from `/proc/self/maps` text.
fn mapping_holding(maps: &str, addr: usize) -> Option<(usize, usize)> {
    maps.lines().find_map(|line| {
        let range = line.split_whitespace().next()?;
        let (start, end) = range.split_once('-')?;
        let (start, end) = (usize::from_str_radix(start, 16).ok()?, usize::from_str_radix(end, 16).ok()?);
        (start..end).contains(&addr).then_some((start, end))
    })
}

/// Maps every page of the mapping that holds `addr` — writable (`write`: this process's own
/// publisher pool) or readable (a peer's pool it subscribes to). Returns the mapping's size.
/// Allocates (reads `/proc/self/maps`): call it at start-up or on a new peer, not per frame.
///
/// # Errors
/// [`PrefaultError`]; the memory stays usable either way (pages then fault on first touch).
pub fn populate_mapping_of(addr: *const u8, write: bool) -> Result<usize, PrefaultError> {
    let maps = std::fs::read_to_string("/proc/self/maps").map_err(PrefaultError::Maps)?;
    let (start, end) = mapping_holding(&maps, addr as usize).ok_or(PrefaultError::NotMapped(addr as usize))?;
    let advice = if write { libc::MADV_POPULATE_WRITE } else { libc::MADV_POPULATE_READ };
    // SAFETY: [start, end) is a mapping of this process (from /proc/self/maps); populating
    // page tables does not change memory contents.
    let rc = unsafe { libc::madvise(start as *mut libc::c_void, end - start, advice) };
    if rc == 0 {
        Ok(end - start)
    } else {
        Err(PrefaultError::Madvise { len: end - start, source: std::io::Error::last_os_error() })
    }
}

/// Maps in a publisher's own pool at start-up through the address of a loaned sample, and
/// says so in the log (`what`: "result pool", "frame pool"); a failure is logged, not fatal.
pub fn map_in_own_pool(what: &str, loaned_sample: *const u8) {
    match populate_mapping_of(loaned_sample, true) {
        Ok(bytes) => log::info!("{what}: {:.1} MiB of shared memory pre-faulted", bytes as f64 / 1048576.0),
        Err(e) => log::warn!("{what} not pre-faulted ({e}); its pages fault in on first use"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_mapping_that_holds_an_address() {
        let maps = "55d0-55e0 r-xp 0 08:01 1 /bin/x\n7f00-7f80 rw-s 0 00:1a 2 /dev/shm/iox2_abc\n";
        assert_eq!(mapping_holding(maps, 0x7f10), Some((0x7f00, 0x7f80)));
        assert_eq!(mapping_holding(maps, 0x7f80), None);
    }

    #[test]
    fn populates_a_fresh_anonymous_mapping() {
        let len = 1 << 20;
        // SAFETY: a fresh private anonymous mapping, unmapped below.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        assert_ne!(p, libc::MAP_FAILED);
        let got = populate_mapping_of(p.cast::<u8>().cast_const(), true).unwrap();
        assert!(got >= len, "{got}");
        // SAFETY: the mapping made above.
        unsafe { libc::munmap(p, len) };
    }
}
