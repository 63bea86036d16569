//! `mpeds prey import`: the paper's learned tag prey, from the reference code's flax
//! checkpoint into mpeds' own format (the env `tag-paper` runs against it).

use std::path::PathBuf;

use clap::{Args as ClapArgs, Subcommand};

use crate::policy::prey::{self, CARD_KIND, DEFAULT_DIR, PAPER_PREY_SHA256, SOURCE_URL};

#[derive(Subcommand, Debug)]
pub enum PreyCommand {
    #[command(about = "Convert the paper's prey (flax msgpack) into a mpeds checkpoint")]
    Import(ImportArgs),
}

/// Convert the reference code's learned tag prey into a mpeds checkpoint.
///
/// The paper's tag tables come from games against a learned prey, the reference code's
/// `model/tag/fixed_good_agent.msgpack` (an ActorRNN: Dense 16→128, GRU 128, Dense
/// 128→128, Dense 128→5; it samples its moves). Its repository has no licence, so
/// mpeds does not ship it: download it once, then import it. The file's sha256 must
/// be the paper's (ce98…707c) unless --any. The checkpoint goes to
/// datasets/external/tag-paper-prey by default (git-ignored), where `--env tag-paper`
/// finds it; `--prey DIR` (on the verbs that run an env) or $MPEDS_PREY point elsewhere.
///
/// Example:
///   curl -LO https://github.com/NataliaZhang/Jax-MARLHF/raw/main/model/tag/fixed_good_agent.msgpack
///   mpeds prey import fixed_good_agent.msgpack
///   mpeds eval --env tag-paper --policy datasets/policies/tag-paper/expert --episodes 1000
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct ImportArgs {
    /// The flax checkpoint (`flax.serialization.to_bytes` of the ActorRNN's variables).
    file: PathBuf,
    /// Output directory (model.safetensors and card.json).
    #[arg(short, long, value_name = "DIR", default_value = DEFAULT_DIR)]
    output: PathBuf,
    /// Accept a file that is not the paper's prey (same architecture, other weights).
    #[arg(long)]
    any: bool,
    /// Replace an existing checkpoint in the output directory.
    #[arg(long)]
    force: bool,
    /// Print one JSON object on stdout's last line: path, file, sha256, bytes, parameters,
    /// paper_prey.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: PreyCommand) -> anyhow::Result<()> {
    match cmd {
        PreyCommand::Import(a) => import(a),
    }
}

fn import(args: ImportArgs) -> anyhow::Result<()> {
    let weights = args.output.join(crate::nn::WEIGHTS_FILE);
    if weights.exists() && !args.force {
        anyhow::bail!(
            "{} already holds a checkpoint (--force replaces it)",
            args.output.display()
        );
    }
    let imported = prey::import_flax(&args.file, args.any).map_err(anyhow::Error::msg)?;
    let paper = imported.sha256 == PAPER_PREY_SHA256;
    let card = serde_json::json!({
        "kind": CARD_KIND,
        "architecture": "the reference ActorRNN: Dense 16→128 ReLU, flax GRUCell 128 (no hidden-side bias on r, z), Dense 128→128 ReLU, Dense 128→5 logits; input = the prey's 14-value observation zero-padded to 16; actions sampled from the softmax",
        "source": {
            "file": args.file.file_name().map(|n| n.to_string_lossy().into_owned()),
            "sha256": imported.sha256,
            "bytes": imported.bytes,
            "paper_prey": paper,
            "url": if paper { Some(SOURCE_URL) } else { None },
        },
        "mpeds_version": env!("CARGO_PKG_VERSION"),
    });
    prey::save(&args.output, &imported.net, &card).map_err(anyhow::Error::msg)?;
    let params: usize = imported.net.tensors().iter().map(|t| t.len()).sum();
    if args.json {
        let v = serde_json::json!({
            "path": args.output.display().to_string(), "file": args.file.display().to_string(),
            "sha256": imported.sha256, "bytes": imported.bytes, "parameters": params,
            "paper_prey": paper,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "imported {} ({} bytes, {} parameters{}) into {}",
        args.file.display(),
        imported.bytes,
        params,
        if paper {
            ", the paper's prey"
        } else {
            ", not the paper's prey (--any)"
        },
        args.output.display()
    );
    Ok(())
}
