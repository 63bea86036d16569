//! Batched stepping: B environments advanced together, in parallel over the cores.
//!
//! Auto-reset as in JaxMARL's `step()`: an env whose episode ends is reset at once,
//! its terminal observation kept in [`BatchEnv::terminal_obs`]. Each env owns its
//! RNG streams and its episodes are numbered `k·B + b`, so results never depend on
//! the number of threads or on how the batch is split.

use rayon::prelude::*;

use super::prey::{PreyMemory, PreyNet};
use super::world::State;
use super::{EnvSpec, Scenario};
use crate::rng::Rng;

/// Below this many envs a step runs on the calling thread: splitting would cost
/// more than it saves.
const PARALLEL_MIN_BATCH: usize = 256;
/// Salt that separates the action streams from the reset streams.
const ACTION_STREAM: u64 = 0xA5A5_0000_0000_0001;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StepError {
    #[error("expected {expected} actions ({batch} envs x {agents} agents), got {got}")]
    WrongLength {
        expected: usize,
        batch: usize,
        agents: usize,
        got: usize,
    },
    #[error("action {action} of env {env}, agent {agent} is out of range 0..{num_actions}")]
    OutOfRange {
        env: usize,
        agent: usize,
        action: u8,
        num_actions: usize,
    },
}

/// The object-safe face of [`VecEnv`], so the CLI can pick an env at run time while
/// each `VecEnv<S>` keeps a monomorphised inner loop.
pub trait BatchEnv: Send + Sync {
    fn spec(&self) -> &EnvSpec;
    fn batch(&self) -> usize;
    /// Current observations, `[batch, obs_len]`, row b = env b (after any auto-reset).
    fn obs(&self) -> &[f32];
    /// Rewards of the last step, `[batch, num_agents]`.
    fn rewards(&self) -> &[f32];
    /// Whether the last step ended each env's episode.
    fn dones(&self) -> &[bool];
    /// Observations of the terminal state, valid in the rows where `dones` is true.
    fn terminal_obs(&self) -> &[f32];
    /// The episode index each env is in now.
    fn episodes(&self) -> &[u64];
    fn states(&self) -> &[State];
    /// Advance every env by one transition; `actions` is `[batch, num_agents]`.
    fn step(&mut self, actions: &[u8]) -> Result<(), StepError>;
    /// Uniform random actions from each env's own stream, `[batch, num_agents]`.
    fn random_actions(&mut self, out: &mut [u8]);
}

pub struct VecEnv<S: Scenario> {
    scenario: S,
    seed: u64,
    states: Vec<State>,
    episodes: Vec<u64>,
    obs: Vec<f32>,
    terminal_obs: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<bool>,
    action_rngs: Vec<Rng>,
    /// Each env's learned prey between steps (empty when the scenario has none).
    prey: Vec<PreyMemory>,
}

impl<S: Scenario> VecEnv<S> {
    /// `batch` envs, env b starting episode b of the stream `seed`.
    pub fn new(scenario: S, batch: usize, seed: u64) -> Self {
        Self::starting_at(scenario, batch, seed, 0)
    }

    /// `batch` envs, env b starting episode `first_episode + b`.
    pub fn starting_at(scenario: S, batch: usize, seed: u64, first_episode: u64) -> Self {
        let spec = scenario.spec();
        let (ol, na) = (spec.obs_len(), spec.num_agents());
        let mut env = VecEnv {
            seed,
            states: Vec::with_capacity(batch),
            episodes: (first_episode..first_episode + batch as u64).collect(),
            obs: vec![0.0; batch * ol],
            terminal_obs: vec![0.0; batch * ol],
            rewards: vec![0.0; batch * na],
            dones: vec![false; batch],
            action_rngs: (0..batch as u64)
                .map(|b| Rng::stream(seed ^ ACTION_STREAM, b))
                .collect(),
            prey: Vec::new(),
            scenario,
        };
        if let Some(net) = env.scenario.learned_prey() {
            assert!(
                net.is_some(),
                "{}: the prey's weights are not loaded (mpeds prey import; the CLI checks this first)",
                env.scenario.spec().name
            );
            env.prey = (0..batch as u64)
                .map(|b| PreyMemory::start(seed, first_episode + b))
                .collect();
        }
        for b in 0..batch {
            let s = env
                .scenario
                .reset(&mut Rng::stream(seed, first_episode + b as u64));
            env.scenario.observe(&s, &mut env.obs[b * ol..(b + 1) * ol]);
            env.states.push(s);
        }
        env
    }

    pub fn scenario(&self) -> &S {
        &self.scenario
    }
}

impl<S: Scenario> BatchEnv for VecEnv<S> {
    fn spec(&self) -> &EnvSpec {
        self.scenario.spec()
    }
    fn batch(&self) -> usize {
        self.states.len()
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
    fn rewards(&self) -> &[f32] {
        &self.rewards
    }
    fn dones(&self) -> &[bool] {
        &self.dones
    }
    fn terminal_obs(&self) -> &[f32] {
        &self.terminal_obs
    }
    fn episodes(&self) -> &[u64] {
        &self.episodes
    }
    fn states(&self) -> &[State] {
        &self.states
    }

    fn step(&mut self, actions: &[u8]) -> Result<(), StepError> {
        let spec = self.scenario.spec();
        let (batch, na, ol, n_act) = (
            self.states.len(),
            spec.num_agents(),
            spec.obs_len(),
            spec.num_actions(),
        );
        if actions.len() != batch * na {
            return Err(StepError::WrongLength {
                expected: batch * na,
                batch,
                agents: na,
                got: actions.len(),
            });
        }
        if let Some(i) = actions.iter().position(|&a| a as usize >= n_act) {
            return Err(StepError::OutOfRange {
                env: i / na,
                agent: i % na,
                action: actions[i],
                num_actions: n_act,
            });
        }
        // Agents with fewer actions than the widest (speaker-listener's speaker).
        if spec.heterogeneous_actions() {
            let counts = &spec.actions;
            if let Some(i) = (0..actions.len()).find(|&i| actions[i] as usize >= counts[i % na]) {
                return Err(StepError::OutOfRange {
                    env: i / na,
                    agent: i % na,
                    action: actions[i],
                    num_actions: counts[i % na],
                });
            }
        }
        let scenario = &self.scenario;
        let prey_net: Option<&PreyNet> = scenario.learned_prey().flatten();
        let (seed, stride) = (self.seed, batch as u64);
        let step_chunk = |states: &mut [State],
                          episodes: &mut [u64],
                          obs: &mut [f32],
                          terminal: &mut [f32],
                          rewards: &mut [f32],
                          dones: &mut [bool],
                          actions: &[u8],
                          prey: &mut [PreyMemory]| {
            let mut with_prey = [0u8; 8];
            for b in 0..states.len() {
                let s = &mut states[b];
                let o = &mut obs[b * ol..(b + 1) * ol];
                let mut acts = &actions[b * na..(b + 1) * na];
                // The learned prey decides on the observation of the state before the
                // step (the one the last step returned), then moves with the others.
                if let Some(net) = prey_net {
                    with_prey[..na].copy_from_slice(acts);
                    with_prey[na] = net.act(&mut prey[b], &scenario.prey_input(s));
                    acts = &with_prey[..na + 1];
                }
                scenario.step(s, acts, &mut rewards[b * na..(b + 1) * na]);
                dones[b] = s.done;
                if s.done {
                    scenario.observe(s, &mut terminal[b * ol..(b + 1) * ol]);
                    episodes[b] += stride;
                    *s = scenario.reset(&mut Rng::stream(seed, episodes[b]));
                    if prey_net.is_some() {
                        prey[b] = PreyMemory::start(seed, episodes[b]);
                    }
                }
                scenario.observe(s, o);
            }
        };
        if batch < PARALLEL_MIN_BATCH {
            step_chunk(
                &mut self.states,
                &mut self.episodes,
                &mut self.obs,
                &mut self.terminal_obs,
                &mut self.rewards,
                &mut self.dones,
                actions,
                &mut self.prey,
            );
        } else {
            let chunk = batch.div_ceil(4 * rayon::current_num_threads()).max(64);
            // Without a learned prey there is no memory to split: empty slices.
            let chunks = batch.div_ceil(chunk);
            let prey: Vec<&mut [PreyMemory]> = if self.prey.is_empty() {
                (0..chunks).map(|_| Default::default()).collect()
            } else {
                self.prey.chunks_mut(chunk).collect()
            };
            self.states
                .par_chunks_mut(chunk)
                .zip(self.episodes.par_chunks_mut(chunk))
                .zip(self.obs.par_chunks_mut(chunk * ol))
                .zip(self.terminal_obs.par_chunks_mut(chunk * ol))
                .zip(self.rewards.par_chunks_mut(chunk * na))
                .zip(self.dones.par_chunks_mut(chunk))
                .zip(actions.par_chunks(chunk * na))
                .zip(prey.into_par_iter())
                .for_each(|(((((((s, e), o), t), r), d), a), p)| {
                    step_chunk(s, e, o, t, r, d, a, p)
                });
        }
        Ok(())
    }

    fn random_actions(&mut self, out: &mut [u8]) {
        let spec = self.scenario.spec();
        let (na, n) = (spec.num_agents(), spec.num_actions() as u32);
        let counts: Option<&[usize]> = spec.heterogeneous_actions().then_some(&spec.actions);
        let fill = |rngs: &mut [Rng], out: &mut [u8]| {
            for (rng, row) in rngs.iter_mut().zip(out.chunks_exact_mut(na)) {
                match counts {
                    // Each agent below its own count (the same stream use).
                    Some(counts) => {
                        for (a, &c) in row.iter_mut().zip(counts) {
                            *a = rng.below(c as u32) as u8;
                        }
                    }
                    None => {
                        for a in row {
                            *a = rng.below(n) as u8;
                        }
                    }
                }
            }
        };
        let batch = self.action_rngs.len();
        if batch < PARALLEL_MIN_BATCH {
            fill(&mut self.action_rngs, out);
        } else {
            let chunk = batch.div_ceil(4 * rayon::current_num_threads()).max(64);
            self.action_rngs
                .par_chunks_mut(chunk)
                .zip(out.par_chunks_mut(chunk * na))
                .for_each(|(r, o)| fill(r, o));
        }
    }
}

/// Per-agent returns, `[episodes, num_agents]`, of `episodes` episodes under uniform
/// random actions, run `batch` at a time; episode i is always the same episode of
/// stream `seed`, whatever the batch.
pub fn random_policy_returns(
    kind: super::EnvKind,
    episodes: usize,
    seed: u64,
    batch: usize,
) -> Vec<f32> {
    let batch = batch.clamp(1, episodes.max(1));
    let mut env = kind.vec_env(batch, seed);
    let na = env.spec().num_agents();
    let mut actions = vec![0u8; batch * na];
    let mut acc = vec![0.0f32; batch * na];
    let mut returns = vec![0.0f32; episodes * na];
    let rounds = episodes.div_ceil(batch);
    for _ in 0..rounds * super::EPISODE_LEN {
        let episode_ids: Vec<u64> = env.episodes().to_vec();
        env.random_actions(&mut actions);
        env.step(&actions).expect("random actions are in range");
        for (a, r) in acc.iter_mut().zip(env.rewards()) {
            *a += r;
        }
        for b in 0..batch {
            if env.dones()[b] {
                let id = episode_ids[b] as usize;
                if id < episodes {
                    returns[id * na..(id + 1) * na].copy_from_slice(&acc[b * na..(b + 1) * na]);
                }
                acc[b * na..(b + 1) * na].fill(0.0);
            }
        }
    }
    returns
}

/// Step `env` with random actions for `steps` batched steps; returns env-steps taken.
pub fn run_random(env: &mut dyn BatchEnv, steps: usize, actions: &mut Vec<u8>) -> u64 {
    actions.resize(env.batch() * env.spec().num_agents(), 0);
    for _ in 0..steps {
        env.random_actions(actions);
        env.step(actions).expect("random actions are in range");
    }
    (steps * env.batch()) as u64
}
