//! `CLOCK_MONOTONIC` in µs: one clock for every process on the machine, so a client's publish
//! time and the service's receive time can be subtracted (std's `Instant` is opaque).

/// Microseconds since an arbitrary point (boot), never going backwards, same in all processes.
pub fn monotonic_us() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC exists on every Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64).saturating_mul(1_000_000).saturating_add(ts.tv_nsec as u64 / 1_000)
}

#[cfg(test)]
mod tests {
    #[test]
    fn monotonic_us_moves_forward() {
        let a = super::monotonic_us();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let b = super::monotonic_us();
        assert!(a > 0 && b >= a + 2_000, "{a} {b}");
    }
}
