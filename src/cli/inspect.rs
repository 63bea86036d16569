//! `mpeds inspect`: what is in a dataset, per source, with polars.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::annotations::label_stats;
use crate::data::quality::QualityReport;
use crate::data::returns::{episode_column, kept_precision, return_stats};
use crate::data::{parquet_rows, schema, Dataset, TableState, PAIRS_FILE};

/// Summarise a dataset per source: returns, steps, sizes.
///
/// Per source: episodes, steps and return statistics (mean, std, min, quartiles,
/// max; the mean predicted return once scored); each table's size, rows and hash;
/// and a histogram of true returns when printing to a terminal. A table whose bytes
/// are not the ones the manifest lists (edited outside mpeds) is flagged, with its
/// real row count; `mpeds import --from` adopts it. A labelled dataset also shows its
/// labels per annotator ("simulated" for `mpeds label`): labels, ties, skips, the
/// share that agree with the true returns, and how often two annotators agree on the
/// pairs both labelled. A dataset with journals (`mpeds annotate`) also shows, from
/// the journals alone, each annotator's answers, accuracy on gold pairs (with a gold
/// set), Cohen's κ and raw agreement with the others on shared pairs, median answer
/// time and tie and skip rates, and the team's Fleiss' κ.
///
/// --precision R asks one question instead, of a scored dataset: how many of the
/// episodes `filter --ratio R` keeps (the top round(R·n) by pred_return) are among
/// the truly best as many (by true_return; ties to the lower id, as the filter
/// breaks them). A measurement for people and reports (`make active`): no trainer
/// or `mpeds query` reads it.
///
/// Example: mpeds inspect ds/spread/diversified
///          mpeds inspect ds/spread/diversified --precision 0.6 --json
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory.
    dir: PathBuf,
    /// Print one JSON object on stdout's last line: path, env, counts, sources,
    /// tables, table_states, table_rows, labels, journals (instead of tables); with
    /// --precision: ratio, episodes, kept, in_true_top, precision.
    #[arg(long)]
    json: bool,
    /// Only the precision of `filter --ratio R`'s kept episodes against the true top
    /// of the same count (needs `mpeds score` first).
    #[arg(long, value_name = "R")]
    precision: Option<f64>,
    /// Print the histogram even when not on a terminal.
    #[arg(long)]
    histogram: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(ratio) = args.precision {
        if !(ratio > 0.0 && ratio <= 1.0) {
            anyhow::bail!("--precision must be in (0, 1], got {ratio}");
        }
        let p = kept_precision(&Dataset::open(&args.dir)?, ratio)?;
        if args.json {
            println!("{}", serde_json::to_string(&p)?);
        } else {
            println!(
                "{}: filter --ratio {ratio} keeps {} of {} episodes by pred_return; {} of them are in the true top {}: precision {:.4}",
                args.dir.display(),
                p.kept,
                p.episodes,
                p.in_true_top,
                p.kept,
                p.precision
            );
        }
        return Ok(());
    }
    let ds = Dataset::open_edited(&args.dir)?;
    let m = &ds.manifest;
    let mut names: Vec<String> = m.tables.keys().cloned().collect();
    if !names.iter().any(|n| n == PAIRS_FILE) && ds.path(PAIRS_FILE).is_file() {
        names.push(PAIRS_FILE.to_string());
    }
    let mut states = std::collections::BTreeMap::new();
    let mut rows = std::collections::BTreeMap::new();
    for name in &names {
        let state = ds.table_state(name)?;
        if state != TableState::Missing {
            rows.insert(name.clone(), parquet_rows(&ds.path(name))?);
        }
        states.insert(name.clone(), state);
    }
    let edited: Vec<&String> = states
        .iter()
        .filter(|(_, s)| **s != TableState::Matches)
        .map(|(n, _)| n)
        .collect();
    let stats = return_stats(&ds)?;
    let labels = if states
        .get(PAIRS_FILE)
        .is_some_and(|s| *s != TableState::Missing)
    {
        Some(label_stats(&ds)?)
    } else {
        None
    };
    let journals = QualityReport::of_dataset(&ds.dir)?;
    if args.json {
        let v = serde_json::json!({
            "path": ds.dir.display().to_string(),
            "env": m.env.name,
            "counts": m.counts,
            "sources": stats,
            "tables": m.tables,
            "table_states": states,
            "table_rows": rows,
            "labels": labels,
            "journals": journals,
        });
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    println!(
        "{}: {} — {} episodes, {} steps{}",
        ds.dir.display(),
        m.env.name,
        m.counts.episodes,
        m.counts.steps,
        if edited.is_empty() {
            ""
        } else {
            " (the manifest's counts)"
        }
    );
    for name in &edited {
        let what = match states[*name] {
            TableState::Differs => "changed since the manifest was written",
            TableState::Unlisted => "not listed in the manifest",
            _ => "listed in the manifest but missing",
        };
        println!(
            "warning: {name} {what}; verbs refuse it until `mpeds import --from {} -o NEW` adopts it",
            ds.dir.display()
        );
    }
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
    for name in &names {
        let info = m.tables.get(name);
        let bytes = std::fs::metadata(ds.path(name))
            .map(|f| f.len())
            .unwrap_or(0);
        let hash = info
            .map(|t| format!("sha256 {}…", t.sha256.get(..12).unwrap_or(&t.sha256)))
            .unwrap_or_default();
        let state = match states[name] {
            TableState::Matches => "",
            TableState::Differs => "  EDITED",
            TableState::Unlisted => "  UNLISTED",
            TableState::Missing => "  MISSING",
        };
        println!(
            "{name:<18} {:>10.2} MB  {:>9} rows  {hash}{state}",
            bytes as f64 / 1e6,
            rows.get(name).copied().unwrap_or(0),
        );
    }
    if let Some(labels) = &labels {
        println!(
            "{:<14} {:>8} {:>6} {:>6} {:>14}",
            "labelled by", "labels", "ties", "skips", "agree w/ truth"
        );
        for a in &labels.annotators {
            let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
            println!(
                "{:<14} {:>8} {:>6} {:>6} {:>14}",
                a.annotator,
                a.labels,
                a.ties,
                opt(a.skips.map(|k| k.to_string())),
                opt(a
                    .agrees_with_true_return
                    .map(|v| format!("{:.1}%", 100.0 * v))),
            );
        }
        for g in &labels.agreement {
            println!(
                "{} and {} agree on {:.1}% of the {} pairs both labelled",
                g.first,
                g.second,
                100.0 * g.agreement,
                g.shared_pairs
            );
        }
    }
    if let Some(q) = &journals {
        print_journals(q);
    }
    if args.histogram || std::io::stdout().is_terminal() {
        let r = episode_column(&ds, schema::TRUE_RETURN)?;
        print_histogram(&r, 16);
    }
    Ok(())
}

fn print_journals(q: &QualityReport) {
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or_else(|| "-".into(), f);
    println!(
        "{:<14} {:>8} {:>9} {:>7} {:>7} {:>9} {:>6} {:>6}",
        "journal", "answers", "gold acc", "kappa", "agree", "median s", "ties", "skips"
    );
    for a in &q.annotators {
        println!(
            "{:<14} {:>8} {:>9} {:>7} {:>7} {:>9} {:>6} {:>6}",
            a.annotator,
            a.answers,
            opt(a.gold_accuracy, &|v| format!("{:.1}%", 100.0 * v)),
            opt(a.kappa, &|v| format!("{v:.3}")),
            opt(a.agreement, &|v| format!("{:.1}%", 100.0 * v)),
            opt(a.median_answer_ms, &|v| format!("{:.1}", v / 1000.0)),
            format!("{:.1}%", 100.0 * a.tie_rate),
            format!("{:.1}%", 100.0 * a.skip_rate),
        );
    }
    if let Some(k) = q.team.fleiss_kappa {
        println!(
            "Fleiss' kappa {k:.3} over the {} pairs answered by two or more",
            q.team.pairs_rated_twice
        );
    }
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
