//! `mpeds report`: the experiment's eval results as the paper's Tables 2–7, with plots.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args as ClapArgs;

use mpeds::plot::{line_chart, Series};

/// Collect an experiment's results into tables.md and SVG plots (what `make quick` and `make paper` end with).
///
/// Reads RESULTS/<env>/<mix>/<ratio>/{bc,bc-sample,vdn}.json (the output of
/// `mpeds eval --json`) and RESULTS/<env>/<mix>/rm.json (a reward model's card.json),
/// for env in spread, reference, tag; mix in diversified, mix-expert,
/// pure-expert; ratio in 1.0, 0.8, 0.6, 0.4. Missing cells are shown as "–". Writes
/// RESULTS/tables.md — the paper's Tables 2–7 layout, our number with the paper's
/// beside it — and RESULTS/<env>-bc.svg, RESULTS/<env>-vdn.svg (return against the
/// filter ratio; the paper's numbers dashed).
///
/// Example: mpeds report results/quick
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// The results directory.
    results: PathBuf,
    /// A line of context for the top of tables.md (profile, wall time, ...).
    #[arg(long)]
    note: Option<String>,
}

const ENVS: [(&str, &str); 3] = [
    ("spread", "Simple Spread"),
    ("reference", "Simple Reference"),
    ("tag", "Simple Tag"),
];
const MIXES: [(&str, &str); 3] = [
    ("diversified", "Diversified"),
    ("mix-expert", "Mix-Expert"),
    ("pure-expert", "Pure-Expert"),
];
const RATIOS: [&str; 4] = ["1.0", "0.8", "0.6", "0.4"];

/// The paper's Tables 2–4 (IL) and 5–7 (VDN with IL as reference), [env][mix][ratio].
/// The tag tables are garbled in the paper's text (the 0.4 column is printed after the
/// Diversified row); the 0.4 column here is that run of three numbers in row order.
const PAPER_IL: [[[f64; 4]; 3]; 3] = [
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
const PAPER_VDN: [[[f64; 4]; 3]; 3] = [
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

/// `[env][mix][ratio]` return means of one kind of result file.
type Grid = [[[Option<f64>; 4]; 3]; 3];

fn read_json(path: &Path) -> anyhow::Result<Option<serde_json::Value>> {
    match std::fs::read(path) {
        Ok(bytes) => {
            Ok(Some(serde_json::from_slice(&bytes).with_context(|| {
                format!("{}: not valid JSON", path.display())
            })?))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("{}: cannot read", path.display())),
    }
}

fn grid(results: &Path, file: &str) -> anyhow::Result<Grid> {
    let mut g: Grid = [[[None; 4]; 3]; 3];
    for (e, (env, _)) in ENVS.iter().enumerate() {
        for (m, (mix, _)) in MIXES.iter().enumerate() {
            for (r, ratio) in RATIOS.iter().enumerate() {
                let path = results.join(env).join(mix).join(ratio).join(file);
                if let Some(v) = read_json(&path)? {
                    let mean = v["return_mean"].as_f64().with_context(|| {
                        format!(
                            "{}: no return_mean (not `mpeds eval --json` output?)",
                            path.display()
                        )
                    })?;
                    g[e][m][r] = Some(mean);
                }
            }
        }
    }
    Ok(g)
}

fn cell(ours: Option<f64>, paper: Option<f64>) -> String {
    let ours = ours.map_or("–".to_string(), |v| format!("{v:.1}"));
    match paper {
        Some(p) => format!("{ours} ({p:.1})"),
        None => ours,
    }
}

fn table(out: &mut String, title: &str, g: &Grid, paper: Option<&[[[f64; 4]; 3]; 3]>, e: usize) {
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

fn plot(
    results: &Path,
    env: &str,
    title: &str,
    g: &Grid,
    paper: &[[[f64; 4]; 3]; 3],
    e: usize,
) -> anyhow::Result<PathBuf> {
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
    .map_err(anyhow::Error::msg)?;
    Ok(path)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = &args.results;
    if !dir.is_dir() {
        anyhow::bail!(
            "{}: no results directory here (run `make quick` first)",
            dir.display()
        );
    }
    let bc = grid(dir, "bc.json")?;
    let bc_sample = grid(dir, "bc-sample.json")?;
    let vdn = grid(dir, "vdn.json")?;
    let mut out = String::from("# Results: the paper's Tables 2–7, reproduced\n\n");
    if let Some(note) = &args.note {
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
        // reward models
        let mut rm_rows = Vec::new();
        for (mix, label) in MIXES {
            let path = dir.join(env).join(mix).join("rm.json");
            if let Some(v) = read_json(&path)? {
                let m = &v["metrics"];
                let f = |k: &str| m[k].as_f64().map_or("–".to_string(), |x| format!("{x:.3}"));
                rm_rows.push(format!(
                    "| {label} | {} | {} | {} | {} |",
                    f("val_pair_accuracy"),
                    f("val_true_order_accuracy"),
                    f("val_pearson"),
                    f("val_spearman")
                ));
            }
        }
        if !rm_rows.is_empty() {
            out.push_str("**Reward models (held-out episodes)**\n\n| dataset | pair accuracy | vs noiseless | Pearson | Spearman |\n|---|---|---|---|---|\n");
            for r in rm_rows {
                let _ = writeln!(out, "{r}");
            }
            out.push('\n');
        }
        for (g, paper, title) in [(&bc, &PAPER_IL, "BC"), (&vdn, &PAPER_VDN, "VDN")] {
            let path = plot(dir, env, title, g, paper, e)?;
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
    let path = dir.join("tables.md");
    mpeds::data::atomic_write(&path, out.as_bytes())?;
    println!("wrote {} and {} plots", path.display(), plots.len());
    Ok(())
}
