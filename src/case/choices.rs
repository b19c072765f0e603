//! The keys of a case that name a choice, each an enum read and written with the file's
//! spelling (a value not listed is refused, naming the key and the allowed values), and
//! [`crate::dispatch_case!`], which picks the `Simulation::<T, D>` of a case's precision and
//! dimension.

use serde::{Deserialize, Serialize};

/// A choice in a case file: a plain enum read and written with the file's spellings, with
/// [`std::fmt::Display`] printing that spelling.
macro_rules! choice {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $s:literal),+ $(,)? } default $d:ident) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
        pub enum $name {
            $($(#[$vm])* #[serde(rename = $s)] $v),+
        }
        impl $name {
            /// Every spelling a case may use, in order.
            pub const NAMES: &'static [&'static str] = &[$($s),+];
            /// The spelling in a case file.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$v => $s),+
                }
            }
        }
        impl Default for $name {
            fn default() -> Self {
                $name::$d
            }
        }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

pub(crate) use choice;

/// Evaluates `$body` with the type `$T` and the constant `$D` set to a validated case's
/// precision and dimension: the one place where a case picks its `Simulation::<T, D>`.
///
/// ```
/// let case = pdsph::Case::new(2, 1e-6, 1e-5);
/// let bytes = pdsph::dispatch_case!(case, |T, D| std::mem::size_of::<T>() * D);
/// assert_eq!(bytes, 16);
/// ```
#[macro_export]
macro_rules! dispatch_case {
    ($case:expr, |$T:ident, $D:ident| $body:expr) => {
        match ($case.dimension, $case.precision) {
            (1, $crate::case::Precision::F32) => {
                type $T = f32;
                const $D: usize = 1;
                $body
            }
            (1, $crate::case::Precision::F64) => {
                type $T = f64;
                const $D: usize = 1;
                $body
            }
            (2, $crate::case::Precision::F32) => {
                type $T = f32;
                const $D: usize = 2;
                $body
            }
            (2, $crate::case::Precision::F64) => {
                type $T = f64;
                const $D: usize = 2;
                $body
            }
            (_, $crate::case::Precision::F32) => {
                type $T = f32;
                const $D: usize = 3;
                $body
            }
            (_, $crate::case::Precision::F64) => {
                type $T = f64;
                const $D: usize = 3;
                $body
            }
        }
    };
}

choice! {
    /// `precision`: the floating-point type of the particle fields.
    Precision {
        /// Single precision.
        F32 = "f32",
        /// Double precision (the default).
        F64 = "f64",
    } default F64
}

choice! {
    /// `[[material]] model`: which constitutive model, and so which keys apply.
    Model {
        /// The explosive gas (SPH), γ-law equation of state (22).
        IdealGas = "ideal_gas",
        /// Linear elastic soil (PD), with compaction.
        Elastic = "elastic",
        /// Drucker–Prager soil (PD), Eqs. (26)–(41).
        DruckerPrager = "drucker_prager",
        /// The explosive's JWL detonation products (SPH), lit by the programmed burn.
        Jwl = "jwl",
    } default IdealGas
}

impl Model {
    /// `true` for the explosive gas (SPH particles), `false` for a soil (PD particles).
    pub fn is_gas(self) -> bool {
        matches!(self, Model::IdealGas | Model::Jwl)
    }
}

choice! {
    /// `[[region]] shape`.
    ShapeKind {
        /// An axis-aligned box (`min`/`max`, or `count`/`particles` about `center`).
        Box = "box",
        /// A sphere (disc in 2D) of `center` and `radius`.
        Sphere = "sphere",
        /// A cylinder of `center`, `radius`, `length` along `axis`.
        Cylinder = "cylinder",
        /// The nodes of a finite-element mesh `file`.
        Mesh = "mesh",
    } default Box
}

choice! {
    /// `[[region]] mode`.
    RegionMode {
        /// Remove the earlier particles inside the shape and fill it (the default).
        Fill = "fill",
        /// Change the initial fields of the particles already inside.
        Modify = "modify",
    } default Fill
}

choice! {
    /// `parallel.layers`: the ghost layers of a distributed run.
    Layers {
        /// One interaction radius, three exchanges inside each step (the default).
        Thin = "thin",
        /// Two radii, one exchange after the step.
        Deep = "deep",
    } default Thin
}
