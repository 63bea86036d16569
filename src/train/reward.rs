//! Reward model from preferences: a per-step reward r̂(o, a) fitted to a labelled
//! dataset's pairs with the paper's loss (§4.4, eq. 1–2)
//!
//! ```text
//! L(φ) = −E_pairs log σ(y·(R̂_a − R̂_b)) + α / Var(r̂) · E_episodes Σ_t ‖r̂_{t+1} − r̂_t‖²
//! ```
//!
//! with R̂ = Σ_t r̂ the predicted return and y = ±1 from the 0/1 label. `var_scale =
//! false` drops the 1/Var(r̂) (the reference code's plain α). Var(r̂) is the variance of
//! the minibatch's rewards, and the gradient goes through it.
//!
//! Sections, top to bottom: the [`Config`]; the network ([`RewardNet`], input
//! [`Layout`]); one update ([`Learner`], the code path the perf-anchor bench times);
//! the training loop ([`Trainer`]: split, epochs, evaluation, early stopping); the
//! report (the only place ground truth is read, after the weights are final); the
//! model directory and the `score` inference helper.
//!
//! # Why an epoch costs O(unique steps)
//! Pairs are drawn uniformly over the whole dataset, so almost no pair has both
//! episodes in one minibatch of 256. An epoch therefore visits every training episode
//! once, in minibatches; each minibatch runs its episodes forward once and takes, for
//! every pair touching one of them, the pair term with the partner's return from a
//! cache (refreshed from every forward and by a full inference pass per epoch, so at
//! most one epoch old) and the gradient through the minibatch side only. A pair whose
//! two episodes share the minibatch gets its gradient through both. Over an epoch each
//! side of each pair contributes once, so the summed gradient is that of the full
//! objective (with partner values up to an epoch stale) for the cost of one
//! forward/backward per step row.

use std::path::{Path, PathBuf};
use std::time::Instant;

use ndarray::{ArrayView2, ArrayView3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::manifest::{dataset_parent, sha256_file, LineageStep, Parent};
use crate::data::pairs::{load_pairs, Pairs};
use crate::data::score::{write_scores, ScoreSummary};
use crate::data::tensor::{load_steps, StepTensors};
use crate::data::{DataError, Dataset, OutputDir, PAIRS_FILE};
use crate::env::{EnvKind, EPISODE_LEN};
use crate::nn::{
    bradley_terry, shard_ranges, step_smoothness, variance, Adam, GruNet, GruNetTape, LrSchedule,
    Mlp, MlpTape, MlpWorkspace, NnError, Params, Shards, Tensor, TensorMut, CARD_FILE,
    WEIGHTS_FILE,
};
use crate::rng::Rng;

// ================================================================================
// Config
// ================================================================================

/// Every hyper-parameter of a reward-model run; saved into the model card. Defaults
/// ([`Config::for_env`]) are the reference code's (`train/reward_model.py`,
/// `scripts/train_all_*.sh`) unless a field says otherwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// `mlp` (paper and reference code for spread and reference) or `gru` (tag).
    pub model: ModelKind,
    /// `joint`: one r̂ of all agents' observations and actions (the default: on a
    /// 4,800-episode spread mix it ranked held-out episodes better, Spearman 0.85–0.87
    /// against 0.83–0.85, at a third of the compute); `per-agent`: r̂(o_i, a_i) for each
    /// agent, summed over agents (the reference code's choice).
    pub input: InputKind,
    /// Hidden width: 128 for spread, 64 for reference and tag (`ff_layer_dim`).
    pub hidden: usize,
    /// α, the weight of the temporal smoothness term (paper and scripts: 1).
    pub alpha: f32,
    /// Divide α by Var(r̂) as the paper's eq. 1 does (spread's default); false is the
    /// reference code's plain α, the default for reference and tag, where α/Var(r̂) with
    /// α = 1 over-smooths: on 9,600-episode Diversified mixes it left held-out pair
    /// accuracy at chance (reference: Spearman 0.01 against 0.88 with plain α; tag:
    /// accuracy against noiseless labels 0.50 against 0.72).
    pub var_scale: bool,
    /// Peak AdamW learning rate (1e-3).
    pub lr: f32,
    /// The cosine schedule restarts every this many updates (200).
    pub lr_period: u64,
    /// AdamW's decoupled weight decay (1e-4).
    pub weight_decay: f32,
    /// Adam's epsilon (1e-5).
    pub adam_eps: f32,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f32,
    /// Episodes per minibatch (256), each with every training pair that touches it.
    pub batch_episodes: usize,
    /// Passes over the training episodes. The reference runs 100; 60 (joint input) fit
    /// the 5-minute budget on the full spread mix (38,400 episodes, 2 shared cores).
    pub epochs: usize,
    /// Stop after this many epochs without a lower held-out loss (0: never stop early).
    pub patience: usize,
    /// Share of episodes held out (0.1); every pair touching one of them is held out.
    pub val_fraction: f64,
    /// Seeds the initialisation, the split and the minibatch order.
    pub seed: u64,
    /// Fixed batch shards run in parallel: results depend on this, never on the thread
    /// count.
    pub shards: usize,
}

impl Config {
    /// The paper's and reference code's settings for `env`.
    pub fn for_env(env: EnvKind) -> Config {
        let (model, hidden) = match env {
            EnvKind::Spread => (ModelKind::Mlp, 128),
            EnvKind::Reference => (ModelKind::Mlp, 64),
            EnvKind::Tag | EnvKind::TagRaw => (ModelKind::Gru, 64),
        };
        Config {
            model,
            input: InputKind::Joint,
            hidden,
            alpha: 1.0,
            var_scale: env == EnvKind::Spread,
            lr: 1e-3,
            lr_period: 200,
            weight_decay: 1e-4,
            adam_eps: 1e-5,
            max_grad_norm: 0.5,
            batch_episodes: 256,
            epochs: 60,
            patience: 5,
            val_fraction: 0.1,
            seed: 0,
            shards: 2,
        }
    }

    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |msg: &str| Err(msg.to_string());
        if self.hidden == 0 {
            return bad("--hidden must be at least 1");
        }
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return bad("--alpha must be a finite number ≥ 0");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("--lr must be a positive number");
        }
        if self.batch_episodes == 0 {
            return bad("--batch-episodes must be at least 1");
        }
        if self.epochs == 0 {
            return bad("--epochs must be at least 1");
        }
        if !(0.0..1.0).contains(&self.val_fraction) {
            return bad("--val-fraction must be in [0, 1)");
        }
        if self.shards == 0 || self.lr_period == 0 {
            return bad("shards and lr_period must be at least 1");
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// Linear → ReLU → Linear → ReLU → Linear(1) per step.
    Mlp,
    /// Linear → ReLU → GRU → Linear → ReLU → Linear(1) over the episode.
    Gru,
    /// One Linear(1) per step, fitted as a Bradley–Terry logistic regression with
    /// linfa ([`super::reward_linear`]): the classical baseline.
    Linear,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputKind {
    PerAgent,
    Joint,
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mlp" => Ok(ModelKind::Mlp),
            "gru" => Ok(ModelKind::Gru),
            "linear" => Ok(ModelKind::Linear),
            _ => Err(format!("unknown model '{s}': expected mlp, gru or linear")),
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ModelKind::Mlp => "mlp",
            ModelKind::Gru => "gru",
            ModelKind::Linear => "linear",
        })
    }
}

impl std::str::FromStr for InputKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "per-agent" => Ok(InputKind::PerAgent),
            "joint" => Ok(InputKind::Joint),
            _ => Err(format!("unknown input '{s}': expected per-agent or joint")),
        }
    }
}

impl std::fmt::Display for InputKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            InputKind::PerAgent => "per-agent",
            InputKind::Joint => "joint",
        })
    }
}

/// What can go wrong in training or scoring; each message names its file.
#[derive(Debug, thiserror::Error)]
pub enum RewardError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Nn(#[from] NnError),
    #[error("{0}")]
    Config(String),
}

pub type Result<T, E = RewardError> = std::result::Result<T, E>;

// ================================================================================
// The network and its input
// ================================================================================

/// How a step becomes network input: per agent `[o_i, one-hot a_i]`, or all agents'
/// blocks concatenated (joint).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    pub agents: usize,
    pub obs_dim: usize,
    pub num_actions: usize,
    pub input: InputKind,
}

impl Layout {
    pub fn new(data: &StepTensors, num_actions: usize, input: InputKind) -> Layout {
        Layout {
            agents: data.agents,
            obs_dim: data.obs_dim,
            num_actions,
            input,
        }
    }

    /// Rewards the network predicts per step: one per agent, or one (joint).
    pub fn outputs_per_step(&self) -> usize {
        match self.input {
            InputKind::PerAgent => self.agents,
            InputKind::Joint => 1,
        }
    }

    /// Width of one network input row.
    pub fn input_width(&self) -> usize {
        (self.obs_dim + self.num_actions) * self.agents / self.outputs_per_step()
    }

    /// Rewards per episode, `T · outputs_per_step`.
    fn per_episode(&self) -> usize {
        EPISODE_LEN * self.outputs_per_step()
    }

    /// One agent's block: its observation, then its action one-hot.
    fn write_agent(&self, data: &StepTensors, e: usize, t: usize, dst: &mut [f32]) {
        let (n, d, f) = (self.agents, self.obs_dim, self.obs_dim + self.num_actions);
        let step = e * EPISODE_LEN + t;
        let obs = &data.obs[step * n * d..(step + 1) * n * d];
        let actions = &data.actions[step * n..(step + 1) * n];
        for (i, block) in dst.chunks_exact_mut(f).enumerate() {
            block[..d].copy_from_slice(&obs[i * d..(i + 1) * d]);
            block[d..].fill(0.0);
            block[d + actions[i] as usize] = 1.0;
        }
    }

    /// `[e, t, agent, features]` for the given episodes: rows in reward order.
    fn encode_batch_major(&self, data: &StepTensors, episodes: &[u32], out: &mut Vec<f32>) {
        let per_step = self.agents * (self.obs_dim + self.num_actions);
        out.resize(episodes.len() * EPISODE_LEN * per_step, 0.0);
        for (k, &e) in episodes.iter().enumerate() {
            for t in 0..EPISODE_LEN {
                let at = (k * EPISODE_LEN + t) * per_step;
                self.write_agent(data, e as usize, t, &mut out[at..at + per_step]);
            }
        }
    }

    /// `[t, e, agent, features]`: the GRU's time-major layout.
    fn encode_time_major(&self, data: &StepTensors, episodes: &[u32], out: &mut Vec<f32>) {
        let per_step = self.agents * (self.obs_dim + self.num_actions);
        let batch = episodes.len();
        out.resize(batch * EPISODE_LEN * per_step, 0.0);
        for t in 0..EPISODE_LEN {
            for (k, &e) in episodes.iter().enumerate() {
                let at = (t * batch + k) * per_step;
                self.write_agent(data, e as usize, t, &mut out[at..at + per_step]);
            }
        }
    }
}

/// The reward network. Tensor names are the layers' own (`0.weight` … for the MLP,
/// `encoder.…`, `gru.…`, `head.…` for the GRU), as in PyTorch.
#[derive(Clone, Debug, PartialEq)]
pub enum RewardNet {
    Mlp(Mlp),
    Gru(GruNet),
}

impl RewardNet {
    /// `in-hidden-hidden-1` MLP, or Linear(hidden)+ReLU → GRU(hidden) → Linear(hidden)+ReLU
    /// → Linear(1) (the reference tag RNN's shape), initialised from `rng`.
    pub fn new(model: ModelKind, layout: &Layout, hidden: usize, rng: &mut Rng) -> RewardNet {
        let inputs = layout.input_width();
        match model {
            ModelKind::Mlp => RewardNet::Mlp(Mlp::new(&[inputs, hidden, hidden, 1], rng)),
            ModelKind::Gru => {
                RewardNet::Gru(GruNet::new(inputs, hidden, hidden, &[hidden, 1], rng))
            }
            ModelKind::Linear => RewardNet::Mlp(Mlp::new(&[inputs, 1], rng)),
        }
    }
}

impl Params for RewardNet {
    fn params(&self) -> Vec<Tensor<'_>> {
        match self {
            RewardNet::Mlp(m) => m.params(),
            RewardNet::Gru(g) => g.params(),
        }
    }
    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        match self {
            RewardNet::Mlp(m) => m.params_mut(),
            RewardNet::Gru(g) => g.params_mut(),
        }
    }
}

/// Σ_t (Σ_k r) per episode of rewards laid out `[episode, t, k]`: the one summation
/// order used for training, evaluation and `score`, so they agree to the bit.
pub fn episode_returns(rewards: &[f32], outputs_per_step: usize, out: &mut Vec<f32>) {
    out.clear();
    out.extend(
        rewards
            .chunks_exact(EPISODE_LEN * outputs_per_step)
            .map(|episode| {
                episode
                    .chunks_exact(outputs_per_step)
                    .map(|step| step.iter().sum::<f32>())
                    .sum::<f32>()
            }),
    );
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
    layout: &Layout,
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
            let x = ArrayView3::from_shape((EPISODE_LEN, batch, width), &shard.input)
                .expect("input shape");
            gru.forward_train(x, &mut shard.gru);
            let out = shard.gru.output_rows();
            let out = out.as_slice().expect("contiguous output");
            time_major_to_episode_major(out, episodes.len(), k, &mut shard.rewards);
        }
    }
}

/// Rows `t·(E·k) + e·k + i` → `(e·T + t)·k + i`.
fn time_major_to_episode_major(src: &[f32], episodes: usize, k: usize, dst: &mut [f32]) {
    for t in 0..EPISODE_LEN {
        for e in 0..episodes {
            let from = (t * episodes + e) * k;
            let to = (e * EPISODE_LEN + t) * k;
            dst[to..to + k].copy_from_slice(&src[from..from + k]);
        }
    }
}

fn episode_major_to_time_major(src: &[f32], episodes: usize, k: usize, dst: &mut [f32]) {
    for e in 0..episodes {
        for t in 0..EPISODE_LEN {
            let from = (e * EPISODE_LEN + t) * k;
            let to = (t * episodes + e) * k;
            dst[to..to + k].copy_from_slice(&src[from..from + k]);
        }
    }
}

/// Backward of the last [`forward_train`] from ∂L/∂rewards (`[e, t, k]`).
fn backward(net: &RewardNet, layout: &Layout, d_rewards: &[f32], shard: &mut Shard) {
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
            episode_major_to_time_major(d_rewards, episodes, k, &mut shard.d_out);
            let d = ArrayView2::from_shape((rows, 1), &shard.d_out).expect("d_out shape");
            gru.backward_rows(&mut shard.gru, d, grads);
        }
        _ => unreachable!("gradient holder built from the same network"),
    }
}

/// Episodes per inference chunk: fixed, so predictions never depend on the thread count.
const INFER_CHUNK: usize = 256;

/// No-grad rewards `[episode, t, k]` of `episodes`, in chunks on the rayon pool.
pub fn predict(net: &RewardNet, layout: &Layout, data: &StepTensors, episodes: &[u32]) -> Vec<f32> {
    let per_episode = layout.per_episode();
    let mut out = vec![0.0f32; episodes.len() * per_episode];
    out.par_chunks_mut(INFER_CHUNK * per_episode)
        .zip(episodes.par_chunks(INFER_CHUNK))
        .for_each_init(
            || (Vec::new(), MlpWorkspace::default()),
            |(input, ws), (out, chunk)| infer_chunk(net, layout, data, chunk, input, ws, out),
        );
    out
}

fn infer_chunk(
    net: &RewardNet,
    layout: &Layout,
    data: &StepTensors,
    episodes: &[u32],
    input: &mut Vec<f32>,
    ws: &mut MlpWorkspace,
    out: &mut [f32],
) {
    let (k, width) = (layout.outputs_per_step(), layout.input_width());
    let rows = out.len();
    match net {
        RewardNet::Mlp(mlp) => {
            layout.encode_batch_major(data, episodes, input);
            let x = ArrayView2::from_shape((rows, width), &input[..]).expect("input shape");
            let y = mlp.infer(x, ws);
            out.copy_from_slice(y.as_slice().expect("contiguous output"));
        }
        RewardNet::Gru(gru) => {
            layout.encode_time_major(data, episodes, input);
            let batch = episodes.len() * k;
            let mut state = gru.state(batch);
            let mut time_major = vec![0.0f32; rows];
            for t in 0..EPISODE_LEN {
                let x = ArrayView2::from_shape(
                    (batch, width),
                    &input[t * batch * width..(t + 1) * batch * width],
                )
                .expect("input shape");
                let y = gru.step(x, &mut state);
                time_major[t * batch..(t + 1) * batch]
                    .copy_from_slice(y.as_slice().expect("contiguous output"));
            }
            time_major_to_episode_major(&time_major, episodes.len(), k, out);
        }
    }
}

// ================================================================================
// One update: the loss on returns, and the step the perf-anchor bench times
// ================================================================================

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
    /// Pairs whose episodes are all in the minibatch (the perf-anchor workload).
    pub fn within(pairs: Vec<(usize, usize)>, labels: Vec<f32>) -> BatchPairs {
        let weight = pairs.len() as f64;
        BatchPairs {
            pairs,
            labels,
            constants: Vec::new(),
            weight,
        }
    }

    fn clear(&mut self) {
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
    /// L on rewards `[episode, t, k]` (k = `outputs_per_step`): the preference loss of
    /// `pairs` on the returns plus the smoothness term, and its gradient.
    pub fn evaluate(
        &mut self,
        rewards: &[f32],
        outputs_per_step: usize,
        pairs: &BatchPairs,
        alpha: f32,
        var_scale: bool,
    ) -> StepLoss {
        let per_episode = EPISODE_LEN * outputs_per_step;
        let episodes = rewards.len() / per_episode;
        episode_returns(rewards, outputs_per_step, &mut self.returns);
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
        let smoothness =
            step_smoothness(rewards, EPISODE_LEN, outputs_per_step, &mut self.d_smooth);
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

/// The network, its optimiser and the per-shard buffers: one clipped AdamW update per
/// [`Learner::step`]. The trainer and `benches/reward.rs` both run this.
pub struct Learner {
    pub net: RewardNet,
    /// The summed (clipped, after `step`) gradient of the last update.
    pub grads: RewardNet,
    pub layout: Layout,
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
    pub fn new(cfg: &Config, layout: Layout, net: RewardNet) -> Learner {
        let grads = net.zeros_like();
        let shards = Shards::new(cfg.shards, |_| Shard {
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
            self.layout.outputs_per_step(),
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

// ================================================================================
// Training loop
// ================================================================================

/// Episodes and pairs, train and held out. Pairs touching a held-out episode are held out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    pub train: Vec<u32>,
    pub val: Vec<u32>,
    pub train_pairs: Vec<u32>,
    pub val_pairs: Vec<u32>,
}

impl Split {
    pub fn new(episodes: usize, pairs: &Pairs, val_fraction: f64, seed: u64) -> Split {
        let mut order: Vec<u32> = (0..episodes as u32).collect();
        shuffle(&mut order, &mut Rng::stream(seed, 1));
        let n_val = if val_fraction > 0.0 {
            ((val_fraction * episodes as f64).round() as usize).clamp(1, episodes.saturating_sub(1))
        } else {
            0
        };
        let mut is_val = vec![false; episodes];
        for &e in &order[..n_val] {
            is_val[e as usize] = true;
        }
        let (val, train): (Vec<u32>, Vec<u32>) =
            (0..episodes as u32).partition(|&e| is_val[e as usize]);
        let (val_pairs, train_pairs): (Vec<u32>, Vec<u32>) =
            (0..pairs.len() as u32).partition(|&p| {
                is_val[pairs.a[p as usize] as usize] || is_val[pairs.b[p as usize] as usize]
            });
        Split {
            train,
            val,
            train_pairs,
            val_pairs,
        }
    }
}

fn shuffle(items: &mut [u32], rng: &mut Rng) {
    for i in (1..items.len()).rev() {
        let j = rng.below(i as u32 + 1) as usize;
        items.swap(i, j);
    }
}

/// Each episode's training pairs as (partner, 1 if this episode is preferred), CSR.
struct Adjacency {
    offsets: Vec<usize>,
    partner: Vec<u32>,
    label: Vec<f32>,
}

impl Adjacency {
    fn new(episodes: usize, pairs: &Pairs, use_pairs: &[u32]) -> Adjacency {
        let mut offsets = vec![0usize; episodes + 1];
        for &p in use_pairs {
            offsets[pairs.a[p as usize] as usize + 1] += 1;
            offsets[pairs.b[p as usize] as usize + 1] += 1;
        }
        for i in 0..episodes {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut partner = vec![0u32; offsets[episodes]];
        let mut label = vec![0f32; offsets[episodes]];
        for &p in use_pairs {
            let (a, b, y) = (
                pairs.a[p as usize],
                pairs.b[p as usize],
                pairs.y[p as usize] as f32,
            );
            for (me, other, mine) in [(a, b, y), (b, a, 1.0 - y)] {
                let at = &mut fill[me as usize];
                partner[*at] = other;
                label[*at] = mine;
                *at += 1;
            }
        }
        Adjacency {
            offsets,
            partner,
            label,
        }
    }

    fn of(&self, e: u32) -> impl Iterator<Item = (u32, f32)> + '_ {
        let range = self.offsets[e as usize]..self.offsets[e as usize + 1];
        self.partner[range.clone()]
            .iter()
            .copied()
            .zip(self.label[range].iter().copied())
    }
}

/// Held-out numbers after an epoch (no ground truth involved).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Eval {
    /// Preference loss + scaled smoothness on the held-out pairs and episodes (NaN
    /// without a held-out set).
    pub val_loss: f64,
    /// The preference part alone: the held-out labels' negative log-likelihood, which
    /// early stopping watches (the smoothness part is a regulariser, not a fit).
    pub val_preference: f64,
    /// Share of held-out pairs whose label the predicted returns agree with.
    pub val_pair_accuracy: f64,
    pub train_pair_accuracy: f64,
}

/// One line of the training history (saved in the card).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub updates: u64,
    /// Mean minibatch loss over the epoch (none for epoch 0, before training).
    pub train_loss: Option<f64>,
    pub eval: Eval,
}

/// What the progress callback sees after each update.
pub struct Progress<'a> {
    pub epoch: usize,
    pub epochs: usize,
    pub updates: u64,
    pub updates_per_epoch: u64,
    pub loss: StepLoss,
    /// Set at the end of an epoch.
    pub epoch_done: Option<&'a EpochLog>,
}

/// A training run over one dataset's tensors and pairs.
pub struct Trainer<'d> {
    pub cfg: Config,
    pub split: Split,
    data: &'d StepTensors,
    pairs: &'d Pairs,
    adjacency: Adjacency,
    /// Every episode's latest predicted return: the partner values of pair terms.
    cache: Vec<f32>,
    /// Position of an episode in the current minibatch, or `u32::MAX`.
    position: Vec<u32>,
    batch_pairs: BatchPairs,
    rng: Rng,
    pub learner: Learner,
}

/// The result of [`Trainer::fit`]: the best network and how it was reached.
pub struct Fitted {
    pub net: RewardNet,
    pub layout: Layout,
    pub best_epoch: usize,
    pub epochs_run: usize,
    pub updates: u64,
    pub history: Vec<EpochLog>,
}

impl<'d> Trainer<'d> {
    pub fn new(
        cfg: Config,
        data: &'d StepTensors,
        pairs: &'d Pairs,
        num_actions: usize,
    ) -> Result<Trainer<'d>, String> {
        cfg.validate()?;
        if let Some(&a) = data.actions.iter().find(|&&a| a as usize >= num_actions) {
            return Err(format!("action {a} out of range 0..{num_actions}"));
        }
        let layout = Layout::new(data, num_actions, cfg.input);
        let split = Split::new(data.episodes, pairs, cfg.val_fraction, cfg.seed);
        if split.train_pairs.is_empty() {
            return Err(format!(
                "no training pairs left after holding out {} of {} episodes (lower --val-fraction or label more pairs)",
                split.val.len(),
                data.episodes
            ));
        }
        if cfg.val_fraction > 0.0 && split.val_pairs.is_empty() {
            return Err(
                "no held-out pairs: too few pairs for --val-fraction (use 0 to train on all)"
                    .into(),
            );
        }
        let net = RewardNet::new(
            cfg.model,
            &layout,
            cfg.hidden,
            &mut Rng::stream(cfg.seed, 0),
        );
        let learner = Learner::new(&cfg, layout, net);
        Ok(Trainer {
            adjacency: Adjacency::new(data.episodes, pairs, &split.train_pairs),
            cache: vec![0.0; data.episodes],
            position: vec![u32::MAX; data.episodes],
            batch_pairs: BatchPairs::default(),
            rng: Rng::stream(cfg.seed, 2),
            cfg,
            split,
            data,
            pairs,
            learner,
        })
    }

    pub fn updates_per_epoch(&self) -> u64 {
        self.split.train.len().div_ceil(self.cfg.batch_episodes) as u64
    }

    /// The pair terms of `batch`: every training pair touching it, the partner from
    /// the cache unless it is in the minibatch too.
    fn build_batch_pairs(&mut self, batch: &[u32]) {
        let bp = &mut self.batch_pairs;
        bp.clear();
        for (i, &e) in batch.iter().enumerate() {
            self.position[e as usize] = i as u32;
        }
        let mut sides = 0usize;
        for (i, &e) in batch.iter().enumerate() {
            for (partner, y) in self.adjacency.of(e) {
                match self.position[partner as usize] {
                    u32::MAX => {
                        bp.pairs.push((i, batch.len() + bp.constants.len()));
                        bp.constants.push(self.cache[partner as usize]);
                        bp.labels.push(y);
                        sides += 1;
                    }
                    // Both live: one term with gradient to both, taken from the lower id.
                    j if e < partner => {
                        bp.pairs.push((i, j as usize));
                        bp.labels.push(y);
                        sides += 2;
                    }
                    _ => {}
                }
            }
        }
        for &e in batch {
            self.position[e as usize] = u32::MAX;
        }
        // Each pair has two sides; an epoch visits each side once.
        bp.weight = (sides as f64 / 2.0).max(1.0);
    }

    /// One pass over the training episodes in shuffled minibatches; the mean loss.
    pub fn epoch(&mut self, on_update: &mut dyn FnMut(&StepLoss)) -> f64 {
        let mut order = self.split.train.clone();
        shuffle(&mut order, &mut self.rng);
        let mut total = 0.0f64;
        let mut steps = 0usize;
        for batch in order.chunks(self.cfg.batch_episodes) {
            self.build_batch_pairs(batch);
            let loss = self.learner.step(self.data, batch, &self.batch_pairs);
            for (&e, &r) in batch.iter().zip(self.learner.returns()) {
                self.cache[e as usize] = r;
            }
            total += loss.total as f64;
            steps += 1;
            on_update(&loss);
        }
        total / steps.max(1) as f64
    }

    /// Fresh predictions for every episode: refreshes the cache and scores the held-out
    /// pairs and episodes with the loss being minimised.
    pub fn evaluate(&mut self) -> Eval {
        let layout = self.learner.layout;
        let all: Vec<u32> = (0..self.data.episodes as u32).collect();
        let rewards = predict(&self.learner.net, &layout, self.data, &all);
        episode_returns(&rewards, layout.outputs_per_step(), &mut self.cache);
        let returns = &self.cache;
        let (val_pairs, train_pairs) = (&self.split.val_pairs, &self.split.train_pairs);
        let val_pair_accuracy = pair_accuracy(returns, self.pairs, val_pairs);
        let train_pair_accuracy = pair_accuracy(returns, self.pairs, train_pairs);
        if val_pairs.is_empty() {
            return Eval {
                val_loss: f64::NAN,
                val_preference: f64::NAN,
                val_pair_accuracy,
                train_pair_accuracy,
            };
        }
        let pairs: Vec<(usize, usize)> = val_pairs
            .iter()
            .map(|&p| {
                (
                    self.pairs.a[p as usize] as usize,
                    self.pairs.b[p as usize] as usize,
                )
            })
            .collect();
        let labels: Vec<f32> = val_pairs
            .iter()
            .map(|&p| self.pairs.y[p as usize] as f32)
            .collect();
        let mut scratch = vec![0.0f32; returns.len()];
        let preference = bradley_terry(returns, &pairs, &labels, &mut scratch) as f64;
        let per_episode = layout.per_episode();
        let val_rewards: Vec<f32> = self
            .split
            .val
            .iter()
            .flat_map(|&e| {
                rewards[e as usize * per_episode..(e as usize + 1) * per_episode]
                    .iter()
                    .copied()
            })
            .collect();
        let mut d = vec![0.0f32; val_rewards.len()];
        let smoothness =
            step_smoothness(&val_rewards, EPISODE_LEN, layout.outputs_per_step(), &mut d) as f64;
        let scale = if self.cfg.var_scale {
            self.cfg.alpha as f64 / (variance(&val_rewards) as f64 + 1e-8)
        } else {
            self.cfg.alpha as f64
        };
        Eval {
            val_loss: preference + scale * smoothness,
            val_preference: preference,
            val_pair_accuracy,
            train_pair_accuracy,
        }
    }

    /// Takes a network fitted elsewhere (the linear baseline) and evaluates it as the
    /// one and only epoch.
    pub fn adopt(mut self, net: RewardNet) -> Fitted {
        self.learner.net = net;
        let eval = self.evaluate();
        Fitted {
            net: self.learner.net,
            layout: self.learner.layout,
            best_epoch: 1,
            epochs_run: 1,
            updates: 0,
            history: vec![EpochLog {
                epoch: 1,
                updates: 0,
                train_loss: None,
                eval,
            }],
        }
    }

    /// Epochs until `cfg.epochs` or early stopping; returns the network with the lowest
    /// held-out preference loss (the last one when nothing is held out).
    pub fn fit(mut self, progress: &mut dyn FnMut(&Progress)) -> Fitted {
        let per_epoch = self.updates_per_epoch();
        let mut history = vec![EpochLog {
            epoch: 0,
            updates: 0,
            train_loss: None,
            eval: self.evaluate(),
        }];
        let has_val = !self.split.val_pairs.is_empty();
        let mut best = (
            history[0].eval.val_preference,
            self.learner.net.clone(),
            0usize,
        );
        let mut since_best = 0usize;
        let mut epochs_run = 0;
        let epochs = self.cfg.epochs;
        for epoch in 1..=epochs {
            let base = self.learner.updates();
            let mut count = 0u64;
            let mut last = StepLoss::default();
            let train_loss = self.epoch(&mut |loss| {
                last = *loss;
                count += 1;
                progress(&Progress {
                    epoch,
                    epochs,
                    updates: base + count,
                    updates_per_epoch: per_epoch,
                    loss: *loss,
                    epoch_done: None,
                })
            });
            let eval = self.evaluate();
            history.push(EpochLog {
                epoch,
                updates: self.learner.updates(),
                train_loss: Some(train_loss),
                eval,
            });
            epochs_run = epoch;
            progress(&Progress {
                epoch,
                epochs,
                updates: self.learner.updates(),
                updates_per_epoch: per_epoch,
                loss: last,
                epoch_done: history.last(),
            });
            if !has_val || eval.val_preference < best.0 {
                best = (eval.val_preference, self.learner.net.clone(), epoch);
                since_best = 0;
            } else {
                since_best += 1;
                if self.cfg.patience > 0 && since_best >= self.cfg.patience {
                    break;
                }
            }
        }
        Fitted {
            net: best.1,
            layout: self.learner.layout,
            best_epoch: best.2,
            epochs_run,
            updates: self.learner.updates(),
            history,
        }
    }
}

/// Share of `which` pairs whose label agrees with the sign of R̂_a − R̂_b (ties: ½).
fn pair_accuracy(returns: &[f32], pairs: &Pairs, which: &[u32]) -> f64 {
    if which.is_empty() {
        return f64::NAN;
    }
    let score: f64 = which
        .iter()
        .map(|&p| {
            let p = p as usize;
            let delta = returns[pairs.a[p] as usize] - returns[pairs.b[p] as usize];
            if delta == 0.0 {
                0.5
            } else {
                f64::from((delta > 0.0) == (pairs.y[p] == 1))
            }
        })
        .sum();
    score / which.len() as f64
}

// ================================================================================
// Report: the only code that reads ground truth, after the weights are final
// ================================================================================

/// The card's metrics. `true_*` fields compare with the true returns, which are read
/// only here, for reporting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub val_loss: f64,
    pub val_preference_loss: f64,
    pub val_pair_accuracy: f64,
    pub train_pair_accuracy: f64,
    /// Share of held-out pairs (with R_a ≠ R_b) where sign(R̂_a − R̂_b) = sign(R_a − R_b):
    /// accuracy against noiseless labels.
    pub val_true_order_accuracy: Option<f64>,
    /// Correlations of predicted with true returns over the held-out episodes.
    pub val_pearson: Option<f64>,
    pub val_spearman: Option<f64>,
}

/// Metrics of `net` on the split, `true_returns` in the episode order of `data`.
pub fn report(
    fitted: &Fitted,
    data: &StepTensors,
    pairs: &Pairs,
    split: &Split,
    true_returns: &[f32],
) -> Metrics {
    let all: Vec<u32> = (0..data.episodes as u32).collect();
    let rewards = predict(&fitted.net, &fitted.layout, data, &all);
    let mut pred = Vec::new();
    episode_returns(&rewards, fitted.layout.outputs_per_step(), &mut pred);
    let best = fitted
        .history
        .iter()
        .find(|h| h.epoch == fitted.best_epoch)
        .map(|h| h.eval)
        .unwrap_or_default();
    let (mut agree, mut decided) = (0usize, 0usize);
    for &p in &split.val_pairs {
        let (a, b) = (pairs.a[p as usize] as usize, pairs.b[p as usize] as usize);
        let truth = true_returns[a] - true_returns[b];
        if truth != 0.0 && truth.is_finite() {
            decided += 1;
            agree += usize::from((pred[a] - pred[b] > 0.0) == (truth > 0.0));
        }
    }
    let finite = |x: f64| x.is_finite().then_some(x);
    let val_pred: Vec<f64> = split.val.iter().map(|&e| pred[e as usize] as f64).collect();
    let val_true: Vec<f64> = split
        .val
        .iter()
        .map(|&e| true_returns[e as usize] as f64)
        .collect();
    Metrics {
        val_loss: best.val_loss,
        val_preference_loss: best.val_preference,
        val_pair_accuracy: best.val_pair_accuracy,
        train_pair_accuracy: best.train_pair_accuracy,
        val_true_order_accuracy: (decided > 0).then(|| agree as f64 / decided as f64),
        val_pearson: finite(pearson(&val_pred, &val_true)),
        val_spearman: finite(spearman(&val_pred, &val_true)),
    }
}

/// Pearson correlation (NaN when either side is constant or empty).
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

/// Spearman's rank correlation: Pearson on ranks, ties sharing their mean rank (NaN
/// when a value is not finite, which has no rank).
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    pearson(&ranks(x), &ranks(y))
}

fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
            j += 1;
        }
        let mean = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = mean;
        }
        i = j + 1;
    }
    r
}

// ================================================================================
// The model directory: card, training from a dataset, scoring
// ================================================================================

/// What `card.json` says about a reward model (written by `reward train`).
#[derive(Clone, Debug, Serialize)]
pub struct Card {
    /// Always [`CARD_FORMAT`].
    pub format: String,
    pub env: String,
    pub layout: Layout,
    pub model: ModelKind,
    pub hidden: usize,
    pub config: Config,
    pub data: TrainingData,
    pub training: TrainingRun,
    pub metrics: Metrics,
}

pub const CARD_FORMAT: &str = "mpeds-reward-model";

/// The part of a [`Card`] that `score` needs to rebuild the network; the rest (metrics,
/// history) is for people and is not parsed back.
#[derive(Clone, Debug, Deserialize)]
pub struct CardHeader {
    pub format: String,
    pub env: String,
    pub layout: Layout,
    pub model: ModelKind,
    pub hidden: usize,
}

/// The dataset a model was trained on: where, which version, how it was split.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingData {
    /// Path and sha256 of the dataset's manifest (which hashes every table).
    pub dataset: Parent,
    /// The dataset's own lineage, oldest first.
    pub lineage: Vec<LineageStep>,
    pub episodes: usize,
    pub pairs: usize,
    pub train_episodes: usize,
    pub val_episodes: usize,
    pub train_pairs: usize,
    pub val_pairs: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingRun {
    pub best_epoch: usize,
    pub epochs_run: usize,
    pub updates: u64,
    pub history: Vec<EpochLog>,
}

/// The one-line summary of `reward train`.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub path: String,
    pub env: String,
    pub model: ModelKind,
    pub input: InputKind,
    pub train_episodes: usize,
    pub train_pairs: usize,
    pub val_pairs: usize,
    pub best_epoch: usize,
    pub epochs_run: usize,
    pub updates: u64,
    pub seconds: f64,
    pub metrics: Metrics,
}

/// `reward train`: loads `ds`, trains with `cfg`, writes `out/model.safetensors` and
/// `out/card.json` (to a temporary directory renamed into place at the end).
pub fn train_dataset(
    ds: &Dataset,
    cfg: Config,
    out: &Path,
    force: bool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainSummary> {
    let start = Instant::now();
    cfg.validate().map_err(RewardError::Config)?;
    if out.exists() && !force {
        return Err(
            DataError::new(out, "output already exists (use --force to replace it)").into(),
        );
    }
    if !ds.has_pairs() {
        return Err(DataError::new(
            ds.path(PAIRS_FILE),
            format!(
                "dataset is not labelled: run `mpeds label {}` first",
                ds.dir.display()
            ),
        )
        .into());
    }
    // ---- what the trainer sees: observations, actions, pairs (a, b, y) ----
    let data = load_steps(ds, false)?;
    let pairs = load_pairs(ds, &data.ids)?;
    let trainer = Trainer::new(cfg.clone(), &data, &pairs, ds.manifest.env.num_actions)
        .map_err(|e| DataError::new(&ds.dir, e))?;
    let split = trainer.split.clone();
    let fitted = if cfg.model == ModelKind::Linear {
        let net = super::reward_linear::fit(
            &super::reward_linear::Config::default(),
            &trainer.learner.layout,
            &data,
            &pairs,
            &split,
        )
        .map_err(RewardError::Config)?;
        trainer.adopt(net)
    } else {
        trainer.fit(progress)
    };

    // ---- report: true returns are read here, after training, for the card only ----
    let (ids, team, _) = crate::data::label::true_returns(ds)?;
    let by_id: std::collections::HashMap<u32, f32> = ids.into_iter().zip(team).collect();
    let truth: Vec<f32> = data
        .ids
        .iter()
        .map(|id| by_id.get(id).copied().unwrap_or(f32::NAN))
        .collect();
    let metrics = report(&fitted, &data, &pairs, &split, &truth);

    let card = Card {
        format: CARD_FORMAT.into(),
        env: ds.manifest.env.name.clone(),
        layout: fitted.layout,
        model: cfg.model,
        hidden: cfg.hidden,
        config: cfg.clone(),
        data: TrainingData {
            dataset: dataset_parent(None, &ds.dir)?,
            lineage: ds.manifest.lineage.clone(),
            episodes: data.episodes,
            pairs: pairs.len(),
            train_episodes: split.train.len(),
            val_episodes: split.val.len(),
            train_pairs: split.train_pairs.len(),
            val_pairs: split.val_pairs.len(),
        },
        training: TrainingRun {
            best_epoch: fitted.best_epoch,
            epochs_run: fitted.epochs_run,
            updates: fitted.updates,
            history: fitted.history.clone(),
        },
        metrics: metrics.clone(),
    };
    // Through text, so f32 settings keep their short form (1e-5, not 9.99999974e-6).
    let card_json: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(&card).expect("card serialises"))
            .expect("card text is JSON");
    let dir = OutputDir::create(out, force)?;
    crate::nn::save(&dir.tmp, &fitted.net, &card_json)?;
    let path = dir.commit()?;
    Ok(TrainSummary {
        path: path.display().to_string(),
        env: card.env,
        model: cfg.model,
        input: cfg.input,
        train_episodes: split.train.len(),
        train_pairs: split.train_pairs.len(),
        val_pairs: split.val_pairs.len(),
        best_epoch: fitted.best_epoch,
        epochs_run: fitted.epochs_run,
        updates: fitted.updates,
        seconds: start.elapsed().as_secs_f64(),
        metrics,
    })
}

/// A reward model read back from its directory.
pub struct LoadedModel {
    pub dir: PathBuf,
    pub card: CardHeader,
    pub net: RewardNet,
}

/// Reads `dir/card.json` and `dir/model.safetensors`.
pub fn load_model(dir: &Path) -> Result<LoadedModel> {
    let card_path = dir.join(CARD_FILE);
    if !dir.is_dir() {
        return Err(DataError::new(dir, "no model directory here").into());
    }
    let text = std::fs::read(&card_path).map_err(|e| {
        DataError::new(
            &card_path,
            if e.kind() == std::io::ErrorKind::NotFound {
                "missing model card (is this a model directory from `mpeds reward train`?)".into()
            } else {
                e.to_string()
            },
        )
    })?;
    let value: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| DataError::new(&card_path, format!("not valid JSON: {e}")))?;
    if value.get("format").and_then(|f| f.as_str()) != Some(CARD_FORMAT) {
        return Err(DataError::new(
            &card_path,
            format!("not a reward-model card (format should be \"{CARD_FORMAT}\")"),
        )
        .into());
    }
    let card: CardHeader = serde_json::from_value(value)
        .map_err(|e| DataError::new(&card_path, format!("malformed reward-model card: {e}")))?;
    let mut net = RewardNet::new(card.model, &card.layout, card.hidden, &mut Rng::new(0));
    crate::nn::load_weights(&dir.join(WEIGHTS_FILE), &mut net)?;
    Ok(LoadedModel {
        dir: dir.to_path_buf(),
        card,
        net,
    })
}

/// Per-step predicted rewards `[episode, t]` (summed over agents for a per-agent model)
/// and per-episode predicted returns, in the dataset's episode order.
pub fn score(model: &LoadedModel, data: &StepTensors) -> (Vec<f32>, Vec<f32>) {
    let layout = &model.card.layout;
    let all: Vec<u32> = (0..data.episodes as u32).collect();
    let rewards = predict(&model.net, layout, data, &all);
    let per_step: Vec<f32> = rewards
        .chunks_exact(layout.outputs_per_step())
        .map(|step| step.iter().sum())
        .collect();
    let mut returns = Vec::new();
    episode_returns(&rewards, layout.outputs_per_step(), &mut returns);
    (per_step, returns)
}

/// Checks that `model` was trained for `ds`'s env and shapes.
pub fn check_model_fits(model: &LoadedModel, ds: &Dataset) -> Result<()> {
    let card_path = model.dir.join(CARD_FILE);
    let env = &ds.manifest.env;
    if model.card.env != env.name {
        return Err(DataError::new(
            &card_path,
            format!(
                "model was trained for env '{}', but {} is '{}'",
                model.card.env,
                ds.dir.display(),
                env.name
            ),
        )
        .into());
    }
    let layout = &model.card.layout;
    if layout.agents != env.agents.len()
        || layout.obs_dim != env.obs_dim
        || layout.num_actions != env.num_actions
    {
        return Err(DataError::new(
            &card_path,
            format!(
                "model expects {} agents, obs_dim {}, {} actions; {} has {}, {}, {}",
                layout.agents,
                layout.obs_dim,
                layout.num_actions,
                ds.dir.display(),
                env.agents.len(),
                env.obs_dim,
                env.num_actions
            ),
        )
        .into());
    }
    Ok(())
}

/// `score`: fills `pred_reward` and `pred_return` of `ds` from `model` and records a
/// `score` step whose parent is the model's weights.
pub fn score_dataset(model: &LoadedModel, ds: &Dataset, args: &[String]) -> Result<ScoreSummary> {
    check_model_fits(model, ds)?;
    let data = load_steps(ds, false)?;
    let (per_step, returns) = score(model, &data);
    let weights = model.dir.join(WEIGHTS_FILE);
    let parent = Parent {
        name: Some("model".into()),
        path: model.dir.display().to_string(),
        sha256: sha256_file(&weights)?,
    };
    let step = LineageStep::new("score", args, None, vec![parent]);
    Ok(write_scores(ds, &data.ids, &per_step, &returns, step)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_handles_ties_and_monotone_maps() {
        let x = [1.0, 2.0, 2.0, 5.0];
        assert_eq!(ranks(&x), vec![1.0, 2.5, 2.5, 4.0]);
        let y: Vec<f64> = x.iter().map(|v: &f64| v.powi(3)).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        let rev: Vec<f64> = x.iter().map(|v| -v).collect();
        assert!((spearman(&x, &rev) + 1.0).abs() < 1e-12);
        assert!(pearson(&[1.0, 1.0], &[0.0, 1.0]).is_nan());
        assert!(spearman(&[1.0, f64::NAN], &[0.0, 1.0]).is_nan());
    }

    #[test]
    fn a_minibatch_smaller_than_the_shard_count_still_steps() {
        let data = StepTensors {
            episodes: 2,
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
            let mut cfg = Config::for_env(EnvKind::Spread);
            cfg.model = model;
            cfg.hidden = 4;
            cfg.shards = 3;
            let layout = Layout::new(&data, 4, InputKind::PerAgent);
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

    #[test]
    fn layouts_round_trip() {
        let (e, k) = (3, 2);
        let src: Vec<f32> = (0..e * EPISODE_LEN * k).map(|i| i as f32).collect();
        let mut tm = vec![0.0; src.len()];
        let mut back = vec![0.0; src.len()];
        episode_major_to_time_major(&src, e, k, &mut tm);
        time_major_to_episode_major(&tm, e, k, &mut back);
        assert_eq!(src, back);
        // episode 1, t 2, output 1 sits at row t·(E·k) + e·k + i of the time-major copy
        assert_eq!(tm[2 * e * k + k + 1], src[(EPISODE_LEN + 2) * k + 1]);
    }
}
