//! Ensembles: K members on bootstrap resamples of the training pairs, trained side by
//! side; their mean prediction and its evaluation.

use super::*;

/// One trained member of a run.
pub struct Member {
    /// The seed of its initialisation and minibatch order.
    pub seed: u64,
    /// Its split: the run's episodes and held-out pairs; its own (bootstrap) training pairs.
    pub split: Split,
    pub fitted: Fitted,
}

/// Trains `trainer`'s network, or fits the linear baseline on its split.
pub(super) fn fit_member(
    trainer: Trainer,
    data: &StepTensors,
    pairs: &Pairs,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Fitted, String> {
    if trainer.cfg.model != ModelKind::Linear {
        return Ok(trainer.fit(progress));
    }
    let net = linear::fit(
        &linear::Config::default(),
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
pub(super) fn fit_members(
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
    episode_returns(
        &rewards,
        layout.horizon,
        layout.outputs_per_step(),
        &mut returns,
    );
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
    let smoothness = step_smoothness(
        &val_rewards,
        layout.horizon,
        layout.outputs_per_step(),
        &mut d,
    ) as f64;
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
pub(super) fn pair_accuracy(returns: &[f32], pairs: &Pairs, which: &[u32]) -> f64 {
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
