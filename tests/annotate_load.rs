//! Team mode of `mpeds annotate` under load, with a SIGKILL in the middle: 50
//! simulated annotators, each on one keep-alive connection, answer 10,000 pairs
//! (overlap 3, 5 % gold) while the server is killed and restarted on the same port
//! halfway. Afterwards every acknowledged answer must be in its journal on the line
//! its receipt named, no pair past its overlap (gold aside) or twice to one person,
//! at most the answer in flight per person stored without a receipt, gold answers
//! flagged, and `--merge` must turn exactly the non-gold labels into pairs.parquet
//! rows.
//!
//! Latencies and throughput are printed, never asserted: speed is reported, not
//! tested (the machine may be busy with anything else).

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use mpeds::data::annotations::{journal_path, Answer, Choice};
use mpeds::data::gold::GoldSet;
use mpeds::data::{Dataset, PAIRS_FILE};
use serde_json::Value;

mod common;
use common::{json, mpeds, ok};

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{free_port, generate_n, Annotate};

#[path = "common/http.rs"]
mod http;
use http::{KeepAlive, Reply};

#[path = "common/team.rs"]
mod team_api;
use team_api::pair;

const CLIENTS: usize = 50;
const TARGET: usize = 10_000;
const KILL_AT: usize = 5_000;
const PAIRS: usize = 3400;
const OVERLAP: usize = 3;
const GOLD_SHARE: f64 = 0.05;
const GOLD_PAIRS: usize = 20;
/// The whole run, restart included; a hang fails here instead of stalling CI.
const DEADLINE: Duration = Duration::from_secs(240);
/// How long a client keeps retrying a connection that fails (the restart takes
/// well under a second; this is for a server that never comes back).
const RETRY_FOR: Duration = Duration::from_secs(30);
const BACKOFF: Duration = Duration::from_millis(20);
/// Shorter than the server's 3 s: the test is about the server, not about waiting.
const WAIT: Duration = Duration::from_millis(50);

/// What the clients share with the main thread.
struct Shared {
    port: u16,
    acked: AtomicUsize,
    /// Set when a client fails, so the others stop instead of running to the deadline.
    abort: AtomicBool,
    deadline: Instant,
    killed_at: OnceLock<Instant>,
    /// The first 200 to a request sent after the kill: the restart gap's end.
    first_after_kill: Mutex<Option<Instant>>,
}

/// One receipt: the journal line (from 1) and the choice sent.
struct Ack {
    line: usize,
    choice: Choice,
}

#[derive(Default)]
struct Client {
    name: String,
    acks: Vec<Ack>,
    next_ms: Vec<f64>,
    answer_ms: Vec<f64>,
    /// 409s: the pair went to someone else (its lease was lost in the restart).
    conflicts: usize,
    /// A POST whose reply was lost and whose resend found it answered: stored
    /// without a receipt.
    unreceipted: usize,
    waits: usize,
    connects: usize,
    /// Bytes of the pairs sent (`/api/next` bodies that ask something).
    next_bytes: usize,
    last_ack: Option<Instant>,
}

/// splitmix64: each client's choices are its own, and the same every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

fn choice_name(c: Choice) -> &'static str {
    match c {
        Choice::A => "a",
        Choice::B => "b",
        Choice::Tie => "tie",
        Choice::Skip => "skip",
    }
}

/// A reply, resending through connection errors (the kill) for up to
/// [`RETRY_FOR`]; also how many attempts it took and how long the last one did.
fn send(
    conn: &mut KeepAlive,
    sh: &Shared,
    method: &str,
    path: &str,
    body: Option<&[u8]>,
) -> Result<(Reply, Instant, f64, usize), String> {
    let mut failing_since: Option<Instant> = None;
    let mut attempts = 0;
    loop {
        if sh.abort.load(Ordering::Relaxed) {
            return Err("stopped: another client failed".into());
        }
        if Instant::now() > sh.deadline {
            return Err(format!("the {} s deadline passed", DEADLINE.as_secs()));
        }
        attempts += 1;
        let sent = Instant::now();
        match conn.request(method, path, body) {
            Ok(r) => return Ok((r, sent, sent.elapsed().as_secs_f64() * 1e3, attempts)),
            Err(e) => {
                let since = *failing_since.get_or_insert(sent);
                if since.elapsed() > RETRY_FOR {
                    return Err(format!(
                        "{method} {path}: no reply for {} s: {e}",
                        RETRY_FOR.as_secs()
                    ));
                }
                std::thread::sleep(BACKOFF);
            }
        }
    }
}

fn run_client(i: usize, sh: &Shared) -> Result<Client, String> {
    let name = format!("sim-{i:02}");
    let mut c = Client {
        name: name.clone(),
        ..Default::default()
    };
    let mut conn = KeepAlive::new(sh.port, &[("X-Mpeds-Annotator", &name)]);
    let mut rng = Rng(1000 + i as u64);
    let text = |r: &Reply| String::from_utf8_lossy(&r.body).to_string();
    while sh.acked.load(Ordering::SeqCst) < TARGET {
        let (r, _, ms, _) = send(&mut conn, sh, "GET", "/api/next", None)?;
        if r.status != 200 {
            return Err(format!("{name}: GET /api/next: {} {}", r.status, text(&r)));
        }
        let v: Value = serde_json::from_slice(&r.body).map_err(|e| format!("{name}: {e}"))?;
        if v["done"] == Value::Bool(true) {
            break;
        }
        if v.get("wait_ms").is_some() {
            c.waits += 1;
            std::thread::sleep(WAIT);
            continue;
        }
        c.next_ms.push(ms);
        c.next_bytes += r.body.len();
        let ticket = v["query"]
            .as_u64()
            .ok_or_else(|| format!("{name}: no ticket in {v}"))?;
        // Mostly a decision, as people answer; ties and skips are rarer.
        let choice = match rng.next() % 10 {
            0..=3 => Choice::A,
            4..=7 => Choice::B,
            8 => Choice::Tie,
            _ => Choice::Skip,
        };
        let elapsed = 500 + rng.next() % 5000;
        let body = format!(
            r#"{{"query":{ticket},"choice":"{}","elapsed_ms":{elapsed}}}"#,
            choice_name(choice)
        );
        // Resent after a lost reply, as the page does: a second copy is refused (409)
        // if the first was stored, so nothing is stored twice.
        let (r, sent, ms, attempts) =
            send(&mut conn, sh, "POST", "/api/answer", Some(body.as_bytes()))?;
        match r.status {
            200 => {
                let v: Value =
                    serde_json::from_slice(&r.body).map_err(|e| format!("{name}: {e}"))?;
                let line = v["line"]
                    .as_u64()
                    .ok_or_else(|| format!("{name}: no line in {v}"))?;
                c.acks.push(Ack {
                    line: line as usize,
                    choice,
                });
                c.answer_ms.push(ms);
                let now = Instant::now();
                c.last_ack = Some(now);
                sh.acked.fetch_add(1, Ordering::SeqCst);
                if sh.killed_at.get().is_some_and(|&k| sent > k) {
                    let mut first = sh.first_after_kill.lock().unwrap();
                    if first.is_none_or(|f| now < f) {
                        *first = Some(now);
                    }
                }
            }
            409 if text(&r).contains("already answered") && attempts > 1 => c.unreceipted += 1,
            409 if text(&r).contains("someone else") => c.conflicts += 1,
            s => return Err(format!("{name}: POST /api/answer: {s} {}", text(&r))),
        }
    }
    c.connects = conn.connects;
    Ok(c)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn sorted(v: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = v.collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Every line of a journal, each parsed on its own: a cut or garbled line anywhere
/// (the kill hit an append) fails here.
fn journal_lines(ds: &Path, name: &str) -> Vec<Answer> {
    let path = journal_path(ds, name);
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        text.is_empty() || text.ends_with('\n'),
        "{name}: the journal ends in a cut line"
    );
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("{name}.jsonl line {}: {e}: {l}", i + 1))
        })
        .collect()
}

#[test]
fn fifty_annotators_through_a_kill_and_restart_lose_and_double_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_n(tmp.path(), "spread", "random", 120, &[]);
    let dir = ds.to_str().unwrap();
    let pairs = PAIRS.to_string();
    let overlap = OVERLAP.to_string();
    let (share, gold_pairs) = (GOLD_SHARE.to_string(), GOLD_PAIRS.to_string());
    let args = [
        dir,
        "--pairs",
        &pairs,
        "--overlap",
        &overlap,
        "--gold",
        &share,
        "--gold-pairs",
        &gold_pairs,
    ];
    let port = free_port();
    let server = Annotate::try_start(&args, port).expect("annotate starts");
    let begun = Instant::now();
    let sh = Arc::new(Shared {
        port,
        acked: AtomicUsize::new(0),
        abort: AtomicBool::new(false),
        deadline: begun + DEADLINE,
        killed_at: OnceLock::new(),
        first_after_kill: Mutex::new(None),
    });
    let clients: Vec<_> = (0..CLIENTS)
        .map(|i| {
            let sh = sh.clone();
            std::thread::spawn(move || {
                let r = run_client(i, &sh);
                if r.is_err() {
                    sh.abort.store(true, Ordering::SeqCst);
                }
                r
            })
        })
        .collect();

    let mut reached = true;
    while sh.acked.load(Ordering::SeqCst) < KILL_AT {
        if sh.abort.load(Ordering::SeqCst)
            || Instant::now() > sh.deadline
            || clients.iter().all(|h| h.is_finished())
        {
            reached = false;
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let restart = reached.then(|| {
        let killed_at = Instant::now();
        sh.killed_at.set(killed_at).unwrap();
        let acked_at_kill = sh.acked.load(Ordering::SeqCst);
        server.kill();
        // The port is free once the process is gone, but a client reconnecting in the
        // gap can be handed it as its own source port (a TCP self-connect, which the
        // client drops as not HTTP): retry until it is free.
        let server = loop {
            if let Some(s) = Annotate::try_start(&args, port) {
                break s;
            }
            assert!(
                killed_at.elapsed() < Duration::from_secs(10),
                "annotate does not restart on port {port}"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        (server, killed_at, killed_at.elapsed(), acked_at_kill)
    });

    let mut results = Vec::new();
    let mut failures = Vec::new();
    for h in clients {
        match h.join().expect("a client panicked") {
            Ok(c) => results.push(c),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "clients failed: {failures:#?}");
    let (server, killed_at, restarted_in, acked_at_kill) =
        restart.unwrap_or_else(|| panic!("the run ended before the kill at {KILL_AT} answers"));
    // The restarted server counts what the journals hold.
    let mut conn = KeepAlive::new(port, &[]);
    let sent = Instant::now();
    let status = conn.request("GET", "/api/status", None).unwrap();
    let status_ms = sent.elapsed().as_secs_f64() * 1e3;
    assert_eq!(status.status, 200);
    let status: Value = serde_json::from_slice(&status.body).unwrap();
    drop(server);
    let sum = |f: fn(&Client) -> usize| results.iter().map(f).sum::<usize>();
    let acked = sum(|c| c.acks.len());
    assert!(acked >= TARGET, "only {acked} answers acknowledged");

    // Every receipt is its line, holding the choice sent; nothing else is stored
    // but at most one answer per person whose reply the kill cut off.
    let ids = Dataset::open(&ds).unwrap().episode_ids().unwrap();
    let queries = mpeds::annotate::draw_queries(&ids, PAIRS, 0).unwrap();
    let gold = GoldSet::read(&ds).unwrap().expect("annotations/gold.json");
    assert_eq!(gold.pairs.len(), GOLD_PAIRS);
    let mut per_pair: HashMap<(u32, u32), usize> = HashMap::new();
    let mut per_gold: HashMap<(u32, u32), usize> = HashMap::new();
    let (mut labels, mut skips, mut unreceipted) = (0usize, 0usize, 0usize);
    for c in &results {
        let rows = journal_lines(&ds, &c.name);
        let mut lines = HashSet::new();
        for ack in &c.acks {
            assert!(
                lines.insert(ack.line),
                "{}: line {} twice",
                c.name,
                ack.line
            );
            let row = rows
                .get(ack.line - 1)
                .unwrap_or_else(|| panic!("{}: no line {}", c.name, ack.line));
            assert_eq!(row.choice, ack.choice, "{} line {}", c.name, ack.line);
        }
        let extra = rows.len() - c.acks.len();
        assert!(
            extra <= 1 && c.unreceipted <= extra,
            "{}: {} lines for {} receipts ({} stored with the reply lost)",
            c.name,
            rows.len(),
            c.acks.len(),
            c.unreceipted
        );
        unreceipted += extra;
        // The assigner hands out gold when a person's share falls behind, each gold
        // pair once to a person.
        let golds = rows.iter().filter(|r| r.gold).count();
        let share = (GOLD_SHARE * rows.len() as f64).min(GOLD_PAIRS as f64);
        assert!(
            (golds as f64 - share).abs() <= 2.0,
            "{}: {golds} gold of {}",
            c.name,
            rows.len()
        );
        let mut seen = HashSet::new();
        for row in &rows {
            assert_eq!(row.annotator, c.name);
            assert!(seen.insert(pair(row)), "{}: {:?} twice", c.name, pair(row));
            let g = gold.get(row.a, row.b);
            assert_eq!(row.gold, g.is_some(), "{}: {row:?}", c.name);
            if let Some(g) = g {
                assert_eq!((row.query, row.a, row.b), (g.id, g.a, g.b), "{row:?}");
                *per_gold.entry(pair(row)).or_default() += 1;
                continue;
            }
            let q = queries[row.query as usize];
            assert_eq!((row.a, row.b), (q.a, q.b), "{}: query {}", c.name, q.id);
            *per_pair.entry(pair(row)).or_default() += 1;
            match row.choice {
                Choice::Skip => skips += 1,
                _ => labels += 1,
            }
        }
    }
    // Only the pair a person held at the kill can have gone to someone else: the
    // restart forgot its lease. Every other pair was held for its person.
    for c in &results {
        assert!(
            c.conflicts <= 1,
            "{}: {} pairs went to others",
            c.name,
            c.conflicts
        );
    }
    // Each was found when its POST was resent after the restart: the new server
    // read it back from the journal and refused the copy.
    assert_eq!(
        unreceipted,
        sum(|c| c.unreceipted),
        "stored without a receipt"
    );
    let most = per_pair.values().copied().max().unwrap_or(0);
    assert!(most <= OVERLAP, "a pair answered {most} times");
    let full = per_pair.values().filter(|&&n| n == OVERLAP).count();
    let gold_answers: usize = per_gold.values().sum();
    let most_gold = per_gold.values().copied().max().unwrap_or(0);
    assert!(most_gold > OVERLAP, "gold is not held to the overlap");
    let counts = &status["pairs"];
    assert_eq!(counts["answers"], (labels + skips) as u64, "{counts}");
    assert_eq!(counts["gold_answers"], gold_answers as u64, "{counts}");
    assert_eq!(counts["full"], full as u64, "{counts}");

    // The merge turns exactly the labels into rows: not the skips (counted), not
    // the gold answers (they measure people).
    let before = Dataset::open(&ds).unwrap();
    let old_rows: usize = if before.has_pairs() {
        before
            .read_all(PAIRS_FILE)
            .unwrap()
            .iter()
            .map(|b| b.num_rows())
            .sum()
    } else {
        0
    };
    let out = json(&ok(mpeds().args(["annotate", dir, "--merge", "--json"])));
    assert_eq!(out["added"], labels as u64, "{out}");
    assert_eq!(out["skips"], skips as u64, "{out}");
    assert_eq!(out["cut_lines"], 0, "{out}");
    let rows: usize = Dataset::open(&ds)
        .unwrap()
        .read_all(PAIRS_FILE)
        .unwrap()
        .iter()
        .map(|b| b.num_rows())
        .sum();
    assert_eq!(rows, old_rows + labels);

    let first_after = sh
        .first_after_kill
        .lock()
        .unwrap()
        .expect("an answer after the restart");
    let gap = first_after - killed_at;
    let last = results.iter().filter_map(|c| c.last_ack).max().unwrap();
    let busy = (last - begun).saturating_sub(gap).as_secs_f64();
    let answer = sorted(results.iter().flat_map(|c| c.answer_ms.iter().copied()));
    let next = sorted(results.iter().flat_map(|c| c.next_ms.iter().copied()));
    let gold_least = per_gold.values().copied().min().unwrap_or(0);
    let kb = sum(|c| c.next_bytes) as f64 / next.len() as f64 / 1024.0;
    let (conflicts, waits) = (sum(|c| c.conflicts), sum(|c| c.waits));
    println!(
        "annotate load: {CLIENTS} annotators, {acked} answers, {:.0} answers/s; answer p50 \
         {:.1} ms p99 {:.1} ms; next p50 {:.1} ms p99 {:.1} ms; restart gap {:.2} s\n  \
         run {:.1} s; kill at {acked_at_kill} answers, listening again {:.2} s later; \
         {kb:.1} KB a pair sent; /api/status {status_ms:.0} ms\n  \
         {labels} labels, {skips} skips, {gold_answers} gold ({} of {GOLD_PAIRS} gold pairs \
         asked, {gold_least}-{most_gold} answers each); {full} of {PAIRS} pairs full at \
         overlap {OVERLAP}\n  \
         {unreceipted} stored without a receipt, {conflicts} conflicts (leases the restart \
         forgot), {waits} waits, {} connections",
        acked as f64 / busy,
        percentile(&answer, 0.5),
        percentile(&answer, 0.99),
        percentile(&next, 0.5),
        percentile(&next, 0.99),
        gap.as_secs_f64(),
        (last - begun).as_secs_f64(),
        restarted_in.as_secs_f64(),
        per_gold.len(),
        sum(|c| c.connects),
    );
}

/// One annotator answering until `stop` (or done): a pair every `pace` (zero: flat
/// out), the round trip of each answer acknowledged, with when it was sent.
fn answer_until(
    port: u16,
    name: &str,
    seed: u64,
    pace: Duration,
    stop: &AtomicBool,
    deadline: Instant,
) -> Vec<(Instant, f64)> {
    let mut conn = KeepAlive::new(port, &[("X-Mpeds-Annotator", name)]);
    let mut times = Vec::new();
    let mut rng = Rng(seed);
    while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
        let tick = Instant::now();
        let r = conn.request("GET", "/api/next", None).expect("next");
        let v: Value = serde_json::from_slice(&r.body).unwrap();
        if v["done"] == Value::Bool(true) {
            break;
        }
        if v.get("wait_ms").is_some() {
            std::thread::sleep(WAIT);
            continue;
        }
        let choice = if rng.next() % 2 == 0 { "a" } else { "b" };
        let body = format!(
            r#"{{"query":{},"choice":"{choice}","elapsed_ms":900}}"#,
            v["query"]
        );
        let sent = Instant::now();
        let r = conn
            .request("POST", "/api/answer", Some(body.as_bytes()))
            .expect("answer");
        let ms = sent.elapsed().as_secs_f64() * 1e3;
        match r.status {
            200 => times.push((sent, ms)),
            // A gold pair's hold lapsed, or the pair went to someone else: not here.
            409 => {}
            s => panic!("{name}: {s} {}", String::from_utf8_lossy(&r.body)),
        }
        if let Some(rest) = pace.checked_sub(tick.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    times
}

/// Paced annotators while the active loop trains a round beside the server, and a
/// burst of flat-out ones in the middle of the training: the answers' round trip
/// inside the training window against before it. Checks only that the round
/// finishes and that answers keep being acknowledged while it trains; the
/// latencies are printed.
#[test]
fn answers_keep_coming_while_a_round_trains() {
    const PEOPLE: usize = 20;
    /// Each person answers about 5 pairs a second: 100 answers/s offered in all.
    const PACE: Duration = Duration::from_millis(200);
    const BURST: usize = 20;
    const BURST_FOR: Duration = Duration::from_secs(2);
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_n(tmp.path(), "spread", "random", 120, &[]);
    let dir = ds.to_str().unwrap();
    let args = [
        dir,
        "--pairs",
        "5000",
        "--overlap",
        "3",
        "--gold",
        "0.05",
        "--active",
        "--every",
        "1500",
        "--ensemble",
        "5",
    ];
    let server = Annotate::try_start(&args, 0).expect("annotate starts");
    let port = server.port;
    let deadline = Instant::now() + DEADLINE;
    let stop = Arc::new(AtomicBool::new(false));
    let burst_stop = Arc::new(AtomicBool::new(false));
    // The training window, seen from /api/status every 100 ms; a burst of flat-out
    // annotators a second into it.
    let watch = {
        let (stop, burst_stop) = (stop.clone(), burst_stop.clone());
        std::thread::spawn(move || {
            let mut conn = KeepAlive::new(port, &[]);
            let mut from: Option<Instant> = None;
            let mut burst_window = None;
            while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
                let r = conn.request("GET", "/api/status", None).expect("status");
                let v: Value = serde_json::from_slice(&r.body).unwrap();
                let now = Instant::now();
                let training = !v["rounds"]["training"].is_null();
                if training && from.is_none() {
                    from = Some(now);
                    std::thread::sleep(Duration::from_secs(1));
                    let began = Instant::now();
                    let burst: Vec<_> = (0..BURST)
                        .map(|i| {
                            let burst_stop = burst_stop.clone();
                            std::thread::spawn(move || {
                                let name = format!("burst-{i:02}");
                                answer_until(
                                    port,
                                    &name,
                                    9000 + i as u64,
                                    Duration::ZERO,
                                    &burst_stop,
                                    deadline,
                                )
                            })
                        })
                        .collect();
                    std::thread::sleep(BURST_FOR);
                    burst_stop.store(true, Ordering::SeqCst);
                    let times: Vec<(Instant, f64)> =
                        burst.into_iter().flat_map(|h| h.join().unwrap()).collect();
                    burst_times(began, times);
                    burst_window = Some((began, Instant::now()));
                    continue;
                }
                // Round 1 is done when it is listed (round 2 may be training already:
                // the burst makes it due at once).
                let finished = !v["rounds"]["completed"].as_array().unwrap().is_empty();
                if from.is_some() && finished {
                    stop.store(true, Ordering::SeqCst);
                    return (from, Some(now), v, burst_window);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            stop.store(true, Ordering::SeqCst);
            (from, None, Value::Null, burst_window)
        })
    };
    let people: Vec<_> = (0..PEOPLE)
        .map(|i| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                answer_until(
                    port,
                    &format!("paced-{i:02}"),
                    7000 + i as u64,
                    PACE,
                    &stop,
                    deadline,
                )
            })
        })
        .collect();
    let times: Vec<(Instant, f64)> = people.into_iter().flat_map(|h| h.join().unwrap()).collect();
    let (from, to, last, burst) = watch.join().unwrap();
    let burst = burst.expect("the burst ran");
    let (from, to) = (
        from.expect("round 1 never started"),
        to.expect("round 1 did not finish within the deadline"),
    );
    let inside = sorted(
        times
            .iter()
            .filter(|(t, _)| *t >= from && *t <= to && !(*t >= burst.0 && *t <= burst.1))
            .map(|(_, ms)| *ms),
    );
    // Before the round, not after it: the burst's answers make round 2 due at once.
    let before = sorted(times.iter().filter(|(t, _)| *t < from).map(|(_, ms)| *ms));
    assert!(
        !inside.is_empty(),
        "no answer was acknowledged while the round trained"
    );
    let round = &last["rounds"]["completed"][0];
    println!(
        "annotate while a round trains: {PEOPLE} annotators at ~{} answers/s offered; round 1 (ensemble 5, {} labels) trained {:.1} s; \
         answer p50 {:.1} ms p99 {:.1} ms while it trained (the burst aside; {} answers), p50 {:.1} ms p99 {:.1} ms before it ({} answers)",
        PEOPLE as u64 * 1000 / PACE.as_millis() as u64,
        round["labels"],
        to.duration_since(from).as_secs_f64(),
        percentile(&inside, 0.5),
        percentile(&inside, 0.99),
        inside.len(),
        percentile(&before, 0.5),
        percentile(&before, 0.99),
        before.len(),
    );
    assert!(ds.join("annotations/rounds/1/round.json").exists());
    drop(server);
}

/// Prints the burst's figures (flat out while the round trains).
fn burst_times(began: Instant, times: Vec<(Instant, f64)>) {
    let took = began.elapsed().as_secs_f64();
    let ms = sorted(times.iter().map(|(_, ms)| *ms));
    assert!(!ms.is_empty(), "the burst got no answer in");
    println!(
        "annotate flat out while a round trains: {} answers in {took:.1} s ({:.0} answers/s); answer p50 {:.1} ms p99 {:.1} ms",
        ms.len(),
        ms.len() as f64 / took,
        percentile(&ms, 0.5),
        percentile(&ms, 0.99),
    );
}
