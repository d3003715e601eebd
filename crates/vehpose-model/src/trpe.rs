//! Trajectory-aware relative position encoding (TRPE): the input-only half.
//!
//! Everything here runs on plain `f64` arrays, once per sample, outside autodiff; the model
//! only gathers learned embeddings with the bucket indices computed here.
//!
//! # Definitions (documented decisions)
//! - **Windows.** Token window `l` (of `L`) covers the `kernel` displacements starting at
//!   `start_l`, i.e. the `kernel + 1` observed root positions `start_l ..= start_l + kernel`.
//!   With all DCT coefficients kept, `start_l = l`; with fewer, the starts are spread evenly
//!   over the observation (`start_l = round(l (T − kernel) / (L − 1))`, `T = T_in − 1`).
//! - **Distance.** Soft-DTW (γ = 0.1, squared Euclidean cost, positions in metres) between the
//!   two root trajectories of a window, divided by the window length `W = kernel + 1` (so it is
//!   a mean squared distance per frame, in m²) and multiplied by [`TrpeConfig::scale`]
//!   (default 4, i.e. expressed in units of (0.5 m)²). Same-agent pairs are 0.
//! - **Buckets.** `|d| ≤ 1 → round(d)` (clamped at 0: soft-DTW may be slightly negative),
//!   else `min(max, round(1 + ln|d| / ln θ · (max − 1)))` with θ = 2000 and `max = 9`
//!   (10 buckets). With the default scale: 0.5 m apart → 1, 1 m → 2, 2 m → 4, 5 m → 6,
//!   10 m → 7, 18 m → 8, beyond ≈ 22 m → 9 — it resolves both pedestrian groups (< 18 m) and
//!   vehicles within the 15 m selection radius.
//! - **Cost.** Most windows are bucketed from the hard DTW's bounds on the soft-DTW (no `exp`
//!   or `ln`, [`WindowBounds`]); the soft-DTW is computed only where the bounds straddle a
//!   bucket boundary. The buckets are those of the soft-DTW in every case.
//! - **Token expansion.** Tokens are ordered (agent, part, window). The bias of query token
//!   `i = (a, part, l)` against key token `j = (b, part', l')` uses the pair distance of agents
//!   `(a, b)` over the **query's** window `l`. It depends on `j` only through its agent `b`, so
//!   the model gathers one value per (query token, key agent) and broadcasts it over that
//!   agent's tokens ([`query_agent_buckets`]; [`expand_full`] is the explicit form).

use serde::{Deserialize, Serialize};

/// Parameters of the TRPE distance and bucketing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrpeConfig {
    /// Soft-DTW smoothing γ (in m², the cost's unit).
    pub gamma: f64,
    /// θ of the piecewise logarithmic index.
    pub theta: f64,
    /// Multiplier applied to the per-frame soft-DTW distance (m²) before bucketing.
    pub scale: f64,
    /// Number of buckets (indices `0 .. num_buckets`).
    pub num_buckets: usize,
}

impl Default for TrpeConfig {
    fn default() -> Self {
        Self {
            gamma: 0.1,
            theta: 2000.0,
            scale: 4.0,
            num_buckets: 10,
        }
    }
}

/// Soft-DTW with squared Euclidean cost between two 3D trajectories (Cuturi & Blondel 2017).
///
/// `R[i][j] = ‖a_i − b_j‖² + softmin_γ(R[i−1][j−1], R[i−1][j], R[i][j−1])`, `R[0][0] = 0`,
/// borders `+∞`, `softmin_γ(x) = −γ ln Σ exp(−x/γ)`. Two rolling rows, stable log-sum-exp.
pub fn soft_dtw(a: &[[f64; 3]], b: &[[f64; 3]], gamma: f64) -> f64 {
    dtw_recursion(a, b, |x, y, z| {
        let lo = x.min(y).min(z);
        if lo.is_infinite() {
            return lo;
        }
        // The cells' exps and logs are most of the soft-DTW's time; these shortcuts give the
        // same values bit for bit: the minimum's term is exp(0) = 1, a term whose exponent is
        // below −746 is exp's exact 0, and ln(1) = 0.
        let term = |v: f64| {
            let e = (v - lo) / gamma;
            if e == 0.0 {
                1.0
            } else if e > 746.0 {
                0.0
            } else {
                (-e).exp()
            }
        };
        let s = term(x) + term(y) + term(z);
        if s == 1.0 { lo } else { lo - gamma * s.ln() }
    })
}

/// The DTW recursion with squared Euclidean cost, `R[i][j] = cost(i, j) + combine(R[i−1][j−1],
/// R[i−1][j], R[i][j−1])`, `R[0][0] = 0`, borders `+∞`, over two rolling rows: `combine` is
/// the soft-min for soft-DTW and the min for hard DTW.
#[inline(always)]
fn dtw_recursion(a: &[[f64; 3]], b: &[[f64; 3]], combine: impl Fn(f64, f64, f64) -> f64) -> f64 {
    let m = b.len();
    let mut prev = vec![f64::INFINITY; m + 1];
    let mut cur = vec![f64::INFINITY; m + 1];
    prev[0] = 0.0;
    for ai in a {
        cur[0] = f64::INFINITY;
        for j in 1..=m {
            let bj = &b[j - 1];
            let cost = (ai[0] - bj[0]).powi(2) + (ai[1] - bj[1]).powi(2) + (ai[2] - bj[2]).powi(2);
            cur[j] = cost + combine(prev[j - 1], prev[j], cur[j - 1]);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m]
}

/// The piecewise bucket index of a (scaled) distance.
pub fn bucket(d: f64, theta: f64, num_buckets: usize) -> u8 {
    let max = (num_buckets - 1) as f64;
    let ad = d.abs();
    let v = if ad <= 1.0 {
        d.round().max(0.0)
    } else {
        (1.0 + ad.ln() / theta.ln() * (max - 1.0)).round().min(max)
    };
    v.max(0.0) as u8
}

/// Window starts (in observed frames) of the `l_tokens` token windows, for `t_in` observed
/// frames and sub-sequences of `kernel` displacements.
pub fn window_starts(t_in: usize, kernel: usize, l_tokens: usize) -> Vec<usize> {
    let t = t_in - 1;
    assert!(t >= kernel, "need at least kernel + 1 observed frames");
    let span = t - kernel;
    if l_tokens == span + 1 {
        return (0..l_tokens).collect();
    }
    if l_tokens == 1 {
        return vec![span];
    }
    (0..l_tokens)
        .map(|l| ((l * span) as f64 / (l_tokens - 1) as f64).round() as usize)
        .collect()
}

/// Hard DTW with squared Euclidean cost: the soft-DTW recursion with `min` for the
/// soft-min. It bounds soft-DTW from both sides ([`WindowBounds`]) with no `exp` or `ln`.
pub fn hard_dtw(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    dtw_recursion(a, b, |x, y, z| x.min(y).min(z))
}

/// The natural log of the number of alignment paths through an `n × m` soft-DTW table
/// (steps right, down and diagonal from the first cell to the last): the Delannoy number
/// `D(n − 1, m − 1)`.
pub fn ln_alignment_paths(n: usize, m: usize) -> f64 {
    if n == 0 || m == 0 {
        return 0.0;
    }
    // D(i, j) = D(i−1, j) + D(i, j−1) + D(i−1, j−1), D(0, j) = D(i, 0) = 1; in f64 (exact to
    // 2⁵³, and only its log is used).
    let mut row = vec![1.0f64; m];
    for _ in 1..n {
        let mut diag = row[0];
        for j in 1..m {
            let up = row[j];
            row[j] = up + row[j - 1] + diag;
            diag = up;
        }
    }
    row[m - 1].ln()
}

/// Where a window's soft-DTW can lie without computing it: soft-min ≤ min cell by cell, so
/// soft-DTW ≤ hard DTW; and the soft-min over all `N` alignment paths is at least the
/// cheapest path's cost minus `γ ln N`. Bucketing is monotone, so when both ends fall in one
/// bucket that is the bucket of the soft-DTW itself ([`window_bucket`]).
#[derive(Debug, Clone, Copy)]
pub struct WindowBounds {
    /// Frames per window: the slack holds for this length only.
    w: usize,
    /// `γ ln N` for windows of `w` frames.
    slack: f64,
    /// The argument holds: γ ≥ 0 and θ > 1 (with θ ≤ 1 the log branch of the bucketing
    /// would not grow with the distance).
    usable: bool,
}

impl WindowBounds {
    /// Bounds for windows of `w` frames against windows of `w` frames.
    pub fn new(w: usize, cfg: &TrpeConfig) -> Self {
        let slack = cfg.gamma * ln_alignment_paths(w, w);
        Self {
            w,
            slack,
            usable: cfg.gamma >= 0.0 && slack.is_finite() && cfg.theta > 1.0,
        }
    }

    /// The bucket of the scaled soft-DTW of the windows `a` and `b` (`w` frames each) when
    /// the hard-DTW bounds decide it; `None` when they straddle a bucket boundary (or the
    /// windows are not of the length the bounds were made for).
    pub fn bucket(&self, a: &[[f64; 3]], b: &[[f64; 3]], cfg: &TrpeConfig) -> Option<u8> {
        if !self.usable || a.len() != self.w || b.len() != self.w {
            return None;
        }
        let per_frame = cfg.scale / a.len() as f64;
        let hard = hard_dtw(a, b);
        if !hard.is_finite() {
            return None;
        }
        let (hi, lo) = (hard * per_frame, (hard - self.slack) * per_frame);
        // A margin far above the rounding of either computation (~1e-15 relative); the
        // bucketing is monotone only from −1 up (below, it takes |d|).
        let eps = 1e-9 * hi.abs().max(1.0);
        if lo - eps < -1.0 {
            return None;
        }
        let low = bucket(lo - eps, cfg.theta, cfg.num_buckets);
        (low == bucket(hi + eps, cfg.theta, cfg.num_buckets)).then_some(low)
    }
}

/// The bucket of the scaled soft-DTW distance of window `start..start + w` of `a` and `b`
/// (see the module docs): from the hard-DTW bounds when they decide it, from the soft-DTW
/// otherwise. The result is the soft-DTW's bucket either way.
fn window_bucket(
    a: &[[f64; 3]],
    b: &[[f64; 3]],
    start: usize,
    w: usize,
    cfg: &TrpeConfig,
    bounds: &WindowBounds,
) -> u8 {
    let (a, b) = (&a[start..start + w], &b[start..start + w]);
    bounds.bucket(a, b, cfg).unwrap_or_else(|| {
        // The distance as it always was computed (the same rounding, so the same bucket).
        let d = soft_dtw(a, b, cfg.gamma) / w as f64 * cfg.scale;
        bucket(d, cfg.theta, cfg.num_buckets)
    })
}

/// Buckets of all ordered pairs of `agents` (each a trajectory of `t_in` positions), per
/// window: row-major `[A, A, L]`, symmetric, zero on the diagonal.
pub fn pair_buckets(
    agents: &[Vec<[f64; 3]>],
    starts: &[usize],
    kernel: usize,
    cfg: &TrpeConfig,
) -> Vec<u8> {
    let a_n = agents.len();
    let l_n = starts.len();
    let w = kernel + 1;
    let bounds = WindowBounds::new(w, cfg);
    let mut out = vec![0u8; a_n * a_n * l_n];
    for a in 0..a_n {
        for b in (a + 1)..a_n {
            for (l, &s) in starts.iter().enumerate() {
                let k = window_bucket(&agents[a], &agents[b], s, w, cfg, &bounds);
                out[(a * a_n + b) * l_n + l] = k;
                out[(b * a_n + a) * l_n + l] = k;
            }
        }
    }
    out
}

/// Buckets between every query agent and every key agent (no diagonal rule: they are
/// different agents, e.g. pedestrians against vehicle centers): row-major `[Aq, Ak, L]`.
pub fn cross_buckets(
    queries: &[Vec<[f64; 3]>],
    keys: &[Vec<[f64; 3]>],
    starts: &[usize],
    kernel: usize,
    cfg: &TrpeConfig,
) -> Vec<u8> {
    let (qn, kn, l_n, w) = (queries.len(), keys.len(), starts.len(), kernel + 1);
    let bounds = WindowBounds::new(w, cfg);
    let mut out = vec![0u8; qn * kn * l_n];
    for a in 0..qn {
        for b in 0..kn {
            for (l, &s) in starts.iter().enumerate() {
                out[(a * kn + b) * l_n + l] =
                    window_bucket(&queries[a], &keys[b], s, w, cfg, &bounds);
            }
        }
    }
    out
}

/// Per query token and key agent: the bucket to gather. `agent_buckets` is `[Aq, Ak, L]`;
/// `query_parts[a]` is the number of parts (token rows of `L` windows) of query agent `a`.
/// Query tokens are ordered (agent, part, window). Returns row-major `[Nq, Ak]`.
pub fn query_agent_buckets(
    agent_buckets: &[u8],
    query_parts: &[usize],
    key_agents: usize,
    l_n: usize,
) -> Vec<u8> {
    let nq: usize = query_parts.iter().sum::<usize>() * l_n;
    let mut out = Vec::with_capacity(nq * key_agents);
    for (a, &parts) in query_parts.iter().enumerate() {
        for _part in 0..parts {
            for l in 0..l_n {
                for b in 0..key_agents {
                    out.push(agent_buckets[(a * key_agents + b) * l_n + l]);
                }
            }
        }
    }
    out
}

/// The explicit token × token expansion of [`query_agent_buckets`]: row-major `[Nq, Nk]`,
/// key tokens ordered (agent, part, window) with `key_parts[b]` parts for key agent `b`.
pub fn expand_full(rows: &[u8], key_parts: &[usize], l_n: usize) -> Vec<u8> {
    let ka = key_parts.len();
    let nk: usize = key_parts.iter().sum::<usize>() * l_n;
    let nq = rows.len() / ka;
    let mut out = Vec::with_capacity(nq * nk);
    for i in 0..nq {
        for (b, &parts) in key_parts.iter().enumerate() {
            for _ in 0..parts * l_n {
                out.push(rows[i * ka + b]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Textbook soft-DTW: full (n+1)×(m+1) table, recursive memoised definition.
    fn soft_dtw_direct(a: &[[f64; 3]], b: &[[f64; 3]], gamma: f64) -> f64 {
        fn r(
            i: usize,
            j: usize,
            a: &[[f64; 3]],
            b: &[[f64; 3]],
            g: f64,
            memo: &mut Vec<Vec<Option<f64>>>,
        ) -> f64 {
            if i == 0 && j == 0 {
                return 0.0;
            }
            if i == 0 || j == 0 {
                return f64::INFINITY;
            }
            if let Some(v) = memo[i][j] {
                return v;
            }
            let c: f64 = (0..3).map(|d| (a[i - 1][d] - b[j - 1][d]).powi(2)).sum();
            let vals = [
                r(i - 1, j - 1, a, b, g, memo),
                r(i - 1, j, a, b, g, memo),
                r(i, j - 1, a, b, g, memo),
            ];
            let s: f64 = vals.iter().map(|v| (-v / g).exp()).sum();
            let v = c - g * s.ln();
            memo[i][j] = Some(v);
            v
        }
        let mut memo = vec![vec![None; b.len() + 1]; a.len() + 1];
        r(a.len(), b.len(), a, b, gamma, &mut memo)
    }

    fn traj(n: usize, f: impl Fn(f64) -> [f64; 3]) -> Vec<[f64; 3]> {
        (0..n).map(|t| f(t as f64)).collect()
    }

    #[test]
    fn soft_dtw_matches_direct_dp() {
        let a = traj(11, |t| [0.1 * t, (0.3 * t).sin(), 0.0]);
        let b = traj(9, |t| [0.12 * t + 0.5, (0.25 * t).cos(), 0.2]);
        for g in [0.1, 1.0, 3.0] {
            let x = soft_dtw(&a, &b, g);
            let y = soft_dtw_direct(&a, &b, g);
            assert!((x - y).abs() < 1e-9 * y.abs().max(1.0), "γ {g}: {x} vs {y}");
        }
        // γ → 0 recovers hard DTW; identical sequences give ≈ 0 (slightly negative).
        let same = soft_dtw(&a, &a, 1e-4);
        assert!(same.abs() < 1e-2 && same <= 0.0);
        // Constant offset of 2 m, equal lengths: every aligned cost is 4, diagonal path of 11.
        let c = traj(11, |t| [t, 0.0, 0.0]);
        let d = traj(11, |t| [t, 2.0, 0.0]);
        assert!((soft_dtw(&c, &d, 1e-6) - 44.0).abs() < 1e-6);
    }

    #[test]
    fn alignment_paths_are_delannoy_numbers() {
        // D(0,0) = 1, D(1,1) = 3, D(2,2) = 13, D(3,3) = 63, D(2,3) = 25, D(10,10) = 8097453.
        for (n, m, d) in [
            (1, 1, 1.0),
            (2, 2, 3.0),
            (3, 3, 13.0),
            (4, 4, 63.0),
            (3, 4, 25.0),
        ] {
            assert!(
                (ln_alignment_paths(n, m) - f64::ln(d)).abs() < 1e-12,
                "{n}×{m}"
            );
        }
        assert!((ln_alignment_paths(11, 11) - 8_097_453f64.ln()).abs() < 1e-12);
    }

    /// The bounds' shortcut gives the soft-DTW's bucket on every window: random walks at
    /// every spacing the buckets resolve, and pairs placed exactly on bucket boundaries.
    #[test]
    fn bounded_buckets_equal_the_soft_dtw_buckets() {
        let cfg = TrpeConfig::default();
        let w = 11;
        let bounds = WindowBounds::new(w, &cfg);
        let exact = |a: &[[f64; 3]], b: &[[f64; 3]]| {
            bucket(
                soft_dtw(a, b, cfg.gamma) / w as f64 * cfg.scale,
                cfg.theta,
                cfg.num_buckets,
            )
        };
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut uniform = move || rng.random::<f64>();
        let (mut shortcut, mut total) = (0usize, 0usize);
        for case in 0..4000 {
            // Spacing from 0 to ~30 m, log-spread, so every bucket is visited.
            let spacing = if case % 10 == 0 {
                0.0
            } else {
                30f64.powf(uniform()) - 1.0
            };
            let (speed_a, speed_b) = (2.0 * uniform(), 12.0 * uniform());
            let (ha, hb) = (6.3 * uniform(), 6.3 * uniform());
            let a: Vec<[f64; 3]> = (0..w)
                .map(|t| {
                    let t = t as f64 * 0.1;
                    [speed_a * t * ha.cos(), speed_a * t * ha.sin(), 0.9]
                })
                .collect();
            let b: Vec<[f64; 3]> = (0..w)
                .map(|t| {
                    let t = t as f64 * 0.1;
                    [
                        spacing + speed_b * t * hb.cos(),
                        speed_b * t * hb.sin() + 0.05 * uniform(),
                        0.9,
                    ]
                })
                .collect();
            let got = window_bucket(&a, &b, 0, w, &cfg, &bounds);
            assert_eq!(got, exact(&a, &b), "case {case}: spacing {spacing}");
            let hard = hard_dtw(&a, &b);
            let soft = soft_dtw(&a, &b, cfg.gamma);
            // The bounds themselves: soft ≤ hard, soft ≥ hard − γ ln N.
            assert!(
                soft <= hard + 1e-12 && soft >= hard - bounds.slack - 1e-12,
                "case {case}"
            );
            total += 1;
            shortcut += usize::from(bounds.bucket(&a, &b, &cfg).is_some());
        }
        // Bounds made for another window length, or for a θ ≤ 1 (the log buckets would not
        // grow with the distance), decide nothing.
        let a6 = &[[0.0; 3]; 6];
        let b6 = &[[0.0, 3.0, 0.0]; 6];
        assert_eq!(bounds.bucket(a6, b6, &cfg), None);
        let shrinking = TrpeConfig { theta: 0.5, ..cfg };
        assert_eq!(
            WindowBounds::new(6, &shrinking).bucket(a6, b6, &shrinking),
            None
        );
        assert!(WindowBounds::new(6, &cfg).bucket(a6, b6, &cfg).is_some());
        // Most windows take the shortcut (what makes it worth having).
        assert!(shortcut * 2 > total, "{shortcut} of {total}");
        // Other smoothings and window lengths (a large γ makes the lower bound fall below −1,
        // where bucketing is not monotone: those go to the soft-DTW).
        for (gamma, w) in [(1.0, 6), (3.0, 11), (0.01, 26)] {
            let cfg = TrpeConfig { gamma, ..cfg };
            let bounds = WindowBounds::new(w, &cfg);
            for case in 0..500 {
                let spacing = 20f64.powf(uniform()) - 1.0;
                let track = |x0: f64, v: f64, h: f64, jitter: f64| -> Vec<[f64; 3]> {
                    (0..w)
                        .map(|t| {
                            let t = t as f64 * 0.1;
                            [
                                x0 + v * t * h.cos(),
                                v * t * h.sin() + jitter * t.sin(),
                                0.9,
                            ]
                        })
                        .collect()
                };
                let a = track(0.0, 2.0 * uniform(), 6.3 * uniform(), 0.0);
                let b = track(spacing, 12.0 * uniform(), 6.3 * uniform(), 0.3 * uniform());
                let exact = bucket(
                    soft_dtw(&a, &b, gamma) / w as f64 * cfg.scale,
                    cfg.theta,
                    cfg.num_buckets,
                );
                assert_eq!(
                    window_bucket(&a, &b, 0, w, &cfg, &bounds),
                    exact,
                    "γ {gamma}, w {w}, case {case}"
                );
            }
        }
        // Two parallel tracks spaced so that the scaled distance sits on each log-bucket
        // boundary θ^((k − 1.5)/8), and just either side of it.
        for k in 2..cfg.num_buckets {
            let edge = cfg
                .theta
                .powf((k as f64 - 1.5) / (cfg.num_buckets - 2) as f64);
            for f in [1.0 - 1e-6, 1.0, 1.0 + 1e-6, 1.01, 0.99] {
                let gap = (edge * f / cfg.scale).sqrt();
                let a: Vec<[f64; 3]> = (0..w).map(|t| [0.1 * t as f64, 0.0, 0.0]).collect();
                let b: Vec<[f64; 3]> = (0..w).map(|t| [0.1 * t as f64, gap, 0.0]).collect();
                assert_eq!(
                    window_bucket(&a, &b, 0, w, &cfg, &bounds),
                    exact(&a, &b),
                    "boundary {k} × {f}"
                );
            }
        }
    }

    #[test]
    fn buckets_by_hand() {
        let cfg = TrpeConfig::default();
        let b = |d| bucket(d, cfg.theta, cfg.num_buckets);
        assert_eq!(b(0.0), 0);
        assert_eq!(b(0.4), 0);
        assert_eq!(b(0.6), 1);
        assert_eq!(b(-0.3), 0);
        // 1 + ln(4)/ln(2000)·8 = 2.459 → 2 ; ln(16) → 3.918 → 4 ; ln(100) → 5.846 → 6
        assert_eq!(b(4.0), 2);
        assert_eq!(b(16.0), 4);
        assert_eq!(b(100.0), 6);
        assert_eq!(b(1999.0), 9);
        assert_eq!(b(1e9), 9);

        // Two pedestrians walking in parallel 1 m apart: per-frame distance 1 m² → scaled 4.
        // With γ = 0.1 over 11 frames the soft-min lowers it slightly; still bucket 2.
        let t_in = 20;
        let p0 = traj(t_in, |t| [0.1 * t, 0.0, 0.0]);
        let p1 = traj(t_in, |t| [0.1 * t, 1.0, 0.0]);
        let p2 = traj(t_in, |t| [0.1 * t, 5.0, 0.0]); // 5 m → 100 → 6
        let starts = window_starts(t_in, 10, 10);
        assert_eq!(starts, (0..10).collect::<Vec<_>>());
        let pb = pair_buckets(&[p0.clone(), p1.clone(), p2.clone()], &starts, 10, &cfg);
        let at = |a: usize, bb: usize, l: usize| pb[(a * 3 + bb) * 10 + l];
        for l in 0..10 {
            assert_eq!(at(0, 0, l), 0);
            assert_eq!(at(0, 1, l), 2);
            assert_eq!(at(1, 0, l), 2);
            assert_eq!(at(0, 2, l), 6);
            assert_eq!(at(1, 2, l), 5); // 4 m → 64 → 1 + 8·4.159/7.601 = 5.38 → 5
        }
        // A pedestrian approaching: 10 m then 0.5 m → buckets decrease along the windows.
        let q = traj(t_in, |t| [0.1 * t, 10.0 - 0.5 * t, 0.0]);
        let cb = cross_buckets(&[p0], &[q], &starts, 10, &cfg);
        assert!(cb.windows(2).all(|w| w[0] >= w[1]), "{cb:?}");
        assert!(cb[0] > cb[9]);
    }

    #[test]
    fn window_starts_spread() {
        assert_eq!(window_starts(50, 10, 40), (0..40).collect::<Vec<_>>());
        let s = window_starts(50, 10, 11);
        assert_eq!(s.first(), Some(&0));
        assert_eq!(s.last(), Some(&39));
        assert_eq!(window_starts(50, 10, 1), vec![39]);
    }

    #[test]
    fn token_order_expansion_element_by_element() {
        // 2 query agents (a pedestrian with 5 parts, a vehicle center with 1), 3 key agents
        // with parts [5, 1, 1], L = 3 windows. Agent buckets chosen to encode (a, b, l).
        let (aq, ak, l_n) = (2usize, 3usize, 3usize);
        let agent: Vec<u8> = (0..aq * ak * l_n).map(|x| x as u8).collect();
        let qparts = [5usize, 1];
        let kparts = [5usize, 1, 1];
        let rows = query_agent_buckets(&agent, &qparts, ak, l_n);
        let full = expand_full(&rows, &kparts, l_n);
        let nq = 6 * l_n;
        let nk = 7 * l_n;
        assert_eq!(full.len(), nq * nk);
        // Decode every token index independently of the functions under test.
        let decode = |i: usize, parts: &[usize]| {
            let mut off = 0;
            for (a, &p) in parts.iter().enumerate() {
                if i < off + p * l_n {
                    let r = i - off;
                    return (a, r / l_n, r % l_n);
                }
                off += p * l_n;
            }
            unreachable!()
        };
        for i in 0..nq {
            let (a, _part, l) = decode(i, &qparts);
            for j in 0..nk {
                let (b, _pb, _lb) = decode(j, &kparts);
                assert_eq!(
                    full[i * nk + j],
                    agent[(a * ak + b) * l_n + l],
                    "token ({i},{j})"
                );
            }
        }
    }
}
