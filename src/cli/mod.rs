//! The command line: one file per verb, each a clap-derive struct whose doc comments
//! are its help, and a `run` that calls the library.

pub mod demo;
pub mod env;

use clap::{Parser, Subcommand};

/// mpeds: offline multi-agent RL from human feedback on the Multi-Agent Particle Environment.
///
/// Datasets of multi-agent trajectories are Arrow/Parquet tables; each verb reads and
/// writes files. Start with `mpeds demo`, then `mpeds env list`.
#[derive(Parser, Debug)]
#[command(name = "mpeds", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run every env with random actions: returns beside JaxMARL's, and env-steps/s.
    Demo(demo::Args),
    /// The MPE environments: list them, check them against JaxMARL, benchmark them.
    #[command(subcommand)]
    Env(env::EnvCommand),
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Env(c) => env::run(c),
    }
}
