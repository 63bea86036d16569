//! `mpeds label`: simulate preference labels over pairs of episodes.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::label::{label, LabelConfig, Teacher};
use crate::data::Dataset;
use crate::prefs::Normalize;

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
/// --queries FILE labels exactly the pairs of a queries file (`mpeds query`, or any
/// Parquet with columns pair, a, b) instead of drawing; --append adds the new labels
/// to the existing pairs (active-learning rounds). An imperfect teacher like B-Pref's:
/// --mistake flips that share of labels; pairs whose normalised returns differ by less
/// than --equal-margin are labelled a tie (y = 0.5), by less than --skip-margin are
/// skipped (counted in the manifest, no label).
///
/// Example: mpeds label ds/spread/diversified --pairs-per-episode 10 --steepness 5 --seed 0
///          mpeds label ds/spread/diversified --queries round2.parquet --append --seed 2
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (modified in place: pairs.parquet and manifest.json).
    dir: PathBuf,
    /// Pairs drawn per episode (the paper: 10x as many pairs as trajectories).
    #[arg(long, default_value_t = 10, conflicts_with = "queries")]
    pairs_per_episode: u32,
    /// Label the pairs of this queries file (columns pair, a, b) instead of drawing.
    #[arg(long, value_name = "FILE")]
    queries: Option<PathBuf>,
    /// How sharply the preference follows the return difference.
    #[arg(long, default_value_t = 5.0)]
    steepness: f64,
    /// How true returns are normalised before the sigmoid (zscore: the paper's
    /// "standardised"; range: the reference code's R / (max - min)).
    #[arg(long, default_value = "zscore")]
    normalize: Normalize,
    /// Seed of the pair draws and the labels.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// One label per agent from each agent's own return.
    #[arg(long)]
    per_agent: bool,
    /// Share of labels the teacher gets wrong (flipped), in [0, 1].
    #[arg(long, default_value_t = 0.0, value_name = "EPS")]
    mistake: f64,
    /// Normalised returns closer than this: a tie (y = 0.5).
    #[arg(long, default_value_t = 0.0, value_name = "DELTA")]
    equal_margin: f64,
    /// Normalised returns closer than this: skipped (no label).
    #[arg(long, default_value_t = 0.0, value_name = "KAPPA")]
    skip_margin: f64,
    /// Replace existing pairs.
    #[arg(long, conflicts_with = "append")]
    force: bool,
    /// Add to existing pairs.
    #[arg(long)]
    append: bool,
    /// Print one JSON object on stdout's last line: path, pairs, rows, total_rows, ties,
    /// skipped, agreement_with_true_order.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let cfg = LabelConfig {
        pairs_per_episode: args.pairs_per_episode,
        queries: args.queries,
        steepness: args.steepness,
        normalize: args.normalize,
        seed: args.seed,
        per_agent: args.per_agent,
        teacher: Teacher {
            mistake: args.mistake,
            equal_margin: args.equal_margin,
            skip_margin: args.skip_margin,
        },
        args: super::command_line(),
        force: args.force,
        append: args.append,
    };
    let s = label(&ds, &cfg)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        let extra = match (s.ties, s.skipped) {
            (0, 0) => String::new(),
            (t, k) => format!(" ({t} ties, {k} skipped)"),
        };
        println!(
            "labelled {} pairs ({} rows{extra}) into {}: {:.1}% agree with the true return order",
            s.pairs,
            s.rows,
            s.path,
            100.0 * s.agreement_with_true_order
        );
        if s.total_rows != s.rows {
            println!("pairs.parquet now holds {} rows", s.total_rows);
        }
    }
    Ok(())
}
