//! The floating-point umbrella trait: every solver type is generic over `T: Real`,
//! implemented for `f32` and `f64`.

use nalgebra::RealField;
use std::fmt::{Debug, Display};

/// A floating-point scalar the solvers run in (`f32` or `f64`).
///
/// It is `nalgebra::RealField` (so `SVector<T, D>` and `SMatrix<T, D, D>` work) plus the few
/// conversions the solvers need. Literals are written `T::lit(0.5)`.
pub trait Real: RealField + Copy + Default + Debug + Display + Send + Sync + 'static {
    /// Name of the precision as it appears in case files (`"f32"` or `"f64"`).
    const NAME: &'static str;
    /// Machine epsilon.
    const EPSILON: Self;
    /// Converts an `f64` literal or parameter to this precision (rounding for `f32`).
    fn lit(x: f64) -> Self;
    /// Widens to `f64` (exact for both precisions).
    fn to_f64(self) -> f64;
    /// Converts a count or index.
    fn count(n: usize) -> Self {
        Self::lit(n as f64)
    }
    /// `true` when the value is neither NaN nor infinite.
    fn finite(self) -> bool {
        self.to_f64().is_finite()
    }
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    const EPSILON: Self = f64::EPSILON;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    const EPSILON: Self = f32::EPSILON;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
