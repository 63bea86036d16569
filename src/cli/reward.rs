//! `mpeds reward train`: fit a reward model to a labelled dataset's preferences.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::data::Dataset;
use crate::reward::train::{self, Config, InputKind, ModelKind, Progress};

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
/// budgeted by updates (--max-updates), not passes: the held-out loss is evaluated
/// every --eval-every updates, training stops after --patience evaluations without a
/// lower one and keeps the best, so small and large datasets both train until they
/// stop improving. MODEL/card.json reports held-out pair accuracy, accuracy against noiseless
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
/// alpha = 1; for tag a per-agent MLP 64 with alpha = 0 (its contact reward is a sum
/// over adversaries, on one step and off the next); the distances as input everywhere;
/// AdamW lr 1e-3 (cosine, restarted every 200 updates), weight decay 1e-4, eps 1e-5,
/// clip 0.5; 256 episodes per minibatch; at most 10,000 updates, evaluated every 200,
/// patience 4. docs/measurements.md has the measurements behind them.
///
/// Examples:
///   mpeds reward train ds/spread/diversified -o models/spread-div-rm
///   mpeds reward train ds/spread/diversified --arch linear -o models/spread-div-linear
///   mpeds reward train ds/spread/diversified --ensemble 5 -o models/spread-div-ens
#[derive(Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct TrainArgs {
    /// The labelled dataset directory (mpeds label).
    dir: PathBuf,
    /// Output model directory.
    #[arg(short, long)]
    output: PathBuf,
    /// The network: mlp, gru, or linear, the Bradley–Terry baseline (logistic
    /// regression, linfa, on differences of episode-summed step features; --hidden,
    /// --alpha and the optimiser flags do not apply to it) [default: mlp].
    #[arg(long)]
    arch: Option<ModelKind>,
    /// joint: all agents at once (the default for spread and reference); per-agent:
    /// r(o_i, a_i) summed over agents (the default for tag).
    #[arg(long)]
    input: Option<InputKind>,
    /// Hidden width [default: 128 for spread, 64 otherwise].
    #[arg(long)]
    hidden: Option<usize>,
    /// Weight of the temporal smoothness term [default: 1; 0 for tag].
    #[arg(long)]
    alpha: Option<f32>,
    /// Members of a bootstrap ensemble (1: a single model).
    #[arg(long, default_value_t = 1)]
    ensemble: usize,
    /// At most this many updates (early stopping may end sooner) [default: 10000].
    #[arg(long, value_name = "N")]
    max_updates: Option<u64>,
    /// At most this many passes over the training episodes as well.
    #[arg(long)]
    epochs: Option<usize>,
    /// Stop after this many evaluations without a lower held-out loss (0: never).
    #[arg(long)]
    patience: Option<usize>,
    /// Share of episodes held out, in [0, 1).
    #[arg(long, default_value_t = 0.1)]
    val_fraction: f64,
    /// Episodes per minibatch [default: 256].
    #[arg(long)]
    batch_episodes: Option<usize>,
    /// Peak learning rate [default: 1e-3].
    #[arg(long)]
    lr: Option<f32>,
    /// Seed of the held-out split, the initialisation and the minibatches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, env, model, input,
    /// ensemble (when above 1), train_episodes, train_pairs, val_pairs, best_updates,
    /// updates, seconds, metrics.
    #[arg(long)]
    json: bool,
    /// Updates between held-out evaluations [default: 200].
    #[arg(long, help_heading = "Advanced")]
    eval_every: Option<u64>,
    /// Smoothness weight alpha / Var(r), the paper's eq. 1 (--no-var-scale: plain
    /// alpha, the reference code's form and the default).
    #[arg(long, overrides_with = "no_var_scale", help_heading = "Advanced")]
    var_scale: bool,
    #[arg(long, overrides_with = "var_scale", hide = true)]
    no_var_scale: bool,
    /// Train on observations normalised to zero mean and unit variance over the
    /// training episodes (folded into the first layer: the model reads raw ones);
    /// leaves the distances out unless --distances is given too.
    #[arg(long, overrides_with = "no_normalize_input", help_heading = "Advanced")]
    normalize_input: bool,
    #[arg(long, overrides_with = "normalize_input", hide = true)]
    no_normalize_input: bool,
    /// Input the actions beside the observations (the default); --no-actions: a
    /// reward of the observations alone.
    #[arg(long, overrides_with = "no_actions", help_heading = "Advanced")]
    actions: bool,
    #[arg(long, overrides_with = "actions", hide = true)]
    no_actions: bool,
    /// Input the lengths of the observation's relative positions (agent to landmark,
    /// agent to agent) beside it (the default); --no-distances leaves them out.
    #[arg(long, overrides_with = "no_distances", help_heading = "Advanced")]
    distances: bool,
    #[arg(long, overrides_with = "distances", hide = true)]
    no_distances: bool,
}

pub fn run(cmd: RewardCommand) -> anyhow::Result<()> {
    match cmd {
        RewardCommand::Train(a) => train(a),
    }
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let mut cfg = Config::for_env(ds.spec());
    if let Some(m) = args.arch {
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
    if let Some(u) = args.max_updates {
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
    if args.no_actions || args.actions {
        cfg.actions = args.actions;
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
    let summary = train::train_dataset(
        &ds,
        cfg,
        &args.output,
        args.force,
        &|k: usize, p: &Progress| {
            super::checkpoint();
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
