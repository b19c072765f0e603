//! Run-time CPU dispatch for the explicit SIMD paths of the bond and neighbour loops
//! (Cargo feature `simd`, features.md).
//!
//! The kernels that have a SIMD path ask [`active`] once per call and branch to the widest
//! path the CPU supports; without the feature, or with `--simd scalar` (a cap in
//! [`crate::exec::ExecSettings`]), they
//! take the scalar path. Within one build and one level, results do not depend on the
//! number of threads; SIMD and scalar paths agree to the tolerance stated by their tests.

/// An instruction-set level a kernel can be dispatched to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdLevel {
    /// Plain scalar code (the portable fallback).
    Scalar = 0,
    /// x86-64 AVX2 + FMA (256-bit vectors).
    Avx2 = 1,
    /// x86-64 AVX-512F (512-bit vectors).
    Avx512 = 2,
}

impl SimdLevel {
    /// The name used by `--simd` and in logs.
    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Scalar => "scalar",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Avx512 => "avx512",
        }
    }

    /// Parses a `--simd` value.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "scalar" => Some(SimdLevel::Scalar),
            "avx2" => Some(SimdLevel::Avx2),
            "avx512" => Some(SimdLevel::Avx512),
            _ => None,
        }
    }
}

/// The default cap on the level: AVX2, so AVX-512 runs only on request (`--simd avx512`):
/// on the project's AVX-512 machine the 512-bit paths ran both the PD bond loops and the SPH
/// rates slower than the 256-bit ones (TNT cube, 3375 charge, 1 thread, 100 steps, 3
/// alternating runs: PD 3.3–3.9 s AVX2, 4.8–5.4 s AVX-512, 4.1–5.3 s scalar; BENCHMARKS.md).
pub const DEFAULT_CAP: SimdLevel = SimdLevel::Avx2;

/// The widest level this CPU supports (independent of the feature).
pub fn detected() -> SimdLevel {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return SimdLevel::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return SimdLevel::Avx2;
        }
    }
    SimdLevel::Scalar
}

/// Whether this CPU supports AVX2 alone (false off x86-64): the condition of the code paths
/// compiled with `#[target_feature(enable = "avx2")]` that give bitwise the scalar results
/// (the horizon search's distance test), which need neither the `simd` feature nor FMA.
/// With [`detected`], the one place where the CPU's features are checked.
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this CPU supports AVX (false off x86-64): the condition of the scalar level's
/// loops compiled with `#[target_feature(enable = "avx")]`, the VEX (three-operand) encoding
/// of the same operations without FMA, so bitwise the results of the SSE2 encoding (the PD
/// bond loops, the SPH prepare and rates rows).
pub fn has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Every level this CPU supports, narrowest first (the levels the agreement tests and the
/// benchmarks compare).
pub fn supported_levels() -> Vec<SimdLevel> {
    [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512]
        .into_iter()
        .filter(|&l| l <= detected())
        .collect()
}

/// The level the kernels use now: [`SimdLevel::Scalar`] without the `simd` feature,
/// otherwise the smaller of [`detected`] and the cap of the execution settings in force
/// ([`crate::exec::ExecSettings::simd_cap`]).
pub fn active() -> SimdLevel {
    if !cfg!(feature = "simd") {
        return SimdLevel::Scalar;
    }
    detected().min(crate::exec::ExecSettings::current().simd_cap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_cap_lowers_the_level() {
        for l in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            assert_eq!(SimdLevel::parse(l.name()), Some(l));
        }
        assert_eq!(SimdLevel::parse("sse"), None);
        assert!(active() <= detected());
        if !cfg!(feature = "simd") {
            assert_eq!(active(), SimdLevel::Scalar);
        }
    }
}
