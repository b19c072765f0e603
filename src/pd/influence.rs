//! The influence function ω(|ξ|) of a bond (Eq. (4)), as a case names it (`influence =
//! "constant"`, `"linear"` or `"inverse"`).

/// The influence function ω(|ξ|) of a bond (Eq. (4)), evaluated with the pair horizon δ_AB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Influence {
    /// ω = 1 (the default, docs/method.md §2.3).
    #[default]
    Constant,
    /// ω = 1 − r/δ (clipped at 0).
    Linear,
    /// ω = δ/r.
    Inverse,
}

impl Influence {
    /// The spelling in a case file: `"constant"`, `"linear"` or `"inverse"`.
    pub fn name(self) -> &'static str {
        match self {
            Influence::Constant => "constant",
            Influence::Linear => "linear",
            Influence::Inverse => "inverse",
        }
    }

    /// ω(r) for a bond of reference length `r` and pair horizon `delta`.
    #[inline]
    pub fn eval(self, r: f64, delta: f64) -> f64 {
        match self {
            Influence::Constant => 1.0,
            Influence::Linear => (1.0 - r / delta).max(0.0),
            Influence::Inverse => delta / r,
        }
    }
}
