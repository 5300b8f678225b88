//! What the CPU can run: the one check behind every hand-vectorized kernel
//! of the workspace (`tall`, the block solve of `factor`, the complex
//! kernels of `dashpot-frequency`).

/// Whether the CPU has AVX2 and FMA, the features the `#[target_feature]`
/// kernels are compiled for (the standard library caches the detection, so
/// a call costs a load). Always `false` off x86-64.
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
