//! Trajectories made by other code, in the minimal columns of schemas/import.md.

use super::*;

/// The observation after a step, in a steps file from other code.
pub const NEXT_OBS: &str = "next_obs";

const fn column(name: &'static str, ty: Ty, nullable: bool) -> Column {
    Column { name, ty, nullable }
}

/// The columns of schemas/import.md; `nullable` here means optional (absent, or
/// present in every row).
pub const FOREIGN_STEPS: &[Column] = &[
    column(col::EPISODE, Ty::U32, false),
    column(col::T, Ty::U16, false),
    column(col::OBS, Ty::F32Obs, false),
    column(col::ACTION, Ty::U8PerAgent, false),
    column(col::TRUE_REWARD, Ty::F32, true),
    column(col::TRUE_AGENT_REWARD, Ty::F32PerAgent, true),
    column(NEXT_OBS, Ty::F32Obs, true),
];

pub const FOREIGN_EPISODES: &[Column] = &[
    column(col::EPISODE, Ty::U32, false),
    column(col::SOURCE, Ty::Str, true),
    column(col::POLICY, Ty::Str, true),
    column(col::SEED, Ty::U64, true),
    column(col::FINAL_OBS, Ty::F32Obs, true),
];

pub const FOREIGN_PAIRS: &[Column] = &[
    column(col::A, Ty::U32, false),
    column(col::B, Ty::U32, false),
    column(col::Y, Ty::F32, false),
    column(col::AGENT, Ty::U8, true),
    column(col::P, Ty::F32, true),
    column(col::STEEPNESS, Ty::F32, true),
    column(col::ANNOTATOR, Ty::Str, true),
    column(col::LABELLED_AT, Ty::TimestampMs, true),
];

/// Where trajectories made by other code are.
#[derive(Debug, Clone)]
pub struct ForeignFiles {
    /// A built-in env's spec or a foreign one (`import --spec`).
    pub spec: EnvSpec,
    pub steps: PathBuf,
    pub episodes: Option<PathBuf>,
    pub pairs: Option<PathBuf>,
    /// `source` of every episode when the episodes file gives none.
    pub source: String,
}

/// Build a dataset from trajectories made by other code.
pub fn from_files(
    files: &ForeignFiles,
    out: &Path,
    args: &[String],
    force: bool,
) -> Result<ImportSummary> {
    let spec = &files.spec;
    spec.validate()
        .map_err(|e| DataError::new(&files.steps, format!("env spec '{}': {e}", spec.name)))?;
    let dims = dims_of(spec);
    let steps = read_table(&files.steps, FOREIGN_STEPS, dims)?;
    let read = |p: &Option<PathBuf>, columns| p.as_ref().map(|p| read_table(p, columns, dims));
    let episodes = read(&files.episodes, FOREIGN_EPISODES).transpose()?;
    let pairs = read(&files.pairs, FOREIGN_PAIRS).transpose()?;
    let mut parents = vec![file_parent(&files.steps)?];
    for p in [&files.episodes, &files.pairs].into_iter().flatten() {
        parents.push(file_parent(p)?);
    }
    let lineage = LineageStep::new("import", args, None, parents);
    from_tables(
        spec,
        (steps, episodes, pairs),
        &files.source,
        lineage,
        (out, force),
    )
}

fn dims_of(spec: &EnvSpec) -> Dims {
    Dims {
        agents: spec.num_agents(),
        obs_dim: spec.max_obs_dim(),
    }
}

/// Episodes recorded in memory (Python's `mpeds.record`): `[E, T, agents, obs_dim]`
/// observations (each agent's zero-padded to the widest), `[E, T, agents]` actions
/// and per-agent rewards, `[E, agents, obs_dim]` final observations, and each
/// episode's source, policy and seed.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    pub obs: Vec<f32>,
    pub actions: Vec<u8>,
    pub rewards: Vec<f32>,
    pub final_obs: Vec<f32>,
    pub source: Vec<String>,
    pub policy: Vec<String>,
    pub seed: Vec<u64>,
}

/// Build a dataset from episodes recorded in memory, with the checks of
/// [`from_files`]; `lineage` says how they were made. Errors name `out`.
pub fn from_recorded(
    spec: &EnvSpec,
    rec: Recorded,
    lineage: LineageStep,
    out: &Path,
    force: bool,
) -> Result<ImportSummary> {
    spec.validate()
        .map_err(|e| DataError::new(out, format!("env spec '{}': {e}", spec.name)))?;
    let dims = dims_of(spec);
    let (n, d, h) = (dims.agents, dims.obs_dim, spec.horizon);
    let episodes = rec.source.len();
    let rows = episodes * h;
    let sizes = [
        (rec.obs.len(), rows * n * d, "observations"),
        (rec.actions.len(), rows * n, "actions"),
        (rec.rewards.len(), rows * n, "rewards"),
        (rec.final_obs.len(), episodes * n * d, "final observations"),
        (rec.policy.len(), episodes, "policies"),
        (rec.seed.len(), episodes, "seeds"),
    ];
    if let Some((got, want, what)) = sizes.into_iter().find(|(got, want, _)| got != want) {
        return bad(
            out,
            format!("{got} {what} for {episodes} episodes of {h} steps (expected {want})"),
        );
    }
    let in_memory = |batch: RecordBatch, present: &[&str]| Table {
        batch,
        path: out.to_path_buf(),
        extra: Vec::new(),
        present: present.iter().map(|c| c.to_string()).collect(),
    };
    let steps_schema = col::arrow_schema(FOREIGN_STEPS, dims);
    let null = |i: usize| arrow::array::new_null_array(steps_schema.field(i).data_type(), rows);
    let ids: Vec<u32> = (0..episodes as u32).collect();
    let steps = RecordBatch::try_new(
        steps_schema.clone(),
        vec![
            Arc::new(UInt32Array::from_iter_values(
                ids.iter().flat_map(|&e| std::iter::repeat_n(e, h)),
            )),
            Arc::new(arrow::array::UInt16Array::from_iter_values(
                (0..rows).map(|r| (r % h) as u16),
            )),
            Arc::new(fsl(
                Arc::new(Float32Array::from(rec.obs)),
                DataType::Float32,
                n * d,
            )),
            Arc::new(fsl(
                Arc::new(arrow::array::UInt8Array::from(rec.actions)),
                DataType::UInt8,
                n,
            )),
            null(4),
            Arc::new(fsl(
                Arc::new(Float32Array::from(rec.rewards)),
                DataType::Float32,
                n,
            )),
            null(6),
        ],
    )
    .map_err(|e| DataError::new(out, e))?;
    let eps = RecordBatch::try_new(
        col::arrow_schema(FOREIGN_EPISODES, dims),
        vec![
            Arc::new(UInt32Array::from(ids)),
            Arc::new(arrow::array::StringArray::from(rec.source)),
            Arc::new(arrow::array::StringArray::from(rec.policy)),
            Arc::new(arrow::array::UInt64Array::from(rec.seed)),
            Arc::new(fsl(
                Arc::new(Float32Array::from(rec.final_obs)),
                DataType::Float32,
                n * d,
            )),
        ],
    )
    .map_err(|e| DataError::new(out, e))?;
    let steps = in_memory(steps, &[col::TRUE_AGENT_REWARD]);
    let eps = in_memory(eps, &[col::SOURCE, col::POLICY, col::SEED, col::FINAL_OBS]);
    from_tables(
        spec,
        (steps, Some(eps), None),
        "recorded",
        lineage,
        (out, force),
    )
}

/// The core of [`from_files`] and [`from_recorded`]: canonical tables from the
/// foreign columns, checked, and written.
fn from_tables(
    spec: &EnvSpec,
    (steps_table, eps_table, pairs_table): (Table, Option<Table>, Option<Table>),
    default_source: &str,
    lineage: LineageStep,
    (out, force): (&Path, bool),
) -> Result<ImportSummary> {
    let h = spec.horizon;
    let dims = dims_of(spec);
    let (n, d) = (dims.agents, dims.obs_dim);
    let mut summary = ImportSummary::default();
    steps_table.dropped_columns(&mut summary.dropped_columns);
    let path = steps_table.path.clone();
    for c in [col::TRUE_REWARD, col::TRUE_AGENT_REWARD, NEXT_OBS] {
        steps_table.require_full(c)?;
    }
    let (has_team, has_agent) = (
        steps_table.has(col::TRUE_REWARD),
        steps_table.has(col::TRUE_AGENT_REWARD),
    );
    if !has_team && !has_agent {
        return bad(&path, "needs a reward: a 'true_agent_reward' column (one per agent) or 'true_reward' (the team's, for envs whose agents share it)");
    }
    if !has_agent && spec.team != TeamReturn::MeanOverAgents {
        return bad(
            &path,
            format!("{}: the team reward alone does not give each agent's reward under its team rule; add a 'true_agent_reward' column (one per agent)", spec.name),
        );
    }
    let steps = sort_steps(&steps_table.batch, &path)?;
    let ranges = episode_ranges(&steps, h, &path)?;
    check_actions(&steps, spec, &path)?;
    let rows = steps.num_rows();
    let get = |name: &str| steps.column_by_name(name).expect("canonical");

    // Rewards: per agent as given or the team's broadcast; team as given or derived.
    let agent_rewards: Vec<f32> = if has_agent {
        get(col::TRUE_AGENT_REWARD)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values()
            .to_vec()
    } else {
        let team = get(col::TRUE_REWARD).as_primitive::<Float32Type>().values();
        team.iter()
            .flat_map(|&r| std::iter::repeat_n(r, n))
            .collect()
    };
    let team: Vec<f32> = if has_team {
        let given = get(col::TRUE_REWARD)
            .as_primitive::<Float32Type>()
            .values()
            .to_vec();
        if has_agent {
            for (i, (g, r)) in given.iter().zip(agent_rewards.chunks_exact(n)).enumerate() {
                let derived = spec.team_return(r);
                if (g - derived).abs() > 1e-4 * g.abs().max(derived.abs()).max(1.0) {
                    return bad(
                        &path,
                        format!("row {i} (sorted by episode, t): true_reward {g} is not the team reward of true_agent_reward ({derived}); give one of the two columns"),
                    );
                }
            }
        }
        given
    } else {
        agent_rewards
            .chunks_exact(n)
            .map(|r| spec.team_return(r))
            .collect()
    };
    let ids: Vec<u32> = ranges.iter().map(|r| r.0).collect();
    let known: HashSet<u32> = ids.iter().copied().collect();

    // The optional episodes file: final_obs, source, policy, seed by episode id.
    if let Some(t) = &eps_table {
        for c in [col::SOURCE, col::POLICY, col::SEED, col::FINAL_OBS] {
            t.require_full(c)?;
        }
        t.dropped_columns(&mut summary.dropped_columns);
    }
    let mut row_of: HashMap<u32, usize> = HashMap::new();
    if let Some(t) = &eps_table {
        for (i, &e) in t.ids(col::EPISODE).iter().enumerate() {
            if !known.contains(&e) {
                return bad(
                    &t.path,
                    format!("episode {e} (row {i}) has no steps in {}", path.display()),
                );
            }
            if row_of.insert(e, i).is_some() {
                return bad(&t.path, format!("episode {e} appears twice"));
            }
        }
    }
    let from_file = |name: &str| eps_table.as_ref().filter(|t| t.has(name));
    let final_obs: Vec<f32> = if let Some(t) = from_file(col::FINAL_OBS) {
        let v = t
            .array(col::FINAL_OBS)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values();
        let mut out = Vec::with_capacity(ids.len() * n * d);
        for &e in &ids {
            let i = *row_of.get(&e).ok_or_else(|| {
                DataError::new(&t.path, format!("episode {e} has no row, so no final_obs"))
            })?;
            out.extend_from_slice(&v[i * n * d..(i + 1) * n * d]);
        }
        out
    } else if steps_table.has(NEXT_OBS) {
        let v = get(NEXT_OBS)
            .as_fixed_size_list()
            .values()
            .as_primitive::<Float32Type>()
            .values();
        ranges
            .iter()
            .flat_map(|&(_, start)| {
                let last = start + h - 1;
                v[last * n * d..(last + 1) * n * d].iter().copied()
            })
            .collect()
    } else {
        return bad(
            &path,
            "no final observation: add a 'final_obs' column to --episodes (the observation after each episode's last step) or a 'next_obs' column to the steps",
        );
    };
    let strings = |name: &str, default: &str| -> Vec<String> {
        match from_file(name) {
            Some(t) => {
                let a = t.array(name).as_string::<i32>();
                ids.iter()
                    .map(|e| {
                        row_of
                            .get(e)
                            .map_or(default.to_string(), |&i| a.value(i).to_string())
                    })
                    .collect()
            }
            None => vec![default.to_string(); ids.len()],
        }
    };
    let sources = strings(col::SOURCE, default_source);
    let policies = strings(col::POLICY, "imported");
    let seeds: Vec<u64> = match from_file(col::SEED) {
        Some(t) => {
            let a = t.array(col::SEED).as_primitive::<UInt64Type>();
            ids.iter()
                .map(|e| row_of.get(e).map_or(0, |&i| a.value(i)))
                .collect()
        }
        None => vec![0; ids.len()],
    };
    let mut returns = vec![0f32; ids.len()];
    let mut agent_returns = vec![0f32; ids.len() * n];
    for (k, &(_, start)) in ranges.iter().enumerate() {
        for r in start..start + h {
            returns[k] += team[r];
            for a in 0..n {
                agent_returns[k * n + a] += agent_rewards[r * n + a];
            }
        }
    }
    let c = ids.len();
    let episodes = col::EpisodeColumns {
        episode: ids.clone(),
        source: sources,
        policy: policies,
        deviator: vec![None; c],
        deviator_policy: vec![None; c],
        seed: seeds,
        stream_episode: ids.iter().map(|&e| e as u64).collect(),
        origin_episode: ids.clone(),
        length: vec![h as u16; c],
        true_return: returns,
        true_agent_return: agent_returns,
        final_obs,
        pred_return: None,
        pred_return_std: None,
    }
    .batch(dims)
    .map_err(|e| DataError::new(&path, e))?;
    let steps = RecordBatch::try_new(
        col::arrow_schema(col::STEPS, dims),
        vec![
            get(col::EPISODE).clone(),
            get(col::T).clone(),
            get(col::OBS).clone(),
            get(col::ACTION).clone(),
            Arc::new(Float32Array::from(team)),
            Arc::new(fsl(
                Arc::new(Float32Array::from(agent_rewards)),
                DataType::Float32,
                n,
            )),
            Arc::new(Float32Array::new_null(rows)),
            Arc::new(Float32Array::new_null(rows)),
        ],
    )
    .map_err(|e| DataError::new(&path, e))?;

    let pairs = match pairs_table {
        Some(t) => Some(foreign_pairs(t, dims, &known, &mut summary)?),
        None => None,
    };
    write_dataset(
        spec,
        Canonical {
            episodes,
            steps,
            pairs,
        },
        vec![lineage],
        out,
        force,
        summary,
    )
}

/// Pairs from other code: `a`, `b`, `y` (1 `a` preferred, 0 `b`, 0.5 a tie); the
/// optional columns are read as given, null where absent (a human's label has no
/// simulated probability).
fn foreign_pairs(
    t: Table,
    dims: Dims,
    known: &HashSet<u32>,
    summary: &mut ImportSummary,
) -> Result<RecordBatch> {
    let path = &t.path;
    t.dropped_columns(&mut summary.dropped_columns);
    let (a, b) = (t.ids(col::A), t.ids(col::B));
    for i in 0..t.batch.num_rows() {
        for e in [a[i], b[i]] {
            if !known.contains(&e) {
                return bad(
                    path,
                    format!("row {i} refers to episode {e}, which has no steps"),
                );
            }
        }
    }
    let rows = t.batch.num_rows();
    let batch = RecordBatch::try_new(
        col::arrow_schema(col::PAIRS, dims),
        vec![
            Arc::new(UInt32Array::from_iter_values(0..rows as u32)),
            t.array(col::A).clone(),
            t.array(col::B).clone(),
            t.array(col::AGENT).clone(),
            t.array(col::Y).clone(),
            t.array(col::P).clone(),
            t.array(col::STEEPNESS).clone(),
            t.array(col::ANNOTATOR).clone(),
            t.array(col::LABELLED_AT).clone(),
        ],
    )
    .map_err(|e| DataError::new(path, e))?;
    check_pairs(&batch, path)?;
    Ok(batch)
}
