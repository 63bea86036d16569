//! The experiment's eval results as the paper's Tables 2–7 (ours beside the paper's),
//! a comparison with the paper and an rliable-style aggregate, and SVG plots: what
//! `mpeds report` writes at the end of `make quick` and `make paper`.
//!
//! A results directory holds `<env>/<mix>/<ratio>/seed-<k>/{bc,bc-sample,vdn}.json`
//! (the output of `mpeds eval --json`), `<env>/<mix>/seed-<k>/rm.json` (a reward
//! model's card) and `<env>/anchors/{random,expert}.json` (the normalisation anchors).
//! A cell directory without `seed-*` directories holds one seed's files directly (the
//! one-seed layout of before). Cells without a file are shown as "–". Layout and the
//! CSV columns: docs/report.md.
//!
//! One way through, each step a module: [`read()`] the files into [`Results`] (keyed by
//! the typed [`Cell`]s of [`keys`]), [`analysis`] of them into an [`Analysis`], then
//! [`render`] and [`plots`] from that alone; [`paper`] holds the paper's numbers.
//! [`write_active`] is `make active`'s table instead ([`active`]): per teacher and
//! label-selection strategy, the filter's precision, held-out Spearman and the
//! filtered BC's normalised return against the labels used, over seeds.

pub mod active;
pub mod analysis;
pub mod keys;
pub mod paper;
pub mod plots;
pub mod read;
pub mod render;

use std::path::{Path, PathBuf};

pub use active::{read_active, write_active, ActiveResults, Measure, RoundKey, Strategy, Teacher};
pub use analysis::{Analysis, BOOTSTRAP_RESAMPLES};
pub use keys::{Agent, Cell, Env, Mix, PaperEnv, Ratio, Row, Seeds};
pub use read::{read, Results};

use crate::data::{atomic_write, DataError};

/// The header of cells.csv.
pub const CELLS_HEADER: &str = "env,mix,ratio,agent,mean,ci_low,ci_high,seeds,paper";
/// The header of aggregate.csv.
pub const AGGREGATE_HEADER: &str = "what,env,value,ci_low,ci_high,cells";

/// What [`write`] and [`write_active`] produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Written {
    /// tables.md (active.md for [`write_active`]).
    pub tables: PathBuf,
    pub plots: Vec<PathBuf>,
}

/// Reads `results` and writes `results/tables.md` (with `note` as its first line of
/// context), `cells.csv`, `aggregate.csv` and the plots.
pub fn write(results: &Path, note: Option<&str>) -> Result<Written, DataError> {
    if !results.is_dir() {
        return Err(DataError::new(
            results,
            "no results directory here (run `make quick` first)",
        ));
    }
    let analysis = Analysis::new(&read(results)?);
    let mut svgs = Vec::new();
    for env in analysis.envs.shown() {
        for agent in plots::AGENTS {
            let path = results.join(plots::file_name(env, agent));
            let svg =
                plots::svg(&path, &analysis, env, agent).map_err(|e| DataError::new(&path, e))?;
            atomic_write(&path, svg.as_bytes())?;
            svgs.push(path);
        }
    }
    atomic_write(
        &results.join("cells.csv"),
        render::cells_csv(&analysis).as_bytes(),
    )?;
    atomic_write(
        &results.join("aggregate.csv"),
        render::aggregate_csv(&analysis.aggregate).as_bytes(),
    )?;
    let tables = results.join("tables.md");
    atomic_write(&tables, render::tables_md(&analysis, note).as_bytes())?;
    Ok(Written {
        tables,
        plots: svgs,
    })
}
