//! Team mode: many people on one server, each named by the page (the
//! `X-Mpeds-Annotator` header) or by their own token, each with their own journal
//! and queue ([`Assigner`]: every pair to K different people, never twice to one).
//!
//! The page is sent tickets, not query ids: a ticket is drawn per pair from the
//! seed, so it says nothing of the pair's place in the list, and it is stable across
//! restarts (the list is), so an answer given before a restart still finds its pair.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use serde_json::{json, Value};

use super::assign::{Assigner, Item, Next, Refusal};
use super::journals::Journals;
use super::server::{Request, Response};
use super::{all_answers, clock_ms, now_ms, App, Query, Result};
use crate::data::annotations::{check_annotator, Answer, Choice, ANNOTATIONS_DIR};
use crate::rng::Rng;

/// How long the page waits before asking again when every pair left is held by
/// someone else.
pub const WAIT_MS: u64 = 3000;

pub struct Team {
    dir: PathBuf,
    overlap: usize,
    journals: Journals,
    /// Short critical sections only: the journal's fsync happens outside it.
    assigner: Mutex<Assigner>,
    tickets: Vec<u32>,
    by_ticket: HashMap<u32, usize>,
    /// The assigner's clock (leases): monotonic, unlike the wall clock.
    start: Instant,
}

/// One ticket per query, from stream 3 of the seed (0 draws the pairs), distinct.
fn tickets(n: usize, seed: u64) -> Vec<u32> {
    let mut rng = Rng::stream(seed, 3);
    let mut seen = HashSet::new();
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        // 31 bits: any JSON reader holds it exactly.
        let t = (rng.next_u64() >> 33) as u32;
        if seen.insert(t) {
            out.push(t);
        }
    }
    out
}

impl Team {
    /// Lock the dataset's team (one team server per dataset) and rebuild who has
    /// answered what from every journal, so a restart, even after a SIGKILL, resumes
    /// each queue.
    pub fn open(
        dir: &Path,
        queries: &[Query],
        overlap: usize,
        lease_ms: u64,
        seed: u64,
    ) -> Result<Team> {
        let journals = Journals::open(dir)?;
        let items = queries
            .iter()
            .map(|q| Item {
                id: q.id,
                a: q.a,
                b: q.b,
            })
            .collect();
        let mut assigner = Assigner::new(items, overlap, lease_ms);
        for (name, a) in all_answers(dir)? {
            assigner.record(&name, a.a, a.b);
        }
        let tickets = tickets(queries.len(), seed);
        let by_ticket = tickets.iter().enumerate().map(|(i, &t)| (t, i)).collect();
        Ok(Team {
            dir: dir.join(ANNOTATIONS_DIR),
            overlap,
            journals,
            assigner: Mutex::new(assigner),
            tickets,
            by_ticket,
            start: Instant::now(),
        })
    }

    pub fn dir(&self) -> PathBuf {
        self.dir.clone()
    }

    pub fn overlap(&self) -> usize {
        self.overlap
    }

    pub fn total_answered(&self) -> usize {
        self.lock().total_answered() as usize
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Assigner> {
        self.assigner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn progress(&self, a: &Assigner, name: &str) -> Value {
        json!({ "answered": a.answered_by(name), "total": a.items().len() })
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
    team.journals.get(name).map_err(|e| {
        let msg = e.to_string();
        // journals.rs words a held lock this way; anything else is the disk's fault.
        if msg.contains("one server per annotator") {
            Response::error(409, &format!("{name} is labelling on another server"))
        } else {
            Response::error(500, &format!("cannot open the journal: {msg}"))
        }
    })
}

pub(super) fn next(app: &App, team: &Team, name: &str) -> Response {
    // Opened (and locked) now, so that a name taken by another server is said at
    // once, not after the first answer.
    if let Err(refused) = journal(team, name) {
        return refused;
    }
    let mut a = team.lock();
    let step = a.next(name, clock_ms(team.start));
    let progress = team.progress(&a, name);
    drop(a);
    let i = match step {
        Next::Ask(i) => i,
        Next::Wait => {
            return Response::json(
                200,
                &json!({ "done": false, "wait_ms": WAIT_MS, "progress": progress }),
            )
        }
        Next::Done => return Response::json(200, &json!({ "done": true, "progress": progress })),
    };
    let q = app.queries[i];
    let mut v = super::routes::pair_json(app, &q, name, progress);
    v["query"] = json!(team.tickets[i]);
    v["team"] = json!(true);
    Response::json(200, &v)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AnswerBody {
    /// The ticket.
    query: u32,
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

pub(super) fn answer(app: &App, team: &Team, name: &str, req: &Request) -> Response {
    let body: AnswerBody = match serde_json::from_slice(&req.body) {
        Ok(b) => b,
        Err(e) => return Response::error(400, &format!("bad answer: {e}")),
    };
    let Some(&i) = team.by_ticket.get(&body.query) else {
        return Response::error(400, "no such query");
    };
    let held = match journal(team, name) {
        Ok(h) => h,
        Err(refused) => return refused,
    };
    // 1. Reserve under the lock: the place is held and the pair marked seen before
    // the lock is let go, so no interleaving takes a pair past K or gives it twice.
    let reservation = match team.lock().reserve(name, i, clock_ms(team.start)) {
        Ok(r) => r,
        Err(Refusal::Seen) => return Response::error(409, "this pair is already answered"),
        Err(Refusal::Full) => return Response::error(409, "this pair went to someone else"),
        Err(Refusal::Unknown) => return Response::error(400, "no such query"),
    };
    let q = app.queries[i];
    let answered_at_ms = now_ms();
    let shown_at_ms = match (body.elapsed_ms, body.shown_at_ms) {
        (Some(e), _) => answered_at_ms - e.clamp(0, answered_at_ms),
        (None, Some(s)) => s,
        (None, None) => answered_at_ms,
    };
    let record = Answer {
        query: q.id,
        a: q.a,
        b: q.b,
        choice: body.choice,
        annotator: name.to_string(),
        shown_at_ms,
        answered_at_ms,
        gold: false,
    };
    // 2. The fsync, outside the assigner's lock (routes run on the blocking pool).
    let stored = held.append(&record);
    // 3. Commit, or give the place back.
    let mut a = team.lock();
    match stored {
        Ok(line) => {
            a.commit(reservation);
            let progress = team.progress(&a, name);
            Response::json(
                200,
                &json!({ "ok": true, "line": line, "progress": progress }),
            )
        }
        Err(e) => {
            a.fail(reservation);
            Response::error(500, &format!("the answer was not stored: {e}"))
        }
    }
}
