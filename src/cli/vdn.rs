//! `mpeds vdn train`: online VDN on the ground-truth reward (the data's behaviour policies).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

use mpeds::data::OutputDir;
use mpeds::env::EnvKind;
use mpeds::train::vdn::{train, Config};

#[derive(Subcommand, Debug)]
pub enum VdnCommand {
    /// Train VDN online; save a checkpoint whenever the greedy test return first reaches a --save-at threshold.
    ///
    /// One run yields the whole ladder of policies the paper's data comes from:
    /// early checkpoints are the rookies, the last (or best threshold) the expert.
    /// Writes OUT/ret<threshold>/, OUT/best/ and OUT/last/ (model.safetensors + card.json each),
    /// OUT/curve.csv (updates, env_steps, epsilon, loss, test_return, seconds) and
    /// OUT/summary.json. Checkpoints work as `--policy OUT/last` in generate and eval.
    ///
    /// Example: mpeds vdn train --env spread --timesteps 2000000 --save-at=-25,-20,-15,-12 -o policies/spread
    Train(TrainArgs),
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Environment: spread, reference, tag, tag-raw.
    #[arg(long)]
    env: EnvKind,
    /// Environment steps to train for.
    #[arg(long, default_value_t = Config::default().timesteps)]
    timesteps: u64,
    /// Comma-separated test-return thresholds for checkpoints.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    save_at: Vec<f32>,
    /// Gradient updates per iteration of --num-envs episodes.
    #[arg(long, default_value_t = Config::default().updates_per_iteration)]
    updates_per_iteration: usize,
    #[arg(long, default_value_t = Config::default().num_envs)]
    num_envs: usize,
    /// Hidden widths of the agent network, e.g. 64,64.
    #[arg(long, value_delimiter = ',', default_value = "64,64")]
    hidden: Vec<usize>,
    /// Initial learning rate (decays linearly to a tenth over the run).
    #[arg(long, default_value_t = Config::default().lr)]
    lr: f32,
    /// Env steps over which ε falls from 1 to 0.05.
    #[arg(long, default_value_t = Config::default().epsilon_decay_steps)]
    epsilon_decay_steps: u64,
    /// Updates between greedy tests.
    #[arg(long, default_value_t = Config::default().test_interval)]
    test_interval: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory.
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long)]
    force: bool,
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: VdnCommand) -> anyhow::Result<()> {
    match cmd {
        VdnCommand::Train(a) => train_cmd(a),
    }
}

fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    if a.hidden.is_empty() || a.hidden.contains(&0) {
        anyhow::bail!("--hidden needs one or more positive widths, e.g. 64,64");
    }
    if a.num_envs == 0 || a.updates_per_iteration == 0 || a.test_interval == 0 {
        anyhow::bail!("--num-envs, --updates-per-iteration and --test-interval must be at least 1");
    }
    if !(a.lr > 0.0 && a.lr.is_finite()) {
        anyhow::bail!("--lr must be a positive number");
    }
    let cfg = Config {
        timesteps: a.timesteps,
        num_envs: a.num_envs,
        hidden: a.hidden.clone(),
        updates_per_iteration: a.updates_per_iteration,
        lr: a.lr,
        lr_end: a.lr / 10.0,
        epsilon_decay_steps: a.epsilon_decay_steps,
        test_interval: a.test_interval,
        seed: a.seed,
        ..Config::default()
    };
    let dir = OutputDir::create(&a.output, a.force)?;
    let bar = super::progress_bar(a.timesteps, "env steps");
    let (summary, curve) = train(a.env, &cfg, &a.save_at, &dir.tmp, &mut |p| {
        if let Some(b) = &bar {
            b.set_position(p.env_steps);
            b.set_message(format!("test return {:+.2}", p.test_return));
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut csv = String::from("updates,env_steps,epsilon,loss,test_return,seconds\n");
    for p in &curve {
        csv.push_str(&format!(
            "{},{},{:.4},{},{},{:.2}\n",
            p.updates, p.env_steps, p.epsilon, p.loss, p.test_return, p.seconds
        ));
    }
    std::fs::write(dir.file("curve.csv"), csv).context("writing curve.csv")?;
    // Checkpoint paths point into the final directory, not the temporary one.
    let mut summary = summary;
    for c in &mut summary.checkpoints {
        c.path = a.output.join(c.path.file_name().unwrap_or_default());
    }
    std::fs::write(
        dir.file("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )
    .context("writing summary.json")?;
    dir.commit()?;
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let cps: Vec<String> = summary
            .checkpoints
            .iter()
            .map(|c| format!("{} ({:+.2})", c.path.display(), c.test_return))
            .collect();
        println!(
            "trained VDN on {} for {} env steps ({} updates) in {:.0} s: best test return {:+.2}, final {:+.2}; saved {}",
            a.env,
            summary.env_steps,
            summary.updates,
            summary.seconds,
            summary.best_test_return,
            summary.final_test_return,
            cps.join(", ")
        );
    }
    Ok(())
}
