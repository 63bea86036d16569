//! `mpeds export`: a dataset's tables as CSV, JSON Lines or Arrow IPC.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::export::{export, Format};
use crate::data::Dataset;

/// Export a dataset's tables as CSV, JSON Lines or Arrow IPC.
///
/// Every table goes into the directory OUT, one file per table. csv flattens list
/// columns into one column per element (obs_AGENT_K, action_AGENT); jsonl keeps
/// them as arrays; arrow writes Arrow IPC files (pyarrow.ipc.open_file,
/// polars.read_ipc).
///
/// Example: mpeds export ds/spread/trivial --format csv -o out/spread-trivial-csv
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory.
    dir: PathBuf,
    /// csv: one column per list element; jsonl: lists as arrays; arrow: Arrow IPC files.
    #[arg(long)]
    format: Format,
    /// Output directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, output, format, files.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let ds = Dataset::open(&args.dir)?;
    let files = export(&ds, args.format, &args.output, args.force)?;
    if args.json {
        let v = serde_json::json!({
            "path": args.dir.display().to_string(),
            "output": args.output.display().to_string(),
            "format": args.format.to_string(),
            "files": files,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "exported {} to {}: {}",
        args.dir.display(),
        args.output.display(),
        files.join(", ")
    );
    Ok(())
}
