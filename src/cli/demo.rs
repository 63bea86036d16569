//! `mpeds demo`: every env under random actions, returns beside JaxMARL's, and speed.
//!
//! The first thing a new user runs: it shows the port behaves like JaxMARL (the
//! random-policy returns of docs/mpe.md §7.2) and how fast it steps.

use std::time::Instant;

use clap::Args as ClapArgs;

use crate::env::vec::{random_policy_returns, run_random};
use crate::env::EnvKind;
use crate::eval::mean_std;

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
    #[command(flatten)]
    prey: super::PreyArg,
    /// Print one JSON object on stdout's last line: episodes, seed, envs (a list of
    /// {env, skipped, team_return, first_agent, jaxmarl_first_agent, env_steps_per_s},
    /// returns as {mean, std}).
    #[arg(long)]
    json: bool,
}

#[derive(serde::Serialize)]
struct MeanStd {
    mean: f64,
    std: f64,
}

#[derive(serde::Serialize)]
struct Row {
    env: &'static str,
    /// Why the env did not run (tag-paper without its prey).
    skipped: Option<&'static str>,
    team_return: Option<MeanStd>,
    first_agent: Option<MeanStd>,
    jaxmarl_first_agent: Option<MeanStd>,
    env_steps_per_s: Option<f64>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    args.prey.apply();
    let rows: Vec<Row> = EnvKind::ALL.iter().map(|&k| measure(k, &args)).collect();
    if args.json {
        let v = serde_json::json!({ "episodes": args.episodes, "seed": args.seed, "envs": rows });
        println!("{v}");
        return Ok(());
    }
    println!(
        "random actions, {} episodes of 26 steps per env (seed {})",
        args.episodes, args.seed
    );
    // The env column as wide as the longest name (speaker-listener).
    let w = rows.iter().map(|r| r.env.len()).max().unwrap_or(0).max(10);
    println!(
        "{:<w$} {:>16} {:>18} {:>18} {:>14}",
        "env", "team return", "first agent's", "JaxMARL 0.2.0", "env-steps/s"
    );
    let pm = |m: &Option<MeanStd>| {
        m.as_ref()
            .map(|m| format!("{:+.2} ± {:.1}", m.mean, m.std))
            .unwrap_or_default()
    };
    for r in &rows {
        if let Some(why) = r.skipped {
            println!("{:<w$} (skipped: {why})", r.env);
            continue;
        }
        let jax = match (&r.jaxmarl_first_agent, r.env) {
            (Some(_), _) => pm(&r.jaxmarl_first_agent),
            (None, "tag-paper") => "(learned prey)".into(),
            (None, _) => "(scripted prey)".into(),
        };
        println!(
            "{:<w$} {:>16} {:>18} {:>18} {:>12.2} M",
            r.env,
            pm(&r.team_return),
            pm(&r.first_agent),
            jax,
            r.env_steps_per_s.unwrap_or(0.0) / 1e6
        );
    }
    println!("team return: spread, reference: mean over agents; tag, tag-raw: the adversaries'.");
    println!(
        "first agent's: agent_0 (adversary_0 in tag), the number JaxMARL's reference values give."
    );
    Ok(())
}

fn measure(kind: EnvKind, args: &Args) -> Row {
    let mut row = Row {
        env: kind.name(),
        skipped: None,
        team_return: None,
        first_agent: None,
        jaxmarl_first_agent: kind
            .jaxmarl_random_return()
            .map(|(mean, std)| MeanStd { mean, std }),
        env_steps_per_s: None,
    };
    if crate::policy::prey::ensure(kind).is_err() {
        row.skipped = Some("the paper's prey is not imported; mpeds prey import --help");
        return row;
    }
    let spec = kind.scenario().spec().clone();
    let na = spec.num_agents();
    let per_agent = random_policy_returns(kind, args.episodes as usize, args.seed, 1024);
    let (mean, std) = mean_std(per_agent.chunks_exact(na).map(|r| spec.team_return(r)));
    row.team_return = Some(MeanStd { mean, std });
    let (mean, std) = mean_std(per_agent.iter().step_by(na).copied());
    row.first_agent = Some(MeanStd { mean, std });
    let mut env = kind.vec_env(1024, args.seed);
    let mut actions = Vec::new();
    run_random(env.as_mut(), 26, &mut actions);
    let t = Instant::now();
    let n = run_random(env.as_mut(), 26 * 20, &mut actions);
    row.env_steps_per_s = Some(n as f64 / t.elapsed().as_secs_f64());
    row
}
