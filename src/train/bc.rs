//! Recurrent behaviour cloning (the reference's `offline_imitation_learning.py`): a
//! parameter-shared GRU actor fitted by cross-entropy to a dataset's actions.
//!
//! Each agent of each 26-step episode is one sequence: its observation plus a one-hot
//! agent id, through Linear → ReLU → GRU → Linear(|A|), hidden state zero at t = 0.
//! Episodes (all of their agents together) are split into train and validation sets;
//! training stops early when the validation loss has not improved for `patience`
//! epochs, and the best-validating network is kept. Only observations and actions are
//! read ([`crate::data::tensor::load_steps`]): no reward ever reaches this trainer.
//!
//! Determinism: every batch is cut into `shards` fixed ranges of sequences (run on the
//! rayon pool, gradients summed in shard order), so the weights are byte-identical for
//! any thread count.

use std::path::Path;

use ndarray::{Array2, Array3};
use serde::{Deserialize, Serialize};

use crate::data::manifest::{dataset_parent, Parent};
use crate::data::tensor::{load_steps, StepTensors};
use crate::data::{DataError, Dataset, OutputDir};
use crate::env::EnvSpec;
use crate::nn::{
    shard_ranges, softmax_cross_entropy, Adam, GruNet, GruNetTape, LrSchedule, NnError, Params,
    Shards,
};
use crate::policy::bc::CARD_KIND;
use crate::rng::Rng;
use crate::scaffold::{
    positive, require, shuffle, Card, CurveCsv, EarlyStopping, EpisodeSplit, Fixed, PolicyHeader,
    Result, TrainError, Verdict,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Config {
    /// Width of the encoder and of the GRU (the reference `ActorRNN` uses 128).
    pub hidden: usize,
    /// Widths of ReLU layers between the GRU and the logits. One of 128, as in the
    /// reference `ActorRNN` (it imitates markedly better than none;
    /// docs/measurements.md).
    pub head: Vec<usize>,
    /// Passes over the training episodes (at most; see `patience`). Ignored when
    /// `updates` is set.
    pub epochs: usize,
    /// A budget in updates instead of `epochs`: ⌈updates / updates per epoch⌉ whole
    /// epochs, so every filtered subset of a mix trains for about as many steps (by
    /// `epochs`, the best 40 % would get 40 % of the full mix's updates, too few on a
    /// few-thousand-episode set; docs/measurements.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub updates: Option<u64>,
    /// Episodes per update; each contributes one sequence per agent. 64 (with lr 5e-3)
    /// rather than 256: four times the updates per epoch, which few-thousand-episode
    /// datasets need.
    pub batch_episodes: usize,
    /// Learning rate, decayed linearly to `lr_end` over the run's updates (the epochs of
    /// [`Config::epochs_for`]; reference: 1e-3 → 1e-4).
    pub lr: f32,
    pub lr_end: f32,
    /// Adam's ε (reference: 1e-5).
    pub adam_eps: f32,
    /// Global gradient-norm clip (reference: 25).
    pub max_grad_norm: f32,
    /// Share of episodes held out for validation (split by episode, never by step).
    pub val_fraction: f64,
    /// Epochs without a better validation loss before stopping (0: never stop early).
    pub patience: usize,
    /// Fixed number of batch shards (the parallelism; results do not depend on threads).
    pub shards: usize,
    pub seed: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            hidden: 64,
            epochs: 100,
            updates: None,
            head: vec![128],
            batch_episodes: 64,
            lr: 5e-3,
            lr_end: 5e-4,
            adam_eps: 1e-5,
            max_grad_norm: 25.0,
            val_fraction: 0.1,
            patience: 8,
            shards: 2,
            seed: 0,
        }
    }
}

impl Config {
    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        require(self.epochs > 0, "--epochs must be at least 1")?;
        require(
            self.updates != Some(0),
            "--update-budget must be at least 1",
        )?;
        require(
            self.batch_episodes > 0,
            "--batch-episodes must be at least 1",
        )?;
        require(self.hidden > 0, "--hidden must be at least 1")?;
        require(
            !self.head.contains(&0),
            "--head widths must be positive (0 alone: no head layers)",
        )?;
        require(
            positive(self.lr) && positive(self.lr_end),
            "--lr must be a positive number",
        )?;
        require(
            (0.0..1.0).contains(&self.val_fraction),
            "--val-fraction must be in [0, 1)",
        )?;
        require(
            positive(self.adam_eps) && positive(self.max_grad_norm),
            "adam_eps and max_grad_norm must be positive",
        )?;
        require(self.shards > 0, "shards must be at least 1")
    }

    /// The epochs to run at `per_epoch` updates each: `epochs`, or the update budget in
    /// whole epochs.
    pub fn epochs_for(&self, per_epoch: u64) -> usize {
        match self.updates {
            Some(budget) if per_epoch > 0 => budget.div_ceil(per_epoch) as usize,
            _ => self.epochs,
        }
    }
}

/// One epoch of the learning curve.
#[derive(Clone, Debug, Serialize)]
pub struct EpochPoint {
    pub epoch: usize,
    pub updates: u64,
    /// Mean training loss over the epoch's updates (before each update).
    pub train_loss: f64,
    pub val_loss: f64,
    pub val_accuracy: f64,
    pub seconds: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub train_episodes: usize,
    pub val_episodes: usize,
    pub epochs: usize,
    pub best_epoch: usize,
    pub updates: u64,
    /// Of the kept (best) network, over the whole train / validation set.
    pub train_loss: f64,
    pub train_accuracy: f64,
    pub val_loss: f64,
    pub val_accuracy: f64,
    pub seconds: f64,
}

/// Per-shard buffers: time-major input `[T, rows, in]`, targets, tape, gradient.
pub struct BcShard {
    input: Array3<f32>,
    targets: Vec<usize>,
    tape: GruNetTape,
    d_logits: Array2<f32>,
    /// The logits with each agent's padded actions at −∞ (heterogeneous specs only).
    masked: Array2<f32>,
    pub grads: GruNet,
}

/// The learner: network, optimiser and per-shard state; `step` is the real training
/// step (what `benches/bc.rs` times).
pub struct Learner {
    pub net: GruNet,
    grads: GruNet,
    adam: Adam,
    shards: Shards<BcShard>,
    agents: usize,
    obs_dim: usize,
    actions: usize,
    /// Steps per episode.
    horizon: usize,
    /// Each agent's action count, when some agent has fewer than `actions`: the loss
    /// and the accuracy then see only each agent's own actions.
    counts: Option<Vec<usize>>,
}

/// Loss and accuracy sums of one pass (loss already divided by the pass's row count).
#[derive(Clone, Copy, Debug, Default)]
pub struct PassStats {
    pub loss: f64,
    pub correct: u64,
    pub rows: u64,
}

impl Learner {
    pub fn new(cfg: &Config, agents: usize, obs_dim: usize, actions: usize) -> Self {
        let mut rng = Rng::stream(cfg.seed, 1);
        let head: Vec<usize> = cfg.head.iter().copied().chain([actions]).collect();
        let net = GruNet::new(obs_dim + agents, cfg.hidden, cfg.hidden, &head, &mut rng);
        let shards = Shards::new(cfg.shards.max(1), |_| BcShard {
            input: Array3::zeros((0, 0, 0)),
            targets: Vec::new(),
            tape: GruNetTape::default(),
            d_logits: Array2::zeros((0, 0)),
            masked: Array2::zeros((0, 0)),
            grads: net.zeros_like(),
        });
        Learner {
            grads: net.zeros_like(),
            adam: Adam::new(cfg.adam_eps),
            net,
            shards,
            agents,
            obs_dim,
            actions,
            horizon: crate::env::EPISODE_LEN,
            counts: None,
        }
    }

    /// Episodes of `horizon` steps in which agent i has `counts[i]` of the actions.
    pub fn with_episodes(mut self, horizon: usize, counts: &[usize]) -> Self {
        self.horizon = horizon;
        self.counts = counts
            .iter()
            .any(|&c| c != self.actions)
            .then(|| counts.to_vec());
        self
    }

    /// Forward (and, with `train`, backward) over the sequences of episodes `picks` of
    /// `obs` `[E, T, agents, obs_dim]` / `actions` `[E, T, agents]`. The loss is the
    /// mean over the rows of this call; gradients are left summed in `self.grads`.
    fn pass(&mut self, obs: &[f32], actions: &[u8], picks: &[usize], train: bool) -> PassStats {
        let (n, d, na, horizon) = (self.agents, self.obs_dim, self.actions, self.horizon);
        let counts = self.counts.as_deref();
        let width = d + n;
        let sequences = picks.len() * n;
        let total_rows = sequences * horizon;
        let ranges = shard_ranges(sequences, self.shards.len());
        let net = &self.net;
        let stats = self.shards.run(|i, shard| {
            let range = ranges[i].clone();
            let batch = range.len();
            if batch == 0 {
                shard.grads.set_zero();
                return PassStats::default();
            }
            if shard.input.dim() != (horizon, batch, width) {
                shard.input = Array3::zeros((horizon, batch, width));
                shard.d_logits = Array2::zeros((horizon * batch, na));
            }
            shard.targets.clear();
            let input = shard.input.as_slice_mut().expect("contiguous");
            // Row t·batch + b is sequence range.start + b = (episode, agent) at step t.
            for t in 0..horizon {
                for (b, seq) in range.clone().enumerate() {
                    let (episode, agent) = (picks[seq / n], seq % n);
                    let step = (episode * horizon + t) * n + agent;
                    let dst = &mut input[(t * batch + b) * width..][..width];
                    dst[..d].copy_from_slice(&obs[step * d..][..d]);
                    dst[d..].fill(0.0);
                    dst[d + agent] = 1.0;
                    shard.targets.push(actions[step] as usize);
                }
            }
            net.forward_train(shard.input.view(), &mut shard.tape);
            let logits = match counts {
                None => shard.tape.output_rows(),
                Some(counts) => {
                    // Row t·batch + b is agent (range.start + b) mod n.
                    let out = shard.tape.output_rows();
                    if shard.masked.dim() != out.dim() {
                        shard.masked = Array2::zeros(out.dim());
                    }
                    shard.masked.assign(&out);
                    for (r, mut row) in shard.masked.rows_mut().into_iter().enumerate() {
                        let agent = (range.start + r % batch) % n;
                        row.slice_mut(ndarray::s![counts[agent]..])
                            .fill(f32::NEG_INFINITY);
                    }
                    shard.masked.view()
                }
            };
            let correct = logits
                .rows()
                .into_iter()
                .zip(&shard.targets)
                .filter(|(row, &target)| {
                    let mut best = 0;
                    for (j, &v) in row.iter().enumerate() {
                        if v > row[best] {
                            best = j;
                        }
                    }
                    best == target
                })
                .count() as u64;
            let loss = softmax_cross_entropy(
                logits,
                &shard.targets,
                shard.d_logits.view_mut(),
                total_rows,
            );
            if train {
                shard.grads.set_zero();
                net.backward_rows(&mut shard.tape, shard.d_logits.view(), &mut shard.grads);
            }
            PassStats {
                loss: loss as f64,
                correct,
                rows: (batch * horizon) as u64,
            }
        });
        if train {
            self.shards.sum_into(&mut self.grads, |shard| &shard.grads);
        }
        stats.iter().fold(PassStats::default(), |acc, s| PassStats {
            loss: acc.loss + s.loss,
            correct: acc.correct + s.correct,
            rows: acc.rows + s.rows,
        })
    }

    /// One clipped Adam update on episodes `picks`; returns the loss before it.
    pub fn step(
        &mut self,
        obs: &[f32],
        actions: &[u8],
        picks: &[usize],
        lr: f32,
        max_grad_norm: f32,
    ) -> PassStats {
        let stats = self.pass(obs, actions, picks, true);
        self.grads.clip_global_norm(max_grad_norm);
        self.adam.step(&mut self.net, &self.grads, lr);
        stats
    }

    /// Loss (mean over all rows) and accuracy of the current network on `episodes`,
    /// in chunks of `chunk` episodes. Empty input gives NaN.
    pub fn score(
        &mut self,
        obs: &[f32],
        actions: &[u8],
        episodes: &[usize],
        chunk: usize,
    ) -> (f64, f64) {
        let mut loss_sum = 0.0;
        let (mut correct, mut rows) = (0u64, 0u64);
        for picks in episodes.chunks(chunk.max(1)) {
            let s = self.pass(obs, actions, picks, false);
            loss_sum += s.loss * s.rows as f64;
            correct += s.correct;
            rows += s.rows;
        }
        if rows == 0 {
            return (f64::NAN, f64::NAN);
        }
        (loss_sum / rows as f64, correct as f64 / rows as f64)
    }
}

/// Train on `data`; `report` sees every epoch. Returns the kept network.
pub fn train(
    data: &StepTensors,
    cfg: &Config,
    spec: &EnvSpec,
    report: &mut dyn FnMut(&EpochPoint),
) -> Result<(GruNet, TrainSummary, Vec<EpochPoint>)> {
    cfg.validate().map_err(TrainError::Config)?;
    spec.check_actions(&data.actions)
        .map_err(TrainError::Config)?;
    let (num_actions, action_counts) = (spec.num_actions(), &spec.actions[..]);
    let start = std::time::Instant::now();
    let (n, d) = (data.agents, data.obs_dim);
    let (obs, actions) = (&data.obs[..], &data.actions[..]);
    let split = EpisodeSplit::new(
        data.episodes,
        cfg.val_fraction,
        &mut Rng::stream(cfg.seed, 0),
    );
    let as_indices = |episodes: &[u32]| episodes.iter().map(|&e| e as usize).collect::<Vec<_>>();
    let (train_eps, val) = (as_indices(&split.train), as_indices(&split.val));

    let mut learner =
        Learner::new(cfg, n, d, num_actions).with_episodes(data.horizon, action_counts);
    let batch = cfg.batch_episodes.max(1);
    let per_epoch = train_eps.len().div_ceil(batch) as u64;
    let epochs = cfg.epochs_for(per_epoch);
    let schedule = LrSchedule::Linear {
        start: cfg.lr,
        end: cfg.lr_end,
        steps: (per_epoch * epochs as u64).saturating_sub(1).max(1),
    };
    let mut order_rng = Rng::stream(cfg.seed, 2);
    let mut order = train_eps.clone();
    let mut best_net = learner.net.clone();
    let mut stopping = EarlyStopping::new(cfg.patience, f64::INFINITY);
    let mut updates = 0u64;
    let mut curve = Vec::new();
    let mut epochs_run = 0;
    for epoch in 1..=epochs {
        epochs_run = epoch;
        // learn
        shuffle(&mut order, &mut order_rng);
        let (mut loss_sum, mut rows) = (0.0f64, 0u64);
        for picks in order.chunks(batch) {
            let lr = schedule.at(updates);
            let s = learner.step(obs, actions, picks, lr, cfg.max_grad_norm);
            loss_sum += s.loss * s.rows as f64;
            rows += s.rows;
            updates += 1;
        }
        // validate, keep the best
        let (val_loss, val_accuracy) = learner.score(obs, actions, &val, batch);
        let point = EpochPoint {
            epoch,
            updates,
            train_loss: loss_sum / rows.max(1) as f64,
            val_loss,
            val_accuracy,
            seconds: start.elapsed().as_secs_f64(),
        };
        report(&point);
        curve.push(point);
        match stopping.observe(epoch, val_loss, !val.is_empty()) {
            Verdict::Improved => best_net.copy_from(&learner.net),
            Verdict::Worse => {}
            Verdict::Stop => break,
        }
    }
    learner.net.copy_from(&best_net);
    let (train_loss, train_accuracy) = learner.score(obs, actions, &train_eps, batch);
    let (val_loss, val_accuracy) = learner.score(obs, actions, &val, batch);
    let summary = TrainSummary {
        train_episodes: train_eps.len(),
        val_episodes: val.len(),
        epochs: epochs_run,
        best_epoch: stopping.best_epoch(),
        updates,
        train_loss,
        train_accuracy,
        val_loss,
        val_accuracy,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((best_net, summary, curve))
}

/// The sections of a BC card beyond header, config and metrics.
#[derive(Clone, Debug, Serialize)]
pub struct CardSections {
    /// The dataset imitated (`dataset`: its path and manifest hash).
    pub parents: Vec<Parent>,
}

/// Writes `dir/model.safetensors` and `dir/card.json` (kind `bc-gru`).
pub fn save_checkpoint(
    dir: &Path,
    spec: &EnvSpec,
    net: &GruNet,
    cfg: &Config,
    summary: &TrainSummary,
    dataset: Parent,
) -> Result<(), NnError> {
    let sizes: Vec<usize> = [net.inputs(), cfg.hidden, cfg.hidden]
        .into_iter()
        .chain(cfg.head.iter().copied())
        .chain([net.outputs()])
        .collect();
    let card = Card {
        header: PolicyHeader::new(
            CARD_KIND,
            "parameter-shared GRU actor: input = observation + one-hot agent id, Linear-ReLU, GRU (zero state at t=0), ReLU head layers, Linear to action logits",
            sizes,
            spec,
            "mpeds bc train (recurrent behaviour cloning, cross-entropy on dataset actions)",
        ),
        config: cfg,
        metrics: summary,
        sections: CardSections {
            parents: vec![dataset],
        },
    };
    card.save(dir, net)
}

/// `bc train`: imitates the dataset at `dir` with `cfg` and writes `out/`
/// (`model.safetensors`, `card.json`, `curve.csv`) through a temporary directory
/// renamed into place at the end. `report` sees every epoch.
pub fn train_dataset(
    dir: &Path,
    cfg: &Config,
    out: &Path,
    force: bool,
    report: &mut dyn FnMut(&EpochPoint),
) -> Result<TrainSummary> {
    cfg.validate().map_err(TrainError::Config)?;
    let ds = Dataset::open(dir)?;
    let spec = ds.spec().clone();
    let data = load_steps(&ds, false)?;
    if data.episodes == 0 {
        return Err(DataError::new(dir, "the dataset has no episodes").into());
    }
    let dataset = dataset_parent(Some("dataset"), dir)?;
    let output = OutputDir::create(out, force)?;
    let (net, summary, curve) = train(&data, cfg, &spec, report)?;
    save_checkpoint(&output.tmp, &spec, &net, cfg, &summary, dataset)?;
    let mut csv = CurveCsv::new(&[
        "epoch",
        "updates",
        "train_loss",
        "val_loss",
        "val_accuracy",
        "seconds",
    ]);
    for p in &curve {
        csv.row(&[
            &p.epoch,
            &p.updates,
            &p.train_loss,
            &p.val_loss,
            &p.val_accuracy,
            &Fixed(p.seconds, 2),
        ]);
    }
    csv.write(&output.file("curve.csv"))?;
    output.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EPISODE_LEN;
    use crate::scaffold::assert_refused;

    #[test]
    fn every_invalid_setting_is_refused_by_name() {
        assert_refused(
            &Config::default(),
            Config::validate,
            &[
                (|c| c.epochs = 0, "--epochs"),
                (|c| c.updates = Some(0), "--update-budget"),
                (|c| c.batch_episodes = 0, "--batch-episodes"),
                (|c| c.hidden = 0, "--hidden"),
                (|c| c.head = vec![0], "--head"),
                (|c| c.lr = 0.0, "--lr"),
                (|c| c.val_fraction = -0.1, "--val-fraction"),
                (|c| c.shards = 0, "shards"),
            ],
        );
    }

    /// Two agents with 3-float observations and `actions` each.
    fn spec(actions: &[usize]) -> EnvSpec {
        EnvSpec::foreign(
            "test",
            vec!["a".into(), "b".into()],
            vec![3, 3],
            actions.to_vec(),
            EPISODE_LEN,
        )
    }

    #[test]
    fn an_agent_with_fewer_actions_is_scored_over_its_own_only() {
        // A network whose logits are all equal: the mean loss is the mean over agents
        // of ln(their action count), ln 5 and ln 2, not ln 5 for both.
        let episodes = 4;
        let data = StepTensors {
            episodes,
            horizon: EPISODE_LEN,
            agents: 2,
            obs_dim: 3,
            ids: (0..episodes as u32).collect(),
            obs: vec![0.5; episodes * EPISODE_LEN * 2 * 3],
            actions: vec![1; episodes * EPISODE_LEN * 2],
            pred_reward: None,
        };
        let cfg = Config {
            hidden: 4,
            head: vec![],
            ..Config::default()
        };
        let picks: Vec<usize> = (0..episodes).collect();
        let loss = |counts: &[usize]| {
            let mut learner = Learner::new(&cfg, 2, 3, 5).with_episodes(EPISODE_LEN, counts);
            learner.net = learner.net.zeros_like();
            learner.score(&data.obs, &data.actions, &picks, 2).0
        };
        assert!((loss(&[5, 5]) - 5f64.ln()).abs() < 1e-5);
        assert!((loss(&[5, 2]) - (5f64.ln() + 2f64.ln()) / 2.0).abs() < 1e-5);
        // Recorded actions past an agent's own count are refused.
        let err = train(&data, &cfg, &spec(&[5, 1]), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("action 1 of agent b out of range 0..1"),
            "{err}"
        );
    }

    #[test]
    fn tiny_datasets_and_patience_zero_train_without_panicking() {
        let episodes = 1;
        let data = StepTensors {
            episodes,
            horizon: EPISODE_LEN,
            agents: 2,
            obs_dim: 3,
            ids: vec![0],
            obs: vec![0.25; episodes * EPISODE_LEN * 2 * 3],
            actions: vec![2; episodes * EPISODE_LEN * 2],
            pred_reward: None,
        };
        let cfg = Config {
            hidden: 4,
            head: vec![],
            epochs: 3,
            patience: 0,
            ..Config::default()
        };
        let (_, summary, curve) = train(&data, &cfg, &spec(&[5, 5]), &mut |_| {}).unwrap();
        assert_eq!((summary.val_episodes, summary.train_episodes), (0, 1));
        assert_eq!((curve.len(), summary.best_epoch), (3, 3));
        let err = train(&data, &cfg, &spec(&[2, 2]), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("action 2 of agent a out of range"), "{err}");
    }

    #[test]
    fn an_update_budget_runs_the_whole_epochs_that_cover_it_whatever_the_data_size() {
        let data = |episodes: usize| StepTensors {
            episodes,
            horizon: EPISODE_LEN,
            agents: 2,
            obs_dim: 3,
            ids: (0..episodes as u32).collect(),
            obs: (0..episodes * EPISODE_LEN * 2 * 3)
                .map(|i| (i % 7) as f32 / 7.0)
                .collect(),
            actions: (0..episodes * EPISODE_LEN * 2)
                .map(|i| (i % 5) as u8)
                .collect(),
            pred_reward: None,
        };
        let cfg = Config {
            hidden: 4,
            head: vec![],
            batch_episodes: 4,
            val_fraction: 0.0,
            patience: 0,
            epochs: 2,
            updates: Some(10),
            ..Config::default()
        };
        // 12 episodes: 3 updates an epoch, so 4 epochs (12 updates); 40: 1 epoch of 10.
        for (episodes, epochs, updates) in [(12, 4, 12), (40, 1, 10)] {
            let (_, summary, curve) =
                train(&data(episodes), &cfg, &spec(&[5, 5]), &mut |_| {}).unwrap();
            assert_eq!((summary.epochs, summary.updates), (epochs, updates));
            assert_eq!(curve.len(), epochs);
        }
        // The budget is the whole run, learning-rate schedule included: 10 updates on 12
        // episodes train exactly as 4 epochs do.
        let by_epochs = Config {
            updates: None,
            epochs: 4,
            ..cfg.clone()
        };
        assert_eq!(by_epochs.epochs_for(3), 4);
        let losses = |cfg: &Config| {
            let (_, _, curve) = train(&data(12), cfg, &spec(&[5, 5]), &mut |_| {}).unwrap();
            curve
                .iter()
                .map(|p| p.train_loss.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(losses(&cfg), losses(&by_epochs));
    }
}
