//! The training-step workloads of `shared/docs/perf-anchors.md`, on synthetic data, built
//! from the public nn API: what `benches/nn.rs` times and the determinism tests run. They
//! double as worked examples of a full VDN update, BC step and reward-model step.
//!
//! Data layouts (row-major): VDN observations `[episode, step, agent, 21]` (obs + one-hot
//! agent id), BC sequences batch-first `[sequence, step, 18]` as a dataset stores them
//! (each shard lays its rows out time-major), reward-model inputs `[episode, step, agent]`.

use ndarray::{s, Array2, Array3, Array4};

use super::{
    argmax_rows, bradley_terry, shard_ranges, softmax_cross_entropy, step_smoothness, variance,
    Adam, GruNet, GruNetTape, Mlp, MlpTape, MlpWorkspace, Params, Shards,
};
use crate::rng::Rng;

pub const OBS: usize = 18;
pub const ACTIONS: usize = 5;
pub const AGENTS: usize = 3;
pub const STEPS: usize = 26;
/// Q-net input: observation plus one-hot agent id.
pub const Q_INPUT: usize = OBS + AGENTS;
/// Reward-model input: observation plus one-hot action.
pub const RM_INPUT: usize = OBS + ACTIONS;

fn normal_ish(rng: &mut Rng) -> f32 {
    // Sum of three uniforms: zero mean, unit variance, enough like N(0, 1) for timing.
    rng.uniform_f32(-1.0, 1.0) + rng.uniform_f32(-1.0, 1.0) + rng.uniform_f32(-1.0, 1.0)
}

/// Rollout inference: shared Q MLP 21-64-64-5 on 64 envs × 3 agents, greedy actions.
pub struct QInference {
    pub q: Mlp,
    /// `[envs, agents, 18]`.
    pub obs: Array3<f32>,
    input: Array2<f32>,
    workspace: MlpWorkspace,
    pub actions: Vec<usize>,
}

impl QInference {
    pub fn new(envs: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let q = Mlp::new(&[Q_INPUT, 64, 64, ACTIONS], &mut rng);
        let obs = Array3::from_shape_simple_fn((envs, AGENTS, OBS), || normal_ish(&mut rng));
        QInference {
            q,
            obs,
            input: Array2::zeros((envs * AGENTS, Q_INPUT)),
            workspace: MlpWorkspace::default(),
            actions: vec![0; envs * AGENTS],
        }
    }

    /// Builds the Q input from the observations, runs the no-grad forward and the argmax.
    pub fn act(&mut self) -> &[usize] {
        let agents = self.obs.dim().1;
        let obs = self.obs.as_slice().expect("contiguous");
        let input = self.input.as_slice_mut().expect("contiguous");
        for (row, (dst, src)) in input
            .chunks_exact_mut(Q_INPUT)
            .zip(obs.chunks_exact(OBS))
            .enumerate()
        {
            dst[..OBS].copy_from_slice(src);
            let ids = &mut dst[OBS..];
            ids.fill(0.0);
            ids[row % agents] = 1.0;
        }
        let q = self.q.infer(self.input.view(), &mut self.workspace);
        argmax_rows(q, &mut self.actions);
        &self.actions
    }
}

/// One-step double-Q VDN update on a replay batch of whole episodes.
pub struct VdnUpdate {
    pub online: Mlp,
    pub target: Mlp,
    pub grads: Mlp,
    pub adam: Adam,
    pub lr: f32,
    pub gamma: f32,
    pub max_grad_norm: f32,
    /// `[B, T+1, agents, 21]`: observations including the one after the last action.
    pub obs: Array4<f32>,
    /// `[B, T, agents]`.
    pub actions: Array3<usize>,
    /// Team reward and done flag, `[B, T]`.
    pub rewards: Array2<f32>,
    pub dones: Array2<f32>,
    tape: MlpTape,
    target_ws: MlpWorkspace,
    next_obs: Array2<f32>,
    d_q: Array2<f32>,
    greedy: Vec<usize>,
}

impl VdnUpdate {
    pub fn new(episodes: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let online = Mlp::new(&[Q_INPUT, 64, 64, ACTIONS], &mut rng);
        let target = Mlp::new(&[Q_INPUT, 64, 64, ACTIONS], &mut rng);
        let mut obs = Array4::from_shape_simple_fn((episodes, STEPS + 1, AGENTS, Q_INPUT), || {
            normal_ish(&mut rng)
        });
        for agent in 0..AGENTS {
            let mut ids = obs.slice_mut(s![.., .., agent, OBS..]);
            ids.fill(0.0);
            ids.slice_mut(s![.., .., agent]).fill(1.0);
        }
        let actions = Array3::from_shape_simple_fn((episodes, STEPS, AGENTS), || {
            rng.below(ACTIONS as u32) as usize
        });
        let rewards = Array2::from_shape_simple_fn((episodes, STEPS), || normal_ish(&mut rng));
        let dones =
            Array2::from_shape_simple_fn((episodes, STEPS), || f32::from(rng.unit_f32() < 0.05));
        let grads = online.zeros_like();
        VdnUpdate {
            online,
            target,
            grads,
            adam: Adam::new(1e-8),
            lr: 5e-3,
            gamma: 0.9,
            max_grad_norm: 25.0,
            obs,
            actions,
            rewards,
            dones,
            tape: MlpTape::default(),
            target_ws: MlpWorkspace::default(),
            next_obs: Array2::zeros((episodes * STEPS * AGENTS, Q_INPUT)),
            d_q: Array2::zeros((episodes * (STEPS + 1) * AGENTS, ACTIONS)),
            greedy: vec![0; episodes * (STEPS + 1) * AGENTS],
        }
    }

    /// Forward, TD loss, backward, clip, Adam. Returns the loss before the update.
    pub fn step(&mut self) -> f32 {
        let (episodes, steps_plus_one, agents, width) = self.obs.dim();
        let steps = steps_plus_one - 1;
        let all_rows = self
            .obs
            .view()
            .into_shape_with_order((episodes * steps_plus_one * agents, width))
            .expect("contiguous");
        // One online forward covers obs (steps 0..T) and next-obs (1..T+1).
        self.online.forward_train(all_rows, &mut self.tape);
        let q = self.tape.output();
        argmax_rows(q, &mut self.greedy);
        for episode in 0..episodes {
            let next = self.obs.slice(s![episode, 1.., .., ..]);
            let rows = episode * steps * agents..(episode + 1) * steps * agents;
            self.next_obs
                .slice_mut(s![rows, ..])
                .assign(&next.to_shape((steps * agents, width)).expect("reshape"));
        }
        let q_target = self.target.infer(self.next_obs.view(), &mut self.target_ws);

        self.d_q.fill(0.0);
        let inv = 1.0 / (episodes * steps) as f32;
        let mut loss = 0.0f64;
        for episode in 0..episodes {
            for t in 0..steps {
                let row = |t: usize, agent: usize| (episode * steps_plus_one + t) * agents + agent;
                let mut q_taken = 0.0;
                let mut q_next = 0.0;
                for agent in 0..agents {
                    q_taken += q[[row(t, agent), self.actions[[episode, t, agent]]]];
                    // Double Q: the online net picks the action, the target net values it.
                    let greedy = self.greedy[row(t + 1, agent)];
                    q_next += q_target[[(episode * steps + t) * agents + agent, greedy]];
                }
                let td_target = self.rewards[[episode, t]]
                    + self.gamma * (1.0 - self.dones[[episode, t]]) * q_next;
                let error = q_taken - td_target;
                loss += (error * error) as f64;
                for agent in 0..agents {
                    self.d_q[[row(t, agent), self.actions[[episode, t, agent]]]] =
                        2.0 * error * inv;
                }
            }
        }
        self.grads.set_zero();
        self.online
            .backward(&mut self.tape, self.d_q.view(), &mut self.grads);
        self.grads.clip_global_norm(self.max_grad_norm);
        self.adam.step(&mut self.online, &self.grads, self.lr);
        (loss * inv as f64) as f32
    }
}

/// Per-shard state of the BC step.
pub struct BcShard {
    input: Array3<f32>,
    targets: Vec<usize>,
    tape: GruNetTape,
    d_logits: Array2<f32>,
    pub grads: GruNet,
}

/// Behaviour cloning: Linear 21→64 ReLU → GRU 64 → Linear 64→5, softmax CE, Adam, the
/// batch split into fixed sequence shards run in parallel.
pub struct BcStep {
    pub net: GruNet,
    pub grads: GruNet,
    pub adam: Adam,
    pub lr: f32,
    /// `[B, T, 18]`, `[B]`, `[B, T]`.
    pub obs: Array3<f32>,
    pub agent: Vec<usize>,
    pub actions: Array2<usize>,
    pub shards: Shards<BcShard>,
}

impl BcStep {
    pub fn new(sequences: usize, shards: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let net = GruNet::new(Q_INPUT, 64, 64, &[ACTIONS], &mut rng);
        let obs = Array3::from_shape_simple_fn((sequences, STEPS, OBS), || normal_ish(&mut rng));
        let agent = (0..sequences)
            .map(|_| rng.below(AGENTS as u32) as usize)
            .collect();
        let actions =
            Array2::from_shape_simple_fn((sequences, STEPS), || rng.below(ACTIONS as u32) as usize);
        let grads = net.zeros_like();
        let shards = Shards::new(shards, |_| BcShard {
            input: Array3::zeros((0, 0, 0)),
            targets: Vec::new(),
            tape: GruNetTape::default(),
            d_logits: Array2::zeros((0, 0)),
            grads: net.zeros_like(),
        });
        BcStep {
            net,
            grads,
            adam: Adam::new(1e-8),
            lr: 1e-3,
            obs,
            agent,
            actions,
            shards,
        }
    }

    /// Forward + backward over all shards; leaves the summed gradient in `self.grads`.
    pub fn compute_grads(&mut self) -> f32 {
        let (sequences, steps, _) = self.obs.dim();
        let ranges = shard_ranges(sequences, self.shards.len());
        let total_rows = sequences * steps;
        let (net, obs, agent, actions) = (&self.net, &self.obs, &self.agent, &self.actions);
        let losses = self.shards.run(|i, shard| {
            let range = ranges[i].clone();
            let batch = range.len();
            // Time-major rows for this shard: row t·batch + b.
            if shard.input.dim() != (steps, batch, Q_INPUT) {
                shard.input = Array3::zeros((steps, batch, Q_INPUT));
                shard.d_logits = Array2::zeros((steps * batch, ACTIONS));
            }
            shard.targets.clear();
            let obs = obs.as_slice().expect("contiguous");
            let input = shard.input.as_slice_mut().expect("contiguous");
            for t in 0..steps {
                for (b, sequence) in range.clone().enumerate() {
                    let dst = &mut input[(t * batch + b) * Q_INPUT..(t * batch + b + 1) * Q_INPUT];
                    let src = (sequence * steps + t) * OBS;
                    dst[..OBS].copy_from_slice(&obs[src..src + OBS]);
                    dst[OBS..].fill(0.0);
                    dst[OBS + agent[sequence]] = 1.0;
                }
                shard
                    .targets
                    .extend(range.clone().map(|sequence| actions[[sequence, t]]));
            }
            net.forward_train(shard.input.view(), &mut shard.tape);
            let loss = softmax_cross_entropy(
                shard.tape.output_rows(),
                &shard.targets,
                shard.d_logits.view_mut(),
                total_rows,
            );
            shard.grads.set_zero();
            net.backward_rows(&mut shard.tape, shard.d_logits.view(), &mut shard.grads);
            loss
        });
        self.shards.sum_into(&mut self.grads, |shard| &shard.grads);
        losses.iter().sum()
    }

    /// One Adam step; returns the loss before it.
    pub fn step(&mut self) -> f32 {
        let loss = self.compute_grads();
        self.adam.step(&mut self.net, &self.grads, self.lr);
        loss
    }
}

/// Per-shard state of the reward-model step.
pub struct RmShard {
    input: Array2<f32>,
    tape: MlpTape,
    d_rewards: Array2<f32>,
    pub grads: Mlp,
}

/// Reward model: per-agent MLP 23-128-128-1, per-episode return = Σ steps and agents,
/// Bradley–Terry loss on preference pairs + α/Var(r̂)·smoothness, AdamW, clip 0.5; rows
/// split into fixed episode shards.
pub struct RewardModelStep {
    pub model: Mlp,
    pub grads: Mlp,
    pub adam: Adam,
    pub lr: f32,
    pub alpha: f32,
    pub max_grad_norm: f32,
    /// `[episodes, T, agents, 18]` and `[episodes, T, agents]`.
    pub obs: Array4<f32>,
    pub actions: Array3<usize>,
    pub pairs: Vec<(usize, usize)>,
    /// 1 when the first episode of the pair is preferred.
    pub labels: Vec<f32>,
    pub shards: Shards<RmShard>,
    rewards: Vec<f32>,
    returns: Vec<f32>,
    d_returns: Vec<f32>,
    d_smooth: Vec<f32>,
}

impl RewardModelStep {
    pub fn new(episodes: usize, pairs: usize, shards: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let model = Mlp::new(&[RM_INPUT, 128, 128, 1], &mut rng);
        let obs =
            Array4::from_shape_simple_fn((episodes, STEPS, AGENTS, OBS), || normal_ish(&mut rng));
        let actions = Array3::from_shape_simple_fn((episodes, STEPS, AGENTS), || {
            rng.below(ACTIONS as u32) as usize
        });
        let pair_list = (0..pairs)
            .map(|_| {
                (
                    rng.below(episodes as u32) as usize,
                    rng.below(episodes as u32) as usize,
                )
            })
            .collect();
        let labels = (0..pairs)
            .map(|_| f32::from(rng.unit_f32() < 0.5))
            .collect();
        let grads = model.zeros_like();
        let shards = Shards::new(shards, |_| RmShard {
            input: Array2::zeros((0, 0)),
            tape: MlpTape::default(),
            d_rewards: Array2::zeros((0, 0)),
            grads: model.zeros_like(),
        });
        let rows = episodes * STEPS * AGENTS;
        RewardModelStep {
            model,
            grads,
            adam: Adam::adamw(1e-8, 1e-4),
            lr: 1e-3,
            alpha: 1.0,
            max_grad_norm: 0.5,
            obs,
            actions,
            pairs: pair_list,
            labels,
            shards,
            rewards: vec![0.0; rows],
            returns: vec![0.0; episodes],
            d_returns: vec![0.0; episodes],
            d_smooth: vec![0.0; rows],
        }
    }

    /// Both passes; leaves the summed (unclipped) gradient in `self.grads`.
    pub fn compute_grads(&mut self) -> f32 {
        let (episodes, steps, agents, _) = self.obs.dim();
        let per_episode = steps * agents;
        let ranges = shard_ranges(episodes, self.shards.len());
        let (model, obs, actions) = (&self.model, &self.obs, &self.actions);

        // Pass 1: every step of every episode once through the network.
        self.shards.run(|i, shard| {
            let range = ranges[i].clone();
            let rows = range.len() * per_episode;
            if shard.input.dim() != (rows, RM_INPUT) {
                shard.input = Array2::zeros((rows, RM_INPUT));
                shard.d_rewards = Array2::zeros((rows, 1));
            }
            let first_row = range.start * per_episode;
            let obs =
                &obs.as_slice().expect("contiguous")[first_row * OBS..(first_row + rows) * OBS];
            let actions = &actions.as_slice().expect("contiguous")[first_row..first_row + rows];
            let input = shard.input.as_slice_mut().expect("contiguous");
            for ((dst, src), &action) in input
                .chunks_exact_mut(RM_INPUT)
                .zip(obs.chunks_exact(OBS))
                .zip(actions)
            {
                dst[..OBS].copy_from_slice(src);
                dst[OBS..].fill(0.0);
                dst[OBS + action] = 1.0;
            }
            model.forward_train(shard.input.view(), &mut shard.tape);
        });
        for (i, shard) in self.shards.states().iter().enumerate() {
            let rows = ranges[i].start * per_episode..ranges[i].end * per_episode;
            self.rewards[rows].copy_from_slice(shard.tape.output().as_slice().expect("contiguous"));
        }

        // The loss on returns; its gradient reaches each row through its episode's return.
        for (ret, episode) in self
            .returns
            .iter_mut()
            .zip(self.rewards.chunks_exact(per_episode))
        {
            *ret = episode.iter().sum();
        }
        let preference = bradley_terry(
            &self.returns,
            &self.pairs,
            &self.labels,
            &mut self.d_returns,
        );
        // Var(r̂) is a normaliser, not optimised (detached, as in the reference benches).
        let smooth_scale = self.alpha / (variance(&self.rewards) + 1e-8);
        let smoothness = step_smoothness(&self.rewards, steps, agents, &mut self.d_smooth);
        let loss = preference + smooth_scale * smoothness;

        // Pass 2: backward per shard.
        let (d_returns, d_smooth) = (&self.d_returns, &self.d_smooth);
        self.shards.run(|i, shard| {
            let first_row = ranges[i].start * per_episode;
            for (k, d) in shard.d_rewards.iter_mut().enumerate() {
                let row = first_row + k;
                *d = d_returns[row / per_episode] + smooth_scale * d_smooth[row];
            }
            shard.grads.set_zero();
            model.backward(&mut shard.tape, shard.d_rewards.view(), &mut shard.grads);
        });
        self.shards.sum_into(&mut self.grads, |shard| &shard.grads);
        loss
    }

    /// One clipped AdamW step; returns the loss before it.
    pub fn step(&mut self) -> f32 {
        let loss = self.compute_grads();
        self.grads.clip_global_norm(self.max_grad_norm);
        self.adam.step(&mut self.model, &self.grads, self.lr);
        loss
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    #[test]
    fn sharded_steps_are_identical_with_one_or_two_threads() {
        let run_bc = |threads| {
            pool(threads).install(|| {
                let mut bc = BcStep::new(24, 3, 7);
                let losses: Vec<f32> = (0..3).map(|_| bc.step()).collect();
                (losses, bc.net)
            })
        };
        let (losses_1, net_1) = run_bc(1);
        let (losses_2, net_2) = run_bc(2);
        assert_eq!(losses_1, losses_2);
        assert_eq!(net_1, net_2);

        let run_rm = |threads| {
            pool(threads).install(|| {
                let mut rm = RewardModelStep::new(12, 40, 3, 8);
                let losses: Vec<f32> = (0..3).map(|_| rm.step()).collect();
                (losses, rm.model)
            })
        };
        let (losses_1, model_1) = run_rm(1);
        let (losses_2, model_2) = run_rm(2);
        assert_eq!(losses_1, losses_2);
        assert_eq!(model_1, model_2);
    }

    #[test]
    fn shard_gradients_sum_to_the_full_batch_gradient() {
        let mut one = BcStep::new(10, 1, 9);
        let mut four = BcStep::new(10, 4, 9);
        let (l1, l4) = (one.compute_grads(), four.compute_grads());
        assert!((l1 - l4).abs() < 1e-6 * l1.abs());
        let mut diff = one.grads.clone();
        diff.scale(-1.0);
        diff.add_assign(&four.grads);
        assert!(
            diff.global_norm() < 1e-5 * one.grads.global_norm(),
            "{}",
            diff.global_norm()
        );

        let mut one = RewardModelStep::new(8, 30, 1, 10);
        let mut three = RewardModelStep::new(8, 30, 3, 10);
        let (l1, l3) = (one.compute_grads(), three.compute_grads());
        assert!((l1 - l3).abs() < 1e-6 * l1.abs());
        let mut diff = one.grads.clone();
        diff.scale(-1.0);
        diff.add_assign(&three.grads);
        assert!(
            diff.global_norm() < 1e-5 * one.grads.global_norm(),
            "{}",
            diff.global_norm()
        );
    }

    #[test]
    fn training_steps_reduce_their_losses() {
        let mut vdn = VdnUpdate::new(4, 1);
        let first = vdn.step();
        let last = (0..30).map(|_| vdn.step()).last().unwrap();
        assert!(last < 0.5 * first, "VDN {first} → {last}");
        let mut bc = BcStep::new(16, 2, 2);
        bc.lr = 1e-2;
        let first = bc.step();
        let last = (0..30).map(|_| bc.step()).last().unwrap();
        assert!(last < first - 0.05, "BC {first} → {last}");
        let mut rm = RewardModelStep::new(16, 64, 2, 3);
        let first = rm.step();
        let last = (0..30).map(|_| rm.step()).last().unwrap();
        assert!(last < first, "RM {first} → {last}");
        let mut inference = QInference::new(4, 4);
        let actions = inference.act().to_vec();
        assert_eq!(actions.len(), 12);
        assert!(actions.iter().all(|&a| a < ACTIONS));
    }
}
