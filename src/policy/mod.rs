//! Policies that act in the environments: the [`Policy`] trait, uniform random,
//! scripted heuristics, ε-noise and the "unilateral" composition.
//!
//! A policy sees what a dataset stores: each env's observations as an
//! `[agents, obs_dim]` block (agents with shorter observations zero-padded), and
//! returns one action per agent. Trained checkpoints implement the same trait.

pub mod bc;
pub mod heuristic;
pub mod prey;
pub mod q;
pub mod rollout;

use crate::env::EnvSpec;
use crate::rng::Rng;

/// Acts for a batch of envs at once (batched inference is what makes networks fast).
pub trait Policy: Send {
    /// A short description recorded in the dataset (e.g. `random`, a checkpoint path).
    fn name(&self) -> String;
    /// `obs`: `[B, agents, obs_dim]`; `starts[b]`: env b is at the first step of an
    /// episode (recurrent policies reset their state); `rngs[b]`: env b's own stream,
    /// so sampling never depends on the batch split; `out`: `[B, agents]`.
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]);
}

/// Uniform over the env's actions (`random`). The paper's text describes its trivial
/// policy so; the experiment's trivial source is the weak checkpoint
/// `datasets/policies/ENV/trivial` instead, as in the reference code's data.
pub struct RandomPolicy {
    /// Each agent's action count.
    actions: Vec<u32>,
}

impl RandomPolicy {
    pub fn new(spec: &EnvSpec) -> Self {
        RandomPolicy {
            actions: action_counts(spec),
        }
    }
}

fn action_counts(spec: &EnvSpec) -> Vec<u32> {
    spec.actions.iter().map(|&a| a as u32).collect()
}

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".into()
    }
    fn act(&mut self, _obs: &[f32], _starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        for (rng, row) in rngs
            .iter_mut()
            .zip(out.chunks_exact_mut(self.actions.len()))
        {
            for (a, &count) in row.iter_mut().zip(&self.actions) {
                *a = rng.below(count) as u8;
            }
        }
    }
}

/// With probability ε per agent and step, a uniform random action instead
/// (the reference code's collection noise, ε = 0.05). Agents listed in `exempt`
/// never get noise (the deviating agent of unilateral data acts greedily).
pub struct EpsilonNoise<P> {
    pub inner: P,
    pub epsilon: f64,
    pub exempt: Option<usize>,
    /// Each agent's action count.
    actions: Vec<u32>,
}

impl<P: Policy> EpsilonNoise<P> {
    pub fn new(inner: P, spec: &EnvSpec, epsilon: f64, exempt: Option<usize>) -> Self {
        EpsilonNoise {
            inner,
            epsilon,
            exempt,
            actions: action_counts(spec),
        }
    }
}

impl<P: Policy> Policy for EpsilonNoise<P> {
    fn name(&self) -> String {
        format!("{}+eps{}", self.inner.name(), self.epsilon)
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        self.inner.act(obs, starts, rngs, out);
        if self.epsilon <= 0.0 {
            return;
        }
        // Compare 53-bit uniforms with ε exactly as f64.
        for (rng, row) in rngs
            .iter_mut()
            .zip(out.chunks_exact_mut(self.actions.len()))
        {
            for (i, a) in row.iter_mut().enumerate() {
                let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
                let r = rng.below(self.actions[i]) as u8;
                if u < self.epsilon && self.exempt != Some(i) {
                    *a = r;
                }
            }
        }
    }
}

/// Every agent follows `main` except `agent`, which follows `deviator`: the paper's
/// "unilateral" (mixed) joint policy.
pub struct Unilateral {
    pub main: Box<dyn Policy>,
    pub deviator: Box<dyn Policy>,
    pub agent: usize,
    agents: usize,
    scratch: Vec<u8>,
}

impl Unilateral {
    pub fn new(
        main: Box<dyn Policy>,
        deviator: Box<dyn Policy>,
        agent: usize,
        spec: &EnvSpec,
    ) -> Self {
        Unilateral {
            main,
            deviator,
            agent,
            agents: spec.num_agents(),
            scratch: Vec::new(),
        }
    }
}

impl Policy for Unilateral {
    fn name(&self) -> String {
        format!(
            "{} with agent {} = {}",
            self.main.name(),
            self.agent,
            self.deviator.name()
        )
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        self.main.act(obs, starts, rngs, out);
        self.scratch.resize(out.len(), 0);
        self.deviator.act(obs, starts, rngs, &mut self.scratch);
        for (row, dev) in out
            .chunks_exact_mut(self.agents)
            .zip(self.scratch.chunks_exact(self.agents))
        {
            row[self.agent] = dev[self.agent];
        }
    }
}

/// The built-in policies by name: `random` (any spec) or `heuristic` (the built-in
/// envs; for a foreign spec it is an error).
pub fn builtin(name: &str, env: &EnvSpec) -> Option<Result<Box<dyn Policy>, String>> {
    match name {
        "random" => Some(Ok(Box::new(RandomPolicy::new(env)))),
        "heuristic" => Some(match env.kind {
            Some(kind) => Ok(Box::new(heuristic::Heuristic::new(kind))),
            None => Err(format!(
                "policy 'heuristic' is scripted for mpeds' own envs, not the foreign spec '{}'",
                env.name
            )),
        }),
        _ => None,
    }
}

/// Resolve `--policy`: a built-in name or a checkpoint directory (greedy).
pub fn load(spec: &str, env: &EnvSpec) -> Result<Box<dyn Policy>, String> {
    load_with(spec, env, false)
}

/// Resolve `--policy`, choosing the checkpoint type by its card's `kind` (`vdn-q`,
/// `bc-gru`). `sample`: a BC checkpoint samples from its softmax instead of taking the
/// argmax; asking that of a Q-network checkpoint is an error; built-ins act as always.
pub fn load_with(spec: &str, env: &EnvSpec, sample: bool) -> Result<Box<dyn Policy>, String> {
    if let Some(p) = builtin(spec, env) {
        return p;
    }
    let path = std::path::Path::new(spec);
    if !path.is_dir() {
        return Err(format!(
            "unknown policy '{spec}': expected random, heuristic or a checkpoint directory"
        ));
    }
    let card = read_card(path)?;
    match card["kind"].as_str() {
        Some(q::CARD_KIND) if sample => Err(format!(
            "{spec}: a Q-network checkpoint ({}) acts greedily; --sample needs a {} checkpoint",
            q::CARD_KIND,
            bc::CARD_KIND
        )),
        Some(q::CARD_KIND) => Ok(Box::new(q::QPolicy::load(path, env)?)),
        Some(bc::CARD_KIND) => Ok(Box::new(bc::BcPolicy::load(path, env, sample)?)),
        other => Err(format!(
            "{}: unknown checkpoint kind {} (expected {} or {})",
            path.join(crate::nn::CARD_FILE).display(),
            other.map_or_else(|| card["kind"].to_string(), |k| format!("\"{k}\"")),
            q::CARD_KIND,
            bc::CARD_KIND
        )),
    }
}

/// The env a checkpoint directory was trained for: a built-in's spec, or the foreign
/// spec its card carries.
pub fn checkpoint_spec(dir: &std::path::Path) -> Result<EnvSpec, String> {
    let card_path = dir.join(crate::nn::CARD_FILE);
    let card = read_card(dir)?;
    let name = card["env"]
        .as_str()
        .ok_or_else(|| format!("{}: the card names no env", card_path.display()))?;
    if let Ok(kind) = name.parse::<crate::env::EnvKind>() {
        return Ok(kind.scenario().spec().clone());
    }
    let file: crate::env::SpecFile = serde_json::from_value(card["spec"].clone()).map_err(|e| {
        format!(
            "{}: env '{name}' is not one of mpeds' and the card has no valid spec: {e}",
            card_path.display()
        )
    })?;
    file.spec()
        .map_err(|e| format!("{}: {e}", card_path.display()))
}

/// A checkpoint directory's card (`card.json`) as JSON.
pub fn read_card(dir: &std::path::Path) -> Result<serde_json::Value, String> {
    let card_path = dir.join(crate::nn::CARD_FILE);
    let text =
        std::fs::read_to_string(&card_path).map_err(|e| format!("{}: {e}", card_path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: not valid JSON: {e}", card_path.display()))
}

/// A checkpoint's card and layer sizes, checked to be of `card_kind` (described as
/// `what` in errors) and trained for `kind`.
pub fn read_checkpoint_card(
    dir: &std::path::Path,
    env: &EnvSpec,
    card_kind: &str,
    what: &str,
) -> Result<(serde_json::Value, Vec<usize>), String> {
    let card_path = dir.join(crate::nn::CARD_FILE);
    let card = read_card(dir)?;
    if card["kind"] != card_kind {
        return Err(format!(
            "{}: not a {what} checkpoint (kind {})",
            card_path.display(),
            card["kind"]
        ));
    }
    if card["env"] != env.name.as_str() {
        return Err(format!(
            "{}: trained for env {}, not {}",
            card_path.display(),
            card["env"],
            env.name
        ));
    }
    let sizes: Vec<usize> = serde_json::from_value(card["sizes"].clone())
        .map_err(|e| format!("{}: bad sizes: {e}", card_path.display()))?;
    Ok((card, sizes))
}

/// Network input rows for `[rows, obs_dim]` observations of `agents` agents per env
/// (row r is agent r mod agents): each observation followed by the one-hot agent
/// id, the parameter-sharing layout of the Q, BC and VDN networks.
pub fn with_agent_ids(obs: &[f32], obs_dim: usize, agents: usize, out: &mut [f32]) {
    for (row, (dst, src)) in out
        .chunks_exact_mut(obs_dim + agents)
        .zip(obs.chunks_exact(obs_dim))
        .enumerate()
    {
        dst[..obs_dim].copy_from_slice(src);
        dst[obs_dim..].fill(0.0);
        dst[obs_dim + row % agents] = 1.0;
    }
}

impl Policy for Box<dyn Policy> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        (**self).act(obs, starts, rngs, out)
    }
}

/// A borrowed policy, so wrappers such as [`EpsilonNoise`] can lend one for a rollout.
impl<P: Policy + ?Sized> Policy for &mut P {
    fn name(&self) -> String {
        (**self).name()
    }
    fn act(&mut self, obs: &[f32], starts: &[bool], rngs: &mut [Rng], out: &mut [u8]) {
        (**self).act(obs, starts, rngs, out)
    }
}
