//! `mpeds filter`: keep the episodes with the highest predicted return.

use std::collections::HashSet;
use std::path::PathBuf;

use anyhow::bail;
use clap::Args as ClapArgs;

use crate::data::filter::write_subset;
use crate::data::manifest::LineageStep;
use crate::data::returns::{kept_count, top_episodes};
use crate::data::{schema, Dataset};

/// Keep the episodes with the highest predicted return.
///
/// Keeps the round(R * N) episodes of the N with the highest pred_return (ties: the
/// lower id) and writes them as a new dataset. Steps follow their episodes; pairs
/// are kept where both episodes survive; ids are unchanged. The dataset must be
/// scored first (mpeds score). --by ranks by another numeric episode column
/// instead, e.g. --by true_return for the oracle filter.
///
/// Example: mpeds filter ds/spread/diversified --ratio 0.6 -o ds/spread/diversified-0.6
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory.
    dir: PathBuf,
    /// Share of episodes to keep, in (0, 1].
    #[arg(long)]
    ratio: f64,
    /// Output dataset directory.
    #[arg(short, long)]
    output: PathBuf,
    /// The episode column to rank by.
    #[arg(long, default_value = schema::PRED_RETURN)]
    by: String,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, episodes, steps, pairs.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.ratio > 0.0 && args.ratio <= 1.0) {
        bail!("--ratio must be in (0, 1], got {}", args.ratio);
    }
    let ds = Dataset::open(&args.dir)?;
    let n = ds.manifest.counts.episodes;
    let k = kept_count(args.ratio, n as usize);
    let keep: HashSet<u32> = top_episodes(&ds, &args.by, k)?.into_iter().collect();
    let step = LineageStep::new("filter", &super::command_line(), None, Vec::new());
    let s = write_subset(&ds, &keep, &args.output, step, args.force)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        let pairs = s.pairs.map(|p| format!(", {p} pairs")).unwrap_or_default();
        println!(
            "kept {} of {n} episodes by {} into {} ({} steps{pairs})",
            s.episodes, args.by, s.path, s.steps
        );
    }
    Ok(())
}
