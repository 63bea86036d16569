//! A dataset restricted to some of its episodes: the storage half of `filter`.
//!
//! Episode ids are kept (a subset is a view of its parent, and pairs keep
//! pointing at the same episodes); steps are streamed through a semi-join on the
//! kept ids; pairs survive only where both episodes do.

use std::collections::HashSet;
use std::path::Path;

use arrow::array::{AsArray, BooleanArray, RecordBatch};
use arrow::compute::filter_record_batch;
use arrow::datatypes::UInt32Type;

use super::manifest::{dataset_parent, LineageStep};
use super::schema::{self as col};
use super::{
    DataError, Dataset, OutputDir, Result, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP,
    MANIFEST_FILE, PAIRS_FILE, STEPS_FILE, STEPS_ROW_GROUP,
};

#[derive(Debug, Clone, serde::Serialize)]
pub struct SubsetSummary {
    pub path: String,
    pub episodes: u64,
    pub steps: u64,
    pub pairs: Option<u64>,
}

/// The rows whose id columns are all in `keep` (a semi-join on the kept ids).
fn keep_rows(
    batch: &RecordBatch,
    id_columns: &[&str],
    keep: &HashSet<u32>,
    path: &Path,
) -> Result<RecordBatch> {
    let ids: Vec<&[u32]> = id_columns
        .iter()
        .map(|c| {
            batch
                .column_by_name(c)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .values()
                .as_ref()
        })
        .collect();
    let mask = BooleanArray::from_iter(
        (0..batch.num_rows()).map(|i| Some(ids.iter().all(|col| keep.contains(&col[i])))),
    );
    filter_record_batch(batch, &mask).map_err(|e| DataError::new(path, e))
}

/// Write the episodes of `src` whose ids are in `keep` to the new dataset `out`;
/// the lineage is the parent's plus `step`.
pub fn write_subset(
    src: &Dataset,
    keep: &HashSet<u32>,
    out: &Path,
    step: LineageStep,
    force: bool,
) -> Result<SubsetSummary> {
    let dir = OutputDir::create(out, force)?;
    let dims = src.dims();
    let mut composition = std::collections::BTreeMap::<String, u64>::new();
    let mut eps_w = TableWriter::create(
        &dir.file(EPISODES_FILE),
        col::arrow_schema(col::EPISODES, dims),
        EPISODES_ROW_GROUP,
    )?;
    for b in src.batches(EPISODES_FILE, None)? {
        let kept = keep_rows(&b?, &[col::EPISODE], keep, &src.path(EPISODES_FILE))?;
        for s in kept
            .column_by_name(col::SOURCE)
            .unwrap()
            .as_string::<i32>()
            .iter()
            .flatten()
        {
            *composition.entry(s.to_string()).or_default() += 1;
        }
        eps_w.write(&kept)?;
    }
    // Decode and filter here, encode on a second thread: both cores work.
    let mut steps_w = TableWriter::create(
        &dir.file(STEPS_FILE),
        col::arrow_schema(col::STEPS, dims),
        STEPS_ROW_GROUP,
    )?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<RecordBatch>(2);
    let n_steps = std::thread::scope(|s| -> Result<u64> {
        let writer = s.spawn(move || -> Result<u64> {
            for b in rx {
                steps_w.write(&b)?;
            }
            steps_w.finish()
        });
        for b in src.batches(STEPS_FILE, None)? {
            let kept = keep_rows(&b?, &[col::EPISODE], keep, &src.path(STEPS_FILE))?;
            if kept.num_rows() > 0 && tx.send(kept).is_err() {
                break; // the writer failed: its error is returned below
            }
        }
        drop(tx);
        writer.join().expect("writer thread does not panic")
    })?;
    let n_eps = eps_w.finish()?;
    let mut m = src.manifest.clone();
    m.schema_version = col::SCHEMA_VERSION;
    m.tables.clear();
    m.counts = super::manifest::Counts {
        episodes: n_eps,
        steps: n_steps,
        pairs: None,
        skipped: None,
    };
    m.composition = composition;
    if src.has_pairs() {
        let mut w = TableWriter::create(
            &dir.file(PAIRS_FILE),
            col::arrow_schema(col::PAIRS, dims),
            1 << 20,
        )?;
        for b in src.batches(PAIRS_FILE, None)? {
            w.write(&keep_rows(
                &b?,
                &[col::A, col::B],
                keep,
                &src.path(PAIRS_FILE),
            )?)?;
        }
        let n = w.finish()?;
        m.counts.pairs = Some(n);
        m.record_table(&dir.tmp, PAIRS_FILE, n)?;
    }
    let mut step = step;
    step.parents.push(dataset_parent(None, &src.dir)?);
    m.lineage.push(step);
    m.record_table(&dir.tmp, EPISODES_FILE, n_eps)?;
    m.record_table(&dir.tmp, STEPS_FILE, n_steps)?;
    m.write(&dir.file(MANIFEST_FILE))?;
    let pairs = m.counts.pairs;
    let path = dir.commit()?;
    Ok(SubsetSummary {
        path: path.display().to_string(),
        episodes: n_eps,
        steps: n_steps,
        pairs,
    })
}
