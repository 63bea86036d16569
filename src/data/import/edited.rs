//! An edited dataset (its tables rewritten by polars, pyarrow, DuckDB…) adopted again.

use super::*;

/// Adopt a dataset whose tables were edited outside mpeds.
pub fn from_edited(dir: &Path, out: &Path, args: &[String], force: bool) -> Result<ImportSummary> {
    let old = Dataset::open_edited(dir).map_err(|e| {
        DataError::new(
            e.path.clone(),
            format!(
                "{}; for files without an mpeds manifest use `mpeds import --env ENV --steps FILE`",
                e.msg
            ),
        )
    })?;
    let spec = old.spec().clone();
    let dims = old.dims();
    let mut summary = ImportSummary::default();

    let eps_table = read_table(&old.path(EPISODES_FILE), col::EPISODES, dims)?;
    let steps_table = read_table(&old.path(STEPS_FILE), col::STEPS, dims)?;
    let pairs_path = old.path(PAIRS_FILE);
    let pairs_table = if pairs_path.is_file() {
        Some(read_table(&pairs_path, col::PAIRS, dims)?)
    } else {
        None
    };
    for t in [Some(&eps_table), Some(&steps_table), pairs_table.as_ref()]
        .into_iter()
        .flatten()
    {
        t.dropped_columns(&mut summary.dropped_columns);
    }

    // episodes: unique ids, sorted
    let eps_path = &eps_table.path;
    let ids = eps_table.ids(col::EPISODE);
    let mut order: Vec<u32> = (0..ids.len() as u32).collect();
    order.sort_by_key(|&i| (ids[i as usize], i));
    if let Some(w) = order
        .windows(2)
        .find(|w| ids[w[0] as usize] == ids[w[1] as usize])
    {
        return bad(
            eps_path,
            format!(
                "episode id {} appears in rows {} and {}",
                ids[w[0] as usize], w[0], w[1]
            ),
        );
    }
    let episodes = take_record_batch(&eps_table.batch, &UInt32Array::from(order))
        .map_err(|e| DataError::new(eps_path, e))?;

    // steps: rows of listed episodes, sorted, 26 per episode
    let listed: HashSet<u32> = eps_table.ids(col::EPISODE).iter().copied().collect();
    let steps_path = &steps_table.path;
    let mask = keep_mask(steps_table.ids(col::EPISODE), &listed);
    let steps = filter(&steps_table.batch, &mask, steps_path)?;
    summary.dropped_step_rows = (steps_table.batch.num_rows() - steps.num_rows()) as u64;
    let steps = sort_steps(&steps, steps_path)?;
    let ranges = episode_ranges(&steps, spec.horizon, steps_path)?;
    check_actions(&steps, &spec, steps_path)?;
    let with_steps: HashSet<u32> = ranges.iter().map(|r| r.0).collect();
    let episode_ids = episodes
        .column_by_name(col::EPISODE)
        .expect("a canonical column")
        .as_primitive::<UInt32Type>();
    let episodes = filter(
        &episodes,
        &keep_mask(episode_ids.values(), &with_steps),
        eps_path,
    )?;
    summary.dropped_episodes = (listed.len() - with_steps.len()) as u64;
    if episodes.num_rows() == 0 {
        return bad(
            dir,
            "no episode has both its episodes row and its steps: nothing to import",
        );
    }
    check_returns(&episodes, &steps, (&ranges, spec.horizon), steps_path)?;

    let pairs = match &pairs_table {
        Some(t) => {
            let (kept, dropped) = keep_pairs(&t.batch, &with_steps, &t.path)?;
            check_pairs(&kept, &t.path)?;
            summary.dropped_pairs = dropped;
            Some(kept)
        }
        None => None,
    };

    let mut parents = Vec::new();
    for t in [Some(&eps_table), Some(&steps_table), pairs_table.as_ref()]
        .into_iter()
        .flatten()
    {
        parents.push(file_parent(&t.path)?);
    }
    parents.push(Parent {
        name: Some("manifest".into()),
        path: old.path(MANIFEST_FILE).display().to_string(),
        sha256: sha256_file(&old.path(MANIFEST_FILE))?,
    });
    let mut lineage = old.manifest.lineage.clone();
    lineage.push(LineageStep::new("import", args, None, parents));
    write_dataset(
        &spec,
        Canonical {
            episodes,
            steps,
            pairs,
        },
        lineage,
        out,
        force,
        summary,
    )
}
