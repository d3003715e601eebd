//! Orthonormal DCT-II / inverse DCT over the **time** axis, as cached matrices.
//!
//! For a sequence `x[0..n)` the DCT-II coefficients are `c[k] = Σ_t C[k, t] x[t]` with
//! `C[k, t] = s_k cos(π (t + ½) k / n)`, `s_0 = √(1/n)`, `s_k = √(2/n)` (k > 0). `C` is
//! orthonormal, so the inverse is `Cᵀ`. Keeping only the lowest `keep` coefficients uses the
//! first `keep` rows of `C` (analysis) and the first `keep` columns of `Cᵀ` (synthesis); with
//! `keep = n` the round trip is exact.
//!
//! Matrices depend only on `(n, keep)`, are built once per process and shared ([`dct_matrix`]).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// A truncated orthonormal DCT-II basis for sequences of length `n`.
#[derive(Debug, Clone, PartialEq)]
pub struct DctMatrix {
    /// Sequence length.
    pub n: usize,
    /// Number of kept (lowest) coefficients, `1 ..= n`.
    pub keep: usize,
    /// Row-major `[keep, n]` analysis matrix (rows of `C`).
    pub forward: Vec<f64>,
}

impl DctMatrix {
    /// Builds the matrix (prefer the cached [`dct_matrix`]).
    pub fn new(n: usize, keep: usize) -> Self {
        assert!(
            n > 0 && (1..=n).contains(&keep),
            "DCT: need 1 <= keep <= n, got keep {keep}, n {n}"
        );
        let mut forward = vec![0.0; keep * n];
        let nf = n as f64;
        for k in 0..keep {
            let s = if k == 0 {
                (1.0 / nf).sqrt()
            } else {
                (2.0 / nf).sqrt()
            };
            for t in 0..n {
                forward[k * n + t] =
                    s * (std::f64::consts::PI * (t as f64 + 0.5) * k as f64 / nf).cos();
            }
        }
        Self { n, keep, forward }
    }

    /// `C[k, t]`.
    #[inline]
    pub fn at(&self, k: usize, t: usize) -> f64 {
        self.forward[k * self.n + t]
    }

    /// DCT of `x` (length `n`, stride `stride` between time steps) into `out` (length `keep`).
    pub fn apply_strided(&self, x: &[f64], stride: usize, out: &mut [f64]) {
        for (k, o) in out.iter_mut().enumerate().take(self.keep) {
            let row = &self.forward[k * self.n..(k + 1) * self.n];
            *o = row.iter().enumerate().map(|(t, c)| c * x[t * stride]).sum();
        }
    }

    /// DCT of a contiguous sequence.
    pub fn forward_vec(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.n);
        let mut out = vec![0.0; self.keep];
        self.apply_strided(x, 1, &mut out);
        out
    }

    /// Inverse DCT of `keep` coefficients back to `n` samples.
    pub fn inverse_vec(&self, c: &[f64]) -> Vec<f64> {
        assert_eq!(c.len(), self.keep);
        (0..self.n)
            .map(|t| (0..self.keep).map(|k| self.at(k, t) * c[k]).sum())
            .collect()
    }

    /// Row-major `[n, keep]` synthesis matrix (`Cᵀ` restricted to the kept coefficients).
    pub fn inverse_matrix(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.n * self.keep];
        for t in 0..self.n {
            for k in 0..self.keep {
                m[t * self.keep + k] = self.at(k, t);
            }
        }
        m
    }
}

/// The cached DCT matrix for `(n, keep)`.
pub fn dct_matrix(n: usize, keep: usize) -> Arc<DctMatrix> {
    type Cache = Mutex<HashMap<(usize, usize), Arc<DctMatrix>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let mut guard = cache.lock().expect("DCT cache poisoned");
    guard
        .entry((n, keep))
        .or_insert_with(|| Arc::new(DctMatrix::new(n, keep)))
        .clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthonormal() {
        for n in [1, 2, 7, 49] {
            let m = DctMatrix::new(n, n);
            for a in 0..n {
                for b in 0..n {
                    let dot: f64 = (0..n).map(|t| m.at(a, t) * m.at(b, t)).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-12, "n {n} rows {a},{b}: {dot}");
                }
            }
        }
    }

    #[test]
    fn round_trip_full_and_truncated() {
        let n = 24;
        let x: Vec<f64> = (0..n)
            .map(|t| (t as f64 * 0.37).sin() + 0.1 * t as f64)
            .collect();
        let m = dct_matrix(n, n);
        let back = m.inverse_vec(&m.forward_vec(&x));
        for (a, b) in x.iter().zip(&back) {
            assert!((a - b).abs() < 1e-12);
        }
        // A constant sequence lives entirely in coefficient 0: one kept coefficient suffices.
        let c = vec![2.5; n];
        let m1 = dct_matrix(n, 1);
        let back = m1.inverse_vec(&m1.forward_vec(&c));
        assert!(back.iter().all(|v| (v - 2.5).abs() < 1e-12));
        // Truncation is the orthogonal projection: error energy = dropped coefficient energy.
        let full = m.forward_vec(&x);
        let m8 = dct_matrix(n, 8);
        let back8 = m8.inverse_vec(&m8.forward_vec(&x));
        let err: f64 = x.iter().zip(&back8).map(|(a, b)| (a - b) * (a - b)).sum();
        let dropped: f64 = full[8..].iter().map(|c| c * c).sum();
        assert!((err - dropped).abs() < 1e-10);
        // Cached instances are shared.
        assert!(Arc::ptr_eq(&dct_matrix(n, 8), &m8));
        // The synthesis matrix is the transpose of the analysis one.
        let inv = m8.inverse_matrix();
        assert_eq!(inv[3 * 8 + 5], m8.at(5, 3));
    }
}
