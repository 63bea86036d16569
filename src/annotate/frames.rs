//! The episodes the page is shown, read once at start for the episodes in the query
//! set: every observation (the steps in t order, then the final observation),
//! unpadded to the layout [`Scenario::observe`] writes, and for a foreign spec the
//! actions too; and their JSON.

use std::collections::{HashMap, HashSet};

use arrow::array::{AsArray, FixedSizeListArray};
use arrow::datatypes::{Float32Type, UInt32Type, UInt8Type};
use serde_json::{json, Value};

use super::Result;
use crate::data::schema as col;
use crate::data::{Dataset, EPISODES_FILE, STEPS_FILE};
use crate::env::scene::{unpad, Scene};
use crate::env::{EnvKind, EnvSpec, Scenario};

pub struct Frames {
    obs: HashMap<u32, Vec<Vec<f32>>>,
    /// Each wanted episode's `[T, agents]` actions (foreign specs only).
    actions: HashMap<u32, Vec<Vec<u8>>>,
}

impl Frames {
    /// The `wanted` episodes of `ds`; their actions too for a foreign spec (the page
    /// has no scene to draw them from).
    pub fn load(ds: &Dataset, spec: &EnvSpec, wanted: &HashSet<u32>) -> Result<Frames> {
        let obs = load_obs(ds, spec, wanted)?;
        let actions = if spec.kind.is_none() {
            load_actions(ds, wanted)?
        } else {
            HashMap::new()
        };
        Ok(Frames { obs, actions })
    }

    /// The entities' looks, from the episode's first frame (built-in specs only).
    pub fn entities_json(&self, scenario: Option<&dyn Scenario>, episode: u32) -> Vec<Value> {
        let first = self.obs.get(&episode).and_then(|f| f.first());
        first
            .zip(scenario)
            .map(|(obs, sc)| sc.scene(obs).entities)
            .unwrap_or_default()
            .iter()
            .map(|e| {
                let [r, g, b] = e.colour;
                json!({
                    "kind": e.kind.name(),
                    "radius": e.radius,
                    "colour": format!("#{r:02x}{g:02x}{b:02x}"),
                })
            })
            .collect()
    }

    /// One episode's frames: `pos` is per frame `[x0, y0, x1, y1, ...]` in entity
    /// order; reference adds each frame's words and the episode's goals. A foreign
    /// spec's episode is `actions` `[T, agents]` and `obs` (each frame's
    /// observations, the agents' concatenated without padding), which the page draws
    /// as strips and sparklines.
    pub fn episode_json(
        &self,
        spec: &EnvSpec,
        scenario: Option<&dyn Scenario>,
        episode: u32,
    ) -> Value {
        let Some(scenario) = scenario else {
            return json!({
                "actions": self.actions.get(&episode).cloned().unwrap_or_default(),
                "obs": self.obs.get(&episode).cloned().unwrap_or_default(),
            });
        };
        let scenes: Vec<Scene> = self
            .obs
            .get(&episode)
            .map(|f| f.iter().map(|obs| scenario.scene(obs)).collect())
            .unwrap_or_default();
        let pos: Vec<Vec<f32>> = scenes
            .iter()
            .map(|s| s.entities.iter().flat_map(|e| e.pos).collect())
            .collect();
        let mut out = json!({ "pos": pos });
        if spec.kind == Some(EnvKind::Reference) {
            let words: Vec<&Vec<Option<u8>>> = scenes.iter().map(|s| &s.words).collect();
            out["words"] = json!(words);
            out["goals"] = json!(scenes.first().map(|s| s.goals.clone()).unwrap_or_default());
        }
        out
    }
}

/// Every observation of the episodes in `wanted`: the steps in t order, then the
/// final observation, each unpadded to the layout [`Scenario::observe`] writes.
fn load_obs(
    ds: &Dataset,
    spec: &EnvSpec,
    wanted: &HashSet<u32>,
) -> Result<HashMap<u32, Vec<Vec<f32>>>> {
    let dims = ds.dims();
    let obs_dims = &spec.obs_dims;
    let row_len = dims.agents * dims.obs_dim;
    let mut frames: HashMap<u32, Vec<Vec<f32>>> = HashMap::new();
    let mut take = |ids: &[u32], obs: &FixedSizeListArray| {
        let values = obs.values().as_primitive::<Float32Type>().values();
        for (r, id) in ids.iter().enumerate() {
            if wanted.contains(id) {
                let row = &values[r * row_len..(r + 1) * row_len];
                frames
                    .entry(*id)
                    .or_default()
                    .push(unpad(row, obs_dims, dims.obs_dim));
            }
        }
    };
    // steps.parquet is sorted by (episode, t), so rows arrive in t order.
    for batch in ds.batches(STEPS_FILE, Some(&[col::EPISODE, col::OBS]))? {
        let batch = batch?;
        let ids = batch.column(0).as_primitive::<UInt32Type>().values();
        take(ids, batch.column(1).as_fixed_size_list());
    }
    for batch in ds.batches(EPISODES_FILE, Some(&[col::EPISODE, col::FINAL_OBS]))? {
        let batch = batch?;
        let ids = batch.column(0).as_primitive::<UInt32Type>().values();
        take(ids, batch.column(1).as_fixed_size_list());
    }
    Ok(frames)
}

/// The wanted episodes' actions, `[T, agents]` each, in t order.
fn load_actions(ds: &Dataset, wanted: &HashSet<u32>) -> Result<HashMap<u32, Vec<Vec<u8>>>> {
    let n = ds.dims().agents;
    let mut actions: HashMap<u32, Vec<Vec<u8>>> = HashMap::new();
    for batch in ds.batches(STEPS_FILE, Some(&[col::EPISODE, col::ACTION]))? {
        let batch = batch?;
        let ids = batch.column(0).as_primitive::<UInt32Type>().values();
        let values = batch.column(1).as_fixed_size_list().values().clone();
        let values = values.as_primitive::<UInt8Type>().values();
        for (r, id) in ids.iter().enumerate() {
            if wanted.contains(id) {
                actions
                    .entry(*id)
                    .or_default()
                    .push(values[r * n..(r + 1) * n].to_vec());
            }
        }
    }
    Ok(actions)
}
