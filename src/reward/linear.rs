//! The Bradley–Terry linear baseline of `mpeds reward train --arch linear`: a
//! per-step reward r(o, a) = w·x(o, a), fitted with linfa's logistic regression.
//!
//! With R̂(τ) = Σ_t w·x_t = w·Φ(τ), the preference model P(a ≻ b) = σ(R̂_a − R̂_b) is a
//! logistic regression on the feature difference Φ(τ_a) − Φ(τ_b), without intercept
//! (a constant per-step bias cancels in every difference). Features are the reward
//! model's own input rows (observation + one-hot action, per agent or joint), summed
//! over the episode — and over agents for the per-agent input, which shares w across
//! agents as the neural per-agent model does. Each pair enters once as (Φ_a − Φ_b, y)
//! and once mirrored, so the fit has no side bias. Features are standardised for the
//! solver and the weights mapped back. The result is a one-layer [`Mlp`], so `score`,
//! `filter` and the card work unchanged.

use linfa::prelude::*;
use linfa_logistic::LogisticRegression;
use ndarray::{Array1, Array2};
use serde::{Deserialize, Serialize};

use crate::data::pairs::Pairs;
use crate::data::tensor::StepTensors;
use crate::nn::Mlp;
use crate::reward::{InputLayout, RewardNet};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// L2 weight on the standardised weights (linfa's α; the loss is a sum over the
    /// mirrored pairs, so 1 is mild).
    pub l2: f64,
    /// L-BFGS iterations at most.
    pub max_iterations: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            l2: 1.0,
            max_iterations: 200,
        }
    }
}

/// Φ(τ) for every episode: `[episodes, width]`, summed over steps (and over agents for
/// a per-agent layout).
pub fn episode_features(layout: &InputLayout, data: &StepTensors) -> Array2<f64> {
    let width = layout.input_width();
    let mut step = vec![0.0f32; layout.agents * layout.block_width()];
    let mut phi = Array2::<f64>::zeros((data.episodes, width));
    for (e, mut row) in phi.outer_iter_mut().enumerate() {
        for t in 0..layout.horizon {
            layout.write_step(data, e, t, &mut step);
            // A per-agent layout's row is one block wide: the agents' blocks add up.
            for (c, &v) in step.iter().enumerate() {
                row[c % width] += v as f64;
            }
        }
    }
    phi
}

/// Fits w on the `train_pairs` (indices into `pairs`), standardising the features over
/// the `train_episodes`; returns the linear network.
pub fn fit(
    cfg: &Config,
    layout: &InputLayout,
    data: &StepTensors,
    pairs: &Pairs,
    train_episodes: &[u32],
    train_pairs: &[u32],
) -> Result<RewardNet, String> {
    let phi = episode_features(layout, data);
    let width = phi.ncols();
    // Scale of each feature over the training episodes (constant features get 1).
    let mut scale = vec![1.0f64; width];
    for (j, s) in scale.iter_mut().enumerate() {
        let col: Vec<f64> = train_episodes
            .iter()
            .map(|&e| phi[[e as usize, j]])
            .collect();
        let mean = col.iter().sum::<f64>() / col.len().max(1) as f64;
        let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / col.len().max(1) as f64;
        if var > 1e-12 {
            *s = var.sqrt();
        }
    }
    let rows = 2 * train_pairs.len();
    let mut x = Array2::<f64>::zeros((rows, width));
    let mut y = Array1::<bool>::from_elem(rows, false);
    for (k, &p) in train_pairs.iter().enumerate() {
        let (a, b) = (pairs.a[p as usize] as usize, pairs.b[p as usize] as usize);
        // Each pair is two mirrored rows; a tie says "a wins" on both sides, which
        // is the soft target 0.5 in the logistic loss.
        let target = pairs.y[p as usize];
        let a_wins = target > 0.5;
        for j in 0..width {
            let diff = (phi[[a, j]] - phi[[b, j]]) / scale[j];
            x[[2 * k, j]] = diff;
            x[[2 * k + 1, j]] = -diff;
        }
        y[2 * k] = a_wins || target == 0.5;
        y[2 * k + 1] = !a_wins;
    }
    let dataset = Dataset::new(x, y);
    let model = LogisticRegression::default()
        .alpha(cfg.l2)
        .with_intercept(false)
        .max_iterations(cfg.max_iterations)
        .fit(&dataset)
        .map_err(|e| format!("linear reward model: {e}"))?;
    // linfa calls the more frequent class positive; with mirrored pairs either may be.
    let sign = if model.labels().pos.class { 1.0 } else { -1.0 };
    let mut mlp = Mlp::new(&[width, 1], &mut Rng::new(0));
    for (j, w) in mlp.layers[0].weight.iter_mut().enumerate() {
        *w = (sign * model.params()[j] / scale[j]) as f32;
    }
    mlp.layers[0].bias.fill(0.0);
    Ok(RewardNet::Mlp(mlp))
}
