//! `make active`'s report: per env, label-selection strategy and label budget, the
//! reward model's held-out Spearman and accuracy against noiseless labels, and the
//! test return of BC on the data that model filtered.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::analysis::EnvSets;
use super::keys::Env;
use super::read::{read_card, read_file};
use super::Written;
use crate::data::{atomic_write, DataError};
use crate::plot::{line_chart, Series};

/// How `make active` chose the pairs to label (`mpeds query --strategy`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Strategy {
    Uniform,
    Disagreement,
    Entropy,
}

impl Strategy {
    /// In column order.
    pub const ALL: [Strategy; 3] = [Strategy::Uniform, Strategy::Disagreement, Strategy::Entropy];

    /// Its directory, and its name in active.csv and active.md.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Uniform => "uniform",
            Strategy::Disagreement => "disagreement",
            Strategy::Entropy => "entropy",
        }
    }
}

/// The part of a [`crate::eval::EvalResult`] the table shows; `None` where missing
/// (the row is still shown, its BC return "–").
#[derive(Deserialize)]
struct EvalReturns {
    return_mean: Option<f64>,
    return_std: Option<f64>,
}

/// One round of an active-learning run: its reward model's held-out numbers and the
/// filtered BC's test return.
#[derive(Clone, Debug, PartialEq)]
pub struct ActiveRow {
    pub env: Env,
    pub strategy: Strategy,
    /// Labelled pairs the reward model was trained with (training + held out).
    pub labels: u64,
    pub val_spearman: Option<f64>,
    pub val_pearson: Option<f64>,
    pub val_true_order_accuracy: Option<f64>,
    pub bc_return_mean: Option<f64>,
    pub bc_return_std: Option<f64>,
}

/// Every `<env>/<strategy>/<labels>/{rm,bc}.json` under `results` (a card and a
/// `mpeds eval --json`), sorted by env (table order), strategy, labels.
pub fn read_active(results: &Path) -> Result<Vec<ActiveRow>, DataError> {
    let mut rows = Vec::new();
    for env in Env::ALL {
        for strategy in Strategy::ALL {
            let dir = results.join(env.dir()).join(strategy.name());
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            let mut budgets: Vec<u64> = entries
                .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect();
            budgets.sort_unstable();
            for budget in budgets {
                let at = dir.join(budget.to_string());
                let rm_path = at.join("rm.json");
                let Some(rm) = read_card(&rm_path)? else {
                    continue;
                };
                let labels = rm.pairs().ok_or_else(|| {
                    DataError::new(&rm_path, "no data.pairs (not a reward model's card?)")
                })?;
                let m = rm.metrics();
                let bc: Option<EvalReturns> = read_file(&at.join("bc.json"), |why| {
                    format!("not `mpeds eval --json` output: {why}")
                })?;
                rows.push(ActiveRow {
                    env,
                    strategy,
                    labels,
                    val_spearman: m.val_spearman,
                    val_pearson: m.val_pearson,
                    val_true_order_accuracy: m.val_true_order_accuracy,
                    bc_return_mean: bc.as_ref().and_then(|b| b.return_mean),
                    bc_return_std: bc.as_ref().and_then(|b| b.return_std),
                });
            }
        }
    }
    Ok(rows)
}

/// The fewest labels at which `strategy` reaches `target` Spearman in `rows` of one env.
fn labels_to_reach(rows: &[&ActiveRow], strategy: Strategy, target: f64) -> Option<u64> {
    rows.iter()
        .filter(|r| r.strategy == strategy && r.val_spearman.is_some_and(|s| s >= target))
        .map(|r| r.labels)
        .min()
}

/// active.csv's text: a row per round.
fn active_csv(rows: &[ActiveRow]) -> String {
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let mut csv = String::from(
        "env,strategy,labels,val_spearman,val_pearson,val_true_order_accuracy,bc_return_mean,bc_return_std\n",
    );
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            r.env.dir(),
            r.strategy.name(),
            r.labels,
            opt(r.val_spearman),
            opt(r.val_pearson),
            opt(r.val_true_order_accuracy),
            opt(r.bc_return_mean),
            opt(r.bc_return_std)
        );
    }
    csv
}

/// `env`'s section of active.md: a row per label budget, the Spearman, accuracy and
/// BC columns of each strategy with rows, and whether each strategy reaches
/// uniform's full-budget Spearman with half its labels.
fn env_section(out: &mut String, title: &str, rows: &[&ActiveRow], strategies: &[Strategy]) {
    let opt = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.3}"));
    let mut budgets: Vec<u64> = rows.iter().map(|r| r.labels).collect();
    budgets.sort_unstable();
    budgets.dedup();
    let _ = writeln!(out, "## {title}\n");
    let header: Vec<String> = ["Spearman", "vs noiseless", "BC return"]
        .iter()
        .flat_map(|m| strategies.iter().map(move |s| format!("{m}, {}", s.name())))
        .collect();
    let _ = writeln!(out, "| labels | {} |", header.join(" | "));
    let _ = writeln!(out, "|---|{}", "---|".repeat(header.len()));
    for &b in &budgets {
        let find = |s: Strategy| rows.iter().find(|r| r.strategy == s && r.labels == b);
        let mut cells = Vec::new();
        for &s in strategies {
            cells.push(opt(find(s).and_then(|r| r.val_spearman)));
        }
        for &s in strategies {
            cells.push(opt(find(s).and_then(|r| r.val_true_order_accuracy)));
        }
        for &s in strategies {
            cells.push(
                match find(s).and_then(|r| r.bc_return_mean.zip(r.bc_return_std)) {
                    Some((m, sd)) => format!("{m:.1} ± {sd:.1}"),
                    None => "–".into(),
                },
            );
        }
        let _ = writeln!(out, "| {b} | {} |", cells.join(" | "));
    }
    out.push('\n');
    // The target: reach uniform's full-budget Spearman with ≤ 50 % of its labels.
    let full = rows
        .iter()
        .filter(|r| r.strategy == Strategy::Uniform)
        .max_by_key(|r| r.labels);
    let Some(Some((full_labels, target))) = full.map(|r| r.val_spearman.map(|s| (r.labels, s)))
    else {
        return;
    };
    for &s in strategies.iter().filter(|s| **s != Strategy::Uniform) {
        let name = s.name();
        let line = match labels_to_reach(rows, s, target) {
            Some(n) => format!(
                "{name} reaches uniform's Spearman at {full_labels} labels ({target:.3}) with {n} labels ({:.0} % of them){}.",
                100.0 * n as f64 / full_labels as f64,
                if 2 * n <= full_labels { ": the target (≤ 50 %) is met" } else { ": not within 50 %" }
            ),
            None => format!(
                "{name} does not reach uniform's Spearman at {full_labels} labels ({target:.3}) within its budget."
            ),
        };
        let _ = writeln!(out, "{line}\n");
    }
}

/// A strategy's (labels, y) points in `rows` of one env, where it has a y.
fn series(
    rows: &[&ActiveRow],
    s: Strategy,
    name: String,
    y: fn(&ActiveRow) -> Option<f64>,
) -> Series {
    Series {
        name,
        points: rows
            .iter()
            .filter(|r| r.strategy == s)
            .filter_map(|r| y(r).map(|v| (r.labels as f64, v)))
            .collect(),
        dashed: s == Strategy::Uniform,
    }
}

/// Writes `results/active.md`, `results/active.csv`, `results/spearman.svg` and
/// `results/<env>-bc.svg` from [`read_active`]'s rows (`note` as the first line of
/// context).
pub fn write_active(results: &Path, note: Option<&str>) -> Result<Written, DataError> {
    if !results.is_dir() {
        return Err(DataError::new(
            results,
            "no results directory here (run `make active` first)",
        ));
    }
    let rows = read_active(results)?;
    if rows.is_empty() {
        return Err(DataError::new(
            results,
            "no <env>/<strategy>/<labels>/rm.json here (run `make active` first)",
        ));
    }
    let mut out =
        String::from("# Active query selection: ensemble disagreement against uniform labels\n\n");
    if let Some(note) = note {
        let _ = writeln!(out, "{note}\n");
    }
    out.push_str(
        "Per env, strategy and label budget: the reward model's Spearman correlation of \
         predicted with true returns on its held-out episodes (the same episodes for every \
         run of an env: the split is the seed's), its accuracy against noiseless labels on \
         the held-out pairs, and the test return (mean ± std per agent over fresh \
         episodes, `mpeds eval`) of BC on the best 60 % of the data by that model's \
         predicted return. Written by `mpeds report --active` (also as active.csv).\n\n",
    );
    let mut plots: Vec<PathBuf> = Vec::new();
    let mut spearman_series = Vec::new();
    let sets = EnvSets::new(|e| rows.iter().any(|r| r.env == e));
    for env in Env::ALL {
        let env_rows: Vec<&ActiveRow> = rows.iter().filter(|r| r.env == env).collect();
        if env_rows.is_empty() {
            continue;
        }
        let strategies: Vec<Strategy> = Strategy::ALL
            .into_iter()
            .filter(|s| env_rows.iter().any(|r| r.strategy == *s))
            .collect();
        env_section(&mut out, sets.title(env), &env_rows, &strategies);
        let dir = env.dir();
        for &s in &strategies {
            let name = format!("{dir} {}", s.name());
            spearman_series.push(series(&env_rows, s, name, |r| r.val_spearman));
        }
        let bc_series: Vec<Series> = strategies
            .iter()
            .map(|&s| series(&env_rows, s, s.name().to_string(), |r| r.bc_return_mean))
            .collect();
        let path = results.join(format!("{dir}-bc.svg"));
        line_chart(
            &path,
            &format!("{dir}: BC on the best 60 % by the learned reward"),
            "labelled pairs",
            "test return per agent",
            &bc_series,
        )
        .map_err(|e| DataError::new(&path, e))?;
        let _ = writeln!(out, "![{dir} BC]({dir}-bc.svg)\n");
        plots.push(path);
    }
    let path = results.join("spearman.svg");
    line_chart(
        &path,
        "Reward model: held-out Spearman with true returns",
        "labelled pairs",
        "Spearman",
        &spearman_series,
    )
    .map_err(|e| DataError::new(&path, e))?;
    let _ = writeln!(out, "![Spearman](spearman.svg)");
    plots.push(path);
    atomic_write(&results.join("active.csv"), active_csv(&rows).as_bytes())?;
    let tables = results.join("active.md");
    atomic_write(&tables, out.as_bytes())?;
    Ok(Written { tables, plots })
}
