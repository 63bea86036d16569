//! The mutation harness shared by `tests/mutation.rs` (a short seeded run in `cargo
//! test --release`) and `examples/mutation.rs` (long runs: `--cases 2000 --seed 1`).
//!
//! From a small labelled, scored dataset (generate → label → reward train → score,
//! built once per run with the mpeds binary), each case copies the dataset, applies
//! ONE random [`Damage`] (table bytes truncated or flipped; a column cast, dropped,
//! renamed or given nulls; rows duplicated, deleted or emptied; a manifest field
//! removed, retyped or renumbered, or the JSON cut short) and runs ONE random
//! [`Verb`] on it. Every case must end either in success or in a one-line error
//! (no panic, no backtrace hint), and a failed verb must leave nothing behind: its
//! output does not exist, no `.tmp-` files remain, and a verb that modifies the
//! dataset in place (label, score) leaves it byte-identical. Verbs that only read
//! the dataset must leave it byte-identical always.
//!
//! Case `n` of seed `s` depends only on (s, n): `mutation --seed s --case n` replays it.
//! Table damages are done with arrow/parquet: read with the ArrowReader, changed
//! with arrow, written with ArrowWriter; with `rehash` the manifest's entry for the
//! table is updated to the damaged file (rows, bytes, sha256), so that the damage
//! reaches the readers behind a hash check.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow::array::{make_array, Array, ArrayRef, RecordBatch, UInt32Array};
use arrow::buffer::NullBuffer;
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use serde_json::Value;
use sha2::{Digest, Sha256};

/// Known panics not fixed yet (empty: every one found so far is fixed at its cause),
/// as (verb or "*", a string the failing stderr contains, e.g. the panic's
/// file:line). Only for a failure that cannot be fixed at once. A case whose only
/// fault is a panic or a multi-line error matching an entry counts as known, not
/// failed; the summary names entries that no case hit.
pub const KNOWN_DATA_PANICS: &[(&str, &str)] = &[];

pub const TABLES: [&str; 3] = ["episodes.parquet", "steps.parquet", "pairs.parquet"];
pub const MANIFEST: &str = "manifest.json";
/// Longest a verb may run on a case before it counts as hung.
pub const TIMEOUT: Duration = Duration::from_secs(120);

// ------------------------------------------------------------------ randomness

/// SplitMix64: small, seedable, independent of the crate under test.
#[derive(Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    /// The stream of case `case` of run `seed`.
    pub fn for_case(seed: u64, case: u64) -> Rng {
        let mut r = Rng(seed ^ 0x5DEE_CE66_D1CE_4E5B);
        r.next();
        Rng(r.next() ^ case.wrapping_mul(0x9E37_79B9_7F4A_7C15))
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0);
        (self.next() % n as u64) as usize
    }
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
    pub fn coin(&mut self) -> bool {
        self.next() & 1 == 1
    }
}

// --------------------------------------------------------------------- damages

#[derive(Clone, Debug)]
pub enum Damage {
    /// The table's file cut to `len` bytes.
    Truncate {
        table: &'static str,
        len: u64,
        rehash: bool,
    },
    /// One byte of the table's file xor-ed with `mask`.
    Flip {
        table: &'static str,
        offset: u64,
        mask: u8,
        rehash: bool,
    },
    /// A column cast to another type (arrow's cast kernel).
    Cast {
        table: &'static str,
        column: String,
        to: DataType,
        rehash: bool,
    },
    Drop {
        table: &'static str,
        column: String,
        rehash: bool,
    },
    Rename {
        table: &'static str,
        column: String,
        to: String,
        rehash: bool,
    },
    /// These rows of the column made null (the field made nullable).
    Nulls {
        table: &'static str,
        column: String,
        rows: Vec<usize>,
        rehash: bool,
    },
    /// Row `row` repeated `times` more times, in place.
    Duplicate {
        table: &'static str,
        row: usize,
        times: usize,
        rehash: bool,
    },
    Delete {
        table: &'static str,
        row: usize,
        rehash: bool,
    },
    /// Rows `a` and `b` swapped (order broken, contents kept).
    Swap {
        table: &'static str,
        a: usize,
        b: usize,
        rehash: bool,
    },
    /// The column's values at these rows replaced by an odd value of the same type
    /// (`which` picks it: extremes, out-of-range ids and actions, NaN, ±inf, "", ...);
    /// in a list column, one item of each row.
    Values {
        table: &'static str,
        column: String,
        rows: Vec<usize>,
        which: usize,
        rehash: bool,
    },
    /// Every row removed (the schema kept).
    Empty { table: &'static str, rehash: bool },
    /// Every table emptied, the manifest rehashed: a dataset of 0 episodes.
    EmptyAll,
    /// The manifest without the field at `path`.
    ManifestRemove { path: Vec<String> },
    /// The manifest's field at `path` replaced by a value of another JSON type.
    ManifestRetype { path: Vec<String>, to: Value },
    /// A number of the manifest replaced by an extreme or odd one.
    ManifestNumber { path: Vec<String>, to: Value },
    /// manifest.json cut to `len` bytes.
    ManifestTruncate { len: usize },
}

/// Row lists in a damage's description: all of them, or the list.
struct Rows<'a>(&'a [usize]);

impl fmt::Display for Rows<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = self.0;
        if r.len() > 8 && r.iter().enumerate().all(|(i, &v)| i == v) {
            write!(f, "0..{} (all)", r.len())
        } else {
            write!(f, "{r:?}")
        }
    }
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let re = |r: &bool| if *r { " (manifest rehashed)" } else { "" };
        match self {
            Damage::Truncate { table, len, rehash } => {
                write!(f, "{table} truncated to {len} bytes{}", re(rehash))
            }
            Damage::Flip {
                table,
                offset,
                mask,
                rehash,
            } => write!(f, "{table} byte {offset} xor {mask:#04x}{}", re(rehash)),
            Damage::Cast {
                table,
                column,
                to,
                rehash,
            } => {
                write!(f, "{table} column '{column}' cast to {to}{}", re(rehash))
            }
            Damage::Drop {
                table,
                column,
                rehash,
            } => {
                write!(f, "{table} column '{column}' dropped{}", re(rehash))
            }
            Damage::Rename {
                table,
                column,
                to,
                rehash,
            } => write!(
                f,
                "{table} column '{column}' renamed to '{to}'{}",
                re(rehash)
            ),
            Damage::Nulls {
                table,
                column,
                rows,
                rehash,
            } => write!(
                f,
                "{table} column '{column}' null at rows {}{}",
                Rows(rows),
                re(rehash)
            ),
            Damage::Duplicate {
                table,
                row,
                times,
                rehash,
            } => write!(f, "{table} row {row} duplicated {times}x{}", re(rehash)),
            Damage::Delete { table, row, rehash } => {
                write!(f, "{table} row {row} deleted{}", re(rehash))
            }
            Damage::Swap {
                table,
                a,
                b,
                rehash,
            } => {
                write!(f, "{table} rows {a} and {b} swapped{}", re(rehash))
            }
            Damage::Values {
                table,
                column,
                rows,
                which,
                rehash,
            } => write!(
                f,
                "{table} column '{column}' at rows {} set to odd value #{which}{}",
                Rows(rows),
                re(rehash)
            ),
            Damage::Empty { table, rehash } => {
                write!(f, "{table} emptied (0 rows){}", re(rehash))
            }
            Damage::EmptyAll => write!(f, "every table emptied (manifest rehashed)"),
            Damage::ManifestRemove { path } => write!(f, "manifest {} removed", path.join(".")),
            Damage::ManifestRetype { path, to } => {
                write!(f, "manifest {} retyped to {to}", path.join("."))
            }
            Damage::ManifestNumber { path, to } => {
                write!(f, "manifest {} set to {to}", path.join("."))
            }
            Damage::ManifestTruncate { len } => write!(f, "manifest.json truncated to {len} bytes"),
        }
    }
}

/// What damages are drawn from: the base dataset's columns, sizes and manifest paths.
#[derive(Clone, Debug)]
pub struct Shape {
    /// Per table: its file size, rows and column names.
    pub tables: BTreeMap<&'static str, (u64, usize, Vec<String>)>,
    pub manifest: Value,
    pub manifest_len: usize,
}

impl Shape {
    pub fn of(dir: &Path) -> Result<Shape, String> {
        let mut tables = BTreeMap::new();
        for table in TABLES {
            let path = dir.join(table);
            let size = std::fs::metadata(&path).map_err(|e| e.to_string())?.len();
            let batch = read_table(&path)?;
            let columns = batch
                .schema()
                .fields()
                .iter()
                .map(|f| f.name().clone())
                .collect();
            tables.insert(table, (size, batch.num_rows(), columns));
        }
        let text = std::fs::read_to_string(dir.join(MANIFEST)).map_err(|e| e.to_string())?;
        let manifest = serde_json::from_str(&text).map_err(|e| e.to_string())?;
        Ok(Shape {
            tables,
            manifest,
            manifest_len: text.len(),
        })
    }
}

/// Every path in a JSON value (object keys and array indices), the root excluded.
fn json_paths(v: &Value, prefix: &mut Vec<String>, out: &mut Vec<(Vec<String>, Value)>) {
    let children: Vec<(String, &Value)> = match v {
        Value::Object(m) => m.iter().map(|(k, v)| (k.clone(), v)).collect(),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .map(|(i, v)| (i.to_string(), v))
            .collect(),
        _ => return,
    };
    for (k, child) in children {
        prefix.push(k);
        out.push((prefix.clone(), child.clone()));
        json_paths(child, prefix, out);
        prefix.pop();
    }
}

fn kind(v: &Value) -> u8 {
    match v {
        Value::Null => 0,
        Value::Bool(_) => 1,
        Value::Number(_) => 2,
        Value::String(_) => 3,
        Value::Array(_) => 4,
        Value::Object(_) => 5,
    }
}

const CAST_TARGETS: fn() -> Vec<DataType> = || {
    let f32_item = || Arc::new(Field::new("item", DataType::Float32, true));
    vec![
        DataType::UInt8,
        DataType::UInt16,
        DataType::Int32,
        DataType::Int64,
        DataType::UInt64,
        DataType::Float32,
        DataType::Float64,
        DataType::Utf8,
        DataType::LargeUtf8,
        DataType::Boolean,
        DataType::List(f32_item()),
        DataType::LargeList(f32_item()),
        DataType::List(Arc::new(Field::new("item", DataType::Int64, true))),
    ]
};

impl Damage {
    /// One random damage to a dataset of this shape.
    pub fn random(rng: &mut Rng, shape: &Shape) -> Damage {
        let table = *rng.pick(&TABLES);
        let (size, rows, columns) = shape.tables[table].clone();
        let column = rng.pick(&columns).clone();
        let rehash = rng.coin();
        match rng.below(17) {
            0 => Damage::Truncate {
                table,
                len: match rng.below(4) {
                    0 => 0,
                    1 => rng.below(16) as u64,
                    2 => size - 1 - rng.below(8.min(size as usize - 1)) as u64,
                    _ => rng.below(size as usize) as u64,
                },
                rehash,
            },
            1 => Damage::Flip {
                table,
                offset: match rng.below(3) {
                    // The footer (metadata, length, magic) or anywhere.
                    0 => size - 1 - rng.below(64.min(size as usize)) as u64,
                    1 => rng.below(8) as u64,
                    _ => rng.below(size as usize) as u64,
                },
                mask: 1 << rng.below(8),
                rehash,
            },
            2 | 3 => Damage::Cast {
                table,
                column,
                to: rng.pick(&CAST_TARGETS()).clone(),
                rehash,
            },
            4 => Damage::Drop {
                table,
                column,
                rehash,
            },
            5 => Damage::Rename {
                table,
                to: match rng.below(3) {
                    0 => format!("{column}_x"),
                    1 => column.to_uppercase(),
                    // another column's name: two columns of one name
                    _ => rng.pick(&columns).clone(),
                },
                column,
                rehash,
            },
            6 | 7 => {
                let n = 1 + rng.below(3);
                let mut picked: Vec<usize> = (0..n).map(|_| rng.below(rows.max(1))).collect();
                if rng.below(4) == 0 {
                    picked = (0..rows).collect();
                }
                picked.sort_unstable();
                picked.dedup();
                Damage::Nulls {
                    table,
                    column,
                    rows: picked,
                    rehash,
                }
            }
            8 => Damage::Duplicate {
                table,
                row: rng.below(rows.max(1)),
                times: *rng.pick(&[1, 1, 2, 25, 26]),
                rehash,
            },
            9 => Damage::Delete {
                table,
                row: rng.below(rows.max(1)),
                rehash,
            },
            10 if rng.below(4) == 0 => Damage::EmptyAll,
            10 => Damage::Empty { table, rehash },
            11 => Damage::Swap {
                table,
                a: rng.below(rows.max(1)),
                b: rng.below(rows.max(1)),
                rehash,
            },
            12..=14 => {
                let mut picked: Vec<usize> = (0..1 + rng.below(3))
                    .map(|_| rng.below(rows.max(1)))
                    .collect();
                if rng.below(4) == 0 {
                    picked = (0..rows).collect();
                }
                picked.sort_unstable();
                picked.dedup();
                Damage::Values {
                    table,
                    column,
                    rows: picked,
                    which: rng.below(ODD_VALUES),
                    rehash,
                }
            }
            _ => {
                let mut paths = Vec::new();
                json_paths(&shape.manifest, &mut Vec::new(), &mut paths);
                let (path, old) = rng.pick(&paths).clone();
                match rng.below(4) {
                    0 => Damage::ManifestRemove { path },
                    1 => {
                        let others: Vec<Value> = [
                            Value::Null,
                            Value::Bool(true),
                            serde_json::json!(7),
                            serde_json::json!("x"),
                            serde_json::json!([]),
                            serde_json::json!({}),
                        ]
                        .into_iter()
                        .filter(|v| kind(v) != kind(&old))
                        .collect();
                        Damage::ManifestRetype {
                            path,
                            to: rng.pick(&others).clone(),
                        }
                    }
                    2 => {
                        let numbers: Vec<(Vec<String>, Value)> = paths
                            .iter()
                            .filter(|(_, v)| v.is_number())
                            .cloned()
                            .collect();
                        let (path, _) = rng.pick(&numbers).clone();
                        let to = rng
                            .pick(&[
                                serde_json::json!(0),
                                serde_json::json!(1),
                                serde_json::json!(-1),
                                serde_json::json!(0.5),
                                serde_json::json!(u64::MAX),
                                serde_json::json!(1u64 << 40),
                                serde_json::json!(1e300),
                            ])
                            .clone();
                        Damage::ManifestNumber { path, to }
                    }
                    _ => Damage::ManifestTruncate {
                        len: rng.below(shape.manifest_len),
                    },
                }
            }
        }
    }

    /// The table this damage rewrites, and whether the manifest follows it.
    fn table(&self) -> Option<(&'static str, bool)> {
        match self {
            Damage::Truncate { table, rehash, .. }
            | Damage::Flip { table, rehash, .. }
            | Damage::Cast { table, rehash, .. }
            | Damage::Drop { table, rehash, .. }
            | Damage::Rename { table, rehash, .. }
            | Damage::Nulls { table, rehash, .. }
            | Damage::Duplicate { table, rehash, .. }
            | Damage::Delete { table, rehash, .. }
            | Damage::Swap { table, rehash, .. }
            | Damage::Values { table, rehash, .. }
            | Damage::Empty { table, rehash } => Some((table, *rehash)),
            _ => None,
        }
    }

    /// Apply to the dataset in `dir`. `Ok(false)`: this damage does not apply (e.g. a
    /// cast arrow cannot do); the case then draws another.
    pub fn apply(&self, dir: &Path) -> Result<bool, String> {
        let manifest_path = dir.join(MANIFEST);
        match self {
            Damage::Truncate { table, len, .. } => {
                let f = std::fs::OpenOptions::new()
                    .write(true)
                    .open(dir.join(table))
                    .map_err(|e| e.to_string())?;
                f.set_len(*len).map_err(|e| e.to_string())?;
            }
            Damage::Flip {
                table,
                offset,
                mask,
                ..
            } => {
                let path = dir.join(table);
                let mut bytes = std::fs::read(&path).map_err(|e| e.to_string())?;
                bytes[*offset as usize] ^= mask;
                std::fs::write(&path, bytes).map_err(|e| e.to_string())?;
            }
            Damage::EmptyAll => {
                for table in TABLES {
                    let batch = read_table(&dir.join(table))?;
                    write_table(&dir.join(table), &batch.slice(0, 0))?;
                    rehash(dir, table)?;
                }
            }
            Damage::ManifestTruncate { len } => {
                let bytes = std::fs::read(&manifest_path).map_err(|e| e.to_string())?;
                std::fs::write(&manifest_path, &bytes[..*len]).map_err(|e| e.to_string())?;
            }
            Damage::ManifestRemove { path }
            | Damage::ManifestRetype { path, .. }
            | Damage::ManifestNumber { path, .. } => {
                let mut m = read_json(&manifest_path)?;
                let (last, parent) = path.split_last().expect("paths are not the root");
                let mut node = &mut m;
                for k in parent {
                    node = match node {
                        Value::Object(o) => o.get_mut(k).expect("path from this manifest"),
                        Value::Array(a) => &mut a[k.parse::<usize>().expect("index")],
                        _ => unreachable!("paths go through containers"),
                    };
                }
                let replacement = match self {
                    Damage::ManifestRetype { to, .. } | Damage::ManifestNumber { to, .. } => {
                        Some(to.clone())
                    }
                    _ => None,
                };
                match (node, replacement) {
                    (Value::Object(o), None) => {
                        o.remove(last);
                    }
                    (Value::Array(a), None) => {
                        a.remove(last.parse::<usize>().expect("index"));
                    }
                    (Value::Object(o), Some(v)) => {
                        o.insert(last.clone(), v);
                    }
                    (Value::Array(a), Some(v)) => a[last.parse::<usize>().expect("index")] = v,
                    _ => unreachable!(),
                }
                write_json(&manifest_path, &m)?;
            }
            _ => {
                let (table, _) = self.table().expect("a table damage");
                let path = dir.join(table);
                let batch = read_table(&path)?;
                let Some(batch) = self.change(batch)? else {
                    return Ok(false);
                };
                write_table(&path, &batch)?;
            }
        }
        if let Some((table, true)) = self.table() {
            rehash(dir, table)?;
        }
        Ok(true)
    }

    /// The damaged batch, or None when the damage does not apply to it.
    fn change(&self, batch: RecordBatch) -> Result<Option<RecordBatch>, String> {
        let schema = batch.schema();
        let index = |c: &str| schema.index_of(c).map_err(|e| e.to_string());
        let rebuild = |fields: Vec<Field>, columns: Vec<ArrayRef>| {
            RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
                .map(Some)
                .map_err(|e| e.to_string())
        };
        let fields: Vec<Field> = schema.fields().iter().map(|f| f.as_ref().clone()).collect();
        let mut columns = batch.columns().to_vec();
        match self {
            Damage::Cast { column, to, .. } => {
                let i = index(column)?;
                if fields[i].data_type() == to {
                    return Ok(None);
                }
                let Ok(cast) = arrow::compute::cast(&columns[i], to) else {
                    return Ok(None);
                };
                let mut fields = fields;
                fields[i] = fields[i]
                    .clone()
                    .with_data_type(to.clone())
                    .with_nullable(true);
                columns[i] = cast;
                rebuild(fields, columns)
            }
            Damage::Drop { column, .. } => {
                let i = index(column)?;
                let mut fields = fields;
                fields.remove(i);
                columns.remove(i);
                rebuild(fields, columns)
            }
            Damage::Rename { column, to, .. } => {
                let i = index(column)?;
                if column == to {
                    return Ok(None);
                }
                let mut fields = fields;
                fields[i] = fields[i].clone().with_name(to);
                rebuild(fields, columns)
            }
            Damage::Nulls { column, rows, .. } => {
                let i = index(column)?;
                let n = batch.num_rows();
                if n == 0 {
                    return Ok(None);
                }
                let mut valid: Vec<bool> = (0..n).map(|r| columns[i].is_valid(r)).collect();
                for &r in rows {
                    valid[r.min(n - 1)] = false;
                }
                let data = columns[i]
                    .to_data()
                    .into_builder()
                    .nulls(Some(NullBuffer::from(valid)))
                    .build()
                    .map_err(|e| e.to_string())?;
                columns[i] = make_array(data);
                let mut fields = fields;
                fields[i] = fields[i].clone().with_nullable(true);
                rebuild(fields, columns)
            }
            Damage::Duplicate { row, times, .. } => {
                let n = batch.num_rows() as u32;
                let row = (*row as u32).min(n.saturating_sub(1));
                let picked: Vec<u32> = (0..n)
                    .flat_map(|r| std::iter::repeat_n(r, if r == row { 1 + times } else { 1 }))
                    .collect();
                take_rows(&batch, picked)
            }
            Damage::Delete { row, .. } => {
                let picked: Vec<u32> = (0..batch.num_rows() as u32)
                    .filter(|&r| r as usize != *row)
                    .collect();
                take_rows(&batch, picked)
            }
            Damage::Empty { .. } => Ok(Some(batch.slice(0, 0))),
            Damage::Swap { a, b, .. } => {
                let n = batch.num_rows();
                if n == 0 || a == b {
                    return Ok(None);
                }
                let picked: Vec<u32> = (0..n)
                    .map(|r| if r == *a { *b } else if r == *b { *a } else { r } as u32)
                    .collect();
                take_rows(&batch, picked)
            }
            Damage::Values {
                column,
                rows,
                which,
                ..
            } => {
                let i = index(column)?;
                let Some(changed) = odd_values(&columns[i], rows, *which) else {
                    return Ok(None);
                };
                columns[i] = changed;
                rebuild(fields, columns)
            }
            _ => unreachable!("byte and manifest damages do not change batches"),
        }
    }
}

/// How many odd values [`odd_values`] knows per type.
const ODD_VALUES: usize = 6;

/// `col` with the values at `rows` replaced by odd value `which` of its type; None
/// for a type it does not know.
fn odd_values(col: &ArrayRef, rows: &[usize], which: usize) -> Option<ArrayRef> {
    use arrow::array::{
        AsArray, FixedSizeListArray, Float32Array, StringArray, UInt16Array, UInt64Array,
        UInt8Array,
    };
    use arrow::datatypes::{Float32Type, UInt16Type, UInt32Type, UInt64Type, UInt8Type};
    let n = col.len();
    let hit = |r: usize| rows.contains(&r);
    macro_rules! ints {
        ($ty:ty, $arr:ty, $odd:expr) => {{
            let odd: [_; ODD_VALUES] = $odd;
            let a = col.as_primitive::<$ty>();
            let v: $arr = (0..n)
                .map(|r| {
                    if a.is_null(r) {
                        None
                    } else if hit(r) {
                        Some(odd[which])
                    } else {
                        Some(a.value(r))
                    }
                })
                .collect();
            Some(Arc::new(v) as ArrayRef)
        }};
    }
    match col.data_type() {
        DataType::UInt8 => ints!(UInt8Type, UInt8Array, [0, 1, 5, 50, 254, u8::MAX]),
        DataType::UInt16 => ints!(UInt16Type, UInt16Array, [0, 1, 25, 26, 1000, u16::MAX]),
        DataType::UInt32 => ints!(UInt32Type, UInt32Array, [0, 1, 11, 12, 99_999, u32::MAX]),
        DataType::UInt64 => ints!(
            UInt64Type,
            UInt64Array,
            [0, 1, 12, 1 << 40, u64::MAX - 1, u64::MAX]
        ),
        DataType::Float32 => ints!(
            Float32Type,
            Float32Array,
            [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -1e38, 1e38]
        ),
        DataType::Utf8 => {
            let odd = [
                "",
                " ",
                "é\u{0}\u{7f}",
                "../x",
                "random",
                &"x".repeat(10_000),
            ];
            let a = col.as_string::<i32>();
            let v: StringArray = (0..n)
                .map(|r| {
                    if a.is_null(r) {
                        None
                    } else if hit(r) {
                        Some(odd[which].to_string())
                    } else {
                        Some(a.value(r).to_string())
                    }
                })
                .collect();
            Some(Arc::new(v) as ArrayRef)
        }
        DataType::FixedSizeList(item, size) => {
            let list = col.as_fixed_size_list();
            let size = *size as usize;
            let values = list.values();
            // One item per hit row: the first, the last or a middle one.
            let at = [0, size - 1, size / 2][which % 3];
            let item_rows: Vec<usize> = rows.iter().map(|r| r * size + at).collect();
            let values = odd_values(values, &item_rows, which)?;
            let out = FixedSizeListArray::try_new(
                item.clone(),
                size as i32,
                values,
                list.nulls().cloned(),
            )
            .ok()?;
            Some(Arc::new(out) as ArrayRef)
        }
        _ => None,
    }
}

fn take_rows(batch: &RecordBatch, rows: Vec<u32>) -> Result<Option<RecordBatch>, String> {
    let indices = UInt32Array::from(rows);
    let columns = batch
        .columns()
        .iter()
        .map(|c| arrow::compute::take(c, &indices, None))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    RecordBatch::try_new(batch.schema(), columns)
        .map(Some)
        .map_err(|e| e.to_string())
}

pub fn read_table(path: &Path) -> Result<RecordBatch, String> {
    let file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| e.to_string())?;
    let schema = builder.schema().clone();
    let batches = builder
        .build()
        .map_err(|e| e.to_string())?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    arrow::compute::concat_batches(&schema, &batches).map_err(|e| e.to_string())
}

pub fn write_table(path: &Path, batch: &RecordBatch) -> Result<(), String> {
    let file = File::create(path).map_err(|e| e.to_string())?;
    let mut writer = ArrowWriter::try_new(file, batch.schema(), None).map_err(|e| e.to_string())?;
    writer.write(batch).map_err(|e| e.to_string())?;
    writer.close().map_err(|e| e.to_string())?;
    Ok(())
}

fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

fn write_json(path: &Path, v: &Value) -> Result<(), String> {
    let mut text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    text.push('\n');
    std::fs::write(path, text).map_err(|e| e.to_string())
}

fn sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The manifest's entry for `table` made to describe the file as it now is.
fn rehash(dir: &Path, table: &str) -> Result<(), String> {
    let path = dir.join(MANIFEST);
    let mut m = read_json(&path)?;
    let bytes = std::fs::read(dir.join(table)).map_err(|e| e.to_string())?;
    let rows = read_table(&dir.join(table)).ok().map(|b| b.num_rows());
    if let Some(entry) = m.get_mut("tables").and_then(|t| t.get_mut(table)) {
        entry["bytes"] = serde_json::json!(bytes.len());
        entry["sha256"] = serde_json::json!(sha256(&bytes));
        if entry.get("blake3").is_some() {
            entry["blake3"] = serde_json::json!(blake3::hash(&bytes).to_hex().to_string());
        }
        if let Some(rows) = rows {
            entry["rows"] = serde_json::json!(rows);
        }
    }
    // The counts follow too, so that row damages get past the count checks.
    let count = table.trim_end_matches(".parquet");
    if let (Some(rows), Some(counts)) = (rows, m.get_mut("counts")) {
        if counts.get(count).is_some() {
            counts[count] = serde_json::json!(rows);
        }
    }
    write_json(&path, &m)
}

// ----------------------------------------------------------------------- verbs

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verb {
    Inspect,
    Verify,
    Filter,
    Label,
    Score,
    RewardTrain,
    BcTrain,
    Export,
    Mix,
    Finetune,
    /// `mpeds import` (only when the binary has it).
    Import,
}

/// Every verb a case can run; [`Fixture::verbs`] keeps those the binary has.
pub const VERBS: &[Verb] = &[
    Verb::Inspect,
    Verb::Verify,
    Verb::Filter,
    Verb::Label,
    Verb::Score,
    Verb::RewardTrain,
    Verb::BcTrain,
    Verb::Export,
    Verb::Mix,
    Verb::Finetune,
    Verb::Import,
];

impl Verb {
    pub fn name(self) -> &'static str {
        match self {
            Verb::Inspect => "inspect",
            Verb::Verify => "verify",
            Verb::Filter => "filter",
            Verb::Label => "label",
            Verb::Score => "score",
            Verb::RewardTrain => "reward train",
            Verb::BcTrain => "bc train",
            Verb::Export => "export",
            Verb::Mix => "mix",
            Verb::Finetune => "vdn finetune",
            Verb::Import => "import",
        }
    }

    /// Does it change the dataset directory in place?
    pub fn in_place(self) -> bool {
        matches!(self, Verb::Label | Verb::Score)
    }

    /// The arguments for dataset `ds` and output `out`, some drawn from `rng`.
    fn args(self, fx: &Fixture, ds: &Path, out: &Path, rng: &mut Rng) -> Vec<String> {
        let p = |p: &Path| p.display().to_string();
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let mut a: Vec<String> = self.name().split(' ').map(String::from).collect();
        match self {
            Verb::Inspect => {
                a.push(p(ds));
                if rng.coin() {
                    a.push("--json".into());
                }
            }
            Verb::Verify => a.push(p(ds)),
            Verb::Filter => {
                a.extend(s(&["--ratio", *rng.pick(&["0.5", "1.0", "0.01"])]));
                if rng.below(4) == 0 {
                    a.extend(s(&["--by", "true_return"]));
                }
                a.extend([p(ds), "-o".into(), p(out)]);
            }
            Verb::Label => {
                a.extend([
                    p(ds),
                    "--force".into(),
                    "--pairs-per-episode".into(),
                    "2".into(),
                ]);
                if rng.coin() {
                    a.push("--per-agent".into());
                }
                if rng.coin() {
                    a.extend(s(&["--normalize", "range"]));
                }
            }
            Verb::Score => a.extend(["--reward-model".into(), p(&fx.rm), p(ds)]),
            Verb::RewardTrain => {
                a.extend([p(ds), "-o".into(), p(out)]);
                a.extend(s(&[
                    "--epochs",
                    "1",
                    "--hidden",
                    "4",
                    "--batch-episodes",
                    "4",
                ]));
                a.extend(s(&["--arch", *rng.pick(&["mlp", "gru", "linear"])]));
                if rng.coin() {
                    a.extend(s(&["--input", "per-agent"]));
                }
            }
            Verb::BcTrain => {
                a.extend([p(ds), "-o".into(), p(out)]);
                a.extend(s(&["--epochs", "1", "--hidden", "4", "--head", "4"]));
            }
            Verb::Export => {
                a.extend(s(&["--format", *rng.pick(&["csv", "jsonl", "arrow"])]));
                a.extend([p(ds), "-o".into(), p(out)]);
            }
            Verb::Mix => {
                a.extend(s(&["--ratios", "d=1,b=1", "--total", "8", "-o"]));
                a.extend([p(out), format!("d={}", p(ds)), format!("b={}", p(&fx.base))]);
            }
            Verb::Finetune => {
                a.push(p(ds));
                a.extend([
                    "--reward-model".into(),
                    p(&fx.rm),
                    "--reference".into(),
                    p(&fx.bc),
                ]);
                a.extend(s(&[
                    "--updates",
                    "2",
                    "--batch-episodes",
                    "4",
                    "--hidden",
                    "8",
                ]));
                a.extend(["-o".into(), p(out)]);
            }
            Verb::Import => {
                a.extend(s(&["--env", "spread", "--steps"]));
                a.push(p(&ds.join("steps.parquet")));
                if rng.coin() {
                    a.extend(["--episodes".into(), p(&ds.join("episodes.parquet"))]);
                }
                if rng.coin() {
                    a.extend(["--pairs".into(), p(&ds.join("pairs.parquet"))]);
                }
                a.extend(["-o".into(), p(out)]);
            }
        }
        a
    }

    fn has_output(self) -> bool {
        !matches!(
            self,
            Verb::Inspect | Verb::Verify | Verb::Label | Verb::Score
        )
    }
}

// --------------------------------------------------------------------- fixture

/// The base dataset and models of one run, in a temporary directory.
pub struct Fixture {
    pub bin: PathBuf,
    pub root: tempfile::TempDir,
    /// Labelled and scored spread dataset.
    pub base: PathBuf,
    pub rm: PathBuf,
    pub bc: PathBuf,
    pub shape: Shape,
    /// The verbs this binary has.
    pub verbs: Vec<Verb>,
}

fn run_ok(bin: &Path, args: &[&str]) -> Result<(), String> {
    let o = Command::new(bin)
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .map_err(|e| format!("{}: {e}", bin.display()))?;
    if !o.status.success() {
        return Err(format!(
            "mpeds {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(())
}

impl Fixture {
    pub fn build(bin: &Path) -> Result<Fixture, String> {
        let root = tempfile::tempdir().map_err(|e| e.to_string())?;
        let at = |n: &str| root.path().join(n);
        let (base, rm, bc) = (at("base"), at("rm"), at("bc"));
        let s = |p: &Path| p.display().to_string();
        let (bs, rs, cs) = (s(&base), s(&rm), s(&bc));
        run_ok(
            bin,
            &[
                "generate",
                "--env",
                "spread",
                "--episodes",
                "12",
                "--seed",
                "1",
                "-o",
                &bs,
            ],
        )?;
        run_ok(bin, &["label", &bs, "--pairs-per-episode", "4"])?;
        run_ok(
            bin,
            &[
                "reward", "train", &bs, "-o", &rs, "--epochs", "1", "--hidden", "4",
            ],
        )?;
        run_ok(bin, &["score", "--reward-model", &rs, &bs])?;
        run_ok(
            bin,
            &[
                "bc", "train", &bs, "-o", &cs, "--epochs", "1", "--hidden", "4",
            ],
        )?;
        let shape = Shape::of(&base)?;
        let verbs = VERBS
            .iter()
            .copied()
            .filter(|&v| {
                v != Verb::Import
                    || Command::new(bin)
                        .args(["import", "--help"])
                        .stdout(Stdio::null())
                        .stderr(Stdio::null())
                        .status()
                        .is_ok_and(|s| s.success())
            })
            .collect();
        Ok(Fixture {
            bin: bin.to_path_buf(),
            root,
            base,
            rm,
            bc,
            shape,
            verbs,
        })
    }
}

// ----------------------------------------------------------------------- cases

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Exit 0.
    Success,
    /// A one-line error, nothing left behind.
    Refused,
    /// A panic on the KNOWN_DATA_PANICS list.
    KnownPanic(usize),
    Failed(String),
}

#[derive(Debug, Clone)]
pub struct Outcome {
    pub case: u64,
    pub damage: String,
    pub verb: &'static str,
    pub args: Vec<String>,
    pub stderr: String,
    pub seconds: f64,
    pub verdict: Verdict,
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "case {}: damage [{}], verb `{}` ({:.2} s): {:?}\n  mpeds {}\n  stderr: {}",
            self.case,
            self.damage,
            self.verb,
            self.seconds,
            self.verdict,
            self.args.join(" "),
            self.stderr.trim().replace('\n', "\n          ")
        )
    }
}

fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            out.insert(name, std::fs::read(e.path()).unwrap_or_default());
        }
    }
    out
}

fn copy_dir(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::create_dir_all(to).map_err(|e| e.to_string())?;
    for e in std::fs::read_dir(from).map_err(|e| e.to_string())? {
        let e = e.map_err(|e| e.to_string())?;
        std::fs::copy(e.path(), to.join(e.file_name())).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Names in `dir` that look like a verb's temporary files.
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(".tmp-") || n.contains("tmp-") || n.ends_with(".old"))
                .collect()
        })
        .unwrap_or_default()
}

/// Run `cmd`, killing it after [`TIMEOUT`]. (exit code or None if killed/signalled,
/// stderr)
fn run_with_timeout(mut cmd: Command) -> Result<(Option<i32>, String, bool), String> {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let mut stderr = child.stderr.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let start = Instant::now();
    let (status, timed_out) = loop {
        if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
            break (status, false);
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            break (child.wait().map_err(|e| e.to_string())?, true);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stderr = reader.join().unwrap_or_default();
    Ok((status.code(), stderr, timed_out))
}

/// Case `case` of run `seed`: damage a copy of the base dataset, run a verb, judge.
pub fn run_case(fx: &Fixture, seed: u64, case: u64) -> Outcome {
    let mut rng = Rng::for_case(seed, case);
    let dir = fx.root.path().join(format!("case-{case}"));
    let ds = dir.join("ds");
    let _ = std::fs::remove_dir_all(&dir);
    // Draw damages until one applies (a cast arrow cannot do is redrawn).
    let damage = loop {
        let d = Damage::random(&mut rng, &fx.shape);
        let _ = std::fs::remove_dir_all(&ds);
        copy_dir(&fx.base, &ds).expect("copy the base dataset");
        match d.apply(&ds) {
            Ok(true) => break d,
            Ok(false) => continue,
            Err(e) => panic!("case {case}: could not apply [{d}]: {e}"),
        }
    };
    let verb = *rng.pick(&fx.verbs);
    run_damaged(fx, case, &damage, verb, &mut rng)
}

/// Run `verb` (its random arguments from `rng`) on the damaged copy in case `case`'s
/// directory, and judge. For replays of a given damage, use [`run_given`].
fn run_damaged(fx: &Fixture, case: u64, damage: &Damage, verb: Verb, rng: &mut Rng) -> Outcome {
    let dir = fx.root.path().join(format!("case-{case}"));
    let ds = dir.join("ds");
    let out = dir.join("out");
    let args = verb.args(fx, &ds, &out, rng);
    let before = snapshot(&ds);
    let mut cmd = Command::new(&fx.bin);
    cmd.args(&args)
        .env_remove("RUST_BACKTRACE")
        .current_dir(&dir);
    let start = Instant::now();
    let (code, stderr, timed_out) = run_with_timeout(cmd).expect("run mpeds");
    let seconds = start.elapsed().as_secs_f64();
    let after = snapshot(&ds);
    let mut problems = Vec::new();
    let failed = code != Some(0);
    if timed_out {
        problems.push(format!("no answer within {} s (killed)", TIMEOUT.as_secs()));
    } else if code.is_none() {
        problems.push("killed by a signal (abort?)".to_string());
    }
    let panicked = stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE");
    if failed {
        let lines = stderr.trim().lines().count();
        if panicked {
            problems.push("panicked".to_string());
        } else if lines != 1 {
            problems.push(format!("stderr has {lines} lines, not 1"));
        }
        if verb.has_output() && out.exists() {
            problems.push(format!("the failed verb left its output {}", out.display()));
        }
        if verb.in_place() && before != after {
            problems.push("the failed verb changed the dataset it modifies in place".into());
        }
    }
    if !verb.in_place() && before != after {
        problems.push("a verb that only reads the dataset changed it".into());
    }
    for place in [&dir, &ds] {
        let left = leftovers(place);
        if !left.is_empty() {
            problems.push(format!(
                "temporary files left in {}: {left:?}",
                place.display()
            ));
        }
    }
    let verdict = if problems.is_empty() {
        if failed {
            Verdict::Refused
        } else {
            Verdict::Success
        }
    } else if let Some(i) = (failed
        && problems
            .iter()
            .all(|p| p == "panicked" || p.starts_with("stderr has ") || p.starts_with("killed")))
    .then(|| {
        KNOWN_DATA_PANICS
            .iter()
            .position(|(v, needle)| (*v == "*" || *v == verb.name()) && stderr.contains(needle))
    })
    .flatten()
    {
        Verdict::KnownPanic(i)
    } else {
        Verdict::Failed(problems.join("; "))
    };
    let _ = std::fs::remove_dir_all(&dir);
    Outcome {
        case,
        damage: damage.to_string(),
        verb: verb.name(),
        args,
        stderr,
        seconds,
        verdict,
    }
}

/// One given damage and verb (a regression case), numbered `case` (its directory).
pub fn run_given(fx: &Fixture, case: u64, damage: &Damage, verb: Verb) -> Outcome {
    let ds = fx.root.path().join(format!("case-{case}")).join("ds");
    let _ = std::fs::remove_dir_all(ds.parent().unwrap());
    copy_dir(&fx.base, &ds).expect("copy the base dataset");
    assert!(
        damage.apply(&ds).expect("apply the damage"),
        "[{damage}] does not apply"
    );
    run_damaged(fx, case, damage, verb, &mut Rng::new(case))
}

/// Run cases `cases` of run `seed` on `threads` threads; outcomes in case order.
pub fn run_cases(fx: &Fixture, seed: u64, cases: &[u64], threads: usize) -> Vec<Outcome> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&case) = cases.get(i) else { break };
                let o = run_case(fx, seed, case);
                results.lock().unwrap().push(o);
            });
        }
    });
    let mut v = results.into_inner().unwrap();
    v.sort_by_key(|o| o.case);
    v
}

/// A summary of outcomes: counts per verdict and verb, and each failure in full.
pub fn summary(outcomes: &[Outcome]) -> String {
    let mut by_verb: BTreeMap<&str, [usize; 4]> = BTreeMap::new();
    for o in outcomes {
        let k = match o.verdict {
            Verdict::Success => 0,
            Verdict::Refused => 1,
            Verdict::KnownPanic(_) => 2,
            Verdict::Failed(_) => 3,
        };
        by_verb.entry(o.verb).or_default()[k] += 1;
    }
    let mut s = String::from("verb            success refused known-panic FAILED\n");
    for (v, c) in &by_verb {
        s += &format!("{v:<15} {:>7} {:>7} {:>11} {:>6}\n", c[0], c[1], c[2], c[3]);
    }
    for o in outcomes {
        if matches!(o.verdict, Verdict::Failed(_) | Verdict::KnownPanic(_)) {
            s += &format!("{o}\n");
        }
    }
    let hit: Vec<usize> = outcomes
        .iter()
        .filter_map(|o| match o.verdict {
            Verdict::KnownPanic(i) => Some(i),
            _ => None,
        })
        .collect();
    for (i, entry) in KNOWN_DATA_PANICS.iter().enumerate() {
        if !hit.contains(&i) {
            s += &format!("KNOWN_DATA_PANICS[{i}] {entry:?} was not hit by these cases\n");
        }
    }
    s
}
