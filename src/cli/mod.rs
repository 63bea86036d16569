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
    /// Makes `--prey` the directory the prey is loaded from (without it: $MPEDS_PREY
    /// or the default, never an earlier in-process run's `--prey`).
    pub fn apply(&self) {
        crate::policy::prey::set_dir(self.prey.clone());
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
            e.insert(
                clap::error::ContextKind::Suggested,
                clap::error::ContextValue::StyledStrs(vec![
                    "an env mpeds does not simulate runs from Python (mpeds.record, mpeds.evaluate); its datasets come in with `mpeds import --spec`".into(),
                ]),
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

thread_local! {
    /// The arguments [`main`] is running (without the program name).
    static COMMAND_LINE: std::cell::RefCell<Vec<String>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The command line as typed (without the program name), for the lineage: the
/// arguments given to [`main`], not the process's (a Python caller's argv is not
/// the verb's).
pub fn command_line() -> Vec<String> {
    COMMAND_LINE.with(|c| c.borrow().clone())
}

/// Runs one command line (without the program name) as the `mpeds` binary does and
/// returns its exit code: 0; 1 when the verb failed, with one line on stderr; 2 for a
/// usage error, folded onto one line. `--help` and `--version` print and return 0.
/// Nothing here ends the process, so other front ends (the Python package) run verbs
/// in process.
pub fn main<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let args: Vec<std::ffi::OsString> = args.into_iter().map(Into::into).collect();
    let started = std::time::SystemTime::now();
    let parsed = Cli::try_parse_from(std::iter::once("mpeds".into()).chain(args.iter().cloned()));
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help, --version: what clap prints, then success.
            let _ = e.print();
            return 0;
        }
        Err(e) => {
            // clap's error, its usage and tips, folded onto one line like ours.
            let text = e.render().to_string();
            let msg = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
                .map(|l| l.strip_prefix("error: ").unwrap_or(l))
                .collect::<Vec<_>>()
                .join("; ");
            eprintln!("mpeds: error: {msg}");
            return 2;
        }
    };
    let words: Vec<String> = args
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let previous = COMMAND_LINE.with(|c| c.replace(words.clone()));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run(cli)));
    COMMAND_LINE.with(|c| *c.borrow_mut() = previous);
    let result = match result {
        Ok(result) => result,
        Err(p) if p.is::<Interrupted>() => {
            INTERRUPT.store(false, std::sync::atomic::Ordering::SeqCst);
            log_step(started, false, &words);
            eprintln!("mpeds: interrupted: nothing was written");
            return 130;
        }
        Err(p) => std::panic::resume_unwind(p),
    };
    log_step(started, result.is_ok(), &words);
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("mpeds: error: {}", error_line(&e));
            1
        }
    }
}

/// Set by a front end that runs verbs in process (the Python package, on Ctrl-C) to
/// stop the verb running: each verb's progress points then unwind with
/// [`Interrupted`], so its outputs, still under their temporary names, are removed and
/// nothing is committed. The `mpeds` binary never sets it: Ctrl-C ends the process.
static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The panic payload of an interrupted verb; [`main`] turns it into exit code 130.
pub struct Interrupted;

/// Asks the verb running in this process to stop at its next progress point.
pub fn interrupt() {
    INTERRUPT.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// A verb's progress point: unwinds with [`Interrupted`] once [`interrupt`] was called.
pub fn checkpoint() {
    if INTERRUPT.load(std::sync::atomic::Ordering::Relaxed) {
        std::panic::panic_any(Interrupted);
    }
}

/// An error as one line: what failed, with its causes joined on the same line. Some
/// library errors (polars, arrow) span lines: they are folded onto this one.
pub fn error_line(e: &anyhow::Error) -> String {
    let msg = e
        .chain()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(": ");
    msg.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// With MPEDS_STEP_LOG=FILE, appends one tab-separated line per run: start and end (Unix
/// seconds), wall and CPU seconds, `ok` or `failed`, and the command line. The Makefile
/// sets it, so the time of an experiment that make resumed across sessions still adds up
/// (`make times`). A log that cannot be written is reported and does not fail the step.
fn log_step(started: std::time::SystemTime, ok: bool, args: &[String]) {
    let Some(path) = std::env::var_os("MPEDS_STEP_LOG").filter(|p| !p.is_empty()) else {
        return;
    };
    let unix = |t: std::time::SystemTime| {
        t.duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64())
    };
    let ended = std::time::SystemTime::now();
    let wall = ended
        .duration_since(started)
        .map_or(0.0, |d| d.as_secs_f64());
    let cpu = cpu_seconds().map_or(String::new(), |s| format!("{s:.2}"));
    // The program as the process was started, then the verb's arguments.
    let program = std::env::args().next().unwrap_or_else(|| "mpeds".into());
    let command: Vec<String> = std::iter::once(&program)
        .chain(args)
        .map(|a| a.replace(['\t', '\n'], " "))
        .collect();
    let line = format!(
        "{:.3}\t{:.3}\t{wall:.3}\t{cpu}\t{}\t{}\n",
        unix(started),
        unix(ended),
        if ok { "ok" } else { "failed" },
        command.join(" ")
    );
    // One write of one line in append mode: lines of steps run side by side stay whole.
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()));
    if let Err(e) = written {
        eprintln!(
            "mpeds: warning: cannot append to the step log {}: {e}",
            std::path::Path::new(&path).display()
        );
    }
}

/// User + system CPU seconds of this process so far (Linux: /proc/self/stat, in clock
/// ticks of 1/100 s); `None` elsewhere.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) may hold spaces; the fields after its ')' do not.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11); // fields 14 (utime) and 15 (stime)
    let utime: f64 = fields.next()?.parse().ok()?;
    let stime: f64 = fields.next()?.parse().ok()?;
    Some((utime + stime) / 100.0)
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
