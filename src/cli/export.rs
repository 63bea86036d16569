//! `mpeds export`: a dataset's tables as CSV, JSON Lines or Arrow IPC.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use mpeds::data::export::{export, Format};
use mpeds::data::Dataset;

/// Export a dataset's tables as CSV, JSON Lines or Arrow IPC.
///
/// Every table goes into the directory OUT, one file per table. csv flattens list
/// columns into one column per element (obs_AGENT_K, action_AGENT); jsonl keeps
/// them as arrays; arrow writes Arrow IPC files (pyarrow.ipc.open_file,
/// polars.read_ipc).
///
/// Example: mpeds export --format csv ds/spread/trivial -o out/spread-trivial-csv
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// csv, jsonl or arrow.
    #[arg(long)]
    format: Format,
    /// The dataset directory.
    dir: PathBuf,
    /// Output directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let files = export(&ds, args.format, &args.output, args.force)?;
    println!(
        "exported {} to {}: {}",
        args.dir.display(),
        args.output.display(),
        files.join(", ")
    );
    Ok(())
}
