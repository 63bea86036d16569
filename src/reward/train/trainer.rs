//! The training loop ([`Trainer`]): updates, evaluation rounds, early stopping.

use super::*;

/// Each episode's training pairs as (partner, 1 if this episode is preferred), CSR.
pub(super) struct Adjacency {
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
        episode_returns(
            &rewards,
            layout.horizon,
            layout.outputs_per_step(),
            &mut self.cache,
        );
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
