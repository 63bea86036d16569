//! Loading a dataset's steps into contiguous buffers for the trainers.
//!
//! Reads only `episode`, `obs` and `action` (and `pred_reward` on request):
//! ground-truth columns are never even decoded on this path, so no trainer can
//! see them.

use arrow::array::{Array, AsArray, FixedSizeListArray, RecordBatch};
use arrow::datatypes::{Float32Type, UInt32Type, UInt8Type};

use super::schema as col;
use super::{DataError, Dataset, Result, STEPS_FILE};

/// `[episodes, horizon, agents, obs_dim]` observations and `[episodes, horizon, agents]`
/// actions.
#[derive(Debug, Clone)]
pub struct StepTensors {
    pub episodes: usize,
    /// Steps per episode (the spec's).
    pub horizon: usize,
    pub agents: usize,
    pub obs_dim: usize,
    /// Episode ids in table order.
    pub ids: Vec<u32>,
    pub obs: Vec<f32>,
    pub actions: Vec<u8>,
    /// `[episodes, horizon]`, when asked for and the dataset is scored.
    pub pred_reward: Option<Vec<f32>>,
}

pub fn load_steps(ds: &Dataset, with_pred_reward: bool) -> Result<StepTensors> {
    let dims = ds.dims();
    let episodes = ds.manifest.counts.episodes as usize;
    let horizon = ds.spec().horizon;
    let rows = episodes * horizon;
    let mut data = StepTensors::empty(dims.agents, dims.obs_dim, horizon, with_pred_reward);
    data.reserve(episodes);
    let mut columns = vec![col::EPISODE, col::T, col::OBS, col::ACTION];
    if with_pred_reward {
        columns.push(col::PRED_REWARD);
    }
    let path = ds.path(STEPS_FILE);
    for batch in ds.batches(STEPS_FILE, Some(&columns))? {
        data.append(&batch?).map_err(|e| DataError::new(&path, e))?;
    }
    if data.rows() != rows || data.ids.len() != episodes {
        return Err(DataError::new(
            &path,
            format!("expected {rows} step rows of {episodes} episodes; run `mpeds verify`"),
        ));
    }
    Ok(data)
}

impl StepTensors {
    /// No steps yet; [`StepTensors::append`] fills it batch by batch.
    pub fn empty(agents: usize, obs_dim: usize, horizon: usize, with_pred_reward: bool) -> Self {
        StepTensors {
            episodes: 0,
            horizon,
            agents,
            obs_dim,
            ids: Vec::new(),
            obs: Vec::new(),
            actions: Vec::new(),
            pred_reward: with_pred_reward.then(Vec::new),
        }
    }

    fn reserve(&mut self, episodes: usize) {
        let rows = episodes * self.horizon;
        self.ids.reserve(episodes);
        self.obs.reserve(rows * self.agents * self.obs_dim);
        self.actions.reserve(rows * self.agents);
        if let Some(p) = self.pred_reward.as_mut() {
            p.reserve(rows);
        }
    }

    /// Step rows held, whole episodes or not.
    pub fn rows(&self) -> usize {
        self.actions.len() / self.agents
    }

    /// Appends a batch of step rows (`episode`, `t`, `obs`, `action`, and
    /// `pred_reward` when asked for) in table order. `episodes` counts whole episodes
    /// only: those the rows held so far complete.
    pub fn append(&mut self, batch: &RecordBatch) -> std::result::Result<(), String> {
        let e = batch
            .column_by_name(col::EPISODE)
            .unwrap()
            .as_primitive::<UInt32Type>();
        let t = batch
            .column_by_name(col::T)
            .unwrap()
            .as_primitive::<arrow::datatypes::UInt16Type>();
        for i in 0..batch.num_rows() {
            if t.value(i) == 0 {
                self.ids.push(e.value(i));
            }
        }
        let o: &FixedSizeListArray = batch.column_by_name(col::OBS).unwrap().as_fixed_size_list();
        self.obs
            .extend_from_slice(o.values().as_primitive::<Float32Type>().values());
        let a: &FixedSizeListArray = batch
            .column_by_name(col::ACTION)
            .unwrap()
            .as_fixed_size_list();
        self.actions
            .extend_from_slice(a.values().as_primitive::<UInt8Type>().values());
        if let Some(p) = self.pred_reward.as_mut() {
            let r = batch
                .column_by_name(col::PRED_REWARD)
                .unwrap()
                .as_primitive::<Float32Type>();
            if r.null_count() > 0 {
                return Err("pred_reward is missing: run `mpeds score` first".into());
            }
            p.extend_from_slice(r.values());
        }
        self.episodes = self.rows() / self.horizon;
        Ok(())
    }

    /// Moves the first `episodes` whole episodes out into tensors of their own, so a
    /// table can be worked through block by block.
    pub fn take_front(&mut self, episodes: usize) -> StepTensors {
        assert!(episodes <= self.episodes, "only whole episodes are taken");
        let rows = episodes * self.horizon;
        let per_row = self.agents * self.obs_dim;
        let front = StepTensors {
            episodes,
            horizon: self.horizon,
            agents: self.agents,
            obs_dim: self.obs_dim,
            ids: self.ids.drain(..episodes).collect(),
            obs: self.obs.drain(..rows * per_row).collect(),
            actions: self.actions.drain(..rows * self.agents).collect(),
            pred_reward: self.pred_reward.as_mut().map(|p| p.drain(..rows).collect()),
        };
        self.episodes -= episodes;
        front
    }
}
