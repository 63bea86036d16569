//! `mpeds import`: tables from outside mpeds become a canonical dataset.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args as ClapArgs;

use crate::data::import::{from_edited, from_files, ForeignFiles, ImportSummary};
use crate::env::{EnvKind, SpecFile};

/// Make a dataset from tables written outside mpeds.
///
/// --from DIR adopts a dataset whose tables were edited with polars, pyarrow, DuckDB
/// or Spark (rows filtered, columns added, rewritten with other types or codecs):
/// episodes present in both the episodes and the steps table are kept, pairs whose
/// two episodes survive are kept, columns outside schemas/ are dropped (listed in
/// the summary), and a new manifest records an `import` step with the sha256 of
/// every file read and of the old manifest.
///
/// --env ENV --steps FILE builds a dataset from trajectories made by other code, with
/// the minimal columns of schemas/import.md (episode, t, obs, action, and
/// true_agent_reward or true_reward; final_obs from --episodes or a next_obs
/// column): the episodes table (length, returns, source) is derived.
///
/// --spec SPEC.json --steps FILE does the same for an env mpeds does not simulate
/// (MPE2, a JaxMARL scenario, your own game): the spec names the agents, each one's
/// observation width and action count, the horizon and the team-return rule
/// (docs/environments.md). Every verb that does not simulate runs on the result.
///
/// Any Parquet codec and column types (List or FixedSizeList, any integer width,
/// Utf8 or LargeUtf8) are read; what does not fit is refused with column and row.
///
/// Examples:
///   mpeds import --from ds/spread/edited -o ds/spread/adopted
///   mpeds import --env spread --steps rollouts.parquet --source jaxmarl-ippo -o ds/spread/ippo
///   mpeds import --spec facmac.json --steps steps.parquet --episodes eps.parquet -o ds/facmac
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// A dataset directory (with its old manifest.json) whose tables were edited.
    #[arg(long, conflicts_with_all = ["env", "spec", "steps", "episodes", "pairs", "source"])]
    from: Option<PathBuf>,
    /// The env of trajectories from other code, one of mpeds' own.
    #[arg(long, requires = "steps", conflicts_with = "spec")]
    env: Option<EnvKind>,
    /// A foreign env's spec (JSON: name, agents, obs_dims, actions, horizon, and
    /// optionally team, relative_positions, origin, summary), for trajectories of an
    /// env mpeds does not simulate.
    #[arg(long, requires = "steps")]
    spec: Option<PathBuf>,
    /// Steps from other code: one row per (episode, t) (schemas/import.md).
    #[arg(long)]
    steps: Option<PathBuf>,
    /// Optional episodes from other code: episode, final_obs, source, policy, seed.
    #[arg(long, requires = "steps")]
    episodes: Option<PathBuf>,
    /// Optional preference pairs over those episodes: a, b, y (1 if a is preferred).
    #[arg(long, requires = "steps")]
    pairs: Option<PathBuf>,
    /// The `source` of episodes whose episodes file gives none.
    #[arg(long, default_value = "imported", requires = "steps")]
    source: String,
    /// Output dataset directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, env, episodes, steps, pairs,
    /// dropped_episodes, dropped_step_rows, dropped_pairs, dropped_columns.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cmd = super::command_line();
    let spec = match (args.env, &args.spec) {
        (Some(env), _) => Some(env.scenario().spec().clone()),
        (None, Some(path)) => Some(SpecFile::read(path).map_err(anyhow::Error::msg)?),
        (None, None) => None,
    };
    let s: ImportSummary = match (&args.from, spec, &args.steps) {
        (Some(dir), _, _) => from_edited(dir, &args.output, &cmd, args.force)?,
        (None, Some(spec), Some(steps)) => {
            let files = ForeignFiles {
                spec,
                steps: steps.clone(),
                episodes: args.episodes.clone(),
                pairs: args.pairs.clone(),
                source: args.source.clone(),
            };
            from_files(&files, &args.output, &cmd, args.force)?
        }
        _ => bail!("give --from DIR (an edited dataset), or --env ENV or --spec SPEC.json with --steps FILE (trajectories from other code)"),
    };
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(());
    }
    let pairs = s.pairs.map(|p| format!(", {p} pairs")).unwrap_or_default();
    println!(
        "imported {} episodes ({} steps{pairs}) of {} into {}",
        s.episodes, s.steps, s.env, s.path
    );
    let mut dropped = Vec::new();
    if s.dropped_episodes > 0 {
        dropped.push(format!("{} episodes without steps", s.dropped_episodes));
    }
    if s.dropped_step_rows > 0 {
        dropped.push(format!(
            "{} step rows of unlisted episodes",
            s.dropped_step_rows
        ));
    }
    if s.dropped_pairs > 0 {
        dropped.push(format!("{} pairs with a dropped episode", s.dropped_pairs));
    }
    if !s.dropped_columns.is_empty() {
        dropped.push(format!(
            "columns not in schemas/: {}",
            s.dropped_columns.join(", ")
        ));
    }
    if !dropped.is_empty() {
        println!("dropped: {}", dropped.join("; "));
    }
    Ok(())
}
