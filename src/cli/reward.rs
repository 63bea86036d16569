//! `mpeds reward train`: fit a reward model to a labelled dataset's preferences.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use mpeds::data::Dataset;
use mpeds::train::reward::{self, Config, InputKind, ModelKind, Progress};

#[derive(Subcommand, Debug)]
pub enum RewardCommand {
    Train(TrainArgs),
}

/// Train a per-step reward model r(o, a) on a labelled dataset's preference pairs.
///
/// Loss (the paper's eq. 1-2): -E log sigmoid(y (R_a - R_b)) + alpha / Var(r) *
/// E sum_t (r_{t+1} - r_t)^2, with R = sum_t r the predicted return. The model reads
/// only observations, actions and the pairs' labels (a, b, y); true returns are read
/// after training, for the card's report only.
///
/// Episodes are held out (--val-fraction) with every pair touching them. Training is
/// budgeted by updates (--updates), not passes: the held-out loss is evaluated every
/// --eval-every updates, training stops after --patience evaluations without a lower
/// one and keeps the best, so small and large datasets both train until they stop
/// improving. MODEL/card.json reports held-out pair accuracy, accuracy against noiseless
/// labels, Pearson and Spearman correlation of predicted with true returns on the
/// held-out episodes, the config and the dataset's lineage.
///
/// --ensemble K trains K members, member k on a bootstrap resample of the training
/// pairs (drawn from the seed and k) with its own initialisation; every member holds out
/// the same episodes. They train side by side on all cores (the result does not depend
/// on the thread count). MODEL/card.json then reports the members' mean prediction and
/// each member's own metrics; `mpeds score` writes the mean and the members' standard
/// deviation; `mpeds query --strategy disagreement` asks where they disagree. K = 1 (the
/// default) is the single model.
///
/// Defaults: MLP 128 for spread and MLP 64 for reference on joint input, with plain
/// alpha = 1 (the paper's alpha / Var(r) ranked held-out episodes worse on every env
/// measured); for tag a per-agent MLP 64 with alpha = 0 (its contact reward is a sum
/// over adversaries, on one step and off the next); the distances as input everywhere
/// (results/README.md has the measurements); AdamW lr 1e-3
/// (cosine, restarted every 200 updates), weight decay 1e-4, eps 1e-5, clip 0.5; 256
/// episodes per minibatch; at most 10,000 updates, evaluated every 200, patience 4.
///
/// Example: mpeds reward train ds/spread/diversified -o models/spread-div-rm
///          mpeds reward train ds/spread/diversified --model linear -o models/spread-div-linear
///          mpeds reward train ds/spread/diversified --ensemble 5 -o models/spread-div-ens
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct TrainArgs {
    /// The labelled dataset directory (mpeds label).
    dir: PathBuf,
    /// Output model directory.
    #[arg(short, long)]
    output: PathBuf,
    /// mlp, gru or linear (default: mlp). linear is
    /// the Bradley–Terry baseline: logistic regression (linfa) on differences of
    /// episode-summed step features; --hidden, --alpha and the optimiser flags do not
    /// apply to it.
    #[arg(long)]
    model: Option<ModelKind>,
    /// joint (all agents at once; the default for spread and reference) or per-agent
    /// (r(o_i, a_i) summed over agents; the default for tag).
    #[arg(long)]
    input: Option<InputKind>,
    /// Hidden width (default: 128 for spread, 64 otherwise).
    #[arg(long)]
    hidden: Option<usize>,
    /// Weight of the temporal smoothness term (default: 1; 0 for tag).
    #[arg(long)]
    alpha: Option<f32>,
    /// Use plain alpha, not alpha / Var(r) (the reference code's form; the default).
    #[arg(long, conflicts_with = "var_scale")]
    no_var_scale: bool,
    /// Use alpha / Var(r) (the paper's eq. 1).
    #[arg(long)]
    var_scale: bool,
    /// The budget: at most this many updates.
    #[arg(long)]
    updates: Option<u64>,
    /// Updates between held-out evaluations.
    #[arg(long)]
    eval_every: Option<u64>,
    /// Stop after this many evaluations without a lower held-out loss (0: never).
    #[arg(long)]
    patience: Option<usize>,
    /// At most this many passes over the training episodes as well.
    #[arg(long)]
    epochs: Option<usize>,
    /// Share of episodes held out, in [0, 1).
    #[arg(long, default_value_t = 0.1)]
    val_fraction: f64,
    /// Episodes per minibatch.
    #[arg(long)]
    batch_episodes: Option<usize>,
    /// Peak learning rate.
    #[arg(long)]
    lr: Option<f32>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Members of a bootstrap ensemble (1: a single model).
    #[arg(long, default_value_t = 1)]
    ensemble: usize,
    /// Train on observations normalised to zero mean and unit variance over the
    /// training episodes (folded into the first layer: the model reads raw ones).
    /// Leaves the distances out.
    #[arg(long, conflicts_with = "no_normalize_input")]
    normalize_input: bool,
    /// Train on the raw observations.
    #[arg(long)]
    no_normalize_input: bool,
    /// Leave the actions out of the input: a reward of the observations alone.
    #[arg(long, conflicts_with = "with_actions")]
    no_actions: bool,
    /// Input the actions beside the observations.
    #[arg(long)]
    with_actions: bool,
    /// Input the lengths of the observation's relative positions (agent to landmark,
    /// agent to agent) beside it (the default).
    #[arg(long, conflicts_with = "no_distances")]
    distances: bool,
    /// Input the observations without their distances.
    #[arg(long)]
    no_distances: bool,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: RewardCommand) -> anyhow::Result<()> {
    match cmd {
        RewardCommand::Train(a) => train(a),
    }
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let mut cfg = Config::for_env(ds.env());
    if let Some(m) = args.model {
        cfg.model = m;
    }
    if let Some(i) = args.input {
        cfg.input = i;
    }
    if let Some(h) = args.hidden {
        cfg.hidden = h;
    }
    if let Some(a) = args.alpha {
        cfg.alpha = a;
    }
    if args.no_var_scale || args.var_scale {
        cfg.var_scale = args.var_scale;
    }
    if let Some(u) = args.updates {
        cfg.updates = u;
    }
    if let Some(e) = args.eval_every {
        cfg.eval_every = e;
    }
    if args.epochs.is_some() {
        cfg.epochs = args.epochs;
    }
    if let Some(p) = args.patience {
        cfg.patience = p;
    }
    cfg.val_fraction = args.val_fraction;
    if let Some(b) = args.batch_episodes {
        cfg.batch_episodes = b;
    }
    if let Some(lr) = args.lr {
        cfg.lr = lr;
    }
    cfg.seed = args.seed;
    cfg.ensemble = args.ensemble;
    if args.normalize_input || args.no_normalize_input {
        cfg.normalize_input = args.normalize_input;
    }
    if args.no_actions || args.with_actions {
        cfg.actions = args.with_actions;
    }
    // The env's defaults have the distances. They are lengths of raw positions: asked
    // for normalised input alone, they are left out (asked for both, the config refuses).
    if args.no_distances || (cfg.normalize_input && !args.distances) {
        cfg.distances = None;
    }

    let bar = super::progress_bar(0, "updates");
    if let Some(b) = &bar {
        // The shared style plus the last epoch's held-out numbers.
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} updates {per_sec} eta {eta} {msg}",
        ) {
            b.set_style(style);
        }
    }
    // Each member's latest update count: the bar shows their sum.
    let members = cfg.ensemble;
    let positions = std::sync::Mutex::new(vec![0u64; members]);
    let summary = reward::train_dataset(
        &ds,
        cfg,
        &args.output,
        args.force,
        &|k: usize, p: &Progress| {
            let Some(b) = &bar else { return };
            let Ok(mut positions) = positions.lock() else {
                return;
            };
            positions[k] = p.updates;
            b.set_length(p.budget * members as u64);
            b.set_position(positions.iter().sum());
            if let Some(log) = p.round_done {
                let who = if members > 1 {
                    format!("member {k} ")
                } else {
                    String::new()
                };
                b.set_message(format!(
                    "{who}update {}: held-out loss {:.4}, pair accuracy {:.1}%",
                    log.updates,
                    log.eval.val_preference,
                    100.0 * log.eval.val_pair_accuracy
                ));
            }
        },
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        let m = &summary.metrics;
        let opt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        let what = if summary.ensemble > 1 {
            format!("ensemble of {}", summary.ensemble)
        } else {
            "model".to_string()
        };
        println!(
            "trained {} {} reward {what} on {} episodes / {} pairs into {} in {:.1} s: held-out pair accuracy {:.1}%, Spearman {} (best at update {} of {})",
            summary.model,
            summary.input,
            summary.train_episodes,
            summary.train_pairs,
            summary.path,
            summary.seconds,
            100.0 * m.val_pair_accuracy,
            opt(m.val_spearman),
            summary.best_updates,
            summary.updates
        );
    }
    Ok(())
}
