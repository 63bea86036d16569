//! `mpeds.Policy`: the Rust policies (random, heuristic, VDN and BC checkpoints) as a
//! batched actor that keeps its recurrent state and per-episode random streams inside,
//! and `evaluate` and `generate`, `mpeds eval` and `mpeds generate` in process, for
//! these and for Python policies.

use std::sync::Mutex;

use numpy::{PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use mpeds::env::{EnvKind, EnvSpec};
use mpeds::policy::rollout::policy_rng;
use mpeds::rng::Rng;

use crate::callable::{run, CallablePolicy, Failure};
use crate::{env_kind, error, foreign_spec, guarded};

/// A policy as `--policy` names it, loaded with `Policy.load(policy, env=None,
/// sample=False)`: `random` or `heuristic` (with `env=`), or a checkpoint directory of
/// `vdn train`, `vdn finetune` or `bc train`. A batched actor that keeps its recurrent
/// state and each env's random stream inside: `reset(num_envs, seed=0)`, then
/// `act(obs, episode=env.episodes)` once per step → int64 actions (num_envs, agents).
#[pyclass(module = "mpeds")]
pub struct Policy {
    /// What `load` was given (`random`, `heuristic` or a directory).
    given: String,
    spec: EnvSpec,
    /// In a Mutex only to make the class Sync, as PyO3 asks; used through `&mut self`.
    inner: Mutex<Box<dyn mpeds::policy::Policy>>,
    sample: bool,
    seed: u64,
    rngs: Vec<Rng>,
    /// The episode each env was in at the last `act`.
    episodes: Vec<u64>,
    starts: Vec<bool>,
    actions: Vec<u8>,
}

impl Policy {
    fn start(&mut self, num_envs: usize, seed: u64) {
        self.seed = seed;
        self.rngs = (0..num_envs as u64).map(|e| policy_rng(seed, e)).collect();
        self.episodes = (0..num_envs as u64).collect();
        self.starts = vec![true; num_envs];
        self.actions = vec![0; num_envs * self.spec.num_agents()];
    }
}

#[pymethods]
impl Policy {
    /// `policy` is `random`, `heuristic` (both need `env=`) or a checkpoint directory
    /// (`vdn train`, `vdn finetune`, `bc train`; its card names the env). Greedy unless
    /// `sample=True` (BC checkpoints: sample from the softmax). `spec` (JSON text of a
    /// foreign spec, as `mpeds.pettingzoo.spec_of` makes) stands for `env` when the
    /// env is not one of mpeds'.
    #[staticmethod]
    #[pyo3(signature = (policy, env = None, sample = false, spec = None))]
    fn load(
        py: Python<'_>,
        policy: &str,
        env: Option<&str>,
        sample: bool,
        spec: Option<&str>,
    ) -> PyResult<Self> {
        let spec = match (env, spec) {
            (Some(name), _) => env_kind(name)?.scenario().spec().clone(),
            (None, Some(json)) => foreign_spec(json)?,
            (None, None) => {
                let dir = std::path::Path::new(policy);
                if !dir.is_dir() {
                    return Err(PyValueError::new_err(format!(
                        "Policy.load({policy:?}): give env= for the built-in policies (random, heuristic), or a checkpoint directory"
                    )));
                }
                mpeds::policy::checkpoint_spec(dir).map_err(error)?
            }
        };
        if let Some(kind) = spec.kind {
            mpeds::policy::prey::ensure(kind).map_err(error)?;
        }
        let inner = py
            .detach(|| {
                guarded("Policy.load", || {
                    mpeds::policy::load_with(policy, &spec, sample)
                })
            })?
            .map_err(error)?;
        let mut me = Policy {
            given: policy.to_string(),
            spec,
            inner: Mutex::new(inner),
            sample,
            seed: 0,
            rngs: Vec::new(),
            episodes: Vec::new(),
            starts: Vec::new(),
            actions: Vec::new(),
        };
        me.start(0, 0);
        Ok(me)
    }

    /// Starts `num_envs` episodes afresh: env b's random stream is the one
    /// `mpeds generate`/`eval` give episode b of stream `seed`.
    #[pyo3(signature = (num_envs, seed = 0))]
    fn reset(&mut self, num_envs: usize, seed: u64) {
        self.start(num_envs, seed);
    }

    /// Actions for `obs` (num_envs, agents, max_obs_dim) float32, as a new int64
    /// array (num_envs, agents). Pass `episode`, the VecEnv's `infos["episode"]`
    /// (or `env.episodes`), so an env that moved on to a new episode starts it with a
    /// fresh recurrent state and that episode's random stream; without it every env
    /// stays in its episode.
    #[pyo3(signature = (obs, episode = None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        episode: Option<PyReadonlyArray1<'py, u64>>,
    ) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let (n, d) = (self.spec.num_agents(), self.spec.max_obs_dim());
        let obs = obs.cast::<PyArray3<f32>>().map_err(|_| {
            PyValueError::new_err(format!(
                "obs must be a float32 array (num_envs, {n}, {d}), as VecEnv returns"
            ))
        })?;
        let shape = obs.shape().to_vec();
        if shape.len() != 3 || shape[1] != n || shape[2] != d {
            return Err(PyValueError::new_err(format!(
                "obs must have shape (num_envs, {n}, {d}), got {shape:?}"
            )));
        }
        if shape[0] != self.rngs.len() {
            if self.rngs.is_empty() {
                self.start(shape[0], self.seed);
            } else {
                return Err(PyValueError::new_err(format!(
                    "obs has {} envs, the policy was reset for {}: call reset(num_envs, seed=)",
                    shape[0],
                    self.rngs.len()
                )));
            }
        }
        if let Some(ep) = episode {
            let ep = ep.as_slice().map_err(error)?;
            if ep.len() != self.rngs.len() {
                return Err(PyValueError::new_err(format!(
                    "episode must have {} entries, got {}",
                    self.rngs.len(),
                    ep.len()
                )));
            }
            for (b, &e) in ep.iter().enumerate() {
                if e != self.episodes[b] {
                    self.episodes[b] = e;
                    self.starts[b] = true;
                    self.rngs[b] = policy_rng(self.seed, e);
                }
            }
        }
        let ro = obs.readonly();
        let flat = ro.as_slice().map_err(|_| {
            PyValueError::new_err("obs must be C-contiguous (np.ascontiguousarray(obs))")
        })?;
        let inner = self.inner.get_mut().expect("not poisoned");
        let (starts, rngs, actions) = (&self.starts, &mut self.rngs, &mut self.actions);
        py.detach(|| guarded("Policy.act", || inner.act(flat, starts, rngs, actions)))?;
        self.starts.fill(false);
        let out = PyArray2::<i64>::zeros(py, [self.rngs.len(), n], false);
        {
            let mut rw = out.readwrite();
            for (o, &a) in rw
                .as_slice_mut()
                .map_err(error)?
                .iter_mut()
                .zip(&self.actions)
            {
                *o = a as i64;
            }
        }
        Ok(out)
    }

    /// The policy's name as datasets and `eval` record it.
    #[getter]
    fn name(&self) -> String {
        self.inner.lock().expect("not poisoned").name()
    }
    #[getter]
    fn env(&self) -> String {
        self.spec.name.clone()
    }
    /// The env's spec as a dict (as `mpeds.env_spec`).
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        crate::spec_dict(py, &self.spec)
    }
    #[getter]
    fn sample(&self) -> bool {
        self.sample
    }

    fn __repr__(&self) -> String {
        format!("Policy({:?}, env={:?})", self.name(), self.spec.name)
    }
}

/// The Rust policy `policy` stands for: an `mpeds.Policy` as loaded afresh (so the
/// caller's recurrent state is untouched), or a Python callable/object. Returns the
/// env, the policy, the name `--policy` would have, and the callable's error slot.
fn resolve(
    policy: &Bound<'_, PyAny>,
    env: Option<&str>,
    what: &str,
) -> PyResult<(EnvKind, Box<dyn mpeds::policy::Policy>, String, Failure)> {
    if let Ok(p) = policy.cast::<Policy>() {
        let p = p.borrow();
        let kind = p.spec.simulator().map_err(error)?;
        if let Some(name) = env {
            if env_kind(name)? != kind {
                return Err(PyValueError::new_err(format!(
                    "{what}: the policy is for {}, not {name}",
                    p.spec.name
                )));
            }
        }
        let inner = mpeds::policy::load_with(&p.given, &p.spec, p.sample).map_err(error)?;
        return Ok((kind, inner, p.given.clone(), Failure::default()));
    }
    let Some(name) = env else {
        return Err(PyValueError::new_err(format!(
            "{what}(env, policy): name the env a Python policy acts in"
        )));
    };
    let kind = env_kind(name)?;
    let label = policy
        .getattr("__name__")
        .or_else(|_| policy.get_type().getattr("__name__"))
        .and_then(|n| n.extract::<String>())
        .unwrap_or_else(|_| "python".into());
    let (adapter, failure) = CallablePolicy::new(policy, label.clone(), kind.scenario().spec());
    Ok((kind, Box::new(adapter), label, failure))
}

/// `mpeds eval` in process: the EvalResult of `policy` (an `mpeds.Policy`, or a
/// Python callable/object acting in `env`) over `episodes` test episodes of stream
/// `seed`, as JSON text.
#[pyfunction]
#[pyo3(signature = (env, policy, episodes, seed))]
pub fn evaluate(
    py: Python<'_>,
    env: Option<&str>,
    policy: &Bound<'_, PyAny>,
    episodes: u64,
    seed: u64,
) -> PyResult<String> {
    if episodes == 0 {
        return Err(PyValueError::new_err("episodes must be at least 1"));
    }
    let (kind, mut inner, _, failure) = resolve(policy, env, "mpeds.evaluate")?;
    mpeds::policy::prey::ensure(kind).map_err(error)?;
    let sample = policy.cast::<Policy>().is_ok_and(|p| p.borrow().sample);
    let r = py.detach(|| {
        run("mpeds.evaluate", &failure, || {
            mpeds::eval::eval_policy(kind, inner.as_mut(), episodes, seed, sample)
        })
    })?;
    Ok(serde_json::to_string(&r).expect("an EvalResult serialises"))
}

/// `mpeds generate` in process: `episodes` episodes of `policy` into the new dataset
/// `out`; the summary `generate --json` prints, as JSON text.
#[pyfunction]
#[pyo3(signature = (env, policy, episodes, out, seed, epsilon, source, force))]
#[allow(clippy::too_many_arguments)]
pub fn generate(
    py: Python<'_>,
    env: Option<&str>,
    policy: &Bound<'_, PyAny>,
    episodes: u64,
    out: std::path::PathBuf,
    seed: u64,
    epsilon: f64,
    source: Option<String>,
    force: bool,
) -> PyResult<String> {
    if !(0.0..=1.0).contains(&epsilon) {
        return Err(PyValueError::new_err(format!(
            "epsilon must be in [0, 1], got {epsilon}"
        )));
    }
    let (kind, inner, name, failure) = resolve(policy, env, "mpeds.generate")?;
    mpeds::policy::prey::ensure(kind).map_err(error)?;
    let spec = kind.scenario().spec().clone();
    let mut noisy = mpeds::policy::EpsilonNoise::new(inner, &spec, epsilon, None);
    let source = source.unwrap_or_else(|| name.clone());
    let args = vec![
        "mpeds.generate".to_string(),
        format!("env={}", kind.name()),
        format!("policy={name}"),
        format!("episodes={episodes}"),
        format!("out={}", out.display()),
        format!("seed={seed}"),
        format!("epsilon={epsilon}"),
        format!("source={source}"),
    ];
    let cfg = mpeds::data::generate::GenerateConfig {
        env: kind,
        episodes,
        seed,
        source,
        deviator: None,
        args,
        force,
        shard: None,
    };
    let summary = py
        .detach(|| {
            run("mpeds.generate", &failure, || {
                mpeds::data::generate::generate(&out, &cfg, &mut noisy, &mut |_| {
                    crate::callable::check_signals(&failure)
                })
            })
        })?
        .map_err(error)?;
    Ok(serde_json::to_string(&summary).expect("a summary serialises"))
}
