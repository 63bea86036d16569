//! The reward-model trainer: a per-step reward r̂(o, a) fitted to a labelled dataset's
//! preference pairs with the paper's loss (§4.4, eq. 1–2; the objective and one update
//! are [`crate::reward::objective`], the network and its input [`crate::reward::model`]).
//!
//! One file per part: [`config`] (the [`Config`]), [`split`] (episodes and pairs held
//! out), [`trainer`] (the training loop: updates, evaluation rounds, early stopping),
//! [`ensemble`] (K members on bootstrap resamples), [`report`] (the only place ground
//! truth is read, after the weights are final); here, the card and [`train_dataset`],
//! what `mpeds reward train` runs.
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

use crate::data::manifest::{dataset_parent, LineageStep, Parent};
use crate::data::pairs::{load_pairs, Pairs};
use crate::data::tensor::{load_steps, StepTensors};
use crate::data::{DataError, Dataset, OutputDir, PAIRS_FILE};
use crate::env::{check_actions, EnvKind, RelativePositions};
use crate::nn::{bradley_terry, step_smoothness, variance};
use crate::reward::input::InputNorm;
use crate::reward::linear;
use crate::reward::{
    episode_returns, member_mean, predict, predict_members, CardHeader, Members, CARD_FORMAT,
};
use crate::rng::Rng;
use crate::scaffold::{
    non_negative, positive, require, shuffle, Card, EarlyStopping, EpisodeSplit, Result,
    TrainError, Verdict,
};
use crate::stats::{pearson, spearman};

pub use crate::reward::objective::{BatchPairs, Learner, Objective, StepLoss, UpdateConfig};
pub use crate::reward::{InputKind, InputLayout, ModelKind, RewardNet};

pub mod config;
pub mod ensemble;
pub mod report;
pub mod split;
pub mod trainer;

pub use config::*;
pub use ensemble::*;
pub use report::*;
pub use split::*;
pub use trainer::*;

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
    #[serde(skip_serializing_if = "crate::reward::model::is_one")]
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
    use crate::env::EPISODE_LEN;
    use crate::scaffold::assert_refused;

    /// Spread's defaults without the distances: the synthetic observations here are a
    /// few numbers, not positions.
    fn synthetic() -> Config {
        Config {
            distances: None,
            ..Config::for_env(EnvKind::Spread.scenario().spec())
        }
    }

    fn tiny(episodes: usize) -> (StepTensors, Pairs) {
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
            horizon: EPISODE_LEN,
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
        episode_returns(&rewards, EPISODE_LEN, 1, &mut returns);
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
            &Config::for_env(EnvKind::Tag.scenario().spec()),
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
