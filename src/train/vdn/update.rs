//! The VDN update both VDN trainers run (online on the environment's reward,
//! [`super::online`]; offline on a learned one, [`super::offline`]): a replay of whole
//! episodes and the learner, a parameter-shared MLP agent network (observation +
//! one-hot agent id → Q per action) with Q_tot = Σ_i Q_i, a target network and
//! one-step double-Q targets (JaxMARL's `vdn_ff`). Also the `vdn-q` checkpoint header
//! both write.

use std::ops::Range;

use ndarray::{s, Array2, Array3};
use serde::{Deserialize, Serialize};

use crate::env::EnvSpec;
use crate::nn::{argmax_rows, shard_ranges, Adam, Mlp, MlpTape, MlpWorkspace, Params, Shards};
use crate::policy::q::{masked_argmax, CARD_KIND};
use crate::rng::Rng;
use crate::scaffold::{non_negative, positive, require, PolicyHeader};

/// What one [`Learner::update`] uses: the network's widths, the batch, the optimiser and
/// the TD target's settings. Both VDN trainers' configs hold one (`learner`; flattened
/// in their cards).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UpdateConfig {
    /// Episodes per update.
    pub batch_episodes: usize,
    /// Hidden widths of the agent network.
    pub hidden: Vec<usize>,
    /// Adam's ε.
    pub adam_eps: f32,
    /// Discount of the TD target.
    pub gamma: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// Weight of the conservative (CQL) penalty Σ_i [logsumexp_a Q_i(o_i, ·) − Q_i(o_i, a_i)]
    /// on the replayed actions: 0 online; offline it keeps Q low on actions the data
    /// never took.
    #[serde(default)]
    pub cql_alpha: f32,
    /// Fixed ranges the batch's episodes are cut into, run side by side with their
    /// gradients summed in shard order: the parallelism of an update, with the same
    /// bits for any thread count (but not across shard counts: a sum's order changes).
    /// 1 where it is absent: cards written before it existed mean the unsharded update.
    #[serde(default = "one_shard", skip_serializing_if = "is_one_shard")]
    pub shards: usize,
}

fn one_shard() -> usize {
    1
}

fn is_one_shard(shards: &usize) -> bool {
    *shards == 1
}

impl Default for UpdateConfig {
    /// JaxMARL's VDN for MPE: 32 episodes per update, widths 64, 64, Adam ε 1e-3, γ 0.9,
    /// clip 25; no conservative penalty; one shard.
    fn default() -> Self {
        UpdateConfig {
            batch_episodes: 32,
            hidden: vec![64, 64],
            adam_eps: 1e-3,
            gamma: 0.9,
            max_grad_norm: 25.0,
            cql_alpha: 0.0,
            shards: 1,
        }
    }
}

impl UpdateConfig {
    pub fn validate(&self) -> Result<(), String> {
        require(
            self.batch_episodes > 0,
            "--batch-episodes must be at least 1",
        )?;
        require(
            !self.hidden.is_empty() && !self.hidden.contains(&0),
            "--hidden needs one or more positive widths, e.g. 64,64",
        )?;
        require(
            positive(self.adam_eps) && positive(self.max_grad_norm),
            "adam_eps and max_grad_norm must be positive",
        )?;
        require(
            self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma),
            "gamma must be in [0, 1]",
        )?;
        require(
            non_negative(self.cql_alpha),
            "--cql must be a non-negative number",
        )?;
        require(
            (1..=self.batch_episodes).contains(&self.shards),
            "--shards must be between 1 and the episodes per update (batch_episodes)",
        )
    }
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
    /// Steps per episode.
    horizon: usize,
}

impl Replay {
    pub fn new(capacity: usize, agents: usize, obs_dim: usize, horizon: usize) -> Self {
        let ep_obs = horizon * agents * obs_dim;
        let ep_act = horizon * agents;
        Replay {
            obs: vec![0.0; capacity * ep_obs],
            actions: vec![0; capacity * ep_act],
            rewards: vec![0.0; capacity * horizon],
            horizon,
            support: Vec::new(),
            capacity,
            len: 0,
            next: 0,
            ep_obs,
            ep_act,
        }
    }

    /// Episodes stored (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Store one episode: `[26, agents, obs_dim]` obs, actions, team rewards.
    pub fn push(&mut self, obs: &[f32], actions: &[u8], rewards: &[f32]) {
        let k = self.next;
        self.obs[k * self.ep_obs..(k + 1) * self.ep_obs].copy_from_slice(obs);
        self.actions[k * self.ep_act..(k + 1) * self.ep_act].copy_from_slice(actions);
        let h = self.horizon;
        self.rewards[k * h..(k + 1) * h].copy_from_slice(rewards);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Restrict the double-Q argmax at every stored step to the set bits of its mask
    /// (`[capacity, 26, agents]`, as the episodes were pushed): the target then values
    /// only actions the behaviour data supports.
    pub fn set_support(&mut self, masks: Vec<u64>) -> Result<(), String> {
        if masks.len() != self.capacity * self.ep_act {
            return Err(format!(
                "{} support masks for {} stored steps and agents",
                masks.len(),
                self.capacity * self.ep_act
            ));
        }
        self.support = masks;
        Ok(())
    }
}

/// One shard's buffers: its episodes' input rows, tapes, TD gradient and parameter
/// gradients, kept across updates.
struct ShardState {
    input: Array2<f32>,
    tape: MlpTape,
    target_ws: MlpWorkspace,
    d_q: Array2<f32>,
    greedy: Vec<usize>,
    actions: Array3<u8>,
    rewards: Array2<f32>,
    grads: Mlp,
}

/// The learner: online and target networks, optimiser and per-shard buffers.
pub struct Learner {
    pub online: Mlp,
    pub target: Mlp,
    grads: Mlp,
    adam: Adam,
    cfg: UpdateConfig,
    agents: usize,
    obs_dim: usize,
    horizon: usize,
    /// Each agent's action count: the conservative penalty's log-sum-exp runs over
    /// an agent's own actions only.
    counts: Vec<usize>,
    /// Each shard's range of the batch's episodes (fixed: every batch has
    /// `batch_episodes`).
    ranges: Vec<Range<usize>>,
    shards: Shards<ShardState>,
}

impl Learner {
    pub fn new(
        cfg: &UpdateConfig,
        agents: usize,
        obs_dim: usize,
        num_actions: usize,
        horizon: usize,
        rng: &mut Rng,
    ) -> Self {
        let mut sizes = vec![obs_dim + agents];
        sizes.extend(&cfg.hidden);
        sizes.push(num_actions);
        let online = Mlp::new(&sizes, rng);
        let target = online.clone();
        let ranges = shard_ranges(cfg.batch_episodes, cfg.shards);
        let shards = Shards::new(cfg.shards, |i| {
            let episodes = ranges[i].len();
            // Rows t = 0..25 only: the final observation follows the terminal
            // transition, which never bootstraps, so no network ever needs to see it.
            let rows = episodes * horizon * agents;
            ShardState {
                input: Array2::zeros((rows, obs_dim + agents)),
                tape: MlpTape::default(),
                target_ws: MlpWorkspace::default(),
                d_q: Array2::zeros((rows, num_actions)),
                greedy: vec![0; rows],
                actions: Array3::zeros((episodes, horizon, agents)),
                rewards: Array2::zeros((episodes, horizon)),
                grads: online.zeros_like(),
            }
        });
        Learner {
            grads: online.zeros_like(),
            online,
            target,
            adam: Adam::new(cfg.adam_eps),
            cfg: cfg.clone(),
            agents,
            obs_dim,
            horizon,
            counts: vec![num_actions; agents],
            ranges,
            shards,
        }
    }

    /// Agent i has `counts[i]` of the network's actions.
    pub fn with_action_counts(mut self, counts: &[usize]) -> Self {
        self.counts = counts.to_vec();
        self
    }

    /// One double-Q TD update on the replay episodes `picks` (a batch of
    /// `batch_episodes`); returns the loss. The batch's episodes are cut into
    /// `cfg.shards` fixed ranges that run side by side, their gradients summed in shard
    /// order: the same bits for any thread count.
    pub fn update(&mut self, replay: &Replay, picks: &[usize], lr: f32) -> f32 {
        assert_eq!(
            picks.len(),
            self.cfg.batch_episodes,
            "one batch of episodes"
        );
        assert_eq!(
            replay.horizon, self.horizon,
            "the replay's episodes are the learner's"
        );
        let inv = 1.0 / (picks.len() * self.horizon) as f32;
        let (online, target, ranges) = (&self.online, &self.target, &self.ranges);
        let (cfg, n, d, counts) = (&self.cfg, self.agents, self.obs_dim, &self.counts);
        let losses = self.shards.run(|i, shard| {
            shard.td_gradient(
                online,
                target,
                cfg,
                replay,
                &picks[ranges[i].clone()],
                (n, d),
                counts,
                inv,
            )
        });
        let loss: f64 = losses.iter().sum();
        self.shards.sum_into(&mut self.grads, |shard| &shard.grads);
        self.grads.clip_global_norm(self.cfg.max_grad_norm);
        self.adam.step(&mut self.online, &self.grads, lr);
        (loss * inv as f64) as f32
    }
}

impl ShardState {
    /// Fills `grads` with this shard's share of the batch gradient (TD errors scaled by
    /// the whole batch's `inv` = 1 / (batch·26)); returns its summed squared TD error
    /// (plus the conservative penalty).
    #[allow(clippy::too_many_arguments)]
    fn td_gradient(
        &mut self,
        online: &Mlp,
        target: &Mlp,
        cfg: &UpdateConfig,
        replay: &Replay,
        picks: &[usize],
        (n, d): (usize, usize),
        counts: &[usize],
        inv: f32,
    ) -> f64 {
        let steps = replay.horizon;
        // input rows (episode, t, agent): observation then one-hot agent id
        {
            let input = self.input.as_slice_mut().expect("contiguous");
            for (b, &k) in picks.iter().enumerate() {
                let src = &replay.obs[k * replay.ep_obs..(k + 1) * replay.ep_obs];
                let rows = b * steps * n * (d + n)..(b + 1) * steps * n * (d + n);
                crate::policy::with_agent_ids(src, d, n, &mut input[rows]);
                self.actions
                    .slice_mut(s![b, .., ..])
                    .as_slice_mut()
                    .expect("contiguous")
                    .copy_from_slice(&replay.actions[k * replay.ep_act..(k + 1) * replay.ep_act]);
                self.rewards
                    .slice_mut(s![b, ..])
                    .as_slice_mut()
                    .expect("contiguous")
                    .copy_from_slice(&replay.rewards[k * steps..(k + 1) * steps]);
            }
        }
        // One online forward covers Q(o_t) and, for double Q, argmax Q(o_{t+1}).
        online.forward_train(self.input.view(), &mut self.tape);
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
        let q_target = target.infer(self.input.view(), &mut self.target_ws);
        self.d_q.fill(0.0);
        let mut loss = 0.0f64;
        for b in 0..picks.len() {
            for t in 0..steps {
                let row = |t: usize, i: usize| (b * steps + t) * n + i;
                let (mut q_taken, mut q_next) = (0.0f32, 0.0f32);
                for i in 0..n {
                    q_taken += q[[row(t, i), self.actions[[b, t, i]] as usize]];
                }
                // The 26th transition ends the episode: no bootstrap (JaxMARL's done).
                if t + 1 < steps {
                    for i in 0..n {
                        q_next += q_target[[row(t + 1, i), self.greedy[row(t + 1, i)]]];
                    }
                }
                let td_target = self.rewards[[b, t]] + cfg.gamma * q_next;
                let err = q_taken - td_target;
                loss += (err * err) as f64;
                for i in 0..n {
                    self.d_q[[row(t, i), self.actions[[b, t, i]] as usize]] = 2.0 * err * inv;
                }
            }
        }
        if cfg.cql_alpha > 0.0 {
            loss += self.conservative_penalty(cfg.cql_alpha, picks.len(), counts, inv) as f64;
        }
        self.grads.set_zero();
        online.backward(&mut self.tape, self.d_q.view(), &mut self.grads);
        loss
    }

    /// Adds α·(logsumexp Q − Q(a_data)) per agent row, averaged like the TD error, to
    /// `d_q`; returns its value scaled as the TD loss is (sum, then × batch·26 later).
    fn conservative_penalty(
        &mut self,
        alpha: f32,
        episodes: usize,
        counts: &[usize],
        inv: f32,
    ) -> f32 {
        let n = counts.len();
        let q = self.tape.output();
        let steps = self.actions.dim().1;
        let mut total = 0.0f32;
        for b in 0..episodes {
            for t in 0..steps {
                for i in 0..n {
                    let r = (b * steps + t) * n + i;
                    let a = self.actions[[b, t, i]] as usize;
                    let row = q.row(r);
                    let row = row.slice(s![..counts[i]]);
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

const ARCHITECTURE: &str =
    "parameter-shared MLP, input = observation + one-hot agent id, ReLU, output = Q per action";

/// The header of a `vdn-q` checkpoint (what [`crate::policy::q::QPolicy::load`] checks), for the online
/// and the offline trainer.
pub fn q_header(spec: &EnvSpec, net: &Mlp, trainer: &'static str) -> PolicyHeader {
    PolicyHeader::new(CARD_KIND, ARCHITECTURE, net.sizes(), spec, trainer)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::EPISODE_LEN;
    use crate::nn::gradcheck::assert_params_close;

    /// A replay of `episodes` random episodes (spread's shapes: 3 agents, 18 values).
    fn random_replay(episodes: usize, rng: &mut Rng) -> Replay {
        let (n, d) = (3, 18);
        let mut replay = Replay::new(episodes, n, d, EPISODE_LEN);
        for _ in 0..episodes {
            let obs: Vec<f32> = (0..EPISODE_LEN * n * d)
                .map(|_| rng.uniform_f32(-1.0, 1.0))
                .collect();
            let actions: Vec<u8> = (0..EPISODE_LEN * n).map(|_| rng.below(5) as u8).collect();
            let rewards: Vec<f32> = (0..EPISODE_LEN)
                .map(|_| rng.uniform_f32(-2.0, 0.0))
                .collect();
            replay.push(&obs, &actions, &rewards);
        }
        replay
    }

    /// Ten updates with `shards` shards on a pool of `threads`: the weights and losses.
    fn train(shards: usize, threads: usize, cql_alpha: f32) -> (Mlp, Vec<f32>) {
        let mut rng = Rng::new(5);
        let replay = random_replay(40, &mut rng);
        let cfg = UpdateConfig {
            batch_episodes: 7,
            shards,
            cql_alpha,
            ..UpdateConfig::default()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut learner = Learner::new(&cfg, 3, 18, 5, EPISODE_LEN, &mut Rng::new(9));
            let losses = (0..10)
                .map(|u| {
                    let picks: Vec<usize> = (0..7).map(|j| (u * 7 + j * 3) % 40).collect();
                    learner.update(&replay, &picks, 1e-3)
                })
                .collect();
            (learner.online, losses)
        })
    }

    #[test]
    fn sharded_updates_match_the_whole_batch_and_ignore_the_thread_count() {
        for cql in [0.0, 3.0] {
            let (whole, whole_losses) = train(1, 1, cql);
            let (sharded, losses) = train(3, 2, cql);
            // The same shards on one thread: the same bits.
            let (again, again_losses) = train(3, 1, cql);
            assert_eq!(losses, again_losses);
            assert_eq!(sharded, again);
            // Against the unsharded update only the order of a sum differs.
            for (a, b) in whole_losses.iter().zip(&losses) {
                assert!((a - b).abs() <= 1e-5 * a.abs(), "loss {a} vs {b}");
            }
            assert_params_close(&whole, &sharded, 1e-4);
        }
    }

    #[test]
    fn one_shard_is_what_older_cards_mean_and_is_not_written() {
        let one = serde_json::to_value(UpdateConfig::default()).unwrap();
        assert!(one.get("shards").is_none(), "{one}");
        let old: UpdateConfig = serde_json::from_value(one).unwrap();
        assert_eq!(old.shards, 1);
        let two = UpdateConfig {
            shards: 2,
            ..UpdateConfig::default()
        };
        assert_eq!(serde_json::to_value(&two).unwrap()["shards"], 2);
        let too_many = UpdateConfig {
            shards: 33,
            ..UpdateConfig::default()
        };
        assert!(too_many.validate().unwrap_err().contains("--shards"));
    }
}
