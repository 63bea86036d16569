//! `mpeds verify`: recompute hashes and check a dataset's invariants.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::{verify::verify, Dataset};

/// Check a dataset's hashes and invariants.
///
/// Table hashes against the manifest, schemas, episode ids unique, t = 0..25 in
/// order without gaps, 26 steps per episode, every step row in an episode, actions
/// in range, and sum of true_reward = true_return per episode.
///
/// Example: mpeds verify ds/spread/diversified
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Dataset directories.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Print one JSON object on stdout's last line: datasets, a list of {path, env,
    /// episodes, steps, pairs, tables_checked}, one per DIR.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut reports = Vec::new();
    for dir in &args.dirs {
        let r = verify(&Dataset::open(dir)?)?;
        if !args.json {
            let pairs = r.pairs.map(|p| format!(", {p} pairs")).unwrap_or_default();
            println!(
                "{}: ok ({}, {} episodes, {} steps{pairs}; hashes match)",
                r.path, r.env, r.episodes, r.steps
            );
        }
        reports.push(r);
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&serde_json::json!({ "datasets": reports }))?
        );
    }
    Ok(())
}
