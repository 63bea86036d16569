//! The reward-model trainer: a per-step reward r̂(o, a) fitted to a labelled dataset's
//! preference pairs with the paper's loss (§4.4, eq. 1–2; the objective and one update
//! are [`super::reward_objective`], the network and its input [`crate::reward_model`]).
//!
//! Sections, top to bottom: the [`Config`]; the split of episodes and pairs; the
//! training loop ([`Trainer`]: updates, evaluation rounds, early stopping); the report (the
//! only place ground truth is read, after the weights are final); the card and
//! [`train_dataset`], what `mpeds reward train` runs.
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

use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::reward_input::InputNorm;
use super::reward_linear;
use super::scaffold::{
    non_negative, positive, require, shuffle, Card, EarlyStopping, EpisodeSplit, Result,
    TrainError, Verdict,
};
use crate::data::manifest::{dataset_parent, LineageStep, Parent};
use crate::data::pairs::{load_pairs, Pairs};
use crate::data::tensor::{load_steps, StepTensors};
use crate::data::{DataError, Dataset, OutputDir, PAIRS_FILE};
use crate::env::{check_actions, EnvKind, RelativePositions, EPISODE_LEN};
use crate::nn::{bradley_terry, step_smoothness, variance};
use crate::reward_model::{
    episode_returns, member_mean, predict, predict_members, CardHeader, Members, CARD_FORMAT,
};
use crate::rng::Rng;
use crate::stats::{pearson, spearman};

pub use super::reward_objective::{BatchPairs, Learner, Objective, StepLoss, UpdateConfig};
pub use crate::reward_model::{InputKind, InputLayout, ModelKind, RewardNet};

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
    /// `joint`: one r̂ of all agents' observations and actions (the default: it ranks
    /// held-out episodes a little better, at a third of the compute); `per-agent`:
    /// r̂(o_i, a_i) for each agent, summed over agents (the reference code's choice).
    pub input: InputKind,
    /// Hidden width: 128 for spread, 64 for reference and tag (`ff_layer_dim`).
    pub hidden: usize,
    /// α, the weight of the temporal smoothness term (paper and scripts: 1).
    pub alpha: f32,
    /// Divide α by Var(r̂) as the paper's eq. 1 does; false (the default everywhere) is
    /// the reference code's plain α. On reference and tag α/Var(r̂) with α = 1
    /// over-smooths until held-out pairs are at chance; on spread's quick Diversified
    /// mix, trained to convergence, plain α ranked held-out episodes better (Spearman
    /// 0.875 against 0.868).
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
    /// The budget: at most this many updates (10⁴). Training is budgeted by updates and
    /// stopped by the held-out loss, not by a count of passes: a 3,840-episode mix has
    /// 14 minibatches per pass and a 38,400-episode one 135, and a fixed 60 passes left
    /// the small one stopping while still improving.
    pub updates: u64,
    /// Updates between held-out evaluations (200: one cycle of the learning-rate
    /// schedule, so every evaluation sees the network at the cycle's lowest rate).
    pub eval_every: u64,
    /// Stop after this many evaluations without a lower held-out loss (0: never).
    pub patience: usize,
    /// At most this many passes over the training episodes as well (none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epochs: Option<usize>,
    /// Share of episodes held out (0.1); every pair touching one of them is held out.
    pub val_fraction: f64,
    /// Seeds the initialisation, the split and the minibatch order.
    pub seed: u64,
    /// Fixed batch shards run in parallel: results depend on this, never on the thread
    /// count.
    pub shards: usize,
    /// Members of an ensemble (`--ensemble`, default 1: the single model, bit for bit).
    /// With K > 1, member k trains on a bootstrap resample of the training pairs with
    /// its own initialisation and minibatch order ([`member_seed`]); the held-out split
    /// is the run seed's for every member. Members train side by side on the rayon pool.
    /// Left out of the card when 1, so a single model's card is what it always was.
    #[serde(
        default = "crate::reward_model::one",
        skip_serializing_if = "crate::reward_model::is_one"
    )]
    pub ensemble: usize,
    /// Train on observations normalised over the training episodes (per feature, zero
    /// mean and unit variance; folded into the first layer afterwards, so the saved
    /// model reads raw observations: [`super::reward_input`]). Left out of the card
    /// when false, as in cards written before it existed.
    #[serde(default, skip_serializing_if = "is_false")]
    pub normalize_input: bool,
    /// Whether the actions are input beside the observations. A reward of the state
    /// alone cannot tell the behaviour policies apart by how they act, only by what
    /// happens. Left out of the card when true (the default of older cards).
    #[serde(
        default = "crate::reward_model::yes",
        skip_serializing_if = "crate::reward_model::is_true"
    )]
    pub actions: bool,
    /// Input the lengths of the env's relative positions (agent to landmark, agent to
    /// agent) after each observation (`--distances`). MPE's rewards are functions of
    /// these distances; from a few thousand labelled episodes the networks do not find
    /// them in the raw coordinates (docs/measurements.md). Left out of the card when
    /// off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distances: Option<RelativePositions>,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Config {
    /// The paper's and reference code's settings for `env`, with the distances as
    /// input everywhere and, on tag, a per-agent MLP without the smoothness term: tag's
    /// reward is a sum over adversaries of a contact indicator, one step on and the
    /// next off, which the per-agent decomposition matches and the smoothness term
    /// fights (docs/measurements.md has the sweep).
    pub fn for_env(env: EnvKind) -> Config {
        let (model, input, hidden, alpha) = match env {
            EnvKind::Spread => (ModelKind::Mlp, InputKind::Joint, 128, 1.0),
            EnvKind::Reference => (ModelKind::Mlp, InputKind::Joint, 64, 1.0),
            EnvKind::Tag | EnvKind::TagRaw | EnvKind::TagPaper => {
                (ModelKind::Mlp, InputKind::PerAgent, 64, 0.0)
            }
        };
        Config {
            model,
            input,
            hidden,
            alpha,
            var_scale: false,
            lr: 1e-3,
            lr_period: 200,
            weight_decay: 1e-4,
            adam_eps: 1e-5,
            max_grad_norm: 0.5,
            batch_episodes: 256,
            updates: 10_000,
            eval_every: 200,
            patience: 4,
            epochs: None,
            val_fraction: 0.1,
            seed: 0,
            shards: 2,
            ensemble: 1,
            normalize_input: false,
            actions: true,
            distances: Some(env.scenario().spec().relative_positions),
        }
    }

    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        require(self.hidden > 0, "--hidden must be at least 1")?;
        require(
            non_negative(self.alpha),
            "--alpha must be a finite number ≥ 0",
        )?;
        require(positive(self.lr), "--lr must be a positive number")?;
        require(
            self.batch_episodes > 0,
            "--batch-episodes must be at least 1",
        )?;
        require(self.updates > 0, "--max-updates must be at least 1")?;
        require(self.eval_every > 0, "--eval-every must be at least 1")?;
        require(self.epochs != Some(0), "--epochs must be at least 1")?;
        require(self.ensemble > 0, "--ensemble must be at least 1")?;
        // The distances are lengths of raw positions; normalising the coordinates first
        // would make training and scoring disagree.
        require(
            !(self.normalize_input && self.distances.is_some()),
            "--distances and --normalize-input cannot be combined",
        )?;
        require(
            (0.0..1.0).contains(&self.val_fraction),
            "--val-fraction must be in [0, 1)",
        )?;
        require(
            self.shards > 0 && self.lr_period > 0,
            "shards and lr_period must be at least 1",
        )?;
        require(
            positive(self.adam_eps) && non_negative(self.weight_decay),
            "adam_eps must be positive and weight_decay ≥ 0",
        )?;
        require(
            positive(self.max_grad_norm),
            "max_grad_norm must be positive",
        )
    }

    /// The settings one update uses.
    pub fn update(&self) -> UpdateConfig {
        UpdateConfig {
            lr: self.lr,
            lr_period: self.lr_period,
            weight_decay: self.weight_decay,
            adam_eps: self.adam_eps,
            max_grad_norm: self.max_grad_norm,
            alpha: self.alpha,
            var_scale: self.var_scale,
            shards: self.shards,
        }
    }
}

// ================================================================================
// The split: episodes, and the pairs that touch them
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
        let split = EpisodeSplit::new(episodes, val_fraction, &mut Rng::stream(seed, 1));
        let (val_pairs, train_pairs): (Vec<u32>, Vec<u32>) =
            (0..pairs.len() as u32).partition(|&p| {
                split.is_held_out(pairs.a[p as usize]) || split.is_held_out(pairs.b[p as usize])
            });
        Split {
            train: split.train,
            val: split.val,
            train_pairs,
            val_pairs,
        }
    }

    /// Ensemble member `k`'s split: the same episodes and held-out pairs, and a bootstrap
    /// resample of the training pairs (as many draws, with replacement, from the stream
    /// of (`seed`, k); sorted, so a pair drawn twice counts twice).
    pub fn bootstrap(&self, seed: u64, k: usize) -> Split {
        let mut rng = Rng::stream(seed, BOOTSTRAP_STREAM + k as u64);
        let n = self.train_pairs.len();
        let mut train_pairs: Vec<u32> = (0..n)
            .map(|_| self.train_pairs[rng.below(n as u32) as usize])
            .collect();
        train_pairs.sort_unstable();
        Split {
            train_pairs,
            ..self.clone()
        }
    }
}

/// Streams of the run seed for ensemble members (far from the trainer's 0, 1, 2).
const BOOTSTRAP_STREAM: u64 = 1 << 32;
const MEMBER_STREAM: u64 = 2 << 32;

/// The seed of ensemble member `k`'s initialisation and minibatch order (K > 1; a
/// single model uses the run seed itself).
pub fn member_seed(seed: u64, k: usize) -> u64 {
    Rng::stream(seed, MEMBER_STREAM + k as u64).next_u64()
}

// ================================================================================
// Training loop
// ================================================================================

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
                pairs.y[p as usize],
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

/// Held-out numbers after an evaluation round (no ground truth involved).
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

/// One evaluation round of the training history (saved in the card): round r ends
/// after r · `eval_every` updates (or at the budget).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundLog {
    pub round: usize,
    pub updates: u64,
    /// Passes over the training episodes so far.
    pub epochs: f64,
    /// Mean minibatch loss over the round (none for round 0, before training).
    pub train_loss: Option<f64>,
    pub eval: Eval,
}

/// What the progress callback sees after each update.
pub struct Progress<'a> {
    pub updates: u64,
    /// The budget (`updates`, or fewer under an `epochs` cap).
    pub budget: u64,
    pub loss: StepLoss,
    /// Set at the end of an evaluation round.
    pub round_done: Option<&'a RoundLog>,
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
    pub layout: InputLayout,
    /// The round of the kept network (0: none beat the untrained one) and its updates.
    pub best_round: usize,
    pub best_updates: u64,
    pub updates: u64,
    pub history: Vec<RoundLog>,
}

impl<'d> Trainer<'d> {
    pub fn new(
        cfg: Config,
        data: &'d StepTensors,
        pairs: &'d Pairs,
        num_actions: usize,
    ) -> Result<Trainer<'d>, String> {
        cfg.validate()?;
        let split = Split::new(data.episodes, pairs, cfg.val_fraction, cfg.seed);
        Trainer::with_split(cfg, data, pairs, num_actions, split)
    }

    /// A trainer on a given split (an ensemble member's); `cfg.seed` seeds only the
    /// initialisation and the minibatch order.
    pub fn with_split(
        cfg: Config,
        data: &'d StepTensors,
        pairs: &'d Pairs,
        num_actions: usize,
        split: Split,
    ) -> Result<Trainer<'d>, String> {
        cfg.validate()?;
        check_actions(&data.actions, num_actions)?;
        let layout = InputLayout {
            actions: cfg.actions,
            distances: cfg.distances,
            ..InputLayout::new(data, num_actions, cfg.input)
        };
        layout.check()?;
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
        let learner = Learner::new(&cfg.update(), layout, net);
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

    /// Fresh predictions for every episode: refreshes the cache and scores the held-out
    /// pairs and episodes with the loss being minimised.
    pub fn evaluate(&mut self) -> Eval {
        let layout = self.learner.layout;
        let all: Vec<u32> = (0..self.data.episodes as u32).collect();
        let rewards = predict(&self.learner.net, &layout, self.data, &all);
        episode_returns(&rewards, layout.outputs_per_step(), &mut self.cache);
        evaluate_predictions(
            &self.cfg,
            &layout,
            self.pairs,
            &self.split,
            &rewards,
            &self.cache,
        )
    }

    /// Takes a network fitted elsewhere (the linear baseline) and evaluates it as the
    /// one and only epoch.
    pub fn adopt(mut self, net: RewardNet) -> Fitted {
        self.learner.net = net;
        let eval = self.evaluate();
        Fitted {
            net: self.learner.net,
            layout: self.learner.layout,
            best_round: 1,
            best_updates: 0,
            updates: 0,
            history: vec![RoundLog {
                round: 1,
                updates: 0,
                epochs: 0.0,
                train_loss: None,
                eval,
            }],
        }
    }

    /// Updates until the budget or early stopping, in shuffled passes over the training
    /// episodes, with a held-out evaluation every `eval_every` updates; returns the
    /// network with the lowest held-out preference loss (the last one when nothing is
    /// held out).
    pub fn fit(mut self, progress: &mut dyn FnMut(&Progress)) -> Fitted {
        let per_epoch = self.updates_per_epoch();
        let budget = match self.cfg.epochs {
            Some(cap) => self.cfg.updates.min(cap as u64 * per_epoch),
            None => self.cfg.updates,
        };
        let mut history = vec![RoundLog {
            round: 0,
            updates: 0,
            epochs: 0.0,
            train_loss: None,
            eval: self.evaluate(),
        }];
        let has_val = !self.split.val_pairs.is_empty();
        let mut stopping = EarlyStopping::new(self.cfg.patience, history[0].eval.val_preference);
        let mut best_net = self.learner.net.clone();
        let mut best_updates = 0;
        let mut order: Vec<u32> = Vec::new();
        let mut cursor = 0;
        let (mut round_loss, mut round_updates) = (0.0f64, 0u64);
        while self.learner.updates() < budget {
            if cursor >= order.len() {
                order.clone_from(&self.split.train);
                shuffle(&mut order, &mut self.rng);
                cursor = 0;
            }
            let end = (cursor + self.cfg.batch_episodes).min(order.len());
            let batch = &order[cursor..end];
            cursor = end;
            self.build_batch_pairs(batch);
            let loss = self.learner.step(self.data, batch, &self.batch_pairs);
            for (&e, &r) in batch.iter().zip(self.learner.returns()) {
                self.cache[e as usize] = r;
            }
            round_loss += loss.total as f64;
            round_updates += 1;
            let updates = self.learner.updates();
            progress(&Progress {
                updates,
                budget,
                loss,
                round_done: None,
            });
            if updates % self.cfg.eval_every != 0 && updates < budget {
                continue;
            }
            let eval = self.evaluate();
            let round = history.len();
            history.push(RoundLog {
                round,
                updates,
                epochs: updates as f64 / per_epoch as f64,
                train_loss: Some(round_loss / round_updates as f64),
                eval,
            });
            (round_loss, round_updates) = (0.0, 0);
            progress(&Progress {
                updates,
                budget,
                loss,
                round_done: history.last(),
            });
            match stopping.observe(round, eval.val_preference, has_val) {
                Verdict::Improved => {
                    best_net = self.learner.net.clone();
                    best_updates = updates;
                }
                Verdict::Worse => {}
                Verdict::Stop => break,
            }
        }
        Fitted {
            net: best_net,
            layout: self.learner.layout,
            best_round: stopping.best_epoch(),
            best_updates,
            updates: self.learner.updates(),
            history,
        }
    }
}

// ================================================================================
// Ensembles: K members on bootstrap resamples of the training pairs
// ================================================================================

/// One trained member of a run.
pub struct Member {
    /// The seed of its initialisation and minibatch order.
    pub seed: u64,
    /// Its split: the run's episodes and held-out pairs; its own (bootstrap) training pairs.
    pub split: Split,
    pub fitted: Fitted,
}

/// Trains `trainer`'s network, or fits the linear baseline on its split.
fn fit_member(
    trainer: Trainer,
    data: &StepTensors,
    pairs: &Pairs,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Fitted, String> {
    if trainer.cfg.model != ModelKind::Linear {
        return Ok(trainer.fit(progress));
    }
    let net = reward_linear::fit(
        &reward_linear::Config::default(),
        &trainer.learner.layout,
        data,
        pairs,
        &trainer.split.train,
        &trainer.split.train_pairs,
    )?;
    Ok(trainer.adopt(net))
}

/// The run's split and its `cfg.ensemble` trained members, member 0 first. One member is
/// exactly the single model ([`Trainer::new`] with `cfg`, then fit). With K > 1, member
/// k trains on [`Split::bootstrap`] (`cfg.seed`, k) with seed [`member_seed`]; members
/// run in parallel on the rayon pool, each deterministic, so the result does not depend
/// on the thread count. `progress(k, p)` sees member k's updates, from any thread.
pub fn fit_ensemble(
    cfg: &Config,
    data: &StepTensors,
    pairs: &Pairs,
    num_actions: usize,
    progress: &(dyn Fn(usize, &Progress) + Sync),
) -> Result<(Split, Vec<Member>), String> {
    cfg.validate()?;
    let split = Split::new(data.episodes, pairs, cfg.val_fraction, cfg.seed);
    if cfg.normalize_input && cfg.model != ModelKind::Linear {
        let norm = InputNorm::fit(data, &split.train, cfg.input);
        let (split, mut members) =
            fit_members(cfg, &norm.apply(data), pairs, num_actions, split, progress)?;
        for m in &mut members {
            norm.fold_into(&mut m.fitted.net, &m.fitted.layout);
        }
        return Ok((split, members));
    }
    fit_members(cfg, data, pairs, num_actions, split, progress)
}

/// [`fit_ensemble`] on `data` as given.
fn fit_members(
    cfg: &Config,
    data: &StepTensors,
    pairs: &Pairs,
    num_actions: usize,
    split: Split,
    progress: &(dyn Fn(usize, &Progress) + Sync),
) -> Result<(Split, Vec<Member>), String> {
    if cfg.ensemble == 1 {
        let trainer = Trainer::with_split(cfg.clone(), data, pairs, num_actions, split.clone())?;
        let fitted = fit_member(trainer, data, pairs, &mut |p| progress(0, p))?;
        let member = Member {
            seed: cfg.seed,
            split: split.clone(),
            fitted,
        };
        return Ok((split, vec![member]));
    }
    let members = (0..cfg.ensemble)
        .into_par_iter()
        .map(|k| {
            let seed = member_seed(cfg.seed, k);
            let member_split = split.bootstrap(cfg.seed, k);
            let member_cfg = Config {
                seed,
                ..cfg.clone()
            };
            let trainer =
                Trainer::with_split(member_cfg, data, pairs, num_actions, member_split.clone())?;
            let fitted = fit_member(trainer, data, pairs, &mut |p| progress(k, p))?;
            Ok(Member {
                seed,
                split: member_split,
                fitted,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok((split, members))
}

/// The members' mean rewards `[episode, t, k]` over every episode of `data`, and its
/// episode returns (one member: its own predictions, bit for bit).
pub fn ensemble_predictions(members: &[Member], data: &StepTensors) -> (Vec<f32>, Vec<f32>) {
    let layout = members[0].fitted.layout;
    let all: Vec<u32> = (0..data.episodes as u32).collect();
    let nets: Vec<RewardNet> = members.iter().map(|m| m.fitted.net.clone()).collect();
    let rewards = member_mean(&predict_members(&nets, &layout, data, &all));
    let mut returns = Vec::new();
    episode_returns(&rewards, layout.outputs_per_step(), &mut returns);
    (rewards, returns)
}

/// The held-out numbers of predictions `rewards` (`[episode, t, k]`, every episode) and
/// their episode `returns`: what [`Trainer::evaluate`] computes for its network, and
/// the card computes for an ensemble's mean.
pub fn evaluate_predictions(
    cfg: &Config,
    layout: &InputLayout,
    pairs: &Pairs,
    split: &Split,
    rewards: &[f32],
    returns: &[f32],
) -> Eval {
    let (val_pairs, train_pairs) = (&split.val_pairs, &split.train_pairs);
    let val_pair_accuracy = pair_accuracy(returns, pairs, val_pairs);
    let train_pair_accuracy = pair_accuracy(returns, pairs, train_pairs);
    if val_pairs.is_empty() {
        return Eval {
            val_loss: f64::NAN,
            val_preference: f64::NAN,
            val_pair_accuracy,
            train_pair_accuracy,
        };
    }
    let terms: Vec<(usize, usize)> = val_pairs
        .iter()
        .map(|&p| (pairs.a[p as usize] as usize, pairs.b[p as usize] as usize))
        .collect();
    let labels: Vec<f32> = val_pairs.iter().map(|&p| pairs.y[p as usize]).collect();
    let mut scratch = vec![0.0f32; returns.len()];
    let preference = bradley_terry(returns, &terms, &labels, &mut scratch) as f64;
    let per_episode = layout.per_episode();
    let val_rewards: Vec<f32> = split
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
    let scale = if cfg.var_scale {
        cfg.alpha as f64 / (variance(&val_rewards) as f64 + 1e-8)
    } else {
        cfg.alpha as f64
    };
    Eval {
        val_loss: preference + scale * smoothness,
        val_preference: preference,
        val_pair_accuracy,
        train_pair_accuracy,
    }
}

/// Share of `which` pairs whose label agrees with the sign of R̂_a − R̂_b (ties: ½).
/// The share of decided pairs (ties left out) whose preferred episode has the higher
/// predicted return; an equal prediction counts half.
fn pair_accuracy(returns: &[f32], pairs: &Pairs, which: &[u32]) -> f64 {
    let (mut score, mut decided) = (0.0f64, 0usize);
    for &p in which {
        let p = p as usize;
        if pairs.y[p] == 0.5 {
            continue;
        }
        decided += 1;
        let delta = returns[pairs.a[p] as usize] - returns[pairs.b[p] as usize];
        score += if delta == 0.0 {
            0.5
        } else {
            f64::from((delta > 0.0) == (pairs.y[p] > 0.5))
        };
    }
    if decided == 0 {
        return f64::NAN;
    }
    score / decided as f64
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
        .find(|h| h.round == fitted.best_round)
        .map(|h| h.eval)
        .unwrap_or_default();
    report_returns(&pred, best, pairs, split, true_returns)
}

/// Metrics of predicted returns `pred` (every episode) whose held-out numbers are
/// `best`: [`report`]'s, and an ensemble mean's.
pub fn report_returns(
    pred: &[f32],
    best: Eval,
    pairs: &Pairs,
    split: &Split,
    true_returns: &[f32],
) -> Metrics {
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

// ================================================================================
// The model directory: card and training from a dataset
// ================================================================================

/// The sections of a reward model's card beyond header, config and metrics.
#[derive(Clone, Debug, Serialize)]
pub struct CardSections {
    pub data: TrainingData,
    /// A single model's run (absent for an ensemble: see `members`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingRun>,
    /// An ensemble's members, member 0 first (absent for a single model). The card's
    /// `metrics` are then the members' mean prediction's.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub members: Vec<MemberCard>,
}

/// One ensemble member in the card: its seed, its bootstrap sample, its own metrics and
/// training history.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MemberCard {
    pub member: usize,
    pub seed: u64,
    /// Training pairs drawn (with replacement): as many as the run's training pairs.
    pub train_pairs: usize,
    /// Distinct pairs among them.
    pub unique_train_pairs: usize,
    pub metrics: Metrics,
    pub training: TrainingRun,
}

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
    /// The evaluation round of the kept network and its update count.
    pub best_round: usize,
    pub best_updates: u64,
    /// Updates run in all (the kept network's and the patience after it).
    pub updates: u64,
    pub history: Vec<RoundLog>,
}

/// The one-line summary of `reward train`.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub path: String,
    pub env: String,
    pub model: ModelKind,
    pub input: InputKind,
    /// Members (left out when 1).
    #[serde(skip_serializing_if = "crate::reward_model::is_one")]
    pub ensemble: usize,
    pub train_episodes: usize,
    pub train_pairs: usize,
    pub val_pairs: usize,
    /// The kept network's updates (for an ensemble, the latest of any member).
    pub best_updates: u64,
    /// For an ensemble, the members' updates together.
    pub updates: u64,
    pub seconds: f64,
    pub metrics: Metrics,
}

/// `reward train`: loads `ds`, trains `cfg.ensemble` members with `cfg`, writes
/// `out/model.safetensors` and `out/card.json` (to a temporary directory renamed into
/// place at the end). `progress(k, p)` sees member k's updates (from any thread).
pub fn train_dataset(
    ds: &Dataset,
    cfg: Config,
    out: &Path,
    force: bool,
    progress: &(dyn Fn(usize, &Progress) + Sync),
) -> Result<TrainSummary> {
    let start = Instant::now();
    cfg.validate().map_err(TrainError::Config)?;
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
    let (split, mut members) =
        fit_ensemble(&cfg, &data, &pairs, ds.manifest.env.num_actions, progress)
            .map_err(|e| DataError::new(&ds.dir, e))?;

    // ---- report: true returns are read here, after training, for the card only ----
    let (ids, team, _) = crate::data::label::true_returns(ds)?;
    let by_id: std::collections::HashMap<u32, f32> = ids.into_iter().zip(team).collect();
    let truth: Vec<f32> = data
        .ids
        .iter()
        .map(|id| by_id.get(id).copied().unwrap_or(f32::NAN))
        .collect();
    let layout = members[0].fitted.layout;
    let (metrics, training, member_cards) = if members.len() == 1 {
        let f = &members[0].fitted;
        let training = TrainingRun {
            best_round: f.best_round,
            best_updates: f.best_updates,
            updates: f.updates,
            history: f.history.clone(),
        };
        (
            report(f, &data, &pairs, &split, &truth),
            Some(training),
            Vec::new(),
        )
    } else {
        let (rewards, returns) = ensemble_predictions(&members, &data);
        let eval = evaluate_predictions(&cfg, &layout, &pairs, &split, &rewards, &returns);
        let cards = members
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let mut unique = m.split.train_pairs.clone();
                unique.dedup();
                MemberCard {
                    member: k,
                    seed: m.seed,
                    train_pairs: m.split.train_pairs.len(),
                    unique_train_pairs: unique.len(),
                    metrics: report(&m.fitted, &data, &pairs, &m.split, &truth),
                    training: TrainingRun {
                        best_round: m.fitted.best_round,
                        best_updates: m.fitted.best_updates,
                        updates: m.fitted.updates,
                        history: m.fitted.history.clone(),
                    },
                }
            })
            .collect();
        (
            report_returns(&returns, eval, &pairs, &split, &truth),
            None,
            cards,
        )
    };
    let best_updates = members
        .iter()
        .map(|m| m.fitted.best_updates)
        .max()
        .unwrap_or(0);
    let updates = members.iter().map(|m| m.fitted.updates).sum();

    let card = Card {
        header: CardHeader {
            format: CARD_FORMAT.into(),
            env: ds.manifest.env.name.clone(),
            layout,
            model: cfg.model,
            hidden: cfg.hidden,
            ensemble: cfg.ensemble,
        },
        config: &cfg,
        metrics: &metrics,
        sections: CardSections {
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
            training,
            members: member_cards,
        },
    };
    let dir = OutputDir::create(out, force)?;
    if members.len() == 1 {
        card.save(&dir.tmp, &members[0].fitted.net)?;
    } else {
        let nets = Members(members.drain(..).map(|m| m.fitted.net).collect());
        card.save(&dir.tmp, &nets)?;
    }
    let path = dir.commit()?;
    Ok(TrainSummary {
        path: path.display().to_string(),
        env: card.header.env,
        model: cfg.model,
        input: cfg.input,
        ensemble: cfg.ensemble,
        train_episodes: split.train.len(),
        train_pairs: split.train_pairs.len(),
        val_pairs: split.val_pairs.len(),
        best_updates,
        updates,
        seconds: start.elapsed().as_secs_f64(),
        metrics,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::scaffold::assert_refused;

    /// Spread's defaults without the distances: the synthetic observations here are a
    /// few numbers, not positions.
    fn synthetic() -> Config {
        Config {
            distances: None,
            ..Config::for_env(EnvKind::Spread)
        }
    }

    fn tiny(episodes: usize) -> (StepTensors, Pairs) {
        let data = StepTensors {
            episodes,
            agents: 2,
            obs_dim: 3,
            ids: (0..episodes as u32).collect(),
            obs: vec![0.5; episodes * EPISODE_LEN * 2 * 3],
            actions: vec![1; episodes * EPISODE_LEN * 2],
            pred_reward: None,
        };
        let pairs = Pairs {
            a: vec![0; episodes.saturating_sub(1)],
            b: (1..episodes as u32).collect(),
            y: vec![1.0; episodes.saturating_sub(1)],
        };
        (data, pairs)
    }

    #[test]
    fn a_dataset_too_small_to_split_is_an_error_not_a_panic() {
        for episodes in [0, 1, 2] {
            let (data, pairs) = tiny(episodes);
            let cfg = synthetic();
            let err = Trainer::new(cfg, &data, &pairs, 5).err();
            assert!(err.is_some(), "{episodes} episodes");
        }
        // Nothing held out: two episodes and one pair train.
        let (data, pairs) = tiny(2);
        let cfg = Config {
            val_fraction: 0.0,
            epochs: Some(1),
            hidden: 4,
            ..synthetic()
        };
        let fitted = Trainer::new(cfg, &data, &pairs, 5)
            .unwrap()
            .fit(&mut |_| {});
        assert_eq!((fitted.best_round, fitted.updates), (1, 1));
    }

    /// Random observations and actions; 4 pairs per episode labelled by which episode's
    /// observations sum higher (learnable from the input).
    fn varied(episodes: usize, seed: u64) -> (StepTensors, Pairs) {
        let mut rng = Rng::new(seed);
        let rows = episodes * EPISODE_LEN;
        let data = StepTensors {
            episodes,
            agents: 2,
            obs_dim: 3,
            ids: (0..episodes as u32).collect(),
            obs: (0..rows * 6).map(|_| rng.uniform_f32(-1.0, 1.0)).collect(),
            actions: (0..rows * 2).map(|_| rng.below(5) as u8).collect(),
            pred_reward: None,
        };
        let per = EPISODE_LEN * 6;
        let sum = |e: u32| -> f32 {
            data.obs[e as usize * per..(e as usize + 1) * per]
                .iter()
                .sum()
        };
        let drawn = crate::prefs::draw_pairs(episodes, episodes * 4, &mut rng);
        let pairs = Pairs {
            a: drawn.iter().map(|p| p.0).collect(),
            b: drawn.iter().map(|p| p.1).collect(),
            y: drawn
                .iter()
                .map(|&(a, b)| u8::from(sum(a) > sum(b)).into())
                .collect(),
        };
        (data, pairs)
    }

    #[test]
    fn training_is_budgeted_by_updates_and_evaluated_every_eval_every() {
        let (data, pairs) = varied(80, 3);
        // 64 training episodes in batches of 16: 4 updates a pass. 30 updates budget, an
        // evaluation every 7: rounds end at 7, 14, 21, 28 and at the budget, 30.
        let cfg = Config {
            updates: 30,
            eval_every: 7,
            patience: 0,
            epochs: None,
            ..small(1)
        };
        let fitted = Trainer::new(cfg.clone(), &data, &pairs, 5)
            .unwrap()
            .fit(&mut |_| {});
        let at: Vec<u64> = fitted.history.iter().map(|h| h.updates).collect();
        assert_eq!(at, vec![0, 7, 14, 21, 28, 30]);
        assert_eq!(fitted.updates, 30);
        assert!((fitted.history[2].epochs - 3.5).abs() < 1e-12);
        let best = &fitted.history[fitted.best_round];
        assert_eq!(best.updates, fitted.best_updates);
        assert!(fitted
            .history
            .iter()
            .all(|h| h.eval.val_preference >= best.eval.val_preference));
        // An epoch cap below the budget ends training there.
        let capped = Config {
            epochs: Some(2),
            ..cfg.clone()
        };
        let fitted = Trainer::new(capped, &data, &pairs, 5)
            .unwrap()
            .fit(&mut |_| {});
        assert_eq!(fitted.updates, 8);
        // Patience counts evaluations: with a learning rate that cannot learn, the first
        // `patience` rounds without a better held-out loss stop it.
        let stuck = Config {
            lr: 1e-12,
            updates: 1000,
            eval_every: 4,
            patience: 2,
            ..cfg
        };
        let fitted = Trainer::new(stuck, &data, &pairs, 5)
            .unwrap()
            .fit(&mut |_| {});
        assert!(fitted.updates < 1000, "{} updates", fitted.updates);
        assert_eq!(fitted.history.len() - 1 - fitted.best_round, 2);
    }

    fn small(ensemble: usize) -> Config {
        Config {
            hidden: 8,
            epochs: Some(3),
            batch_episodes: 16,
            val_fraction: 0.2,
            seed: 7,
            ensemble,
            ..synthetic()
        }
    }

    #[test]
    fn a_bootstrap_resamples_the_training_pairs_and_keeps_the_split() {
        let (_, pairs) = varied(60, 1);
        let split = Split::new(60, &pairs, 0.2, 5);
        let b0 = split.bootstrap(5, 0);
        assert_eq!(
            b0,
            split.bootstrap(5, 0),
            "same seed and member, same sample"
        );
        assert_ne!(b0, split.bootstrap(5, 1), "another member, another sample");
        assert_ne!(b0, split.bootstrap(6, 0), "another seed, another sample");
        assert_eq!(
            (&b0.train, &b0.val, &b0.val_pairs),
            (&split.train, &split.val, &split.val_pairs)
        );
        assert_eq!(b0.train_pairs.len(), split.train_pairs.len());
        assert!(b0.train_pairs.windows(2).all(|w| w[0] <= w[1]), "sorted");
        assert!(b0
            .train_pairs
            .iter()
            .all(|p| split.train_pairs.binary_search(p).is_ok()));
        let mut unique = b0.train_pairs.clone();
        unique.dedup();
        assert!(
            unique.len() < b0.train_pairs.len(),
            "drawn with replacement"
        );
        assert_ne!(member_seed(5, 0), member_seed(5, 1));
        assert_eq!(member_seed(5, 2), member_seed(5, 2));
    }

    #[test]
    fn one_member_is_the_single_model_bit_for_bit() {
        let (data, pairs) = varied(48, 2);
        let single = Trainer::new(small(1), &data, &pairs, 5)
            .unwrap()
            .fit(&mut |_| {});
        let (split, members) = fit_ensemble(&small(1), &data, &pairs, 5, &|_, _| {}).unwrap();
        assert_eq!(members.len(), 1);
        assert_eq!(members[0].seed, 7);
        assert_eq!(split, Split::new(48, &pairs, 0.2, 7));
        assert_eq!(members[0].fitted.net, single.net);
        assert_eq!(members[0].fitted.history, single.history);
        // Its "mean" prediction is its own, to the bit.
        let all: Vec<u32> = (0..48).collect();
        let rewards = predict(&single.net, &single.layout, &data, &all);
        let mut returns = Vec::new();
        episode_returns(&rewards, 1, &mut returns);
        assert_eq!(ensemble_predictions(&members, &data), (rewards, returns));
    }

    #[test]
    fn ensemble_members_differ_but_not_with_the_thread_count() {
        let (data, pairs) = varied(48, 3);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| fit_ensemble(&small(3), &data, &pairs, 5, &|_, _| {}).unwrap())
        };
        let (split1, one) = run(1);
        let (split3, three) = run(3);
        assert_eq!(split1, split3);
        assert_eq!(one.len(), 3);
        for (a, b) in one.iter().zip(&three) {
            assert_eq!(a.seed, b.seed);
            assert_eq!(a.split, b.split);
            assert_eq!(a.fitted.net, b.fitted.net, "thread count changed a member");
            assert_eq!(a.fitted.history, b.fitted.history);
            assert_eq!(
                a.split.val, split1.val,
                "every member holds out the run's episodes"
            );
        }
        assert_ne!(one[0].fitted.net, one[1].fitted.net);
        assert_ne!(one[0].split.train_pairs, one[1].split.train_pairs);
        // The same members as trained one by one from their seeds and samples.
        let k = 2;
        let alone = Trainer::with_split(
            Config {
                seed: member_seed(7, k),
                ..small(3)
            },
            &data,
            &pairs,
            5,
            split1.bootstrap(7, k),
        )
        .unwrap()
        .fit(&mut |_| {});
        assert_eq!(alone.net, one[k].fitted.net);
    }

    #[test]
    fn every_invalid_setting_is_refused_by_name() {
        assert_refused(
            &Config::for_env(EnvKind::Tag),
            Config::validate,
            &[
                (|c| c.hidden = 0, "--hidden"),
                (|c| c.lr = f32::NAN, "--lr"),
                (|c| c.alpha = -1.0, "--alpha"),
                (|c| c.epochs = Some(0), "--epochs"),
                (|c| c.updates = 0, "--max-updates"),
                (|c| c.eval_every = 0, "--eval-every"),
                (|c| c.batch_episodes = 0, "--batch-episodes"),
                (|c| c.val_fraction = 1.0, "--val-fraction"),
                (|c| c.shards = 0, "shards"),
                (|c| c.ensemble = 0, "--ensemble"),
            ],
        );
    }
}
