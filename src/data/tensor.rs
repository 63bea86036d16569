//! Loading a dataset's steps into contiguous buffers for the trainers.
//!
//! Reads only `episode`, `obs` and `action` (and `pred_reward` on request):
//! ground-truth columns are never even decoded on this path, so no trainer can
//! see them.

use arrow::array::{Array, AsArray, FixedSizeListArray};
use arrow::datatypes::{Float32Type, UInt32Type, UInt8Type};

use super::schema as col;
use super::{DataError, Dataset, Result, STEPS_FILE};
use crate::env::EPISODE_LEN;

/// `[episodes, 26, agents, obs_dim]` observations and `[episodes, 26, agents]` actions.
#[derive(Debug, Clone)]
pub struct StepTensors {
    pub episodes: usize,
    pub agents: usize,
    pub obs_dim: usize,
    /// Episode ids in table order.
    pub ids: Vec<u32>,
    pub obs: Vec<f32>,
    pub actions: Vec<u8>,
    /// `[episodes, 26]`, when asked for and the dataset is scored.
    pub pred_reward: Option<Vec<f32>>,
}

pub fn load_steps(ds: &Dataset, with_pred_reward: bool) -> Result<StepTensors> {
    let dims = ds.dims();
    let (n, d) = (dims.agents, dims.obs_dim);
    let episodes = ds.manifest.counts.episodes as usize;
    let rows = episodes * EPISODE_LEN;
    let mut obs = Vec::with_capacity(rows * n * d);
    let mut actions = Vec::with_capacity(rows * n);
    let mut ids = Vec::with_capacity(episodes);
    let mut pred = with_pred_reward.then(|| Vec::with_capacity(rows));
    let mut columns = vec![col::EPISODE, col::T, col::OBS, col::ACTION];
    if with_pred_reward {
        columns.push(col::PRED_REWARD);
    }
    let path = ds.path(STEPS_FILE);
    for batch in ds.batches(STEPS_FILE, Some(&columns))? {
        let batch = batch?;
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
                ids.push(e.value(i));
            }
        }
        let o: &FixedSizeListArray = batch.column_by_name(col::OBS).unwrap().as_fixed_size_list();
        obs.extend_from_slice(o.values().as_primitive::<Float32Type>().values());
        let a: &FixedSizeListArray = batch
            .column_by_name(col::ACTION)
            .unwrap()
            .as_fixed_size_list();
        actions.extend_from_slice(a.values().as_primitive::<UInt8Type>().values());
        if let Some(p) = pred.as_mut() {
            let r = batch
                .column_by_name(col::PRED_REWARD)
                .unwrap()
                .as_primitive::<Float32Type>();
            if r.null_count() > 0 {
                return Err(DataError::new(
                    &path,
                    "pred_reward is missing: run `mpeds score` first",
                ));
            }
            p.extend_from_slice(r.values());
        }
    }
    if obs.len() != rows * n * d || ids.len() != episodes {
        return Err(DataError::new(
            &path,
            format!("expected {rows} step rows of {episodes} episodes; run `mpeds verify`"),
        ));
    }
    Ok(StepTensors {
        episodes,
        agents: n,
        obs_dim: d,
        ids,
        obs,
        actions,
        pred_reward: pred,
    })
}
