//! `mpeds inspect`: what is in a dataset, per source, with polars.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args as ClapArgs;

use mpeds::data::query::{episode_column, return_stats};
use mpeds::data::{schema, Dataset};

/// Summarise a dataset per source: returns, steps, sizes.
///
/// Per source: episodes, steps and return statistics (mean, std, min, quartiles,
/// max; the mean predicted return once scored); each table's size, rows and hash;
/// and a histogram of true returns when printing to a terminal.
///
/// Example: mpeds inspect ds/spread/diversified
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory.
    dir: PathBuf,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Print the histogram even when not on a terminal.
    #[arg(long)]
    histogram: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let stats = return_stats(&ds)?;
    let m = &ds.manifest;
    if args.json {
        let v = serde_json::json!({
            "path": ds.dir.display().to_string(),
            "env": m.env.name,
            "counts": m.counts,
            "sources": stats,
            "tables": m.tables,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "{}: {} — {} episodes, {} steps",
        ds.dir.display(),
        m.env.name,
        m.counts.episodes,
        m.counts.steps
    );
    println!(
        "{:<14} {:>8} {:>9} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9}",
        "source",
        "episodes",
        "steps",
        "mean",
        "std",
        "min",
        "q25",
        "median",
        "q75",
        "max",
        "pred mean"
    );
    for s in &stats {
        let pred = s
            .pred_mean
            .map(|p| format!("{p:.3}"))
            .unwrap_or_else(|| "-".into());
        println!(
            "{:<14} {:>8} {:>9} {:>8.2} {:>7.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>9}",
            s.source,
            s.episodes,
            s.steps,
            s.mean,
            s.std,
            s.min,
            s.q25,
            s.median,
            s.q75,
            s.max,
            pred
        );
    }
    for (name, t) in &m.tables {
        println!(
            "{name:<18} {:>10.2} MB  {:>9} rows  sha256 {}…",
            t.bytes as f64 / 1e6,
            t.rows,
            &t.sha256[..12]
        );
    }
    if args.histogram || std::io::stdout().is_terminal() {
        let r = episode_column(&ds, schema::TRUE_RETURN)?;
        print_histogram(&r, 16);
    }
    Ok(())
}

fn print_histogram(values: &[f32], bins: usize) {
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !(hi > lo) {
        return;
    }
    let width = (hi - lo) / bins as f32;
    let mut counts = vec![0usize; bins];
    for &v in values {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
    }
    let top = *counts.iter().max().unwrap_or(&1);
    println!("true_return histogram:");
    for (i, &c) in counts.iter().enumerate() {
        let bar = "#".repeat((c * 50).div_ceil(top.max(1)));
        println!(
            "  [{:>8.2}, {:>8.2}) {:>7} {bar}",
            lo + i as f32 * width,
            lo + (i + 1) as f32 * width,
            c
        );
    }
}
