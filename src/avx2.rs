//! The run-time AVX2 dispatch of the numerical kernels (docs/physics.md §10), written once. A
//! kernel is an `#[inline(always)]` body, compiled a second time inside a
//! `#[target_feature(enable = "avx2")]` wrapper; [`avx2_or!`] calls the wrapper where the CPU has
//! AVX2 and the body elsewhere. Both builds perform the same IEEE operations in the same order
//! (Rust never reassociates or contracts into FMA), so they give the same bits: a task's result
//! does not depend on the CPU it lands on. Each kernel's unit test checks its two builds
//! against each other.

/// `avx2_or!(wrapper(args), body(args))`: the value of `wrapper(args)` — a call of a
/// `#[target_feature(enable = "avx2")]` function — where the CPU supports AVX2 (detected at run
/// time; the standard library caches the answer), the value of `body(args)` otherwise and on
/// other architectures, where the wrapper is not compiled.
macro_rules! avx2_or {
    ($avx2:expr, $body:expr $(,)?) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above), the one precondition of
                // calling a function compiled with `target_feature(enable = "avx2")`.
                unsafe { $avx2 }
            } else {
                $body
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $body
        }
    }};
}
pub(crate) use avx2_or;
