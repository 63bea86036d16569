//! `mpeds report`: the experiment's eval results over seeds as the paper's Tables 2–7,
//! with intervals, an aggregate and plots.

use std::path::PathBuf;

use clap::Args as ClapArgs;

/// Collect an experiment's results into tables.md, cells.csv, aggregate.csv and SVG
/// plots (what `make quick` and `make paper` end with).
///
/// Reads RESULTS/<env>/<mix>/<ratio>/seed-<k>/{bc,bc-sample,vdn}.json (the output of
/// `mpeds eval --json`), RESULTS/<env>/<mix>/seed-<k>/rm.json (a reward model's
/// card.json) and RESULTS/<env>/anchors/{random,expert}.json (`mpeds eval --json` of
/// the uniform-random policy and of the shipped expert), for env in spread,
/// reference, tag-paper, tag; mix in diversified, mix-expert, pure-expert; ratio in
/// 1.0, 0.8, 0.6, 0.4; k any non-negative integer. A directory without seed-*
/// directories holds one seed's files directly (<ratio>/bc.json, <mix>/rm.json).
/// Missing cells are shown as "–". Both tags are compared with the paper's tag
/// tables; tag-paper (against the paper's prey) is the one counted against the paper
/// when it has results, tag (scripted evader) is then a second set beside it.
///
/// Writes RESULTS/tables.md — the paper's Tables 2–7 layout, our mean over seeds
/// ± the half-width of its 95 % Student-t interval with the paper's number beside
/// it, how many cells match or beat the paper's, and an rliable aggregate (IQM of
/// anchor-normalised scores, stratified-bootstrap intervals) —, RESULTS/cells.csv
/// (env,mix,ratio,agent,mean,ci_low,ci_high,seeds,paper), RESULTS/aggregate.csv
/// (what,env,value,ci_low,ci_high,cells) and RESULTS/<env>-bc.svg,
/// RESULTS/<env>-vdn.svg (return against the filter ratio with interval bands; the
/// paper's numbers dashed). Details: docs/report.md.
///
/// --active reads RESULTS/<env>/<teacher>/<strategy>/<labels>/seed-<k>/
/// {precision,rm,bc}.json (`make active`: teacher exact, mistake-<share> or
/// equal-<margin>; strategy uniform, disagreement, entropy, cut or info-gain;
/// precision.json the output of `mpeds inspect --precision 0.6 --json`) and
/// RESULTS/<env>/anchors/{random,expert}.json, and writes RESULTS/active.md and
/// RESULTS/active.csv (env,strategy,teacher,labels, then mean, ci_low, ci_high over
/// seeds of precision, spearman and bc_normalised, then seeds: the kept 60 %'s
/// precision against the true top 60 %, the held-out Spearman and the filtered BC's
/// anchor-normalised return), whether each strategy reaches uniform's full-budget
/// precision with half its labels (paired by seed), and
/// RESULTS/<env>-<teacher>-<measure>.svg with interval bands. Details: docs/active.md.
///
/// Example:
///   mpeds report results/quick
///   mpeds report --active results/active
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The results directory.
    results: PathBuf,
    /// A line of context for the top of tables.md (profile, wall time, ...).
    #[arg(long)]
    note: Option<String>,
    /// The active-learning results of `make active`, not the paper's tables.
    #[arg(long)]
    active: bool,
    /// Print one JSON object on stdout's last line: tables, plots (the files written).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let written = if args.active {
        crate::report::write_active(&args.results, args.note.as_deref())?
    } else {
        crate::report::write(&args.results, args.note.as_deref())?
    };
    if args.json {
        println!("{}", serde_json::to_string(&written)?);
        return Ok(());
    }
    println!(
        "wrote {} and {} plots",
        written.tables.display(),
        written.plots.len()
    );
    Ok(())
}
