//! The experiment's eval results as the paper's Tables 2–7 (ours beside the paper's)
//! and SVG plots: what `mpeds report` writes at the end of `make quick` and `make paper`.
//!
//! A results directory holds `<env>/<mix>/<ratio>/{bc,bc-sample,vdn}.json` (the output
//! of `mpeds eval --json`) and `<env>/<mix>/rm.json` (a reward model's card). Cells
//! without a file are shown as "–".

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::data::{atomic_write, DataError};
use crate::plot::{line_chart, Series};

/// The envs of the tables, in order: directory name and the paper's name.
pub const ENVS: [(&str, &str); 3] = [
    ("spread", "Simple Spread"),
    ("reference", "Simple Reference"),
    ("tag", "Simple Tag"),
];
/// The mixes (Table 1), in row order.
pub const MIXES: [(&str, &str); 3] = [
    ("diversified", "Diversified"),
    ("mix-expert", "Mix-Expert"),
    ("pure-expert", "Pure-Expert"),
];
/// The filter ratios, in column order.
pub const RATIOS: [&str; 4] = ["1.0", "0.8", "0.6", "0.4"];

/// `[env][mix][ratio]`, in the order of [`ENVS`], [`MIXES`], [`RATIOS`].
pub type PaperGrid = [[[f64; 4]; 3]; 3];

/// The paper's Tables 2–4 (IL). The tag tables are garbled in the paper's text (the
/// 0.4 column is printed after the Diversified row); the 0.4 column here is that run
/// of three numbers in row order.
pub const PAPER_IL: PaperGrid = [
    [
        [-19.5, -15.5, -11.9, -11.0],
        [-18.4, -12.9, -10.9, -10.8],
        [-10.9, -10.9, -10.8, -10.9],
    ],
    [
        [-23.6, -17.7, -13.0, -11.7],
        [-21.7, -14.0, -11.0, -11.0],
        [-11.0, -11.0, -10.9, -11.0],
    ],
    [
        [26.6, 30.4, 35.1, 35.8],
        [30.5, 35.3, 37.0, 36.5],
        [37.6, 36.8, 37.4, 36.3],
    ],
];
/// The paper's Tables 5–7 (VDN with IL as reference).
pub const PAPER_VDN: PaperGrid = [
    [
        [-23.7, -23.4, -21.2, -21.0],
        [-21.1, -20.8, -20.4, -20.1],
        [-20.1, -20.4, -20.1, -19.8],
    ],
    [
        [-17.9, -17.9, -17.9, -17.7],
        [-18.5, -18.6, -18.6, -18.6],
        [-31.4, -29.7, -29.7, -31.9],
    ],
    [
        [30.1, 32.4, 37.3, 37.5],
        [33.0, 34.3, 34.6, 35.0],
        [39.0, 39.2, 39.6, 38.9],
    ],
];

/// `[env][mix][ratio]` return means of one kind of result file; `None` where missing.
pub type Grid = [[[Option<f64>; 4]; 3]; 3];

/// Parsed JSON of `path`, `None` when there is no such file.
fn read_json(path: &Path) -> Result<Option<serde_json::Value>, DataError> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| DataError::new(path, format!("not valid JSON: {e}"))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(DataError::new(path, format!("cannot read: {e}"))),
    }
}

/// The `return_mean` of every `<env>/<mix>/<ratio>/<file>` under `results`.
pub fn read_grid(results: &Path, file: &str) -> Result<Grid, DataError> {
    let mut g: Grid = [[[None; 4]; 3]; 3];
    for (e, (env, _)) in ENVS.iter().enumerate() {
        for (m, (mix, _)) in MIXES.iter().enumerate() {
            for (r, ratio) in RATIOS.iter().enumerate() {
                let path = results.join(env).join(mix).join(ratio).join(file);
                if let Some(v) = read_json(&path)? {
                    let mean = v["return_mean"].as_f64().ok_or_else(|| {
                        DataError::new(&path, "no return_mean (not `mpeds eval --json` output?)")
                    })?;
                    g[e][m][r] = Some(mean);
                }
            }
        }
    }
    Ok(g)
}

/// Our number (one decimal) with the paper's in brackets.
pub fn cell(ours: Option<f64>, paper: Option<f64>) -> String {
    let ours = ours.map_or("–".to_string(), |v| format!("{v:.1}"));
    match paper {
        Some(p) => format!("{ours} ({p:.1})"),
        None => ours,
    }
}

/// One table of env `e`: a row per mix, a column per ratio, and Δ 1.0 → 0.4.
pub fn table(out: &mut String, title: &str, g: &Grid, paper: Option<&PaperGrid>, e: usize) {
    let _ = writeln!(out, "**{title}**\n");
    let _ = writeln!(out, "| filter ratio | 1.0 | 0.8 | 0.6 | 0.4 | Δ 1.0→0.4 |");
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for (m, (_, mix)) in MIXES.iter().enumerate() {
        let cells: Vec<String> = (0..4)
            .map(|r| cell(g[e][m][r], paper.map(|p| p[e][m][r])))
            .collect();
        let delta = match (g[e][m][0], g[e][m][3]) {
            (Some(a), Some(b)) => format!("{:+.1}", b - a),
            _ => "–".into(),
        };
        let _ = writeln!(out, "| {mix} | {} | {delta} |", cells.join(" | "));
    }
    let _ = writeln!(out);
}

/// The held-out metrics of env `env`'s reward models, one row per mix that has a card.
fn reward_model_rows(results: &Path, env: &str) -> Result<Vec<String>, DataError> {
    let mut rows = Vec::new();
    for (mix, label) in MIXES {
        let path = results.join(env).join(mix).join("rm.json");
        if let Some(v) = read_json(&path)? {
            let m = &v["metrics"];
            let f = |k: &str| m[k].as_f64().map_or("–".to_string(), |x| format!("{x:.3}"));
            rows.push(format!(
                "| {label} | {} | {} | {} | {} |",
                f("val_pair_accuracy"),
                f("val_true_order_accuracy"),
                f("val_pearson"),
                f("val_spearman")
            ));
        }
    }
    Ok(rows)
}

/// Return against the filter ratio for each mix, ours solid and the paper's dashed:
/// `results/<env>-<title>.svg`.
fn plot(
    results: &Path,
    env: &str,
    title: &str,
    g: &Grid,
    paper: &PaperGrid,
    e: usize,
) -> Result<PathBuf, DataError> {
    let ratios: Vec<f64> = RATIOS.iter().map(|r| r.parse().expect("ratio")).collect();
    let mut series = Vec::new();
    for (m, (_, mix)) in MIXES.iter().enumerate() {
        series.push(Series {
            name: format!("{mix} (mpeds)"),
            points: (0..4)
                .filter_map(|r| g[e][m][r].map(|v| (ratios[r], v)))
                .collect(),
            dashed: false,
        });
    }
    for (m, (_, mix)) in MIXES.iter().enumerate() {
        series.push(Series {
            name: format!("{mix} (paper)"),
            points: (0..4).map(|r| (ratios[r], paper[e][m][r])).collect(),
            dashed: true,
        });
    }
    let path = results.join(format!("{env}-{}.svg", title.to_lowercase()));
    line_chart(
        &path,
        &format!("{env}: {title} test return"),
        "filter ratio",
        "test return per agent",
        &series,
    )
    .map_err(|e| DataError::new(&path, e))?;
    Ok(path)
}

/// What [`write`] produced.
#[derive(Clone, Debug)]
pub struct Written {
    pub tables: PathBuf,
    pub plots: Vec<PathBuf>,
}

/// Reads `results` and writes `results/tables.md` (with `note` as its first line of
/// context) and the plots.
pub fn write(results: &Path, note: Option<&str>) -> Result<Written, DataError> {
    if !results.is_dir() {
        return Err(DataError::new(
            results,
            "no results directory here (run `make quick` first)",
        ));
    }
    let bc = read_grid(results, "bc.json")?;
    let bc_sample = read_grid(results, "bc-sample.json")?;
    let vdn = read_grid(results, "vdn.json")?;
    let mut out = String::from("# Results: the paper's Tables 2–7, reproduced\n\n");
    if let Some(note) = note {
        let _ = writeln!(out, "{note}\n");
    }
    out.push_str(
        "Each cell: our test return per agent (mean over fresh episodes, `mpeds eval`), the \
         paper's in brackets. Δ is the change from keeping all data (1.0) to the best 40 %. \
         IL = behaviour cloning on the data filtered by the learned reward (greedy; sampled \
         actions in the last table per env); VDN = offline VDN fine-tuned on the learned \
         reward with that IL model as the KL reference and as its action support (BCQ). \
         Written by `mpeds report`.\n\n",
    );
    let mut plots = Vec::new();
    for (e, (env, name)) in ENVS.iter().enumerate() {
        let _ = writeln!(out, "## {name}\n");
        table(
            &mut out,
            &format!("Table {}: IL agents (BC, greedy)", e + 2),
            &bc,
            Some(&PAPER_IL),
            e,
        );
        table(
            &mut out,
            &format!("Table {}: VDN agents with IL as reference", e + 5),
            &vdn,
            Some(&PAPER_VDN),
            e,
        );
        table(
            &mut out,
            "IL agents, sampled actions (the reference code's protocol)",
            &bc_sample,
            None,
            e,
        );
        let rm_rows = reward_model_rows(results, env)?;
        if !rm_rows.is_empty() {
            out.push_str("**Reward models (held-out episodes)**\n\n| dataset | pair accuracy | vs noiseless | Pearson | Spearman |\n|---|---|---|---|---|\n");
            for r in rm_rows {
                let _ = writeln!(out, "{r}");
            }
            out.push('\n');
        }
        for (g, paper, title) in [(&bc, &PAPER_IL, "BC"), (&vdn, &PAPER_VDN, "VDN")] {
            let path = plot(results, env, title, g, paper, e)?;
            let name = path
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            let _ = writeln!(out, "![{env} {title}]({name})");
            plots.push(path);
        }
        out.push('\n');
    }
    let tables = results.join("tables.md");
    atomic_write(&tables, out.as_bytes())?;
    Ok(Written { tables, plots })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_show_ours_then_the_papers() {
        assert_eq!(cell(Some(-10.94), Some(-11.0)), "-10.9 (-11.0)");
        assert_eq!(cell(None, Some(37.6)), "– (37.6)");
        assert_eq!(cell(Some(35.15), None), "35.1");
        assert_eq!(cell(None, None), "–");
    }

    #[test]
    fn a_table_has_a_row_per_mix_and_the_filtering_effect() {
        let mut g: Grid = [[[None; 4]; 3]; 3];
        g[1][0] = [Some(-20.0), Some(-15.0), None, Some(-12.5)];
        g[1][2][0] = Some(-11.0);
        let mut out = String::new();
        table(&mut out, "T", &g, Some(&PAPER_IL), 1);
        let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| ")).collect();
        assert_eq!(rows.len(), 4, "header + 3 mixes:\n{out}");
        assert_eq!(
            rows[1],
            "| Diversified | -20.0 (-23.6) | -15.0 (-17.7) | – (-13.0) | -12.5 (-11.7) | +7.5 |"
        );
        assert!(rows[2].starts_with("| Mix-Expert | – (-21.7)") && rows[2].ends_with("| – |"));
        assert!(rows[3].ends_with("| – |"), "no 0.4 cell, no Δ: {}", rows[3]);
    }

    #[test]
    fn grids_read_eval_output_and_name_a_bad_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("tag/mix-expert/0.8");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bc.json"), r#"{"return_mean": 31.25}"#).unwrap();
        let g = read_grid(tmp.path(), "bc.json").unwrap();
        assert_eq!(g[2][1][1], Some(31.25));
        let filled = g.iter().flatten().flatten().filter(|c| c.is_some()).count();
        assert_eq!(filled, 1);
        std::fs::write(dir.join("vdn.json"), r#"{"mean": 1}"#).unwrap();
        let err = read_grid(tmp.path(), "vdn.json").unwrap_err().to_string();
        assert!(
            err.contains("vdn.json") && err.contains("return_mean"),
            "{err}"
        );
    }
}
