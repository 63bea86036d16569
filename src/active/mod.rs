//! Active query selection: which pairs to ask a labeller next (`mpeds query`).
//!
//! A candidate pool of M pairs of distinct episodes is drawn uniformly (the
//! distribution of [`crate::prefs::draw_pairs`]), skipping pairs that are already
//! labelled in the dataset (in either order) and repeats; each candidate gets the
//! strategy's score from the reward model's members' predicted returns R̂_k, and the N
//! highest are kept (ties: the earlier candidate of the pool):
//!
//! - `uniform`: no model, score 0: the first N of the pool, a uniform sample of the
//!   unlabelled pairs without replacement;
//! - `disagreement`: the standard deviation (divisor K) over members of
//!   P_k(a ≻ b) = σ(R̂_a,k − R̂_b,k), the ensemble disagreement of PEBBLE and B-Pref;
//!   it needs an ensemble (`reward train --ensemble K`, K ≥ 2);
//! - `entropy`: the binary entropy (nats) of the members' mean P(a ≻ b);
//! - `cut`: aimed at `filter --ratio`: each member keeps its own top `ratio` of the
//!   episodes (the filter's count); a pair scores the share of members that put a and
//!   b on opposite sides of their cut, times the ensemble's uncertainty of which side
//!   each falls on (p(1 − p) summed over the two, p the share of members keeping it);
//! - `info-gain`: the expected reduction of the ensemble's uncertainty about the kept
//!   set (BALD, Houlsby et al. 2011, "Bayesian active learning for classification and
//!   preference learning", with the members as equally likely hypotheses and the
//!   top-`ratio` membership of every episode as the quantity of interest): the entropy
//!   of the memberships summed over episodes, minus its expectation after the answer,
//!   whose likelihood under member k is P_k(a ≻ b).
//!
//! The model reads observations and actions only; nothing here reads true returns or
//! labels (of the dataset's pairs only `a` and `b` are read, to skip them). The
//! queries are written as `queries.parquet`: `pair` (0..N−1, in the order chosen), `a`
//! and `b` (episode ids), `score` (the criterion's value), and a `mpeds.query` schema
//! metadata entry with the strategy, seed, pool and the dataset's and model's hashes —
//! what `mpeds label --queries` and `mpeds annotate --queries` ask.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, AsArray, Float64Array, RecordBatch, UInt32Array};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef, UInt32Type};
use serde::Serialize;

use crate::data::manifest::{dataset_parent, file_parent, Parent};
use crate::data::schema as col;
use crate::data::tensor::load_steps;
use crate::data::{DataError, Dataset, TableWriter, EPISODES_FILE, PAIRS_FILE};
use crate::nn::WEIGHTS_FILE;
use crate::reward::{ModelError, RewardModel};

/// The columns of queries.parquet.
pub const QUERY_PAIR: &str = "pair";
pub const QUERY_A: &str = "a";
pub const QUERY_B: &str = "b";
pub const QUERY_SCORE: &str = "score";
/// The schema metadata key holding the [`QueryRecord`] as JSON.
pub const QUERY_METADATA: &str = "mpeds.query";

/// How candidates are ranked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    Uniform,
    Disagreement,
    Entropy,
    Cut,
    #[serde(rename = "info-gain")]
    InfoGain,
}

named_enum!(Strategy, "strategy": Uniform = "uniform", Disagreement = "disagreement", Entropy = "entropy", Cut = "cut", InfoGain = "info-gain");

impl Strategy {
    /// The strategies that compare members (an ensemble of K ≥ 2).
    fn needs_ensemble(self) -> bool {
        matches!(
            self,
            Strategy::Disagreement | Strategy::Cut | Strategy::InfoGain
        )
    }
}

/// What `mpeds query` was asked.
#[derive(Clone, Debug)]
pub struct QueryConfig {
    pub strategy: Strategy,
    /// Pairs to ask.
    pub n: usize,
    /// Candidates to choose from (default 10·N).
    pub pool: Option<usize>,
    /// Seeds the candidate pool.
    pub seed: u64,
    /// Draw candidates among all pairs, labelled or not (a first round whose labels
    /// replace the dataset's).
    pub include_labelled: bool,
    /// The share of episodes the filter will keep (`cut`, `info-gain`).
    pub ratio: f64,
    /// Pairs of episode ids (either order) never to ask, beside the labelled ones:
    /// what a labelling session already asked, and its gold pairs.
    pub exclude: Vec<(u32, u32)>,
}

impl QueryConfig {
    pub fn pool(&self) -> usize {
        self.pool.unwrap_or(self.n.saturating_mul(10))
    }

    /// The first invalid setting, as the flag a user would fix.
    pub fn validate(&self) -> Result<(), String> {
        if self.n == 0 {
            return Err("--n must be at least 1".into());
        }
        if !(self.ratio > 0.0 && self.ratio <= 1.0) {
            return Err(format!("--ratio must be in (0, 1], got {}", self.ratio));
        }
        if self.n > self.pool() {
            return Err(format!(
                "--n {} is more than the --pool of {} candidates",
                self.n,
                self.pool()
            ));
        }
        Ok(())
    }
}

/// One chosen pair: episode ids and the criterion's value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Query {
    pub a: u32,
    pub b: u32,
    pub score: f64,
}

/// Where the queries came from: written into queries.parquet's metadata.
#[derive(Clone, Debug, Serialize)]
pub struct QueryRecord {
    pub strategy: Strategy,
    pub n: usize,
    pub pool: usize,
    pub seed: u64,
    pub include_labelled: bool,
    /// The kept share `cut` and `info-gain` aim at.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio: Option<f64>,
    pub dataset: Parent,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<Parent>,
    /// Members of the model's ensemble (0 without a model).
    pub ensemble: usize,
}

/// What `mpeds query` prints.
#[derive(Clone, Debug, Serialize)]
pub struct QuerySummary {
    pub path: String,
    pub strategy: Strategy,
    pub queries: usize,
    pub pool: usize,
    /// Labelled pairs the pool skipped over (unordered, distinct).
    pub labelled: usize,
    pub ensemble: usize,
    /// The criterion over the chosen pairs and over the whole pool.
    pub mean_score: f64,
    pub pool_mean_score: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A bad setting, phrased as the flag a user would fix.
    #[error("{0}")]
    Config(String),
}

mod select;
pub use select::{candidate_pool, criterion, select, Scorer};
use select::{key, needs_ensemble};

// ================================================================================
// `mpeds query`: dataset and model in, queries.parquet out
// ================================================================================

/// The dataset's labelled pairs as unordered keys of episode positions.
fn positions(ids: &[u32]) -> HashMap<u32, u32> {
    ids.iter()
        .enumerate()
        .map(|(i, &id)| (id, i as u32))
        .collect()
}

/// The pairs not to ask, as unordered episode positions: the labelled ones (unless
/// `include_labelled`) and `extra` (episode ids).
fn excluded(
    ds: &Dataset,
    position: &HashMap<u32, u32>,
    include_labelled: bool,
    extra: &[(u32, u32)],
) -> Result<HashSet<(u32, u32)>, DataError> {
    let mut exclude = if ds.has_pairs() && !include_labelled {
        labelled_pairs(ds, position)?
    } else {
        HashSet::new()
    };
    for &(a, b) in extra {
        if let (Some(&i), Some(&j)) = (position.get(&a), position.get(&b)) {
            exclude.insert(key(i, j));
        }
    }
    Ok(exclude)
}

/// How many pairs `query_dataset` could still choose from: neither labelled nor in
/// `exclude` (episode ids).
pub fn unasked_pairs(ds: &Dataset, exclude: &[(u32, u32)]) -> Result<u128, DataError> {
    let ids = ds.episode_ids()?;
    let position = positions(&ids);
    Ok(select::available(
        ids.len(),
        &excluded(ds, &position, false, exclude)?,
    ))
}

fn labelled_pairs(
    ds: &Dataset,
    position: &HashMap<u32, u32>,
) -> Result<HashSet<(u32, u32)>, DataError> {
    let path = ds.path(PAIRS_FILE);
    let mut keys = HashSet::new();
    for batch in ds.batches(PAIRS_FILE, Some(&[col::A, col::B]))? {
        let batch = batch?;
        let column = |name: &str| {
            batch
                .column_by_name(name)
                .expect("projected column")
                .as_primitive::<UInt32Type>()
                .clone()
        };
        let (a, b) = (column(col::A), column(col::B));
        for i in 0..batch.num_rows() {
            let find = |id: u32| {
                position.get(&id).copied().ok_or_else(|| {
                    DataError::new(
                        &path,
                        format!("pair refers to episode {id}, which is not in the dataset"),
                    )
                })
            };
            keys.insert(key(find(a.value(i))?, find(b.value(i))?));
        }
    }
    Ok(keys)
}

/// The schema of queries.parquet, with `record` as its metadata.
pub fn query_schema(record: Option<&QueryRecord>) -> SchemaRef {
    let fields = vec![
        Field::new(QUERY_PAIR, DataType::UInt32, false),
        Field::new(QUERY_A, DataType::UInt32, false),
        Field::new(QUERY_B, DataType::UInt32, false),
        Field::new(QUERY_SCORE, DataType::Float64, false),
    ];
    let metadata = record
        .map(|r| {
            HashMap::from([(
                QUERY_METADATA.to_string(),
                serde_json::to_string(r).expect("a query record serialises"),
            )])
        })
        .unwrap_or_default();
    Arc::new(Schema::new_with_metadata(fields, metadata))
}

/// Writes `queries` to `out` through a temporary file beside it and a rename.
pub fn write_queries(
    out: &Path,
    queries: &[Query],
    record: Option<&QueryRecord>,
) -> Result<(), DataError> {
    let schema = query_schema(record);
    let columns: Vec<ArrayRef> = vec![
        Arc::new(UInt32Array::from_iter_values(0..queries.len() as u32)),
        Arc::new(UInt32Array::from_iter_values(queries.iter().map(|q| q.a))),
        Arc::new(UInt32Array::from_iter_values(queries.iter().map(|q| q.b))),
        Arc::new(Float64Array::from_iter_values(
            queries.iter().map(|q| q.score),
        )),
    ];
    let batch = RecordBatch::try_new(schema.clone(), columns).expect("queries schema");
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp: PathBuf = out.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut w = TableWriter::create(&tmp, schema, 1 << 20)?;
        w.write(&batch)?;
        w.finish()?;
        std::fs::rename(&tmp, out).map_err(|e| DataError::new(out, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `mpeds query`: the `cfg.n` pairs of `ds` to ask next, written to `out`.
pub fn query_dataset(
    ds: &Dataset,
    model: Option<&RewardModel>,
    cfg: &QueryConfig,
    out: &Path,
    force: bool,
) -> Result<QuerySummary, QueryError> {
    cfg.validate().map_err(QueryError::Config)?;
    match (cfg.strategy, model) {
        (Strategy::Uniform, _) => {}
        (s, None) => {
            return Err(QueryError::Config(format!(
                "--strategy {s} needs a reward model (--reward-model)"
            )))
        }
        (s, Some(m)) if s.needs_ensemble() && m.ensemble() < 2 => {
            return Err(QueryError::Config(needs_ensemble(
                s,
                &m.dir.display().to_string(),
            )))
        }
        _ => {}
    }
    if out.exists() && !force {
        return Err(
            DataError::new(out, "output already exists (use --force to replace it)").into(),
        );
    }
    let ids = ds.episode_ids()?;
    if ids.len() < 2 {
        return Err(
            DataError::new(ds.path(EPISODES_FILE), "queries need at least 2 episodes").into(),
        );
    }
    let position = positions(&ids);
    let exclude = excluded(ds, &position, cfg.include_labelled, &cfg.exclude)?;
    let pool =
        candidate_pool(ids.len(), cfg.pool(), &exclude, cfg.seed).map_err(QueryError::Config)?;

    // The members' returns, in episodes.parquet's order.
    let members: Vec<Vec<f32>> = match model {
        Some(m) if cfg.strategy != Strategy::Uniform => {
            m.check_fits(ds)?;
            let data = load_steps(ds, false)?;
            let steps = ds.path(crate::data::STEPS_FILE);
            let by_data = m
                .member_returns(&data)
                .map_err(|e| DataError::new(&steps, e))?;
            let at: HashMap<u32, usize> = data
                .ids
                .iter()
                .enumerate()
                .map(|(i, &id)| (id, i))
                .collect();
            let order: Vec<usize> = ids
                .iter()
                .map(|id| {
                    at.get(id).copied().ok_or_else(|| {
                        DataError::new(
                            &steps,
                            format!("episode {id} has no steps; run `mpeds verify`"),
                        )
                    })
                })
                .collect::<Result<_, _>>()?;
            by_data
                .iter()
                .map(|r| order.iter().map(|&i| r[i]).collect())
                .collect()
        }
        _ => Vec::new(),
    };
    let chosen =
        select(cfg.strategy, &members, &pool, cfg.n, cfg.ratio).map_err(QueryError::Config)?;
    let queries: Vec<Query> = chosen
        .iter()
        .map(|&(i, score)| Query {
            a: ids[pool[i].0 as usize],
            b: ids[pool[i].1 as usize],
            score,
        })
        .collect();
    let pool_mean_score = if members.is_empty() {
        0.0
    } else {
        let scorer = Scorer::new(cfg.strategy, &members, cfg.ratio);
        pool.iter()
            .map(|&(a, b)| scorer.score(a as usize, b as usize))
            .sum::<f64>()
            / pool.len() as f64
    };
    let record = QueryRecord {
        strategy: cfg.strategy,
        n: cfg.n,
        pool: pool.len(),
        seed: cfg.seed,
        include_labelled: cfg.include_labelled,
        ratio: matches!(cfg.strategy, Strategy::Cut | Strategy::InfoGain).then_some(cfg.ratio),
        dataset: dataset_parent(Some("dataset"), &ds.dir)?,
        model: match model {
            Some(m) => Some(file_parent(Some("model"), &m.dir, WEIGHTS_FILE)?),
            None => None,
        },
        ensemble: model.map_or(0, RewardModel::ensemble),
    };
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::new(parent, e))?;
    }
    write_queries(out, &queries, Some(&record))?;
    Ok(QuerySummary {
        path: out.display().to_string(),
        strategy: cfg.strategy,
        queries: queries.len(),
        pool: pool.len(),
        labelled: exclude.len(),
        ensemble: record.ensemble,
        mean_score: queries.iter().map(|q| q.score).sum::<f64>() / queries.len().max(1) as f64,
        pool_mean_score,
    })
}
