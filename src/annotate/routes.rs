//! The routes: who may ask (token, then Host), then the page, the next pair, an
//! answer; single mode here, team mode in [`super::team`].

use serde_json::{json, Value};

use super::auth::{is_loopback_host, same, token_owner};
use super::server::{Request, Response};
use super::{now_ms, team, Access, App, Mode, Progress, Query, Single};
use crate::data::annotations::{Answer, Choice};

const PAGE: &str = include_str!("page.html");
const STATUS_PAGE: &str = include_str!("status.html");

/// A refused credential or Host closes its connection: a client without access
/// cannot hold one of the server's connection slots by asking again and again.
pub(super) fn route(app: &App, req: &Request) -> Response {
    let given = req.header("x-mpeds-token").or_else(|| req.param("token"));
    // A personal token is also the person's name.
    let owner = match &app.access {
        Access::Open => None,
        Access::Shared(t) => {
            if !given.is_some_and(|g| same(g.as_bytes(), t.as_bytes())) {
                return Response::error(401, "missing or wrong token").closing();
            }
            None
        }
        Access::PerAnnotator(people) => match given.and_then(|g| token_owner(people, g)) {
            Some(name) => Some(name),
            None => return Response::error(401, "missing or wrong token").closing(),
        },
    };
    if app.check_host && !req.header("host").is_some_and(is_loopback_host) {
        return Response::error(403, "the Host header must name the loopback").closing();
    }
    match (req.method.as_str(), req.path.as_str(), &app.mode) {
        ("GET", "/", _) => Response::html(PAGE),
        ("GET", "/api/next", Mode::Single(one)) => next(app, one),
        ("POST", "/api/answer", Mode::Single(one)) => match json_body(req) {
            Ok(()) => answer(app, one, req),
            Err(refused) => refused,
        },
        ("GET", "/api/next", Mode::Team(t)) => match team::who(req, owner) {
            Ok(name) => team::next(app, t, &name),
            Err(refused) => refused,
        },
        ("POST", "/api/answer", Mode::Team(t)) => {
            match json_body(req).and_then(|()| team::who(req, owner)) {
                Ok(name) => team::answer(t, &name, req),
                Err(refused) => refused,
            }
        }
        ("GET", "/status", Mode::Team(_)) => Response::html(STATUS_PAGE),
        ("GET", "/api/status", Mode::Team(t)) => team::status(t, owner.is_some()),
        ("GET", "/status" | "/api/status", Mode::Single(_)) => Response::error(
            404,
            "the status page is a team server's: leave out --annotator",
        ),
        (_, "/" | "/api/next" | "/api/answer" | "/status" | "/api/status", _) => {
            Response::error(405, "method not allowed")
        }
        _ => Response::error(404, "not found"),
    }
}

/// A cross-site form can post text/plain but not application/json (that needs a
/// CORS preflight this server never grants).
fn json_body(req: &Request) -> Result<(), Response> {
    if req.header("content-type").is_some_and(|c| {
        c.split(';')
            .next()
            .is_some_and(|m| m.trim() == "application/json")
    }) {
        Ok(())
    } else {
        Err(Response::error(415, "send the answer as application/json"))
    }
}

fn progress_json(p: &Progress, total: usize) -> Value {
    json!({ "answered": p.answered(), "total": total })
}

fn next(app: &App, one: &Single) -> Response {
    let p = one.progress.lock().unwrap_or_else(|e| e.into_inner());
    let total = app.queries.len();
    let Some(i) = p.done.iter().position(|&d| !d) else {
        return Response::json(
            200,
            &json!({ "done": true, "progress": progress_json(&p, total) }),
        );
    };
    let q = app.queries[i];
    let progress = progress_json(&p, total);
    drop(p);
    Response::json(200, &pair_json(app, &q, &one.annotator, progress))
}

/// The pair as the page is shown it (single mode's query id; team mode swaps in
/// the ticket).
pub(super) fn pair_json(app: &App, q: &Query, annotator: &str, progress: Value) -> Value {
    let scenario = app.scenario.as_deref();
    let (left, right) = (
        app.frames.episode_json(&app.spec, scenario, q.a),
        app.frames.episode_json(&app.spec, scenario, q.b),
    );
    let entities = app.frames.entities_json(scenario, q.a);
    // The episode ids stay on the server: the labeller sees only the behaviour.
    json!({
        "done": false,
        "query": q.id,
        "env": app.spec.name,
        "agents": app.spec.agents,
        "actions": app.spec.actions,
        "obs_dims": app.spec.obs_dims,
        "annotator": annotator,
        "entities": entities,
        "left": left,
        "right": right,
        "progress": progress,
    })
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct AnswerBody {
    query: u32,
    choice: Choice,
    shown_at_ms: i64,
}

fn answer(app: &App, one: &Single, req: &Request) -> Response {
    let body: AnswerBody = match serde_json::from_slice(&req.body) {
        Ok(b) => b,
        Err(e) => return Response::error(400, &format!("bad answer: {e}")),
    };
    let Some(&i) = app.by_id.get(&body.query) else {
        return Response::error(400, "no such query");
    };
    let q = app.queries[i];
    let mut p = one.progress.lock().unwrap_or_else(|e| e.into_inner());
    if p.done[i] {
        return Response::error(409, "this pair is already answered");
    }
    let record = Answer {
        query: q.id,
        a: q.a,
        b: q.b,
        choice: body.choice,
        annotator: one.annotator.clone(),
        shown_at_ms: body.shown_at_ms,
        answered_at_ms: now_ms(),
        gold: false,
    };
    // Synced to disk when it returns: only then may the page move on.
    if let Err(e) = p.journal.append(&record) {
        return Response::error(500, &format!("the answer was not stored: {e}"));
    }
    p.done[i] = true;
    Response::json(
        200,
        &json!({ "ok": true, "progress": progress_json(&p, app.queries.len()) }),
    )
}
