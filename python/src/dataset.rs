//! A dataset directory opened with the CLI's checks; its tables handed to Python
//! through the Arrow C stream interface (the buffers Rust decoded, not a copy).

use arrow::array::{RecordBatch, RecordBatchIterator};
use arrow::ffi_stream::FFI_ArrowArrayStream;
use pyo3::prelude::*;
use pyo3::types::PyCapsule;

use mpeds::data::{schema, Dataset, EPISODES_FILE, PAIRS_FILE, STEPS_FILE};

use crate::{error, guarded};

/// The Rust half of `mpeds.Dataset` (python/mpeds/dataset.py is the other).
#[pyclass(module = "mpeds._mpeds", frozen)]
pub struct DatasetCore {
    ds: Dataset,
}

fn table_file(table: &str) -> PyResult<&'static str> {
    match table {
        "steps" => Ok(STEPS_FILE),
        "episodes" => Ok(EPISODES_FILE),
        "pairs" => Ok(PAIRS_FILE),
        other => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "unknown table {other:?}: steps, episodes or pairs"
        ))),
    }
}

#[pymethods]
impl DatasetCore {
    /// Opens `path` and checks every table the manifest lists against its hash and
    /// row count, as every verb does before reading it.
    #[new]
    fn new(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        py.detach(|| {
            guarded("mpeds.Dataset", || -> anyhow::Result<Self> {
                let ds = Dataset::open(&path)?;
                for table in ds.manifest.tables.keys() {
                    ds.check_table(table)?;
                }
                Ok(DatasetCore { ds })
            })
        })?
        .map_err(|e| error(mpeds::cli::error_line(&e)))
    }

    /// The manifest as JSON text.
    fn manifest_json(&self) -> String {
        serde_json::to_string(&self.ds.manifest).expect("a manifest serialises")
    }

    fn has_pairs(&self) -> bool {
        self.ds.has_pairs()
    }

    /// `table` ("steps", "episodes", "pairs"), optionally only `columns`, as an
    /// `arrow_array_stream` capsule (the Arrow PyCapsule interface).
    #[pyo3(signature = (table, columns = None))]
    fn stream<'py>(
        &self,
        py: Python<'py>,
        table: &str,
        columns: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, PyCapsule>> {
        let file = table_file(table)?;
        if file == PAIRS_FILE && !self.ds.has_pairs() {
            return Err(error(format!(
                "{}: no pairs yet (mpeds label or mpeds annotate --merge adds them)",
                self.ds.dir.display()
            )));
        }
        let ds = &self.ds;
        let (batches, schema) = py
            .detach(|| {
                guarded("mpeds.Dataset", || -> anyhow::Result<_> {
                    let names: Option<Vec<&str>> = columns
                        .as_ref()
                        .map(|c| c.iter().map(String::as_str).collect());
                    let expected = match file {
                        EPISODES_FILE => schema::EPISODES,
                        STEPS_FILE => schema::STEPS,
                        _ => schema::PAIRS,
                    };
                    if let Some(names) = &names {
                        if let Some(bad) = names
                            .iter()
                            .find(|n| !expected.iter().any(|c| c.name == **n))
                        {
                            let known: Vec<&str> = expected.iter().map(|c| c.name).collect();
                            anyhow::bail!(
                                "{}: no column {bad:?} (it has {})",
                                ds.path(file).display(),
                                known.join(", ")
                            );
                        }
                    }
                    let batches: Vec<RecordBatch> = ds
                        .batches(file, names.as_deref())?
                        .collect::<Result<_, _>>()?;
                    let schema = match batches.first() {
                        Some(b) => b.schema(),
                        None => {
                            let kept: Vec<schema::Column> = expected
                                .iter()
                                .filter(|c| names.as_ref().is_none_or(|n| n.contains(&c.name)))
                                .copied()
                                .collect();
                            schema::arrow_schema(&kept, ds.dims())
                        }
                    };
                    Ok((batches, schema))
                })
            })?
            .map_err(|e| error(mpeds::cli::error_line(&e)))?;
        let reader = RecordBatchIterator::new(batches.into_iter().map(Ok), schema);
        let stream = FFI_ArrowArrayStream::new(Box::new(reader));
        // Dropping an unconsumed capsule drops the stream, which calls its release.
        PyCapsule::new_with_value(py, stream, c"arrow_array_stream")
    }
}
