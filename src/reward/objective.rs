//! The reward model's objective (the paper's eq. 1–2) and one update on it:
//!
//! ```text
//! L(φ) = −E_pairs log σ(y·(R̂_a − R̂_b)) + α / Var(r̂) · E_episodes Σ_t ‖r̂_{t+1} − r̂_t‖²
//! ```
//!
//! with R̂ = Σ_t r̂ the predicted return and y = ±1 from the 0/1 label. `var_scale =
//! false` drops the 1/Var(r̂) (the reference code's plain α). Var(r̂) is the variance of
//! the minibatch's rewards, and the gradient goes through it.
//!
//! [`Objective`] is the loss and its gradient on a minibatch's rewards; [`Learner`]
//! runs the network forward over fixed batch shards, the objective, the backward and
//! one clipped AdamW step. The training loop ([`super::reward::Trainer`]) decides
//! which episodes and pair terms make a minibatch.

use ndarray::{ArrayView2, ArrayView3};
use serde::Serialize;

use crate::data::tensor::StepTensors;
use crate::nn::{
    bradley_terry, shard_ranges, step_smoothness, variance, Adam, GruNetTape, LrSchedule, MlpTape,
    Params, Shards,
};
use crate::reward::model::{
    episode_major_to_time_major, episode_returns, time_major_to_episode_major, InputLayout,
    RewardNet,
};

/// The pair terms of one minibatch. Index `i < batch` is the minibatch's episode i
/// (gradient flows to it); `i ≥ batch` is the constant `constants[i − batch]` (a
/// partner's cached return).
#[derive(Clone, Debug, Default)]
pub struct BatchPairs {
    pub pairs: Vec<(usize, usize)>,
    /// 1 when the first index is preferred.
    pub labels: Vec<f32>,
    pub constants: Vec<f32>,
    /// The number of pairs the terms stand for: the preference loss is Σ terms / weight.
    pub weight: f64,
}

impl BatchPairs {
    /// Pairs whose episodes are all in the minibatch (what the benchmark times).
    pub fn within(pairs: Vec<(usize, usize)>, labels: Vec<f32>) -> BatchPairs {
        let weight = pairs.len() as f64;
        BatchPairs {
            pairs,
            labels,
            constants: Vec::new(),
            weight,
        }
    }

    pub(crate) fn clear(&mut self) {
        self.pairs.clear();
        self.labels.clear();
        self.constants.clear();
        self.weight = 0.0;
    }
}

/// The parts of one minibatch's loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepLoss {
    pub total: f32,
    /// Mean Bradley–Terry term.
    pub preference: f32,
    /// Mean over episodes of Σ_t Σ_k (r̂_{t+1} − r̂_t)².
    pub smoothness: f32,
    /// α/Var(r̂) (or α): the smoothness weight at this minibatch.
    pub smooth_scale: f32,
}

/// The objective on a minibatch's rewards, with ∂L/∂rewards in [`Objective::d_rewards`].
#[derive(Clone, Debug, Default)]
pub struct Objective {
    returns: Vec<f32>,
    extended: Vec<f32>,
    d_extended: Vec<f32>,
    d_smooth: Vec<f32>,
    /// ∂L/∂rewards, `[episode, t, k]`, after [`Objective::evaluate`].
    pub d_rewards: Vec<f32>,
}

impl Objective {
    /// L on rewards `[episode, t, k]` (`horizon` steps, k = `outputs_per_step`): the
    /// preference loss of `pairs` on the returns plus the smoothness term, and its
    /// gradient.
    pub fn evaluate(
        &mut self,
        rewards: &[f32],
        (horizon, outputs_per_step): (usize, usize),
        pairs: &BatchPairs,
        alpha: f32,
        var_scale: bool,
    ) -> StepLoss {
        let per_episode = horizon * outputs_per_step;
        let episodes = rewards.len() / per_episode;
        episode_returns(rewards, horizon, outputs_per_step, &mut self.returns);
        self.extended.clear();
        self.extended.extend_from_slice(&self.returns);
        self.extended.extend_from_slice(&pairs.constants);
        self.d_extended.resize(self.extended.len(), 0.0);
        let preference = if pairs.pairs.is_empty() {
            self.d_extended.fill(0.0);
            0.0
        } else {
            let mean = bradley_terry(
                &self.extended,
                &pairs.pairs,
                &pairs.labels,
                &mut self.d_extended,
            );
            // bradley_terry averages over its terms; rescale to Σ terms / weight.
            let rescale = (pairs.pairs.len() as f64 / pairs.weight) as f32;
            self.d_extended.iter_mut().for_each(|d| *d *= rescale);
            mean * rescale
        };
        self.d_smooth.resize(rewards.len(), 0.0);
        let smoothness = step_smoothness(rewards, horizon, outputs_per_step, &mut self.d_smooth);
        // α·S/Var(r̂) is differentiated through Var too: the term is then invariant to the
        // rewards' scale, and shrinking the rewards does not make it stronger (with Var
        // held constant that feedback collapses the rewards to a constant).
        let (smooth_scale, mean, d_var) = if var_scale {
            let n = rewards.len() as f64;
            let mean = rewards.iter().map(|&r| r as f64).sum::<f64>() / n;
            let var = variance(rewards) as f64 + 1e-8;
            let scale = alpha as f64 / var;
            // ∂(α·S/V)/∂r_i ∋ −α·S/V² · 2(r_i − μ)/n
            let d_var = -(alpha as f64) * smoothness as f64 / (var * var) * 2.0 / n;
            (scale as f32, mean as f32, d_var as f32)
        } else {
            (alpha, 0.0, 0.0)
        };
        self.d_rewards.resize(rewards.len(), 0.0);
        for (e, ((d, s), r)) in self
            .d_rewards
            .chunks_exact_mut(per_episode)
            .zip(self.d_smooth.chunks_exact(per_episode))
            .zip(rewards.chunks_exact(per_episode))
            .enumerate()
            .take(episodes)
        {
            let d_return = self.d_extended[e];
            for ((d, &s), &r) in d.iter_mut().zip(s).zip(r) {
                *d = d_return + smooth_scale * s + d_var * (r - mean);
            }
        }
        StepLoss {
            total: preference + smooth_scale * smoothness,
            preference,
            smoothness,
            smooth_scale,
        }
    }

    /// The minibatch's returns from the last [`Objective::evaluate`].
    pub fn returns(&self) -> &[f32] {
        &self.returns
    }
}

/// What one update uses: the optimiser, the objective's weights and the batch shards
/// ([`super::reward::Config::update`] picks them out of the trainer's config).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateConfig {
    /// Peak AdamW learning rate of the cosine schedule, restarted every `lr_period`.
    pub lr: f32,
    pub lr_period: u64,
    pub weight_decay: f32,
    pub adam_eps: f32,
    pub max_grad_norm: f32,
    /// α and whether it is divided by Var(r̂).
    pub alpha: f32,
    pub var_scale: bool,
    /// Fixed batch shards run in parallel (at least 1).
    pub shards: usize,
}

/// The network, its optimiser and the per-shard buffers: one clipped AdamW update per
/// [`Learner::step`]. The trainer and `benches/reward.rs` both run this.
pub struct Learner {
    pub net: RewardNet,
    /// The summed (clipped, after `step`) gradient of the last update.
    pub grads: RewardNet,
    pub layout: InputLayout,
    adam: Adam,
    schedule: LrSchedule,
    alpha: f32,
    var_scale: bool,
    max_grad_norm: f32,
    shards: Shards<Shard>,
    objective: Objective,
    rewards: Vec<f32>,
}

impl Learner {
    pub fn new(cfg: &UpdateConfig, layout: InputLayout, net: RewardNet) -> Learner {
        let grads = net.zeros_like();
        let shards = Shards::new(cfg.shards.max(1), |_| Shard {
            input: Vec::new(),
            mlp: MlpTape::default(),
            gru: GruNetTape::default(),
            rewards: Vec::new(),
            d_out: Vec::new(),
            grads: net.zeros_like(),
        });
        Learner {
            net,
            grads,
            layout,
            adam: Adam::adamw(cfg.adam_eps, cfg.weight_decay),
            schedule: LrSchedule::CosineRestarts {
                peak: cfg.lr,
                end: 0.0,
                period: cfg.lr_period,
            },
            alpha: cfg.alpha,
            var_scale: cfg.var_scale,
            max_grad_norm: cfg.max_grad_norm,
            shards,
            objective: Objective::default(),
            rewards: Vec::new(),
        }
    }

    /// Forward, loss and backward on the minibatch `batch` (episode indices into
    /// `data`); leaves the summed, unclipped gradient in `self.grads`.
    pub fn compute_grads(
        &mut self,
        data: &StepTensors,
        batch: &[u32],
        pairs: &BatchPairs,
    ) -> StepLoss {
        let ranges = shard_ranges(batch.len(), self.shards.len());
        let per_episode = self.layout.per_episode();
        let (net, layout) = (&self.net, &self.layout);
        // A minibatch smaller than the shard count leaves some shards empty: they hold
        // no rewards and contribute a zero gradient.
        self.shards.run(|i, shard| {
            if ranges[i].is_empty() {
                shard.rewards.clear();
            } else {
                forward_train(net, layout, data, &batch[ranges[i].clone()], shard);
            }
        });
        self.rewards.clear();
        for shard in self.shards.states() {
            self.rewards.extend_from_slice(&shard.rewards);
        }
        let loss = self.objective.evaluate(
            &self.rewards,
            (self.layout.horizon, self.layout.outputs_per_step()),
            pairs,
            self.alpha,
            self.var_scale,
        );
        let d_rewards = &self.objective.d_rewards;
        self.shards.run(|i, shard| {
            let rows = ranges[i].start * per_episode..ranges[i].end * per_episode;
            if rows.is_empty() {
                shard.grads.set_zero();
            } else {
                backward(net, layout, &d_rewards[rows], shard);
            }
        });
        self.shards.sum_into(&mut self.grads, |shard| &shard.grads);
        loss
    }

    /// One update: gradients, clip, AdamW at the scheduled rate. Returns the loss
    /// before it.
    pub fn step(&mut self, data: &StepTensors, batch: &[u32], pairs: &BatchPairs) -> StepLoss {
        let loss = self.compute_grads(data, batch, pairs);
        self.grads.clip_global_norm(self.max_grad_norm);
        let lr = self.schedule.at(self.adam.updates());
        self.adam.step(&mut self.net, &self.grads, lr);
        loss
    }

    /// The minibatch's predicted returns from the last forward (before the update).
    pub fn returns(&self) -> &[f32] {
        self.objective.returns()
    }

    pub fn updates(&self) -> u64 {
        self.adam.updates()
    }
}

/// Per-shard buffers, reused across updates.
struct Shard {
    input: Vec<f32>,
    mlp: MlpTape,
    gru: GruNetTape,
    /// `[e, t, k]` rewards of this shard's episodes.
    rewards: Vec<f32>,
    /// ∂L/∂output in the network's row order.
    d_out: Vec<f32>,
    grads: RewardNet,
}

/// Training forward of `episodes`; leaves their rewards in `shard.rewards`.
fn forward_train(
    net: &RewardNet,
    layout: &InputLayout,
    data: &StepTensors,
    episodes: &[u32],
    shard: &mut Shard,
) {
    let (k, width) = (layout.outputs_per_step(), layout.input_width());
    let rows = episodes.len() * layout.per_episode();
    shard.rewards.resize(rows, 0.0);
    match net {
        RewardNet::Mlp(mlp) => {
            layout.encode_batch_major(data, episodes, &mut shard.input);
            let x = ArrayView2::from_shape((rows, width), &shard.input).expect("input shape");
            mlp.forward_train(x, &mut shard.mlp);
            shard
                .rewards
                .copy_from_slice(shard.mlp.output().as_slice().expect("contiguous output"));
        }
        RewardNet::Gru(gru) => {
            layout.encode_time_major(data, episodes, &mut shard.input);
            let batch = episodes.len() * k;
            let x = ArrayView3::from_shape((layout.horizon, batch, width), &shard.input)
                .expect("input shape");
            gru.forward_train(x, &mut shard.gru);
            let out = shard.gru.output_rows();
            let out = out.as_slice().expect("contiguous output");
            time_major_to_episode_major(
                out,
                (episodes.len(), layout.horizon),
                k,
                &mut shard.rewards,
            );
        }
    }
}

/// Backward of the last [`forward_train`] from ∂L/∂rewards (`[e, t, k]`).
fn backward(net: &RewardNet, layout: &InputLayout, d_rewards: &[f32], shard: &mut Shard) {
    let k = layout.outputs_per_step();
    let rows = d_rewards.len();
    shard.grads.set_zero();
    shard.d_out.resize(rows, 0.0);
    match (net, &mut shard.grads) {
        (RewardNet::Mlp(mlp), RewardNet::Mlp(grads)) => {
            shard.d_out.copy_from_slice(d_rewards);
            let d = ArrayView2::from_shape((rows, 1), &shard.d_out).expect("d_out shape");
            mlp.backward(&mut shard.mlp, d, grads);
        }
        (RewardNet::Gru(gru), RewardNet::Gru(grads)) => {
            let episodes = rows / layout.per_episode();
            episode_major_to_time_major(d_rewards, (episodes, layout.horizon), k, &mut shard.d_out);
            let d = ArrayView2::from_shape((rows, 1), &shard.d_out).expect("d_out shape");
            gru.backward_rows(&mut shard.gru, d, grads);
        }
        _ => unreachable!("gradient holder built from the same network"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EPISODE_LEN;
    use crate::reward::{InputKind, ModelKind};
    use crate::rng::Rng;

    #[test]
    fn a_minibatch_smaller_than_the_shard_count_still_steps() {
        let data = StepTensors {
            episodes: 2,
            horizon: EPISODE_LEN,
            agents: 2,
            obs_dim: 3,
            ids: vec![0, 1],
            obs: (0..2 * EPISODE_LEN * 2 * 3)
                .map(|i| (i % 7) as f32 * 0.1)
                .collect(),
            actions: (0..2 * EPISODE_LEN * 2).map(|i| (i % 4) as u8).collect(),
            pred_reward: None,
        };
        for model in [ModelKind::Mlp, ModelKind::Gru] {
            let cfg = UpdateConfig {
                lr: 1e-3,
                lr_period: 200,
                weight_decay: 1e-4,
                adam_eps: 1e-5,
                max_grad_norm: 0.5,
                alpha: 1.0,
                var_scale: true,
                shards: 3,
            };
            let layout = InputLayout::new(&data, 4, InputKind::PerAgent);
            let net = RewardNet::new(model, &layout, 4, &mut Rng::new(1));
            let mut learner = Learner::new(&cfg, layout, net);
            let pairs = BatchPairs {
                pairs: vec![(0, 1)],
                labels: vec![1.0],
                constants: vec![0.5],
                weight: 1.0,
            };
            let loss = learner.step(&data, &[1], &pairs);
            assert!(loss.total.is_finite() && learner.returns().len() == 1);
            assert!(learner.grads.global_norm() > 0.0);
        }
    }
}
