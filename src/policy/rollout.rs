//! Running a policy for whole episodes: the common core of `generate` and `eval`.

use crate::env::{EnvKind, EnvSpec, EPISODE_LEN};
use crate::rng::Rng;

use super::Policy;

/// Salt separating a policy's sampling streams from the env's reset streams.
const POLICY_STREAM: u64 = 0x5EED_0F_A11_0CE5;

/// A block of complete episodes, episode ids `first_episode..first_episode + count`.
/// Observations use the dataset layout `[agents, obs_dim]`, zero-padded per agent.
pub struct Episodes {
    pub first_episode: u64,
    pub count: usize,
    pub agents: usize,
    pub obs_dim: usize,
    /// `[count, 26, agents, obs_dim]`: the observation each action was chosen on.
    pub obs: Vec<f32>,
    /// `[count, 26, agents]`
    pub actions: Vec<u8>,
    /// `[count, 26, agents]`: each agent's ground-truth reward.
    pub rewards: Vec<f32>,
    /// `[count, agents, obs_dim]`: the observation after the 26th transition.
    pub final_obs: Vec<f32>,
}

impl Episodes {
    /// Per-agent returns of episode `k` of the block.
    pub fn agent_returns(&self, k: usize) -> Vec<f32> {
        let n = self.agents;
        let mut r = vec![0.0f32; n];
        for t in 0..EPISODE_LEN {
            let row = &self.rewards[(k * EPISODE_LEN + t) * n..][..n];
            for (acc, x) in r.iter_mut().zip(row) {
                *acc += x;
            }
        }
        r
    }
}

/// Copy concatenated per-agent observations into the padded `[agents, obs_dim]` layout.
pub fn pad_obs(spec: &EnvSpec, src: &[f32], dst: &mut [f32]) {
    let d = spec.max_obs_dim();
    if spec.obs_dims.iter().all(|&x| x == d) {
        dst.copy_from_slice(src);
        return;
    }
    let (ol, n) = (spec.obs_len(), spec.num_agents());
    for (s, o) in src.chunks_exact(ol).zip(dst.chunks_exact_mut(n * d)) {
        let mut off = 0;
        for (i, &di) in spec.obs_dims.iter().enumerate() {
            o[i * d..i * d + di].copy_from_slice(&s[off..off + di]);
            o[i * d + di..(i + 1) * d].fill(0.0);
            off += di;
        }
    }
}

/// The policy's own random stream for episode `episode` of stream `seed`: what a
/// sampling policy draws from in that episode, apart from the env's streams.
pub fn policy_rng(seed: u64, episode: u64) -> Rng {
    Rng::stream(seed ^ POLICY_STREAM, episode)
}

/// Run `policy` for episodes `first_episode..first_episode + count` of stream `seed`,
/// all at once as one batch. Episode e's reset and the policy's sampling depend only
/// on (seed, e), so splitting a run into blocks never changes its episodes.
pub fn rollout(
    kind: EnvKind,
    policy: &mut dyn Policy,
    seed: u64,
    first_episode: u64,
    count: usize,
) -> Episodes {
    let mut env = kind.vec_env_at(count, seed, first_episode);
    let spec = env.spec().clone();
    let (n, d) = (spec.num_agents(), spec.max_obs_dim());
    let mut rngs: Vec<Rng> = (first_episode..first_episode + count as u64)
        .map(|e| policy_rng(seed, e))
        .collect();
    let mut ep = Episodes {
        first_episode,
        count,
        agents: n,
        obs_dim: d,
        obs: vec![0.0; count * EPISODE_LEN * n * d],
        actions: vec![0; count * EPISODE_LEN * n],
        rewards: vec![0.0; count * EPISODE_LEN * n],
        final_obs: vec![0.0; count * n * d],
    };
    let mut obs = vec![0.0f32; count * n * d];
    let mut actions = vec![0u8; count * n];
    for t in 0..EPISODE_LEN {
        pad_obs(&spec, env.obs(), &mut obs);
        let starts = vec![t == 0; count];
        policy.act(&obs, &starts, &mut rngs, &mut actions);
        env.step(&actions)
            .expect("policies return actions in range");
        for b in 0..count {
            let row = b * EPISODE_LEN + t;
            ep.obs[row * n * d..(row + 1) * n * d]
                .copy_from_slice(&obs[b * n * d..(b + 1) * n * d]);
            ep.actions[row * n..(row + 1) * n].copy_from_slice(&actions[b * n..(b + 1) * n]);
            ep.rewards[row * n..(row + 1) * n].copy_from_slice(&env.rewards()[b * n..(b + 1) * n]);
        }
    }
    debug_assert!(env.dones().iter().all(|&d| d));
    pad_obs(&spec, env.terminal_obs(), &mut ep.final_obs);
    ep
}

/// Ground-truth returns of `episodes` episodes of `policy`: `[episodes, agents]`,
/// run in blocks of up to 1024 envs. Evaluation uses its own seed stream, so a
/// policy is never scored on the episodes it was trained on.
pub fn evaluate(kind: EnvKind, policy: &mut dyn Policy, episodes: usize, seed: u64) -> Vec<f32> {
    let mut out = Vec::with_capacity(episodes * kind.scenario().spec().num_agents());
    let mut done = 0;
    while done < episodes {
        let count = 1024.min(episodes - done);
        let block = rollout(kind, policy, seed, done as u64, count);
        for k in 0..count {
            out.extend(block.agent_returns(k));
        }
        done += count;
    }
    out
}
