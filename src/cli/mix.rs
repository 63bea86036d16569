//! `mpeds mix`: combine source datasets in the paper's (or your) proportions.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args as ClapArgs;

use crate::data::mix::{mix, MixConfig, Recipe};

/// Mix source datasets in given proportions (the paper's Table 1 recipes).
///
/// Sources are NAME=DIR. The proportions come from a recipe (the paper's Table 1,
/// kept in datasets/recipes/: diversified = expert:unilateral:rookie:trivial 1:1:1:1,
/// mix-expert = expert:trivial 3:1, pure-expert = expert only, mix-unilateral =
/// expert:unilateral:trivial 2:1:1) or from --ratios. Per-source episode counts are
/// exact (largest-remainder rounding), episodes are drawn without replacement, and
/// the new dataset numbers them 0..N-1, keeping each one's source and original id.
///
/// Example:
///   mpeds mix --recipe diversified --total 38400 --seed 0 -o ds/spread/diversified \
///       expert=ds/spread/expert unilateral=ds/spread/unilateral \
///       rookie=ds/spread/rookie trivial=ds/spread/trivial
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// Source datasets, NAME=DIR.
    #[arg(required = true, value_name = "NAME=DIR")]
    sources: Vec<String>,
    /// A shipped recipe (datasets/recipes/).
    #[arg(long, conflicts_with = "ratios",
          value_parser = clap::builder::PossibleValuesParser::new(crate::data::mix::RECIPES.iter().map(|r| r.0)))]
    recipe: Option<String>,
    /// Custom proportions, e.g. expert=3,trivial=1.
    #[arg(long)]
    ratios: Option<String>,
    /// Episodes in the mix.
    #[arg(long)]
    total: u64,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output dataset directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, env, episodes, composition.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let recipe = match (&args.recipe, &args.ratios) {
        (Some(r), None) => Recipe::named(r).map_err(anyhow::Error::msg)?,
        (None, Some(r)) => Recipe::from_ratios(r)
            .map_err(anyhow::Error::msg)
            .context("--ratios")?,
        _ => bail!("give --recipe NAME or --ratios NAME=W,..."),
    };
    let mut sources = Vec::new();
    for s in &args.sources {
        let (name, dir) = s
            .split_once('=')
            .with_context(|| format!("source '{s}' is not NAME=DIR"))?;
        if sources.iter().any(|(n, _): &(String, PathBuf)| n == name) {
            bail!("source '{name}' is given twice");
        }
        sources.push((name.to_string(), PathBuf::from(dir)));
    }
    let cfg = MixConfig {
        recipe,
        sources,
        total: args.total,
        seed: args.seed,
        args: super::command_line(),
        force: args.force,
    };
    let s = mix(&args.output, &cfg)?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        let parts: Vec<String> = s
            .composition
            .iter()
            .map(|(n, k)| format!("{n} {k}"))
            .collect();
        println!(
            "mixed {} episodes of {} into {}: {}",
            s.episodes,
            s.env,
            s.path,
            parts.join(", ")
        );
    }
    Ok(())
}
