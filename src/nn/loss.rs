//! Losses with their gradients. Each returns the loss and *overwrites* the gradient buffer.
//!
//! Losses that average over rows take `mean_over`, the divisor: pass the number of rows
//! for a plain mean, or the whole batch's row count when the rows are one shard of it, so
//! that shard gradients sum to the gradient of the batch mean.

use ndarray::{ArrayView2, ArrayViewMut2};

pub use super::math::softplus;
use super::math::{self, multiversion};

/// log σ(x), stable for all x: −softplus(−x).
pub fn log_sigmoid(x: f32) -> f32 {
    -softplus(-x)
}

/// Softmax cross-entropy with integer targets: Σ_rows (logsumexp(l) − l[target]) / mean_over.
/// Writes ∂loss/∂logits into `d_logits`. Panics on a target outside `0..classes`.
pub fn softmax_cross_entropy(
    logits: ArrayView2<f32>,
    targets: &[usize],
    mut d_logits: ArrayViewMut2<f32>,
    mean_over: usize,
) -> f32 {
    assert_eq!(logits.nrows(), targets.len(), "one target per row");
    assert_eq!(logits.dim(), d_logits.dim(), "d_logits shape");
    let classes = logits.ncols();
    assert!(
        targets.iter().all(|&t| t < classes),
        "a target is outside 0..{classes}"
    );
    let logits = logits.as_standard_layout();
    let logits = logits.as_slice().expect("standard layout");
    let total = match d_logits.as_slice_mut() {
        Some(d) => cross_entropy_rows(logits, targets, d, classes, 1.0 / mean_over as f32),
        None => {
            let mut d = vec![0.0; logits.len()];
            let total =
                cross_entropy_rows(logits, targets, &mut d, classes, 1.0 / mean_over as f32);
            d_logits.iter_mut().zip(d).for_each(|(dst, v)| *dst = v);
            total
        }
    };
    (total / mean_over as f64) as f32
}

multiversion! {
    /// Σ over rows of logsumexp − logit[target], and the scaled softmax − one-hot gradient.
    /// Multiversioned so that the fused multiply-adds in `math::exp` are instructions,
    /// not calls to libm's software `fmaf`.
    fn cross_entropy_rows(logits: &[f32], targets: &[usize], d_logits: &mut [f32], classes: usize, inv: f32) -> f64 {
        let mut total = 0.0f64;
        for ((row, d_row), &target) in logits.chunks_exact(classes).zip(d_logits.chunks_exact_mut(classes)).zip(targets) {
            let max = row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            let mut sum = 0.0f32;
            for (d, &v) in d_row.iter_mut().zip(row) {
                *d = math::exp(v - max);
                sum += *d;
            }
            total += (sum.ln() + max - row[target]) as f64;
            let scale = inv / sum;
            d_row.iter_mut().for_each(|d| *d *= scale);
            d_row[target] -= inv;
        }
        total
    }
}

/// Mean squared error Σ (pred − target)² / mean_over (no ½, as in the reference VDN loss).
/// Writes ∂loss/∂pred.
pub fn mse(pred: &[f32], target: &[f32], d_pred: &mut [f32], mean_over: usize) -> f32 {
    assert!(
        pred.len() == target.len() && pred.len() == d_pred.len(),
        "mse lengths"
    );
    let inv = 1.0 / mean_over as f32;
    let mut total = 0.0f64;
    for ((d, &p), &t) in d_pred.iter_mut().zip(pred).zip(target) {
        let err = p - t;
        total += (err * err) as f64;
        *d = 2.0 * err * inv;
    }
    (total / mean_over as f64) as f32
}

/// Bradley–Terry preference loss on predicted returns, the mean over pairs of
/// `−y·log σ(Δ) − (1−y)·log σ(−Δ)` with `Δ = R̂[a] − R̂[b]`: `labels[k] = 1` means episode
/// `a` is preferred, 0 means `b`, values between are soft labels. Computed through softplus
/// so no Δ overflows. Writes ∂loss/∂returns (a scatter-add over the pairs) into
/// `d_returns`, so the network runs once per episode however many pairs use it.
pub fn bradley_terry(
    returns: &[f32],
    pairs: &[(usize, usize)],
    labels: &[f32],
    d_returns: &mut [f32],
) -> f32 {
    assert_eq!(pairs.len(), labels.len(), "one label per pair");
    assert_eq!(returns.len(), d_returns.len(), "d_returns length");
    d_returns.fill(0.0);
    let inv = 1.0 / pairs.len() as f32;
    let mut total = 0.0f64;
    for (&(a, b), &y) in pairs.iter().zip(labels) {
        let delta = returns[a] - returns[b];
        total += (y * softplus(-delta) + (1.0 - y) * softplus(delta)) as f64;
        // d/dΔ = σ(Δ) − y
        let g = (1.0 / (1.0 + (-delta).exp()) - y) * inv;
        d_returns[a] += g;
        d_returns[b] -= g;
    }
    (total / pairs.len() as f64) as f32
}

/// Smoothness penalty of per-step rewards laid out `[episode, step, agent]` (row-major):
/// the mean over episodes of Σ_t Σ_agent (r_{t+1} − r_t)². Writes ∂/∂rewards.
pub fn step_smoothness(rewards: &[f32], steps: usize, agents: usize, d_rewards: &mut [f32]) -> f32 {
    let per_episode = steps * agents;
    assert!(
        per_episode > 0 && rewards.len() % per_episode == 0,
        "rewards must be [episodes, steps, agents]"
    );
    assert_eq!(rewards.len(), d_rewards.len(), "d_rewards length");
    let episodes = rewards.len() / per_episode;
    let inv = 1.0 / episodes as f32;
    d_rewards.fill(0.0);
    let mut total = 0.0f64;
    for (episode, d_episode) in rewards
        .chunks_exact(per_episode)
        .zip(d_rewards.chunks_exact_mut(per_episode))
    {
        for i in agents..per_episode {
            let diff = episode[i] - episode[i - agents];
            total += (diff * diff) as f64;
            d_episode[i] += 2.0 * diff * inv;
            d_episode[i - agents] -= 2.0 * diff * inv;
        }
    }
    (total / episodes as f64) as f32
}

/// Population variance (divide by n), accumulated in f64.
pub fn variance(x: &[f32]) -> f32 {
    let n = x.len() as f64;
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    (x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{
        assert_input_grad_matches, random_array, reference_cross_entropy, to_f64,
    };
    use crate::rng::Rng;
    use ndarray::{Array1, Array2};

    fn assert_slice_grad_matches(x: &[f32], d_x: &[f32], loss: impl Fn(&[f64]) -> f64) {
        let (x, d_x) = (Array1::from_vec(x.to_vec()), Array1::from_vec(d_x.to_vec()));
        assert_input_grad_matches(&x, &d_x, |x| loss(x.as_slice().unwrap()));
    }

    #[test]
    fn cross_entropy_value_and_gradient() {
        let mut rng = Rng::new(41);
        let logits: Array2<f32> = random_array((6, 5), &mut rng) * 3.0;
        let targets = [0, 4, 2, 2, 1, 3];
        let mut d = Array2::zeros((6, 5));
        let loss = softmax_cross_entropy(logits.view(), &targets, d.view_mut(), 6);
        // Direct f64 evaluation of the definition.
        let direct: f64 = logits
            .rows()
            .into_iter()
            .zip(&targets)
            .map(|(row, &t)| {
                row.iter().map(|&v| (v as f64).exp()).sum::<f64>().ln() - row[t] as f64
            })
            .sum::<f64>()
            / 6.0;
        assert!((loss as f64 - direct).abs() < 1e-6, "{loss} vs {direct}");
        assert_input_grad_matches(&logits, &d, |l| reference_cross_entropy(l.view(), &targets));
        assert!((reference_cross_entropy(to_f64(&logits).view(), &targets) - direct).abs() < 1e-12);
        // Huge logits stay finite.
        let big = Array2::from_shape_vec((1, 3), vec![1e4, -1e4, 0.0]).unwrap();
        let mut d = Array2::zeros((1, 3));
        assert_eq!(
            softmax_cross_entropy(big.view(), &[0], d.view_mut(), 1),
            0.0
        );
        assert!(softmax_cross_entropy(big.view(), &[1], d.view_mut(), 1).is_finite());
    }

    #[test]
    fn mse_gradient() {
        let mut rng = Rng::new(42);
        let pred: Vec<f32> = (0..7).map(|_| rng.uniform_f32(-2.0, 2.0)).collect();
        let target: Vec<f32> = (0..7).map(|_| rng.uniform_f32(-2.0, 2.0)).collect();
        let mut d = vec![0.0; 7];
        mse(&pred, &target, &mut d, 7);
        assert_slice_grad_matches(&pred, &d, |p| {
            p.iter()
                .zip(&target)
                .map(|(&p, &t)| (p - t as f64).powi(2))
                .sum::<f64>()
                / 7.0
        });
    }

    #[test]
    fn bradley_terry_gradient_and_stability() {
        let mut rng = Rng::new(43);
        let returns: Vec<f32> = (0..5).map(|_| rng.uniform_f32(-3.0, 3.0)).collect();
        let pairs = [(0, 1), (1, 2), (3, 0), (4, 4), (2, 3), (0, 1)];
        let labels = [1.0, 0.0, 1.0, 1.0, 0.3, 0.0];
        let mut d = vec![0.0; 5];
        let loss = bradley_terry(&returns, &pairs, &labels, &mut d);
        let reference = |r: &[f64]| {
            pairs
                .iter()
                .zip(labels)
                .map(|(&(a, b), y)| {
                    let (y, p) = (y as f64, 1.0 / (1.0 + (-(r[a] - r[b])).exp()));
                    -(y * p.ln() + (1.0 - y) * (1.0 - p).ln())
                })
                .sum::<f64>()
                / pairs.len() as f64
        };
        assert!(
            (loss as f64 - reference(&returns.iter().map(|&v| v as f64).collect::<Vec<_>>())).abs()
                < 1e-6
        );
        assert_slice_grad_matches(&returns, &d, reference);
        // −log σ(x) = softplus(−x) must not overflow for large margins.
        let mut d = vec![0.0; 2];
        let wrong_way = bradley_terry(&[-500.0, 500.0], &[(0, 1)], &[1.0], &mut d);
        assert!((wrong_way - 1000.0).abs() < 1e-3 && d[0] < 0.0);
        assert_eq!(
            bradley_terry(&[500.0, -500.0], &[(0, 1)], &[1.0], &mut d),
            0.0
        );
        assert!((log_sigmoid(-100.0) + 100.0).abs() < 1e-4 && log_sigmoid(100.0).abs() < 1e-30);
    }

    #[test]
    fn smoothness_gradient() {
        let mut rng = Rng::new(44);
        // 2 episodes × 4 steps × 3 agents
        let r: Vec<f32> = (0..24).map(|_| rng.uniform_f32(-1.0, 1.0)).collect();
        let mut d = vec![0.0; 24];
        let s = step_smoothness(&r, 4, 3, &mut d);
        let reference = |r: &[f64]| {
            (0..2)
                .map(|e| {
                    (0..3)
                        .map(|a| {
                            (0..3)
                                .map(|t| {
                                    (r[e * 12 + (t + 1) * 3 + a] - r[e * 12 + t * 3 + a]).powi(2)
                                })
                                .sum::<f64>()
                        })
                        .sum::<f64>()
                })
                .sum::<f64>()
                / 2.0
        };
        assert!(
            (s as f64 - reference(&r.iter().map(|&v| v as f64).collect::<Vec<_>>())).abs() < 1e-5
        );
        assert_slice_grad_matches(&r, &d, reference);
        assert!((variance(&[1.0, 3.0]) - 1.0).abs() < 1e-7);
    }
}
