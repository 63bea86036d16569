//! A policy's ground-truth test return: what `mpeds eval` computes and prints, and
//! what `mpeds report` reads back from `eval --json` files.

use serde::{Deserialize, Serialize};

use crate::env::EnvKind;
use crate::policy::{rollout::evaluate, Policy};

/// The default stream of test episodes (`mpeds eval --seed`, `mpeds.evaluate`): one no
/// dataset is generated with, so a policy is not tested on its training episodes.
pub const TEST_SEED: u64 = 1_000_003;

/// One agent's mean and standard deviation of its own return.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentReturn {
    pub agent: String,
    pub mean: f64,
    pub std: f64,
}

/// The result of `mpeds eval --json`. The fields are in alphabetical order: the files
/// the experiment committed were written in that order, and serde writes the order
/// declared here.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    pub agents: Vec<AgentReturn>,
    pub env: String,
    pub episodes: u64,
    /// The policy's name: `random`, `heuristic`, or a checkpoint's path and how it acts.
    pub policy: String,
    /// The team return's mean and std over the episodes (tag: the adversaries').
    pub return_mean: f64,
    pub return_std: f64,
    /// Whether actions were sampled from the policy's softmax.
    pub sample: bool,
    pub seed: u64,
}

/// Mean and population standard deviation.
pub fn mean_std(xs: impl Iterator<Item = f32>) -> (f64, f64) {
    let v: Vec<f64> = xs.map(|x| x as f64).collect();
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// Run `policy` for `episodes` fresh episodes of stream `seed` and summarise the returns.
pub fn eval_policy(
    kind: EnvKind,
    policy: &mut dyn Policy,
    episodes: u64,
    seed: u64,
    sample: bool,
) -> EvalResult {
    let spec = kind.scenario().spec().clone();
    let n = spec.num_agents();
    let r = evaluate(kind, policy, episodes as usize, seed);
    let (return_mean, return_std) = mean_std(r.chunks_exact(n).map(|row| spec.team_return(row)));
    let agents = spec
        .agents
        .iter()
        .enumerate()
        .map(|(a, name)| {
            let (mean, std) = mean_std(r.iter().skip(a).step_by(n).copied());
            AgentReturn {
                agent: name.to_string(),
                mean,
                std,
            }
        })
        .collect();
    EvalResult {
        agents,
        env: spec.name.to_string(),
        episodes,
        policy: policy.name(),
        return_mean,
        return_std,
        sample,
        seed,
    }
}
