//! Datasets: a directory of Parquet tables plus a manifest (columns: schemas/).
//!
//! `episodes.parquet` (one row per episode), `steps.parquet` (one row per episode
//! and t, sorted by both), `pairs.parquet` (after `label`) and `manifest.json`.
//! Storage goes through arrow-rs + parquet; queries (inspect, selections) through
//! polars in [`returns`]. Knows nothing of training.

pub mod annotations;
pub mod card;
pub mod concat;
pub mod export;
pub mod filter;
pub mod generate;
pub mod gold;
pub mod import;
pub mod label;
pub mod manifest;
pub mod mix;
pub mod normalize;
pub mod pairs;
pub mod quality;
pub mod queries;
pub mod returns;
pub mod schema;
pub mod score;
pub mod tensor;
pub mod verify;

use std::collections::BTreeSet;
use std::fmt::Display;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use arrow::array::RecordBatch;
use arrow::datatypes::SchemaRef;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use crate::env::{EnvKind, EnvSpec};
pub use manifest::Manifest;
use schema::Dims;

pub const EPISODES_FILE: &str = "episodes.parquet";
pub const STEPS_FILE: &str = "steps.parquet";
pub const PAIRS_FILE: &str = "pairs.parquet";
pub const MANIFEST_FILE: &str = "manifest.json";

/// Rows per Parquet row group in steps.parquet: ~1,000 episodes of 26 steps, a few
/// MB each, so readers stream without holding a whole table.
pub const STEPS_ROW_GROUP: usize = 26 * 1024;
pub const EPISODES_ROW_GROUP: usize = 64 * 1024;

/// Every data error names the file (or directory) it is about: one line for the user.
#[derive(Debug, thiserror::Error)]
#[error("{}: {msg}", path.display())]
pub struct DataError {
    pub path: PathBuf,
    pub msg: String,
}

impl DataError {
    pub fn new(path: impl Into<PathBuf>, msg: impl Display) -> Self {
        DataError {
            path: path.into(),
            msg: msg.to_string(),
        }
    }
}

pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// Attach a path to any error.
pub trait At<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T, E: Display> At<T> for std::result::Result<T, E> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| DataError::new(path, e))
    }
}

/// An open dataset directory whose manifest has been read and checked.
///
/// Opened with [`Dataset::open`], every table is checked against the manifest's hash
/// the first time it is read, so a table edited outside mpeds is refused rather than
/// read with a manifest (counts, composition, lineage) that no longer describes it.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub dir: PathBuf,
    pub manifest: Manifest,
    spec: EnvSpec,
    /// False for [`Dataset::open_edited`]: the tables are read as they are.
    check_bytes: bool,
    /// Tables whose bytes were found to match the manifest (hashed once per process).
    checked: Arc<Mutex<BTreeSet<String>>>,
}

/// How a table on disk relates to the manifest's record of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TableState {
    /// The bytes the manifest lists.
    Matches,
    /// Other bytes: changed since the manifest was written.
    Differs,
    /// A file the manifest does not list.
    Unlisted,
    /// Listed, but not on disk.
    Missing,
}

impl Dataset {
    pub fn open(dir: &Path) -> Result<Dataset> {
        let mut ds = Self::open_edited(dir)?;
        ds.check_bytes = true;
        Ok(ds)
    }

    /// Open a dataset whose tables may have been edited since its manifest was
    /// written (`import --from`, `inspect`): tables are read without the hash check.
    pub fn open_edited(dir: &Path) -> Result<Dataset> {
        if !dir.is_dir() {
            return Err(DataError::new(
                dir,
                "not a dataset directory (it does not exist or is not a directory)",
            ));
        }
        let manifest = Manifest::read(&dir.join(MANIFEST_FILE))?;
        for table in [EPISODES_FILE, STEPS_FILE] {
            if !dir.join(table).is_file() {
                return Err(DataError::new(dir.join(table), "missing table"));
            }
        }
        Ok(Dataset {
            dir: dir.to_path_buf(),
            spec: manifest.spec(),
            manifest,
            check_bytes: false,
            checked: Arc::default(),
        })
    }

    /// The env spec the manifest records.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// The built-in simulator of the dataset's env, for the verbs that simulate;
    /// a foreign spec's error names the dataset.
    pub fn simulator(&self) -> Result<EnvKind> {
        self.spec
            .simulator()
            .map_err(|e| DataError::new(self.dir.join(MANIFEST_FILE), e))
    }
    pub fn dims(&self) -> Dims {
        self.manifest.dims()
    }
    pub fn path(&self, table: &str) -> PathBuf {
        self.dir.join(table)
    }
    /// The episode ids, in episodes.parquet's order.
    pub fn episode_ids(&self) -> Result<Vec<u32>> {
        use arrow::array::AsArray;
        let mut ids = Vec::new();
        for batch in self.batches(EPISODES_FILE, Some(&[schema::EPISODE]))? {
            let batch = batch?;
            let column = batch
                .column(0)
                .as_primitive::<arrow::datatypes::UInt32Type>();
            ids.extend_from_slice(column.values());
        }
        Ok(ids)
    }
    pub fn has_pairs(&self) -> bool {
        self.manifest.tables.contains_key(PAIRS_FILE)
    }

    /// Compare a table's bytes with the manifest (blake3 where the manifest has it,
    /// else sha256).
    pub fn table_state(&self, table: &str) -> Result<TableState> {
        let path = self.path(table);
        let listed = self.manifest.tables.get(table);
        Ok(match (listed, path.is_file()) {
            (None, true) => TableState::Unlisted,
            (None, false) | (Some(_), false) => TableState::Missing,
            (Some(info), true) => {
                let same = match &info.blake3 {
                    Some(h) => manifest::blake3_file(&path)? == *h,
                    None => manifest::sha256_file(&path)? == info.sha256,
                };
                if same {
                    TableState::Matches
                } else {
                    TableState::Differs
                }
            }
        })
    }

    /// Refuse a table whose bytes are not the manifest's (once per table and process).
    pub fn check_table(&self, table: &str) -> Result<()> {
        if !self.check_bytes || self.checked.lock().expect("not poisoned").contains(table) {
            return Ok(());
        }
        let adopt = format!(
            "run `mpeds import --from {} -o NEW` to adopt the edited tables as a new dataset",
            self.dir.display()
        );
        match self.table_state(table)? {
            TableState::Matches => {
                let rows = parquet_rows(&self.path(table))?;
                let listed = self.manifest.tables[table].rows;
                if rows != listed {
                    return Err(DataError::new(
                        self.path(table),
                        format!("{rows} rows, the manifest says {listed}"),
                    ));
                }
            }
            TableState::Differs => {
                // Damage, not an edit, when the file is no longer Parquet at all.
                parquet_rows(&self.path(table))?;
                return Err(DataError::new(
                    self.path(table),
                    format!("changed since the manifest was written (its hash differs): {adopt}"),
                ));
            }
            TableState::Unlisted => {
                return Err(DataError::new(
                    self.path(table),
                    format!("not listed in the manifest: {adopt}"),
                ))
            }
            TableState::Missing => {
                return Err(DataError::new(
                    self.path(table),
                    "missing table listed in the manifest",
                ))
            }
        }
        self.checked
            .lock()
            .expect("not poisoned")
            .insert(table.to_string());
        Ok(())
    }

    /// All of a (small) table, as one batch per row group.
    pub fn read_all(&self, table: &str) -> Result<Vec<RecordBatch>> {
        self.batches(table, None)?.collect()
    }

    /// Stream a table's row groups in canonical form (schemas/), optionally only some
    /// columns (projection pushdown).
    pub fn batches(
        &self,
        table: &str,
        columns: Option<&[&str]>,
    ) -> Result<impl Iterator<Item = Result<RecordBatch>>> {
        self.check_table(table)?;
        let path = self.path(table);
        let expected = match table {
            EPISODES_FILE => schema::EPISODES,
            STEPS_FILE => schema::STEPS,
            _ => schema::PAIRS,
        };
        read_parquet(&path, expected, self.dims(), columns)
    }
}

/// Open a Parquet table written by any tool and stream its batches converted to the
/// canonical columns `expected` (or those of them named in `columns`): see
/// [`normalize`].
pub fn read_parquet(
    path: &Path,
    expected: &[schema::Column],
    dims: Dims,
    columns: Option<&[&str]>,
) -> Result<impl Iterator<Item = Result<RecordBatch>>> {
    let file = File::open(path).at(path)?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| {
        DataError::new(
            path,
            format!("not a readable Parquet file (truncated or corrupt?): {e}"),
        )
    })?;
    let wanted: Vec<schema::Column> = match columns {
        None => expected.to_vec(),
        Some(names) => names
            .iter()
            .map(|name| {
                expected
                    .iter()
                    .find(|c| c.name == *name)
                    .copied()
                    .ok_or_else(|| DataError::new(path, format!("no column '{name}'")))
            })
            .collect::<Result<_>>()?,
    };
    let mut normalizer = normalize::Normalizer::new(builder.schema(), &wanted, dims)
        .map_err(|e| DataError::new(path, e))?;
    let mask =
        parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), normalizer.file_columns());
    let reader = builder
        .with_projection(mask)
        .with_batch_size(STEPS_ROW_GROUP)
        .build()
        .at(path)?;
    let path = path.to_path_buf();
    Ok(reader.map(move |b| {
        let b = b.map_err(|e| DataError::new(&path, format!("corrupt data: {e}")))?;
        normalizer.apply(&b).map_err(|e| DataError::new(&path, e))
    }))
}

/// A Parquet file's row count, from its footer.
pub fn parquet_rows(path: &Path) -> Result<u64> {
    let file = File::open(path).at(path)?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| {
        DataError::new(
            path,
            format!("not a readable Parquet file (truncated or corrupt?): {e}"),
        )
    })?;
    Ok(builder.metadata().file_metadata().num_rows().max(0) as u64)
}

/// Parquet writer with the project's settings: zstd, fixed row groups, and a fixed
/// `created_by`, so that the same data always gives the same bytes.
pub struct TableWriter {
    path: PathBuf,
    writer: ArrowWriter<File>,
    rows: u64,
}

impl TableWriter {
    pub fn create(path: &Path, schema: SchemaRef, row_group: usize) -> Result<TableWriter> {
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(1).expect("valid level"),
            ))
            .set_max_row_group_row_count(Some(row_group))
            .set_created_by(format!("mpeds {}", env!("CARGO_PKG_VERSION")))
            .build();
        let file = File::create(path).at(path)?;
        let writer = ArrowWriter::try_new(file, schema, Some(props)).at(path)?;
        Ok(TableWriter {
            path: path.to_path_buf(),
            writer,
            rows: 0,
        })
    }

    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        self.rows += batch.num_rows() as u64;
        self.writer.write(batch).at(&self.path)
    }

    /// Close the file; returns the rows written.
    pub fn finish(self) -> Result<u64> {
        self.writer.close().at(&self.path)?;
        Ok(self.rows)
    }
}

/// A new output directory, built under a temporary name beside its destination and
/// renamed into place by [`OutputDir::commit`]; dropped uncommitted, it vanishes.
pub struct OutputDir {
    pub tmp: PathBuf,
    dest: PathBuf,
    force: bool,
    committed: bool,
}

impl OutputDir {
    /// Fails at once if `dest` exists and `force` is off, before any work is done.
    pub fn create(dest: &Path, force: bool) -> Result<OutputDir> {
        if dest.exists() && !force {
            return Err(DataError::new(
                dest,
                "output already exists (use --force to replace it)",
            ));
        }
        let name = dest
            .file_name()
            .ok_or_else(|| DataError::new(dest, "not a valid output directory name"))?;
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).at(&parent)?;
        let tmp = parent.join(format!(
            ".{}.tmp-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).at(&tmp)?;
        }
        std::fs::create_dir(&tmp).at(&tmp)?;
        Ok(OutputDir {
            tmp,
            dest: dest.to_path_buf(),
            force,
            committed: false,
        })
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    pub fn commit(mut self) -> Result<PathBuf> {
        if self.dest.exists() {
            if !self.force {
                return Err(DataError::new(
                    &self.dest,
                    "output appeared while working (use --force to replace it)",
                ));
            }
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.dest, &old).at(&self.dest)?;
            std::fs::rename(&self.tmp, &self.dest).at(&self.dest)?;
            let _ = std::fs::remove_dir_all(&old);
        } else {
            std::fs::rename(&self.tmp, &self.dest).at(&self.dest)?;
        }
        self.committed = true;
        Ok(self.dest.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Replace one file atomically: write `name` under a temporary name, then rename.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).at(&tmp)?;
    std::fs::rename(&tmp, path).at(path)
}
