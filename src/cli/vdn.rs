//! `mpeds vdn train`: online VDN on the ground-truth reward (the data's behaviour policies).
//! `mpeds vdn finetune`: offline VDN on a dataset with a learned reward and a BC reference.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::data::Dataset;
use crate::env::EnvKind;
use crate::train::vdn::offline;
use crate::train::vdn::{train_dir, Config, UpdateConfig};

#[derive(Subcommand, Debug)]
pub enum VdnCommand {
    /// Train VDN online; save a checkpoint whenever the greedy test return first reaches a --save-at threshold.
    ///
    /// One run yields the whole ladder of policies the paper's data comes from:
    /// early checkpoints are the rookies, the last (or best threshold) the expert.
    /// Writes OUT/ret<threshold>/, OUT/best/ and OUT/last/ (model.safetensors +
    /// card.json each), OUT/curve.csv (updates, env_steps, epsilon, loss, test_return,
    /// seconds), its plot OUT/curve.svg and OUT/summary.json. Checkpoints work as
    /// `--policy OUT/last` in generate and eval.
    ///
    /// On reference, ε-greedy exploration alone does not find the speaker/listener
    /// protocol; half of the episodes from the scripted heuristic (--guide heuristic)
    /// do, and --init continues such a run at a lower learning rate.
    ///
    /// Examples:
    ///   mpeds vdn train --env spread --timesteps 2000000 --save-at=-25,-20,-15,-12 -o policies/spread
    ///   mpeds vdn train --env reference --timesteps 12000000 --guide heuristic --save-at=-20,-16,-13 -o policies/reference
    ///   mpeds vdn train --env reference --init policies/reference/best --lr 0.0005 --lr-end 0.00005 --test-episodes 512 --guide heuristic -o policies/reference-2
    #[command(verbatim_doc_comment)]
    Train(TrainArgs),
    /// Offline VDN on a dataset: the learned reward plus a KL pull towards a BC reference (paper §4.5).
    ///
    /// Per-step team reward = Σ_agents [ (r̂ − μ)/σ + 1 + clip(β·(log π_ref(a|o) + log|A|), −10, 1) ]:
    /// r̂ the reward model's prediction (standardised over the dataset), π_ref the BC
    /// model's probability of the dataset's action and 1/|A| the uniform stand-in for
    /// the VDN policy. Double-Q targets, γ 0.9, Adam 1e-3, β 1 (tag 10): the reference
    /// code's settings, with four changes that work better offline:
    ///   - 1e4 updates on tag too (the reference: 5e4);
    ///   - a conservative penalty α·(logsumexp Q − Q(a_data)) per agent (--cql 3);
    ///   - a hard target copy every 200 updates, not 3 (--target-update-interval);
    ///   - discrete BCQ's support constraint (--support-threshold 0.6, tag 0.9): the
    ///     target's argmax and the checkpoint's greedy action consider only actions
    ///     with π_ref(a|o) ≥ τ·max π_ref; the checkpoint keeps a copy of the reference
    ///     in support/ for that (--act-threshold gives the greedy action its own τ).
    /// `--cql 0 --target-update-interval 3 --support-threshold 0` (and `--updates 50000`
    /// on tag) is the reference code's form. Reads observations, actions, the reward
    /// model and the reference only; the last network is kept (choosing by test return
    /// would consult the environment). Writes MODEL/model.safetensors + card.json (kind
    /// vdn-q, with the dataset, reward model and reference as parents) + support/ (the
    /// reference): it works in `mpeds eval` and `generate`.
    ///
    /// Example:
    ///   mpeds vdn finetune ds/div-0.6 --reward-model models/rm --reference models/bc-0.6 -o models/vdn-0.6
    #[command(verbatim_doc_comment)]
    Finetune(FinetuneArgs),
}

#[derive(Args, Debug)]
pub struct FinetuneArgs {
    /// The dataset directory (its observations and actions).
    dir: PathBuf,
    /// Reward model directory from `mpeds reward train`.
    #[arg(long, value_name = "DIR")]
    reward_model: PathBuf,
    /// Reference policy from `mpeds bc train` (π_ref of the KL term).
    #[arg(long, value_name = "DIR")]
    reference: PathBuf,
    /// KL coefficient β [default: 1; tag 10].
    #[arg(long)]
    beta: Option<f32>,
    /// Gradient updates [default: 10000].
    #[arg(long)]
    updates: Option<u64>,
    /// Episodes per update.
    #[arg(long, default_value_t = 32)]
    batch_episodes: usize,
    /// Hidden widths of the agent network.
    #[arg(long, value_delimiter = ',', default_value = "64,64")]
    hidden: Vec<usize>,
    /// Learning rate (Adam).
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    /// Discrete BCQ's τ: targets and the greedy action use only actions with
    /// π_ref(a|o) ≥ τ·max π_ref (0: off, the reference code's unconstrained argmax)
    /// [default: 0.6; tag 0.9].
    #[arg(long)]
    support_threshold: Option<f32>,
    /// Seed of the initialisation and the minibatches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output model directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: episodes, updates, final_loss,
    /// reward ({pred_mean, pred_std, kl_mean, kl_clipped_high, team_reward_mean}),
    /// seconds.
    #[arg(long)]
    json: bool,
    /// Updates between hard target-network copies (the reference code: 3).
    #[arg(long, default_value_t = 200, help_heading = "Advanced")]
    target_update_interval: u64,
    /// Weight of a conservative (CQL) penalty on Q of actions the data did not take
    /// (0: the reference code's plain double-Q).
    #[arg(long, default_value_t = 3.0, help_heading = "Advanced")]
    cql: f32,
    /// τ of the checkpoint's greedy action only, when it should differ from
    /// --support-threshold (which the training targets use); training is unchanged
    /// (0: an unconstrained greedy action, no support/) [default: --support-threshold].
    #[arg(long, help_heading = "Advanced")]
    act_threshold: Option<f32>,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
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
    /// Initial learning rate (decays linearly to --lr-end over the run).
    #[arg(long, default_value_t = Config::default().lr)]
    lr: f32,
    /// Final learning rate [default: a tenth of --lr].
    #[arg(long)]
    lr_end: Option<f32>,
    /// Final ε of the exploration schedule.
    #[arg(long, default_value_t = Config::default().epsilon_end)]
    epsilon_end: f64,
    /// Env steps over which ε falls from 1 to --epsilon-end.
    #[arg(long, default_value_t = Config::default().epsilon_decay_steps)]
    epsilon_decay_steps: u64,
    /// Updates between greedy tests.
    #[arg(long, default_value_t = Config::default().test_interval)]
    test_interval: u64,
    /// Episodes per greedy test (more: a steadier choice of `best` and thresholds).
    #[arg(long, default_value_t = Config::default().test_episodes)]
    test_episodes: usize,
    /// Continue from this checkpoint (`mpeds vdn train` output, e.g. OUT/best): its
    /// weights start the online and target networks, its widths replace --hidden,
    /// and ε stays at --epsilon-end.
    #[arg(long)]
    init: Option<PathBuf>,
    /// A policy that collects --guide-fraction of the episodes (e.g. heuristic, or a
    /// checkpoint), with the same ε noise: demonstrations in the replay, which
    /// off-policy Q-learning learns from like its own data. The shipped reference
    /// expert was trained with `--guide heuristic` (and continued with `--init`).
    #[arg(long)]
    guide: Option<String>,
    /// Env steps during which the guide collects [default: all of --timesteps].
    #[arg(long)]
    guide_steps: Option<u64>,
    /// Share of the iterations the guide collects.
    #[arg(long, default_value_t = 0.5)]
    guide_fraction: f64,
    /// Seed of the resets, the exploration and the initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: checkpoints (a list of {path,
    /// test_return, updates, env_steps}), best_test_return, final_test_return, updates,
    /// env_steps, episodes, guided_episodes, seconds.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    prey: super::PreyArg,
    /// Fixed parts each update's batch is cut into, run side by side, their gradients
    /// summed in order: the weights are the same for any thread count, but not across
    /// shard counts (1: the shipped policies' update). Worth more than 1 only on more
    /// cores than two (docs/measurements.md).
    #[arg(long, default_value_t = Config::default().learner.shards, help_heading = "Advanced")]
    shards: usize,
    /// Collect each iteration's episodes while the learner takes its updates on the
    /// replay so far (one block of lag; the same weights for any thread count).
    #[arg(long, help_heading = "Advanced")]
    overlap: bool,
}

pub fn run(cmd: VdnCommand) -> anyhow::Result<()> {
    match cmd {
        VdnCommand::Train(a) => train_cmd(a),
        VdnCommand::Finetune(a) => finetune_cmd(a),
    }
}

fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    a.prey.apply();
    crate::policy::prey::ensure(a.env).map_err(anyhow::Error::msg)?;
    let cfg = Config {
        timesteps: a.timesteps,
        num_envs: a.num_envs,
        learner: UpdateConfig {
            hidden: a.hidden.clone(),
            shards: a.shards,
            ..Config::default().learner
        },
        updates_per_iteration: a.updates_per_iteration,
        lr: a.lr,
        lr_end: a.lr_end.unwrap_or(a.lr / 10.0),
        epsilon_end: a.epsilon_end,
        epsilon_decay_steps: a.epsilon_decay_steps,
        test_interval: a.test_interval,
        test_episodes: a.test_episodes,
        init: a.init.as_ref().map(|p| p.display().to_string()),
        guide: a.guide.clone(),
        guide_steps: match (&a.guide, a.guide_steps) {
            (Some(_), steps) => steps.unwrap_or(a.timesteps),
            // Kept, so that validation names the missing --guide.
            (None, steps) => steps.unwrap_or(0),
        },
        guide_fraction: a.guide_fraction,
        overlap: a.overlap,
        seed: a.seed,
        ..Config::default()
    };
    let bar = super::progress_bar(a.timesteps, "env steps");
    let summary = train_dir(a.env, cfg, &a.save_at, &a.output, a.force, &mut |p| {
        super::checkpoint();
        if let Some(b) = &bar {
            b.set_position(p.env_steps);
            b.set_message(format!("test return {:+.2}", p.test_return));
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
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

fn finetune_cmd(a: FinetuneArgs) -> anyhow::Result<()> {
    let defaults = offline::Config::for_env(Dataset::open(&a.dir)?.spec());
    let cfg = offline::Config {
        updates: a.updates.unwrap_or(defaults.updates),
        beta: a.beta.unwrap_or(defaults.beta),
        learner: UpdateConfig {
            batch_episodes: a.batch_episodes,
            hidden: a.hidden.clone(),
            cql_alpha: a.cql,
            ..defaults.learner.clone()
        },
        lr: a.lr,
        target_update_interval: a.target_update_interval,
        support_threshold: a.support_threshold.unwrap_or(defaults.support_threshold),
        act_threshold: a.act_threshold,
        seed: a.seed,
        ..defaults
    };
    let bar = super::progress_bar(cfg.updates, "updates");
    let summary = offline::finetune_dir(
        &a.dir,
        &a.reward_model,
        &a.reference,
        &cfg,
        &a.output,
        a.force,
        &mut |u, l| {
            super::checkpoint();
            if let Some(b) = &bar {
                b.set_position(u);
                b.set_message(format!("TD loss {l:.4}"));
            }
        },
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "fine-tuned VDN on {} ({} episodes, {} updates, β {}) in {:.1} s: final TD loss {:.4}, \
             mean KL term {:+.3}; saved {}",
            a.dir.display(),
            summary.episodes,
            summary.updates,
            cfg.beta,
            summary.seconds,
            summary.final_loss,
            summary.reward.kl_mean,
            a.output.display()
        );
    }
    Ok(())
}
