//! `mpeds label`: simulate preference labels over pairs of episodes.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use mpeds::data::label::{label, LabelConfig};
use mpeds::data::Dataset;
use mpeds::prefs::Normalize;

/// Simulate preference labels over pairs of episodes (reads true returns).
///
/// The simulated human feedback, and the only verb that reads ground truth: it
/// plays the human, using the episodes' true returns. Pairs (a, b) of distinct
/// episodes are drawn uniformly,
/// P(a preferred) = sigmoid(steepness * (z(R_a) - z(R_b))) with z the chosen
/// normalisation of the true returns over the dataset (zscore = the paper's
/// "standardised"; range = the reference code's R / (max - min)), and the label
/// y ~ Bernoulli(P). Writes pairs.parquet into the dataset and records the step in
/// its manifest. --per-agent labels each pair once per agent from that agent's own
/// return (the paper's general-sum extension).
///
/// Example: mpeds label ds/spread/diversified --pairs-per-episode 10 --steepness 5 --seed 0
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (modified in place: pairs.parquet and manifest.json).
    dir: PathBuf,
    /// Pairs drawn per episode (the paper: 10x as many pairs as trajectories).
    #[arg(long, default_value_t = 10)]
    pairs_per_episode: u32,
    /// How sharply the preference follows the return difference.
    #[arg(long, default_value_t = 5.0)]
    steepness: f64,
    /// zscore or range.
    #[arg(long, default_value = "zscore")]
    normalize: Normalize,
    /// Seed of the pair draws and the labels.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One label per agent from each agent's own return.
    #[arg(long)]
    per_agent: bool,
    /// Replace existing pairs.
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let cfg = LabelConfig {
        pairs_per_episode: args.pairs_per_episode,
        steepness: args.steepness,
        normalize: args.normalize,
        seed: args.seed,
        per_agent: args.per_agent,
        args: super::command_line(),
        force: args.force,
    };
    let s = label(&ds, &cfg)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "labelled {} pairs ({} rows) into {}: {:.1}% agree with the true return order",
            s.pairs,
            s.rows,
            s.path,
            100.0 * s.agreement_with_true_order
        );
    }
    Ok(())
}
