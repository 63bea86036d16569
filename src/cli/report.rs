//! `mpeds report`: the experiment's eval results as the paper's Tables 2–7, with plots.

use std::path::PathBuf;

use clap::Args as ClapArgs;

/// Collect an experiment's results into tables.md and SVG plots (what `make quick`
/// and `make paper` end with).
///
/// Reads RESULTS/<env>/<mix>/<ratio>/{bc,bc-sample,vdn}.json (the output of
/// `mpeds eval --json`) and RESULTS/<env>/<mix>/rm.json (a reward model's card.json),
/// for env in spread, reference, tag; mix in diversified, mix-expert, pure-expert;
/// ratio in 1.0, 0.8, 0.6, 0.4. Missing cells are shown as "–". Writes
/// RESULTS/tables.md — the paper's Tables 2–7 layout, our number with the paper's
/// beside it — and RESULTS/<env>-bc.svg, RESULTS/<env>-vdn.svg (return against the
/// filter ratio; the paper's numbers dashed).
///
/// Example:
///   mpeds report results/quick
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The results directory.
    results: PathBuf,
    /// A line of context for the top of tables.md (profile, wall time, ...).
    #[arg(long)]
    note: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let written = mpeds::report::write(&args.results, args.note.as_deref())?;
    println!(
        "wrote {} and {} plots",
        written.tables.display(),
        written.plots.len()
    );
    Ok(())
}
