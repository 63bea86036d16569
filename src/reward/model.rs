//! A trained reward model at inference: the network r̂(o, a), how a step becomes its
//! input, the model directory (`card.json` + `model.safetensors`) and scoring a dataset
//! with it. `mpeds score` and `vdn finetune` use this module alone; the trainer
//! ([`crate::reward::train`]) builds on it.
//!
//! An ensemble (`reward train --ensemble K`) is K networks of one shape in one
//! directory: the card's header says `ensemble: K` and `model.safetensors` holds member
//! k's tensors as `members.k.<name>`. Its predictions are the members' mean, and its
//! [`Scores`] carry their standard deviation too.
//!
//! Rewards are laid out `[episode, t, k]`, k the outputs per step (one per agent for a
//! per-agent model, one for a joint model); [`episode_returns`] is the one summation
//! order, so training, evaluation and `score` agree to the bit.

use std::path::{Path, PathBuf};

use ndarray::ArrayView2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::manifest::{file_parent, LineageStep};
pub use crate::data::score::Scores;
use crate::data::score::{write_scores, ScoreSummary, SCORE_BLOCK};
use crate::data::tensor::StepTensors;
use crate::data::{DataError, Dataset};
use crate::env::{RelativePositions, EPISODE_LEN};
use crate::nn::{
    GruNet, Mlp, MlpWorkspace, NnError, Params, Tensor, TensorMut, CARD_FILE, WEIGHTS_FILE,
};
use crate::rng::Rng;

/// A trainer's error from a model's: the same file-naming messages.
impl From<ModelError> for crate::scaffold::TrainError {
    fn from(e: ModelError) -> Self {
        match e {
            ModelError::Data(e) => crate::scaffold::TrainError::Data(e),
            ModelError::Nn(e) => crate::scaffold::TrainError::Nn(e),
        }
    }
}

/// What can go wrong loading or running a model; each message names its file.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Nn(#[from] NnError),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// Linear → ReLU → Linear → ReLU → Linear(1) per step.
    Mlp,
    /// Linear → ReLU → GRU → Linear → ReLU → Linear(1) over the episode.
    Gru,
    /// One Linear(1) per step, fitted as a Bradley–Terry logistic regression with
    /// linfa (`mpeds reward train --arch linear`): the classical baseline.
    Linear,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputKind {
    PerAgent,
    Joint,
}

named_enum!(ModelKind, "model": Mlp = "mlp", Gru = "gru", Linear = "linear");
named_enum!(InputKind, "input": PerAgent = "per-agent", Joint = "joint");

/// How a step becomes network input: per agent `[o_i, one-hot a_i]`, or all agents'
/// blocks concatenated (joint); without the one-hot when `actions` is false.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputLayout {
    pub agents: usize,
    pub obs_dim: usize,
    pub num_actions: usize,
    pub input: InputKind,
    /// Whether the actions are input (left out of the card when true, as in cards
    /// written before it existed).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub actions: bool,
    /// The lengths of these relative positions, input after each agent's observation
    /// (`reward train --distances`); left out of the card when absent, as in cards
    /// written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distances: Option<RelativePositions>,
    /// Steps per episode (left out of the card at JaxMARL's 26, as in cards written
    /// before foreign specs).
    #[serde(
        default = "jaxmarl_horizon",
        skip_serializing_if = "is_jaxmarl_horizon"
    )]
    pub horizon: usize,
}

fn jaxmarl_horizon() -> usize {
    EPISODE_LEN
}

fn is_jaxmarl_horizon(h: &usize) -> bool {
    *h == EPISODE_LEN
}

/// Serde helpers of fields that default to true (left out of a file when true).
pub(crate) fn yes() -> bool {
    true
}

pub(crate) fn is_true(b: &bool) -> bool {
    *b
}

impl InputLayout {
    pub fn new(data: &StepTensors, num_actions: usize, input: InputKind) -> InputLayout {
        InputLayout {
            agents: data.agents,
            obs_dim: data.obs_dim,
            num_actions,
            input,
            actions: true,
            distances: None,
            horizon: data.horizon,
        }
    }

    /// Width of one agent's block: its observation, its distances and its action
    /// one-hot (each if input).
    pub fn block_width(&self) -> usize {
        self.obs_dim
            + self.distances.map_or(0, |p| p.count)
            + if self.actions { self.num_actions } else { 0 }
    }

    /// Why the layout cannot read its own observations: distances outside them.
    pub fn check(&self) -> Result<(), String> {
        if self.horizon == 0 {
            return Err("horizon 0: episodes need at least one step".into());
        }
        match self.distances {
            Some(p) if p.from + 2 * p.count > self.obs_dim => Err(format!(
                "distances of {} positions from slot {} reach past obs_dim {}",
                p.count, p.from, self.obs_dim
            )),
            _ => Ok(()),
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
        self.block_width() * self.agents / self.outputs_per_step()
    }

    /// Rewards per episode, `T · outputs_per_step`.
    pub fn per_episode(&self) -> usize {
        self.horizon * self.outputs_per_step()
    }

    /// Every agent's block of step `t` of episode `e`: its observation, the lengths of
    /// its relative positions, its action one-hot.
    pub(crate) fn write_step(&self, data: &StepTensors, e: usize, t: usize, dst: &mut [f32]) {
        let (n, d, f) = (self.agents, self.obs_dim, self.block_width());
        let step = e * self.horizon + t;
        let obs = &data.obs[step * n * d..(step + 1) * n * d];
        let actions = &data.actions[step * n..(step + 1) * n];
        for (i, block) in dst.chunks_exact_mut(f).enumerate() {
            let o = &obs[i * d..(i + 1) * d];
            block[..d].copy_from_slice(o);
            let mut at = d;
            if let Some(p) = self.distances {
                for xy in o[p.from..p.from + 2 * p.count].chunks_exact(2) {
                    block[at] = (xy[0] * xy[0] + xy[1] * xy[1]).sqrt();
                    at += 1;
                }
            }
            if self.actions {
                block[at..].fill(0.0);
                block[at + actions[i] as usize] = 1.0;
            }
        }
    }

    /// `[e, t, agent, features]` for the given episodes: rows in reward order.
    pub(crate) fn encode_batch_major(
        &self,
        data: &StepTensors,
        episodes: &[u32],
        out: &mut Vec<f32>,
    ) {
        let per_step = self.agents * self.block_width();
        let h = self.horizon;
        out.resize(episodes.len() * h * per_step, 0.0);
        for (k, &e) in episodes.iter().enumerate() {
            for t in 0..h {
                let at = (k * h + t) * per_step;
                self.write_step(data, e as usize, t, &mut out[at..at + per_step]);
            }
        }
    }

    /// `[t, e, agent, features]`: the GRU's time-major layout.
    pub(crate) fn encode_time_major(
        &self,
        data: &StepTensors,
        episodes: &[u32],
        out: &mut Vec<f32>,
    ) {
        let per_step = self.agents * self.block_width();
        let batch = episodes.len();
        out.resize(batch * self.horizon * per_step, 0.0);
        for t in 0..self.horizon {
            for (k, &e) in episodes.iter().enumerate() {
                let at = (t * batch + k) * per_step;
                self.write_step(data, e as usize, t, &mut out[at..at + per_step]);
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
    pub fn new(model: ModelKind, layout: &InputLayout, hidden: usize, rng: &mut Rng) -> RewardNet {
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

/// Σ_t (Σ_k r) per episode of rewards laid out `[episode, t, k]` (`horizon` steps):
/// the one summation order used for training, evaluation and `score`, so they agree
/// to the bit.
pub fn episode_returns(
    rewards: &[f32],
    horizon: usize,
    outputs_per_step: usize,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.extend(
        rewards
            .chunks_exact(horizon * outputs_per_step)
            .map(|episode| {
                episode
                    .chunks_exact(outputs_per_step)
                    .map(|step| step.iter().sum::<f32>())
                    .sum::<f32>()
            }),
    );
}

/// Rows `t·(E·k) + e·k + i` → `(e·T + t)·k + i`, `T` = `horizon`.
pub(crate) fn time_major_to_episode_major(
    src: &[f32],
    (episodes, horizon): (usize, usize),
    k: usize,
    dst: &mut [f32],
) {
    for t in 0..horizon {
        for e in 0..episodes {
            let from = (t * episodes + e) * k;
            let to = (e * horizon + t) * k;
            dst[to..to + k].copy_from_slice(&src[from..from + k]);
        }
    }
}

pub(crate) fn episode_major_to_time_major(
    src: &[f32],
    (episodes, horizon): (usize, usize),
    k: usize,
    dst: &mut [f32],
) {
    for e in 0..episodes {
        for t in 0..horizon {
            let from = (e * horizon + t) * k;
            let to = (t * episodes + e) * k;
            dst[to..to + k].copy_from_slice(&src[from..from + k]);
        }
    }
}

/// Episodes per inference chunk: fixed, so predictions never depend on the thread count.
const INFER_CHUNK: usize = 256;
// `score` works block by block: whole chunks per block keep its scores those of one pass.
const _: () = assert!(SCORE_BLOCK % INFER_CHUNK == 0);

/// No-grad rewards `[episode, t, k]` of `episodes`, in chunks on the rayon pool.
pub fn predict(
    net: &RewardNet,
    layout: &InputLayout,
    data: &StepTensors,
    episodes: &[u32],
) -> Vec<f32> {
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
    layout: &InputLayout,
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
            for t in 0..layout.horizon {
                let x = ArrayView2::from_shape(
                    (batch, width),
                    &input[t * batch * width..(t + 1) * batch * width],
                )
                .expect("input shape");
                let y = gru.step(x, &mut state);
                time_major[t * batch..(t + 1) * batch]
                    .copy_from_slice(y.as_slice().expect("contiguous output"));
            }
            time_major_to_episode_major(&time_major, (episodes.len(), layout.horizon), k, out);
        }
    }
}

// ================================================================================
// The model directory: card header, load, score
// ================================================================================

pub const CARD_FORMAT: &str = "mpeds-reward-model";

/// The part of a reward model's `card.json` that rebuilds the network. The trainer
/// writes it with its config, data and metrics beside it (people read those; loading
/// does not parse them).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CardHeader {
    /// Always [`CARD_FORMAT`].
    pub format: String,
    pub env: String,
    pub layout: InputLayout,
    pub model: ModelKind,
    pub hidden: usize,
    /// Members of an ensemble (`reward train --ensemble K`): absent for a single
    /// model (K = 1), whose directory is exactly what it was before ensembles.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub ensemble: usize,
}

/// serde's default and skip test for counts that are 1 unless said otherwise.
pub(crate) fn one() -> usize {
    1
}

pub(crate) fn is_one(k: &usize) -> bool {
    *k == 1
}

/// Where ensemble member k's tensors live in `model.safetensors`: `members.k.` before
/// the single network's names (a single model keeps its names unprefixed).
pub const MEMBER_PREFIX: &str = "members";

/// The members of an ensemble as one set of parameters, for one safetensors file:
/// member k's tensors are named `members.k.<name>`.
#[derive(Clone, Debug, PartialEq)]
pub struct Members(pub Vec<RewardNet>);

impl Params for Members {
    fn params(&self) -> Vec<Tensor<'_>> {
        self.0
            .iter()
            .enumerate()
            .flat_map(|(k, net)| {
                let prefix = format!("{MEMBER_PREFIX}.{k}");
                net.params().into_iter().map(move |t| t.prefixed(&prefix))
            })
            .collect()
    }
    fn params_mut(&mut self) -> Vec<TensorMut<'_>> {
        self.0
            .iter_mut()
            .enumerate()
            .flat_map(|(k, net)| {
                let prefix = format!("{MEMBER_PREFIX}.{k}");
                net.params_mut()
                    .into_iter()
                    .map(move |t| t.prefixed(&prefix))
            })
            .collect()
    }
}

/// A reward model read back from its directory: one network, or an ensemble's members.
pub struct RewardModel {
    pub dir: PathBuf,
    pub card: CardHeader,
    /// The networks, member 0 first (one for a single model).
    pub members: Vec<RewardNet>,
}

/// Each member's rewards `[episode, t, k]` for `episodes`.
pub fn predict_members(
    nets: &[RewardNet],
    layout: &InputLayout,
    data: &StepTensors,
    episodes: &[u32],
) -> Vec<Vec<f32>> {
    nets.iter()
        .map(|net| predict(net, layout, data, episodes))
        .collect()
}

/// The element-wise mean of the members' outputs (summed in member order, then divided
/// by K); one member's outputs are returned unchanged, bit for bit.
pub fn member_mean(members: &[Vec<f32>]) -> Vec<f32> {
    match members {
        [] => Vec::new(),
        [only] => only.clone(),
        [first, rest @ ..] => {
            let mut sum = first.clone();
            for m in rest {
                for (s, &x) in sum.iter_mut().zip(m) {
                    *s += x;
                }
            }
            let k = members.len() as f32;
            sum.iter_mut().for_each(|s| *s /= k);
            sum
        }
    }
}

/// The element-wise standard deviation over members (divisor K, in f64).
pub fn member_std(members: &[Vec<f32>]) -> Vec<f32> {
    let k = members.len().max(1) as f64;
    let len = members.first().map_or(0, Vec::len);
    (0..len)
        .map(|i| {
            let mean = members.iter().map(|m| m[i] as f64).sum::<f64>() / k;
            let var = members
                .iter()
                .map(|m| (m[i] as f64 - mean).powi(2))
                .sum::<f64>()
                / k;
            var.sqrt() as f32
        })
        .collect()
}

/// Rewards `[episode, t, k]` summed over k: one value per step.
fn per_step_sums(rewards: &[f32], outputs_per_step: usize) -> Vec<f32> {
    rewards
        .chunks_exact(outputs_per_step)
        .map(|step| step.iter().sum())
        .collect()
}

impl RewardModel {
    /// Reads `dir/card.json` and `dir/model.safetensors`.
    pub fn load(dir: &Path) -> Result<RewardModel> {
        let card_path = dir.join(CARD_FILE);
        if !dir.is_dir() {
            return Err(DataError::new(dir, "no model directory here").into());
        }
        let text = std::fs::read(&card_path).map_err(|e| {
            DataError::new(
                &card_path,
                if e.kind() == std::io::ErrorKind::NotFound {
                    "missing model card (is this a model directory from `mpeds reward train`?)"
                        .into()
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
        if card.ensemble == 0 {
            return Err(DataError::new(&card_path, "ensemble must be at least 1").into());
        }
        card.layout
            .check()
            .map_err(|e| DataError::new(&card_path, format!("malformed reward-model card: {e}")))?;
        let new = || RewardNet::new(card.model, &card.layout, card.hidden, &mut Rng::new(0));
        let weights = dir.join(WEIGHTS_FILE);
        let members = if card.ensemble == 1 {
            let mut net = new();
            crate::nn::load_weights(&weights, &mut net)?;
            vec![net]
        } else {
            let mut members = Members((0..card.ensemble).map(|_| new()).collect());
            crate::nn::load_weights(&weights, &mut members)?;
            members.0
        };
        Ok(RewardModel {
            dir: dir.to_path_buf(),
            card,
            members,
        })
    }

    /// Members in the ensemble (1 for a single model).
    pub fn ensemble(&self) -> usize {
        self.members.len()
    }

    /// Each member's predicted return per episode, in the dataset's episode order.
    /// Refuses actions outside the model's `0..num_actions`.
    pub fn member_returns(&self, data: &StepTensors) -> Result<Vec<Vec<f32>>, String> {
        let layout = &self.card.layout;
        crate::env::check_actions(&data.actions, layout.num_actions)?;
        let all: Vec<u32> = (0..data.episodes as u32).collect();
        Ok(predict_members(&self.members, layout, data, &all)
            .iter()
            .map(|rewards| {
                let mut returns = Vec::new();
                episode_returns(
                    rewards,
                    layout.horizon,
                    layout.outputs_per_step(),
                    &mut returns,
                );
                returns
            })
            .collect())
    }

    /// The members' mean per-step rewards and returns, and (for an ensemble) their
    /// standard deviations. A single model's scores are its own predictions, bit for bit.
    pub fn scores(&self, data: &StepTensors) -> Result<Scores, String> {
        let layout = &self.card.layout;
        let k = layout.outputs_per_step();
        crate::env::check_actions(&data.actions, layout.num_actions)?;
        let all: Vec<u32> = (0..data.episodes as u32).collect();
        let rewards = predict_members(&self.members, layout, data, &all);
        let mean = member_mean(&rewards);
        let per_step = per_step_sums(&mean, k);
        let mut returns = Vec::new();
        episode_returns(&mean, layout.horizon, k, &mut returns);
        if rewards.len() == 1 {
            return Ok(Scores {
                per_step,
                returns,
                per_step_std: None,
                returns_std: None,
            });
        }
        let member_steps: Vec<Vec<f32>> = rewards.iter().map(|r| per_step_sums(r, k)).collect();
        let member_returns: Vec<Vec<f32>> = rewards
            .iter()
            .map(|r| {
                let mut out = Vec::new();
                episode_returns(r, layout.horizon, k, &mut out);
                out
            })
            .collect();
        Ok(Scores {
            per_step,
            returns,
            per_step_std: Some(member_std(&member_steps)),
            returns_std: Some(member_std(&member_returns)),
        })
    }

    /// Per-step predicted rewards `[episode, t]` (summed over agents for a per-agent
    /// model) and per-episode predicted returns, in the dataset's episode order.
    /// Refuses actions outside the model's `0..num_actions`. For an ensemble: the
    /// members' means ([`RewardModel::scores`] has their spread too).
    pub fn score(&self, data: &StepTensors) -> Result<(Vec<f32>, Vec<f32>), String> {
        let s = self.scores(data)?;
        Ok((s.per_step, s.returns))
    }

    /// Checks that the model was trained for `ds`'s env and shapes.
    pub fn check_fits(&self, ds: &Dataset) -> Result<()> {
        let card_path = self.dir.join(CARD_FILE);
        let env = &ds.manifest.env;
        if self.card.env != env.name {
            return Err(DataError::new(
                &card_path,
                format!(
                    "model was trained for env '{}', but {} is '{}'",
                    self.card.env,
                    ds.dir.display(),
                    env.name
                ),
            )
            .into());
        }
        let layout = &self.card.layout;
        if layout.horizon != env.episode_len {
            return Err(DataError::new(
                &card_path,
                format!(
                    "model expects episodes of {} steps; {} has {}",
                    layout.horizon,
                    ds.dir.display(),
                    env.episode_len
                ),
            )
            .into());
        }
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

    /// `score`: fills `pred_reward` and `pred_return` of `ds` (an ensemble's mean, with
    /// `pred_reward_std` and `pred_return_std` its members' spread; null for a single
    /// model) and records a `score` step whose parent is the model's weights.
    pub fn score_dataset(&self, ds: &Dataset, args: &[String]) -> Result<ScoreSummary> {
        self.check_fits(ds)?;
        let step = LineageStep::new(
            "score",
            args,
            None,
            vec![file_parent(Some("model"), &self.dir, WEIGHTS_FILE)?],
        );
        Ok(write_scores(ds, |block| self.scores(block), step)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_are_saved_under_prefixed_names_and_load_back() {
        let layout = InputLayout {
            agents: 2,
            obs_dim: 3,
            num_actions: 5,
            input: InputKind::Joint,
            actions: true,
            distances: None,
            horizon: EPISODE_LEN,
        };
        let nets: Vec<RewardNet> = (0..3)
            .map(|k| RewardNet::new(ModelKind::Mlp, &layout, 4, &mut Rng::new(k)))
            .collect();
        let members = Members(nets.clone());
        let names: Vec<String> = members.params().into_iter().map(|t| t.name).collect();
        assert_eq!(names[0], "members.0.0.weight");
        assert!(names.iter().any(|n| n.starts_with("members.2.")));
        assert_eq!(members.num_params(), 3 * nets[0].num_params());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(WEIGHTS_FILE);
        crate::nn::save_weights(&path, &members).unwrap();
        let mut loaded = Members(
            (0..3)
                .map(|_| RewardNet::new(ModelKind::Mlp, &layout, 4, &mut Rng::new(9)))
                .collect(),
        );
        crate::nn::load_weights(&path, &mut loaded).unwrap();
        assert_eq!(loaded, members);
        // A single network cannot read an ensemble's file.
        let mut single = RewardNet::new(ModelKind::Mlp, &layout, 4, &mut Rng::new(9));
        assert!(crate::nn::load_weights(&path, &mut single).is_err());
    }

    #[test]
    fn distances_follow_the_observation_and_precede_the_action() {
        // One episode, two agents, obs [vx, x, y, z]: the position (x, y) at slot 1.
        let obs_of = |i: usize| [9.0, 3.0 * (i + 1) as f32, 4.0 * (i + 1) as f32, -1.0];
        let data = StepTensors {
            episodes: 1,
            horizon: EPISODE_LEN,
            agents: 2,
            obs_dim: 4,
            ids: vec![0],
            obs: (0..EPISODE_LEN)
                .flat_map(|_| [obs_of(0), obs_of(1)])
                .flatten()
                .collect(),
            actions: vec![2; EPISODE_LEN * 2],
            pred_reward: None,
        };
        let layout = InputLayout {
            distances: Some(RelativePositions { from: 1, count: 1 }),
            ..InputLayout::new(&data, 3, InputKind::Joint)
        };
        assert_eq!(layout.block_width(), 4 + 1 + 3);
        let mut row = Vec::new();
        layout.encode_batch_major(&data, &[0], &mut row);
        let first_step = &row[..2 * layout.block_width()];
        #[rustfmt::skip]
        let expect = [
            9.0, 3.0, 4.0, -1.0, 5.0, 0.0, 0.0, 1.0,
            9.0, 6.0, 8.0, -1.0, 10.0, 0.0, 0.0, 1.0,
        ];
        assert_eq!(first_step, expect);
        // Positions past the observation: the layout refuses itself.
        let past = InputLayout {
            distances: Some(RelativePositions { from: 1, count: 2 }),
            ..layout
        };
        assert!(past.check().unwrap_err().contains("past obs_dim 4"));
        assert!(layout.check().is_ok());
    }

    #[test]
    fn member_means_and_spreads() {
        let one = vec![vec![1.5f32, -0.0, 3.0]];
        assert_eq!(member_mean(&one), one[0], "one member: unchanged");
        assert!(member_mean(&one)[1].is_sign_negative(), "to the bit");
        let two = vec![vec![1.0f32, 2.0], vec![3.0, 2.0]];
        assert_eq!(member_mean(&two), vec![2.0, 2.0]);
        assert_eq!(member_std(&two), vec![1.0, 0.0]);
    }

    #[test]
    fn layouts_round_trip() {
        let (e, k) = (3, 2);
        let src: Vec<f32> = (0..e * EPISODE_LEN * k).map(|i| i as f32).collect();
        let mut tm = vec![0.0; src.len()];
        let mut back = vec![0.0; src.len()];
        episode_major_to_time_major(&src, (e, EPISODE_LEN), k, &mut tm);
        time_major_to_episode_major(&tm, (e, EPISODE_LEN), k, &mut back);
        assert_eq!(src, back);
        // episode 1, t 2, output 1 sits at row t·(E·k) + e·k + i of the time-major copy
        assert_eq!(tm[2 * e * k + k + 1], src[(EPISODE_LEN + 2) * k + 1]);
    }
}
