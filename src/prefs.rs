//! Simulated human feedback: Bradley–Terry preferences over pairs of episodes.
//!
//! P(a ≻ b) = σ(steepness · (z(R_a) − z(R_b))), with z a normalisation of the true
//! returns over the dataset, and the label drawn y ~ Bernoulli(P). The paper
//! standardises the returns (`zscore`); the reference code divides by their range.

use crate::rng::Rng;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Normalize {
    /// (R − mean) / std: the paper's "standardised" returns.
    Zscore,
    /// R / (max − min): the reference code's scaling.
    Range,
}

named_enum!(Normalize, "normalisation": Zscore = "zscore", Range = "range");

/// A pair of episodes without its order: (smaller, larger), how a pair is keyed
/// wherever (a, b) and (b, a) are the same comparison.
pub fn unordered(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// The normalised returns; a constant set of returns maps to all zeros (no preference).
pub fn normalize(returns: &[f32], how: Normalize) -> Vec<f64> {
    let n = returns.len().max(1) as f64;
    let mean = returns.iter().map(|&r| r as f64).sum::<f64>() / n;
    let scale = match how {
        Normalize::Zscore => (returns
            .iter()
            .map(|&r| (r as f64 - mean).powi(2))
            .sum::<f64>()
            / n)
            .sqrt(),
        Normalize::Range => {
            let (lo, hi) = returns
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &r| {
                    (a.min(r as f64), b.max(r as f64))
                });
            hi - lo
        }
    };
    if !(scale > 0.0) {
        return vec![0.0; returns.len()];
    }
    returns.iter().map(|&r| (r as f64 - mean) / scale).collect()
}

pub fn sigmoid(x: f64) -> f64 {
    if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    }
}

/// `count` pairs of distinct indices in 0..n, uniform over ordered pairs.
pub fn draw_pairs(n: usize, count: usize, rng: &mut Rng) -> Vec<(u32, u32)> {
    assert!(n >= 2);
    (0..count)
        .map(|_| {
            let a = rng.below(n as u32);
            let mut b = rng.below(n as u32 - 1);
            if b >= a {
                b += 1;
            }
            (a, b)
        })
        .collect()
}

/// (p, y) for one pair of normalised returns.
pub fn label(z_a: f64, z_b: f64, steepness: f64, rng: &mut Rng) -> (f64, u8) {
    let p = sigmoid(steepness * (z_a - z_b));
    (p, (rng.unit_f64() < p) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_follow_the_bradley_terry_probability() {
        let mut rng = Rng::new(3);
        let (mut ones, n) = (0u32, 200_000);
        for _ in 0..n {
            ones += label(0.3, 0.1, 5.0, &mut rng).1 as u32;
        }
        let p = sigmoid(1.0);
        let rate = ones as f64 / n as f64;
        assert!((rate - p).abs() < 0.005, "{rate} vs {p}");
    }

    #[test]
    fn normalisations() {
        let z = normalize(&[1.0, 2.0, 3.0], Normalize::Zscore);
        assert!((z[2] - 1.224_744_87).abs() < 1e-6);
        let r = normalize(&[1.0, 2.0, 3.0], Normalize::Range);
        assert!((r[2] - r[0] - 1.0).abs() < 1e-12);
        assert_eq!(normalize(&[4.0, 4.0], Normalize::Zscore), vec![0.0, 0.0]);
    }

    #[test]
    fn pairs_are_distinct_and_uniform() {
        let mut rng = Rng::new(1);
        let pairs = draw_pairs(4, 120_000, &mut rng);
        assert!(pairs.iter().all(|(a, b)| a != b && *a < 4 && *b < 4));
        let mut counts = [0u32; 4];
        for (a, _) in &pairs {
            counts[*a as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (29_000..31_000).contains(&c)),
            "{counts:?}"
        );
    }
}
