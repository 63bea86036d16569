//! The command line: one file per verb, each a clap-derive struct whose doc comments
//! are its help, and a `run` that calls the library.

pub mod annotate;
pub mod bc;
pub mod card;
pub mod concat;
pub mod demo;
pub mod env;
pub mod eval;
pub mod export;
pub mod filter;
pub mod generate;
pub mod import;
pub mod inspect;
pub mod label;
pub mod mix;
pub mod prey;
pub mod query;
pub mod report;
pub mod reward;
pub mod score;
pub mod vdn;
pub mod verify;

use clap::{Parser, Subcommand};

/// mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle Environment.
///
/// Datasets of multi-agent trajectories are Arrow/Parquet tables; each verb reads and
/// writes files. Start with `mpeds demo`; `make quick` runs the paper's whole experiment.
#[derive(Parser, Debug)]
#[command(name = "mpeds", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// The prey checkpoint `tag-paper` runs against (default: datasets/external/tag-paper-prey,
    /// or $MPEDS_PREY); see `mpeds prey import --help`.
    #[arg(long, global = true, value_name = "DIR")]
    pub prey: Option<std::path::PathBuf>,
}

// A verb with an Args struct: its summary here (`about`), its long help from that
// struct's doc comment. (A doc comment here would replace both and hide the long help.)
#[derive(Subcommand, Debug)]
pub enum Command {
    #[command(
        about = "Run every env with random actions: returns beside JaxMARL's, and env-steps/s"
    )]
    Demo(demo::Args),
    /// The MPE environments: list them, check them against JaxMARL, benchmark them.
    #[command(subcommand)]
    Env(env::EnvCommand),
    #[command(about = "Roll a policy out for N episodes into a new dataset")]
    Generate(generate::Args),
    #[command(about = "Mix source datasets in given proportions (the paper's Table 1 recipes)")]
    Mix(mix::Args),
    #[command(about = "Join datasets of one env (the shards of generate --shard) into one")]
    Concat(concat::Args),
    #[command(about = "Make a dataset from tables edited or written outside mpeds")]
    Import(import::Args),
    #[command(about = "Summarise a dataset per source: returns, steps, sizes")]
    Inspect(inspect::Args),
    #[command(about = "Simulate preference labels over pairs of episodes (reads true returns)")]
    Label(label::Args),
    #[command(about = "Label pairs of episodes yourself, in a browser")]
    Annotate(annotate::Args),
    /// Reward models from preferences: `reward train`.
    #[command(subcommand)]
    Reward(reward::RewardCommand),
    #[command(about = "Choose the pairs to label next (uniform, ensemble disagreement, entropy)")]
    Query(query::Args),
    #[command(about = "Fill predicted rewards and returns from a reward model")]
    Score(score::Args),
    #[command(about = "Keep the episodes with the highest predicted return")]
    Filter(filter::Args),
    /// VDN: train the behaviour policies online (`vdn train`), fine-tune offline on a learned reward (`vdn finetune`).
    #[command(subcommand)]
    Vdn(vdn::VdnCommand),
    /// Behaviour cloning: fit a recurrent policy to a dataset's actions.
    #[command(subcommand)]
    Bc(bc::BcCommand),
    #[command(about = "A policy's ground-truth test return (mean ± std over fresh episodes)")]
    Eval(eval::Args),
    /// The paper's learned tag prey: `prey import` (what `--env tag-paper` runs against).
    #[command(subcommand)]
    Prey(prey::PreyCommand),
    #[command(about = "Check a dataset's hashes and invariants")]
    Verify(verify::Args),
    #[command(about = "Export a dataset's tables as CSV, JSON Lines or Arrow IPC")]
    Export(export::Args),
    #[command(about = "Write a Hugging Face dataset card (README.md, returns.svg) into a dataset")]
    Card(card::Args),
    #[command(
        about = "Collect an experiment's eval results into the paper's Tables 2–7 and plots"
    )]
    Report(report::Args),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(dir) = cli.prey {
        mpeds::policy::prey::set_dir(dir);
    }
    match cli.command {
        Command::Prey(c) => prey::run(c),
        Command::Demo(a) => demo::run(a),
        Command::Env(c) => env::run(c),
        Command::Generate(a) => generate::run(a),
        Command::Mix(a) => mix::run(a),
        Command::Concat(a) => concat::run(a),
        Command::Import(a) => import::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Label(a) => label::run(a),
        Command::Annotate(a) => annotate::run(a),
        Command::Reward(c) => reward::run(c),
        Command::Query(a) => query::run(a),
        Command::Score(a) => score::run(a),
        Command::Filter(a) => filter::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Vdn(c) => vdn::run(c),
        Command::Report(a) => report::run(a),
        Command::Bc(c) => bc::run(c),
        Command::Verify(a) => verify::run(a),
        Command::Export(a) => export::run(a),
        Command::Card(a) => card::run(a),
    }
}

/// The command line as typed (without the program name), for the lineage.
pub fn command_line() -> Vec<String> {
    std::env::args().skip(1).collect()
}

/// A progress bar on stderr when it is a terminal; none when piped.
pub fn progress_bar(len: u64, what: &str) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template(&format!(
        "{{bar:40}} {{pos}}/{{len}} {what} {{per_sec}} eta {{eta}}"
    ))
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    Some(bar)
}
