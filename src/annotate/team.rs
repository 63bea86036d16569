//! Team mode: many people on one server, each named by the page (the
//! `X-Mpeds-Annotator` header) or by their own token, each with their own journal
//! and queue ([`Assigner`]: every pair to K different people, never twice to one).
//!
//! The page is sent tickets, not query ids: a ticket is a keyed hash of the pair
//! (the key drawn once per dataset, in `annotations/ticket.key`), so it says nothing
//! of the pair's place in the list or whether it is gold, and an answer given before
//! a restart still finds its pair whatever the list became.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use serde_json::{json, Value};

use super::assign::{mix, Assigner, Item, Next, Refusal};
use super::journals::{GetError, Journals};
use super::rounds::{self, RoundConfig, Runner};
use super::server::{Request, Response};
use super::{clock_ms, now_ms, App, Query, Result};
use crate::data::annotations::{check_annotator, read_journals, Answer, Choice, ANNOTATIONS_DIR};
use crate::data::gold::GoldSet;
use crate::data::quality::QualityReport;
use crate::data::{atomic_write, DataError};
use crate::prefs::unordered;

/// How long the page waits before asking again when every pair left is held by
/// someone else.
pub const WAIT_MS: u64 = 3000;
/// Round k's pairs are numbered `k · ROUND_IDS + pair` in the journals, `pair`
/// being the row's id in `rounds/k/queries.parquet`.
pub const ROUND_IDS: u32 = 1_000_000;
/// The ticket key's file in the annotations directory.
pub const TICKET_KEY: &str = "ticket.key";
/// The status page's window for the answer rate.
const RATE_WINDOW_MS: i64 = 5 * 60 * 1000;

/// How a team session asks: the pairs, the gold pairs and their share, K, the
/// leases, and the active loop.
pub struct Setup<'a> {
    pub queries: &'a [Query],
    pub gold: Option<(&'a GoldSet, f64)>,
    pub overlap: usize,
    pub lease_ms: u64,
    pub active: Option<Active>,
}

/// `--active`: a round every `every` answers, trained on `threads` threads.
pub struct Active {
    pub every: u64,
    pub rounds: RoundConfig,
    pub threads: usize,
}

pub struct Team {
    dataset: PathBuf,
    overlap: usize,
    gold_share: Option<(usize, f64)>,
    /// The gold set the status page judges by: the session's, or one on disk.
    gold: Option<GoldSet>,
    journals: Journals,
    /// Short critical sections only: the journal's fsync happens outside it.
    state: Mutex<State>,
    /// The assigner's clock (leases): monotonic, unlike the wall clock.
    start: Instant,
    /// The status page's reading of the journals, kept until an answer comes in.
    quality: Mutex<Option<(u64, std::sync::Arc<Quality>)>>,
}

struct State {
    assigner: Assigner,
    key: u64,
    tickets: Vec<u64>,
    by_ticket: HashMap<u64, usize>,
    rounds: Option<Rounds>,
}

struct Rounds {
    runner: Runner,
    done: Vec<Value>,
    error: Option<String>,
}

struct Quality {
    report: QualityReport,
    /// Every answer's time (gold included), and each person's last.
    times: Vec<i64>,
    last: HashMap<String, i64>,
}

/// The dataset's ticket key: drawn at the first team session and kept in
/// `annotations/ticket.key`, so tickets stay the same across restarts and cannot be
/// computed from anything a labeller knows.
fn ticket_key(dataset: &Path) -> Result<u64> {
    let path = dataset.join(ANNOTATIONS_DIR).join(TICKET_KEY);
    match std::fs::read_to_string(&path) {
        Ok(text) => u64::from_str_radix(text.trim(), 16).map_err(|e| {
            DataError::new(
                &path,
                format!("not a ticket key ({e}): remove it to draw a new one"),
            )
            .into()
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            use std::hash::{BuildHasher, Hasher};
            // The std's randomly keyed SipHash, of the time: no rand crate for one number.
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_i64(now_ms());
            let key = h.finish();
            atomic_write(&path, format!("{key:016x}\n").as_bytes())?;
            Ok(key)
        }
        Err(e) => Err(DataError::new(&path, e).into()),
    }
}

/// An item's ticket: a keyed hash of what it asks (its pair, gold or not), so a
/// ticket handed out before a restart names the same pair after it whatever the
/// list around it became (other --pairs, --gold, rounds); 53 bits, which any JSON
/// reader (JavaScript's numbers too) holds exactly, so two pairs sharing one
/// (resolved by list order, which a restart may change) is a one in 10⁸ event even
/// for 100,000 pairs.
fn ticket(key: u64, it: &Item, attempt: u64) -> u64 {
    let (a, b) = unordered(it.a, it.b);
    let h = mix(key ^ ((a as u64) << 32 | b as u64));
    mix(h ^ (it.gold as u64) ^ attempt.wrapping_mul(0x9e37_79b9)) >> 11
}

fn round_items(k: u32, queries: &[Query]) -> Vec<Item> {
    queries
        .iter()
        .map(|q| Item {
            id: k * ROUND_IDS + q.id,
            a: q.a,
            b: q.b,
            gold: false,
        })
        .collect()
}

fn round_json(rec: &rounds::RoundRecord, added: usize) -> Value {
    json!({
        "k": rec.k, "labels": rec.labels, "queries": rec.queries,
        "added": added, "seconds": rec.seconds, "started_at": rec.started_at,
    })
}

impl State {
    /// Tickets for the items that have none yet.
    fn retick(&mut self) {
        let items = self.assigner.items();
        for (i, item) in items.iter().enumerate().skip(self.tickets.len()) {
            // A clash (one in 2⁵³ per pair of pairs) takes the next attempt.
            let t = (0..)
                .map(|n| ticket(self.key, item, n))
                .find(|t| !self.by_ticket.contains_key(t))
                .expect("a free ticket");
            self.tickets.push(t);
            self.by_ticket.insert(t, i);
        }
    }

    /// Takes in a round that finished: its pairs join the list, the ones nobody
    /// started are retired.
    fn poll_rounds(&mut self, now: u64) {
        let Some(r) = self.rounds.as_mut() else {
            return;
        };
        let mut refilled = false;
        while let Some(done) = r.runner.finished() {
            match done {
                Ok(round) => {
                    let rec = &round.record;
                    let added = self
                        .assigner
                        .refill(&round_items(rec.k, &round.queries), now);
                    eprintln!(
                        "round {}: trained on {} labels in {:.0} s; {added} new pairs asked",
                        rec.k, rec.labels, rec.seconds
                    );
                    r.done.push(round_json(rec, added));
                    r.error = None;
                    refilled = true;
                }
                Err(e) => {
                    eprintln!("a round failed: {e}");
                    r.error = Some(e);
                }
            }
        }
        // New items: their tickets.
        if refilled {
            self.retick();
        }
    }

    /// Starts the next round when it is due (`early`: now, if answers came in since
    /// the last); whether one is training.
    fn count(&mut self, early: bool) -> bool {
        let answers = self.assigner.total_answered();
        let Some(r) = self.rounds.as_mut() else {
            return false;
        };
        let started = if early {
            r.runner.start_early(answers)
        } else {
            r.runner.answered(answers)
        };
        if let Some(k) = started {
            eprintln!("round {k}: training on the labels of {answers} answers");
        }
        r.runner.training().is_some()
    }
}

impl Team {
    /// Lock the dataset's team (one team server per dataset) and rebuild who has
    /// answered what from every journal and the rounds on disk, so a restart, even
    /// after a SIGKILL, resumes each queue.
    pub fn open(dir: &Path, setup: Setup) -> Result<Team> {
        let journals = Journals::open(dir)?;
        // The first list is round 0: its ids are the queries' own.
        let mut items = round_items(0, setup.queries);
        if let Some((gold, _)) = setup.gold {
            items.extend(gold.pairs.iter().map(|g| Item {
                id: g.id,
                a: g.a,
                b: g.b,
                gold: true,
            }));
        }
        let share = setup.gold.map_or(0.0, |(_, f)| f);
        let key = ticket_key(dir)?;
        let mut assigner = Assigner::new(items, setup.overlap, setup.lease_ms)
            .with_gold_share(share)
            .with_secret(mix(key ^ 1));
        for (name, answers) in read_journals(dir)? {
            for a in answers {
                assigner.record(&name, a.a, a.b);
            }
        }
        let rounds = match setup.active {
            None => None,
            Some(active) => {
                let records = rounds::completed(dir)?;
                let mut done = Vec::new();
                for rec in &records {
                    let queries = rounds::round_queries(dir, rec.k)?;
                    // Before anyone asks: no leases, nothing being stored.
                    let added = assigner.refill(&round_items(rec.k, &queries), 0);
                    done.push(round_json(rec, added));
                }
                Some(Rounds {
                    runner: Runner::spawn(
                        dir.to_path_buf(),
                        &records,
                        active.rounds,
                        active.every,
                        active.threads,
                    )?,
                    done,
                    error: None,
                })
            }
        };
        let mut state = State {
            assigner,
            key,
            tickets: Vec::new(),
            by_ticket: HashMap::new(),
            rounds,
        };
        state.retick();
        // A restart past a round's due count starts it now.
        state.count(false);
        Ok(Team {
            dataset: dir.to_path_buf(),
            overlap: setup.overlap,
            gold_share: setup.gold.map(|(g, f)| (g.pairs.len(), f)),
            gold: match setup.gold {
                Some((g, _)) => Some(g.clone()),
                None => GoldSet::read(dir)?,
            },
            journals,
            state: Mutex::new(state),
            start: Instant::now(),
            quality: Mutex::new(None),
        })
    }

    pub fn dir(&self) -> PathBuf {
        self.dataset.join(ANNOTATIONS_DIR)
    }

    pub fn overlap(&self) -> usize {
        self.overlap
    }

    /// The list's pairs (gold and retired ones left out).
    pub fn pairs(&self) -> usize {
        self.lock().assigner.counts(clock_ms(self.start)).pairs
    }

    pub fn total_answered(&self) -> usize {
        self.lock().assigner.total_answered() as usize
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn progress(st: &State, name: &str) -> Value {
        let (answered, total) = st.assigner.progress(name);
        json!({ "answered": answered, "total": total })
    }
}

/// Who is asking: the owner of the personal token, else the name the page sends.
/// A missing or bad name is a 400 the page answers with its name form.
pub(super) fn who(req: &Request, owner: Option<&str>) -> std::result::Result<String, Response> {
    if let Some(name) = owner {
        return Ok(name.to_string());
    }
    let need = |msg: String| Response::json(400, &json!({ "error": msg, "need_name": true }));
    match req.header("x-mpeds-annotator") {
        None | Some("") => Err(need(
            "say who you are: send your name as X-Mpeds-Annotator".into(),
        )),
        Some(name) => check_annotator(name)
            .map(|()| name.to_string())
            .map_err(need),
    }
}

/// The person's journal, or why it cannot be written: 409 when a single-annotator
/// server is labelling under the same name.
fn journal(
    team: &Team,
    name: &str,
) -> std::result::Result<std::sync::Arc<super::journals::Held>, Response> {
    team.journals.get(name).map_err(|e| match e {
        GetError::Held(_) => {
            Response::error(409, &format!("{name} is labelling on another server"))
        }
        GetError::Data(e) => Response::error(500, &format!("cannot open the journal: {e}")),
    })
}

pub(super) fn next(app: &App, team: &Team, name: &str) -> Response {
    // Opened (and locked) now, so that a name taken by another server is said at
    // once, not after the first answer.
    if let Err(refused) = journal(team, name) {
        return refused;
    }
    let now = clock_ms(team.start);
    let mut st = team.lock();
    st.poll_rounds(now);
    let step = st.assigner.next(name, now);
    let progress = Team::progress(&st, name);
    let i = match step {
        Next::Ask(i) => i,
        // In the active loop the list is not done while a round can refill it: one
        // training, or one started now on the answers since the last.
        Next::Done if !st.count(true) => {
            return Response::json(200, &json!({ "done": true, "progress": progress }));
        }
        Next::Wait | Next::Done => {
            return Response::json(
                200,
                &json!({ "done": false, "wait_ms": WAIT_MS, "progress": progress }),
            )
        }
    };
    let it = st.assigner.items()[i];
    let ticket = st.tickets[i];
    drop(st);
    let q = Query {
        id: it.id,
        a: it.a,
        b: it.b,
    };
    // A gold pair is sent exactly like any other.
    let mut v = super::routes::pair_json(app, &q, name, progress);
    v["query"] = json!(ticket);
    v["team"] = json!(true);
    Response::json(200, &v)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AnswerBody {
    /// The ticket.
    query: u64,
    choice: Choice,
    /// How long the pair was on show (the page's monotonic clock): the server
    /// subtracts it from its own time, so both times in the journal are the
    /// server's, whatever the browser's clock says.
    #[serde(default)]
    elapsed_ms: Option<i64>,
    /// The page's wall clock, used only without `elapsed_ms`.
    #[serde(default)]
    shown_at_ms: Option<i64>,
}

pub(super) fn answer(team: &Team, name: &str, req: &Request) -> Response {
    let body: AnswerBody = match serde_json::from_slice(&req.body) {
        Ok(b) => b,
        Err(e) => return Response::error(400, &format!("bad answer: {e}")),
    };
    let Some(i) = team.lock().by_ticket.get(&body.query).copied() else {
        // A 409, so the page moves on: most often a pair a restart with another
        // --pairs took off the list while it was on show.
        return Response::error(409, "this pair is no longer asked");
    };
    let held = match journal(team, name) {
        Ok(h) => h,
        Err(refused) => return refused,
    };
    // 1. Reserve under the lock: the place is held and the pair marked seen before
    // the lock is let go, so no interleaving takes a pair past K or gives it twice.
    let (reservation, it) = {
        let mut st = team.lock();
        let r = st.assigner.reserve(name, i, clock_ms(team.start));
        (r, st.assigner.items()[i])
    };
    let reservation = match reservation {
        Ok(r) => r,
        Err(Refusal::Seen) => return Response::error(409, "this pair is already answered"),
        Err(Refusal::Full) => return Response::error(409, "this pair went to someone else"),
        Err(Refusal::Unknown) => return Response::error(400, "no such query"),
    };
    let answered_at_ms = now_ms();
    let shown_at_ms = match (body.elapsed_ms, body.shown_at_ms) {
        (Some(e), _) => answered_at_ms - e.clamp(0, answered_at_ms),
        (None, Some(s)) => s,
        (None, None) => answered_at_ms,
    };
    let record = Answer {
        query: it.id,
        a: it.a,
        b: it.b,
        choice: body.choice,
        annotator: name.to_string(),
        shown_at_ms,
        answered_at_ms,
        gold: it.gold,
    };
    // 2. The fsync, outside the assigner's lock (routes run on the blocking pool).
    let stored = held.append(&record);
    // 3. Commit, or give the place back.
    let mut st = team.lock();
    match stored {
        Ok(line) => {
            st.assigner.commit(reservation);
            st.count(false);
            let progress = Team::progress(&st, name);
            Response::json(
                200,
                &json!({ "ok": true, "line": line, "progress": progress }),
            )
        }
        Err(e) => {
            st.assigner.fail(reservation);
            Response::error(500, &format!("the answer was not stored: {e}"))
        }
    }
}

impl Team {
    /// The journals read for the status page: again only when answers came in.
    fn quality(&self, answers: u64) -> Result<std::sync::Arc<Quality>> {
        let mut cache = self.quality.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((n, q)) = cache.as_ref() {
            if *n == answers {
                return Ok(q.clone());
            }
        }
        let by = read_journals(&self.dataset)?;
        let times: Vec<i64> = by
            .iter()
            .flat_map(|(_, l)| l.iter().map(|a| a.answered_at_ms))
            .collect();
        let last = by
            .iter()
            .filter_map(|(n, l)| Some((n.clone(), l.iter().map(|a| a.answered_at_ms).max()?)))
            .collect();
        let q = Quality {
            report: QualityReport::of_answers(&by, self.gold.as_ref()),
            times,
            last,
        };
        let q = std::sync::Arc::new(q);
        *cache = Some((answers, q.clone()));
        Ok(q)
    }
}

/// `GET /api/status`: how the list stands, each person's quality (from the
/// journals), the rounds. Anyone with access sees everyone's rows, but someone
/// let in by a personal token sees nobody's gold figures.
pub(super) fn status(team: &Team, personal: bool) -> Response {
    let now = clock_ms(team.start);
    let mut st = team.lock();
    st.poll_rounds(now);
    let counts = st.assigner.counts(now);
    let rounds = st.rounds.as_ref().map(|r| {
        json!({
            "every": r.runner.every(),
            "training": r.runner.training(),
            "training_for_s": r.runner.training_for(),
            "completed": r.done,
            "error": r.error,
        })
    });
    drop(st);
    // Off the lock: answers keep coming while the journals are read.
    let quality = match team.quality(counts.answers + counts.gold_answers) {
        Ok(q) => q,
        Err(e) => return Response::error(500, &format!("cannot read the journals: {e}")),
    };
    let st = team.lock();
    let annotators: Vec<Value> = quality
        .report
        .annotators
        .iter()
        .map(|row| {
            let mut v = serde_json::to_value(row).expect("a quality row serialises");
            if personal {
                // Watching one's own gold score after each answer would tell which
                // pairs are gold and which side is right.
                for k in ["gold_answered", "gold_correct", "gold_accuracy"] {
                    v[k] = Value::Null;
                }
            }
            v["holding"] = json!(st.assigner.holding(&row.annotator, now));
            v["last_answer_at_ms"] = json!(quality.last.get(&row.annotator));
            v
        })
        .collect();
    drop(st);
    let mut pairs = serde_json::to_value(counts).expect("counts serialise");
    if personal {
        // One's answer counted as the list's or as gold would tell which it was.
        pairs["answers"] = json!(counts.answers + counts.gold_answers);
        pairs["gold_answers"] = Value::Null;
    }
    let since = now_ms() - RATE_WINDOW_MS;
    let recent = quality.times.iter().filter(|&&t| t >= since).count();
    Response::json(
        200,
        &json!({
            "overlap": team.overlap,
            "pairs": pairs,
            "gold": team.gold_share.map(|(pairs, share)| json!({ "pairs": pairs, "share": share })),
            "answers_last_5_min": recent,
            "annotators": annotators,
            "pairwise": quality.report.pairwise,
            "team": quality.report.team,
            "rounds": rounds,
        }),
    )
}
