//! `mpeds annotate`: a person compares pairs of episodes in a browser.
//!
//! A small HTTP server ([`server`]: hyper on tokio, keep-alive, bounded requests)
//! serves one embedded page and two JSON endpoints:
//!
//! - `GET /` the page (`page.html`: inline JS and CSS, nothing loaded from elsewhere);
//! - `GET /api/next` the next unanswered pair: both episodes as frames of entity
//!   positions decoded from the observations ([`crate::env::Scenario::scene`]), and
//!   the progress; or `{"done": true, ...}`. Rewards and returns are never sent;
//! - `POST /api/answer` `{"query", "choice": "a"|"b"|"tie"|"skip", "shown_at_ms"}`:
//!   appended to the annotator's journal ([`crate::data::annotations`]) and synced
//!   to disk before the 200 goes out, so the page never moves on from an answer that
//!   is not stored, and a crash loses at most the answer in flight.
//!
//! A restart reads the journal and skips every query already answered (matched by
//! query id *and* episodes, so another query set never collides). Several annotators
//! run one server each, on the same dataset, on different ports.
//!
//! Security: loopback by default, where the Host header must name the loopback
//! (DNS rebinding); any other address needs a token, checked on every request
//! (`X-Mpeds-Token` header or `?token=`). POSTs must be `application/json`, which a
//! cross-site form cannot send. No file is ever served: the routes are the three above.

pub mod assign;
pub mod auth;
mod frames;
pub mod journals;
pub mod rounds;
mod routes;
pub mod server;

use std::collections::{HashMap, HashSet};
use std::net::{IpAddr, SocketAddr, TcpListener, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::data::annotations::{read_journal, Journal};
use crate::data::{DataError, Dataset};
use crate::env::{EnvSpec, Scenario};
use crate::rng::Rng;
use frames::Frames;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("{0}")]
    Setup(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

pub use crate::data::queries::{read_queries, Query};

/// Which pairs to ask.
#[derive(Clone, Debug)]
pub enum Queries {
    /// `pairs` distinct pairs drawn uniformly over the episodes (table order).
    Drawn { pairs: usize, seed: u64 },
    /// A queries file (`mpeds query`): columns `pair`, `a`, `b` (and `score`).
    File(PathBuf),
}

#[derive(Clone, Debug)]
pub struct Config {
    pub dir: PathBuf,
    pub annotator: String,
    pub queries: Queries,
    pub host: String,
    pub port: u16,
    pub token: Option<String>,
}

/// `pairs` pairs of distinct episodes, no pair (in either order) twice: the draws of
/// [`crate::prefs::draw_pairs`] on stream (seed, 0) with repeats passed over. The
/// query id is the position in this list.
pub fn draw_queries(ids: &[u32], pairs: usize, seed: u64) -> Result<Vec<Query>, String> {
    let n = ids.len();
    let possible = n * n.saturating_sub(1) / 2;
    if n < 2 || pairs > possible {
        return Err(format!(
            "--pairs {pairs}: the dataset's {n} episodes make only {possible} distinct pairs"
        ));
    }
    let mut rng = Rng::stream(seed, 0);
    let mut seen = HashSet::new();
    let mut out = Vec::with_capacity(pairs);
    while out.len() < pairs {
        let (i, j) = crate::prefs::draw_pairs(n, 1, &mut rng)[0];
        if seen.insert((i.min(j), i.max(j))) {
            let id = out.len() as u32;
            out.push(Query {
                id,
                a: ids[i as usize],
                b: ids[j as usize],
            });
        }
    }
    Ok(out)
}

pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Everything a request needs; the mutable part behind one lock, so answers are
/// appended one at a time.
struct App {
    spec: EnvSpec,
    /// The built-in env's scene decoder; `None` for a foreign spec, whose episodes
    /// the page shows as action strips and observation sparklines.
    scenario: Option<Box<dyn Scenario>>,
    annotator: String,
    token: Option<String>,
    /// Without a token (loopback), the Host header must name the loopback.
    check_host: bool,
    queries: Vec<Query>,
    by_id: HashMap<u32, usize>,
    frames: Frames,
    progress: Mutex<Progress>,
    /// Held (locked) while the server runs.
    _lock: std::fs::File,
}

struct Progress {
    journal: Journal,
    done: Vec<bool>,
}

impl Progress {
    fn answered(&self) -> usize {
        self.done.iter().filter(|&&d| d).count()
    }
}

/// A server ready to run: the dataset read, the journal open, the socket bound.
pub struct Server {
    listener: TcpListener,
    app: Arc<App>,
}

/// Where the server stands at start, for the CLI to print.
#[derive(Clone, Debug)]
pub struct Status {
    pub addr: SocketAddr,
    pub url: String,
    pub total: usize,
    pub answered: usize,
    pub journal: PathBuf,
}

impl Server {
    pub fn new(cfg: &Config) -> Result<Server> {
        let addrs: Vec<SocketAddr> = (cfg.host.as_str(), cfg.port)
            .to_socket_addrs()
            .map_err(|e| Error::Setup(format!("--host {}: {e}", cfg.host)))?
            .collect();
        let loopback = !addrs.is_empty() && addrs.iter().all(|a| a.ip().is_loopback());
        if !loopback && cfg.token.is_none() {
            return Err(Error::Setup(format!(
                "--host {} is reachable from other machines: give --token T (the page then opens as http://HOST:PORT/?token=T)",
                cfg.host
            )));
        }
        if cfg
            .token
            .as_deref()
            .is_some_and(|t| t.len() < 8 || !t.bytes().all(|b| b.is_ascii_graphic()))
        {
            return Err(Error::Setup(
                "--token must be at least 8 printable characters without spaces".into(),
            ));
        }
        let ds = Dataset::open(&cfg.dir)?;
        let spec = ds.spec().clone();
        let scenario = spec.kind.map(|k| k.scenario());
        let ids = ds.episode_ids()?;
        let queries = match &cfg.queries {
            Queries::Drawn { pairs, seed } => {
                draw_queries(&ids, *pairs, *seed).map_err(Error::Setup)?
            }
            Queries::File(path) => read_queries(path, &ds, &ids.iter().copied().collect())?,
        };
        let journal = Journal::open(&cfg.dir, &cfg.annotator)?;
        // One server per annotator and dataset: two would ask the same pairs and both
        // append them. The lock goes with the process, however it ends.
        let lock =
            std::fs::File::open(journal.path()).map_err(|e| DataError::new(journal.path(), e))?;
        if let Err(std::fs::TryLockError::WouldBlock) = lock.try_lock() {
            return Err(Error::Data(DataError::new(
                journal.path(),
                format!(
                    "another `mpeds annotate` is labelling as {} (one server per annotator)",
                    cfg.annotator
                ),
            )));
        }
        // Opening dropped a cut last line, so everything left is a whole answer.
        let (answers, _) = read_journal(journal.path())?;
        let given: HashSet<(u32, u32, u32)> = answers.iter().map(|a| (a.query, a.a, a.b)).collect();
        let done: Vec<bool> = queries
            .iter()
            .map(|q| given.contains(&(q.id, q.a, q.b)))
            .collect();
        let wanted: HashSet<u32> = queries.iter().flat_map(|q| [q.a, q.b]).collect();
        let frames = Frames::load(&ds, &spec, &wanted, scenario.is_none())?;
        let listener = TcpListener::bind(&addrs[..]).map_err(|e| {
            Error::Setup(format!("cannot listen on {}:{}: {e}", cfg.host, cfg.port))
        })?;
        let by_id = queries.iter().enumerate().map(|(i, q)| (q.id, i)).collect();
        Ok(Server {
            listener,
            app: Arc::new(App {
                spec,
                scenario,
                annotator: cfg.annotator.clone(),
                token: cfg.token.clone(),
                check_host: cfg.token.is_none(),
                queries,
                by_id,
                frames,
                progress: Mutex::new(Progress { journal, done }),
                _lock: lock,
            }),
        })
    }

    pub fn status(&self) -> Status {
        let addr = self
            .listener
            .local_addr()
            .expect("bound socket has an address");
        let p = self.app.progress.lock().unwrap_or_else(|e| e.into_inner());
        let host = match addr.ip() {
            IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        };
        let token = self
            .app
            .token
            .as_ref()
            .map_or(String::new(), |t| format!("?token={t}"));
        Status {
            addr,
            url: format!("http://{host}:{}/{token}", addr.port()),
            total: self.app.queries.len(),
            answered: p.answered(),
            journal: p.journal.path().to_path_buf(),
        }
    }

    /// Serve until the process ends (Ctrl-C or a kill: every acknowledged answer is
    /// already on disk, so there is nothing to shut down).
    pub fn run(self) -> Result<()> {
        let app = self.app;
        server::run(self.listener, move |req| routes::route(&app, req))
            .map_err(|e| Error::Setup(format!("the server stopped: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawn_queries_are_distinct_pairs_of_distinct_episodes() {
        let ids: Vec<u32> = (100..105).collect();
        let q = draw_queries(&ids, 10, 3).unwrap();
        assert_eq!(q.len(), 10);
        let pairs: HashSet<(u32, u32)> = q.iter().map(|q| (q.a.min(q.b), q.a.max(q.b))).collect();
        assert_eq!(pairs.len(), 10);
        assert!(q
            .iter()
            .all(|q| q.a != q.b && ids.contains(&q.a) && ids.contains(&q.b)));
        assert_eq!(
            q.iter().map(|q| q.id).collect::<Vec<_>>(),
            (0..10).collect::<Vec<_>>()
        );
        // The same seed draws the same list; the first draws are draw_pairs' own.
        assert_eq!(draw_queries(&ids, 10, 3).unwrap(), q);
        let (a, b) = crate::prefs::draw_pairs(5, 1, &mut Rng::stream(3, 0))[0];
        assert_eq!((q[0].a, q[0].b), (ids[a as usize], ids[b as usize]));
        assert!(draw_queries(&ids, 11, 3).is_err());
    }
}
