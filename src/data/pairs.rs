//! Loading a labelled dataset's preference pairs for the trainers.
//!
//! Reads only `a`, `b` and `y` from pairs.parquet: the simulated probability `p` is
//! derived from the true returns, so it is never decoded on this path.

use std::collections::HashMap;

use arrow::array::{Array, AsArray};
use arrow::datatypes::{UInt32Type, UInt8Type};

use super::schema as col;
use super::{DataError, Dataset, Result, PAIRS_FILE};

/// Preference pairs as indices into the dataset's episode order (the order of
/// [`super::tensor::StepTensors::ids`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pairs {
    pub a: Vec<u32>,
    pub b: Vec<u32>,
    /// 1 when episode `a` is preferred.
    pub y: Vec<u8>,
}

impl Pairs {
    pub fn len(&self) -> usize {
        self.a.len()
    }

    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }
}

/// The pairs of `ds`, with episode ids mapped to positions in `ids` (table order).
///
/// Per-agent labels (`label --per-agent`) are read as independent comparisons of the
/// same two episodes: in the cooperative envs every agent's return is the team's.
pub fn load_pairs(ds: &Dataset, ids: &[u32]) -> Result<Pairs> {
    let path = ds.path(PAIRS_FILE);
    if !ds.has_pairs() || !path.is_file() {
        return Err(DataError::new(
            &path,
            format!(
                "dataset is not labelled: run `mpeds label {}` first",
                ds.dir.display()
            ),
        ));
    }
    let position: HashMap<u32, u32> = ids
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i as u32))
        .collect();
    let mut pairs = Pairs {
        a: Vec::new(),
        b: Vec::new(),
        y: Vec::new(),
    };
    for batch in ds.batches(PAIRS_FILE, Some(&[col::A, col::B, col::Y]))? {
        let batch = batch?;
        let column = |name: &str| batch.column_by_name(name).expect("projected column");
        let (a, b) = (
            column(col::A).as_primitive::<UInt32Type>(),
            column(col::B).as_primitive::<UInt32Type>(),
        );
        let y = column(col::Y).as_primitive::<UInt8Type>();
        if a.null_count() + b.null_count() + y.null_count() > 0 {
            return Err(DataError::new(&path, "a, b and y must not be null"));
        }
        for i in 0..batch.num_rows() {
            let find = |id: u32| {
                position.get(&id).copied().ok_or_else(|| {
                    DataError::new(
                        &path,
                        format!("pair refers to episode {id}, which is not in the dataset"),
                    )
                })
            };
            let (ea, eb) = (find(a.value(i))?, find(b.value(i))?);
            if ea == eb || y.value(i) > 1 {
                return Err(DataError::new(
                    &path,
                    format!(
                        "pair ({}, {}) with y = {}: episodes must differ and y be 0 or 1",
                        a.value(i),
                        b.value(i),
                        y.value(i)
                    ),
                ));
            }
            pairs.a.push(ea);
            pairs.b.push(eb);
            pairs.y.push(y.value(i));
        }
    }
    if pairs.is_empty() {
        return Err(DataError::new(&path, "no pairs to learn from"));
    }
    Ok(pairs)
}
