//! `mpeds query`: choose the pairs to label next (active query selection).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::active::{query_dataset, QueryConfig, Strategy};
use crate::data::Dataset;
use crate::reward::RewardModel;

/// Choose the pairs of episodes to label next, where a reward model is least sure.
///
/// Draws a candidate pool of --pool pairs of distinct episodes uniformly (default 10x
/// --n), skipping the pairs DIR's pairs.parquet already labels (in either order) and
/// repeats, scores each candidate and keeps the --n best (ties: the earlier candidate):
///   uniform       no model needed: the first --n of the pool (a uniform sample);
///   disagreement  std over the ensemble's members of P(a > b) = sigmoid(R_a - R_b)
///                 (needs `mpeds reward train --ensemble K`, K >= 2);
///   entropy       binary entropy of the members' mean P(a > b);
///   cut           aimed at `filter --ratio R`: the share of members that put a and b
///                 on opposite sides of their own top-R cut, times the ensemble's
///                 doubt of which side each falls on (needs an ensemble);
///   info-gain     the expected reduction of the ensemble's uncertainty about which
///                 episodes the top R holds (BALD on the membership; needs an ensemble).
/// The model reads observations and actions only: no true return or label is read.
/// Writes OUTPUT (Parquet: pair 0..N-1 best first, a, b episode ids, score the
/// criterion's value; the strategy, seed and the dataset's and model's hashes in its
/// metadata) through a temporary file and a rename. Then `mpeds label --queries
/// OUTPUT` (simulated) or `mpeds annotate --queries OUTPUT` (a person) asks them.
///
/// Example: mpeds query ds/div --reward-model models/rm-ens --strategy disagreement --n 500 --seed 1 -o q.parquet
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (read only).
    dir: PathBuf,
    /// The reward-model directory (mpeds reward train); not needed for uniform.
    #[arg(long, value_name = "DIR")]
    reward_model: Option<PathBuf>,
    /// How candidates are ranked (see above).
    #[arg(long)]
    strategy: Strategy,
    /// Pairs to choose.
    #[arg(long)]
    n: usize,
    /// Candidates to choose from (default: 10 x --n).
    #[arg(long)]
    pool: Option<usize>,
    /// Seed of the candidate pool.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Draw candidates among all pairs, the labelled ones too (for a first round whose
    /// labels replace the dataset's: `label --queries --force`).
    #[arg(long)]
    include_labelled: bool,
    /// The share of episodes the filter will keep, which cut and info-gain aim at
    /// (give the --ratio you will filter with).
    #[arg(long, default_value_t = 0.6)]
    ratio: f64,
    /// The queries file to write (queries.parquet).
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, strategy, queries, pool,
    /// labelled, ensemble, mean_score, pool_mean_score.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = QueryConfig {
        strategy: args.strategy,
        n: args.n,
        pool: args.pool,
        seed: args.seed,
        include_labelled: args.include_labelled,
        ratio: args.ratio,
        exclude: Vec::new(),
    };
    cfg.validate().map_err(anyhow::Error::msg)?;
    let ds = Dataset::open(&args.dir)?;
    let model = args
        .reward_model
        .as_deref()
        .map(RewardModel::load)
        .transpose()?;
    let s = query_dataset(&ds, model.as_ref(), &cfg, &args.output, args.force)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "chose {} of {} candidate pairs of {} by {} into {} (mean score {:.4}; pool {:.4}; {} labelled pairs skipped)",
            s.queries,
            s.pool,
            args.dir.display(),
            s.strategy,
            s.path,
            s.mean_score,
            s.pool_mean_score,
            s.labelled
        );
    }
    Ok(())
}
