//! `mpeds card`: a Hugging Face dataset card (README.md and returns.svg) for a dataset.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::card::{write_card, CardConfig, DEFAULT_LICENSE};
use crate::data::Dataset;

/// Write a Hugging Face dataset card into a dataset: README.md and returns.svg.
///
/// DIR/README.md starts with YAML front matter: the license, tags (multi-agent,
/// offline RL, RLHF, MPE, JaxMARL, the env) and one `configs` entry per Parquet
/// table (steps, the default; episodes; pairs once labelled), so that
/// `datasets.load_dataset(DIR, "steps")` loads it. The body gives the env and its
/// JaxMARL id, the agents, the action and observation spaces, the lineage (every
/// verb with its arguments and seed), episodes, transitions and return
/// mean ± std / min / max per source and overall (as `mpeds inspect`), the joint
/// state–action coverage (OG-MARL's joint SACo: unique (joint observation rounded
/// to 4 decimals, joint action) pairs / transitions), the files and their hashes,
/// and the columns. DIR/returns.svg, embedded in the card, is a histogram of the
/// episode return per source.
///
/// The same dataset gives the same bytes; the manifest and the tables are left as
/// they are (rerun after `label` or `score`). A README.md or returns.svg that
/// `mpeds card` did not write is kept unless --force.
///
/// Example: mpeds card ds/spread/diversified --license cc-by-4.0
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (README.md and returns.svg are written into it).
    dir: PathBuf,
    /// The card's license: a Hub license identifier (mit, apache-2.0, cc-by-4.0, ...);
    /// "other" means none chosen.
    #[arg(long, default_value = DEFAULT_LICENSE)]
    license: String,
    /// Replace a README.md or returns.svg that mpeds card did not write.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: readme, plot, episodes, transitions,
    /// coverage, saco, sources.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let cfg = CardConfig {
        license: args.license,
        force: args.force,
    };
    let s = write_card(&ds, &cfg)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "wrote {} and {}: {} episodes, {} transitions, joint SACo {:.4} ({} unique pairs)",
            s.readme, s.plot, s.episodes, s.transitions, s.saco, s.coverage.unique
        );
    }
    Ok(())
}
