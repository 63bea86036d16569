//! `mpeds eval`: a policy's ground-truth test return.

use clap::Args as ClapArgs;

use mpeds::env::EnvKind;
use mpeds::policy::{self, rollout::evaluate};

/// A policy's ground-truth test return (mean ± std over fresh episodes).
///
/// The team return is the sum over agents and the 26 steps divided by the number
/// of agents (tag, tag-raw: the adversaries' return); each agent's own mean return
/// is printed beside it.
///
/// Example: mpeds eval --env spread heuristic --episodes 1000
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Environment: spread, reference, tag, tag-raw.
    #[arg(long)]
    env: EnvKind,
    /// The policy: random, heuristic, or a checkpoint directory.
    policy: String,
    /// Test episodes.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    episodes: u64,
    /// Seed of the test episodes (kept apart from generation seeds by default).
    #[arg(long, default_value_t = 1_000_003)]
    seed: u64,
    /// Act greedily (argmax; the default).
    #[arg(long, conflicts_with = "sample")]
    greedy: bool,
    /// Sample actions from a BC policy's softmax, with each episode's own stream.
    #[arg(long)]
    sample: bool,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

pub fn mean_std(xs: impl Iterator<Item = f32>) -> (f64, f64) {
    let v: Vec<f64> = xs.map(|x| x as f64).collect();
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

pub fn run(args: Args) -> anyhow::Result<()> {
    mpeds::policy::prey::ensure(args.env).map_err(anyhow::Error::msg)?;
    let spec = args.env.scenario().spec().clone();
    let mut p = policy::load_with(&args.policy, args.env, args.sample && !args.greedy)
        .map_err(anyhow::Error::msg)?;
    let n = spec.num_agents();
    let r = evaluate(args.env, p.as_mut(), args.episodes as usize, args.seed);
    let (mean, std) = mean_std(r.chunks_exact(n).map(|row| spec.team_return(row)));
    let per_agent: Vec<(f64, f64)> = (0..n)
        .map(|a| mean_std(r.iter().skip(a).step_by(n).copied()))
        .collect();
    if args.json {
        let v = serde_json::json!({
            "env": spec.name, "policy": p.name(), "sample": args.sample, "episodes": args.episodes, "seed": args.seed,
            "return_mean": mean, "return_std": std,
            "agents": spec.agents.iter().zip(&per_agent).map(|(a, (m, s))| serde_json::json!({"agent": a, "mean": m, "std": s})).collect::<Vec<_>>(),
        });
        println!("{v}");
    } else {
        let agents: Vec<String> = spec
            .agents
            .iter()
            .zip(&per_agent)
            .map(|(a, (m, _))| format!("{a} {m:+.2}"))
            .collect();
        println!(
            "{} on {}: return {mean:+.2} ± {std:.2} over {} episodes ({})",
            p.name(),
            spec.name,
            args.episodes,
            agents.join(", ")
        );
    }
    Ok(())
}
