//! `concat`: join datasets of one env into one, in the order given.
//!
//! Made for the shards of one `generate --shard I/N` run: their episode ids are
//! global and follow each other, so they are kept, and the rows are written in the
//! blocks `generate` writes ([`BLOCK`] episodes from the first), which makes the joined
//! tables byte-identical to an unsharded `generate`. Any other datasets of one env join
//! too; when their ids do not follow each other (two runs both starting at episode 0)
//! the episodes are renumbered 0.. in order, each keeping its `source`.
//!
//! Rows stream through: memory holds one block, whatever the inputs' sizes.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, AsArray, RecordBatch, UInt32Array};
use arrow::compute::concat_batches;
use arrow::datatypes::{SchemaRef, UInt32Type};

use super::generate::BLOCK;
use super::manifest::{dataset_parent, Counts, LineageStep};
use super::mix::replace;
use super::schema::{self as col};
use super::{
    DataError, Dataset, OutputDir, Result, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP,
    MANIFEST_FILE, STEPS_FILE, STEPS_ROW_GROUP,
};

pub struct ConcatConfig {
    pub inputs: Vec<PathBuf>,
    /// The command line, recorded in the lineage.
    pub args: Vec<String>,
    pub force: bool,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ConcatSummary {
    pub path: String,
    pub env: String,
    pub inputs: usize,
    pub episodes: u64,
    pub steps: u64,
    /// Whether the inputs' episode ids were kept (they followed each other).
    pub ids_kept: bool,
}

/// Writes batches in fixed-size chunks, whatever sizes they arrive in: the Parquet
/// writer's pages depend on how rows are handed to it, and `generate` hands them over
/// in blocks of [`BLOCK`] episodes.
struct Rechunk {
    writer: TableWriter,
    schema: SchemaRef,
    chunk: usize,
    pending: Vec<RecordBatch>,
    rows: usize,
}

impl Rechunk {
    fn new(writer: TableWriter, schema: SchemaRef, chunk: usize) -> Self {
        Rechunk {
            writer,
            schema,
            chunk,
            pending: Vec::new(),
            rows: 0,
        }
    }

    fn push(&mut self, batch: RecordBatch, at: &Path) -> Result<()> {
        self.rows += batch.num_rows();
        self.pending.push(batch);
        while self.rows >= self.chunk {
            let all =
                concat_batches(&self.schema, &self.pending).map_err(|e| DataError::new(at, e))?;
            self.writer.write(&all.slice(0, self.chunk))?;
            let rest = all.slice(self.chunk, all.num_rows() - self.chunk);
            self.rows = rest.num_rows();
            self.pending = vec![rest];
        }
        Ok(())
    }

    fn finish(mut self, at: &Path) -> Result<u64> {
        if self.rows > 0 {
            let all =
                concat_batches(&self.schema, &self.pending).map_err(|e| DataError::new(at, e))?;
            self.writer.write(&all)?;
        }
        self.writer.finish()
    }
}

/// The ids of a dataset's episodes table, in row order.
fn ids_of(ds: &Dataset) -> Result<Vec<u32>> {
    let mut ids = Vec::new();
    for batch in ds.batches(EPISODES_FILE, Some(&[col::EPISODE]))? {
        let batch = batch?;
        ids.extend(batch.column(0).as_primitive::<UInt32Type>().values().iter());
    }
    Ok(ids)
}

pub fn concat(out: &Path, cfg: &ConcatConfig) -> Result<ConcatSummary> {
    if cfg.inputs.is_empty() {
        return Err(DataError::new(
            out,
            "concat needs at least one input dataset",
        ));
    }
    let inputs: Vec<Dataset> = cfg
        .inputs
        .iter()
        .map(|d| Dataset::open(d))
        .collect::<Result<_>>()?;
    let first = &inputs[0];
    for ds in &inputs {
        if ds.manifest.env != first.manifest.env {
            return Err(DataError::new(
                &ds.dir,
                format!(
                    "env mismatch: {} is {}, {} is {}",
                    ds.dir.display(),
                    ds.manifest.env.name,
                    first.dir.display(),
                    first.manifest.env.name
                ),
            ));
        }
        if ds.has_pairs() {
            return Err(DataError::new(
                &ds.dir,
                "has preference pairs, which name its own episode ids: concat unlabelled datasets, then label the result",
            ));
        }
    }
    // Keep the ids when each input's follow the previous input's without a gap.
    let all_ids: Vec<Vec<u32>> = inputs.iter().map(ids_of).collect::<Result<_>>()?;
    let mut expected = all_ids[0].first().copied().unwrap_or(0) as u64;
    let mut ids_kept = true;
    for ids in &all_ids {
        for &e in ids {
            ids_kept &= e as u64 == expected;
            expected += 1;
        }
    }
    let total: u64 = all_ids.iter().map(|v| v.len() as u64).sum();
    if total > u32::MAX as u64 {
        return Err(DataError::new(
            out,
            "more episodes than u32 episode ids hold",
        ));
    }

    let dir = OutputDir::create(out, cfg.force)?;
    let dims = first.dims();
    let eps_schema = col::arrow_schema(col::EPISODES, dims);
    let steps_schema = col::arrow_schema(col::STEPS, dims);
    let mut eps_w = Rechunk::new(
        TableWriter::create(
            &dir.file(EPISODES_FILE),
            eps_schema.clone(),
            EPISODES_ROW_GROUP,
        )?,
        eps_schema,
        BLOCK,
    );
    let mut steps_w = Rechunk::new(
        TableWriter::create(&dir.file(STEPS_FILE), steps_schema.clone(), STEPS_ROW_GROUP)?,
        steps_schema,
        BLOCK * first.spec().horizon,
    );
    let mut next_id = 0u32;
    let mut parents = Vec::new();
    let mut composition: BTreeMap<String, u64> = BTreeMap::new();
    for (ds, ids) in inputs.iter().zip(&all_ids) {
        parents.push(dataset_parent(None, &ds.dir)?);
        for (source, n) in &ds.manifest.composition {
            *composition.entry(source.clone()).or_default() += n;
        }
        let remap: HashMap<u32, u32> = ids
            .iter()
            .enumerate()
            .map(|(j, &e)| (e, next_id + j as u32))
            .collect();
        let renumber = |batch: RecordBatch, at: &Path| -> Result<RecordBatch> {
            if ids_kept {
                return Ok(batch);
            }
            let old = batch
                .column_by_name(col::EPISODE)
                .expect("canonical column")
                .as_primitive::<UInt32Type>();
            let new: Vec<u32> = old
                .values()
                .iter()
                .map(|e| {
                    remap.get(e).copied().ok_or_else(|| {
                        DataError::new(
                            at,
                            format!("step of episode {e}, which episodes.parquet does not list"),
                        )
                    })
                })
                .collect::<Result<_>>()?;
            let new: ArrayRef = Arc::new(UInt32Array::from(new));
            Ok(replace(&batch, &[(col::EPISODE, new)]))
        };
        for batch in ds.batches(EPISODES_FILE, None)? {
            eps_w.push(
                renumber(batch?, &ds.path(EPISODES_FILE))?,
                &ds.path(EPISODES_FILE),
            )?;
        }
        for batch in ds.batches(STEPS_FILE, None)? {
            steps_w.push(
                renumber(batch?, &ds.path(STEPS_FILE))?,
                &ds.path(STEPS_FILE),
            )?;
        }
        next_id += ids.len() as u32;
    }
    let n_eps = eps_w.finish(&dir.file(EPISODES_FILE))?;
    let n_steps = steps_w.finish(&dir.file(STEPS_FILE))?;

    let mut manifest = first.manifest.clone();
    manifest.counts = Counts {
        episodes: n_eps,
        steps: n_steps,
        pairs: None,
        skipped: None,
    };
    manifest.composition = composition;
    // The inputs' own lineage stays in their manifests, which the parents' hashes name.
    manifest.lineage = vec![LineageStep::new("concat", &cfg.args, None, parents)];
    manifest.record_new_tables(&dir.tmp, n_eps, n_steps)?;
    manifest.write(&dir.file(MANIFEST_FILE))?;
    let path = dir.commit()?;
    Ok(ConcatSummary {
        path: path.display().to_string(),
        env: manifest.env.name.clone(),
        inputs: inputs.len(),
        episodes: n_eps,
        steps: n_steps,
        ids_kept,
    })
}
