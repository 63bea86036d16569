//! Input normalisation of the reward model: each observation feature shifted and scaled
//! to zero mean and unit variance over the training episodes' steps, the network trained
//! on the normalised observations, and the shift and scale folded into its first layer
//! afterwards. A saved model therefore reads raw observations like any other (no new
//! tensors in its file, `score` and `query` unchanged), while training sees inputs of
//! one scale: tag's positions run to several units where velocities stay near 0.1, and
//! the GRU's first layer learnt slowly on them.
//!
//! Joint input has a column per (agent, feature), so each agent's features get their
//! own statistics; per-agent input feeds every agent's block to the same columns, so
//! the statistics pool the agents. Action one-hots are left as they are.

use crate::data::tensor::StepTensors;
use crate::nn::Linear;
use crate::reward::{InputKind, InputLayout, RewardNet};

/// A feature whose spread is below this is only shifted (a constant or padding column).
const MIN_STD: f64 = 1e-6;

/// Shift and scale of each observation feature, `[agents · obs_dim]` (agent-major).
#[derive(Clone, Debug, PartialEq)]
pub struct InputNorm {
    pub mean: Vec<f32>,
    pub scale: Vec<f32>,
}

impl InputNorm {
    /// Statistics over every step of the `episodes` of `data` (in f64, in episode order:
    /// the same numbers whatever the thread count).
    pub fn fit(data: &StepTensors, episodes: &[u32], input: InputKind) -> InputNorm {
        let (n, d, h) = (data.agents, data.obs_dim, data.horizon);
        let pooled = input == InputKind::PerAgent;
        let columns = if pooled { d } else { n * d };
        let (mut sum, mut sq) = (vec![0.0f64; columns], vec![0.0f64; columns]);
        for &e in episodes {
            let at = e as usize * h * n * d;
            for step in data.obs[at..at + h * n * d].chunks_exact(n * d) {
                for (i, &v) in step.iter().enumerate() {
                    let c = if pooled { i % d } else { i };
                    sum[c] += v as f64;
                    sq[c] += v as f64 * v as f64;
                }
            }
        }
        let count = (episodes.len() * h * if pooled { n } else { 1 }).max(1) as f64;
        let (mut mean, mut scale) = (Vec::with_capacity(n * d), Vec::with_capacity(n * d));
        for i in 0..n * d {
            let c = if pooled { i % d } else { i };
            let m = sum[c] / count;
            let std = (sq[c] / count - m * m).max(0.0).sqrt();
            mean.push(m as f32);
            scale.push(if std < MIN_STD {
                1.0
            } else {
                (1.0 / std) as f32
            });
        }
        InputNorm { mean, scale }
    }

    /// A copy of `data` with every observation normalised.
    pub fn apply(&self, data: &StepTensors) -> StepTensors {
        let width = self.mean.len();
        let mut obs = data.obs.clone();
        for step in obs.chunks_exact_mut(width) {
            for ((v, m), s) in step.iter_mut().zip(&self.mean).zip(&self.scale) {
                *v = (*v - m) * s;
            }
        }
        StepTensors {
            obs,
            ids: data.ids.clone(),
            actions: data.actions.clone(),
            pred_reward: data.pred_reward.clone(),
            ..*data
        }
    }

    /// Makes `net`, trained on normalised observations, read raw ones: the first layer's
    /// weight of feature column c becomes W·s_c and its bias b − Σ_c W·s_c·μ_c.
    pub fn fold_into(&self, net: &mut RewardNet, layout: &InputLayout) {
        let first = match net {
            RewardNet::Mlp(mlp) => &mut mlp.layers[0],
            RewardNet::Gru(gru) => &mut gru.encoder,
        };
        let (n, d, block) = (layout.agents, layout.obs_dim, layout.block_width());
        let agents_in_row = n / layout.outputs_per_step();
        for a in 0..agents_in_row {
            for j in 0..d {
                // Per-agent input: every agent's statistics are the pooled ones.
                let feature = a * d + j;
                fold_column(
                    first,
                    a * block + j,
                    self.mean[feature],
                    self.scale[feature],
                );
            }
        }
    }
}

fn fold_column(layer: &mut Linear, column: usize, mean: f32, scale: f32) {
    for r in 0..layer.outputs() {
        let w = layer.weight[[r, column]] * scale;
        layer.weight[[r, column]] = w;
        layer.bias[r] -= w * mean;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EPISODE_LEN;
    use crate::reward::{predict, ModelKind};
    use crate::rng::Rng;

    fn data(episodes: usize, agents: usize, obs_dim: usize) -> StepTensors {
        let mut rng = Rng::new(7);
        let rows = episodes * EPISODE_LEN * agents;
        StepTensors {
            episodes,
            horizon: EPISODE_LEN,
            agents,
            obs_dim,
            ids: (0..episodes as u32).collect(),
            // Features of very different scales and offsets, one constant.
            obs: (0..rows * obs_dim)
                .map(|i| match i % obs_dim {
                    0 => 5.0 + 3.0 * rng.uniform_f32(-1.0, 1.0),
                    1 => 0.01 * rng.uniform_f32(-1.0, 1.0),
                    2 => 0.0,
                    _ => rng.uniform_f32(-1.0, 1.0),
                })
                .collect(),
            actions: (0..rows).map(|i| (i % 5) as u8).collect(),
            pred_reward: None,
        }
    }

    #[test]
    fn normalised_training_data_has_zero_mean_and_unit_variance() {
        let raw = data(6, 3, 4);
        let all: Vec<u32> = (0..6).collect();
        let norm = InputNorm::fit(&raw, &all, InputKind::Joint);
        let x = norm.apply(&raw);
        let width = 3 * 4;
        for c in 0..width {
            let col: Vec<f64> = x
                .obs
                .iter()
                .skip(c)
                .step_by(width)
                .map(|&v| v as f64)
                .collect();
            let m = col.iter().sum::<f64>() / col.len() as f64;
            let v = col.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / col.len() as f64;
            assert!(m.abs() < 1e-4, "column {c} mean {m}");
            // The constant feature is only shifted.
            let expect = if c % 4 == 2 { 0.0 } else { 1.0 };
            assert!((v - expect).abs() < 1e-3, "column {c} variance {v}");
        }
    }

    #[test]
    fn a_folded_network_on_raw_input_predicts_what_it_did_on_normalised_input() {
        for (model, input) in [
            (ModelKind::Mlp, InputKind::Joint),
            (ModelKind::Gru, InputKind::Joint),
            (ModelKind::Mlp, InputKind::PerAgent),
        ] {
            let raw = data(5, 3, 4);
            let all: Vec<u32> = (0..5).collect();
            let layout = InputLayout::new(&raw, 5, input);
            let norm = InputNorm::fit(&raw, &all[..3], input);
            let net = RewardNet::new(model, &layout, 8, &mut Rng::new(3));
            let on_normalised = predict(&net, &layout, &norm.apply(&raw), &all);
            let mut folded = net.clone();
            norm.fold_into(&mut folded, &layout);
            let on_raw = predict(&folded, &layout, &raw, &all);
            for (a, b) in on_normalised.iter().zip(&on_raw) {
                assert!(
                    (a - b).abs() < 1e-4 * (1.0 + a.abs()),
                    "{model:?} {input:?}: {a} vs {b}"
                );
            }
        }
    }
}
