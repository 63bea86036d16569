//! `mpeds._mpeds`: the Rust core seen from Python. The Python package (python/mpeds/)
//! re-exports what is here and adds what is plain Python.
//!
//! Every call that does real work releases the GIL (`Python::detach`), so Python threads
//! step envs or run verbs side by side; every Rust error becomes `mpeds.Error` (a
//! `ValueError`) with the CLI's one line, and a panic becomes `mpeds.Error` too rather
//! than crossing into Python as a `PanicException`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use mpeds::env::{EnvKind, EnvSpec, SpecFile};

mod callable;
mod dataset;
mod policy;
mod record;
mod reward;
mod vec_env;

pyo3::create_exception!(
    _mpeds,
    Error,
    PyValueError,
    "An mpeds error: the one line the CLI prints (a file and what is wrong with it)."
);

pub(crate) fn error(msg: impl std::fmt::Display) -> PyErr {
    Error::new_err(msg.to_string())
}

/// `f()` with a panic turned into `mpeds.Error`.
pub(crate) fn guarded<T>(what: &str, f: impl FnOnce() -> T) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| panic_error(what, p))
}

/// A panic's payload as `mpeds.Error`: a bug in mpeds, said so.
pub(crate) fn panic_error(what: &str, p: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = p
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into());
    error(format!("{what}: internal error (a bug in mpeds): {msg}"))
}

pub(crate) fn env_kind(name: &str) -> PyResult<EnvKind> {
    name.parse::<EnvKind>().map_err(error)
}

/// The spec of an env as a dict: name, jaxmarl_id, agents, obs_dims, max_obs_dim,
/// actions (per agent), num_actions (the most), horizon.
pub(crate) fn spec_dict<'py>(py: Python<'py>, spec: &EnvSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &spec.name)?;
    d.set_item("jaxmarl_id", &spec.jaxmarl_id)?;
    d.set_item("agents", PyList::new(py, &spec.agents)?)?;
    d.set_item("obs_dims", PyList::new(py, &spec.obs_dims)?)?;
    d.set_item("max_obs_dim", spec.max_obs_dim())?;
    d.set_item("actions", PyList::new(py, &spec.actions)?)?;
    d.set_item("num_actions", spec.num_actions())?;
    d.set_item("horizon", spec.horizon)?;
    Ok(d)
}

/// A foreign spec from its JSON text (the `SpecFile` fields), checked.
pub(crate) fn foreign_spec(json: &str) -> PyResult<EnvSpec> {
    let file: SpecFile =
        serde_json::from_str(json).map_err(|e| error(format!("not an env spec: {e}")))?;
    file.spec().map_err(error)
}

/// The names `VecEnv` accepts, in the registry's order.
#[pyfunction]
fn envs() -> Vec<&'static str> {
    EnvKind::ALL.iter().map(|k| k.name()).collect()
}

/// The spec of env `name` (a dict: name, jaxmarl_id, agents, obs_dims, max_obs_dim,
/// num_actions, horizon), without building it.
#[pyfunction]
fn env_spec<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let kind = env_kind(name)?;
    spec_dict(py, kind.scenario().spec())
}

/// What a person sees of one step of env `name`: `obs` is one env's observations as
/// `VecEnv` returns them (agents, max_obs_dim), padding included. A list of entities
/// (kind, [x, y], radius, (r, g, b)) as the labelling page draws them.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn scene(
    name: &str,
    obs: Vec<Vec<f32>>,
) -> PyResult<Vec<(&'static str, [f32; 2], f32, (u8, u8, u8))>> {
    let kind = env_kind(name)?;
    let sc = kind.scenario();
    let spec = sc.spec();
    let d = spec.max_obs_dim();
    if obs.len() != spec.num_agents() || obs.iter().any(|row| row.len() != d) {
        return Err(PyValueError::new_err(format!(
            "obs must have shape ({}, {d}) for {name}",
            spec.num_agents()
        )));
    }
    let row: Vec<f32> = obs.concat();
    let flat = mpeds::env::scene::unpad(&row, &spec.obs_dims, d);
    Ok(sc
        .scene(&flat)
        .entities
        .iter()
        .map(|e| {
            let [r, g, b] = e.colour;
            (e.kind.name(), e.pos, e.radius, (r, g, b))
        })
        .collect())
}

/// Runs one mpeds command line in this process, as the `mpeds` binary does, and
/// returns its exit code (0, 1 when the verb failed, 2 for a usage error); errors are
/// one line on stderr, as from the binary. The lineage records `args`, not
/// `sys.argv`. `--help` prints and returns 0. Ctrl-C stops the verb at its next
/// progress point (nothing is written) and raises KeyboardInterrupt.
#[pyfunction]
fn cli(py: Python<'_>, args: Vec<String>) -> PyResult<i32> {
    // The verb runs on its own thread so this one can watch for Ctrl-C: Python sees
    // signals only on the main thread, between bytecodes.
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let worker = std::thread::Builder::new()
        .name("mpeds-cli".into())
        .spawn(move || {
            let code = catch_unwind(AssertUnwindSafe(|| mpeds::cli::main(args)));
            let _ = done_tx.send(());
            code
        })
        .map_err(|e| error(format!("mpeds.cli: cannot start the verb's thread: {e}")))?;
    let tick = std::time::Duration::from_millis(50);
    // A Receiver is not Sync; the lock only lets it cross into the detached closure.
    let done_rx = std::sync::Mutex::new(done_rx);
    while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) =
        py.detach(|| done_rx.lock().expect("not poisoned").recv_timeout(tick))
    {
        if let Err(interrupt) = py.check_signals() {
            mpeds::cli::interrupt();
            let _ = py.detach(|| worker.join());
            return Err(interrupt);
        }
    }
    let joined = py.detach(|| worker.join());
    match joined {
        Ok(Ok(code)) => Ok(code),
        Ok(Err(p)) | Err(p) => Err(panic_error("mpeds.cli", p)),
    }
}

#[pymodule]
fn _mpeds(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_class::<dataset::DatasetCore>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<reward::RewardModel>()?;
    m.add_function(wrap_pyfunction!(policy::generate, m)?)?;
    callable::quiet_policy_failures();
    m.add_function(wrap_pyfunction!(policy::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(record::write_recorded, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    m.add_function(wrap_pyfunction!(envs, m)?)?;
    m.add_function(wrap_pyfunction!(env_spec, m)?)?;
    m.add_function(wrap_pyfunction!(scene, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("EVAL_SEED", mpeds::eval::TEST_SEED)?;
    Ok(())
}
