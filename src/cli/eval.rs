//! `mpeds eval`: a policy's ground-truth test return.

use clap::Args as ClapArgs;

use crate::env::EnvKind;
use crate::eval::eval_policy;
use crate::policy;

/// A policy's ground-truth test return (mean ± std over fresh episodes).
///
/// The team return is the sum over agents and the 26 steps divided by the number
/// of agents (tag, tag-raw: the adversaries' return); each agent's own mean return
/// is printed beside it. The test episodes come from their own seed stream, apart
/// from the seeds datasets are generated with, so a policy is not tested on the
/// episodes it learned from.
///
/// Examples:
///   mpeds eval --env spread --policy heuristic --episodes 1000
///   mpeds eval --env spread --policy models/spread-bc --sample --json
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    #[arg(long)]
    env: EnvKind,
    /// The policy: random, heuristic, or a checkpoint directory (vdn train, vdn
    /// finetune, bc train).
    #[arg(long)]
    policy: String,
    /// Test episodes.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    episodes: u64,
    /// Seed of the test episodes (kept apart from generation seeds by default).
    #[arg(long, default_value_t = crate::eval::TEST_SEED)]
    seed: u64,
    /// Sample a BC policy's actions from its softmax, with each episode's own stream,
    /// instead of acting greedily (argmax).
    #[arg(long)]
    sample: bool,
    #[command(flatten)]
    prey: super::PreyArg,
    /// Print one JSON object on stdout's last line: agents (a list of {agent, mean,
    /// std}), env, episodes, policy, return_mean, return_std, sample, seed; `mpeds
    /// report` reads these files.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    args.prey.apply();
    crate::policy::prey::ensure(args.env).map_err(anyhow::Error::msg)?;
    let mut p = policy::load_with(&args.policy, args.env.scenario().spec(), args.sample)
        .map_err(anyhow::Error::msg)?;
    let r = eval_policy(args.env, p.as_mut(), args.episodes, args.seed, args.sample);
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        let agents: Vec<String> = r
            .agents
            .iter()
            .map(|a| format!("{} {:+.2}", a.agent, a.mean))
            .collect();
        println!(
            "{} on {}: return {:+.2} ± {:.2} over {} episodes ({})",
            r.policy,
            r.env,
            r.return_mean,
            r.return_std,
            r.episodes,
            agents.join(", ")
        );
    }
    Ok(())
}
