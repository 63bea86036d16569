//! `mpeds score`: fill a dataset's predicted rewards and returns from a reward model.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::data::Dataset;
use crate::reward::RewardModel;

/// Fill pred_reward (per step) and pred_return (per episode) from a reward model.
///
/// pred_reward is the model's reward for the step, summed over agents for a
/// per-agent model; pred_return is its sum over the episode. steps.parquet and
/// episodes.parquet are rewritten in place (temporary files, then renamed; the
/// manifest last), and the manifest's lineage records a `score` step with the
/// model's path and weights hash. Then `mpeds filter --ratio R` keeps the best.
///
/// Example: mpeds score --reward-model models/spread-div-rm ds/spread/diversified
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (modified in place).
    dir: PathBuf,
    /// The reward-model directory (mpeds reward train).
    #[arg(long, value_name = "DIR")]
    reward_model: PathBuf,
    /// Print one JSON object on stdout's last line: path, episodes, steps, mean_pred_return.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let model = RewardModel::load(&args.reward_model)?;
    let ds = Dataset::open(&args.dir)?;
    let s = model.score_dataset(&ds, &super::command_line())?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!(
            "scored {} episodes ({} steps) of {} with {}: mean predicted return {:.3}",
            s.episodes,
            s.steps,
            s.path,
            args.reward_model.display(),
            s.mean_pred_return
        );
    }
    Ok(())
}
