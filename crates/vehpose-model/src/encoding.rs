//! Fixed (non-learned) sinusoidal encodings.
//!
//! - Temporal encoding of token window `l`: the Transformer sinusoid
//!   `TPE(l)[2i] = sin(l / 10000^{2i/D})`, `TPE(l)[2i+1] = cos(l / 10000^{2i/D})`.
//! - Identity encoding of identity index `id`: a sinusoid with base 100 and the phases swapped
//!   (`IE(id)[2i] = cos(id / 100^{2i/D})`, `IE(id)[2i+1] = sin(…)`), so that TPE(l) + IE(id) ≠
//!   TPE(id) + IE(l). It exists for every index, hence any number of agents.
//!
//! # Identity rule
//! - Evaluation ([`IdentityRule::Ordered`]): pedestrian `p` (input order) gets identity `p`;
//!   vehicle `k` gets identity `P + k`. Deterministic.
//! - Training ([`IdentityRule::Random`]): the pedestrians get a uniformly random permutation
//!   of `0 .. P` and the vehicles `P +` a random permutation of `0 .. K`, drawn per sample from
//!   the caller's seeded generator. The network therefore cannot tie behaviour to an index.
//! - Off (`ModelConfig::identity_encoding = false`): no identity code is added at all.

use rand::Rng;
use rand::seq::SliceRandom;

/// Temporal encoding `[D]` of window `l`.
pub fn temporal(l: usize, d: usize) -> Vec<f32> {
    sinusoid(l as f64, d, 10000.0, false)
}

/// Identity encoding `[D]` of identity `id`.
pub fn identity(id: usize, d: usize) -> Vec<f32> {
    sinusoid(id as f64, d, 100.0, true)
}

fn sinusoid(pos: f64, d: usize, base: f64, swap: bool) -> Vec<f32> {
    (0..d)
        .map(|c| {
            let i = (c / 2) as f64;
            let ang = pos / base.powf(2.0 * i / d as f64);
            let even = c % 2 == 0;
            (if even != swap { ang.sin() } else { ang.cos() }) as f32
        })
        .collect()
}

/// How identities are assigned to the agents of a sample (see the module docs).
pub enum IdentityRule<'a, R: Rng> {
    /// Input order (evaluation).
    Ordered,
    /// Random permutations from this generator (training).
    Random(&'a mut R),
}

/// Identities of `p` pedestrians and `k` vehicles under a rule: `(pedestrians, vehicles)`.
pub fn assign<R: Rng>(
    rule: &mut IdentityRule<'_, R>,
    p: usize,
    k: usize,
) -> (Vec<usize>, Vec<usize>) {
    let mut ped: Vec<usize> = (0..p).collect();
    let mut veh: Vec<usize> = (p..p + k).collect();
    if let IdentityRule::Random(rng) = rule {
        ped.shuffle(*rng);
        veh.shuffle(*rng);
    }
    (ped, veh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn codes_are_distinct_and_bounded() {
        let d = 16;
        assert_eq!(temporal(0, d)[0], 0.0);
        assert_eq!(temporal(0, d)[1], 1.0);
        for a in 0..12 {
            for b in 0..12 {
                if a != b {
                    let x: Vec<f32> = temporal(a, d)
                        .iter()
                        .zip(identity(b, d))
                        .map(|(u, v)| u + v)
                        .collect();
                    let y: Vec<f32> = temporal(b, d)
                        .iter()
                        .zip(identity(a, d))
                        .map(|(u, v)| u + v)
                        .collect();
                    assert!(x.iter().zip(&y).any(|(u, v)| (u - v).abs() > 1e-3));
                }
            }
        }
        assert!(identity(1000, d).iter().all(|v| v.abs() <= 1.0));
    }

    #[test]
    fn identity_rules() {
        let (p, v) = assign::<ChaCha8Rng>(&mut IdentityRule::Ordered, 3, 4);
        assert_eq!(p, vec![0, 1, 2]);
        assert_eq!(v, vec![3, 4, 5, 6]);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut seen = std::collections::HashSet::new();
        for _ in 0..50 {
            let (p, v) = assign(&mut IdentityRule::Random(&mut rng), 3, 4);
            let mut ps = p.clone();
            ps.sort();
            assert_eq!(ps, vec![0, 1, 2]);
            let mut vs = v.clone();
            vs.sort();
            assert_eq!(vs, vec![3, 4, 5, 6]);
            seen.insert(p);
        }
        assert_eq!(seen.len(), 6, "all 3! orders drawn");
    }
}
