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
use crate::prefs::{draw_pairs, sigmoid};
use crate::reward::{ModelError, RewardModel};
use crate::rng::Rng;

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

// ================================================================================
// Selection: pure functions of the members' returns
// ================================================================================

/// The unordered key of a pair.
fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// `size` distinct unordered pairs of distinct indices in `0..episodes`, none in
/// `exclude` (unordered keys), drawn uniformly from `seed` in the order drawn.
pub fn candidate_pool(
    episodes: usize,
    size: usize,
    exclude: &HashSet<(u32, u32)>,
    seed: u64,
) -> Result<Vec<(u32, u32)>, String> {
    let all = episodes as u128 * episodes.saturating_sub(1) as u128 / 2;
    let excluded = exclude
        .iter()
        .filter(|&&(a, b)| a != b && (b as usize) < episodes)
        .count() as u128;
    let available = all - excluded.min(all);
    if (size as u128) > available {
        return Err(format!(
            "--pool {size} is more than the {available} unlabelled pairs of distinct episodes"
        ));
    }
    let mut rng = Rng::stream(seed, 0);
    let mut seen = HashSet::with_capacity(size);
    let mut pool = Vec::with_capacity(size);
    while pool.len() < size {
        for (a, b) in draw_pairs(episodes, size - pool.len(), &mut rng) {
            let k = key(a, b);
            if !exclude.contains(&k) && seen.insert(k) {
                pool.push((a, b));
            }
        }
    }
    Ok(pool)
}

/// Which members keep which episodes, for `cut` and `info-gain`: bit k of `bits[e]`
/// is set when member k's top `ratio` of the episodes (the filter's count) holds e.
struct Membership {
    bits: Vec<u32>,
    /// Episodes per membership pattern the members disagree on (not none, not all).
    uncertain: Vec<(u32, f64)>,
    all: u32,
}

impl Membership {
    fn new(members: &[Vec<f32>], ratio: f64) -> Membership {
        let episodes = members[0].len();
        let keep = ((ratio * episodes as f64).round() as usize).clamp(1, episodes);
        let mut bits = vec![0u32; episodes];
        for (k, r) in members.iter().enumerate() {
            let mut order: Vec<usize> = (0..episodes).collect();
            order.sort_by(|&i, &j| r[j].total_cmp(&r[i]).then(i.cmp(&j)));
            for &e in &order[..keep] {
                bits[e] |= 1 << k;
            }
        }
        let all = (1u32 << members.len()) - 1;
        let mut counts: std::collections::BTreeMap<u32, f64> = Default::default();
        for &b in bits.iter().filter(|&&b| b != 0 && b != all) {
            *counts.entry(b).or_default() += 1.0;
        }
        Membership {
            bits,
            uncertain: counts.into_iter().collect(),
            all,
        }
    }

    /// The share of members keeping episode e.
    fn share(&self, e: usize) -> f64 {
        self.bits[e].count_ones() as f64 / self.all.count_ones() as f64
    }

    /// Σ_e H(membership of e) under member weights `w` (summing to 1), in nats.
    fn entropy(&self, w: &[f64]) -> f64 {
        self.uncertain
            .iter()
            .map(|&(pattern, count)| {
                let p: f64 = (0..w.len())
                    .filter(|&k| pattern >> k & 1 == 1)
                    .map(|k| w[k])
                    .sum();
                count * (binary_entropy(p))
            })
            .sum()
    }
}

fn binary_entropy(p: f64) -> f64 {
    let h = |x: f64| if x > 0.0 { -x * x.ln() } else { 0.0 };
    h(p) + h(1.0 - p)
}

/// A strategy's scores of pairs, with what it needs of all the episodes computed once.
pub struct Scorer<'m> {
    strategy: Strategy,
    members: &'m [Vec<f32>],
    membership: Option<Membership>,
}

impl<'m> Scorer<'m> {
    /// `members`: each member's return per episode; `ratio`: the kept share `cut` and
    /// `info-gain` aim at.
    pub fn new(strategy: Strategy, members: &'m [Vec<f32>], ratio: f64) -> Scorer<'m> {
        let membership = (matches!(strategy, Strategy::Cut | Strategy::InfoGain)
            && !members.is_empty())
        .then(|| Membership::new(members, ratio));
        Scorer {
            strategy,
            members,
            membership,
        }
    }

    /// The criterion of pair (a, b) (episode positions).
    pub fn score(&self, a: usize, b: usize) -> f64 {
        let Some(m) = &self.membership else {
            return pairwise(self.strategy, self.members, a, b);
        };
        let k = self.members.len();
        match self.strategy {
            Strategy::Cut => {
                let straddle = (m.bits[a] ^ m.bits[b]).count_ones() as f64 / k as f64;
                let u = |e: usize| {
                    let p = m.share(e);
                    p * (1.0 - p)
                };
                straddle * (u(a) + u(b))
            }
            _ => {
                // Members as equally likely hypotheses; the answer "a ≻ b" has
                // likelihood P_k under member k.
                let p: Vec<f64> = self
                    .members
                    .iter()
                    .map(|r| sigmoid(r[a] as f64 - r[b] as f64))
                    .collect();
                let prior = vec![1.0 / k as f64; k];
                let before = m.entropy(&prior);
                let mut after = 0.0;
                for yes in [true, false] {
                    let like: Vec<f64> = p.iter().map(|&q| if yes { q } else { 1.0 - q }).collect();
                    let evidence = like.iter().sum::<f64>() / k as f64;
                    if evidence <= 0.0 {
                        continue;
                    }
                    let w: Vec<f64> = like.iter().map(|l| l / (k as f64 * evidence)).collect();
                    after += evidence * m.entropy(&w);
                }
                (before - after).max(0.0)
            }
        }
    }
}

/// The criterion of one pair (a, b) (indices into each member's returns), with
/// `ratio` 0.6 for the strategies aimed at the filter; to score many pairs, build one
/// [`Scorer`].
pub fn criterion(strategy: Strategy, members: &[Vec<f32>], a: usize, b: usize) -> f64 {
    Scorer::new(strategy, members, 0.6).score(a, b)
}

/// The strategies that look at the pair alone.
fn pairwise(strategy: Strategy, members: &[Vec<f32>], a: usize, b: usize) -> f64 {
    let p = || {
        members
            .iter()
            .map(move |r| sigmoid(r[a] as f64 - r[b] as f64))
    };
    let k = members.len() as f64;
    match strategy {
        Strategy::Uniform => 0.0,
        Strategy::Disagreement => {
            let mean = p().sum::<f64>() / k;
            (p().map(|x| (x - mean).powi(2)).sum::<f64>() / k).sqrt()
        }
        Strategy::Entropy => binary_entropy(p().sum::<f64>() / k),
        // Scored by `Scorer` from the memberships, before this is reached; without
        // members there is nothing to compare.
        Strategy::Cut | Strategy::InfoGain => 0.0,
    }
}

/// The `n` best candidates of `pool` by the criterion on `members`' returns (one
/// vector per member, indexed by episode position), as (pool index, score), best
/// first; ties keep pool order. `uniform` takes the first `n` and needs no members.
pub fn select(
    strategy: Strategy,
    members: &[Vec<f32>],
    pool: &[(u32, u32)],
    n: usize,
    ratio: f64,
) -> Result<Vec<(usize, f64)>, String> {
    if n > pool.len() {
        return Err(format!(
            "--n {n} is more than the pool of {} candidates",
            pool.len()
        ));
    }
    if strategy == Strategy::Uniform {
        return Ok((0..n).map(|i| (i, 0.0)).collect());
    }
    if members.is_empty() {
        return Err(format!(
            "--strategy {strategy} needs a reward model (--reward-model)"
        ));
    }
    if strategy.needs_ensemble() && members.len() < 2 {
        return Err(needs_ensemble(strategy, "the model"));
    }
    if members.len() > 31 {
        return Err(format!(
            "{} members: the strategies compare at most 31",
            members.len()
        ));
    }
    let episodes = members[0].len();
    if members.iter().any(|m| m.len() != episodes) {
        return Err("the members' returns cover different episodes".into());
    }
    for &(a, b) in pool {
        for e in [a, b] {
            if e as usize >= episodes {
                return Err(format!(
                    "candidate pair ({a}, {b}) refers to episode {e}, which is not in the dataset"
                ));
            }
        }
        if a == b {
            return Err(format!(
                "candidate pair ({a}, {b}) compares an episode with itself"
            ));
        }
    }
    for (k, m) in members.iter().enumerate() {
        if let Some(e) = m.iter().position(|r| !r.is_finite()) {
            return Err(format!(
                "member {k} predicts a non-finite return for episode {e}"
            ));
        }
    }
    let scorer = Scorer::new(strategy, members, ratio);
    let scores: Vec<f64> = pool
        .iter()
        .map(|&(a, b)| scorer.score(a as usize, b as usize))
        .collect();
    let mut order: Vec<usize> = (0..pool.len()).collect();
    order.sort_by(|&i, &j| scores[j].total_cmp(&scores[i]).then(i.cmp(&j)));
    order.truncate(n);
    Ok(order.into_iter().map(|i| (i, scores[i])).collect())
}

fn needs_ensemble(strategy: Strategy, model: &str) -> String {
    format!(
        "--strategy {strategy} needs an ensemble, but {model} has one member: train it with `mpeds reward train --ensemble K` (K ≥ 2), or use --strategy entropy"
    )
}

// ================================================================================
// `mpeds query`: dataset and model in, queries.parquet out
// ================================================================================

/// The dataset's labelled pairs as unordered keys of episode positions.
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
    let position: HashMap<u32, u32> = ids
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i as u32))
        .collect();
    let exclude = if ds.has_pairs() && !cfg.include_labelled {
        labelled_pairs(ds, &position)?
    } else {
        HashSet::new()
    };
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Three members' returns over six episodes: they agree on 0–2 and disagree on 3–5.
    fn members() -> Vec<Vec<f32>> {
        vec![
            vec![0.0, 1.0, 2.0, 5.0, -5.0, 0.0],
            vec![0.0, 1.0, 2.0, -5.0, 5.0, 0.5],
            vec![0.0, 1.0, 2.0, 0.0, 0.0, -0.5],
        ]
    }

    #[test]
    fn disagreement_picks_the_pairs_the_members_disagree_on() {
        let pool = vec![(0, 1), (3, 4), (1, 2), (0, 5), (2, 0), (4, 3)];
        let chosen = select(Strategy::Disagreement, &members(), &pool, 4, 0.6).unwrap();
        let scores: Vec<f64> = pool
            .iter()
            .map(|&(a, b)| criterion(Strategy::Disagreement, &members(), a as usize, b as usize))
            .collect();
        // (3, 4) and (4, 3) at the top, then (0, 5), then the first of the pairs the
        // members agree on (all three score 0: the earliest in the pool wins the tie).
        let picked: Vec<usize> = chosen.iter().map(|c| c.0).collect();
        assert_eq!(
            picked[..2].iter().collect::<HashSet<_>>(),
            [1, 5].iter().collect()
        );
        assert_eq!(picked[2..], [3, 0]);
        assert!((scores[1] - scores[5]).abs() < 1e-12);
        let mut sorted = scores.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        for (k, &(i, s)) in chosen.iter().enumerate() {
            assert_eq!(s, scores[i]);
            assert_eq!(s, sorted[k], "the k-th highest");
        }
        // Pairs the members agree on have zero spread.
        assert_eq!(scores[0], 0.0);
        assert_eq!(scores[2], 0.0);
        // Entropy is highest where the mean P is nearest ½.
        let e = |a, b| criterion(Strategy::Entropy, &members(), a, b);
        assert!(e(3, 4) > e(0, 1) && e(0, 1) > e(0, 2));
        assert!((e(0, 0) - std::f64::consts::LN_2).abs() < 1e-12);
        // Uniform takes the pool's first n, whatever the members say.
        let uniform = select(Strategy::Uniform, &[], &pool, 2, 0.6).unwrap();
        assert_eq!(uniform, vec![(0, 0.0), (1, 0.0)]);
    }

    /// Five members over eight episodes: they agree that 0–2 are the best and 6–7 the
    /// worst, and disagree about 3–5, which sit around the top-half cut.
    fn around_the_cut() -> Vec<Vec<f32>> {
        let m = |mid: [f32; 3]| vec![9.0, 8.0, 7.0, mid[0], mid[1], mid[2], -8.0, -9.0];
        vec![
            m([1.0, 0.0, -1.0]),
            m([0.0, 1.0, -1.0]),
            m([-1.0, 0.0, 1.0]),
            m([1.0, -1.0, 0.0]),
            m([0.5, 0.0, -0.5]),
        ]
    }

    #[test]
    fn cut_and_info_gain_ask_about_the_episodes_near_the_cut() {
        let members = around_the_cut();
        let mut pool = Vec::new();
        for a in 0..8u32 {
            for b in a + 1..8 {
                pool.push((a, b));
            }
        }
        let near = |e: u32| (3..6).contains(&e);
        for strategy in [Strategy::Cut, Strategy::InfoGain] {
            let chosen = select(strategy, &members, &pool, 6, 0.5).unwrap();
            for &(i, score) in &chosen {
                let (a, b) = pool[i];
                assert!(score > 0.0, "{strategy}");
                assert!(near(a) || near(b), "{strategy} chose ({a}, {b})");
            }
            let scorer = Scorer::new(strategy, &members, 0.5);
            // Pairs whose memberships every member agrees on teach nothing about the
            // kept set: 0 vs 7 (kept vs dropped by all), 0 vs 1 (both kept by all).
            assert_eq!(scorer.score(0, 7), 0.0, "{strategy}");
            assert_eq!(scorer.score(0, 1), 0.0, "{strategy}");
            // Deterministic: the same members, the same scores and order.
            assert_eq!(chosen, select(strategy, &members, &pool, 6, 0.5).unwrap());
        }
        // info-gain is highest for the pair of the two most contested episodes.
        let ig = Scorer::new(Strategy::InfoGain, &members, 0.5);
        let best = pool
            .iter()
            .max_by(|x, y| {
                ig.score(x.0 as usize, x.1 as usize)
                    .total_cmp(&ig.score(y.0 as usize, y.1 as usize))
            })
            .unwrap();
        assert!(near(best.0) && near(best.1), "{best:?}");
        // Both need an ensemble.
        let one = &members[..1];
        assert!(select(Strategy::Cut, one, &pool, 1, 0.5)
            .unwrap_err()
            .contains("--strategy cut needs an ensemble"));
        assert!(select(Strategy::InfoGain, one, &pool, 1, 0.5)
            .unwrap_err()
            .contains("--strategy info-gain needs an ensemble"));
    }

    #[test]
    fn bad_selections_are_refused() {
        let pool = vec![(0, 1), (3, 4)];
        let err = |r: Result<Vec<(usize, f64)>, String>| r.unwrap_err();
        assert!(err(select(Strategy::Disagreement, &members(), &pool, 3, 0.6)).contains("--n 3"));
        assert!(err(select(
            Strategy::Disagreement,
            &members()[..1],
            &pool,
            1,
            0.6
        ))
        .contains("--ensemble"));
        assert!(err(select(Strategy::Entropy, &[], &pool, 1, 0.6)).contains("--reward-model"));
        assert!(
            err(select(Strategy::Entropy, &members(), &[(0, 9)], 1, 0.6)).contains("episode 9")
        );
        assert!(err(select(Strategy::Entropy, &members(), &[(2, 2)], 1, 0.6)).contains("itself"));
        let mut nan = members();
        nan[1][4] = f32::NAN;
        assert!(err(select(Strategy::Entropy, &nan, &pool, 1, 0.6)).contains("non-finite"));
        // Entropy works with one member.
        assert_eq!(
            select(Strategy::Entropy, &members()[..1], &pool, 1, 0.6)
                .unwrap()
                .len(),
            1
        );
        assert!(QueryConfig {
            strategy: Strategy::Uniform,
            n: 5,
            pool: Some(4),
            seed: 0,
            include_labelled: false,
            ratio: 0.6,
        }
        .validate()
        .unwrap_err()
        .contains("--pool"));
    }

    #[test]
    fn the_pool_has_no_repeats_and_no_labelled_pair() {
        let labelled: HashSet<(u32, u32)> = [(0, 1), (2, 3), (1, 4)].into_iter().collect();
        let pool = candidate_pool(6, 12, &labelled, 7).unwrap();
        assert_eq!(pool.len(), 12, "15 pairs of 6 episodes, 3 labelled");
        let keys: HashSet<(u32, u32)> = pool.iter().map(|&(a, b)| key(a, b)).collect();
        assert_eq!(keys.len(), 12, "no pair twice, in either order");
        assert!(pool.iter().all(|&(a, b)| a != b && a < 6 && b < 6));
        assert!(keys.is_disjoint(&labelled));
        // Same seed, same pool; another seed, another order.
        assert_eq!(pool, candidate_pool(6, 12, &labelled, 7).unwrap());
        assert_ne!(pool, candidate_pool(6, 12, &labelled, 8).unwrap());
        // More than there are: refused.
        assert!(candidate_pool(6, 13, &labelled, 7)
            .unwrap_err()
            .contains("12 unlabelled pairs"));
    }
}
