//! `mpeds annotate`: label pairs of episodes yourself, in a browser.

use std::io::Write;
use std::path::PathBuf;

use clap::Args as ClapArgs;

use crate::annotate::{ActiveConfig, Config, Gold, Queries, Server, DEFAULT_LEASE_MS};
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
/// NAME stopped, never asking a pair twice.
///
/// A team by default: everyone opens the one URL and types a name (kept by the
/// browser), and each person gets their own queue and journal. Each pair goes to
/// --overlap K different people before anyone gets a fresh pair beyond it, never
/// twice to one person; a pair handed out is held for its person for 15 minutes
/// (a reload shows it again), then freed for others. --annotators FILE gives each
/// person a token instead (NAME<TAB>TOKEN lines, tokens of 16+ characters): the
/// token names them, and one URL per person is printed. --annotator NAME labels
/// alone instead: one queue, every pair in order.
///
/// Quality control: --gold 0.05 mixes gold pairs into each person's queue, 5 % of
/// their pairs: pairs whose true returns differ clearly (picked once, kept in
/// DIR/annotations/gold.json; with `label`, the only labelling step that reads
/// true returns, and only to pick these). They are shown like any pair, are not
/// held to --overlap, and are never merged as labels. Each person's gold
/// accuracy, agreement (Cohen's κ) with the others, median answer time and
/// tie/skip rates are on the status page, http://HOST:PORT/status (the same
/// token), and in `mpeds inspect`.
///
/// People in the active loop: --active --every N retrains a reward ensemble
/// (--ensemble K) on all the labels so far after every N answers, in the
/// background on all cores but one, and asks next the pairs it disagrees on most
/// (`mpeds query --strategy disagreement`); the page keeps serving the earlier
/// pairs meanwhile. Each round's data, model and queries are kept in
/// DIR/annotations/rounds/K/, so the session can be replayed.
///
/// The pairs: --pairs N distinct pairs drawn uniformly with --seed S (the same for
/// every annotator given the same N and S, so their answers can be compared), or
/// exactly the pairs of a --queries file (`mpeds query`), in its order.
///
/// Security: only this machine can connect by default. --host 0.0.0.0 (or any
/// address other than the loopback) needs --token T or --annotators FILE, checked
/// on every request; open the printed URL, which carries the token. No file is ever
/// served.
///
/// Examples:
///   mpeds annotate ds/spread/diversified --pairs 200 --overlap 2   # a team, each pair twice
///   mpeds annotate ds/tag/diversified --host 0.0.0.0 --annotators team.tsv
///   mpeds annotate ds/spread/diversified --pairs 300 --overlap 3 --gold 0.05   # status: /status
///   mpeds annotate ds/spread/diversified --pairs 100 --active --every 100        # the active loop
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
    /// Label alone under this name: letters, digits, '-', '_', '.' (the journal's
    /// file name). Without it, a team labels (each person names themselves).
    #[arg(long)]
    annotator: Option<String>,
    /// Team mode: how many different people answer each pair.
    #[arg(
        long,
        default_value_t = 1,
        conflicts_with = "annotator",
        value_name = "K"
    )]
    overlap: usize,
    /// Team mode: NAME<TAB>TOKEN lines, one per person; each opens their own URL,
    /// whose token names them (instead of --token, also off the loopback).
    #[arg(long, conflicts_with_all = ["annotator", "token"], value_name = "FILE")]
    annotators: Option<PathBuf>,
    /// Team mode: this share of each person's pairs (0–0.5) are gold pairs, whose
    /// true returns differ clearly; their answers measure care, never become labels.
    /// Each gold pair goes once to a person, so the share holds for their first
    /// --gold-pairs / SHARE pairs (400 with the defaults).
    #[arg(long, conflicts_with = "annotator", value_name = "SHARE")]
    gold: Option<f64>,
    /// With --gold: how many gold pairs (each person sees each at most once).
    #[arg(long, requires = "gold", default_value_t = 20, value_name = "N",
          value_parser = clap::value_parser!(u32).range(1..))]
    gold_pairs: u32,
    /// With --gold: their true returns differ by at least this many standard
    /// deviations (1: a careful person never gets one wrong).
    #[arg(long, requires = "gold", default_value_t = crate::data::gold::DEFAULT_MARGIN, value_name = "SD")]
    gold_margin: f64,
    /// Team mode: retrain a reward ensemble on the labels so far every --every
    /// answers and ask next where it disagrees (the previous pairs are served while
    /// it trains).
    #[arg(long, conflicts_with_all = ["annotator", "queries"])]
    active: bool,
    /// With --active: answers (gold left out) between rounds; a round also starts
    /// early when the list runs out (the pages wait for it).
    #[arg(long, requires = "active", default_value_t = 200, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..1_000_000_000))]
    every: u64,
    /// With --active: reward models in each round's ensemble (2 or more).
    #[arg(long, requires = "active", default_value_t = 5, value_name = "K")]
    ensemble: usize,
    /// With --active: pairs each round adds (default: 2·N / overlap, enough for the
    /// next round's answers twice over).
    #[arg(long, requires = "active", value_name = "M",
          value_parser = clap::value_parser!(u32).range(1..))]
    round_pairs: Option<u32>,
    /// With --active: the reward model's update budget per round (default: the
    /// env's, as `reward train`).
    #[arg(long, requires = "active", value_name = "U")]
    max_updates: Option<u64>,
    /// With --active: draw the first --pairs where this reward model (an ensemble)
    /// disagrees most, instead of uniformly (kept in annotations/rounds/0/).
    #[arg(long, requires = "active", value_name = "DIR")]
    reward_model: Option<PathBuf>,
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
    #[arg(long, conflicts_with_all = ["annotator", "pairs", "queries", "token", "annotators", "overlap", "gold", "active"])]
    merge: bool,
    /// With --merge (or --active, for each round's training): leave out every
    /// annotator whose accuracy on the gold pairs is below this (0–1), or who
    /// answered fewer than --min-gold-answers of them; says whom and why. Needs
    /// annotations/gold.json (or --gold). In a round, someone new counts only once
    /// they have answered that many gold pairs (about 100 pairs at --gold 0.05).
    #[arg(long, value_name = "ACCURACY")]
    min_gold: Option<f64>,
    /// With --min-gold: the fewest decided gold answers that judge a person.
    #[arg(long, requires = "min_gold", default_value_t = DEFAULT_MIN_GOLD_ANSWERS, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    min_gold_answers: u64,
    /// Print one JSON object on stdout's last line: with --merge: path, journals, added,
    /// already_merged, skips, cut_lines, total_rows, left_out (annotator, reason,
    /// gold_answered, gold_correct, already_merged); serving alone: url, annotator,
    /// answered, total, journal; serving a team: url, urls (name, url; with
    /// --annotators), status_url (null with --annotators), overlap, answered, total,
    /// journals (printed once the server listens).
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.min_gold.is_some() && !(args.merge || args.active) {
        anyhow::bail!("--min-gold goes with --merge or --active");
    }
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
    let queries = match args.queries {
        Some(path) => Queries::File(path),
        None => Queries::Drawn {
            pairs: args.pairs.unwrap_or(100),
            seed: args.seed,
        },
    };
    let annotators = match &args.annotators {
        Some(path) => Some(crate::annotate::auth::read_annotators(path)?),
        None => None,
    };
    let server = Server::new(&Config {
        dir: args.dir.clone(),
        annotator: args.annotator.clone(),
        queries,
        host: args.host,
        port: args.port,
        token: args.token,
        overlap: args.overlap,
        annotators,
        lease_ms: DEFAULT_LEASE_MS,
        gold: args.gold.map(|share| Gold {
            share,
            pairs: args.gold_pairs as usize,
            margin: args.gold_margin,
        }),
        active: args.active.then(|| ActiveConfig {
            every: args.every,
            ensemble: args.ensemble,
            round_pairs: args.round_pairs.map(|m| m as usize),
            max_updates: args.max_updates,
            min_gold: args.min_gold.map(|accuracy| MinGold {
                accuracy,
                answers: args.min_gold_answers,
            }),
            reward_model: args.reward_model.clone(),
        }),
    })?;
    let s = server.status();
    let Some(annotator) = args.annotator else {
        let urls: Vec<serde_json::Value> = s
            .urls
            .iter()
            .map(|(name, url)| serde_json::json!({ "annotator": name, "url": url }))
            .collect();
        // One write: a reader that stops at the first `open` line must not turn the
        // later ones into a broken pipe.
        let text = if args.json {
            let v = serde_json::json!({
                "url": s.url, "urls": urls, "overlap": args.overlap,
                "status_url": if s.urls.is_empty() { Some(status_url(&s.url)) } else { None },
                "answered": s.answered, "total": s.total,
                "journals": s.journal.display().to_string(),
            });
            format!("{v}\n")
        } else {
            let mut t = format!(
                "team: {} pairs, each to {} annotator(s); {} answers so far; journals in {}\n",
                s.total,
                args.overlap,
                s.answered,
                s.journal.display()
            );
            if s.urls.is_empty() {
                t += &format!(
                    "open {}  (each person types a name; Ctrl-C stops; every answer is on disk before the page moves on)\n",
                    s.url
                );
            } else {
                for (name, url) in &s.urls {
                    t += &format!("open {url}  ({name})\n");
                }
            }
            t += &if s.urls.is_empty() {
                format!("status page: {}\n", status_url(&s.url))
            } else {
                // Not a person's URL: their token would let the holder label as them.
                format!(
                    "status page: {}status?token=TOKEN  (any person's token; their gold figures are shown only on `mpeds inspect`)\n",
                    s.url.split('?').next().unwrap_or_default()
                )
            };
            t
        };
        let mut out = std::io::stdout().lock();
        out.write_all(text.as_bytes())?;
        out.flush()?;
        drop(out);
        server.run()?;
        return Ok(());
    };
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

/// The status page beside the labelling page's URL (the same token).
fn status_url(page: &str) -> String {
    match page.split_once('?') {
        Some((base, query)) => format!("{base}status?{query}"),
        None => format!("{page}status"),
    }
}
