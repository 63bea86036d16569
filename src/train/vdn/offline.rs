//! Offline VDN fine-tuning on a learned reward (the reference's `vdn_offline_rm.py`,
//! paper §4.5): double-Q VDN on a dataset's transitions, where the per-step team
//! reward is the standardised reward-model prediction plus the paper's KL stand-in.
//!
//! Reward of step t, summed over the agents i:
//!   r_t = Σ_i [ (r̂_t − μ)/σ + shift + clip(β·(log π_ref(a_i,t | o_i,≤t) + log|A|), lo, hi) ]
//! with r̂_t the reward model's (team) prediction for the step, μ and σ over every
//! step of the dataset, π_ref the behaviour-cloned reference and log|A| the uniform
//! stand-in for log π_w (VDN has no explicit policy). The KL term scores the
//! *dataset's* action, so it rewards staying where the data is: the pessimism an
//! offline Q-learner needs. Only observations, actions, the reward model and the
//! reference reach this trainer — never the environment or a true reward.
//!
//! The agent network and its update are the online trainer's ([`super::update`]); the
//! result is a `vdn-q` checkpoint for `eval` and `generate` that also carries the
//! reference in `support/`: with discrete BCQ's support constraint (the default) the
//! targets during training and the greedy action afterwards use only actions the
//! reference finds plausible.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::update::{q_header, Learner, Replay, UpdateConfig};
use crate::data::manifest::{dataset_parent, file_parent, Parent};
use crate::data::tensor::{load_steps, StepTensors};
use crate::data::{DataError, Dataset, OutputDir};
use crate::env::{EnvKind, EnvSpec};
use crate::nn::{self, Mlp, NnError, Params};
use crate::policy::bc::BcPolicy;
use crate::policy::q::SUPPORT_DIR;
use crate::reward::RewardModel;
use crate::rng::Rng;
use crate::scaffold::{non_negative, positive, require, Card, Result, TrainError};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Config {
    /// Gradient updates (reference: 1e4 spread/reference, 5e4 tag). 1e4 everywhere:
    /// with the support constraint, tag at 5e4 drifts below its BC reference.
    pub updates: u64,
    /// The update (the online trainer's): 32 episodes per update (the reference's 32
    /// rollouts), widths 64, 64, Adam ε 1e-3, γ 0.9, clip 25, and the conservative Q
    /// penalty's weight `cql_alpha`: 0 is the reference code's plain double-Q, which
    /// chases actions the data never took; 3 is the best of the weights tried
    /// (docs/measurements.md).
    #[serde(flatten)]
    pub learner: UpdateConfig,
    /// Adam's learning rate, constant (reference: 1e-3).
    pub lr: f32,
    /// Updates between hard target copies. 200 (the online trainer's) rather than the
    /// reference's 3, with which the TD loss does not settle.
    pub target_update_interval: u64,
    /// KL coefficient β (reference `REF_LOG_COEF`: spread 1, reference 1, tag 10).
    pub beta: f32,
    /// Clip of β·(log π_ref + log|A|) (reference: −10, 1).
    pub kl_clip: (f32, f32),
    /// Added to the standardised reward per agent (reference: 1).
    pub reward_shift: f32,
    /// Discrete BCQ's support threshold τ (Fujimoto et al. 2019): the double-Q target
    /// and the checkpoint's greedy action consider only actions with
    /// π_ref(a|o) ≥ τ · max_a π_ref(a|o), so Q is never bootstrapped from, nor acted
    /// on, actions the data does not support. 0 turns it off (the reference code).
    /// 0.6 on spread and reference; tag 0.9, where the learned Q adds nothing to its
    /// BC and a looser support let the fine-tune fall below it (docs/measurements.md).
    #[serde(default)]
    pub support_threshold: f32,
    /// τ of the checkpoint's greedy action alone, where it should differ from the
    /// targets' `support_threshold` (none: the same τ). Q is least reliable on the
    /// actions its reference barely supports, so acting tighter than training can
    /// remove small losses to the BC. Not a default: where the fine-tune gains most
    /// (unfiltered data), a tighter τ gives part of the gain back
    /// (docs/measurements.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub act_threshold: Option<f32>,
    pub seed: u64,
}

impl Config {
    /// The reference code's settings for `env` (a foreign spec's are the cooperative
    /// envs').
    pub fn for_env(env: &EnvSpec) -> Config {
        let tag = env.kind.is_some_and(EnvKind::is_tag);
        Config {
            updates: 10_000,
            learner: UpdateConfig {
                cql_alpha: 3.0,
                ..UpdateConfig::default()
            },
            lr: 1e-3,
            target_update_interval: 200,
            beta: if tag { 10.0 } else { 1.0 },
            kl_clip: (-10.0, 1.0),
            reward_shift: 1.0,
            support_threshold: if tag { 0.9 } else { 0.6 },
            act_threshold: None,
            seed: 0,
        }
    }

    /// The τ the checkpoint's greedy action uses.
    pub fn act_threshold(&self) -> f32 {
        self.act_threshold.unwrap_or(self.support_threshold)
    }

    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        self.learner.validate()?;
        require(
            self.updates > 0 && self.target_update_interval > 0,
            "--updates and --target-update-interval must be at least 1",
        )?;
        require(positive(self.lr), "--lr must be a positive number")?;
        require(
            (0.0..=1.0).contains(&self.support_threshold),
            "--support-threshold must be in [0, 1]",
        )?;
        require(
            self.act_threshold.is_none_or(|t| (0.0..=1.0).contains(&t)),
            "--act-threshold must be in [0, 1]",
        )?;
        require(
            non_negative(self.beta),
            "--beta must be a non-negative number",
        )?;
        require(
            self.kl_clip.0 <= self.kl_clip.1,
            "the KL clip range must have lo ≤ hi",
        )?;
        require(
            self.reward_shift.is_finite(),
            "the reward shift must be a finite number",
        )
    }
}

/// What the training reward was made of, for the card.
#[derive(Clone, Debug, Serialize)]
pub struct RewardStats {
    /// Mean and standard deviation of the reward model's per-step prediction.
    pub pred_mean: f32,
    pub pred_std: f32,
    /// Mean of the clipped KL term per agent and step, and the share clipped at hi.
    pub kl_mean: f32,
    pub kl_clipped_high: f32,
    /// Mean team reward per step as trained on.
    pub team_reward_mean: f32,
}

#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub episodes: usize,
    pub updates: u64,
    pub final_loss: f32,
    pub reward: RewardStats,
    pub seconds: f64,
}

/// Team rewards `[E, 26]` from per-step predictions `[E, 26]` and the reference's
/// log-probabilities of the dataset actions `[E, 26, agents]`.
pub fn team_rewards(
    cfg: &Config,
    pred: &[f32],
    log_probs: &[f32],
    actions: &[usize],
) -> (Vec<f32>, RewardStats) {
    let agents = actions.len();
    let steps = pred.len().max(1) as f64;
    let mean = pred.iter().map(|&r| r as f64).sum::<f64>() / steps;
    let var = pred.iter().map(|&r| (r as f64 - mean).powi(2)).sum::<f64>() / steps;
    // A constant predictor carries no information; keep it finite rather than divide by 0.
    let std = var.sqrt().max(1e-8);
    let log_uniform: Vec<f32> = actions.iter().map(|&a| (a as f32).ln()).collect();
    let (mut kl_sum, mut clipped) = (0.0f64, 0usize);
    let rewards: Vec<f32> = pred
        .iter()
        .zip(log_probs.chunks_exact(agents))
        .map(|(&r, lp)| {
            let z = ((r as f64 - mean) / std) as f32;
            let mut team = 0.0;
            for (&l, &log_uniform) in lp.iter().zip(&log_uniform) {
                let raw = cfg.beta * (l + log_uniform);
                let kl = raw.clamp(cfg.kl_clip.0, cfg.kl_clip.1);
                clipped += (raw >= cfg.kl_clip.1) as usize;
                kl_sum += kl as f64;
                team += z + cfg.reward_shift + kl;
            }
            team
        })
        .collect();
    let terms = (pred.len() * agents).max(1) as f64;
    let stats = RewardStats {
        pred_mean: mean as f32,
        pred_std: std as f32,
        kl_mean: (kl_sum / terms) as f32,
        kl_clipped_high: (clipped as f64 / terms) as f32,
        team_reward_mean: (rewards.iter().map(|&r| r as f64).sum::<f64>() / steps) as f32,
    };
    (rewards, stats)
}

/// Fine-tune on `data` with team rewards `[E, 26]` and, if given, the reference's
/// support masks `[E, 26, agents]` ([`crate::policy::bc::BcPolicy::log_probs_and_support`]);
/// `report(updates, loss)` is called every few hundred updates. Returns the online
/// network after the last update (no model selection: picking by test return would
/// consult the environment).
pub fn train(
    data: &StepTensors,
    rewards: &[f32],
    support: Option<Vec<u64>>,
    spec: &EnvSpec,
    cfg: &Config,
    report: &mut dyn FnMut(u64, f32),
) -> Result<(Mlp, u64, f32)> {
    cfg.validate().map_err(TrainError::Config)?;
    let (n, d, h) = (data.agents, data.obs_dim, data.horizon);
    let bad = |msg: String| Err(TrainError::Config(msg));
    if data.episodes == 0 {
        return bad("no episodes to fine-tune on".into());
    }
    if rewards.len() != data.episodes * h {
        return bad(format!(
            "{} team rewards for {} steps",
            rewards.len(),
            data.episodes * h
        ));
    }
    spec.check_actions(&data.actions)
        .map_err(TrainError::Config)?;
    let mut rng = Rng::stream(cfg.seed, 0);
    let mut learner = Learner::new(&cfg.learner, n, d, spec.num_actions(), h, &mut rng)
        .with_action_counts(&spec.actions);
    let mut replay = Replay::new(data.episodes, n, d, h);
    let per_ep = h * n * d;
    for e in 0..data.episodes {
        replay.push(
            &data.obs[e * per_ep..(e + 1) * per_ep],
            &data.actions[e * h * n..(e + 1) * h * n],
            &rewards[e * h..(e + 1) * h],
        );
    }
    if let Some(masks) = support {
        replay.set_support(masks).map_err(TrainError::Config)?;
    }
    let mut sample_rng = Rng::stream(cfg.seed, 1);
    let mut picks = vec![0usize; cfg.learner.batch_episodes];
    let mut loss = f32::NAN;
    for update in 1..=cfg.updates {
        for p in picks.iter_mut() {
            *p = sample_rng.below(data.episodes as u32) as usize;
        }
        loss = learner.update(&replay, &picks, cfg.lr);
        if update % cfg.target_update_interval == 0 {
            learner.target.copy_from(&learner.online);
        }
        if update % 250 == 0 || update == cfg.updates {
            report(update, loss);
        }
    }
    Ok((learner.online, cfg.updates, loss))
}

/// The sections of a fine-tuned checkpoint's card beyond header, config and metrics.
#[derive(Clone, Debug, Serialize)]
pub struct CardSections {
    /// The dataset (its manifest's hash), the reward model and the reference (their
    /// weights' hashes).
    pub parents: Vec<Parent>,
    /// The reference copy the greedy action is restricted by, and τ; none without a
    /// support constraint.
    pub support: Option<SupportCard>,
}

#[derive(Clone, Debug, Serialize)]
pub struct SupportCard {
    pub policy: &'static str,
    pub threshold: f32,
}

/// Writes a `vdn-q` checkpoint (`model.safetensors` + `card.json`); with an act
/// threshold above 0 ([`Config::act_threshold`]), a copy of the reference
/// (`reference_dir`) goes to `support/`, so the checkpoint acts within its support.
pub fn save_checkpoint(
    dir: &Path,
    spec: &EnvSpec,
    net: &Mlp,
    cfg: &Config,
    summary: &TrainSummary,
    parents: Vec<Parent>,
    reference_dir: &Path,
) -> Result<(), NnError> {
    let support = (cfg.act_threshold() > 0.0).then_some(SupportCard {
        policy: SUPPORT_DIR,
        threshold: cfg.act_threshold(),
    });
    if support.is_some() {
        let to = dir.join(SUPPORT_DIR);
        std::fs::create_dir_all(&to).map_err(|e| NnError::Io {
            path: to.clone(),
            source: e,
        })?;
        for file in [nn::WEIGHTS_FILE, nn::CARD_FILE] {
            std::fs::copy(reference_dir.join(file), to.join(file)).map_err(|e| NnError::Io {
                path: reference_dir.join(file),
                source: e,
            })?;
        }
    }
    let card = Card {
        header: q_header(
            spec,
            net,
            "mpeds vdn finetune (offline VDN, double-Q, standardised learned reward + β·(log π_ref + log|A|))",
        ),
        config: cfg,
        metrics: summary,
        sections: CardSections { parents, support },
    };
    card.save(dir, net)
}

/// `vdn finetune`: scores the dataset at `dataset` with the reward model, takes the
/// reference's log-probabilities and support of the dataset's actions, builds the team
/// rewards, fine-tunes, and writes the checkpoint to `out/` (through a temporary
/// directory renamed into place at the end). `report(updates, loss)` sees the run.
pub fn finetune_dir(
    dataset: &Path,
    reward_model: &Path,
    reference: &Path,
    cfg: &Config,
    out: &Path,
    force: bool,
    report: &mut dyn FnMut(u64, f32),
) -> Result<TrainSummary> {
    cfg.validate().map_err(TrainError::Config)?;
    let ds = Dataset::open(dataset)?;
    let spec = ds.spec().clone();
    let model = RewardModel::load(reward_model)?;
    model.check_fits(&ds)?;
    let policy = BcPolicy::load(reference, &spec, false).map_err(TrainError::Config)?;
    let data = load_steps(&ds, false)?;
    if data.episodes == 0 {
        return Err(DataError::new(dataset, "the dataset has no episodes").into());
    }
    let start = std::time::Instant::now();
    let (pred, _) = model
        .score(&data)
        .map_err(|e| DataError::new(ds.path(crate::data::STEPS_FILE), e))?;
    let (log_probs, masks) = policy
        .log_probs_and_support(
            &data.obs,
            &data.actions,
            data.horizon,
            cfg.support_threshold,
        )
        .map_err(TrainError::Config)?;
    let (rewards, stats) = team_rewards(cfg, &pred, &log_probs, &spec.actions);
    // Agents with fewer actions than the padded width bootstrap from their own only:
    // each mask holds at least its agent's actions.
    let support = (cfg.support_threshold > 0.0 || spec.heterogeneous_actions()).then_some(masks);
    let parents = vec![
        dataset_parent(Some("dataset"), dataset)?,
        file_parent(Some("reward_model"), reward_model, nn::WEIGHTS_FILE)?,
        file_parent(Some("reference"), reference, nn::WEIGHTS_FILE)?,
    ];
    let dir = OutputDir::create(out, force)?;
    let (net, updates, loss) = train(&data, &rewards, support, &spec, cfg, report)?;
    let summary = TrainSummary {
        episodes: data.episodes,
        updates,
        final_loss: loss,
        reward: stats,
        seconds: start.elapsed().as_secs_f64(),
    };
    save_checkpoint(&dir.tmp, &spec, &net, cfg, &summary, parents, reference)?;
    dir.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn team_reward_standardises_and_clips() {
        let cfg = Config {
            beta: 1.0,
            ..Config::for_env(EnvKind::Spread.scenario().spec())
        };
        // two steps, two agents; predictions ±1 → z = ±1
        let pred = [1.0, -1.0];
        let uniform = -(5.0f32).ln();
        // agent terms: at uniform → 0; certain (log 1 = 0) → log 5 = 1.61, clipped to 1;
        // very unlikely → clipped to −10
        let lp = [uniform, 0.0, -100.0, uniform];
        let (r, stats) = team_rewards(&cfg, &pred, &lp, &[5, 5]);
        assert!(
            (r[0] - (2.0 * (1.0 + 1.0) + 0.0 + 1.0)).abs() < 1e-5,
            "{r:?}"
        );
        assert!(
            (r[1] - (2.0 * (-1.0 + 1.0) - 10.0 + 0.0)).abs() < 1e-5,
            "{r:?}"
        );
        assert!((stats.pred_std - 1.0).abs() < 1e-6);
        assert!((stats.kl_clipped_high - 0.25).abs() < 1e-6);
    }

    #[test]
    fn each_env_gets_its_measured_beta_and_support() {
        for (env, beta, support) in [
            (EnvKind::Spread, 1.0, 0.6),
            (EnvKind::Reference, 1.0, 0.6),
            (EnvKind::Tag, 10.0, 0.9),
            (EnvKind::TagPaper, 10.0, 0.9),
        ] {
            let cfg = Config::for_env(env.scenario().spec());
            assert_eq!(
                (cfg.beta, cfg.support_threshold),
                (beta, support),
                "{env:?}"
            );
            assert!(cfg.validate().is_ok(), "{env:?}");
        }
    }

    #[test]
    fn constant_prediction_stays_finite() {
        let cfg = Config::for_env(EnvKind::Spread.scenario().spec());
        let (r, _) = team_rewards(&cfg, &[3.0; 4], &[-1.0; 12], &[5, 5, 5]);
        assert!(r.iter().all(|v| v.is_finite()));
    }
}
