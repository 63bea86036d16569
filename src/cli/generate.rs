//! `mpeds generate`: roll a policy out into a new dataset.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args as ClapArgs;

use crate::data::generate::{generate, GenerateConfig};
use crate::env::EnvKind;
use crate::policy::{self, EpsilonNoise, Policy, Unilateral};

/// Roll a policy out for N episodes into a new dataset.
///
/// The new dataset directory holds episodes.parquet, steps.parquet and
/// manifest.json. Episode e's initial state and the policy's sampling depend only on
/// (--seed, e), so the same command gives byte-identical files on any machine and
/// thread count.
///
/// Policies: `random` (uniform random actions), `heuristic` (a scripted baseline
/// per env), or a checkpoint directory (`vdn train`, `vdn finetune`, `bc train`),
/// such as the shipped datasets/policies/ENV/{expert,rookie1,rookie2,rookie3,trivial}.
/// The experiment's trivial source is the shipped `trivial` checkpoint (a weak
/// policy, as in the reference code), not `random`.
///
/// Examples:
///   mpeds generate --env spread --policy datasets/policies/spread/trivial --epsilon 0.05 \
///       --source trivial --episodes 960 --seed 4 -o ds/spread/trivial
///   mpeds generate --env spread --policy heuristic --epsilon 0.05 --deviate 0=random \
///       --source unilateral --episodes 9600 --seed 2 -o ds/spread/unilateral
///   mpeds generate --env spread --policy random --episodes 38400 --shard 1/4 -o shards/1
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    #[arg(long)]
    env: EnvKind,
    /// The policy every agent follows.
    #[arg(long, default_value = "random")]
    policy: String,
    /// Number of episodes (26 steps each).
    #[arg(long)]
    episodes: u64,
    /// Seed of the reset and sampling streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Probability of a uniform random action per agent and step (the deviating agent is exempt).
    #[arg(long, default_value_t = 0.0)]
    epsilon: f64,
    /// A BC checkpoint as --policy samples from its softmax instead of acting greedily.
    #[arg(long)]
    sample: bool,
    /// AGENT=POLICY: that agent follows POLICY instead (unilateral data), greedily.
    #[arg(long, value_name = "AGENT=POLICY")]
    deviate: Option<String>,
    /// The `source` label of the episodes (default: the policy's name, or `unilateral` with --deviate).
    #[arg(long)]
    source: Option<String>,
    /// Output dataset directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, env, episodes, steps,
    /// mean_return, steps_bytes, seconds.
    #[arg(long)]
    json: bool,
    /// I/N: make only the I-th (0-based) of N contiguous parts of the --episodes
    /// episodes, with their global ids, so N workers with the same command make one
    /// dataset; `mpeds concat` joins the parts (byte-identical to one run).
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<(u64, u64)>,
    #[command(flatten)]
    prey: super::PreyArg,
}

fn parse_shard(s: &str) -> Result<(u64, u64), String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("'{s}' is not I/N (e.g. 0/4)"))?;
    let (i, n): (u64, u64) = (
        i.trim()
            .parse()
            .map_err(|_| format!("'{s}': I is not a number"))?,
        n.trim()
            .parse()
            .map_err(|_| format!("'{s}': N is not a number"))?,
    );
    if n == 0 || i >= n {
        return Err(format!("'{s}': need 0 ≤ I < N"));
    }
    Ok((i, n))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    args.prey.apply();
    if !(0.0..=1.0).contains(&args.epsilon) {
        bail!("--epsilon must be in [0, 1], got {}", args.epsilon);
    }
    let kind = args.env;
    crate::policy::prey::ensure(kind).map_err(anyhow::Error::msg)?;
    let spec = kind.scenario().spec().clone();
    let main = policy::load_with(&args.policy, &spec, args.sample).map_err(anyhow::Error::msg)?;
    let deviator = match &args.deviate {
        None => None,
        Some(d) => {
            let (agent, p) = d
                .split_once('=')
                .context(format!("--deviate '{d}' is not AGENT=POLICY"))?;
            let agent: usize = agent
                .trim()
                .parse()
                .context(format!("--deviate '{d}': agent is not a number"))?;
            if agent >= spec.num_agents() {
                bail!(
                    "--deviate '{d}': {} has agents 0..{}",
                    spec.name,
                    spec.num_agents() - 1
                );
            }
            Some((agent, policy::load(p, &spec).map_err(anyhow::Error::msg)?))
        }
    };
    let exempt = deviator.as_ref().map(|(a, _)| *a);
    let main: Box<dyn Policy> = Box::new(EpsilonNoise::new(main, &spec, args.epsilon, exempt));
    let dev_info = deviator.as_ref().map(|(a, p)| (*a as u8, p.name()));
    let mut policy: Box<dyn Policy> = match deviator {
        Some((agent, p)) => Box::new(Unilateral::new(main, p, agent, &spec)),
        None => main,
    };
    let source = args.source.clone().unwrap_or_else(|| {
        if dev_info.is_some() {
            "unilateral".into()
        } else {
            args.policy.clone()
        }
    });
    let cfg = GenerateConfig {
        env: kind,
        episodes: args.episodes,
        seed: args.seed,
        source,
        deviator: dev_info,
        args: super::command_line(),
        force: args.force,
        shard: args.shard,
    };
    let bar = super::progress_bar(cfg.episode_range().count() as u64, "episodes");
    let summary = generate(&args.output, &cfg, policy.as_mut(), &mut |done| {
        super::checkpoint();
        if let Some(b) = &bar {
            b.set_position(done)
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "generated {} episodes ({} steps) of {} into {} in {:.2} s: mean return {:.2}, steps.parquet {:.1} MB",
            summary.episodes,
            summary.steps,
            summary.env,
            summary.path,
            summary.seconds,
            summary.mean_return,
            summary.steps_bytes as f64 / 1e6
        );
    }
    Ok(())
}
