//! `export`: a dataset's tables as CSV, JSON Lines or Arrow IPC files.
//!
//! CSV has no list type, so list columns become one column per element
//! (`obs_0_0` … `obs_{agent}_{k}`, `action_0` …); JSON Lines and Arrow keep lists.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, AsArray, FixedSizeListArray, RecordBatch};
use arrow::compute::kernels::take::take;
use arrow::datatypes::{DataType, Field, Schema};

use super::schema::META_SHAPE;
use super::{At, Dataset, OutputDir, Result, EPISODES_FILE, PAIRS_FILE, STEPS_FILE};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Csv,
    Jsonl,
    Arrow,
}

named_enum!(Format, "format": Csv = "csv", Jsonl = "jsonl", Arrow = "arrow");

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Jsonl => "jsonl",
            Format::Arrow => "arrow",
        }
    }
}

/// Split every fixed-size-list column into one scalar column per element.
pub fn flatten_lists(batch: &RecordBatch) -> RecordBatch {
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (f, c) in batch.schema().fields().iter().zip(batch.columns()) {
        match f.data_type() {
            DataType::FixedSizeList(inner, size) => {
                let list: &FixedSizeListArray = c.as_fixed_size_list();
                let size = *size as usize;
                // A [agents, k] list becomes name_agent_k, any other list name_j.
                let row_len = match shape(f) {
                    Some(dims) if dims.len() == 2 => dims[1],
                    _ => size,
                };
                for j in 0..size {
                    let idx = arrow::array::UInt32Array::from_iter_values(
                        (0..list.len()).map(|r| (r * size + j) as u32),
                    );
                    let name = if row_len == size {
                        format!("{}_{j}", f.name())
                    } else {
                        format!("{}_{}_{}", f.name(), j / row_len, j % row_len)
                    };
                    fields.push(Field::new(name, inner.data_type().clone(), f.is_nullable()));
                    columns
                        .push(take(list.values().as_ref(), &idx, None).expect("indices in range"));
                }
            }
            _ => {
                fields.push(f.as_ref().clone());
                columns.push(c.clone());
            }
        }
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
        .expect("flattened columns are consistent")
}

/// Timestamps in zone "UTC" (the pairs' `labelled_at`) relabelled "+00:00": the same
/// instants, in the form arrow's CSV and JSON writers format without a time-zone
/// database (they refuse named zones).
pub fn offset_timezones(batch: &RecordBatch) -> RecordBatch {
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (f, c) in batch.schema().fields().iter().zip(batch.columns()) {
        match f.data_type() {
            DataType::Timestamp(unit, Some(tz))
                if tz.eq_ignore_ascii_case("utc") || tz.as_ref() == "Z" =>
            {
                let to = DataType::Timestamp(*unit, Some("+00:00".into()));
                columns.push(arrow::compute::cast(c, &to).expect("a timestamp takes any zone"));
                fields.push(f.as_ref().clone().with_data_type(to));
            }
            _ => {
                fields.push(f.as_ref().clone());
                columns.push(c.clone());
            }
        }
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
        .expect("relabelled columns are consistent")
}

/// The `[a, b]` shape recorded in a list column's metadata.
fn shape(f: &Field) -> Option<Vec<usize>> {
    let s = f.metadata().get(META_SHAPE)?;
    s.trim_matches(['[', ']'])
        .split(',')
        .map(|x| x.trim().parse().ok())
        .collect()
}

/// Write each table of `ds` to `out/<table>.<ext>`; returns the files written.
pub fn export(ds: &Dataset, format: Format, out: &Path, force: bool) -> Result<Vec<String>> {
    let dir = OutputDir::create(out, force)?;
    let mut written = Vec::new();
    let mut tables = vec![EPISODES_FILE, STEPS_FILE];
    if ds.has_pairs() {
        tables.push(PAIRS_FILE);
    }
    for table in tables {
        let stem = table.trim_end_matches(".parquet");
        let name = format!("{stem}.{}", format.extension());
        let path = dir.file(&name);
        let file = BufWriter::new(File::create(&path).at(&path)?);
        let mut batches = ds.batches(table, None)?;
        match format {
            Format::Csv => {
                let mut w = arrow::csv::WriterBuilder::new()
                    .with_header(true)
                    .build(file);
                for b in &mut batches {
                    w.write(&flatten_lists(&offset_timezones(&b?))).at(&path)?;
                }
            }
            Format::Jsonl => {
                let mut w = arrow::json::LineDelimitedWriter::new(file);
                for b in &mut batches {
                    w.write(&offset_timezones(&b?)).at(&path)?;
                }
                w.finish().at(&path)?;
            }
            Format::Arrow => {
                let mut first = batches.next().transpose()?;
                let schema = match &first {
                    Some(b) => b.schema(),
                    None => continue,
                };
                let mut w = arrow::ipc::writer::FileWriter::try_new(file, &schema).at(&path)?;
                if let Some(b) = first.take() {
                    w.write(&b).at(&path)?;
                }
                for b in batches {
                    w.write(&b?).at(&path)?;
                }
                w.finish().at(&path)?;
            }
        }
        written.push(name);
    }
    dir.commit()?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::TimestampMillisecondArray;

    #[test]
    fn utc_timestamps_write_as_csv_with_their_offset() {
        let at = TimestampMillisecondArray::from(vec![Some(1_797_425_189_723), None])
            .with_timezone("UTC");
        let schema = Schema::new(vec![Field::new(
            "labelled_at",
            at.data_type().clone(),
            true,
        )]);
        let batch = RecordBatch::try_new(Arc::new(schema), vec![Arc::new(at)]).unwrap();
        let mut out = Vec::new();
        let mut w = arrow::csv::WriterBuilder::new()
            .with_header(true)
            .build(&mut out);
        assert!(w.write(&batch).is_err(), "the writer refuses named zones");
        let mut out = Vec::new();
        let mut w = arrow::csv::WriterBuilder::new()
            .with_header(true)
            .build(&mut out);
        w.write(&offset_timezones(&batch)).unwrap();
        drop(w);
        let text = String::from_utf8(out).unwrap();
        assert_eq!(
            text, "labelled_at\n2026-12-16T12:46:29.723Z\n\"\"\n",
            "{text}"
        );
    }
}
