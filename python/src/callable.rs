//! A Python policy — a callable `f(obs) -> actions`, or an object with `act(obs)` and
//! optionally `reset(num_envs)` — as a Rust `Policy`, so `evaluate` and `generate` run
//! it through the very rollout `mpeds eval` and `mpeds generate` use.

use std::sync::{Arc, Mutex};

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use mpeds::env::EnvSpec;
use mpeds::rng::Rng;

/// Raised out of `act` (which cannot return an error) when the Python policy failed;
/// `guarded` turns it back into the Python error kept in `failure`.
pub struct PolicyFailed;

/// Where the Python policy's error waits while the rollout unwinds.
pub type Failure = Arc<Mutex<Option<PyErr>>>;

pub struct CallablePolicy {
    /// What is called each step: the object's `act`, or the object itself.
    act: Py<PyAny>,
    /// The object's `reset(num_envs)`, called when a block of episodes starts (only
    /// for objects with `act`: a plain callable's attributes are not a protocol).
    reset: Option<Py<PyAny>>,
    name: String,
    agents: usize,
    obs_dim: usize,
    /// Each agent's action count.
    actions: Vec<usize>,
    failure: Failure,
}

impl CallablePolicy {
    pub fn new(obj: &Bound<'_, PyAny>, name: String, spec: &EnvSpec) -> (Self, Failure) {
        let failure = Failure::default();
        let (act, reset) = match obj.getattr("act") {
            Ok(act) => (act.unbind(), obj.getattr("reset").ok().map(Bound::unbind)),
            Err(_) => (obj.clone().unbind(), None),
        };
        let policy = CallablePolicy {
            act,
            reset,
            name,
            agents: spec.num_agents(),
            obs_dim: spec.max_obs_dim(),
            actions: spec.actions.clone(),
            failure: failure.clone(),
        };
        (policy, failure)
    }

    fn call(&self, py: Python<'_>, obs: &[f32], starts: &[bool], out: &mut [u8]) -> PyResult<()> {
        let b = starts.len();
        if let Some(reset) = self.reset.as_ref().filter(|_| starts.iter().all(|&s| s)) {
            reset.call1(py, (b,))?;
        }
        let arr = PyArray1::from_slice(py, obs).reshape([b, self.agents, self.obs_dim])?;
        let result = self.act.bind(py).call1((arr,))?;
        let np = py.import("numpy")?;
        let actions = np.call_method1("asarray", (result,))?;
        let actions = actions.call_method1("astype", ("int64",))?;
        let actions = actions.cast_into::<numpy::PyArray2<i64>>().map_err(|_| {
            pyo3::exceptions::PyValueError::new_err(format!(
                "the policy must return integer actions of shape ({b}, {})",
                self.agents
            ))
        })?;
        let shape = actions.shape().to_vec();
        if shape != [b, self.agents] {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "the policy returned actions of shape {shape:?}, expected ({b}, {})",
                self.agents
            )));
        }
        let ro = actions.readonly();
        for (k, (slot, &a)) in out.iter_mut().zip(ro.as_array().iter()).enumerate() {
            let count = self.actions[k % self.agents];
            if a < 0 || a as usize >= count {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "the policy returned action {a} for env {}, agent {}: out of range 0..{count}",
                    k / self.agents,
                    k % self.agents,
                )));
            }
            *slot = a as u8;
        }
        Ok(())
    }
}

impl mpeds::policy::Policy for CallablePolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn act(&mut self, obs: &[f32], starts: &[bool], _rngs: &mut [Rng], out: &mut [u8]) {
        if let Err(e) = Python::attach(|py| self.call(py, obs, starts, out)) {
            *self.failure.lock().expect("not poisoned") = Some(e);
            std::panic::panic_any(PolicyFailed);
        }
    }
}

/// `f()`, with the Python policy's error raised as itself and any other panic as
/// `mpeds.Error`.
pub fn run<T>(what: &str, failure: &Failure, f: impl FnOnce() -> T) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        if p.is::<PolicyFailed>() {
            if let Some(e) = failure.lock().expect("not poisoned").take() {
                return e;
            }
        }
        crate::panic_error(what, p)
    })
}

/// Keeps the default panic message off stderr for [`PolicyFailed`] and
/// `mpeds::cli::Interrupted`: not bugs, but a Python exception and a Ctrl-C on their
/// way back.
pub fn quiet_policy_failures() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let p = info.payload();
        if !p.is::<PolicyFailed>() && !p.is::<mpeds::cli::Interrupted>() {
            previous(info)
        }
    }));
}

/// A progress point of a rollout running a Rust policy: a pending Ctrl-C (or any
/// signal handler's exception) unwinds it, to be raised by [`run`].
pub fn check_signals(failure: &Failure) {
    if let Err(e) = Python::attach(|py| py.check_signals()) {
        *failure.lock().expect("not poisoned") = Some(e);
        std::panic::panic_any(PolicyFailed);
    }
}
