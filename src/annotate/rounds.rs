//! The rounds of people in the active loop (`annotate --active`): after every N new
//! answers the labels so far train a reward ensemble and the next pairs are chosen by
//! its disagreement, while the page keeps serving the previous round's pairs.
//!
//! A round never touches the dataset it serves. Round k is built in
//! `DIR/annotations/rounds/k.tmp/` and renamed to `rounds/k/` when whole, so a crash
//! leaves only a `.tmp` that the next start removes and redoes:
//!
//! - `data/`: the dataset as the round saw it: its tables hard-linked (a merge
//!   replaces files by rename, so the links never change under DIR), the journals and
//!   the gold set copied as they were, then `annotate --merge` into it;
//! - `model/`: `reward train --ensemble K` on that data;
//! - `queries.parquet`: `mpeds query --strategy disagreement` with that model, among
//!   the pairs nobody has labelled yet;
//! - `round.json`: what it was built from and how long it took.
//!
//! So every round can be replayed and measured like `make active`: the same journals
//! and settings give the same model, byte for byte, and the same queries, at any
//! thread count (the queries file's metadata also names where it was made).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::active::{query_dataset, QueryConfig, QueryError, Strategy};
use crate::data::annotations::{
    journals, merge, merge_lock, read_journal, MinGold, ANNOTATIONS_DIR,
};
use crate::data::gold::{GoldSet, GOLD_FILE};
use crate::data::manifest::sha256_file;
use crate::data::queries::{read_queries, Query};
use crate::data::{DataError, Dataset, PAIRS_FILE};
use crate::reward::model::{ModelError, RewardModel};
use crate::reward::train::{train_dataset, Config as TrainConfig};
use crate::scaffold::TrainError;

/// The rounds' directory under a dataset's annotations.
pub const ROUNDS_DIR: &str = "rounds";
/// What a round record is called in its directory.
pub const ROUND_FILE: &str = "round.json";
/// A round's queries in its directory.
pub const QUERIES_FILE: &str = "queries.parquet";
/// The share a round's query assumes the filter keeps (only `cut`/`info-gain` use it).
const QUERY_RATIO: f64 = 0.6;

#[derive(Debug, thiserror::Error)]
pub enum RoundError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Query(#[from] QueryError),
}

/// The settings of every round of a session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundConfig {
    /// Ensemble members (at least 2: disagreement needs them).
    pub ensemble: usize,
    /// Pairs each round asks.
    pub pairs: usize,
    /// Round k's model and queries take seed + k.
    pub seed: u64,
    /// The reward model's update budget (`reward train --max-updates`).
    pub max_updates: u64,
    /// Whose labels a round trains on (`--merge --min-gold`).
    pub min_gold: Option<MinGold>,
}

/// round.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoundRecord {
    pub k: u32,
    pub config: RoundConfig,
    /// The (non-gold) answers in when it started: the next is due `every` after.
    pub started_at: u64,
    /// Human labels the round trained on: the journals' rows of the annotators not
    /// left out (merged now or before).
    pub labels: u64,
    /// Pairs in the round's pairs.parquet (simulated ones included).
    pub pairs_total: u64,
    /// The journals it read: file name and sha256.
    pub journals: Vec<(String, String)>,
    pub queries: usize,
    pub model_sha256: String,
    pub queries_sha256: String,
    pub seconds: f64,
}

/// The rounds directory of `dataset`.
pub fn rounds_dir(dataset: &Path) -> PathBuf {
    dataset.join(ANNOTATIONS_DIR).join(ROUNDS_DIR)
}

/// The directory of round k.
pub fn round_dir(dataset: &Path, k: u32) -> PathBuf {
    rounds_dir(dataset).join(k.to_string())
}

/// The complete rounds of `dataset`, in k order (1, 2, …; a gap ends them), after
/// removing any half-built `k.tmp` a crash left.
pub fn completed(dataset: &Path) -> Result<Vec<RoundRecord>, RoundError> {
    let dir = rounds_dir(dataset);
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().ends_with(".tmp") {
                std::fs::remove_dir_all(e.path()).map_err(|err| DataError::new(e.path(), err))?;
            }
        }
    }
    let mut out = Vec::new();
    for k in 1.. {
        let path = round_dir(dataset, k).join(ROUND_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => break,
            Err(e) => return Err(DataError::new(&path, e).into()),
        };
        let record: RoundRecord = serde_json::from_str(&text)
            .map_err(|e| DataError::new(&path, format!("not a round record: {e}")))?;
        if record.k != k {
            return Err(DataError::new(&path, format!("says round {}, not {k}", record.k)).into());
        }
        out.push(record);
    }
    Ok(out)
}

/// Hard-links `from` to `to`, copying where a link cannot be made (another
/// filesystem).
fn link_or_copy(from: &Path, to: &Path) -> Result<(), DataError> {
    std::fs::hard_link(from, to)
        .or_else(|_| std::fs::copy(from, to).map(|_| ()))
        .map_err(|e| DataError::new(to, format!("from {}: {e}", from.display())))
}

/// The dataset as round k sees it, in `data`: tables linked, journals and gold set
/// copied as they are now.
fn snapshot(dataset: &Path, data: &Path) -> Result<Vec<(String, String)>, DataError> {
    let _lock = merge_lock(dataset)?;
    let mkdir = |d: &Path| std::fs::create_dir_all(d).map_err(|e| DataError::new(d, e));
    mkdir(&data.join(ANNOTATIONS_DIR))?;
    let entries = std::fs::read_dir(dataset).map_err(|e| DataError::new(dataset, e))?;
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    for f in files {
        let name = f.file_name().expect("a file name");
        if name == crate::data::MANIFEST_FILE {
            // Copied, not linked: the round's merge rewrites it.
            std::fs::copy(&f, data.join(name)).map_err(|e| DataError::new(&f, e))?;
        } else {
            link_or_copy(&f, &data.join(name))?;
        }
    }
    let mut read = Vec::new();
    for j in journals(dataset)? {
        let name = j
            .file_name()
            .expect("a journal")
            .to_string_lossy()
            .to_string();
        let to = data.join(ANNOTATIONS_DIR).join(&name);
        std::fs::copy(&j, &to).map_err(|e| DataError::new(&j, e))?;
        read.push((name, sha256_file(&to)?));
    }
    let gold = GoldSet::path(dataset);
    if gold.exists() {
        let to = data.join(ANNOTATIONS_DIR).join(GOLD_FILE);
        std::fs::copy(&gold, &to).map_err(|e| DataError::new(&gold, e))?;
    }
    Ok(read)
}

/// Every pair a journal of the round's data answered (gold, skips and left-out
/// annotators included) and every gold pair: never asked again.
fn asked(data: &Path) -> Result<Vec<(u32, u32)>, DataError> {
    let mut pairs = Vec::new();
    for j in journals(data)? {
        pairs.extend(read_journal(&j)?.0.iter().map(|a| (a.a, a.b)));
    }
    if let Some(gold) = GoldSet::read(data)? {
        pairs.extend(gold.pairs.iter().map(|p| (p.a, p.b)));
    }
    Ok(pairs)
}

/// Removes the rows of `names` from the round's pairs.parquet: a left-out annotator's
/// labels from an earlier merge of the served dataset, which the round must not
/// train on either. The rows left.
fn drop_rows_of(ds: &Dataset, names: &[&str]) -> Result<u64, DataError> {
    use arrow::array::{Array, AsArray, BooleanArray};
    let mut kept = Vec::new();
    for b in ds.read_all(PAIRS_FILE)? {
        let who = b
            .column_by_name(crate::data::schema::ANNOTATOR)
            .expect("a canonical column")
            .as_string::<i32>();
        let keep: BooleanArray = (0..b.num_rows())
            .map(|i| Some(!(who.is_valid(i) && names.contains(&who.value(i)))))
            .collect();
        kept.push(
            arrow::compute::filter_record_batch(&b, &keep)
                .map_err(|e| DataError::new(ds.path(PAIRS_FILE), e))?,
        );
    }
    let written = crate::data::label::write_pairs(ds, &kept)?;
    let mut m = ds.manifest.clone();
    m.counts.pairs = Some(written);
    m.record_table(&ds.dir, PAIRS_FILE, written)?;
    m.write(&ds.path(crate::data::MANIFEST_FILE))?;
    Ok(written)
}

/// Builds round k of the session on `dataset`, started when `started_at` answers
/// were in, and returns its record; round k's directory must not exist yet. The
/// training runs on the calling thread's rayon pool (the server gives it fewer
/// threads than cores).
pub fn run_round(
    dataset: &Path,
    k: u32,
    started_at: u64,
    cfg: &RoundConfig,
) -> Result<RoundRecord, RoundError> {
    let start = Instant::now();
    let done = round_dir(dataset, k);
    if done.exists() {
        return Err(DataError::new(&done, "this round exists already").into());
    }
    let tmp = rounds_dir(dataset).join(format!("{k}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| DataError::new(&tmp, e))?;
    }
    let data = tmp.join("data");
    let journals = snapshot(dataset, &data)?;
    let args = vec![format!("annotate --active (round {k})")];
    let merged = merge(&Dataset::open(&data)?, &args, cfg.min_gold)?;
    let mut pairs_total = merged.total_rows;
    if !merged.left_out.is_empty() {
        let names: Vec<&str> = merged
            .left_out
            .iter()
            .map(|o| o.annotator.as_str())
            .collect();
        pairs_total = drop_rows_of(&Dataset::open(&data)?, &names)?;
    }
    let ds = Dataset::open(&data)?;
    let exclude = asked(&data)?;
    // Candidates are drawn among the pairs nobody was asked or labelled.
    let room = crate::active::unasked_pairs(&ds, &exclude)?.min(usize::MAX as u128) as usize;
    let n = cfg.pairs.min(room).max(1);
    let pool = n.saturating_mul(10).min(room).max(n);

    let mut train = TrainConfig::for_env(ds.spec());
    train.ensemble = cfg.ensemble;
    train.seed = cfg.seed + k as u64;
    train.updates = cfg.max_updates;
    let model_dir = tmp.join("model");
    train_dataset(&ds, train, &model_dir, false, &|_, _| {})?;
    let model = RewardModel::load(&model_dir)?;

    let queries = tmp.join(QUERIES_FILE);
    let q = query_dataset(
        &ds,
        Some(&model),
        &QueryConfig {
            strategy: Strategy::Disagreement,
            n,
            pool: Some(pool),
            seed: cfg.seed + k as u64,
            include_labelled: false,
            ratio: QUERY_RATIO,
            exclude,
        },
        &queries,
        false,
    )?;
    let record = RoundRecord {
        k,
        config: cfg.clone(),
        started_at,
        labels: merged.added + merged.already_merged,
        pairs_total,
        journals,
        queries: q.queries,
        model_sha256: sha256_file(&model_dir.join("model.safetensors"))?,
        queries_sha256: sha256_file(&queries)?,
        seconds: start.elapsed().as_secs_f64(),
    };
    let text = serde_json::to_string_pretty(&record).expect("a round record serialises");
    crate::data::atomic_write(&tmp.join(ROUND_FILE), format!("{text}\n").as_bytes())?;
    std::fs::rename(&tmp, &done).map_err(|e| DataError::new(&done, e))?;
    Ok(record)
}

/// A finished round: its record and its queries (read on the round's thread, so the
/// server takes them without touching the disk).
#[derive(Clone, Debug)]
pub struct Round {
    pub record: RoundRecord,
    pub queries: Vec<Query>,
}

/// Round k's queries as written in `rounds/k/queries.parquet`.
pub fn round_queries(dataset: &Path, k: u32) -> Result<Vec<Query>, RoundError> {
    let ds = Dataset::open(dataset)?;
    let ids = ds.episode_ids()?.into_iter().collect();
    Ok(read_queries(
        &round_dir(dataset, k).join(QUERIES_FILE),
        &ds,
        &ids,
    )?)
}

/// Rounds in the background, one at a time, while the server keeps answering: it
/// starts round k + 1 once `every` more answers have come in since round k's, on a
/// thread of its own with a rayon pool of `threads` (fewer than the cores, so that
/// one stays with the server).
pub struct Runner {
    start: std::sync::mpsc::Sender<(u32, u64)>,
    done: std::sync::mpsc::Receiver<Result<Round, String>>,
    /// The round training and since when.
    training: Option<(u32, Instant)>,
    next: u32,
    every: u64,
    /// The answer count the last round started at.
    last_at: u64,
    /// The last round failed.
    failed: bool,
    dataset: PathBuf,
}

impl Runner {
    /// A runner for `dataset`'s session, continuing after `done_rounds` (its completed rounds: a
    /// restart resumes at the next k, due `every` answers after the last one started).
    pub fn spawn(
        dataset: PathBuf,
        done_rounds: &[RoundRecord],
        cfg: RoundConfig,
        every: u64,
        threads: usize,
    ) -> Result<Runner, RoundError> {
        let dataset_path = dataset.clone();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .build()
            .map_err(|e| DataError::new(&dataset, format!("a thread pool for rounds: {e}")))?;
        let (start, start_rx) = std::sync::mpsc::channel::<(u32, u64)>();
        let (done_tx, done) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for (k, at) in start_rx {
                // A panic in a round is that round's failure, not the end of all rounds.
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(
                    || -> Result<Round, RoundError> {
                        let record = pool.install(|| run_round(&dataset, k, at, &cfg))?;
                        let queries = round_queries(&dataset, k)?;
                        Ok(Round { record, queries })
                    },
                ))
                .unwrap_or_else(|_| {
                    Err(RoundError::Data(DataError::new(
                        round_dir(&dataset, k),
                        "the round panicked (a bug: please report it)",
                    )))
                })
                .map_err(|e| e.to_string());
                if done_tx.send(r).is_err() {
                    break;
                }
            }
        });
        Ok(Runner {
            start,
            done,
            training: None,
            next: done_rounds.len() as u32 + 1,
            every: every.max(1),
            last_at: done_rounds.last().map_or(0, |r| r.started_at),
            failed: false,
            dataset: dataset_path,
        })
    }

    /// Tells it `answers` (non-gold) are in; starts the next round when due and none
    /// is training. Returns the round started, if one was.
    pub fn answered(&mut self, answers: u64) -> Option<u32> {
        if answers < self.last_at + self.every {
            return None;
        }
        self.start_early(answers)
    }

    /// Starts the next round now if none is training and answers came in since the
    /// last one started: for when the list runs dry before `every` more answers.
    pub fn start_early(&mut self, answers: u64) -> Option<u32> {
        // After a failure, not again until `every` more answers: a round that fails
        // on these labels would fail again on one more.
        let after_failure = if self.failed { self.every } else { 1 };
        if self.training.is_some() || answers < self.last_at + after_failure {
            return None;
        }
        let k = self.next;
        self.start.send((k, answers)).ok()?;
        self.training = Some((k, Instant::now()));
        self.last_at = answers;
        Some(k)
    }

    /// The round being trained, if any.
    pub fn training(&self) -> Option<u32> {
        self.training.map(|(k, _)| k)
    }

    /// How long the round being trained has been at it.
    pub fn training_for(&self) -> Option<f64> {
        self.training.map(|(_, t)| t.elapsed().as_secs_f64())
    }

    /// Answers between rounds.
    pub fn every(&self) -> u64 {
        self.every
    }

    /// A round that finished since the last call (its record, or why it failed).
    pub fn finished(&mut self) -> Option<Result<Round, String>> {
        let r = match self.done.try_recv() {
            Ok(r) => r,
            Err(std::sync::mpsc::TryRecvError::Empty) => return None,
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.training.take()?;
                Err("the rounds' thread has stopped".to_string())
            }
        };
        let k = self.training.take().map(|(k, _)| k);
        // A round renamed into place is done even if taking it in failed: its k is
        // never built again (a restart reads it back).
        if r.is_ok() || k.is_some_and(|k| round_dir(&self.dataset, k).exists()) {
            self.next += 1;
        }
        self.failed = r.is_err();
        Some(r)
    }
}
