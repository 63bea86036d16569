//! Writing predicted rewards into a dataset: the storage half of `score`.
//!
//! steps.parquet and episodes.parquet are rewritten with `pred_reward` and
//! `pred_return` filled, each to a temporary file in the dataset directory and then
//! renamed over the original; the manifest (new hashes, a `score` lineage step) is
//! written last, so a dataset is never left with a table its manifest does not
//! describe unless the process dies between two renames (which `verify` reports).

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, AsArray, Float32Array, RecordBatch};
use arrow::datatypes::{UInt16Type, UInt32Type};

use super::manifest::LineageStep;
use super::schema::{self as col};
use super::tensor::StepTensors;
use super::{
    DataError, Dataset, Result, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP, MANIFEST_FILE,
    STEPS_FILE, STEPS_ROW_GROUP,
};

#[derive(Debug, Clone, serde::Serialize)]
pub struct ScoreSummary {
    pub path: String,
    pub episodes: u64,
    pub steps: u64,
    pub mean_pred_return: f64,
}

/// Removes the temporary files it names unless disarmed: a failed score leaves the
/// dataset as it was.
struct TempFiles(Vec<PathBuf>);

impl Drop for TempFiles {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// The batch under the canonical schema with `name` replaced by `values`.
fn with_column(
    batch: &RecordBatch,
    schema: &arrow::datatypes::SchemaRef,
    name: &str,
    values: ArrayRef,
) -> Result<RecordBatch, String> {
    let i = batch.schema().index_of(name).map_err(|e| e.to_string())?;
    let mut columns = batch.columns().to_vec();
    columns[i] = values;
    RecordBatch::try_new(schema.clone(), columns).map_err(|e| e.to_string())
}

/// A model's predictions for some episodes: the members' mean and, for an ensemble,
/// their spread. Per-step values are `[episode, t]`, summed over a per-agent model's
/// agents.
#[derive(Clone, Debug, PartialEq)]
pub struct Scores {
    /// Mean over members of the per-step reward (a single model's own rewards).
    pub per_step: Vec<f32>,
    /// Σ_t `per_step`, per episode (the one summation order of
    /// [`crate::reward::episode_returns`]).
    pub returns: Vec<f32>,
    /// Standard deviation over members (divisor K) of the per-step reward; `None` for
    /// a single model.
    pub per_step_std: Option<Vec<f32>>,
    /// Standard deviation over members of the predicted return; `None` for one model.
    pub returns_std: Option<Vec<f32>>,
}

/// Episodes scored at a time, so `score`'s memory does not grow with the dataset. A
/// multiple of the reward model's inference chunk: the scores are the bits scoring the
/// whole table at once gives.
pub const SCORE_BLOCK: usize = 4096;

/// Per-step scores computed but not yet written, and the per-episode ones (small: kept
/// for the episodes table).
#[derive(Default)]
struct Scored {
    rewards: Vec<f32>,
    reward_std: Option<Vec<f32>>,
    ids: Vec<u32>,
    returns: Vec<f32>,
    returns_std: Option<Vec<f32>>,
}

impl Scored {
    fn push(&mut self, block: StepTensors, s: Scores) -> std::result::Result<(), String> {
        if s.per_step.len() != block.episodes * block.horizon || s.returns.len() != block.episodes {
            return Err("the model gave the wrong number of scores".into());
        }
        self.rewards.extend_from_slice(&s.per_step);
        if let Some(std) = s.per_step_std {
            self.reward_std.get_or_insert_with(Vec::new).extend(std);
        }
        self.ids.extend_from_slice(&block.ids);
        self.returns.extend_from_slice(&s.returns);
        if let Some(std) = s.returns_std {
            self.returns_std.get_or_insert_with(Vec::new).extend(std);
        }
        Ok(())
    }
}

/// Fill `pred_reward` and `pred_return` with `score`'s values (with `pred_reward_std`
/// and `pred_return_std` from an ensemble's spread, null without one) and record
/// `step` in the lineage. The steps are read, scored [`SCORE_BLOCK`] episodes at a
/// time, and written back in one pass, each batch as it was read.
pub fn write_scores(
    ds: &Dataset,
    mut score: impl FnMut(&StepTensors) -> std::result::Result<Scores, String>,
    step: LineageStep,
) -> Result<ScoreSummary> {
    let dims = ds.dims();
    let episodes = ds.manifest.counts.episodes as usize;
    let steps_path = ds.path(STEPS_FILE);
    let episodes_path = ds.path(EPISODES_FILE);
    let temps = TempFiles(vec![temp_path(&steps_path), temp_path(&episodes_path)]);
    let at_steps = |e: String| DataError::new(&steps_path, e);

    let schema = col::arrow_schema(col::STEPS, dims);
    let mut writer = TableWriter::create(&temps.0[0], schema.clone(), STEPS_ROW_GROUP)?;
    let horizon = ds.spec().horizon;
    let mut pending = StepTensors::empty(dims.agents, dims.obs_dim, horizon, false);
    let mut unwritten: VecDeque<RecordBatch> = VecDeque::new();
    let mut scored = Scored::default();
    let mut row = 0usize;
    let mut episode = 0u32;
    let mut batches = ds.batches(STEPS_FILE, None)?;
    loop {
        let batch = batches.next().transpose()?;
        if let Some(batch) = &batch {
            let e = batch
                .column_by_name(col::EPISODE)
                .expect("checked schema")
                .as_primitive::<UInt32Type>();
            let t = batch
                .column_by_name(col::T)
                .expect("checked schema")
                .as_primitive::<UInt16Type>();
            for i in 0..batch.num_rows() {
                let r = row + i;
                let (e, t) = (e.value(i), t.value(i) as usize);
                if t == 0 {
                    episode = e;
                }
                if t != r % horizon || e != episode {
                    return Err(at_steps(format!(
                        "step row {r} is (episode {e}, t {t}), expected (episode {episode}, t {}); run `mpeds verify`",
                        r % horizon
                    )));
                }
            }
            row += batch.num_rows();
            pending.append(batch).map_err(at_steps)?;
        }
        let last = batch.is_none();
        if last && row % horizon != 0 {
            return Err(at_steps(format!(
                "the last episode has {} of its {horizon} steps; run `mpeds verify`",
                row % horizon
            )));
        }
        while pending.episodes >= SCORE_BLOCK || (last && pending.episodes > 0) {
            let block = pending.take_front(pending.episodes.min(SCORE_BLOCK));
            let s = score(&block).map_err(at_steps)?;
            scored.push(block, s).map_err(at_steps)?;
        }
        unwritten.extend(batch);
        while unwritten
            .front()
            .is_some_and(|b| b.num_rows() <= scored.rewards.len())
        {
            let batch = unwritten.pop_front().expect("checked");
            let n = batch.num_rows();
            let values: ArrayRef =
                Arc::new(Float32Array::from_iter_values(scored.rewards.drain(..n)));
            let std: ArrayRef = Arc::new(match scored.reward_std.as_mut() {
                Some(s) => Float32Array::from_iter_values(s.drain(..n)),
                None => Float32Array::new_null(n),
            });
            let batch = with_column(&batch, &schema, col::PRED_REWARD, values)
                .and_then(|b| with_column(&b, &schema, col::PRED_REWARD_STD, std))
                .map_err(at_steps)?;
            writer.write(&batch)?;
        }
        if last {
            break;
        }
    }
    if row != episodes * horizon {
        return Err(at_steps(format!(
            "{row} step rows, expected {} of {episodes} episodes; run `mpeds verify`",
            episodes * horizon
        )));
    }
    let n_steps = writer.finish()?;
    let Scored {
        ids,
        returns: pred_return,
        returns_std: pred_return_std,
        ..
    } = scored;
    let pred_return_std = pred_return_std.as_deref();

    // episodes: small; looked up by id so the table order does not matter here.
    let position: HashMap<u32, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let schema = col::arrow_schema(col::EPISODES, dims);
    let mut writer = TableWriter::create(&temps.0[1], schema.clone(), EPISODES_ROW_GROUP)?;
    let mut total = 0.0f64;
    let mut n_episodes = 0usize;
    for batch in ds.batches(EPISODES_FILE, None)? {
        let batch = batch?;
        let e = batch
            .column_by_name(col::EPISODE)
            .expect("checked schema")
            .as_primitive::<UInt32Type>();
        let mut values = Vec::with_capacity(batch.num_rows());
        let mut stds = Vec::with_capacity(batch.num_rows());
        for id in e.values().iter() {
            let &i = position.get(id).ok_or_else(|| {
                DataError::new(
                    &episodes_path,
                    format!("episode {id} has no steps; run `mpeds verify`"),
                )
            })?;
            values.push(pred_return[i]);
            stds.push(pred_return_std.map(|s| s[i]));
            total += pred_return[i] as f64;
        }
        n_episodes += values.len();
        let values: ArrayRef = Arc::new(Float32Array::from(values));
        debug_assert_eq!(values.null_count(), 0);
        let std: ArrayRef = Arc::new(Float32Array::from(stds));
        let scored = with_column(&batch, &schema, col::PRED_RETURN, values)
            .and_then(|b| with_column(&b, &schema, col::PRED_RETURN_STD, std))
            .map_err(|e| DataError::new(&episodes_path, e))?;
        writer.write(&scored)?;
    }
    if n_episodes != episodes {
        return Err(DataError::new(
            &episodes_path,
            format!("{n_episodes} episodes, expected {episodes}; run `mpeds verify`"),
        ));
    }
    let n_eps = writer.finish()?;

    // Commit: tables first, the manifest that describes them last.
    let mut m = ds.manifest.clone();
    std::fs::rename(&temps.0[0], &steps_path).map_err(|e| DataError::new(&steps_path, e))?;
    std::fs::rename(&temps.0[1], &episodes_path).map_err(|e| DataError::new(&episodes_path, e))?;
    m.record_table(&ds.dir, STEPS_FILE, n_steps)?;
    m.record_table(&ds.dir, EPISODES_FILE, n_eps)?;
    m.lineage.push(step);
    m.write(&ds.path(MANIFEST_FILE))?;
    drop(temps);
    Ok(ScoreSummary {
        path: ds.dir.display().to_string(),
        episodes: n_eps,
        steps: n_steps,
        mean_pred_return: total / episodes.max(1) as f64,
    })
}
