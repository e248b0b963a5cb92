//! What this CPU can run: the AVX2 builds of the vectorised loops (the pose refinement's warp,
//! the sample pass-through) are chosen at run time, so one binary serves the SSE2 baseline
//! and the wider machines alike.

/// Whether the AVX2 builds can run here.
pub(crate) fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
