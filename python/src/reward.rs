//! `mpeds.RewardModel`: a trained reward model (`reward train`, one network or an
//! ensemble) predicting per-step rewards for episodes given as numpy arrays, the bits
//! `mpeds score` writes.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray3, PyReadonlyArray4, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mpeds::data::tensor::StepTensors;

use crate::{error, guarded};

/// A reward model written by `mpeds reward train` (one network or an ensemble),
/// loaded with `RewardModel.load(dir)`; `predict(obs, actions)` gives per-step rewards
/// of whole episodes, the bits `mpeds score` writes.
#[pyclass(module = "mpeds", frozen)]
pub struct RewardModel {
    model: mpeds::reward::RewardModel,
}

#[pymethods]
impl RewardModel {
    /// Loads a reward model directory written by `mpeds reward train`.
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        py.detach(|| {
            guarded("RewardModel.load", || {
                mpeds::reward::RewardModel::load(&path)
            })
        })?
        .map(|model| RewardModel { model })
        .map_err(error)
    }

    /// Per-step predicted rewards for whole episodes: `obs` (episodes, horizon,
    /// agents, obs_dim) float32 and `actions` (episodes, horizon, agents) uint8, as
    /// `Dataset.sequences` gives them. Returns a dict: `reward` (episodes, horizon)
    /// float32 (an ensemble's mean; summed over agents for a per-agent model),
    /// `return` (episodes,), and for an ensemble `reward_std` and `return_std`, the
    /// members' spread. The same bits `mpeds score` writes for those episodes.
    fn predict<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray4<'py, f32>,
        actions: PyReadonlyArray3<'py, u8>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let layout = &self.model.card.layout;
        let (n, d, h) = (layout.agents, layout.obs_dim, layout.horizon);
        let os = obs.shape().to_vec();
        let acts = actions.shape().to_vec();
        let e = os[0];
        if os[1..] != [h, n, d] {
            return Err(PyValueError::new_err(format!(
                "obs must have shape (episodes, {h}, {n}, {d}), got {os:?}"
            )));
        }
        if acts != [e, h, n] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({e}, {h}, {n}), got {acts:?}"
            )));
        }
        let contiguous = |what: &str| {
            PyValueError::new_err(format!(
                "{what} must be C-contiguous (np.ascontiguousarray)"
            ))
        };
        let data = StepTensors {
            episodes: e,
            horizon: h,
            agents: n,
            obs_dim: d,
            ids: (0..e as u32).collect(),
            obs: obs.as_slice().map_err(|_| contiguous("obs"))?.to_vec(),
            actions: actions
                .as_slice()
                .map_err(|_| contiguous("actions"))?
                .to_vec(),
            pred_reward: None,
        };
        let model = &self.model;
        let scores = py
            .detach(|| guarded("RewardModel.predict", || model.scores(&data)))?
            .map_err(error)?;
        let out = PyDict::new(py);
        let grid = |v: Vec<f32>| -> PyResult<Bound<'py, PyArray2<f32>>> {
            PyArray1::from_vec(py, v).reshape([e, h])
        };
        out.set_item("reward", grid(scores.per_step)?)?;
        out.set_item("return", PyArray1::from_vec(py, scores.returns))?;
        if let Some(s) = scores.per_step_std {
            out.set_item("reward_std", grid(s)?)?;
        }
        if let Some(s) = scores.returns_std {
            out.set_item("return_std", PyArray1::from_vec(py, s))?;
        }
        Ok(out)
    }

    /// The env the model was trained for.
    #[getter]
    fn env(&self) -> String {
        self.model.card.env.clone()
    }
    /// Members of the ensemble (1 for a single model).
    #[getter]
    fn ensemble(&self) -> usize {
        self.model.ensemble()
    }

    fn __repr__(&self) -> String {
        format!(
            "RewardModel({:?}, env={:?}, ensemble={})",
            self.model.dir.display().to_string(),
            self.model.card.env,
            self.model.ensemble()
        )
    }
}
