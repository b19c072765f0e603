//! The vectorisable distance test and the index sort of the horizon search
//! ([`super::horizon`]): the squared distances of a structure-of-arrays block of candidates to
//! one point, and a bitmap sort of distinct particle indices.

#[inline]
pub(crate) fn dist2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        let d = a[k] - b[k];
        s += d * d;
    }
    s
}

/// |c_k − p|² of every candidate k, summed as [`dist2`] sums it ((c − p)² is (p − c)²
/// bitwise), into `d2`, and whether it is ≤ `r2` into `hit`; written as one flat loop over
/// equal-length slices so that it vectorises.
#[inline(always)]
pub(crate) fn distance_test<const D: usize>(
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    let n = d2.len();
    assert!(hit.len() == n && c.iter().all(|c| c.len() == n));
    let c: [&[f64]; D] = std::array::from_fn(|d| &c[d][..n]);
    for k in 0..n {
        let mut s = 0.0;
        for d in 0..D {
            let t = c[d][k] - p[d];
            s += t * t;
        }
        d2[k] = s;
        hit[k] = (s <= r2) as u8;
    }
}

/// [`distance_test`] compiled for AVX2 (four candidates per instruction instead of SSE2's
/// two). The same IEEE subtractions, products, sums (no FMA: Rust never contracts) and
/// comparisons in the same order, so the results are bitwise those of [`distance_test`];
/// that is why it needs no `simd` feature.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn distance_test_avx2<const D: usize>(
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    distance_test(c, p, r2, d2, hit)
}

/// [`distance_test`] through [`distance_test_avx2`] when `avx2` (the CPU supports it).
#[inline(always)]
pub(crate) fn distance_test_best<const D: usize>(
    avx2: bool,
    c: &[Vec<f64>; D],
    p: &[f64; D],
    r2: f64,
    d2: &mut [f64],
    hit: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when the CPU supports AVX2 (see `crate::simd::has_avx2`)
        unsafe { distance_test_avx2(c, p, r2, d2, hit) };
        return;
    }
    let _ = avx2;
    distance_test(c, p, r2, d2, hit)
}

/// Scratch bitmaps of [`sort_distinct`], all zero between calls (each call clears what it set).
#[derive(Default)]
pub(crate) struct SortScratch {
    /// One bit per index of the range.
    pub(crate) words: Vec<u64>,
    /// One bit per word of `words` (whether it has a bit set).
    pub(crate) summary: Vec<u64>,
}

/// Sorts distinct indices: through a two-level bitmap over their range (a bit per index and
/// a summary bit per 64-index word, so the scan touches only the words that hold indices)
/// when the range is at most 32,768 times their number (a horizon's neighbourhood in
/// row-major or Morton order), else by a comparison sort. The bitmaps live in `s`.
pub(crate) fn sort_distinct(v: &mut [u32], s: &mut SortScratch) {
    let (Some(&lo), Some(&hi)) = (v.iter().min(), v.iter().max()) else {
        return;
    };
    sort_distinct_in(v, lo, hi, s);
}

/// [`sort_distinct`] of indices known to lie in `lo..=hi` (anything when `v` is empty).
fn sort_distinct_in(v: &mut [u32], lo: u32, hi: u32, s: &mut SortScratch) {
    if v.len() < 2 {
        return;
    }
    assert!(lo <= hi);
    let span = (hi - lo) as usize + 1;
    if span > 32_768 * v.len() {
        v.sort_unstable();
        return;
    }
    let nw = span.div_ceil(64);
    let ns = nw.div_ceil(64);
    if s.words.len() < nw {
        s.words.resize(nw, 0);
    }
    if s.summary.len() < ns {
        s.summary.resize(ns, 0);
    }
    let (words, summary) = (&mut s.words[..nw], &mut s.summary[..ns]);
    for &i in v.iter() {
        assert!(i >= lo && i <= hi, "index out of the given range");
        let o = (i - lo) as usize;
        // SAFETY: o < span, so o / 64 < nw and o / 4096 < ns
        unsafe {
            *words.get_unchecked_mut(o / 64) |= 1 << (o % 64);
            *summary.get_unchecked_mut(o / 4096) |= 1 << ((o / 64) % 64);
        }
    }
    let mut k = 0;
    for (si, sw) in summary.iter_mut().enumerate() {
        let mut sw = std::mem::take(sw);
        while sw != 0 {
            let wi = 64 * si + sw.trailing_zeros() as usize;
            sw &= sw - 1;
            let mut word = std::mem::take(&mut words[wi]);
            while word != 0 {
                v[k] = lo + (64 * wi) as u32 + word.trailing_zeros();
                word &= word - 1;
                k += 1;
            }
        }
    }
    assert_eq!(k, v.len(), "indices must be distinct");
}
