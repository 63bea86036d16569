//! `mpeds demo`: every env under random actions, returns beside JaxMARL's, and speed.
//!
//! The first thing a new user runs: it shows the port behaves like JaxMARL (the
//! random-policy returns of docs/mpe.md §7.2) and how fast it steps.

use std::time::Instant;

use clap::Args as ClapArgs;

use mpeds::env::vec::{random_policy_returns, run_random};
use mpeds::env::EnvKind;

/// Run every env with random actions: returns beside JaxMARL's, and env-steps/s.
///
/// Each environment runs --episodes episodes of uniform random actions from the
/// port's own resets. The table gives the team return, the first agent's return and
/// JaxMARL 0.2.0's random-policy return of that agent (docs/mpe.md §7.2; tag has
/// none, its prey is scripted), then the env-steps/s of a batch of 1024 envs.
///
/// Example: mpeds demo --episodes 4096
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Episodes per environment.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    episodes: u64,
    /// Seed of the reset and action streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// JaxMARL 0.2.0's random-policy return of the first agent (agent_0 or adversary_0),
/// mean and std over 4096 episodes (docs/mpe.md §7.2).
fn jaxmarl_random(kind: EnvKind) -> Option<(f32, f32)> {
    match kind {
        EnvKind::Spread => Some((-27.6, 8.3)),
        EnvKind::Reference => Some((-29.3, 10.7)),
        EnvKind::TagRaw => Some((4.49, 10.9)),
        EnvKind::Tag | EnvKind::TagPaper => None,
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    println!(
        "random actions, {} episodes of 26 steps per env (seed {})",
        args.episodes, args.seed
    );
    println!(
        "{:<10} {:>16} {:>18} {:>18} {:>14}",
        "env", "team return", "first agent's", "JaxMARL 0.2.0", "env-steps/s"
    );
    for kind in EnvKind::ALL {
        if mpeds::policy::prey::ensure(kind).is_err() {
            println!(
                "{:<10} (skipped: the paper's prey is not imported; mpeds prey import --help)",
                kind.name()
            );
            continue;
        }
        let spec = kind.scenario().spec().clone();
        let na = spec.num_agents();
        let per_agent = random_policy_returns(kind, args.episodes as usize, args.seed, 1024);
        let team: Vec<f32> = per_agent
            .chunks_exact(na)
            .map(|r| spec.team_return(r))
            .collect();
        let first: Vec<f32> = per_agent.iter().step_by(na).copied().collect();
        let (mean, std) = mean_std(&team);
        let (mean0, std0) = mean_std(&first);
        let jax = jaxmarl_random(kind)
            .map(|(m, s)| format!("{m:+.2} ± {s:.1}"))
            .unwrap_or_else(|| {
                match kind {
                    EnvKind::TagPaper => "(learned prey)",
                    _ => "(scripted prey)",
                }
                .into()
            });
        let mut env = kind.vec_env(1024, args.seed);
        let mut actions = Vec::new();
        run_random(env.as_mut(), 26, &mut actions);
        let t = Instant::now();
        let n = run_random(env.as_mut(), 26 * 20, &mut actions);
        let rate = n as f64 / t.elapsed().as_secs_f64();
        println!(
            "{:<10} {:>16} {:>18} {:>18} {:>12.2} M",
            kind.name(),
            format!("{mean:+.2} ± {std:.1}"),
            format!("{mean0:+.2} ± {std0:.1}"),
            jax,
            rate / 1e6
        );
    }
    println!("team return: spread, reference: mean over agents; tag, tag-raw: the adversaries'.");
    println!(
        "first agent's: agent_0 (adversary_0 in tag), the number JaxMARL's reference values give."
    );
    Ok(())
}

fn mean_std(xs: &[f32]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = xs.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}
