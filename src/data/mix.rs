//! `mix`: combine source datasets in given proportions (the paper's Table 1).
//!
//! Exact per-source counts by largest-remainder rounding, episodes drawn without
//! replacement from each source with its own seeded stream, new contiguous episode
//! ids with the original (source, episode) kept. Steps are streamed row group by
//! row group: memory stays bounded whatever the sources' sizes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, BooleanArray, Float32Array, RecordBatch, StringArray, UInt32Array,
};
use arrow::compute::{concat_batches, filter_record_batch, take_record_batch};
use arrow::datatypes::UInt32Type;
use serde::Deserialize;

use super::manifest::{dataset_parent, LineageStep, Manifest};
use super::schema::{self as col};
use super::{
    DataError, Dataset, OutputDir, Result, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP,
    MANIFEST_FILE, STEPS_FILE, STEPS_ROW_GROUP,
};
use crate::rng::Rng;

/// The recipes shipped in datasets/recipes/, compiled in so the binary works anywhere.
pub const RECIPES: &[(&str, &str)] = &[
    (
        "diversified",
        include_str!("../../datasets/recipes/diversified.json"),
    ),
    (
        "mix-expert",
        include_str!("../../datasets/recipes/mix-expert.json"),
    ),
    (
        "pure-expert",
        include_str!("../../datasets/recipes/pure-expert.json"),
    ),
    (
        "mix-unilateral",
        include_str!("../../datasets/recipes/mix-unilateral.json"),
    ),
];

#[derive(Debug, Clone, Deserialize)]
pub struct Recipe {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Source name → weight. Sources enter the mix in name order, so the result does
    /// not depend on how the command line lists them.
    pub ratios: std::collections::BTreeMap<String, f64>,
}

impl Recipe {
    pub fn named(name: &str) -> std::result::Result<Recipe, String> {
        let (_, text) = RECIPES.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            format!(
                "unknown recipe '{name}': expected one of {}",
                RECIPES.iter().map(|r| r.0).collect::<Vec<_>>().join(", ")
            )
        })?;
        serde_json::from_str(text).map_err(|e| format!("recipe {name}: {e}"))
    }

    /// `expert=1,unilateral=1,...`
    pub fn from_ratios(spec: &str) -> std::result::Result<Recipe, String> {
        let mut ratios = std::collections::BTreeMap::new();
        for part in spec.split(',').filter(|p| !p.is_empty()) {
            let (name, w) = part
                .split_once('=')
                .ok_or_else(|| format!("ratio '{part}' is not NAME=WEIGHT"))?;
            let w: f64 = w
                .trim()
                .parse()
                .map_err(|_| format!("ratio '{part}': weight is not a number"))?;
            if !(w >= 0.0 && w.is_finite()) {
                return Err(format!(
                    "ratio '{part}': weight must be a finite number ≥ 0"
                ));
            }
            ratios.insert(name.trim().to_string(), w);
        }
        if ratios.values().all(|&w| w == 0.0) {
            return Err("ratios must give some source a positive weight".into());
        }
        Ok(Recipe {
            name: "custom".into(),
            description: String::new(),
            ratios,
        })
    }
}

/// Split `total` into integer parts proportional to `weights`, exactly summing to
/// `total`: floors first, then one more to the largest remainders (ties: earlier first).
pub fn largest_remainder(total: u64, weights: &[f64]) -> Vec<u64> {
    let sum: f64 = weights.iter().sum();
    let quotas: Vec<f64> = weights.iter().map(|w| total as f64 * w / sum).collect();
    let mut counts: Vec<u64> = quotas.iter().map(|q| q.floor() as u64).collect();
    let mut left = total - counts.iter().sum::<u64>();
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| {
        (quotas[b] - quotas[b].floor())
            .total_cmp(&(quotas[a] - quotas[a].floor()))
            .then(a.cmp(&b))
    });
    for &i in order.iter().cycle() {
        if left == 0 {
            break;
        }
        if weights[i] > 0.0 {
            counts[i] += 1;
            left -= 1;
        }
    }
    counts
}

/// `k` distinct indices of `0..n`, drawn uniformly (partial Fisher–Yates), ascending.
pub fn sample_without_replacement(n: usize, k: usize, rng: &mut Rng) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k {
        let j = i + ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * (n - i) as f64) as usize;
        idx.swap(i, j.min(n - 1));
    }
    let mut chosen = idx[..k].to_vec();
    chosen.sort_unstable();
    chosen
}

pub struct MixConfig {
    pub recipe: Recipe,
    pub sources: Vec<(String, PathBuf)>,
    pub total: u64,
    pub seed: u64,
    pub args: Vec<String>,
    pub force: bool,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct MixSummary {
    pub path: String,
    pub env: String,
    pub episodes: u64,
    pub composition: Vec<(String, u64)>,
}

pub fn mix(out: &Path, cfg: &MixConfig) -> Result<MixSummary> {
    if cfg.total == 0 {
        return Err(DataError::new(out, "--total must be at least 1"));
    }
    // Which sources the recipe uses, in name order, each with its dataset.
    let mut used: Vec<(String, f64, Dataset)> = Vec::new();
    for (name, &w) in &cfg.recipe.ratios {
        if w == 0.0 {
            continue;
        }
        let (_, dir) = cfg.sources.iter().find(|(n, _)| n == name).ok_or_else(|| {
            DataError::new(
                out,
                format!(
                    "recipe '{}' needs source '{name}': give it as {name}=DIR",
                    cfg.recipe.name
                ),
            )
        })?;
        used.push((name.clone(), w, Dataset::open(dir)?));
    }
    for (name, dir) in &cfg.sources {
        if !cfg.recipe.ratios.contains_key(name) {
            return Err(DataError::new(
                dir,
                format!(
                    "source '{name}' has no ratio in recipe '{}'",
                    cfg.recipe.name
                ),
            ));
        }
    }
    let first = &used[0].2;
    for (name, _, ds) in &used[1..] {
        if ds.manifest.env != first.manifest.env {
            return Err(DataError::new(
                &ds.dir,
                format!(
                    "env mismatch: source '{name}' is {} but '{}' is {}",
                    ds.manifest.env.name, used[0].0, first.manifest.env.name
                ),
            ));
        }
    }
    let weights: Vec<f64> = used.iter().map(|u| u.1).collect();
    let counts = largest_remainder(cfg.total, &weights);
    for ((name, _, ds), &k) in used.iter().zip(&counts) {
        if k > ds.manifest.counts.episodes {
            return Err(DataError::new(
                &ds.dir,
                format!(
                    "source '{name}' has {} episodes, the mix needs {k}",
                    ds.manifest.counts.episodes
                ),
            ));
        }
    }

    let dir = OutputDir::create(out, cfg.force)?;
    let dims = first.dims();
    let mut eps_w = TableWriter::create(
        &dir.file(EPISODES_FILE),
        col::arrow_schema(col::EPISODES, dims),
        EPISODES_ROW_GROUP,
    )?;
    let mut steps_w = TableWriter::create(
        &dir.file(STEPS_FILE),
        col::arrow_schema(col::STEPS, dims),
        STEPS_ROW_GROUP,
    )?;
    let mut next_id = 0u32;
    let mut parents = Vec::new();
    for (i, ((name, _, ds), &k)) in used.iter().zip(&counts).enumerate() {
        parents.push(dataset_parent(Some(name), &ds.dir)?);
        let batches = ds.read_all(EPISODES_FILE)?;
        let schema = col::arrow_schema(col::EPISODES, dims);
        let all = concat_batches(&schema, &batches)
            .map_err(|e| DataError::new(ds.path(EPISODES_FILE), e))?;
        if k as usize > all.num_rows() {
            return Err(DataError::new(
                ds.path(EPISODES_FILE),
                format!(
                    "{k} episodes wanted from '{name}', which has {}",
                    all.num_rows()
                ),
            ));
        }
        let chosen = sample_without_replacement(
            all.num_rows(),
            k as usize,
            &mut Rng::stream(cfg.seed, i as u64),
        );
        let rows = UInt32Array::from(chosen.iter().map(|&r| r as u32).collect::<Vec<_>>());
        let taken = take_record_batch(&all, &rows)
            .map_err(|e| DataError::new(ds.path(EPISODES_FILE), e))?;
        let old_ids = taken
            .column_by_name(col::EPISODE)
            .unwrap()
            .as_primitive::<UInt32Type>()
            .clone();
        let remap: HashMap<u32, u32> = old_ids
            .values()
            .iter()
            .enumerate()
            .map(|(j, &e)| (e, next_id + j as u32))
            .collect();
        let n = taken.num_rows();
        let new_ids: ArrayRef =
            Arc::new(UInt32Array::from_iter_values(next_id..next_id + n as u32));
        eps_w.write(&replace(
            &taken,
            &[
                (col::EPISODE, new_ids),
                (
                    col::SOURCE,
                    Arc::new(StringArray::from(vec![name.as_str(); n])),
                ),
                (col::ORIGIN_EPISODE, Arc::new(old_ids)),
                (col::PRED_RETURN, Arc::new(Float32Array::new_null(n))),
                (col::PRED_RETURN_STD, Arc::new(Float32Array::new_null(n))),
            ],
        ))?;
        for batch in ds.batches(STEPS_FILE, None)? {
            let batch = batch?;
            let ids = batch
                .column_by_name(col::EPISODE)
                .unwrap()
                .as_primitive::<UInt32Type>();
            let keep =
                BooleanArray::from_iter(ids.values().iter().map(|e| Some(remap.contains_key(e))));
            let kept = filter_record_batch(&batch, &keep)
                .map_err(|e| DataError::new(ds.path(STEPS_FILE), e))?;
            if kept.num_rows() == 0 {
                continue;
            }
            let kept_ids = kept
                .column_by_name(col::EPISODE)
                .unwrap()
                .as_primitive::<UInt32Type>();
            let mapped: ArrayRef = Arc::new(UInt32Array::from_iter_values(
                kept_ids.values().iter().map(|e| remap[e]),
            ));
            let rows = kept.num_rows();
            steps_w.write(&replace(
                &kept,
                &[
                    (col::EPISODE, mapped),
                    (col::PRED_REWARD, Arc::new(Float32Array::new_null(rows))),
                    (col::PRED_REWARD_STD, Arc::new(Float32Array::new_null(rows))),
                ],
            ))?;
        }
        next_id += n as u32;
    }
    let (n_eps, n_steps) = (eps_w.finish()?, steps_w.finish()?);
    let mut manifest = Manifest {
        ..first.manifest.clone()
    };
    manifest.counts = super::manifest::Counts {
        episodes: n_eps,
        steps: n_steps,
        pairs: None,
        skipped: None,
    };
    manifest.composition = used
        .iter()
        .zip(&counts)
        .filter(|(_, &k)| k > 0)
        .map(|((n, _, _), &k)| (n.clone(), k))
        .collect();
    manifest.lineage = vec![LineageStep::new("mix", &cfg.args, Some(cfg.seed), parents)];
    manifest.record_new_tables(&dir.tmp, n_eps, n_steps)?;
    manifest.write(&dir.file(MANIFEST_FILE))?;
    let path = dir.commit()?;
    Ok(MixSummary {
        path: path.display().to_string(),
        env: manifest.env.name.clone(),
        episodes: n_eps,
        composition: used
            .iter()
            .zip(&counts)
            .map(|((n, _, _), &k)| (n.clone(), k))
            .collect(),
    })
}

/// The batch with some columns swapped for new arrays of the same type.
pub fn replace(batch: &RecordBatch, new: &[(&str, ArrayRef)]) -> RecordBatch {
    let mut columns: Vec<ArrayRef> = batch.columns().to_vec();
    for (name, array) in new {
        let i = batch.schema().index_of(name).expect("known column");
        debug_assert_eq!(array.len(), batch.num_rows());
        columns[i] = array.clone();
    }
    RecordBatch::try_new(batch.schema(), columns).expect("same schema")
}
