//! Online VDN (Sunehag et al. 2017) on the ground-truth reward: the trainer of the
//! expert, rookie and trivial policies the datasets are made of.
//!
//! A parameter-shared MLP agent network (observation + one-hot agent id → Q per
//! action), Q_tot = Σ_i Q_i, replay of whole episodes, ε-greedy exploration, a
//! target network and one-step double-Q targets (JaxMARL's `vdn_ff`/`vdn_rnn`).
//! An MLP rather than a GRU: MPE observations carry positions and velocities, so
//! they are (nearly) Markov, and the MLP update is several times cheaper — more
//! updates in the same wall time reach the targets sooner.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use super::update::{q_header, Learner, Replay, UpdateConfig};
use crate::data::manifest::{file_parent, Parent};
use crate::data::{atomic_write, OutputDir};
use crate::env::{EnvKind, EPISODE_LEN};
use crate::nn::{Mlp, NnError, Params, WEIGHTS_FILE};
use crate::policy::q::QPolicy;
use crate::policy::rollout::{evaluate, rollout};
use crate::policy::EpsilonNoise;
use crate::rng::Rng;
use crate::scaffold::{positive, require, Card, CurveCsv, Fixed, Result, TrainError};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Config {
    /// Environment steps to train for (one step = all agents of one env).
    pub timesteps: u64,
    /// Envs collecting one episode each per iteration.
    pub num_envs: usize,
    /// Gradient updates per iteration (replay ratio).
    pub updates_per_iteration: usize,
    /// Replay capacity, in episodes.
    pub buffer_episodes: usize,
    /// Episodes in the buffer before updates start.
    pub learning_starts: usize,
    /// The update: network widths, batch, Adam's ε, γ, clip, CQL weight (0 online).
    #[serde(flatten)]
    pub learner: UpdateConfig,
    /// Learning rate, decayed linearly to `lr_end` over the run.
    pub lr: f32,
    pub lr_end: f32,
    /// Updates between hard target-network copies.
    pub target_update_interval: u64,
    pub epsilon_start: f64,
    pub epsilon_end: f64,
    /// Env steps over which ε falls linearly.
    pub epsilon_decay_steps: u64,
    /// Updates between greedy tests.
    pub test_interval: u64,
    pub test_episodes: usize,
    pub seed: u64,
    /// A policy (`heuristic`, or a checkpoint) that collects `guide_fraction` of the
    /// episodes during the first `guide_steps` env steps, with the same ε noise;
    /// Q-learning is off-policy, so its episodes teach values like any other. It seeds
    /// the replay with a working speaker/listener protocol on reference, which ε-greedy
    /// exploration over 50 actions does not find. None: every episode is the learner's
    /// own.
    #[serde(default)]
    pub guide: Option<String>,
    #[serde(default)]
    pub guide_steps: u64,
    #[serde(default)]
    pub guide_fraction: f64,
    /// A checkpoint whose weights start both networks (training continued at a lower
    /// learning rate, say; [`train_dir`] then takes its widths and starts ε at
    /// `epsilon_end`). None: a fresh network.
    #[serde(default)]
    pub init: Option<String>,
    /// Collect each iteration's episodes while the learner takes that iteration's
    /// updates, on two threads: the updates then see the replay without the block being
    /// collected (one block of lag), which keeps the run deterministic — the rollout
    /// acts with the weights from before the updates, whatever the thread timing — and
    /// should put both cores to work. False (serial: collect, then learn on everything)
    /// is the default, how the shipped policies were trained and what older cards,
    /// without the field, mean; on two cores the overlap is slower
    /// (docs/measurements.md).
    #[serde(default)]
    pub overlap: bool,
}

impl Default for Config {
    /// JaxMARL's VDN for MPE: lr 0.005, target every 200 updates, buffer 5000 episodes,
    /// and [`UpdateConfig::default`].
    fn default() -> Self {
        Config {
            timesteps: 2_000_000,
            num_envs: 32,
            updates_per_iteration: 4,
            buffer_episodes: 5000,
            learning_starts: 256,
            learner: UpdateConfig::default(),
            lr: 0.005,
            lr_end: 0.0005,
            target_update_interval: 200,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 200_000,
            test_interval: 250,
            test_episodes: 128,
            seed: 0,
            guide: None,
            guide_steps: 0,
            guide_fraction: 0.5,
            init: None,
            overlap: false,
        }
    }
}

impl Config {
    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        self.learner.validate()?;
        require(
            self.num_envs > 0
                && self.updates_per_iteration > 0
                && self.test_interval > 0
                && self.test_episodes > 0,
            "--num-envs, --updates-per-iteration, --test-interval and --test-episodes must be at least 1",
        )?;
        require(
            positive(self.lr) && positive(self.lr_end),
            "--lr and --lr-end must be positive numbers",
        )?;
        require(
            (0.0..=1.0).contains(&self.epsilon_start) && (0.0..=1.0).contains(&self.epsilon_end),
            "--epsilon-end (and epsilon_start) must be in [0, 1]",
        )?;
        require(
            (0.0..=1.0).contains(&self.guide_fraction),
            "--guide-fraction must be in [0, 1]",
        )?;
        require(
            self.guide.is_some() || self.guide_steps == 0,
            "--guide-steps needs --guide POLICY (e.g. --guide heuristic)",
        )?;
        require(
            self.target_update_interval > 0,
            "the target update interval must be at least 1",
        )?;
        require(
            self.buffer_episodes >= self.learner.batch_episodes,
            "the replay buffer must hold at least one batch of episodes",
        )
    }
}

/// One point of the learning curve.
#[derive(Clone, Debug, Serialize)]
pub struct CurvePoint {
    pub updates: u64,
    pub env_steps: u64,
    pub epsilon: f64,
    pub loss: f32,
    pub test_return: f32,
    pub seconds: f64,
}
/// A checkpoint written: where, and the test return that triggered it.
#[derive(Clone, Debug, Serialize)]
pub struct Checkpoint {
    pub path: PathBuf,
    pub test_return: f32,
    pub updates: u64,
    pub env_steps: u64,
}

#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub checkpoints: Vec<Checkpoint>,
    pub best_test_return: f32,
    pub final_test_return: f32,
    pub updates: u64,
    pub env_steps: u64,
    /// Episodes collected, and how many of them the guide collected.
    pub episodes: u64,
    pub guided_episodes: u64,
    pub seconds: f64,
}

fn epsilon(cfg: &Config, env_steps: u64) -> f64 {
    let frac = (env_steps as f64 / cfg.epsilon_decay_steps.max(1) as f64).min(1.0);
    cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)
}

/// Whether collection iteration `k` goes to the guide: guided iterations are spread
/// evenly, iteration k being guided when ⌊(k+1)·f⌋ > ⌊k·f⌋, so that after K iterations
/// ⌊K·f⌋ of them were.
pub fn guided_iteration(k: u64, fraction: f64) -> bool {
    let k = k as f64;
    ((k + 1.0) * fraction).floor() > (k * fraction).floor()
}

/// Salt of the test episodes' stream: tests never replay training episodes.
const TEST_STREAM: u64 = 0x7E57_0000_0000_0000;
/// What an online checkpoint's card says about the run at the moment it was saved.
#[derive(Clone, Debug, Serialize)]
pub struct CheckpointMetrics {
    pub test_return: f32,
    /// The `--save-at` threshold that triggered it, if one did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f32>,
    pub updates: u64,
    pub env_steps: u64,
}

/// The sections of an online checkpoint's card beyond header, config and metrics.
#[derive(Clone, Debug, Serialize)]
pub struct CardSections {
    /// The `--init` checkpoint (its weights' hash), when training continued from one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub parents: Vec<Parent>,
}

/// Write a checkpoint directory: weights + card.
pub fn save_checkpoint(
    dir: &Path,
    kind: EnvKind,
    net: &Mlp,
    cfg: &Config,
    metrics: &CheckpointMetrics,
    parents: &[Parent],
) -> Result<(), NnError> {
    let card = Card {
        header: q_header(
            kind.scenario().spec(),
            net,
            "mpeds vdn train (online VDN, double-Q, ground-truth reward)",
        ),
        config: cfg,
        metrics,
        sections: CardSections {
            parents: parents.to_vec(),
        },
    };
    card.save(dir, net)
}

/// A network to continue training from, and the checkpoint it came from.
pub struct InitialNetwork {
    pub net: Mlp,
    pub source: Parent,
}

impl InitialNetwork {
    /// Reads a `vdn train` checkpoint for `kind`; a fine-tuned one (whose greedy action
    /// is tied to a BC support) is refused.
    pub fn load(dir: &Path, kind: EnvKind) -> Result<InitialNetwork> {
        let policy = QPolicy::load(dir, kind.scenario().spec()).map_err(TrainError::Config)?;
        if policy.support.is_some() {
            return Err(TrainError::Config(format!(
                "--init {}: a fine-tuned checkpoint (its greedy action is tied to a BC support); continue from a `vdn train` checkpoint",
                dir.display()
            )));
        }
        Ok(InitialNetwork {
            net: policy.net,
            source: file_parent(Some("init"), dir, WEIGHTS_FILE)?,
        })
    }
}

/// Train; `guide` is the policy `cfg.guide` names and `init` the network `cfg.init`
/// names, both resolved by the caller ([`train_dir`] does that). `save_at` are
/// test-return thresholds: the first time the greedy test return reaches one, the
/// network is saved as `out/ret<threshold>`; the best-testing network as `out/best`,
/// the last as `out/last`. `report` sees every curve point.
pub fn train(
    kind: EnvKind,
    cfg: &Config,
    mut guide: Option<Box<dyn crate::policy::Policy>>,
    init: Option<InitialNetwork>,
    save_at: &[f32],
    out: &Path,
    report: &mut dyn FnMut(&CurvePoint),
) -> Result<(TrainSummary, Vec<CurvePoint>)> {
    cfg.validate().map_err(TrainError::Config)?;
    if cfg.guide.is_some() != guide.is_some() {
        return Err(TrainError::Config(
            "pass the guide policy exactly when the config names one".into(),
        ));
    }
    let start = std::time::Instant::now();
    let spec = kind.scenario().spec().clone();
    let (n, d, na) = (spec.num_agents(), spec.max_obs_dim(), spec.num_actions());
    let mut rng = Rng::stream(cfg.seed, 0);
    let mut learner = Learner::new(&cfg.learner, n, d, na, spec.horizon, &mut rng)
        .with_action_counts(&spec.actions);
    let mut parents = Vec::new();
    if let Some(init) = init {
        if init.net.sizes() != learner.online.sizes() {
            return Err(TrainError::Config(format!(
                "--init {}: network sizes {:?}, but the config's are {:?}",
                init.source.path,
                init.net.sizes(),
                learner.online.sizes()
            )));
        }
        learner.online.copy_from(&init.net);
        learner.target.copy_from(&init.net);
        parents.push(init.source);
    }
    let mut replay = Replay::new(cfg.buffer_episodes, n, d, spec.horizon);
    if spec.heterogeneous_actions() {
        // Bootstrap each agent from its own actions only (speaker-listener's speaker).
        let own: Vec<u64> = spec.actions.iter().map(|&c| (1u64 << c) - 1).collect();
        let masks = own.repeat(cfg.buffer_episodes * spec.horizon);
        replay.set_support(masks).map_err(TrainError::Config)?;
    }
    // A Q policy acting within each agent's own actions.
    let q_policy = |net: Mlp, name: &str| {
        let mut p = QPolicy::new(net, n, d, name);
        p.actions = spec.actions.clone();
        p
    };
    let mut sample_rng = Rng::stream(cfg.seed, 1);
    let (mut env_steps, mut updates, mut episodes, mut guided_episodes) = (0u64, 0u64, 0u64, 0u64);
    let mut thresholds: Vec<f32> = save_at.to_vec();
    thresholds.sort_by(f32::total_cmp);
    let mut curve = Vec::new();
    let mut checkpoints = Vec::new();
    let mut last_loss = f32::NAN;
    let mut next_test = cfg.test_interval;
    let mut best = f32::NEG_INFINITY;
    let mut picks = vec![0usize; cfg.learner.batch_episodes];
    let test = |net: &Mlp| -> f32 {
        let mut p = q_policy(net.clone(), "test");
        let r = evaluate(kind, &mut p, cfg.test_episodes, cfg.seed ^ TEST_STREAM);
        r.chunks_exact(n)
            .map(|row| spec.team_return(row))
            .sum::<f32>()
            / cfg.test_episodes as f32
    };
    let learn_from = cfg.learning_starts.max(cfg.learner.batch_episodes);
    while env_steps < cfg.timesteps {
        // act: ε-greedy rollouts of whole episodes with the current network
        let eps = epsilon(cfg, env_steps);
        let guided = env_steps < cfg.guide_steps
            && guided_iteration(episodes / cfg.num_envs as u64, cfg.guide_fraction);
        if guided {
            guided_episodes += cfg.num_envs as u64;
        }
        let first_episode = episodes;
        episodes += cfg.num_envs as u64;
        env_steps += (cfg.num_envs * EPISODE_LEN) as u64;
        let progress = (env_steps as f64 / cfg.timesteps.max(1) as f64).min(1.0) as f32;
        let lr = cfg.lr + progress * (cfg.lr_end - cfg.lr);
        let acting = learner.online.clone();
        let collect = |guide: &mut Option<Box<dyn crate::policy::Policy>>| match guide.as_mut() {
            Some(g) if guided => {
                let mut policy = EpsilonNoise::new(g, &spec, eps, None);
                rollout(kind, &mut policy, cfg.seed, first_episode, cfg.num_envs)
            }
            _ => {
                let mut policy = EpsilonNoise::new(q_policy(acting, "vdn"), &spec, eps, None);
                rollout(kind, &mut policy, cfg.seed, first_episode, cfg.num_envs)
            }
        };
        // learn, update target
        let mut learn = |learner: &mut Learner, replay: &Replay| {
            let mut loss = f32::NAN;
            for _ in 0..cfg.updates_per_iteration {
                for p in picks.iter_mut() {
                    *p = sample_rng.below(replay.len() as u32) as usize;
                }
                loss = learner.update(replay, &picks, lr);
                updates += 1;
                if updates % cfg.target_update_interval == 0 {
                    learner.target.copy_from(&learner.online);
                }
            }
            loss
        };
        let overlapped = cfg.overlap && replay.len() >= learn_from;
        let block = if overlapped {
            let (block, loss) =
                rayon::join(|| collect(&mut guide), || learn(&mut learner, &replay));
            last_loss = loss;
            block
        } else {
            collect(&mut guide)
        };
        // store
        let per_ep = EPISODE_LEN * n * d;
        for k in 0..block.count {
            let team: Vec<f32> = block.rewards[k * EPISODE_LEN * n..(k + 1) * EPISODE_LEN * n]
                .chunks_exact(n)
                .map(|r| spec.team_return(r))
                .collect();
            replay.push(
                &block.obs[k * per_ep..(k + 1) * per_ep],
                &block.actions[k * EPISODE_LEN * n..(k + 1) * EPISODE_LEN * n],
                &team,
            );
        }
        if !overlapped {
            if replay.len() < learn_from {
                continue;
            }
            last_loss = learn(&mut learner, &replay);
        }
        // test, log, save
        if updates >= next_test || env_steps >= cfg.timesteps {
            next_test += cfg.test_interval;
            let ret = test(&learner.online);
            if ret > best {
                best = ret;
                let metrics = CheckpointMetrics {
                    test_return: ret,
                    threshold: None,
                    updates,
                    env_steps,
                };
                save_checkpoint(
                    &out.join("best"),
                    kind,
                    &learner.online,
                    cfg,
                    &metrics,
                    &parents,
                )?;
            }
            let point = CurvePoint {
                updates,
                env_steps,
                epsilon: eps,
                loss: last_loss,
                test_return: ret,
                seconds: start.elapsed().as_secs_f64(),
            };
            report(&point);
            curve.push(point);
            while let Some(&th) = thresholds.first() {
                if ret < th {
                    break;
                }
                thresholds.remove(0);
                let path = out.join(format!("ret{th}"));
                let metrics = CheckpointMetrics {
                    test_return: ret,
                    threshold: Some(th),
                    updates,
                    env_steps,
                };
                save_checkpoint(&path, kind, &learner.online, cfg, &metrics, &parents)?;
                checkpoints.push(Checkpoint {
                    path,
                    test_return: ret,
                    updates,
                    env_steps,
                });
            }
        }
    }
    let final_ret = test(&learner.online);
    let path = out.join("last");
    let metrics = CheckpointMetrics {
        test_return: final_ret,
        threshold: None,
        updates,
        env_steps,
    };
    save_checkpoint(&path, kind, &learner.online, cfg, &metrics, &parents)?;
    checkpoints.push(Checkpoint {
        path,
        test_return: final_ret,
        updates,
        env_steps,
    });
    Ok((
        TrainSummary {
            checkpoints,
            best_test_return: best.max(final_ret),
            final_test_return: final_ret,
            updates,
            env_steps,
            episodes,
            guided_episodes,
            seconds: start.elapsed().as_secs_f64(),
        },
        curve,
    ))
}

/// `vdn train`: resolves `cfg.guide` (a policy) and `cfg.init` (a checkpoint, whose
/// widths then replace `cfg.learner.hidden` and whose run continues at ε = `epsilon_end`),
/// trains, and writes `out/` — the checkpoints, `curve.csv`, its plot `curve.svg` and
/// `summary.json` — through a temporary directory renamed into place at the end.
pub fn train_dir(
    kind: EnvKind,
    mut cfg: Config,
    save_at: &[f32],
    out: &Path,
    force: bool,
    report: &mut dyn FnMut(&CurvePoint),
) -> Result<TrainSummary> {
    cfg.validate().map_err(TrainError::Config)?;
    let guide = match &cfg.guide {
        Some(spec) => {
            Some(crate::policy::load(spec, kind.scenario().spec()).map_err(TrainError::Config)?)
        }
        None => None,
    };
    let init = match &cfg.init {
        Some(dir) => {
            let init = InitialNetwork::load(Path::new(dir), kind)?;
            let sizes = init.net.sizes();
            cfg.learner.hidden = sizes[1..sizes.len() - 1].to_vec();
            cfg.epsilon_start = cfg.epsilon_end;
            Some(init)
        }
        None => None,
    };
    let dir = OutputDir::create(out, force)?;
    let (mut summary, curve) = train(kind, &cfg, guide, init, save_at, &dir.tmp, report)?;
    let mut csv = CurveCsv::new(&[
        "updates",
        "env_steps",
        "epsilon",
        "loss",
        "test_return",
        "seconds",
    ]);
    for p in &curve {
        csv.row(&[
            &p.updates,
            &p.env_steps,
            &Fixed(p.epsilon, 4),
            &p.loss,
            &p.test_return,
            &Fixed(p.seconds, 2),
        ]);
    }
    csv.write(&dir.file("curve.csv"))?;
    let line = crate::plot::Series {
        name: "greedy test return".into(),
        points: curve
            .iter()
            .map(|p| (p.env_steps as f64, p.test_return as f64))
            .collect(),
        dashed: false,
    };
    crate::plot::line_chart(
        &dir.file("curve.svg"),
        &format!("VDN on {kind}"),
        "env steps",
        "test return per agent",
        &[line],
    )
    .map_err(TrainError::Output)?;
    // Checkpoint paths point into the final directory, not the temporary one.
    for c in &mut summary.checkpoints {
        c.path = out.join(c.path.file_name().unwrap_or_default());
    }
    let text = serde_json::to_string_pretty(&summary).expect("a summary serialises");
    atomic_write(&dir.file("summary.json"), text.as_bytes())?;
    dir.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scaffold::assert_refused;

    #[test]
    fn guided_iterations_are_the_fraction_spread_evenly() {
        for fraction in [0.0, 0.1, 0.25, 0.5, 0.9, 1.0] {
            let mut guided = 0;
            for k in 0..200u64 {
                guided += u64::from(guided_iteration(k, fraction));
                assert_eq!(
                    guided,
                    ((k + 1) as f64 * fraction).floor() as u64,
                    "f {fraction}, K {}",
                    k + 1
                );
            }
        }
        // f = ½: every other iteration, starting with the second.
        let half: Vec<bool> = (0..4).map(|k| guided_iteration(k, 0.5)).collect();
        assert_eq!(half, [false, true, false, true]);
    }

    #[test]
    fn every_invalid_setting_is_refused_by_name() {
        assert_refused(
            &Config::default(),
            Config::validate,
            &[
                (|c| c.learner.batch_episodes = 0, "--batch-episodes"),
                (|c| c.learner.hidden = vec![64, 0], "--hidden"),
                (|c| c.learner.gamma = 1.5, "gamma"),
                (|c| c.learner.cql_alpha = f32::NAN, "--cql"),
                (|c| c.num_envs = 0, "--num-envs"),
                (|c| c.test_episodes = 0, "--test-episodes"),
                (|c| c.target_update_interval = 0, "target update interval"),
                (|c| c.buffer_episodes = 8, "replay buffer"),
                (|c| c.lr_end = 0.0, "--lr-end"),
                (|c| c.epsilon_end = 1.5, "--epsilon-end"),
                (|c| c.guide_fraction = -0.5, "--guide-fraction"),
                (|c| c.guide_steps = 10, "--guide-steps needs --guide"),
            ],
        );
    }
}
