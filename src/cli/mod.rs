//! The command line: one file per verb, each a clap-derive struct whose doc comments
//! are its help, and a `run` that calls the library. It lives in the library (the
//! binary only parses and prints errors) so that docs/cli.md is generated from it
//! ([`markdown`]) and other front ends can run verbs in process.
//!
//! The grammar every verb follows: the dataset is the positional `DIR` (several:
//! `DIR...`); a new output is `-o/--output` and `--force` replaces it; randomness is
//! `--seed`; a reward-model directory is `--reward-model`; a policy is `--policy`;
//! `--json` prints one JSON object on stdout's last line; an on/off setting is
//! `--x/--no-x` (the last one given wins); options for experiments rather than
//! everyday use are under the "Advanced" heading of `--help`.

mod markdown;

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

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::env::EnvKind;

pub use markdown::markdown;

/// mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle Environment.
///
/// Datasets of multi-agent trajectories are Arrow/Parquet tables; each verb reads and
/// writes files. Start with `mpeds demo`; `make quick` runs the paper's whole experiment.
#[derive(Parser, Debug)]
#[command(name = "mpeds", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// `--prey`, on the verbs that run an env (tag-paper needs the prey to step).
#[derive(clap::Args, Debug, Default)]
pub struct PreyArg {
    /// The prey checkpoint `--env tag-paper` runs against (default: $MPEDS_PREY, else
    /// datasets/external/tag-paper-prey); see `mpeds prey import --help`.
    #[arg(long, value_name = "DIR", help_heading = "Environment")]
    prey: Option<PathBuf>,
}

impl PreyArg {
    /// Makes `--prey` the directory the prey is loaded from, if given.
    pub fn apply(&self) {
        if let Some(dir) = &self.prey {
            crate::policy::prey::set_dir(dir.clone());
        }
    }
}

/// The env names for `--env`: parsed by [`EnvKind`]'s `FromStr` (JaxMARL's names are
/// accepted too), listed from [`EnvKind::ALL`] in help and completions. A parser
/// rather than a `ValueEnum`, so names with parameters can be added later.
#[derive(Clone, Debug)]
pub struct EnvParser;

impl clap::builder::TypedValueParser for EnvParser {
    type Value = EnvKind;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<EnvKind, clap::Error> {
        let invalid = |what: &str| {
            let mut e = clap::Error::new(clap::error::ErrorKind::InvalidValue).with_cmd(cmd);
            if let Some(arg) = arg {
                e.insert(
                    clap::error::ContextKind::InvalidArg,
                    clap::error::ContextValue::String(arg.to_string()),
                );
            }
            e.insert(
                clap::error::ContextKind::InvalidValue,
                clap::error::ContextValue::String(what.to_string()),
            );
            e.insert(
                clap::error::ContextKind::ValidValue,
                clap::error::ContextValue::Strings(
                    EnvKind::ALL.iter().map(|k| k.name().to_string()).collect(),
                ),
            );
            e
        };
        let s = value
            .to_str()
            .ok_or_else(|| invalid(&value.to_string_lossy()))?;
        s.parse().map_err(|_: String| invalid(s))
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            EnvKind::ALL
                .iter()
                .map(|k| clap::builder::PossibleValue::new(k.name())),
        ))
    }
}

impl clap::builder::ValueParserFactory for EnvKind {
    type Parser = EnvParser;
    fn value_parser() -> EnvParser {
        EnvParser
    }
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
