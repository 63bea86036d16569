//! `mpeds bc train`: recurrent behaviour cloning on a dataset's observations and actions.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::train::bc::{train_dataset, Config};

#[derive(Subcommand, Debug)]
pub enum BcCommand {
    /// Fit a parameter-shared GRU actor to a dataset's actions (cross-entropy), keeping the best-validating network.
    ///
    /// Each agent's 26-step episode is one sequence (observation + one-hot agent id,
    /// hidden state zero at t = 0). A share of the episodes (--val-fraction) is held
    /// out; training stops after --patience epochs without a better validation loss
    /// (0: never early). Reads only observations and actions. Writes
    /// MODEL/model.safetensors, MODEL/card.json (kind bc-gru, config, metrics, the
    /// dataset's path and manifest hash as its parent) and MODEL/curve.csv. The model
    /// works as `--policy MODEL` in generate and eval (greedy; `mpeds eval --sample`
    /// samples from its softmax). Same seed, same weights, whatever the thread count.
    ///
    /// Example:
    ///   mpeds bc train ds/spread/expert -o models/spread-bc --epochs 100
    ///   mpeds bc train ds/spread/best-40 -o models/bc-40 --update-budget 1200 --batch-episodes 32
    #[command(verbatim_doc_comment)]
    Train(TrainArgs),
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// The dataset directory to imitate.
    dir: PathBuf,
    /// Output model directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Passes over the training episodes (--patience may stop sooner).
    #[arg(long, default_value_t = Config::default().epochs)]
    epochs: usize,
    /// Train for about N updates instead of --epochs: ⌈N / updates per epoch⌉ whole
    /// epochs, so a small filtered subset trains as long as the whole dataset
    /// (--patience may still stop sooner).
    #[arg(long, value_name = "N", conflicts_with = "epochs")]
    update_budget: Option<u64>,
    /// Episodes per update (each gives one sequence per agent).
    #[arg(long, default_value_t = Config::default().batch_episodes)]
    batch_episodes: usize,
    /// Width of the encoder and the GRU.
    #[arg(long, default_value_t = Config::default().hidden)]
    hidden: usize,
    /// Widths of ReLU layers between the GRU and the logits (0: none).
    #[arg(long, value_delimiter = ',', default_value = "128")]
    head: Vec<usize>,
    /// Initial learning rate (decays linearly to a tenth over the training).
    #[arg(long, default_value_t = Config::default().lr)]
    lr: f32,
    /// Share of episodes held out for validation and early stopping.
    #[arg(long, default_value_t = Config::default().val_fraction)]
    val_fraction: f64,
    /// Epochs without a better validation loss before stopping (0: never stop early).
    #[arg(long, default_value_t = Config::default().patience)]
    patience: usize,
    /// Seed of the held-out split, the initialisation and the minibatches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: train_episodes, val_episodes,
    /// epochs, best_epoch, updates, train_loss, train_accuracy, val_loss, val_accuracy,
    /// seconds.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: BcCommand) -> anyhow::Result<()> {
    match cmd {
        BcCommand::Train(a) => train_cmd(a),
    }
}

fn train_cmd(a: TrainArgs) -> anyhow::Result<()> {
    let cfg = Config {
        epochs: a.epochs,
        updates: a.update_budget,
        batch_episodes: a.batch_episodes,
        hidden: a.hidden,
        head: a.head.iter().copied().filter(|&w| w > 0).collect(),
        lr: a.lr,
        lr_end: a.lr / 10.0,
        val_fraction: a.val_fraction,
        patience: a.patience,
        seed: a.seed,
        ..Config::default()
    };
    // Under --update-budget the number of epochs depends on the data: the first epoch's update
    // count (every epoch's) gives it.
    let bar = super::progress_bar(cfg.epochs as u64, "epochs");
    let summary = train_dataset(&a.dir, &cfg, &a.output, a.force, &mut |p| {
        super::checkpoint();
        if let Some(b) = &bar {
            if p.epoch == 1 {
                b.set_length(cfg.epochs_for(p.updates) as u64);
            }
            b.set_position(p.epoch as u64);
            b.set_message(format!(
                "val loss {:.4} acc {:.3}",
                p.val_loss, p.val_accuracy
            ));
        }
    })?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if a.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "trained BC on {} ({} train / {} val episodes, {} epochs, best {}) in {:.1} s: \
             train loss {:.4} acc {:.3}, val loss {:.4} acc {:.3}; saved {}",
            a.dir.display(),
            summary.train_episodes,
            summary.val_episodes,
            summary.epochs,
            summary.best_epoch,
            summary.seconds,
            summary.train_loss,
            summary.train_accuracy,
            summary.val_loss,
            summary.val_accuracy,
            a.output.display()
        );
    }
    Ok(())
}
