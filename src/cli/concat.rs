//! `mpeds concat`: join datasets of one env (the shards of `generate --shard`) into one.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::concat::{concat, ConcatConfig};

/// Join datasets of one env into one, in the order given.
///
/// Made for the parts of one `generate --shard I/N` run (same --env, --policy,
/// --episodes and --seed on every worker): their global episode ids are kept and the
/// joined steps.parquet and episodes.parquet are byte-identical to those of the
/// unsharded `generate`; the manifest's lineage names each shard by its manifest's
/// hash. Other datasets of one env join too: when their episode ids do not follow
/// each other they are renumbered 0.. in order (each episode keeps its source).
/// Datasets with preference pairs are refused (label the joined dataset instead).
///
/// The shard directories are also one table as they are, for tools that read a glob:
/// DuckDB `SELECT * FROM read_parquet('shards/*/steps.parquet')`, polars
/// `pl.scan_parquet('shards/*/steps.parquet')`, Spark `spark.read.parquet('shards/*/steps.parquet')`.
///
/// Example:
///   for i in 0 1 2 3; do
///     mpeds generate --env spread --policy datasets/policies/spread/expert --episodes 38400 \
///       --seed 11 --shard $i/4 -o shards/$i
///   done
///   mpeds concat shards/0 shards/1 shards/2 shards/3 -o ds/spread/expert
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The datasets to join, in order.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Output dataset directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, env, inputs, episodes, steps, ids_kept.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = ConcatConfig {
        inputs: args.dirs,
        args: super::command_line(),
        force: args.force,
    };
    let s = concat(&args.output, &cfg)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "joined {} datasets of {} into {}: {} episodes, {} steps ({})",
            s.inputs,
            s.env,
            s.path,
            s.episodes,
            s.steps,
            if s.ids_kept {
                "episode ids kept"
            } else {
                "episodes renumbered 0.. in order"
            }
        );
    }
    Ok(())
}
