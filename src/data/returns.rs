//! Queries over dataset tables, through polars' lazy engine (projection pushdown:
//! only the columns a query names are read). polars stays behind this module.

use std::path::Path;

use polars::prelude::*;

use super::schema as col;
use super::{DataError, Dataset, Result, EPISODES_FILE};

/// The episodes table as a lazy frame, once its bytes are the manifest's and its
/// columns are ones the normaliser accepts (so polars only ever sees a table every
/// other reader would read too).
fn scan_episodes(ds: &Dataset) -> Result<LazyFrame> {
    ds.check_table(EPISODES_FILE)?;
    let path = ds.path(EPISODES_FILE);
    let file = std::fs::File::open(&path).map_err(|e| DataError::new(&path, e))?;
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| DataError::new(&path, format!("not a readable Parquet file: {e}")))?;
    super::normalize::Normalizer::new(builder.schema(), col::EPISODES, ds.dims())
        .map_err(|e| DataError::new(&path, e))?;
    let p = path
        .to_str()
        .ok_or_else(|| DataError::new(&path, "path is not valid UTF-8"))?;
    LazyFrame::scan_parquet(PlRefPath::new(p), ScanArgsParquet::default())
        .map_err(|e| polars_error(&path, e))
}

/// polars' errors carry the query plan on further lines: the first says what failed.
fn polars_error(path: &Path, e: PolarsError) -> DataError {
    let text = e.to_string();
    DataError::new(
        path,
        text.lines().next().unwrap_or("polars query failed").trim(),
    )
}

/// Return statistics of one group of episodes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReturnStats {
    pub source: String,
    pub episodes: u64,
    pub steps: u64,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub q25: f64,
    pub median: f64,
    pub q75: f64,
    pub max: f64,
    /// Mean predicted return, once the dataset has been scored.
    pub pred_mean: Option<f64>,
}

fn stats_exprs() -> Vec<Expr> {
    let r = || col(col::TRUE_RETURN).cast(DataType::Float64);
    vec![
        len().cast(DataType::UInt64).alias("episodes"),
        col(col::LENGTH).cast(DataType::UInt64).sum().alias("steps"),
        r().mean().alias("mean"),
        r().std(0).alias("std"),
        r().min().alias("min"),
        r().quantile(lit(0.25), QuantileMethod::Linear).alias("q25"),
        r().median().alias("median"),
        r().quantile(lit(0.75), QuantileMethod::Linear).alias("q75"),
        r().max().alias("max"),
        col(col::PRED_RETURN)
            .cast(DataType::Float64)
            .mean()
            .alias("pred_mean"),
    ]
}

fn rows(df: &DataFrame, all: bool) -> PolarsResult<Vec<ReturnStats>> {
    let f = |name: &str| -> PolarsResult<Vec<Option<f64>>> {
        Ok(df
            .column(name)?
            .cast(&DataType::Float64)?
            .f64()?
            .iter()
            .collect())
    };
    let (eps, steps) = (f("episodes")?, f("steps")?);
    let (mean, std, min, q25, med, q75, max, pred) = (
        f("mean")?,
        f("std")?,
        f("min")?,
        f("q25")?,
        f("median")?,
        f("q75")?,
        f("max")?,
        f("pred_mean")?,
    );
    let sources: Vec<String> = if all {
        vec!["(all)".to_string(); df.height()]
    } else {
        df.column(col::SOURCE)?
            .str()?
            .iter()
            .map(|s| s.unwrap_or("").to_string())
            .collect()
    };
    let g = |v: &Vec<Option<f64>>, i: usize| v[i].unwrap_or(f64::NAN);
    Ok((0..df.height())
        .map(|i| ReturnStats {
            source: sources[i].clone(),
            episodes: g(&eps, i) as u64,
            steps: g(&steps, i) as u64,
            mean: g(&mean, i),
            std: g(&std, i),
            min: g(&min, i),
            q25: g(&q25, i),
            median: g(&med, i),
            q75: g(&q75, i),
            max: g(&max, i),
            pred_mean: pred[i],
        })
        .collect())
}

/// Per-source return statistics, plus one row over all episodes (last).
pub fn return_stats(ds: &Dataset) -> Result<Vec<ReturnStats>> {
    let path = ds.path(EPISODES_FILE);
    let err = |e: PolarsError| polars_error(&path, e);
    let per = scan_episodes(ds)?
        .group_by([col(col::SOURCE)])
        .agg(stats_exprs())
        .sort([col::SOURCE], SortMultipleOptions::default())
        .collect()
        .map_err(err)?;
    let all = scan_episodes(ds)?
        .select(stats_exprs())
        .collect()
        .map_err(err)?;
    let mut out = rows(&per, false).map_err(err)?;
    out.extend(rows(&all, true).map_err(err)?);
    Ok(out)
}

/// One f32 column of the episodes table, in table order.
pub fn episode_column(ds: &Dataset, name: &str) -> Result<Vec<f32>> {
    let path = ds.path(EPISODES_FILE);
    let err = |e: PolarsError| polars_error(&path, e);
    let df = scan_episodes(ds)?
        .select([col(name).cast(DataType::Float32)])
        .collect()
        .map_err(err)?;
    let values = df
        .column(name)
        .map_err(err)?
        .f32()
        .map_err(err)?
        .iter()
        .map(|v| v.unwrap_or(f32::NAN))
        .collect();
    Ok(values)
}

/// The `k` episode ids with the highest `by` (ties: lower id first), via polars:
/// sort + limit over two projected columns. Errors if `by` has nulls.
pub fn top_episodes(ds: &Dataset, by: &str, k: usize) -> Result<Vec<u32>> {
    let path = ds.path(EPISODES_FILE);
    let err = |e: PolarsError| polars_error(&path, e);
    let lf = scan_episodes(ds)?;
    let schema = lf.clone().collect_schema().map_err(err)?;
    match schema.get(by) {
        None => return Err(DataError::new(&path, format!("no episode column '{by}'"))),
        Some(dt) if !dt.is_primitive_numeric() => {
            return Err(DataError::new(
                &path,
                format!("column '{by}' is {dt}, not a number"),
            ))
        }
        _ => {}
    }
    let nulls = lf
        .clone()
        .select([col(by).null_count()])
        .collect()
        .map_err(err)?;
    let n_null = nulls
        .column(by)
        .map_err(err)?
        .cast(&DataType::UInt64)
        .map_err(err)?
        .u64()
        .map_err(err)?
        .get(0)
        .unwrap_or(0);
    if n_null > 0 {
        let hint = if by == col::PRED_RETURN {
            ": run `mpeds score --reward-model MODEL DIR` first"
        } else {
            ""
        };
        return Err(DataError::new(
            &path,
            format!("'{by}' is missing for {n_null} episodes{hint}"),
        ));
    }
    let top = lf
        .select([col(col::EPISODE), col(by)])
        .sort_by_exprs(
            [col(by), col(col::EPISODE)],
            SortMultipleOptions::default().with_order_descending_multi([true, false]),
        )
        .limit(k as IdxSize)
        .select([col(col::EPISODE).strict_cast(DataType::UInt32)])
        .collect()
        .map_err(err)?;
    Ok(top
        .column(col::EPISODE)
        .map_err(err)?
        .u32()
        .map_err(err)?
        .iter()
        .flatten()
        .collect())
}

/// The episodes `filter --ratio ratio` keeps of `episodes`: round(ratio · n), at least
/// one (ratio in (0, 1]).
pub fn kept_count(ratio: f64, episodes: usize) -> usize {
    ((ratio * episodes as f64).round() as usize).clamp(1, episodes.max(1))
}

/// How well `filter --ratio R` (by `pred_return`) picks the truly best episodes:
/// of the episodes it keeps, the share that are also in the top of the same count by
/// `true_return` (both with the filter's tie order, lower id first). A measurement
/// for people (`mpeds inspect --precision`), never a trainer's input.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeptPrecision {
    /// The filter's ratio R.
    pub ratio: f64,
    /// Episodes in the dataset.
    pub episodes: u64,
    /// Episodes the filter keeps: round(R · episodes), at least one.
    pub kept: u64,
    /// Of those, how many are in the true top `kept`.
    pub in_true_top: u64,
    /// in_true_top / kept.
    pub precision: f64,
}

/// [`KeptPrecision`] of a scored dataset at `ratio` (in (0, 1]).
pub fn kept_precision(ds: &Dataset, ratio: f64) -> Result<KeptPrecision> {
    if !(ratio > 0.0 && ratio <= 1.0) {
        return Err(DataError::new(
            &ds.dir,
            format!("the ratio must be in (0, 1], got {ratio}"),
        ));
    }
    let episodes = ds.manifest.counts.episodes as usize;
    if episodes == 0 {
        return Err(DataError::new(&ds.dir, "no episodes to filter"));
    }
    let k = kept_count(ratio, episodes);
    let kept = top_episodes(ds, col::PRED_RETURN, k)?;
    let truth: std::collections::HashSet<u32> =
        top_episodes(ds, col::TRUE_RETURN, k)?.into_iter().collect();
    let hits = kept.iter().filter(|e| truth.contains(e)).count();
    Ok(KeptPrecision {
        ratio,
        episodes: episodes as u64,
        kept: kept.len() as u64,
        in_true_top: hits as u64,
        precision: hits as f64 / kept.len().max(1) as f64,
    })
}
