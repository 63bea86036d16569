//! Replays JaxMARL recordings (`mpeds-jaxmarl-fixture/v1`) through the port and
//! measures the worst deviation per field: the conformance check behind both the
//! tests and `mpeds env check`.
//!
//! Two replays per episode (tests/fixtures/jaxmarl/README.md): teacher-forced, every
//! step starting from the recorded state (tolerance 1e-5), and free-running from the
//! initial state alone (1e-4 for random actions, 5e-4 for the contact-heavy "chase"
//! files). Discrete fields (done, step, dones, goal) must match exactly.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{EnvKind, Scenario, State};

pub const FORMAT: &str = "mpeds-jaxmarl-fixture/v1";
pub const TOL_TEACHER: f64 = 1e-5;
pub const TOL_FREE_RANDOM: f64 = 1e-4;
pub const TOL_FREE_CHASE: f64 = 5e-4;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{0}: cannot read: {1}")]
    Io(PathBuf, std::io::Error),
    #[error("{0}: not valid JSON (truncated or corrupt?): {1}")]
    Json(PathBuf, serde_json::Error),
    #[error("{0}: unknown recording format {1:?}, expected \"{FORMAT}\"")]
    Format(PathBuf, String),
    #[error("{0}: unknown scenario {1:?}, expected simple_spread, simple_reference, simple_tag, simple, simple_push, simple_adversary, simple_crypto, simple_speaker_listener or simple_world_comm")]
    Scenario(PathBuf, String),
    #[error("{0}: malformed recording: {1}")]
    Malformed(PathBuf, String),
}

#[derive(Deserialize)]
struct Recording {
    scenario: String,
    #[serde(default)]
    policy: String,
    #[serde(default)]
    seed: Option<u64>,
    agents: Vec<String>,
    obs_dim: Vec<usize>,
    action_n: Vec<usize>,
    constants: Constants,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Constants {
    rad: Vec<f32>,
    mass: Vec<f32>,
    accel: Vec<f32>,
    max_speed: Vec<f32>,
    moveable: Vec<bool>,
    collide: Vec<bool>,
    silent: Vec<u8>,
    damping: f32,
    contact_force: f32,
    contact_margin: f32,
    dt: f32,
    max_steps: u32,
    dim_c: usize,
}

#[derive(Deserialize)]
struct RecState {
    p_pos: Vec<[f32; 2]>,
    p_vel: Vec<[f32; 2]>,
    c: Vec<Vec<f32>>,
    /// reference: each agent's goal; push, adversary: the one goal landmark.
    goal: Option<Vec<u8>>,
    done: bool,
    step: u32,
}

#[derive(Deserialize)]
struct Episode {
    index: u64,
    initial_state: RecState,
    initial_obs: Vec<Vec<f32>>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    actions: Vec<u32>,
    obs: Vec<Vec<f32>>,
    rewards: Vec<f32>,
    dones: Vec<bool>,
    done_all: bool,
    next_state: RecState,
}

/// The worst absolute deviation seen in one field under one replay mode.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Deviation {
    pub mode: &'static str,
    pub field: &'static str,
    pub worst: f64,
    pub tolerance: f64,
    /// (episode index, step t, flat element index) of the worst value.
    pub at: Option<(u64, usize, usize)>,
}

impl Deviation {
    pub fn ok(&self) -> bool {
        self.worst <= self.tolerance
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    pub file: PathBuf,
    pub env: String,
    pub policy: String,
    pub seed: Option<u64>,
    pub episodes: usize,
    pub steps: usize,
    pub deviations: Vec<Deviation>,
    /// Human-readable descriptions of exact-field mismatches (done, step, goal, ...).
    pub mismatches: Vec<String>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.mismatches.is_empty() && self.deviations.iter().all(Deviation::ok)
    }
}

/// A recorded goal as the state holds it: up to two landmark indices, unused slots 0.
fn goal_of(s: &RecState) -> Result<Option<[u8; 2]>, String> {
    match s.goal.as_deref() {
        None => Ok(None),
        Some([g]) => Ok(Some([*g, 0])),
        Some([a, b]) => Ok(Some([*a, *b])),
        Some(other) => Err(format!(
            "goal {other:?}: expected one or two landmark indices"
        )),
    }
}

const FIELDS: [&str; 5] = ["p_pos", "p_vel", "c", "obs", "rewards"];

struct Tracker {
    devs: Vec<Deviation>,
    mismatches: Vec<String>,
}

impl Tracker {
    fn see(
        &mut self,
        mode: &'static str,
        field: &'static str,
        tol: f64,
        ep: u64,
        t: usize,
        ours: &[f32],
        theirs: &[f32],
    ) {
        let d = match self
            .devs
            .iter_mut()
            .find(|d| d.mode == mode && d.field == field)
        {
            Some(d) => d,
            None => {
                self.devs.push(Deviation {
                    mode,
                    field,
                    worst: 0.0,
                    tolerance: tol,
                    at: None,
                });
                self.devs.last_mut().unwrap()
            }
        };
        if ours.len() != theirs.len() {
            self.mismatches.push(format!(
                "{mode} episode {ep} t {t}: {field} has {} values, expected {}",
                ours.len(),
                theirs.len()
            ));
            return;
        }
        for (k, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
            let e = (a as f64 - b as f64).abs();
            // NaN counts as the worst possible deviation.
            let e = if e.is_nan() { f64::INFINITY } else { e };
            if e > d.worst || d.at.is_none() {
                if e >= d.worst {
                    d.worst = e;
                    d.at = Some((ep, t, k));
                }
            }
        }
    }

    fn exact<T: PartialEq + std::fmt::Debug>(&mut self, what: &str, ours: T, theirs: T) {
        if ours != theirs && self.mismatches.len() < 20 {
            self.mismatches
                .push(format!("{what}: port {ours:?}, JaxMARL {theirs:?}"));
        }
    }
}

/// Load one recording and replay all its episodes.
pub fn check_file(path: &Path) -> Result<Report, ReplayError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReplayError::Io(path.into(), e))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| ReplayError::Json(path.into(), e))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => return Err(ReplayError::Format(path.into(), other.into())),
        None => return Err(ReplayError::Format(path.into(), "<missing>".into())),
    }
    let rec: Recording = serde_json::from_value(value)
        .map_err(|e| ReplayError::Malformed(path.into(), e.to_string()))?;
    let kind = EnvKind::from_jaxmarl_scenario(&rec.scenario, rec.agents.len())
        .ok_or_else(|| ReplayError::Scenario(path.into(), rec.scenario.clone()))?;
    let scenario = kind.scenario();
    check_recording(path, &rec, scenario.as_ref())
        .map_err(|m| ReplayError::Malformed(path.into(), m))
}

fn check_recording(path: &Path, rec: &Recording, sc: &dyn Scenario) -> Result<Report, String> {
    let spec = sc.spec();
    let w = sc.world();
    let na = spec.num_agents();
    if rec.agents.len() != na || rec.obs_dim != spec.obs_dims || rec.action_n != spec.actions {
        return Err(format!(
            "agents {:?} / obs_dim {:?} / action_n {:?} do not describe {} (agents {:?}, obs_dim {:?}, actions {:?})",
            rec.agents, rec.obs_dim, rec.action_n, spec.name, spec.agents, spec.obs_dims, spec.actions
        ));
    }
    let mut tr = Tracker {
        devs: Vec::new(),
        mismatches: Vec::new(),
    };
    check_constants(&mut tr, &rec.constants, sc);
    let free_tol = if rec.policy == "chase" {
        TOL_FREE_CHASE
    } else {
        TOL_FREE_RANDOM
    };
    let to_state = |s: &RecState, what: &str| {
        w.state_from_arrays(&s.p_pos, &s.p_vel, &s.c, goal_of(s)?, s.step, s.done)
            .map_err(|e| format!("{what}: {e}"))
    };
    let mut obs = vec![0.0f32; spec.obs_len()];
    let mut rewards = vec![0.0f32; na];
    let mut steps = 0;
    for ep in &rec.episodes {
        let e = ep.index;
        let start = to_state(&ep.initial_state, &format!("episode {e} initial_state"))?;
        sc.observe(&start, &mut obs);
        tr.see(
            "reset",
            "obs",
            TOL_TEACHER,
            e,
            0,
            &obs,
            &flat(&ep.initial_obs),
        );
        let mut prev = start;
        let mut free = start;
        for (t, st) in ep.steps.iter().enumerate() {
            if st.actions.len() != na
                || st
                    .actions
                    .iter()
                    .zip(&spec.actions)
                    .any(|(&a, &n)| a as usize >= n)
            {
                return Err(format!(
                    "episode {e} t {t}: actions {:?} are not {na} values below {:?}",
                    st.actions, spec.actions
                ));
            }
            let actions: Vec<u8> = st.actions.iter().map(|&a| a as u8).collect();
            let next = to_state(&st.next_state, &format!("episode {e} t {t} next_state"))?;
            for (mode, tol, s) in [
                ("teacher", TOL_TEACHER, &mut prev),
                ("free", free_tol, &mut free),
            ] {
                sc.step(s, &actions, &mut rewards);
                sc.observe(s, &mut obs);
                compare_state(&mut tr, mode, tol, e, t, w, s, &st.next_state);
                tr.see(mode, "obs", tol, e, t, &obs, &flat(&st.obs));
                tr.see(mode, "rewards", tol, e, t, &rewards, &st.rewards);
                tr.exact(
                    &format!("{mode} episode {e} t {t} done"),
                    s.done,
                    st.next_state.done,
                );
                tr.exact(
                    &format!("{mode} episode {e} t {t} step"),
                    s.step,
                    st.next_state.step,
                );
                tr.exact(
                    &format!("{mode} episode {e} t {t} dones"),
                    vec![s.done; na],
                    st.dones.clone(),
                );
                tr.exact(
                    &format!("{mode} episode {e} t {t} done_all"),
                    s.done,
                    st.done_all,
                );
                if let Some(goal) = goal_of(&st.next_state)? {
                    tr.exact(&format!("{mode} episode {e} t {t} goal"), s.goal, goal);
                }
            }
            prev = next;
            steps += 1;
        }
        tr.exact(
            &format!("episode {e} length"),
            ep.steps.len(),
            super::EPISODE_LEN,
        );
    }
    // Keep a stable order: reset, then each mode's fields in FIELDS order.
    let mut devs = Vec::new();
    for mode in ["reset", "teacher", "free"] {
        for f in FIELDS {
            if let Some(d) = tr.devs.iter().find(|d| d.mode == mode && d.field == f) {
                devs.push(d.clone());
            }
        }
    }
    Ok(Report {
        file: path.into(),
        env: spec.name.clone(),
        policy: rec.policy.clone(),
        seed: rec.seed,
        episodes: rec.episodes.len(),
        steps,
        deviations: devs,
        mismatches: tr.mismatches,
    })
}

fn compare_state(
    tr: &mut Tracker,
    mode: &'static str,
    tol: f64,
    e: u64,
    t: usize,
    w: &super::World,
    s: &State,
    rec: &RecState,
) {
    let n = w.num_entities;
    let pos: Vec<f32> = s.pos[..n].iter().flatten().copied().collect();
    let vel: Vec<f32> = s.vel[..n].iter().flatten().copied().collect();
    tr.see(mode, "p_pos", tol, e, t, &pos, &flat2(&rec.p_pos));
    tr.see(mode, "p_vel", tol, e, t, &vel, &flat2(&rec.p_vel));
    let mut c = vec![0.0f32; w.num_agents * w.dim_c];
    // simple has no comm channel at all (dim_c 0).
    for (i, row) in c.chunks_exact_mut(w.dim_c.max(1)).enumerate() {
        w.comm_vector(s, i, row);
    }
    tr.see(mode, "c", tol, e, t, &c, &flat(&rec.c));
}

fn check_constants(tr: &mut Tracker, c: &Constants, sc: &dyn Scenario) {
    let w = sc.world();
    let (n, na) = (w.num_entities, w.num_agents);
    tr.exact("constants.rad", &w.radius[..n], &c.rad[..]);
    tr.exact("constants.mass", &w.mass[..n], &c.mass[..]);
    tr.exact("constants.max_speed", &w.max_speed[..n], &c.max_speed[..]);
    tr.exact("constants.moveable", &w.movable[..n], &c.moveable[..]);
    tr.exact("constants.collide", &w.collide[..n], &c.collide[..]);
    tr.exact("constants.accel", &w.accel[..na], &c.accel[..]);
    let silent: Vec<u8> = w.silent[..na].iter().map(|&s| s as u8).collect();
    tr.exact("constants.silent", silent, c.silent.clone());
    tr.exact("constants.damping", w.damping, c.damping);
    tr.exact("constants.contact_force", w.contact_force, c.contact_force);
    tr.exact(
        "constants.contact_margin",
        w.contact_margin,
        c.contact_margin,
    );
    tr.exact("constants.dt", w.dt, c.dt);
    tr.exact("constants.max_steps", w.max_steps, c.max_steps);
    tr.exact("constants.dim_c", w.dim_c, c.dim_c);
}

fn flat(rows: &[Vec<f32>]) -> Vec<f32> {
    rows.iter().flatten().copied().collect()
}

fn flat2(rows: &[[f32; 2]]) -> Vec<f32> {
    rows.iter().flatten().copied().collect()
}
