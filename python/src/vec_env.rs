//! `mpeds.VecEnv`: the Rust `VecEnv` behind numpy buffers that are reused every step.

use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use mpeds::env::{BatchEnv, EnvKind, EnvSpec};
use mpeds::policy::rollout::pad_obs;

use crate::{env_kind, error, guarded, spec_dict};

/// A batch of `num_envs` environments stepped together on the Rust core, in
/// parallel over the cores for large batches, with the GIL released.
///
/// `env` is one of `mpeds.envs()`. Env b starts episode b of the random stream
/// `seed`, as `mpeds generate --seed` numbers them, so the same seed gives the CLI's
/// numbers. An env whose episode ends is reset within the same `step` (auto-reset).
/// `prey`: the prey checkpoint `tag-paper` runs against (default: $MPEDS_PREY, else
/// datasets/external/tag-paper-prey).
///
/// Observations are (num_envs, agents, max_obs_dim) float32, zero-padded where the
/// agents' widths differ (`obs_dims`). `reset` and `step` return this object's own
/// numpy buffers, written again in place by the next call: copy what you keep.
#[pyclass(module = "mpeds")]
pub struct VecEnv {
    kind: EnvKind,
    env: Box<dyn BatchEnv>,
    spec: EnvSpec,
    seed: u64,
    actions: Vec<u8>,
    obs: Py<PyArray3<f32>>,
    final_obs: Py<PyArray3<f32>>,
    rewards: Py<PyArray2<f32>>,
    dones: Py<PyArray1<bool>>,
    episodes: Py<PyArray1<u64>>,
    infos: Py<PyDict>,
}

impl VecEnv {
    fn build(kind: EnvKind, num_envs: usize, seed: u64, first: u64) -> PyResult<Box<dyn BatchEnv>> {
        mpeds::policy::prey::ensure(kind).map_err(error)?;
        guarded("VecEnv", || kind.vec_env_at(num_envs, seed, first))
    }

    /// Copies the env's current observations into `self.obs`, padded.
    fn publish_obs(&mut self, py: Python<'_>) -> PyResult<()> {
        let obs = self.obs.bind(py);
        let mut rw = obs.readwrite();
        pad_obs(
            &self.spec,
            self.env.obs(),
            rw.as_slice_mut().map_err(error)?,
        );
        Ok(())
    }

    /// Checks `actions` against (num_envs, agents) and the action range and puts them
    /// in `self.actions`.
    fn read_actions(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let (n, a) = (self.env.batch(), self.spec.num_agents());
        let array: Bound<'_, PyUntypedArray> = match actions.cast::<PyUntypedArray>() {
            Ok(arr) => arr.clone(),
            Err(_) => {
                let np = py.import("numpy")?;
                np.call_method1("asarray", (actions,))?
                    .cast_into::<PyUntypedArray>()
                    .map_err(|e| PyTypeError::new_err(e.to_string()))?
            }
        };
        let shape = array.shape().to_vec();
        if shape != [n, a] {
            let given = shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ");
            return Err(PyValueError::new_err(format!(
                "actions must have shape (num_envs, agents) = ({n}, {a}), got ({given}{})",
                if shape.len() == 1 { "," } else { "" }
            )));
        }
        let kind = array.dtype().kind();
        if kind != b'i' && kind != b'u' {
            return Err(PyTypeError::new_err(format!(
                "actions must be integers, got dtype {}",
                array.dtype()
            )));
        }
        let counts = &self.spec.actions;
        let out = &mut self.actions;
        macro_rules! copy_as {
            ($($t:ty),+) => {
                $(if let Ok(typed) = array.as_any().cast::<PyArray2<$t>>() {
                    let ro = typed.readonly();
                    for (k, (slot, &v)) in out.iter_mut().zip(ro.as_array().iter()).enumerate() {
                        let count = counts[k % a];
                        if (v as i128) < 0 || (v as i128) >= count as i128 {
                            return Err(PyValueError::new_err(format!(
                                "action {v} of env {}, agent {} is out of range 0..{count}",
                                k / a,
                                k % a
                            )));
                        }
                        *slot = v as u8;
                    }
                    return Ok(());
                })+
            };
        }
        copy_as!(i64, i32, u8, i8, i16, u16, u32, u64);
        Err(PyTypeError::new_err(format!(
            "actions must be integers, got dtype {}",
            array.dtype()
        )))
    }
}

#[pymethods]
impl VecEnv {
    /// `num_envs` envs of `env` (one of `mpeds.envs()`), env b starting episode b of the
    /// random stream `seed`, as `mpeds generate --seed` numbers them. `prey` is the prey
    /// checkpoint `tag-paper` runs against (default: $MPEDS_PREY, else
    /// datasets/external/tag-paper-prey).
    #[new]
    #[pyo3(signature = (env, num_envs, seed = 0, prey = None))]
    fn new(
        py: Python<'_>,
        env: &str,
        num_envs: usize,
        seed: u64,
        prey: Option<std::path::PathBuf>,
    ) -> PyResult<Self> {
        let kind = env_kind(env)?;
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        // As the CLI's --prey: this env's prey only, never a later one's.
        mpeds::policy::prey::set_dir(prey);
        let spec = kind.scenario().spec().clone();
        let built = py.detach(|| Self::build(kind, num_envs, seed, 0))?;
        let (n, d) = (spec.num_agents(), spec.max_obs_dim());
        let obs = PyArray3::<f32>::zeros(py, [num_envs, n, d], false);
        let final_obs = PyArray3::<f32>::zeros(py, [num_envs, n, d], false);
        let rewards = PyArray2::<f32>::zeros(py, [num_envs, n], false);
        let dones = PyArray1::<bool>::zeros(py, [num_envs], false);
        let episodes = PyArray1::<u64>::zeros(py, [num_envs], false);
        let infos = PyDict::new(py);
        infos.set_item("final_obs", &final_obs)?;
        infos.set_item("episode", &episodes)?;
        let mut me = VecEnv {
            kind,
            env: built,
            actions: vec![0; num_envs * n],
            spec,
            seed,
            obs: obs.unbind(),
            final_obs: final_obs.unbind(),
            rewards: rewards.unbind(),
            dones: dones.unbind(),
            episodes: episodes.unbind(),
            infos: infos.unbind(),
        };
        me.publish_obs(py)?;
        me.publish_episodes(py)?;
        Ok(me)
    }

    /// Starts every env on a new episode and returns the observations, (num_envs,
    /// agents, max_obs_dim) float32. With `seed`, env b starts episode b of that
    /// stream (as the constructor does: the same seed gives the same episodes again);
    /// without, the envs go on to episodes of the current stream none of them has
    /// started yet. `first_episode=k`: env b starts episode k + b instead.
    #[pyo3(signature = (seed = None, *, first_episode = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        first_episode: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let n = self.env.batch();
        if let Some(s) = seed {
            self.seed = s;
        }
        let first = match (seed, first_episode) {
            (_, Some(first)) => first,
            (Some(_), None) => 0,
            // Episodes are numbered k·n + b: start the next whole round.
            (None, None) => {
                (self.env.episodes().iter().max().copied().unwrap_or(0) / n as u64 + 1) * n as u64
            }
        };
        let (kind, seed) = (self.kind, self.seed);
        self.env = py.detach(|| Self::build(kind, n, seed, first))?;
        self.publish_obs(py)?;
        self.publish_episodes(py)?;
        Ok(self.obs.bind(py).clone())
    }

    /// Advances every env by one step with `actions`, an integer array (num_envs,
    /// agents). Returns `(obs, rewards, dones, infos)`: obs (num_envs, agents,
    /// max_obs_dim) float32, rewards (num_envs, agents) float32, dones (num_envs,)
    /// bool. An env whose episode ended is reset at once: `obs` is then its new
    /// episode's first observation and `infos["final_obs"]` holds the terminal one;
    /// `infos["episode"]` is the episode each env is in now.
    ///
    /// The four are this VecEnv's own buffers, written again by the next `step` or
    /// `reset`: copy what you keep (`obs.copy()`).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        self.read_actions(py, actions)?;
        let (env, acts) = (&mut self.env, &self.actions);
        py.detach(|| guarded("VecEnv.step", || env.step(acts)))?
            .map_err(error)?;
        self.publish_obs(py)?;
        {
            let rewards = self.rewards.bind(py);
            let mut rw = rewards.readwrite();
            rw.as_slice_mut()
                .map_err(error)?
                .copy_from_slice(self.env.rewards());
        }
        {
            let dones = self.dones.bind(py);
            let mut rw = dones.readwrite();
            rw.as_slice_mut()
                .map_err(error)?
                .copy_from_slice(self.env.dones());
        }
        if self.env.dones().iter().any(|&d| d) {
            let fin = self.final_obs.bind(py);
            let mut rw = fin.readwrite();
            pad_obs(
                &self.spec,
                self.env.terminal_obs(),
                rw.as_slice_mut().map_err(error)?,
            );
        }
        self.publish_episodes(py)?;
        pyo3::types::PyTuple::new(
            py,
            [
                self.obs.bind(py).as_any(),
                self.rewards.bind(py).as_any(),
                self.dones.bind(py).as_any(),
                self.infos.bind(py).as_any(),
            ],
        )
    }

    /// The episode each env is in now (the array `infos["episode"]` is).
    #[getter]
    fn episodes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        self.episodes.bind(py).clone()
    }
    /// The env's name.
    #[getter]
    fn env(&self) -> &'static str {
        self.kind.name()
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.env.batch()
    }
    /// The controlled agents, in JaxMARL order.
    #[getter]
    fn agents(&self) -> Vec<String> {
        self.spec.agents.clone()
    }
    /// Each agent's observation width (the arrays pad to the widest).
    #[getter]
    fn obs_dims(&self) -> Vec<usize> {
        self.spec.obs_dims.clone()
    }
    #[getter]
    fn max_obs_dim(&self) -> usize {
        self.spec.max_obs_dim()
    }
    /// Each agent's number of discrete actions (speaker-listener's differ).
    #[getter]
    fn actions(&self) -> Vec<usize> {
        self.spec.actions.clone()
    }
    /// The most discrete actions of any agent (the width of a padded action one-hot).
    #[getter]
    fn num_actions(&self) -> usize {
        self.spec.num_actions()
    }
    /// Steps per episode (every episode is this long).
    #[getter]
    fn horizon(&self) -> usize {
        self.spec.horizon
    }
    /// The spec as a dict (as `mpeds.env_spec(env)`).
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    fn __repr__(&self) -> String {
        format!(
            "VecEnv({:?}, num_envs={}, seed={})",
            self.kind.name(),
            self.env.batch(),
            self.seed
        )
    }
}

impl VecEnv {
    fn publish_episodes(&mut self, py: Python<'_>) -> PyResult<()> {
        let e = self.episodes.bind(py);
        let mut rw = e.readwrite();
        rw.as_slice_mut()
            .map_err(error)?
            .copy_from_slice(self.env.episodes());
        Ok(())
    }
}
