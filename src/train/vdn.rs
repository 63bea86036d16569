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

use ndarray::{s, Array2, Array3};
use serde::{Deserialize, Serialize};

use crate::env::{EnvKind, EPISODE_LEN};
use crate::nn::{self, argmax_rows, Adam, Mlp, MlpTape, MlpWorkspace, Params};
use crate::policy::q::{masked_argmax, QPolicy, CARD_KIND};
use crate::policy::rollout::{evaluate, rollout};
use crate::policy::EpsilonNoise;
use crate::rng::Rng;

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
    /// Episodes per update.
    pub batch_episodes: usize,
    /// Episodes in the buffer before updates start.
    pub learning_starts: usize,
    /// Hidden widths of the agent network.
    pub hidden: Vec<usize>,
    /// Learning rate, decayed linearly to `lr_end` over the run.
    pub lr: f32,
    pub lr_end: f32,
    pub adam_eps: f32,
    pub gamma: f32,
    pub max_grad_norm: f32,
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
    /// Weight of the conservative (CQL) penalty Σ_i [logsumexp_a Q_i(o_i, ·) − Q_i(o_i, a_i)]
    /// on the replayed actions: 0 online; offline it keeps Q low on actions the data
    /// never took.
    #[serde(default)]
    pub cql_alpha: f32,
    /// A policy (`heuristic`, or a checkpoint) that collects `guide_fraction` of the
    /// episodes during the first `guide_steps` env steps, with the same ε noise;
    /// Q-learning is off-policy, so its episodes teach values like any other. It seeds
    /// the replay with a working speaker/listener protocol on reference, which ε-greedy
    /// exploration over 50 actions does not find (VDN plateaus near −18 there, also
    /// with a factored Q_move + Q_word head and 40 M steps). None: every episode is
    /// the learner's own.
    #[serde(default)]
    pub guide: Option<String>,
    #[serde(default)]
    pub guide_steps: u64,
    #[serde(default)]
    pub guide_fraction: f64,
    /// A checkpoint whose weights start both networks (training continued at a lower
    /// learning rate, say; the CLI then starts ε at `epsilon_end`). None: a fresh
    /// network.
    #[serde(default)]
    pub init: Option<String>,
}

impl Default for Config {
    /// JaxMARL's VDN for MPE (reference-code.md §8): lr 0.005, Adam eps 1e-3, γ 0.9,
    /// clip 25, target every 200 updates, buffer 5000 / batch 32 episodes, hidden 64.
    fn default() -> Self {
        Config {
            timesteps: 2_000_000,
            num_envs: 32,
            updates_per_iteration: 4,
            buffer_episodes: 5000,
            batch_episodes: 32,
            learning_starts: 256,
            hidden: vec![64, 64],
            lr: 0.005,
            lr_end: 0.0005,
            adam_eps: 1e-3,
            gamma: 0.9,
            max_grad_norm: 25.0,
            target_update_interval: 200,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 200_000,
            test_interval: 250,
            test_episodes: 128,
            seed: 0,
            cql_alpha: 0.0,
            guide: None,
            guide_steps: 0,
            guide_fraction: 0.5,
            init: None,
        }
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

/// Whole episodes, `[capacity, 26, agents, obs_dim]` observations, `[capacity, 26,
/// agents]` actions, `[capacity, 26]` team rewards. The final observation is not kept:
/// it follows the terminal transition, which never bootstraps.
pub struct Replay {
    obs: Vec<f32>,
    actions: Vec<u8>,
    rewards: Vec<f32>,
    /// Offline only: `[capacity, 26, agents]` bit masks of the actions a target may
    /// bootstrap from (discrete BCQ's support; see [`Replay::set_support`]). Empty: all.
    support: Vec<u64>,
    capacity: usize,
    len: usize,
    next: usize,
    ep_obs: usize,
    ep_act: usize,
}

impl Replay {
    pub fn new(capacity: usize, agents: usize, obs_dim: usize) -> Self {
        let ep_obs = EPISODE_LEN * agents * obs_dim;
        let ep_act = EPISODE_LEN * agents;
        Replay {
            obs: vec![0.0; capacity * ep_obs],
            actions: vec![0; capacity * ep_act],
            rewards: vec![0.0; capacity * EPISODE_LEN],
            support: Vec::new(),
            capacity,
            len: 0,
            next: 0,
            ep_obs,
            ep_act,
        }
    }

    /// Store one episode: `[26, agents, obs_dim]` obs, actions, team rewards.
    pub fn push(&mut self, obs: &[f32], actions: &[u8], rewards: &[f32]) {
        let k = self.next;
        self.obs[k * self.ep_obs..(k + 1) * self.ep_obs].copy_from_slice(obs);
        self.actions[k * self.ep_act..(k + 1) * self.ep_act].copy_from_slice(actions);
        self.rewards[k * EPISODE_LEN..(k + 1) * EPISODE_LEN].copy_from_slice(rewards);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Restrict the double-Q argmax at every stored step to the set bits of its mask
    /// (`[capacity, 26, agents]`, as the episodes were pushed): the target then values
    /// only actions the behaviour data supports.
    pub fn set_support(&mut self, masks: Vec<u64>) {
        assert_eq!(
            masks.len(),
            self.capacity * self.ep_act,
            "one mask per stored step and agent"
        );
        self.support = masks;
    }
}

/// The learner: online and target networks, optimiser and reusable buffers.
pub struct Learner {
    pub online: Mlp,
    pub target: Mlp,
    grads: Mlp,
    adam: Adam,
    cfg: Config,
    agents: usize,
    obs_dim: usize,
    input: Array2<f32>,
    tape: MlpTape,
    target_ws: MlpWorkspace,
    d_q: Array2<f32>,
    greedy: Vec<usize>,
    batch_actions: Array3<u8>,
    batch_rewards: Array2<f32>,
}

impl Learner {
    pub fn new(
        cfg: &Config,
        agents: usize,
        obs_dim: usize,
        num_actions: usize,
        rng: &mut Rng,
    ) -> Self {
        let mut sizes = vec![obs_dim + agents];
        sizes.extend(&cfg.hidden);
        sizes.push(num_actions);
        let online = Mlp::new(&sizes, rng);
        let target = online.clone();
        // Rows t = 0..25 only: the final observation follows the terminal transition,
        // which never bootstraps, so no network ever needs to see it.
        let rows = cfg.batch_episodes * EPISODE_LEN * agents;
        Learner {
            grads: online.zeros_like(),
            online,
            target,
            adam: Adam::new(cfg.adam_eps),
            cfg: cfg.clone(),
            agents,
            obs_dim,
            input: Array2::zeros((rows, obs_dim + agents)),
            tape: MlpTape::default(),
            target_ws: MlpWorkspace::default(),
            d_q: Array2::zeros((rows, num_actions)),
            greedy: vec![0; rows],
            batch_actions: Array3::zeros((cfg.batch_episodes, EPISODE_LEN, agents)),
            batch_rewards: Array2::zeros((cfg.batch_episodes, EPISODE_LEN)),
        }
    }

    /// One double-Q TD update on the replay episodes `picks`; returns the loss.
    pub fn update(&mut self, replay: &Replay, picks: &[usize], lr: f32) -> f32 {
        let (n, d) = (self.agents, self.obs_dim);
        let steps = EPISODE_LEN;
        // input rows (episode, t, agent): observation then one-hot agent id
        {
            let input = self.input.as_slice_mut().expect("contiguous");
            for (b, &k) in picks.iter().enumerate() {
                let src = &replay.obs[k * replay.ep_obs..(k + 1) * replay.ep_obs];
                let rows = b * steps * n * (d + n)..(b + 1) * steps * n * (d + n);
                crate::policy::with_agent_ids(src, d, n, &mut input[rows]);
                self.batch_actions
                    .slice_mut(s![b, .., ..])
                    .as_slice_mut()
                    .expect("contiguous")
                    .copy_from_slice(&replay.actions[k * replay.ep_act..(k + 1) * replay.ep_act]);
                self.batch_rewards
                    .slice_mut(s![b, ..])
                    .as_slice_mut()
                    .expect("contiguous")
                    .copy_from_slice(&replay.rewards[k * EPISODE_LEN..(k + 1) * EPISODE_LEN]);
            }
        }
        // One online forward covers Q(o_t) and, for double Q, argmax Q(o_{t+1}).
        self.online.forward_train(self.input.view(), &mut self.tape);
        let q = self.tape.output();
        if replay.support.is_empty() {
            argmax_rows(q, &mut self.greedy);
        } else {
            for (b, &k) in picks.iter().enumerate() {
                let masks = &replay.support[k * replay.ep_act..(k + 1) * replay.ep_act];
                for (j, &mask) in masks.iter().enumerate() {
                    let r = b * steps * n + j;
                    self.greedy[r] = masked_argmax(q.row(r), mask);
                }
            }
        }
        let q_target = self.target.infer(self.input.view(), &mut self.target_ws);
        self.d_q.fill(0.0);
        let batch = picks.len();
        let inv = 1.0 / (batch * EPISODE_LEN) as f32;
        let mut loss = 0.0f64;
        for b in 0..batch {
            for t in 0..EPISODE_LEN {
                let row = |t: usize, i: usize| (b * steps + t) * n + i;
                let (mut q_taken, mut q_next) = (0.0f32, 0.0f32);
                for i in 0..n {
                    q_taken += q[[row(t, i), self.batch_actions[[b, t, i]] as usize]];
                }
                // The 26th transition ends the episode: no bootstrap (JaxMARL's done).
                if t + 1 < EPISODE_LEN {
                    for i in 0..n {
                        q_next += q_target[[row(t + 1, i), self.greedy[row(t + 1, i)]]];
                    }
                }
                let td_target = self.batch_rewards[[b, t]] + self.cfg.gamma * q_next;
                let err = q_taken - td_target;
                loss += (err * err) as f64;
                for i in 0..n {
                    self.d_q[[row(t, i), self.batch_actions[[b, t, i]] as usize]] = 2.0 * err * inv;
                }
            }
        }
        if self.cfg.cql_alpha > 0.0 {
            loss += self.conservative_penalty(batch) as f64;
        }
        self.grads.set_zero();
        self.online
            .backward(&mut self.tape, self.d_q.view(), &mut self.grads);
        self.grads.clip_global_norm(self.cfg.max_grad_norm);
        self.adam.step(&mut self.online, &self.grads, lr);
        (loss * inv as f64) as f32
    }
}

impl Learner {
    /// Adds α·(logsumexp Q − Q(a_data)) per agent row, averaged like the TD error, to
    /// `d_q`; returns its value scaled as the TD loss is (sum, then × batch·26 later).
    fn conservative_penalty(&mut self, batch: usize) -> f32 {
        let alpha = self.cfg.cql_alpha;
        let n = self.agents;
        let q = self.tape.output();
        let inv = 1.0 / (batch * EPISODE_LEN) as f32;
        let mut total = 0.0f32;
        for b in 0..batch {
            for t in 0..EPISODE_LEN {
                for i in 0..n {
                    let r = (b * EPISODE_LEN + t) * n + i;
                    let a = self.batch_actions[[b, t, i]] as usize;
                    let row = q.row(r);
                    let max = row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
                    let z: f32 = row.iter().map(|&v| (v - max).exp()).sum();
                    total += alpha * (max + z.ln() - row[a]);
                    for (j, &v) in row.iter().enumerate() {
                        let p = (v - max).exp() / z;
                        let g = p - if j == a { 1.0 } else { 0.0 };
                        self.d_q[[r, j]] += alpha * g * inv;
                    }
                }
            }
        }
        total
    }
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
    pub seconds: f64,
}

fn epsilon(cfg: &Config, env_steps: u64) -> f64 {
    let frac = (env_steps as f64 / cfg.epsilon_decay_steps.max(1) as f64).min(1.0);
    cfg.epsilon_start + frac * (cfg.epsilon_end - cfg.epsilon_start)
}

/// Salt of the test episodes' stream: tests never replay training episodes.
const TEST_STREAM: u64 = 0x7E57_0000_0000_0000;

/// Write a checkpoint directory: weights + card.
pub fn save_checkpoint(
    dir: &Path,
    kind: EnvKind,
    net: &Mlp,
    cfg: &Config,
    metrics: serde_json::Value,
) -> Result<(), nn::NnError> {
    let card = q_card(
        kind,
        net,
        "mpeds vdn train (online VDN, double-Q, ground-truth reward)",
        serde_json::json!({ "config": cfg, "metrics": metrics }),
    );
    std::fs::create_dir_all(dir).map_err(|e| nn::NnError::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    nn::save(dir, net, &card)
}

/// The card of a `vdn-q` checkpoint (what [`QPolicy::load`] checks), with the
/// trainer's own fields (config, metrics, lineage) merged in.
pub fn q_card(
    kind: EnvKind,
    net: &Mlp,
    trainer: &str,
    fields: serde_json::Value,
) -> serde_json::Value {
    let spec = kind.scenario().spec().clone();
    let sizes = net.sizes();
    let mut card = serde_json::json!({
        "kind": CARD_KIND,
        "architecture": "parameter-shared MLP, input = observation + one-hot agent id, ReLU, output = Q per action",
        "sizes": sizes,
        "env": spec.name,
        "agents": spec.agents,
        "obs_dim": spec.max_obs_dim(),
        "trainer": trainer,
        "mpeds_version": env!("CARGO_PKG_VERSION"),
    });
    if let (Some(card), serde_json::Value::Object(fields)) = (card.as_object_mut(), fields) {
        card.extend(fields);
    }
    card
}

/// Train; `guide` is the policy `cfg.guide` names and `init` the network `cfg.init`
/// names, both resolved by the caller. `save_at` are ascending test-return
/// thresholds: the first time the greedy test return reaches one, the network is
/// saved as `out/ret<threshold>`; the best-testing network as `out/best`, the last
/// as `out/last`. `report` sees every curve point.
pub fn train(
    kind: EnvKind,
    cfg: &Config,
    mut guide: Option<Box<dyn crate::policy::Policy>>,
    init: Option<Mlp>,
    save_at: &[f32],
    out: &Path,
    report: &mut dyn FnMut(&CurvePoint),
) -> Result<(TrainSummary, Vec<CurvePoint>), nn::NnError> {
    let start = std::time::Instant::now();
    let spec = kind.scenario().spec().clone();
    let (n, d, na) = (spec.num_agents(), spec.max_obs_dim(), spec.num_actions);
    let mut rng = Rng::stream(cfg.seed, 0);
    let mut learner = Learner::new(cfg, n, d, na, &mut rng);
    if let Some(net) = init {
        // The caller takes `cfg.hidden` from the checkpoint, so the shapes agree.
        assert_eq!(
            net.sizes(),
            learner.online.sizes(),
            "initial network = cfg's architecture"
        );
        learner.online.copy_from(&net);
        learner.target.copy_from(&net);
    }
    let mut replay = Replay::new(cfg.buffer_episodes, n, d);
    let mut sample_rng = Rng::stream(cfg.seed, 1);
    let (mut env_steps, mut updates, mut episodes) = (0u64, 0u64, 0u64);
    let mut thresholds: Vec<f32> = save_at.to_vec();
    thresholds.sort_by(f32::total_cmp);
    let mut curve = Vec::new();
    let mut checkpoints = Vec::new();
    let mut last_loss = f32::NAN;
    let mut next_test = cfg.test_interval;
    let mut best = f32::NEG_INFINITY;
    let mut picks = vec![0usize; cfg.batch_episodes];
    let test = |net: &Mlp| -> f32 {
        let mut p = QPolicy::new(net.clone(), n, d, "test");
        let r = evaluate(kind, &mut p, cfg.test_episodes, cfg.seed ^ TEST_STREAM);
        r.chunks_exact(n)
            .map(|row| spec.team_return(row))
            .sum::<f32>()
            / cfg.test_episodes as f32
    };
    while env_steps < cfg.timesteps {
        // act: ε-greedy rollouts of whole episodes with the current network
        let eps = epsilon(cfg, env_steps);
        // Guided iterations are spread evenly: iteration k is guided when ⌊(k+1)·f⌋ > ⌊k·f⌋.
        let k = (episodes / cfg.num_envs as u64) as f64;
        let guided = env_steps < cfg.guide_steps
            && ((k + 1.0) * cfg.guide_fraction).floor() > (k * cfg.guide_fraction).floor();
        let block = match guide.as_mut() {
            Some(g) if guided => {
                let mut policy = EpsilonNoise::new(g, &spec, eps, None);
                rollout(kind, &mut policy, cfg.seed, episodes, cfg.num_envs)
            }
            _ => {
                let mut policy = EpsilonNoise::new(
                    QPolicy::new(learner.online.clone(), n, d, "vdn"),
                    &spec,
                    eps,
                    None,
                );
                rollout(kind, &mut policy, cfg.seed, episodes, cfg.num_envs)
            }
        };
        episodes += cfg.num_envs as u64;
        env_steps += (cfg.num_envs * EPISODE_LEN) as u64;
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
        if replay.len < cfg.learning_starts.max(cfg.batch_episodes) {
            continue;
        }
        // learn, update target
        let progress = (env_steps as f64 / cfg.timesteps.max(1) as f64).min(1.0) as f32;
        let lr = cfg.lr + progress * (cfg.lr_end - cfg.lr);
        for _ in 0..cfg.updates_per_iteration {
            for p in picks.iter_mut() {
                *p = sample_rng.below(replay.len as u32) as usize;
            }
            last_loss = learner.update(&replay, &picks, lr);
            updates += 1;
            if updates % cfg.target_update_interval == 0 {
                learner.target.copy_from(&learner.online);
            }
        }
        // test, log, save
        if updates >= next_test || env_steps >= cfg.timesteps {
            next_test += cfg.test_interval;
            let ret = test(&learner.online);
            if ret > best {
                best = ret;
                let metrics = serde_json::json!({"test_return": ret, "updates": updates, "env_steps": env_steps});
                save_checkpoint(&out.join("best"), kind, &learner.online, cfg, metrics)?;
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
                save_checkpoint(
                    &path,
                    kind,
                    &learner.online,
                    cfg,
                    serde_json::json!({"test_return": ret, "threshold": th, "updates": updates, "env_steps": env_steps}),
                )?;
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
    save_checkpoint(
        &path,
        kind,
        &learner.online,
        cfg,
        serde_json::json!({"test_return": final_ret, "updates": updates, "env_steps": env_steps}),
    )?;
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
            seconds: start.elapsed().as_secs_f64(),
        },
        curve,
    ))
}
