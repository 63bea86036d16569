//! A behaviour-cloned recurrent policy (`mpeds bc train`): a parameter-shared GRU actor
//! over each agent's observation plus a one-hot agent id, greedy (argmax) or sampling
//! from the softmax of its logits.

use std::path::Path;

use ndarray::Array2;

use super::Policy;
use crate::env::EnvSpec;
use crate::nn::{self, argmax_rows_within, GruNet, GruNetState};
use crate::rng::Rng;

/// The `kind` a BC checkpoint's card carries.
pub const CARD_KIND: &str = "bc-gru";

pub struct BcPolicy {
    pub net: GruNet,
    /// Sample from the softmax (with each env's own rng) instead of the argmax.
    pub sample: bool,
    agents: usize,
    obs_dim: usize,
    /// Each agent's action count (all the net's outputs unless the spec says fewer):
    /// the argmax and the softmax never reach past it.
    actions: Vec<usize>,
    name: String,
    /// One GRU row per (env, agent), rebuilt when the batch size changes.
    state: GruNetState,
    input: Array2<f32>,
    row_starts: Vec<bool>,
    greedy: Vec<usize>,
}

impl BcPolicy {
    pub fn new(
        net: GruNet,
        agents: usize,
        obs_dim: usize,
        sample: bool,
        name: impl Into<String>,
    ) -> Self {
        assert_eq!(
            net.inputs(),
            obs_dim + agents,
            "BC net input = obs + one-hot agent id"
        );
        BcPolicy {
            state: net.state(0),
            actions: vec![net.outputs(); agents],
            net,
            sample,
            agents,
            obs_dim,
            name: name.into(),
            input: Array2::zeros((0, obs_dim + agents)),
            row_starts: Vec::new(),
            greedy: Vec::new(),
        }
    }

    /// Loads a checkpoint directory written by `mpeds bc train`, checking its kind,
    /// env and sizes.
    pub fn load(dir: &Path, spec: &EnvSpec, sample: bool) -> Result<BcPolicy, String> {
        let card_path = dir.join(nn::CARD_FILE);
        let (_, sizes) = super::read_checkpoint_card(dir, spec, CARD_KIND, "BC")?;
        let (agents, obs_dim) = (spec.num_agents(), spec.max_obs_dim());
        let &[inputs, embed, hidden, ref head @ .., outputs] = sizes.as_slice() else {
            return Err(format!(
                "{}: expected at least 4 sizes (in, embed, hidden, [head...,] actions), got {sizes:?}",
                card_path.display()
            ));
        };
        if inputs != obs_dim + agents || outputs != spec.num_actions() {
            return Err(format!(
                "{}: network sizes {sizes:?} do not fit {}",
                card_path.display(),
                spec.name
            ));
        }
        let head: Vec<usize> = head.iter().copied().chain([outputs]).collect();
        let mut net = GruNet::new(inputs, embed, hidden, &head, &mut Rng::new(0));
        nn::load(dir, &mut net).map_err(|e| e.to_string())?;
        let mode = if sample { "sampled" } else { "greedy" };
        let mut policy = BcPolicy::new(
            net,
            agents,
            obs_dim,
            sample,
            format!("{} ({mode})", dir.display()),
        );
        policy.actions = spec.actions.clone();
        Ok(policy)
    }

    /// Agent i's action count.
    pub fn actions_of(&self, agent: usize) -> usize {
        self.actions[agent]
    }
}

impl BcPolicy {
    /// One rollout step's logits `[B·agents, actions]` for `obs` `[B, agents, obs_dim]`,
    /// advancing the recurrent state (reset where `starts[b]`).
    pub fn step_logits(&mut self, obs: &[f32], starts: &[bool]) -> ndarray::ArrayView2<'_, f32> {
        let (n, d) = (self.agents, self.obs_dim);
        let rows = starts.len() * n;
        if self.state.gru.hidden.nrows() != rows {
            self.state = self.net.state(rows);
            self.input = Array2::zeros((rows, d + n));
        }
        self.row_starts.clear();
        self.row_starts
            .extend(starts.iter().flat_map(|&s| std::iter::repeat_n(s, n)));
        self.state.reset(&self.row_starts);
        let input = self.input.as_slice_mut().expect("contiguous");
        super::with_agent_ids(obs, d, n, input);
        self.net.step(self.input.view(), &mut self.state)
    }
}

/// Most actions a support mask ([`support_bits`]) can hold: one bit each of a u64.
pub const MAX_SUPPORT_ACTIONS: usize = u64::BITS as usize;

/// Can a policy with `actions` logits have a support mask? (Every MPE env can: reference
/// has the most, 50.) The check [`BcPolicy::log_probs_and_support`] and
/// [`super::q::Support::new`] make before any [`support_bits`].
pub fn check_support_actions(actions: usize) -> Result<(), String> {
    if actions > MAX_SUPPORT_ACTIONS {
        return Err(format!(
            "a BC support mask holds at most {MAX_SUPPORT_ACTIONS} actions; this policy has {actions}"
        ));
    }
    Ok(())
}

/// The actions BC deems plausible (discrete BCQ's support, Fujimoto et al. 2019): bit a
/// is set when π(a|o) ≥ τ · max π, i.e. logit_a − max logit ≥ ln τ. `ln_tau` = −∞
/// allows every action. At most [`MAX_SUPPORT_ACTIONS`] logits (checked by the callers,
/// once per policy, with [`check_support_actions`]).
pub fn support_bits(logits: ndarray::ArrayView1<f32>, ln_tau: f32) -> u64 {
    debug_assert!(logits.len() <= MAX_SUPPORT_ACTIONS);
    let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    logits
        .iter()
        .enumerate()
        .filter(|&(_, &v)| v - max >= ln_tau)
        .fold(0u64, |bits, (a, _)| bits | 1 << a)
}

/// Index drawn from softmax(`logits`) with one uniform `u` in [0, 1).
fn sample_softmax(logits: &[f32], u: f32) -> usize {
    let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    let total: f32 = logits.iter().map(|&v| (v - max).exp()).sum();
    let mut threshold = u * total;
    let mut last = 0;
    for (j, &v) in logits.iter().enumerate() {
        let p = (v - max).exp();
        if p > 0.0 {
            last = j;
        }
        if threshold < p {
            return j;
        }
        threshold -= p;
    }
    last
}

impl Policy for BcPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        let (n, rows, sample) = (self.agents, out.len(), self.sample);
        let mut greedy = std::mem::take(&mut self.greedy);
        let counts = std::mem::take(&mut self.actions);
        let logits = self.step_logits(obs, starts);
        if sample {
            for (b, rng) in rngs.iter_mut().enumerate().take(rows / n) {
                for i in 0..n {
                    let row = logits.row(b * n + i);
                    let row = &row.as_slice().expect("contiguous rows")[..counts[i]];
                    out[b * n + i] = sample_softmax(row, rng.unit_f32()) as u8;
                }
            }
        } else {
            greedy.resize(rows, 0);
            argmax_rows_within(logits, &counts, &mut greedy);
            for (o, &g) in out.iter_mut().zip(&greedy) {
                *o = g as u8;
            }
        }
        self.actions = counts;
        self.greedy = greedy;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn support_masks_refuse_more_actions_than_bits() {
        for kind in crate::env::EnvKind::ALL {
            let actions = kind.scenario().spec().num_actions();
            assert!(check_support_actions(actions).is_ok(), "{}", kind.name());
        }
        let (agents, obs_dim) = (2, 3);
        let horizon = crate::env::EPISODE_LEN;
        let obs = vec![0.5f32; horizon * agents * obs_dim];
        let recorded = vec![63u8; horizon * agents];
        let policy = |actions: usize| {
            let net = GruNet::new(obs_dim + agents, 4, 4, &[actions], &mut Rng::new(0));
            BcPolicy::new(net, agents, obs_dim, false, "test")
        };
        // 64 actions fill the mask (threshold 0 allows every action) ...
        let (log_probs, masks) = policy(64)
            .log_probs_and_support(&obs, &recorded, horizon, 0.0)
            .unwrap();
        assert_eq!(log_probs.len(), recorded.len());
        assert!(masks.iter().all(|&m| m == u64::MAX));
        assert!(crate::policy::q::Support::new(policy(64), 0.5).is_ok());
        // ... 65 do not fit: a one-line error, not a shift overflow.
        let err = policy(65)
            .log_probs_and_support(&obs, &recorded, horizon, 0.0)
            .unwrap_err();
        assert_eq!(
            err,
            "a BC support mask holds at most 64 actions; this policy has 65"
        );
        let err = crate::policy::q::Support::new(policy(65), 0.5)
            .err()
            .unwrap();
        assert!(err.contains("at most 64 actions"), "{err}");
    }

    #[test]
    fn softmax_sampling_follows_the_probabilities() {
        let logits = [0.0f32, (3.0f32).ln(), f32::NEG_INFINITY];
        // p = [0.25, 0.75, 0]
        assert_eq!(sample_softmax(&logits, 0.0), 0);
        assert_eq!(sample_softmax(&logits, 0.24), 0);
        assert_eq!(sample_softmax(&logits, 0.26), 1);
        assert_eq!(sample_softmax(&logits, 0.999_999), 1);
    }
}

impl BcPolicy {
    /// For each recorded step and agent (`obs` `[E, 26, agents, obs_dim]`, `actions`
    /// `[E, 26, agents]`), in one pass of the network with each agent's hidden state
    /// zero at t = 0 as in a rollout: log π(a | o) of the recorded action, and the
    /// [`support_bits`] at `threshold` (0: every action). Refuses a policy with more
    /// actions than a mask holds ([`MAX_SUPPORT_ACTIONS`]).
    pub fn log_probs_and_support(
        &self,
        obs: &[f32],
        actions: &[u8],
        horizon: usize,
        threshold: f32,
    ) -> Result<(Vec<f32>, Vec<u64>), String> {
        check_support_actions(self.net.outputs())?;
        let ln_tau = threshold.ln();
        let n = self.agents;
        let scored = self.over_episodes(obs, actions.len(), horizon, |row, logits| {
            let logits = logits.slice(ndarray::s![..self.actions[row % n]]);
            let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            let log_z = max + logits.iter().map(|&v| (v - max).exp()).sum::<f32>().ln();
            (
                logits[actions[row] as usize] - log_z,
                support_bits(logits, ln_tau),
            )
        });
        Ok(scored.into_iter().unzip())
    }

    /// `f(row, logits)` for every (episode, t, agent) row of `obs` `[E, horizon, agents,
    /// obs_dim]` (`rows` = E·horizon·agents), in that order. Chunks of episodes run in
    /// parallel; each value depends only on its own episode, so the result is
    /// thread-count independent.
    fn over_episodes<T: Copy + Default + Send>(
        &self,
        obs: &[f32],
        rows: usize,
        horizon: usize,
        f: impl Fn(usize, ndarray::ArrayView1<f32>) -> T + Sync,
    ) -> Vec<T> {
        use rayon::prelude::*;
        let (n, d) = (self.agents, self.obs_dim);
        let episodes = rows / (horizon * n);
        assert_eq!(obs.len(), episodes * horizon * n * d, "obs/rows shapes");
        const CHUNK: usize = 128;
        let mut out = vec![T::default(); rows];
        out.par_chunks_mut(CHUNK * horizon * n)
            .enumerate()
            .for_each(|(c, out)| {
                let first = c * CHUNK;
                let count = out.len() / (horizon * n);
                let rows = count * n;
                let mut state = self.net.state(rows);
                let mut input = Array2::<f32>::zeros((rows, d + n));
                let mut step_obs = vec![0.0f32; rows * d];
                for t in 0..horizon {
                    for e in 0..count {
                        let src = ((first + e) * horizon + t) * n * d;
                        step_obs[e * n * d..(e + 1) * n * d]
                            .copy_from_slice(&obs[src..src + n * d]);
                    }
                    super::with_agent_ids(
                        &step_obs,
                        d,
                        n,
                        input.as_slice_mut().expect("contiguous"),
                    );
                    let logits = self.net.step(input.view(), &mut state);
                    for e in 0..count {
                        for i in 0..n {
                            let local = (e * horizon + t) * n + i;
                            let row = ((first + e) * horizon + t) * n + i;
                            out[local] = f(row, logits.row(e * n + i));
                        }
                    }
                }
            });
        out
    }
}
