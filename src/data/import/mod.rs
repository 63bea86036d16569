//! `import`: data from outside mpeds becomes a canonical dataset (schemas/import.md).
//!
//! Two ways in. [`from_edited`]: a dataset whose tables were changed by polars,
//! pyarrow, DuckDB… (rows filtered, columns added, rewritten with other types or
//! codecs) is adopted again. [`from_files`]: trajectories made by other code, in the
//! minimal columns of schemas/import.md, get their episodes table derived. Both end
//! in [`write_dataset`], which enforces what `verify` checks and writes a manifest
//! whose `import` step names the sha256 of every file read.
//!
//! The rules, in short: the canonical columns are kept and every other column is
//! dropped (and listed); an edited dataset keeps the episodes present in both its
//! episodes and its steps table, and the pairs whose two episodes survive; data
//! from other code must be complete (every episode 26 steps, every pair's
//! episodes present), or the import fails naming what is missing.

mod edited;
mod foreign;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, BooleanArray, Float32Array, RecordBatch, UInt32Array,
};
use arrow::compute::{concat_batches, filter_record_batch, take_record_batch};
use arrow::datatypes::{
    ArrowPrimitiveType, DataType, Float32Type, UInt16Type, UInt32Type, UInt64Type, UInt8Type,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::generate::fsl;
use super::manifest::{sha256_file, Counts, LineageStep, Manifest, Parent};
use super::schema::{self as col, Column, Dims, Ty};
use super::{
    read_parquet, DataError, Dataset, OutputDir, Result, TableWriter, EPISODES_FILE,
    EPISODES_ROW_GROUP, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE, STEPS_ROW_GROUP,
};
use crate::env::{EnvSpec, TeamReturn};

pub use edited::from_edited;
pub use foreign::{
    from_files, from_recorded, ForeignFiles, Recorded, FOREIGN_EPISODES, FOREIGN_PAIRS,
    FOREIGN_STEPS, NEXT_OBS,
};

/// What an import kept and what it left out.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ImportSummary {
    pub path: String,
    pub env: String,
    pub episodes: u64,
    pub steps: u64,
    pub pairs: Option<u64>,
    /// Episodes of the episodes table with no steps (edited datasets).
    pub dropped_episodes: u64,
    /// Step rows of episodes not in the episodes table (edited datasets).
    pub dropped_step_rows: u64,
    /// Pairs with an episode that was not kept (edited datasets).
    pub dropped_pairs: u64,
    /// `file: column` for every column that is not part of the schema.
    pub dropped_columns: Vec<String>,
}

/// A table read whole, in canonical form, with the columns that were not read.
struct Table {
    batch: RecordBatch,
    path: PathBuf,
    /// Columns of the file that are not among the canonical ones.
    extra: Vec<String>,
    /// Optional columns present in the file.
    present: HashSet<String>,
}

fn read_table(path: &Path, columns: &[Column], dims: Dims) -> Result<Table> {
    let file = std::fs::File::open(path).map_err(|e| {
        DataError::new(
            path,
            if e.kind() == std::io::ErrorKind::NotFound {
                "no such file".to_string()
            } else {
                e.to_string()
            },
        )
    })?;
    let names: Vec<String> = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| DataError::new(path, format!("not a readable Parquet file: {e}")))?
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    let batches: Vec<RecordBatch> =
        read_parquet(path, columns, dims, None)?.collect::<Result<_>>()?;
    let schema = col::arrow_schema(columns, dims);
    let batch = concat_batches(&schema, &batches).map_err(|e| DataError::new(path, e))?;
    let known: HashSet<&str> = columns.iter().map(|c| c.name).collect();
    let extra = names
        .iter()
        .filter(|n| !known.contains(n.as_str()))
        .cloned()
        .collect();
    let present = names
        .into_iter()
        .filter(|n| known.contains(n.as_str()))
        .collect();
    Ok(Table {
        batch,
        path: path.to_path_buf(),
        extra,
        present,
    })
}

impl Table {
    fn has(&self, name: &str) -> bool {
        self.present.contains(name)
    }

    fn array(&self, name: &str) -> &ArrayRef {
        self.batch.column_by_name(name).expect("a canonical column")
    }

    fn ids(&self, name: &str) -> &[u32] {
        self.array(name).as_primitive::<UInt32Type>().values()
    }

    /// An optional column given in the file must be complete.
    fn require_full(&self, name: &str) -> Result<()> {
        let a = self.array(name);
        if self.has(name) && a.null_count() > 0 {
            let i = (0..a.len()).find(|&i| a.is_null(i)).unwrap_or(0);
            return Err(DataError::new(
                &self.path,
                format!(
                    "column '{name}' row {i} is null; give it in every row or leave the column out"
                ),
            ));
        }
        Ok(())
    }

    fn dropped_columns(&self, out: &mut Vec<String>) {
        let file = self.path.file_name().unwrap_or_default().to_string_lossy();
        out.extend(self.extra.iter().map(|c| format!("{file}: {c}")));
    }
}

/// A primitive column of a canonical batch (the normaliser made it that type).
fn values<'a, T: ArrowPrimitiveType>(batch: &'a RecordBatch, name: &str) -> &'a [T::Native] {
    batch
        .column_by_name(name)
        .expect("a canonical column")
        .as_primitive::<T>()
        .values()
}

fn bad<T>(path: &Path, msg: impl std::fmt::Display) -> Result<T> {
    Err(DataError::new(path, msg))
}

/// Steps sorted by (episode, t); duplicates refused.
fn sort_steps(steps: &RecordBatch, path: &Path) -> Result<RecordBatch> {
    let e = values::<UInt32Type>(steps, col::EPISODE);
    let t = values::<UInt16Type>(steps, col::T);
    let key = |i: usize| (e[i], t[i]);
    if (1..steps.num_rows()).all(|i| key(i - 1) < key(i)) {
        return Ok(steps.clone());
    }
    let mut order: Vec<u32> = (0..steps.num_rows() as u32).collect();
    order.sort_by_key(|&i| (key(i as usize), i));
    if let Some(w) = order
        .windows(2)
        .find(|w| key(w[0] as usize) == key(w[1] as usize))
    {
        let (ep, tt) = key(w[0] as usize);
        return bad(
            path,
            format!(
                "episode {ep}: t = {tt} appears in rows {} and {}",
                w[0], w[1]
            ),
        );
    }
    take_record_batch(steps, &UInt32Array::from(order)).map_err(|e| DataError::new(path, e))
}

/// Each episode's row range in sorted steps, checked to be t = 0..horizon-1.
fn episode_ranges(steps: &RecordBatch, horizon: usize, path: &Path) -> Result<Vec<(u32, usize)>> {
    let e = values::<UInt32Type>(steps, col::EPISODE);
    let t = values::<UInt16Type>(steps, col::T);
    let mut out = Vec::new();
    let mut start = 0;
    while start < e.len() {
        let id = e[start];
        let end = (start..e.len()).find(|&i| e[i] != id).unwrap_or(e.len());
        if end - start != horizon || (start..end).any(|i| t[i] as usize != i - start) {
            let ts: Vec<u16> = t[start..end].to_vec();
            let shown = if ts.len() > 8 {
                format!("{:?}…", &ts[..8])
            } else {
                format!("{ts:?}")
            };
            return bad(
                path,
                format!(
                    "episode {id} has steps t = {shown} ({} rows); every episode needs t = 0..{} (the env's horizon: {horizon} steps)",
                    end - start,
                    horizon - 1
                ),
            );
        }
        out.push((id, start));
        start = end;
    }
    Ok(out)
}

fn check_actions(steps: &RecordBatch, spec: &EnvSpec, path: &Path) -> Result<()> {
    let actions = steps
        .column_by_name(col::ACTION)
        .expect("canonical")
        .as_fixed_size_list();
    let values = actions.values().as_primitive::<UInt8Type>().values();
    let n = spec.num_agents();
    if let Some(j) = (0..values.len()).find(|&j| values[j] as usize >= spec.actions[j % n]) {
        return bad(
            path,
            format!(
                "column 'action' row {}: action {} of agent {} is out of range 0..{} for {}",
                j / n,
                values[j],
                spec.agents[j % n],
                spec.actions[j % n],
                spec.name
            ),
        );
    }
    Ok(())
}

fn keep_mask(ids: &[u32], keep: &HashSet<u32>) -> BooleanArray {
    BooleanArray::from_iter(ids.iter().map(|id| Some(keep.contains(id))))
}

fn filter(batch: &RecordBatch, mask: &BooleanArray, path: &Path) -> Result<RecordBatch> {
    filter_record_batch(batch, mask).map_err(|e| DataError::new(path, e))
}

/// Pairs restricted to kept episodes, with `pair` renumbered 0..P−1 in order of
/// first appearance (so per-agent rows of one pair stay together).
fn keep_pairs(pairs: &RecordBatch, keep: &HashSet<u32>, path: &Path) -> Result<(RecordBatch, u64)> {
    let a = pairs
        .column_by_name(col::A)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let b = pairs
        .column_by_name(col::B)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let mask = BooleanArray::from_iter(
        (0..pairs.num_rows())
            .map(|i| Some(keep.contains(&a.value(i)) && keep.contains(&b.value(i)))),
    );
    let kept = filter(pairs, &mask, path)?;
    let dropped = (pairs.num_rows() - kept.num_rows()) as u64;
    let old = kept
        .column_by_name(col::PAIR)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let mut ids = HashMap::new();
    let renumbered: Vec<u32> = old
        .values()
        .iter()
        .map(|p| {
            let next = ids.len() as u32;
            *ids.entry(*p).or_insert(next)
        })
        .collect();
    let mut columns = kept.columns().to_vec();
    let i = kept.schema().index_of(col::PAIR).expect("canonical");
    columns[i] = Arc::new(UInt32Array::from(renumbered));
    let batch =
        RecordBatch::try_new(kept.schema(), columns).map_err(|e| DataError::new(path, e))?;
    Ok((batch, dropped))
}

/// Check what `verify` checks of episodes against their steps: `horizon` steps each
/// (done by [`episode_ranges`]), Σ true_reward = true_return, unique ids in the order
/// of steps.
fn check_returns(
    episodes: &RecordBatch,
    steps: &RecordBatch,
    (ranges, horizon): (&[(u32, usize)], usize),
    path: &Path,
) -> Result<()> {
    let ids = episodes
        .column_by_name(col::EPISODE)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let lens = episodes
        .column_by_name(col::LENGTH)
        .expect("a canonical column")
        .as_primitive::<UInt16Type>();
    let rets = episodes
        .column_by_name(col::TRUE_RETURN)
        .expect("a canonical column")
        .as_primitive::<Float32Type>();
    let rew = steps
        .column_by_name(col::TRUE_REWARD)
        .expect("a canonical column")
        .as_primitive::<Float32Type>();
    for (i, &(id, start)) in ranges.iter().enumerate() {
        debug_assert_eq!(ids.value(i), id);
        if lens.value(i) as usize != horizon {
            return bad(
                path,
                format!(
                    "episode {id} has length {}, expected {horizon}",
                    lens.value(i)
                ),
            );
        }
        let sum: f32 = rew.values()[start..start + horizon].iter().sum();
        let r = rets.value(i);
        if (sum - r).abs() > 1e-4 * sum.abs().max(r.abs()).max(1.0) {
            return bad(
                path,
                format!("episode {id}: sum of true_reward = {sum} but true_return = {r}"),
            );
        }
    }
    Ok(())
}

/// The canonical tables of a new dataset, checked.
struct Canonical {
    episodes: RecordBatch,
    steps: RecordBatch,
    pairs: Option<RecordBatch>,
}

/// Write a checked dataset: canonical types, zstd, the project's row groups.
fn write_dataset(
    spec: &EnvSpec,
    data: Canonical,
    lineage: Vec<LineageStep>,
    out: &Path,
    force: bool,
    mut summary: ImportSummary,
) -> Result<ImportSummary> {
    let dir = OutputDir::create(out, force)?;
    let dims = Dims {
        agents: spec.num_agents(),
        obs_dim: spec.max_obs_dim(),
    };
    let write =
        |name: &str, columns: &[Column], batch: &RecordBatch, row_group: usize| -> Result<u64> {
            let mut w =
                TableWriter::create(&dir.file(name), col::arrow_schema(columns, dims), row_group)?;
            let mut offset = 0;
            while offset < batch.num_rows() {
                let len = row_group.min(batch.num_rows() - offset);
                w.write(&batch.slice(offset, len))?;
                offset += len;
            }
            w.finish()
        };
    let mut m = Manifest::new(spec);
    let sources = data
        .episodes
        .column_by_name(col::SOURCE)
        .expect("canonical")
        .as_string::<i32>();
    for s in sources.iter().flatten() {
        *m.composition.entry(s.to_string()).or_default() += 1;
    }
    let episodes = write(
        EPISODES_FILE,
        col::EPISODES,
        &data.episodes,
        EPISODES_ROW_GROUP,
    )?;
    let steps = write(STEPS_FILE, col::STEPS, &data.steps, STEPS_ROW_GROUP)?;
    m.counts = Counts {
        episodes,
        steps,
        pairs: None,
        skipped: None,
    };
    m.record_table(&dir.tmp, EPISODES_FILE, episodes)?;
    m.record_table(&dir.tmp, STEPS_FILE, steps)?;
    if let Some(pairs) = &data.pairs {
        let n = write(PAIRS_FILE, col::PAIRS, pairs, 1 << 20)?;
        m.counts.pairs = Some(n);
        m.record_table(&dir.tmp, PAIRS_FILE, n)?;
    }
    m.lineage = lineage;
    m.write(&dir.file(MANIFEST_FILE))?;
    summary.path = dir.commit()?.display().to_string();
    summary.env = spec.name.clone();
    summary.episodes = m.counts.episodes;
    summary.steps = m.counts.steps;
    summary.pairs = m.counts.pairs;
    Ok(summary)
}

fn file_parent(path: &Path) -> Result<Parent> {
    Ok(Parent {
        name: path.file_name().map(|n| n.to_string_lossy().into_owned()),
        path: path.display().to_string(),
        sha256: sha256_file(path)?,
    })
}

fn check_pairs(pairs: &RecordBatch, path: &Path) -> Result<()> {
    let rows = super::pairs::PairRows::of(pairs);
    for i in 0..pairs.num_rows() {
        rows.check(i)
            .map_err(|e| DataError::new(path, format!("pair row {i}: {e}")))?;
    }
    Ok(())
}
