//! `mpeds annotate`: a person compares pairs of episodes in a browser.
//!
//! A small HTTP server ([`server`]: hyper on tokio, keep-alive, bounded requests)
//! serves an embedded page and JSON endpoints:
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
//! Two modes. Single (`--annotator NAME`): one queue, every pair in order; a restart
//! reads the journal and skips every query already answered (matched by query id
//! *and* episodes, so another query set never collides). Team (the default,
//! [`team`]): each person is named by the page (`X-Mpeds-Annotator`) or by their
//! own token, has their own journal, and is given pairs by the [`assign::Assigner`]
//! (each pair to K people, never twice to one, leases); `query` is then a ticket,
//! the answer may carry `elapsed_ms` (both times go on the server's clock) and its
//! 200 names the journal `line`; `/api/next` may say `{"done": false, "wait_ms"}`.
//! A restart rebuilds the assigner from every journal.
//!
//! A team server also serves `GET /status` (`status.html`) and `GET /api/status`:
//! how the list stands and each person's quality ([`crate::data::quality`]: gold
//! accuracy, κ, times, tie and skip rates). With `--gold`, gold pairs
//! ([`crate::data::gold`]) ride in each person's queue, sent like any other pair;
//! with `--active`, [`rounds`] retrain a reward ensemble in the background and
//! refill the list.
//!
//! Security: loopback by default, where the Host header must name the loopback
//! (DNS rebinding); any other address needs a token, checked on every request
//! (`X-Mpeds-Token` header or `?token=`): one shared, or one per person
//! (`--annotators`). POSTs must be `application/json`, which a cross-site form
//! cannot send, and the name header cannot be sent cross-site either (no CORS is
//! ever granted). No file is ever served: the routes are the ones above.

pub mod assign;
pub mod auth;
mod frames;
pub mod journals;
pub mod rounds;
mod routes;
pub mod server;
mod team;

use std::collections::{HashMap, HashSet};
use std::net::{IpAddr, SocketAddr, TcpListener, ToSocketAddrs};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crate::data::annotations::{read_journal, read_journals, Journal};
use crate::data::{DataError, Dataset};
use crate::env::{EnvSpec, Scenario};
use crate::rng::Rng;
use frames::Frames;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Round(#[from] rounds::RoundError),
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
    /// `Some`: one annotator, every pair in order (single mode). `None`: a team,
    /// each person named by the page or by their token.
    pub annotator: Option<String>,
    pub queries: Queries,
    pub host: String,
    pub port: u16,
    /// One token for everyone.
    pub token: Option<String>,
    /// Team mode: each pair goes to this many different people.
    pub overlap: usize,
    /// Team mode: `(name, token)` per person; the token names them.
    pub annotators: Option<Vec<(String, String)>>,
    /// Team mode: how long a pair handed out stays held for its person.
    pub lease_ms: u64,
    /// Team mode: gold pairs mixed in.
    pub gold: Option<Gold>,
    /// Team mode: the active loop.
    pub active: Option<ActiveConfig>,
}

/// `--gold F`: a share of each person's pairs are gold pairs (quality control).
#[derive(Clone, Debug)]
pub struct Gold {
    /// The share of each person's pairs (0 < F ≤ 0.5).
    pub share: f64,
    /// How many gold pairs the set has (each person answers each at most once).
    pub pairs: usize,
    /// Their true returns differ by at least this many standard deviations.
    pub margin: f64,
}

/// `--active`: rounds of reward training and disagreement queries while people label.
#[derive(Clone, Debug)]
pub struct ActiveConfig {
    /// A round every this many answers (gold left out).
    pub every: u64,
    pub ensemble: usize,
    /// Pairs each round asks (default: enough for the next round's answers twice).
    pub round_pairs: Option<usize>,
    /// `reward train --max-updates` (default: the env's).
    pub max_updates: Option<u64>,
    /// Whose labels rounds train on (`--min-gold`, `--min-gold-answers`).
    pub min_gold: Option<crate::data::annotations::MinGold>,
    /// The first pairs come from this model's disagreement, not a uniform draw.
    pub reward_model: Option<PathBuf>,
}

/// A pair handed out and not answered is held this long (team mode), so a reload
/// or a short break finds the same pair, and a person who leaves frees it.
pub const DEFAULT_LEASE_MS: u64 = 15 * 60 * 1000;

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
    access: Access,
    /// On the loopback without a shared token, the Host header must name the
    /// loopback (DNS rebinding).
    check_host: bool,
    queries: Vec<Query>,
    by_id: HashMap<u32, usize>,
    frames: Frames,
    mode: Mode,
}

/// Who may ask.
enum Access {
    /// The loopback, no token.
    Open,
    /// One token for everyone (`--token`).
    Shared(String),
    /// `--annotators FILE`: each person's token names them.
    PerAnnotator(Vec<(String, String)>),
}

enum Mode {
    Single(Single),
    Team(Box<team::Team>),
}

/// `--annotator NAME`: one queue, every pair in order.
struct Single {
    annotator: String,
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
    /// Team mode with `--annotators`: each person's URL (with their token).
    pub urls: Vec<(String, String)>,
    pub total: usize,
    /// Single mode: answers given; team mode: answers stored for the pairs (each
    /// pair counts up to its overlap).
    pub answered: usize,
    /// Single mode: the journal; team mode: the directory of the journals.
    pub journal: PathBuf,
    /// Team mode: how many people answer each pair.
    pub overlap: Option<usize>,
}

impl Server {
    pub fn new(cfg: &Config) -> Result<Server> {
        let addrs: Vec<SocketAddr> = (cfg.host.as_str(), cfg.port)
            .to_socket_addrs()
            .map_err(|e| Error::Setup(format!("--host {}: {e}", cfg.host)))?
            .collect();
        let loopback = !addrs.is_empty() && addrs.iter().all(|a| a.ip().is_loopback());
        if cfg
            .token
            .as_deref()
            .is_some_and(|t| !auth::strong_enough(t, 8))
        {
            return Err(Error::Setup(
                "--token must be at least 8 printable characters without spaces".into(),
            ));
        }
        if cfg.annotator.is_some() && cfg.annotators.is_some() {
            return Err(Error::Setup(
                "--annotators names a team: leave out --annotator".into(),
            ));
        }
        if cfg.token.is_some() && cfg.annotators.is_some() {
            return Err(Error::Setup(
                "--annotators gives each person a token: leave out --token".into(),
            ));
        }
        if cfg.annotator.is_some() && cfg.overlap != 1 {
            return Err(Error::Setup(
                "--overlap is for a team: leave out --annotator".into(),
            ));
        }
        if cfg.overlap == 0 {
            return Err(Error::Setup("--overlap must be at least 1".into()));
        }
        let access = match (&cfg.token, &cfg.annotators) {
            (Some(t), _) => Access::Shared(t.clone()),
            (None, Some(people)) => Access::PerAnnotator(people.clone()),
            (None, None) => Access::Open,
        };
        if !loopback && matches!(access, Access::Open) {
            return Err(Error::Setup(format!(
                "--host {} is reachable from other machines: give --token T (the page then opens as http://HOST:PORT/?token=T)",
                cfg.host
            )));
        }
        if cfg.annotator.is_some() && (cfg.gold.is_some() || cfg.active.is_some()) {
            return Err(Error::Setup(
                "--gold and --active are for a team: leave out --annotator".into(),
            ));
        }
        // Every flag is checked before anything is written (gold.json, round 0).
        if let Some(g) = &cfg.gold {
            if !(g.share > 0.0 && g.share <= 0.5) {
                return Err(Error::Setup(format!(
                    "--gold {}: the share of gold pairs must be above 0 and at most 0.5",
                    g.share
                )));
            }
        }
        if let Some(a) = &cfg.active {
            if a.ensemble < 2 {
                return Err(Error::Setup(
                    "--active asks where an ensemble disagrees: give --ensemble 2 or more".into(),
                ));
            }
            if let Some(bar) = a.min_gold {
                bar.check().map_err(Error::Setup)?;
                // Without gold in the queues nobody new would ever reach the bar.
                if cfg.gold.is_none() {
                    return Err(Error::Setup(
                        "--min-gold scores annotators on gold pairs: give --gold SHARE too".into(),
                    ));
                }
            }
        }
        let ds = Dataset::open(&cfg.dir)?;
        let spec = ds.spec().clone();
        let scenario = spec.kind.map(|k| k.scenario());
        let ids = ds.episode_ids()?;
        let first_model = cfg.active.as_ref().and_then(|a| a.reward_model.as_deref());
        let mut queries = match (&cfg.queries, first_model) {
            (Queries::Drawn { pairs, seed }, Some(model)) => {
                first_queries(&ds, model, *pairs, *seed)?
            }
            (Queries::Drawn { pairs, seed }, None) => {
                draw_queries(&ids, *pairs, *seed).map_err(Error::Setup)?
            }
            (Queries::File(path), _) => read_queries(path, &ds, &ids.iter().copied().collect())?,
        };
        // Episodes shown beside the queries' (gold pairs).
        let mut shown_too: HashSet<u32> = HashSet::new();
        let mode = match &cfg.annotator {
            Some(name) => Mode::Single(open_single(&cfg.dir, name, &queries)?),
            None => {
                // A pair is asked once per person: a file's second copy of a pair
                // (under another id) would never fill up.
                let mut pairs = HashSet::new();
                queries.retain(|q| pairs.insert(crate::prefs::unordered(q.a, q.b)));
                let seed = match cfg.queries {
                    Queries::Drawn { seed, .. } => seed,
                    Queries::File(_) => 0,
                };
                let gold = match &cfg.gold {
                    Some(g) => Some(gold_set(&ds, g, seed, &queries)?),
                    None => None,
                };
                if let Some(set) = &gold {
                    queries.retain(|q| set.get(q.a, q.b).is_none());
                }
                let active = cfg.active.as_ref().map(|a| team::Active {
                    every: a.every,
                    rounds: rounds::RoundConfig {
                        ensemble: a.ensemble,
                        pairs: a
                            .round_pairs
                            .unwrap_or_else(|| (2 * a.every as usize).div_ceil(cfg.overlap).max(1)),
                        seed,
                        max_updates: a.max_updates.unwrap_or_else(|| {
                            crate::reward::train::Config::for_env(&spec).updates
                        }),
                        min_gold: a.min_gold,
                    },
                    // One core stays with the server.
                    threads: std::thread::available_parallelism()
                        .map_or(1, |n| n.get())
                        .saturating_sub(1)
                        .max(1),
                });
                let t = team::Team::open(
                    &cfg.dir,
                    team::Setup {
                        queries: &queries,
                        gold: gold
                            .as_ref()
                            .zip(cfg.gold.as_ref())
                            .map(|(s, g)| (s, g.share)),
                        overlap: cfg.overlap,
                        lease_ms: cfg.lease_ms,
                        active,
                    },
                )?;
                if let Some(set) = &gold {
                    shown_too.extend(set.pairs.iter().flat_map(|g| [g.a, g.b]));
                }
                Mode::Team(Box::new(t))
            }
        };
        // The active loop may ask any episode.
        let wanted: HashSet<u32> = if cfg.active.is_some() {
            ids.iter().copied().collect()
        } else {
            queries
                .iter()
                .flat_map(|q| [q.a, q.b])
                .chain(shown_too)
                .collect()
        };
        let frames = Frames::load(&ds, &spec, &wanted)?;
        let listener = TcpListener::bind(&addrs[..]).map_err(|e| {
            Error::Setup(format!("cannot listen on {}:{}: {e}", cfg.host, cfg.port))
        })?;
        let by_id = queries.iter().enumerate().map(|(i, q)| (q.id, i)).collect();
        // A shared token is checked instead of the Host (as before teams); personal
        // tokens on the loopback keep the Host rule too.
        let check_host = match access {
            Access::Shared(_) => false,
            Access::Open => true,
            Access::PerAnnotator(_) => loopback,
        };
        Ok(Server {
            listener,
            app: Arc::new(App {
                spec,
                scenario,
                access,
                check_host,
                queries,
                by_id,
                frames,
                mode,
            }),
        })
    }

    pub fn status(&self) -> Status {
        let addr = self
            .listener
            .local_addr()
            .expect("bound socket has an address");
        let host = match addr.ip() {
            IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        };
        let base = format!("http://{host}:{}/", addr.port());
        let (url, urls) = match &self.app.access {
            Access::Open => (base, Vec::new()),
            Access::Shared(t) => (format!("{base}?token={t}"), Vec::new()),
            Access::PerAnnotator(people) => {
                let urls: Vec<(String, String)> = people
                    .iter()
                    .map(|(name, t)| (name.clone(), format!("{base}?token={t}")))
                    .collect();
                (urls[0].1.clone(), urls)
            }
        };
        let total = self.app.queries.len();
        match &self.app.mode {
            Mode::Single(one) => {
                let p = one.progress.lock().unwrap_or_else(|e| e.into_inner());
                Status {
                    addr,
                    url,
                    urls,
                    total,
                    answered: p.answered(),
                    journal: p.journal.path().to_path_buf(),
                    overlap: None,
                }
            }
            Mode::Team(t) => Status {
                addr,
                url,
                urls,
                total: t.pairs(),
                answered: t.total_answered(),
                journal: t.dir(),
                overlap: Some(t.overlap()),
            },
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

/// Single mode: `name`'s journal, locked, and which queries it has answered.
fn open_single(dir: &std::path::Path, name: &str, queries: &[Query]) -> Result<Single> {
    let (lock, journal) = journals::open_locked(dir, name).map_err(|e| match e {
        journals::GetError::Held(e) | journals::GetError::Data(e) => Error::Data(e),
    })?;
    // Opening dropped a cut last line, so everything left is a whole answer.
    let (answers, _) = read_journal(journal.path())?;
    let given: HashSet<(u32, u32, u32)> = answers.iter().map(|a| (a.query, a.a, a.b)).collect();
    let done = queries
        .iter()
        .map(|q| given.contains(&(q.id, q.a, q.b)))
        .collect();
    Ok(Single {
        annotator: name.to_string(),
        progress: Mutex::new(Progress { journal, done }),
        _lock: lock,
    })
}

/// The first pairs of an active session from `model`'s disagreement (`--reward-model`),
/// kept as `rounds/0/queries.parquet` so that a restart asks the same ones.
fn first_queries(
    ds: &Dataset,
    model: &std::path::Path,
    pairs: usize,
    seed: u64,
) -> Result<Vec<Query>> {
    let out = rounds::round_dir(&ds.dir, 0).join(rounds::QUERIES_FILE);
    if !out.exists() {
        let m = crate::reward::model::RewardModel::load(model).map_err(rounds::RoundError::from)?;
        std::fs::create_dir_all(out.parent().expect("round 0 has a parent"))
            .map_err(|e| DataError::new(&out, e))?;
        crate::active::query_dataset(
            ds,
            Some(&m),
            &crate::active::QueryConfig {
                strategy: crate::active::Strategy::Disagreement,
                n: pairs,
                pool: None,
                seed,
                include_labelled: false,
                ratio: 0.6,
                exclude: Vec::new(),
            },
            &out,
            false,
        )
        .map_err(rounds::RoundError::from)?;
    }
    let ids = ds.episode_ids()?.into_iter().collect();
    Ok(read_queries(&out, ds, &ids)?)
}

/// The session's gold set: the one in annotations/gold.json if it was picked with
/// these settings, else picked now (away from the queries and every pair answered
/// before) and written there.
fn gold_set(
    ds: &Dataset,
    g: &Gold,
    seed: u64,
    queries: &[Query],
) -> Result<crate::data::gold::GoldSet> {
    use crate::data::gold::{pick, GoldSet};
    if let Some(set) = GoldSet::read(&ds.dir)? {
        if set.seed == seed && set.margin == g.margin && set.pairs.len() == g.pairs {
            return Ok(set);
        }
        return Err(Error::Data(DataError::new(
            GoldSet::path(&ds.dir),
            format!(
                "picked with --gold-pairs {} --gold-margin {} --seed {}: give those again, or move the file away to pick a new set (answers so far are judged against the set in it)",
                set.pairs.len(),
                set.margin,
                set.seed
            ),
        )));
    }
    let mut exclude: HashSet<(u32, u32)> = queries.iter().map(|q| (q.a, q.b)).collect();
    for (_, answers) in read_journals(&ds.dir)? {
        exclude.extend(answers.iter().map(|a| (a.a, a.b)));
    }
    let set = pick(ds, g.pairs, g.margin, &exclude, seed)?;
    set.write(&ds.dir)?;
    Ok(set)
}

fn clock_ms(start: Instant) -> u64 {
    start.elapsed().as_millis() as u64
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
