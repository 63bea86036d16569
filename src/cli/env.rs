//! `mpeds env list | check | bench`: the environments themselves.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::{Args, Subcommand};

use crate::env::replay::{self, Report};
use crate::env::{vec::run_random, EnvKind, EPISODE_LEN};

#[derive(Subcommand, Debug)]
pub enum EnvCommand {
    /// List the environments: agents, observation dims, actions, episode length.
    ///
    /// Example: mpeds env list --json
    List(ListArgs),
    /// Replay JaxMARL recordings through the port and report the worst deviation per field.
    ///
    /// Each FILE is a recording in the mpeds-jaxmarl-fixture/v1 format (see
    /// tests/fixtures/jaxmarl/README.md; record new ones with tools/jaxmarl_fixtures.py).
    /// Every step is replayed teacher-forced from the recorded state (tolerance 1e-5)
    /// and freely from the initial state (1e-4, or 5e-4 for "chase" recordings); done,
    /// step, goal and the constants must match exactly (docs/mpe.md §8). Exits 0 only
    /// if every file passes.
    ///
    /// Example: mpeds env check tests/fixtures/jaxmarl/*.json tests/fixtures/jaxmarl/chase/*.json
    #[command(verbatim_doc_comment)]
    Check(CheckArgs),
    /// Measure env-steps/s with random actions and auto-reset; the last line is the rate.
    ///
    /// The rate is the median of many short measurements of whole episodes, after a
    /// warm-up; `cargo bench --bench env_step` measures the same loop with criterion.
    ///
    /// Example: mpeds env bench --env spread --batch 1024 --seconds 3
    Bench(BenchArgs),
}

#[derive(Args, Debug)]
pub struct ListArgs {
    /// Print one JSON object on stdout's last line: envs, a list of {name, jaxmarl_id,
    /// agents, obs_dims, num_actions, actions, episode_len, summary} (instead of a table).
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Recording files (JSON).
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Print one JSON object on stdout's last line: passed, recordings (a list of
    /// each file's report: deviations per field, mismatches).
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[arg(long, default_value = "spread")]
    env: EnvKind,
    /// Number of environments stepped together.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    batch: u64,
    /// How long to measure, after a short warm-up.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
    threads: Option<u64>,
    /// Seed of the reset and action streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    prey: super::PreyArg,
    /// Print one JSON object on stdout's last line: env, batch, threads, env_steps,
    /// seconds, samples, min, median, max (env-steps/s).
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: EnvCommand) -> anyhow::Result<()> {
    match cmd {
        EnvCommand::List(a) => list(a),
        EnvCommand::Check(a) => check(a),
        EnvCommand::Bench(a) => bench(a),
    }
}

fn list(args: ListArgs) -> anyhow::Result<()> {
    let specs: Vec<_> = EnvKind::ALL
        .iter()
        .map(|k| k.scenario().spec().clone())
        .collect();
    if args.json {
        let rows: Vec<_> = specs
            .iter()
            .map(|s| {
                serde_json::json!({
                    "name": s.name, "jaxmarl_id": s.jaxmarl_id, "agents": s.agents,
                    "obs_dims": s.obs_dims, "num_actions": s.num_actions(), "actions": s.actions,
                    "episode_len": s.horizon, "summary": s.summary,
                })
            })
            .collect();
        println!("{}", serde_json::json!({ "envs": rows }));
        return Ok(());
    }
    let join = |xs: &[usize]| {
        xs.iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    // Equal neighbours as one run: [34, 34, 34, 34, 28, 28] → "34 x4,28 x2".
    let runs = |xs: &[usize]| {
        let mut out: Vec<String> = Vec::new();
        let mut i = 0;
        while i < xs.len() {
            let n = xs[i..].iter().take_while(|&&x| x == xs[i]).count();
            out.push(if n > 1 {
                format!("{} x{n}", xs[i])
            } else {
                xs[i].to_string()
            });
            i += n;
        }
        out.join(",")
    };
    // The columns as wide as their longest entry (speaker-listener's names).
    let nw = specs
        .iter()
        .map(|s| s.name.len())
        .max()
        .unwrap_or(0)
        .max(10);
    let fw = specs
        .iter()
        .map(|s| s.jaxmarl_id.len())
        .max()
        .unwrap_or(0)
        .max(22);
    println!(
        "{:<nw$} {:<fw$} {:>6} {:<14} {:>7} {:>7}  description",
        "env", "follows", "agents", "obs dims", "actions", "steps"
    );
    for s in &specs {
        // Each agent's count where they differ (speaker-listener: 3,5).
        let actions = if s.heterogeneous_actions() && join(&s.actions).len() > 7 {
            runs(&s.actions) // world-comm: 20,5 x5
        } else if s.heterogeneous_actions() {
            join(&s.actions)
        } else {
            s.num_actions().to_string()
        };
        println!(
            "{:<nw$} {:<fw$} {:>6} {:<14} {:>7} {:>7}  {}",
            s.name,
            s.jaxmarl_id,
            s.num_agents(),
            // spread:N's N equal widths as one: "48 x8"; too long a list in runs
            // (world-comm's "34 x4,28 x2").
            if s.num_agents() > 4 && s.obs_dims.iter().all(|&d| d == s.obs_dims[0]) {
                format!("{} x{}", s.obs_dims[0], s.num_agents())
            } else if join(&s.obs_dims).len() > 14 {
                runs(&s.obs_dims)
            } else {
                join(&s.obs_dims)
            },
            actions,
            s.horizon,
            s.summary
        );
    }
    Ok(())
}

fn check(args: CheckArgs) -> anyhow::Result<()> {
    let mut reports = Vec::new();
    for f in &args.files {
        reports.push(replay::check_file(f)?);
    }
    let failed = reports.iter().filter(|r| !r.passed()).count();
    if args.json {
        let v = serde_json::json!({ "passed": failed == 0, "recordings": reports });
        println!("{v}");
    } else {
        for r in &reports {
            print_report(r);
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} recordings deviate from JaxMARL beyond tolerance",
            reports.len()
        );
    }
    if !args.json {
        println!("all {} recordings within tolerance", reports.len());
    }
    Ok(())
}

fn print_report(r: &Report) {
    let seed = r.seed.map(|s| s.to_string()).unwrap_or_else(|| "?".into());
    println!(
        "{}  ({}, policy {}, seed {}, {} episodes, {} steps)",
        r.file.display(),
        r.env,
        r.policy,
        seed,
        r.episodes,
        r.steps
    );
    println!(
        "  {:<8} {:<8} {:>11} {:>9}  {:<4} worst at",
        "replay", "field", "worst |Δ|", "tol", ""
    );
    for d in &r.deviations {
        let at =
            d.at.map(|(e, t, k)| format!("episode {e} t {t} [{k}]"))
                .unwrap_or_default();
        let verdict = if d.ok() { "ok" } else { "FAIL" };
        println!(
            "  {:<8} {:<8} {:>11.3e} {:>9.0e}  {:<4} {}",
            d.mode, d.field, d.worst, d.tolerance, verdict, at
        );
    }
    if r.mismatches.is_empty() {
        println!("  exact    done, step, dones, goal, constants: ok");
    } else {
        for m in &r.mismatches {
            println!("  exact    FAIL {m}");
        }
    }
    println!("  {}", if r.passed() { "PASS" } else { "FAIL" });
}

fn bench(args: BenchArgs) -> anyhow::Result<()> {
    if !(args.seconds > 0.0 && args.seconds.is_finite()) {
        bail!("--seconds must be a positive number, got {}", args.seconds);
    }
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t as usize)
            .build_global()
            .context("starting the thread pool")?;
    }
    let batch = args.batch as usize;
    args.prey.apply();
    crate::policy::prey::ensure(args.env).map_err(anyhow::Error::msg)?;
    let mut env = args.env.vec_env(batch, args.seed);
    let mut actions = Vec::new();
    // Chunks of whole episodes keep the auto-reset share the same in every measurement.
    let chunk = EPISODE_LEN.max(1 + 200_000 / batch);
    run_random(env.as_mut(), chunk, &mut actions);
    let budget = Duration::from_secs_f64(args.seconds);
    let mut rates = Vec::new();
    let start = Instant::now();
    let mut total = 0u64;
    while start.elapsed() < budget {
        let t0 = Instant::now();
        let n = run_random(env.as_mut(), chunk, &mut actions);
        rates.push(n as f64 / t0.elapsed().as_secs_f64());
        total += n;
    }
    let elapsed = start.elapsed().as_secs_f64();
    rates.sort_by(|a, b| a.total_cmp(b));
    let median = rates[rates.len() / 2];
    if args.json {
        let v = serde_json::json!({
            "env": args.env.name(), "batch": batch, "threads": rayon::current_num_threads(),
            "env_steps": total, "seconds": elapsed, "samples": rates.len(),
            "min": rates[0], "median": median, "max": rates[rates.len() - 1],
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "env {} batch {} threads {}: {} env-steps in {:.2} s over {} samples",
        args.env,
        batch,
        rayon::current_num_threads(),
        total,
        elapsed,
        rates.len()
    );
    println!(
        "min {:.0}  median {:.0}  max {:.0} env-steps/s",
        rates[0],
        median,
        rates[rates.len() - 1]
    );
    println!("{median:.0} env-steps/s");
    Ok(())
}
