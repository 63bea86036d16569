//! `mpeds annotate`: label pairs of episodes yourself, in a browser.

use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::annotate::{Config, Queries, Server};
use crate::data::annotations::{merge, MinGold, DEFAULT_MIN_GOLD_ANSWERS};
use crate::data::Dataset;

/// Label pairs of episodes yourself: a page in the browser shows two episodes side
/// by side (left = a, right = b) and takes your answer.
///
/// Serves a labelling page on http://127.0.0.1:PORT/. Keys: 1 left is better,
/// 2 right is better, 0 equally good, s skip (or the buttons); space plays or
/// pauses, r replays. No true return is shown or sent to the page. Each answer is
/// appended to DIR/annotations/NAME.jsonl and synced to disk before the page moves
/// on; stop at any time (Ctrl-C), run the same command again and it resumes where
/// NAME stopped, never asking a pair twice. Several annotators label the same
/// dataset at once with one server each (different --annotator and --port).
///
/// The pairs: --pairs N distinct pairs drawn uniformly with --seed S (the same for
/// every annotator given the same N and S, so their answers can be compared), or
/// exactly the pairs of a --queries file (`mpeds query`), in its order.
///
/// Security: only this machine can connect by default. --host 0.0.0.0 (or any
/// address other than the loopback) needs --token T, checked on every request; open
/// the printed URL, which carries it. No file is ever served.
///
/// Examples:
///   mpeds annotate ds/spread/diversified --annotator alice --pairs 200 --seed 0
///   mpeds annotate ds/spread/diversified --annotator bob --queries q.parquet --port 8081
///   mpeds annotate ds/tag/diversified --annotator carol --host 0.0.0.0 --token "$(openssl rand -hex 16)"
///   mpeds annotate ds/spread/diversified --merge      # every journal's labels → pairs.parquet
///   mpeds annotate ds/spread/diversified --merge --min-gold 0.7   # only annotators right on 70 % of gold pairs
///
/// --merge appends the journals' labels to pairs.parquet (y = 1 left better, 0 right,
/// 0.5 equally good; with annotator and labelled_at), beside any simulated pairs;
/// skips are counted in the manifest. Merging again adds nothing twice. Answers to
/// gold pairs (annotations/gold.json) are never labels; with --min-gold they decide
/// whose labels are merged.
#[derive(ClapArgs, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The dataset directory (answers go to DIR/annotations/NAME.jsonl).
    dir: PathBuf,
    /// Your name: letters, digits, '-', '_', '.' (the journal's file name).
    #[arg(long, required_unless_present = "merge")]
    annotator: Option<String>,
    /// Distinct pairs to draw (default 100).
    #[arg(long, conflicts_with = "queries")]
    pairs: Option<usize>,
    /// Seed of the pair draws.
    #[arg(long, default_value_t = 0, conflicts_with = "queries")]
    seed: u64,
    /// Ask exactly the pairs of this file (columns pair, a, b; from `mpeds query`).
    #[arg(long)]
    queries: Option<PathBuf>,
    /// Port to listen on (0: any free port; the URL is printed).
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// Address to listen on; any but the loopback needs --token.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// A secret the page must present on every request (at least 8 characters).
    #[arg(long)]
    token: Option<String>,
    /// Append the answers of every journal to pairs.parquet instead of serving.
    #[arg(long, conflicts_with_all = ["annotator", "pairs", "queries", "token"])]
    merge: bool,
    /// With --merge: leave out every annotator whose accuracy on the gold pairs is
    /// below this (0–1), or who answered fewer than --min-gold-answers of them; says
    /// whom and why. Needs annotations/gold.json.
    #[arg(long, requires = "merge", value_name = "ACCURACY")]
    min_gold: Option<f64>,
    /// With --min-gold: the fewest decided gold answers that judge a person.
    #[arg(long, requires = "min_gold", default_value_t = DEFAULT_MIN_GOLD_ANSWERS, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    min_gold_answers: u64,
    /// Print one JSON object on stdout's last line: with --merge: path, journals, added,
    /// already_merged, skips, cut_lines, total_rows, left_out (annotator, reason,
    /// gold_answered, gold_correct, already_merged); serving: url, annotator, answered,
    /// total, journal (printed once the server listens).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.merge {
        let ds = Dataset::open(&args.dir)?;
        let bar = args.min_gold.map(|accuracy| MinGold {
            accuracy,
            answers: args.min_gold_answers,
        });
        let s = merge(&ds, &super::command_line(), bar)?;
        for out in &s.left_out {
            let before = match out.already_merged {
                0 => String::new(),
                n => format!(" ({n} of their labels were merged before and stay)"),
            };
            eprintln!("left out {}: {}{before}", out.annotator, out.reason);
        }
        if args.json {
            println!("{}", serde_json::to_string(&s)?);
            return Ok(());
        }
        if s.cut_lines > 0 {
            eprintln!(
                "warning: {} journal(s) ended in a line a crash cut short; that answer was never acknowledged and is not merged",
                s.cut_lines
            );
        }
        println!(
            "merged {} new labels from {} journal(s) into {} ({} merged before, {} skips counted; {} pairs in all)",
            s.added, s.journals, s.path, s.already_merged, s.skips, s.total_rows
        );
        return Ok(());
    }
    let annotator = args.annotator.expect("clap requires it without --merge");
    let queries = match args.queries {
        Some(path) => Queries::File(path),
        None => Queries::Drawn {
            pairs: args.pairs.unwrap_or(100),
            seed: args.seed,
        },
    };
    let server = Server::new(&Config {
        dir: args.dir.clone(),
        annotator: annotator.clone(),
        queries,
        host: args.host,
        port: args.port,
        token: args.token,
    })?;
    let s = server.status();
    if args.json {
        let v = serde_json::json!({
            "url": s.url, "annotator": annotator, "answered": s.answered, "total": s.total,
            "journal": s.journal.display().to_string(),
        });
        println!("{v}");
        server.run()?;
        return Ok(());
    }
    println!(
        "{annotator}: {} of {} pairs answered; answers go to {}",
        s.answered,
        s.total,
        s.journal.display()
    );
    println!(
        "open {}  (Ctrl-C stops; every answer is on disk before the page moves on)",
        s.url
    );
    server.run()?;
    Ok(())
}
