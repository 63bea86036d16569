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
//! [`write_active`] is `make active`'s table instead: held-out Spearman and filtered-BC
//! return against the labels used, per label-selection strategy.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::data::{atomic_write, DataError};
use crate::plot::{band_chart_svg, line_chart, Line, Series};
use crate::rng::Rng;
use crate::stats::{iqm, mean_ci95, paired_differences, stratified_bootstrap_ci, MeanCi};

/// An env of the report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Env {
    /// Its directory in a results directory, and cells.csv's `env`.
    pub dir: &'static str,
    /// The title of its section.
    pub name: &'static str,
    /// The env of the paper it is compared with: an index into [`PaperGrid`].
    pub paper: usize,
    /// The bootstrap stream of its IQM in the aggregate: fixed per env, so that
    /// tag-paper's coming left the other envs' intervals the same bytes.
    pub stream: u64,
}

/// The envs of the tables, in order. tag-paper and tag both play the paper's Simple
/// Tag, tag-paper against the paper's own prey and tag against a scripted evader.
pub const ENVS: [Env; 4] = [
    Env {
        dir: "spread",
        name: "Simple Spread",
        paper: 0,
        stream: 1,
    },
    Env {
        dir: "reference",
        name: "Simple Reference",
        paper: 1,
        stream: 2,
    },
    Env {
        dir: "tag-paper",
        name: "Simple Tag (the paper's prey)",
        paper: 2,
        stream: 6,
    },
    Env {
        dir: "tag",
        name: "Simple Tag (scripted evader)",
        paper: 2,
        stream: 3,
    },
];
/// [`ENVS`]' tag-paper: the tag that counts against the paper when it has results,
/// since the paper's tag tables were measured against its prey.
const TAG_PAPER: usize = 2;
/// [`ENVS`]' tag: counts against the paper while tag-paper has no results, and is a
/// second set beside it once tag-paper has.
const TAG: usize = 3;
/// The mixes (Table 1), in row order.
pub const MIXES: [(&str, &str); 3] = [
    ("diversified", "Diversified"),
    ("mix-expert", "Mix-Expert"),
    ("pure-expert", "Pure-Expert"),
];
/// The filter ratios, in column order.
pub const RATIOS: [&str; 4] = ["1.0", "0.8", "0.6", "0.4"];
/// The agents of a cell, in cells.csv's order: their result files are `<agent>.json`.
pub const AGENTS: [&str; 3] = ["bc", "bc-sample", "vdn"];

/// `[env][mix][ratio]` of the paper's three envs (spread, reference, tag), mixes in
/// the order of [`MIXES`], ratios of [`RATIOS`].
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

/// The paper's grid of an agent (bc-sample has none: the paper reports greedy IL).
pub fn paper_of(agent: &str) -> Option<&'static PaperGrid> {
    match agent {
        "bc" => Some(&PAPER_IL),
        "vdn" => Some(&PAPER_VDN),
        _ => None,
    }
}

/// One cell's results: (seed, value) for every seed with a file, by seed.
pub type Seeds = Vec<(u64, f64)>;

/// `[env][mix][ratio]` seeds of one kind of result file, in the order of [`ENVS`],
/// [`MIXES`], [`RATIOS`]; empty where missing.
pub type Grid = [[[Seeds; 4]; 3]; 4];

/// The header of cells.csv.
pub const CELLS_HEADER: &str = "env,mix,ratio,agent,mean,ci_low,ci_high,seeds,paper";
/// The header of aggregate.csv.
pub const AGGREGATE_HEADER: &str = "what,env,value,ci_low,ci_high,cells";
/// Resamples of the aggregate's bootstrap intervals (rliable's default is 2000 too).
pub const BOOTSTRAP_RESAMPLES: usize = 2000;
/// Fixed so that a report is the same bytes every time it is written.
const BOOTSTRAP_SEED: u64 = 2021;
/// The bootstrap streams of the aggregate: each statistic its own (the IQMs: 0 over
/// all envs, then [`Env::stream`]), so that adding one leaves the others' bytes alone.
const PROB_IMPROVEMENT_STREAM: u64 = 4;
const BC_DELTA_STREAM: u64 = 5;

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

/// The `seed-<k>` directories in `dir`, by k (none when `dir` does not exist). Other
/// entries are not ours to judge; a `seed-` name that is not a seed is a mistake.
fn seed_dirs(dir: &Path) -> Result<Vec<(u64, PathBuf)>, DataError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(DataError::new(dir, format!("cannot read: {e}"))),
    };
    let mut seeds = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DataError::new(dir, format!("cannot read: {e}")))?;
        let name = entry.file_name();
        let Some(suffix) = name.to_str().and_then(|n| n.strip_prefix("seed-")) else {
            continue;
        };
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        // Digits only: u64's parser would take "+1" as well.
        let k = Some(suffix)
            .filter(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| {
                DataError::new(
                    &path,
                    "not a seed directory: the name must be seed-<k>, k a non-negative integer",
                )
            })?;
        seeds.push((k, path));
    }
    seeds.sort();
    if let Some(w) = seeds.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(DataError::new(
            &w[1].1,
            format!(
                "a second directory for seed {} (beside {})",
                w[0].0,
                w[0].1.display()
            ),
        ));
    }
    Ok(seeds)
}

/// (seed, path, JSON) of `file` for every seed of the cell directory `dir` that has
/// it: `dir/seed-<k>/file`, or `dir/file` as seed 0 where `dir` has no seed
/// directories (the one-seed layout).
fn read_seeds(dir: &Path, file: &str) -> Result<Vec<(u64, PathBuf, serde_json::Value)>, DataError> {
    let seeds = seed_dirs(dir)?;
    let paths: Vec<(u64, PathBuf)> = if seeds.is_empty() {
        vec![(0, dir.join(file))]
    } else {
        seeds.into_iter().map(|(k, d)| (k, d.join(file))).collect()
    };
    let mut out = Vec::new();
    for (k, path) in paths {
        if let Some(v) = read_json(&path)? {
            out.push((k, path, v));
        }
    }
    Ok(out)
}

/// The `return_mean` of a `mpeds eval --json` output read from `path`.
fn return_mean(path: &Path, v: &serde_json::Value) -> Result<f64, DataError> {
    v["return_mean"]
        .as_f64()
        .ok_or_else(|| DataError::new(path, "no return_mean (not `mpeds eval --json` output?)"))
}

/// Every seed's `return_mean` of `<env>/<mix>/<ratio>/[seed-<k>/]<file>` under `results`.
pub fn read_grid(results: &Path, file: &str) -> Result<Grid, DataError> {
    let mut g = Grid::default();
    for (e, env) in ENVS.iter().enumerate() {
        for (m, (mix, _)) in MIXES.iter().enumerate() {
            for (r, ratio) in RATIOS.iter().enumerate() {
                let dir = results.join(env.dir).join(mix).join(ratio);
                for (k, path, v) in read_seeds(&dir, file)? {
                    g[e][m][r].push((k, return_mean(&path, &v)?));
                }
            }
        }
    }
    Ok(g)
}

/// Mean and 95 % Student-t interval over a cell's seeds; `None` without seeds.
pub fn summary(seeds: &[(u64, f64)]) -> Option<MeanCi> {
    let values: Vec<f64> = seeds.iter().map(|s| s.1).collect();
    mean_ci95(&values)
}

/// The Δ 1.0 → 0.4 of a row: R(0.4, k) − R(1.0, k) for every seed k at both ratios,
/// summarised like a cell.
pub fn delta(row: &[Seeds; 4]) -> Option<MeanCi> {
    mean_ci95(&paired_differences(&row[0], &row[3]))
}

/// `mean ± half-width` at `d` decimals, the mean alone for one seed; `sign` forces a
/// leading + on the mean.
fn mean_pm(ci: &MeanCi, d: usize, sign: bool) -> String {
    let mean = if sign {
        format!("{:+.d$}", ci.mean)
    } else {
        format!("{:.d$}", ci.mean)
    };
    match ci.half_width {
        Some(h) => format!("{mean} ± {h:.d$}"),
        None => mean,
    }
}

/// Our mean over seeds ± its interval's half-width (one decimal), the paper's in
/// brackets: `-20.1 ± 0.8 (-11.9)`; one seed: `-20.1 (-11.9)`; none: `– (-11.9)`.
pub fn cell(ours: Option<&MeanCi>, paper: Option<f64>) -> String {
    let ours = ours.map_or("–".to_string(), |c| mean_pm(c, 1, false));
    match paper {
        Some(p) => format!("{ours} ({p:.1})"),
        None => ours,
    }
}

/// One table of env `e` (of [`ENVS`]): a row per mix, a column per ratio, and Δ 1.0 → 0.4.
pub fn table(out: &mut String, title: &str, g: &Grid, paper: Option<&PaperGrid>, e: usize) {
    let p_env = ENVS[e].paper;
    let _ = writeln!(out, "**{title}**\n");
    let _ = writeln!(out, "| filter ratio | 1.0 | 0.8 | 0.6 | 0.4 | Δ 1.0→0.4 |");
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for (m, (_, mix)) in MIXES.iter().enumerate() {
        let cells: Vec<String> = (0..4)
            .map(|r| cell(summary(&g[e][m][r]).as_ref(), paper.map(|p| p[p_env][m][r])))
            .collect();
        let delta = delta(&g[e][m]).map_or("–".to_string(), |d| mean_pm(&d, 1, true));
        let _ = writeln!(out, "| {mix} | {} | {delta} |", cells.join(" | "));
    }
    let _ = writeln!(out);
}

/// The held-out metrics of env `env`'s reward models (mean over seeds, ± the
/// interval's half-width with two or more), one row per mix that has a card.
fn reward_model_rows(results: &Path, env: &str) -> Result<Vec<String>, DataError> {
    let mut rows = Vec::new();
    for (mix, label) in MIXES {
        let cards = read_seeds(&results.join(env).join(mix), "rm.json")?;
        if cards.is_empty() {
            continue;
        }
        let f = |k: &str| {
            let values: Vec<f64> = cards
                .iter()
                .filter_map(|(_, _, v)| v["metrics"][k].as_f64())
                .collect();
            mean_ci95(&values).map_or("–".to_string(), |c| mean_pm(&c, 3, false))
        };
        rows.push(format!(
            "| {label} | {} | {} | {} | {} | {} |",
            f("val_pair_accuracy"),
            f("val_true_order_accuracy"),
            f("val_pearson"),
            f("val_spearman"),
            cards.len()
        ));
    }
    Ok(rows)
}

/// The normalisation anchors of an env: the `return_mean` of the uniform-random
/// policy and of the shipped expert.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchors {
    pub random: f64,
    pub expert: f64,
}

/// `<env>/anchors/<which>.json`'s return_mean, `None` when the file is missing.
fn read_anchor(results: &Path, env: &str, which: &str) -> Result<Option<f64>, DataError> {
    let path = results
        .join(env)
        .join("anchors")
        .join(format!("{which}.json"));
    read_json(&path)?
        .map(|v| return_mean(&path, &v))
        .transpose()
}

/// "3 seeds", "1–3 seeds": how many seeds the cells with results have.
fn seeds_phrase(grids: &[&Grid]) -> String {
    let ns: Vec<usize> = grids
        .iter()
        .flat_map(|g| g.iter().flatten().flatten())
        .map(Vec::len)
        .filter(|&n| n > 0)
        .collect();
    match (ns.iter().min(), ns.iter().max()) {
        (Some(1), Some(1)) => "1 seed".into(),
        (Some(a), Some(b)) if a == b => format!("{a} seeds"),
        (Some(a), Some(b)) => format!("{a}–{b} seeds"),
        _ => "no results yet".into(),
    }
}

/// `x` as tables.md shows it (one decimal), back as a number: "matches" means the
/// same printed number.
fn shown(x: f64) -> f64 {
    format!("{x:.1}").parse().unwrap_or(x)
}

/// Which envs a report shows and which of them count against the paper.
#[derive(Clone, Copy, Debug, PartialEq)]
struct EnvSets {
    shown: [bool; ENVS.len()],
    /// The tag that counts: [`TAG_PAPER`] or [`TAG`].
    tag: usize,
}

impl EnvSets {
    /// tag-paper counts when it has results, tag otherwise. An env that counts is
    /// shown without results too (the paper's numbers are there before ours); any
    /// other only with results.
    fn new(has_results: [bool; ENVS.len()]) -> Self {
        let tag = if has_results[TAG_PAPER] {
            TAG_PAPER
        } else {
            TAG
        };
        let mut sets = EnvSets {
            shown: has_results,
            tag,
        };
        sets.shown = std::array::from_fn(|e| has_results[e] || sets.counts(e));
        sets
    }

    /// Whether env `e`'s cells are among the paper's 72 (counted against the paper).
    fn counts(&self, e: usize) -> bool {
        ENVS[e].paper != ENVS[TAG].paper || e == self.tag
    }

    /// The shown envs, in table order.
    fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..ENVS.len()).filter(|&e| self.shown[e])
    }

    /// The title of env `e`: tag alone is the paper's Simple Tag, as reports said
    /// before tag-paper.
    fn title(&self, e: usize) -> &'static str {
        if e == TAG && self.tag == TAG {
            "Simple Tag"
        } else {
            ENVS[e].name
        }
    }
}

/// Our BC and VDN cells with results in the envs `envs` against the paper's.
#[derive(Default)]
struct Comparison {
    /// Cells with results.
    with: usize,
    /// Cells with two or more seeds (an interval).
    multi: usize,
    /// Cells whose mean matches or beats the paper's.
    matched: usize,
    /// Cells whose interval is above the paper's number.
    above: usize,
    /// Cells whose interval is below it.
    below: usize,
    /// A line for every cell whose mean is below the paper's.
    misses: Vec<String>,
}

fn compare(bc: &Grid, vdn: &Grid, envs: impl Fn(usize) -> bool) -> Comparison {
    let mut c = Comparison::default();
    for (e, env) in ENVS.iter().enumerate().filter(|(e, _)| envs(*e)) {
        for (m, (mix, _)) in MIXES.iter().enumerate() {
            for (r, ratio) in RATIOS.iter().enumerate() {
                for (agent, g, paper) in [("bc", bc, &PAPER_IL), ("vdn", vdn, &PAPER_VDN)] {
                    let Some(ci) = summary(&g[e][m][r]) else {
                        continue;
                    };
                    let p = paper[env.paper][m][r];
                    c.with += 1;
                    if shown(ci.mean) >= p {
                        c.matched += 1;
                    } else {
                        c.misses.push(format!(
                            "- {} / {mix} / {ratio} / {agent}: {} vs {p:.1}",
                            env.dir,
                            mean_pm(&ci, 1, false)
                        ));
                    }
                    if let (Some(lo), Some(hi)) = (ci.low(), ci.high()) {
                        c.multi += 1;
                        c.above += usize::from(lo > p);
                        c.below += usize::from(hi < p);
                    }
                }
            }
        }
    }
    c
}

/// The "Against the paper" section: our means and intervals against the paper's
/// numbers over its 72 cells, and a line for each shown env that does not count.
fn against_the_paper(out: &mut String, bc: &Grid, vdn: &Grid, envs: &EnvSets) {
    let Comparison {
        with,
        multi,
        matched,
        above,
        below,
        misses,
    } = compare(bc, vdn, |e| envs.counts(e));
    let tag = if envs.tag == TAG_PAPER {
        "; tag is tag-paper, against the paper's prey"
    } else {
        ""
    };
    let _ = writeln!(out, "## Against the paper\n");
    let _ = writeln!(
        out,
        "The paper's 72 cells (3 envs × 3 mixes × 4 ratios × BC and VDN; higher is better \
         in every env, tag included{tag}): {with} have results of ours, {multi} of them with \
         two or more seeds (an interval).\n"
    );
    let _ = writeln!(
        out,
        "- our mean matches or beats the paper's (both to one decimal): {matched} of {with}"
    );
    let _ = writeln!(
        out,
        "- the interval's lower bound is above the paper's (clearly better): {above} of {multi}"
    );
    let _ = writeln!(
        out,
        "- the interval's upper bound is below the paper's (clearly worse): {below} of {multi}\n"
    );
    if misses.is_empty() {
        let _ = writeln!(out, "No cell's mean is below the paper's.\n");
    } else {
        let _ = writeln!(
            out,
            "Cells whose mean is below the paper's (ours vs the paper's):\n"
        );
        for line in misses {
            let _ = writeln!(out, "{line}");
        }
        out.push('\n');
    }
    for e in envs.iter().filter(|&e| !envs.counts(e)) {
        let c = compare(bc, vdn, |x| x == e);
        let _ = writeln!(
            out,
            "{}, `{}`, is a second set, not counted against the paper (neither above nor \
             in the aggregate's all-envs rows): our mean matches or beats the paper's in {} of its \
             {} cells with results; the interval is above the paper's in {} and below it in {} \
             of {}.\n",
            envs.title(e),
            ENVS[e].dir,
            c.matched,
            c.with,
            c.above,
            c.below,
            c.multi
        );
    }
}

/// One line of aggregate.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct AggregateRow {
    pub what: &'static str,
    /// An env's directory name, or "all".
    pub env: &'static str,
    pub value: f64,
    pub ci: Option<(f64, f64)>,
    /// Cells (or, for `bc_delta`, (env, mix) rows) the number is over.
    pub cells: usize,
}

/// One of the 72 paper cells with results: normalised scores of its seeds, its raw
/// returns, and the paper's value raw and normalised.
struct ScoredCell {
    env: usize,
    scores: Vec<f64>,
    raw: Vec<f64>,
    paper: f64,
    paper_score: f64,
}

fn pooled_iqm(strata: &[Vec<f64>]) -> f64 {
    let pooled: Vec<f64> = strata.iter().flatten().copied().collect();
    iqm(&pooled)
}

fn mean_of_means(strata: &[Vec<f64>]) -> f64 {
    let means: Vec<f64> = strata
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.iter().sum::<f64>() / s.len() as f64)
        .collect();
    means.iter().sum::<f64>() / means.len() as f64
}

/// The rliable-style aggregate over the paper's 72 cells (the envs that count), with
/// an IQM row for every env with results: its section of tables.md and the rows of
/// aggregate.csv (none when it is skipped, the section says why).
fn aggregate(
    bc: &Grid,
    vdn: &Grid,
    anchors: &[(Option<f64>, Option<f64>); ENVS.len()],
    envs: &EnvSets,
) -> (String, Vec<AggregateRow>) {
    let mut out = String::from("## Aggregate (rliable)\n\n");
    let has_results = |e: usize| {
        [bc, vdn]
            .iter()
            .any(|g| g[e].iter().flatten().any(|s| !s.is_empty()))
    };
    let mut missing = Vec::new();
    let mut flat = Vec::new();
    let mut norm: [Option<Anchors>; ENVS.len()] = [None; ENVS.len()];
    for (e, Env { dir: env, .. }) in ENVS.iter().enumerate() {
        if !has_results(e) {
            continue;
        }
        match anchors[e] {
            (Some(random), Some(expert)) if expert > random => {
                norm[e] = Some(Anchors { random, expert })
            }
            (Some(_), Some(_)) => flat.push(format!("`{env}/anchors/expert.json`")),
            (r, x) => {
                for (which, v) in [("random", r), ("expert", x)] {
                    if v.is_none() {
                        missing.push(format!("`{env}/anchors/{which}.json`"));
                    }
                }
            }
        }
    }
    let counted = |e: usize| envs.counts(e) && norm[e].is_some();
    if !missing.is_empty() || !flat.is_empty() || !(0..ENVS.len()).any(counted) {
        let why = if !missing.is_empty() {
            format!(
                "no anchors file {} (`mpeds eval --json` of the uniform-random policy and of \
                 the shipped expert, on the eval protocol of the cells)",
                missing.join(", ")
            )
        } else if !flat.is_empty() {
            format!(
                "the expert does not score above the random policy in {}: nothing to \
                 normalise by",
                flat.join(", ")
            )
        } else {
            "no BC or VDN results".to_string()
        };
        let _ = writeln!(out, "Skipped: {why}.\n");
        return (out, Vec::new());
    }
    let mut cells = Vec::new();
    for (e, a) in norm.iter().enumerate() {
        let Some(a) = a else { continue };
        let score = |x: f64| (x - a.random) / (a.expert - a.random);
        for m in 0..3 {
            for r in 0..4 {
                for (g, paper) in [(bc, &PAPER_IL), (vdn, &PAPER_VDN)] {
                    let raw: Vec<f64> = g[e][m][r].iter().map(|s| s.1).collect();
                    if raw.is_empty() {
                        continue;
                    }
                    cells.push(ScoredCell {
                        env: e,
                        scores: raw.iter().map(|&x| score(x)).collect(),
                        raw,
                        paper: paper[ENVS[e].paper][m][r],
                        paper_score: score(paper[ENVS[e].paper][m][r]),
                    });
                }
            }
        }
    }
    let interval = |value: f64, ci: (f64, f64)| format!("{value:.3} [{:.3}, {:.3}]", ci.0, ci.1);
    let _ = writeln!(
        out,
        "Scores normalised per env, s = (R − R_random) / (R_expert − R_random), with the \
         `return_mean` of `<env>/anchors/random.json` and `expert.json` (`mpeds eval --json` \
         of the uniform-random policy and of the shipped expert). IQM is the interquartile \
         mean of the pooled (cell, seed) scores of the BC and VDN cells (the mean of the \
         middle 50 %: scipy's trim_mean(0.25), as rliable, Agarwal et al. 2021); its 95 % \
         interval is a stratified bootstrap ({BOOTSTRAP_RESAMPLES} resamples, each drawing \
         every cell's seeds again with replacement; percentile interval; a fixed seed, so \
         the same bytes every run). The paper's IQM is over its values of the same cells \
         with the same anchors (one run per cell: no interval). These numbers are also in \
         aggregate.csv (columns {AGGREGATE_HEADER}).\n"
    );
    let _ = writeln!(
        out,
        "| scope | cells | R_random | R_expert | IQM ours [95 % CI] | IQM paper |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    let scopes = std::iter::once((None, "all", 0)).chain(
        ENVS.iter()
            .enumerate()
            .map(|(e, env)| (Some(e), env.dir, env.stream)),
    );
    for (scope, env, stream) in scopes {
        let these: Vec<&ScoredCell> = cells
            .iter()
            .filter(|c| scope.map_or(envs.counts(c.env), |e| c.env == e))
            .collect();
        if these.is_empty() {
            continue;
        }
        let strata: Vec<Vec<f64>> = these.iter().map(|c| c.scores.clone()).collect();
        let mut rng = Rng::stream(BOOTSTRAP_SEED, stream);
        let ours = pooled_iqm(&strata);
        let ci = stratified_bootstrap_ci(&strata, BOOTSTRAP_RESAMPLES, &mut rng, pooled_iqm);
        let paper: Vec<f64> = these.iter().map(|c| c.paper_score).collect();
        let paper = iqm(&paper);
        let (label, random, expert) = match (scope, scope.and_then(|e| norm[e])) {
            (Some(e), Some(a)) => (
                envs.title(e),
                format!("{:.1}", a.random),
                format!("{:.1}", a.expert),
            ),
            _ => ("all envs", String::new(), String::new()),
        };
        let _ = writeln!(
            out,
            "| {label} | {} | {random} | {expert} | {} | {paper:.3} |",
            these.len(),
            interval(ours, ci)
        );
        rows.push(AggregateRow {
            what: "iqm_ours",
            env,
            value: ours,
            ci: Some(ci),
            cells: these.len(),
        });
        rows.push(AggregateRow {
            what: "iqm_paper",
            env,
            value: paper,
            ci: None,
            cells: these.len(),
        });
    }
    out.push('\n');
    // rliable's probability of improvement against a single run per task: the share
    // of our seeds above the paper's value (ties half), averaged over cells.
    let wins: Vec<Vec<f64>> = cells
        .iter()
        .filter(|c| envs.counts(c.env))
        .map(|c| {
            c.raw
                .iter()
                .map(|&x| match x.partial_cmp(&c.paper) {
                    Some(std::cmp::Ordering::Greater) => 1.0,
                    Some(std::cmp::Ordering::Equal) => 0.5,
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    let mut rng = Rng::stream(BOOTSTRAP_SEED, PROB_IMPROVEMENT_STREAM);
    let value = mean_of_means(&wins);
    let ci = stratified_bootstrap_ci(&wins, BOOTSTRAP_RESAMPLES, &mut rng, mean_of_means);
    let _ = writeln!(
        out,
        "P(ours > paper): per cell the share of our seeds above the paper's value, averaged \
         over the {} cells: {}.\n",
        wins.len(),
        interval(value, ci)
    );
    rows.push(AggregateRow {
        what: "prob_improvement",
        env: "all",
        value,
        ci: Some(ci),
        cells: wins.len(),
    });
    // The filtering effect in expert-random units (the random offset cancels).
    let deltas: Vec<Vec<f64>> = (0..ENVS.len())
        .filter(|&e| envs.counts(e))
        .flat_map(|e| (0..3).map(move |m| (e, m)))
        .filter_map(|(e, m)| {
            let a = norm[e]?;
            let d = paired_differences(&bc[e][m][0], &bc[e][m][3]);
            (!d.is_empty()).then(|| d.iter().map(|x| x / (a.expert - a.random)).collect())
        })
        .collect();
    if !deltas.is_empty() {
        let mut rng = Rng::stream(BOOTSTRAP_SEED, BC_DELTA_STREAM);
        let value = mean_of_means(&deltas);
        let (lo, hi) =
            stratified_bootstrap_ci(&deltas, BOOTSTRAP_RESAMPLES, &mut rng, mean_of_means);
        let _ = writeln!(
            out,
            "The filtering effect, BC's Δ 1.0→0.4 paired by seed in normalised units, mean \
             over the {} (env, mix) rows: {value:+.3} [{lo:+.3}, {hi:+.3}].\n",
            deltas.len()
        );
        rows.push(AggregateRow {
            what: "bc_delta",
            env: "all",
            value,
            ci: Some((lo, hi)),
            cells: deltas.len(),
        });
    }
    (out, rows)
}

/// aggregate.csv's text.
fn aggregate_csv(rows: &[AggregateRow]) -> String {
    let mut csv = format!("{AGGREGATE_HEADER}\n");
    for r in rows {
        let (lo, hi) = r.ci.map_or((String::new(), String::new()), |(lo, hi)| {
            (format!("{lo}"), format!("{hi}"))
        });
        let _ = writeln!(
            csv,
            "{},{},{},{lo},{hi},{}",
            r.what, r.env, r.value, r.cells
        );
    }
    csv
}

/// cells.csv's text: a row per (env, mix, ratio, agent) with at least one seed.
fn cells_csv(grids: &[&Grid; 3]) -> String {
    let mut csv = format!("{CELLS_HEADER}\n");
    for (e, env) in ENVS.iter().enumerate() {
        for (m, (mix, _)) in MIXES.iter().enumerate() {
            for (r, ratio) in RATIOS.iter().enumerate() {
                for (agent, g) in AGENTS.iter().zip(grids) {
                    let Some(ci) = summary(&g[e][m][r]) else {
                        continue;
                    };
                    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
                    let _ = writeln!(
                        csv,
                        "{},{mix},{ratio},{agent},{},{},{},{},{}",
                        env.dir,
                        ci.mean,
                        opt(ci.low()),
                        opt(ci.high()),
                        ci.n,
                        opt(paper_of(agent).map(|p| p[env.paper][m][r]))
                    );
                }
            }
        }
    }
    csv
}

/// Return against the filter ratio for each mix in one colour: ours solid with its
/// interval band, the paper's dashed: `results/<env>-<title>.svg`, env `e` of [`ENVS`].
fn plot(
    results: &Path,
    title: &str,
    g: &Grid,
    paper: &PaperGrid,
    e: usize,
) -> Result<PathBuf, DataError> {
    let env = ENVS[e].dir;
    let ratios: Vec<f64> = RATIOS
        .iter()
        .map(|r| r.parse().unwrap_or(f64::NAN))
        .collect();
    let mut lines = Vec::new();
    for (m, (_, mix)) in MIXES.iter().enumerate() {
        let cis: Vec<(f64, MeanCi)> = (0..4)
            .filter_map(|r| summary(&g[e][m][r]).map(|c| (ratios[r], c)))
            .collect();
        lines.push(Line {
            name: format!("{mix} (mpeds)"),
            points: cis.iter().map(|(x, c)| (*x, c.mean)).collect(),
            colour: m,
            dashed: false,
            markers: true,
            band: cis
                .iter()
                .map(|(x, c)| {
                    (
                        *x,
                        c.low().unwrap_or(f64::NAN),
                        c.high().unwrap_or(f64::NAN),
                    )
                })
                .collect(),
        });
        lines.push(Line {
            name: format!("{mix} (paper)"),
            points: (0..4)
                .map(|r| (ratios[r], paper[ENVS[e].paper][m][r]))
                .collect(),
            colour: m,
            dashed: true,
            markers: false,
            band: Vec::new(),
        });
    }
    let path = results.join(format!("{env}-{}.svg", title.to_lowercase()));
    let svg = band_chart_svg(
        &path,
        &format!("{env}: {title} test return"),
        "filter ratio",
        "test return per agent",
        &lines,
        "95 % CI over seeds",
    )
    .map_err(|e| DataError::new(&path, e))?;
    atomic_write(&path, svg.as_bytes())?;
    Ok(path)
}

/// What [`write`] produced.
#[derive(Clone, Debug)]
pub struct Written {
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
    let bc = read_grid(results, "bc.json")?;
    let bc_sample = read_grid(results, "bc-sample.json")?;
    let vdn = read_grid(results, "vdn.json")?;
    let mut rm_rows = Vec::new();
    let mut anchors = [(None, None); ENVS.len()];
    for (e, env) in ENVS.iter().enumerate() {
        rm_rows.push(reward_model_rows(results, env.dir)?);
        anchors[e] = (
            read_anchor(results, env.dir, "random")?,
            read_anchor(results, env.dir, "expert")?,
        );
    }
    let envs = EnvSets::new(std::array::from_fn(|e| {
        !rm_rows[e].is_empty()
            || [&bc, &bc_sample, &vdn]
                .iter()
                .any(|g| g[e].iter().flatten().any(|s| !s.is_empty()))
    }));
    let mut out = String::from("# Results: the paper's Tables 2–7, reproduced\n\n");
    if let Some(note) = note {
        let _ = writeln!(out, "{note}\n");
    }
    let _ = writeln!(
        out,
        "Each cell: our test return per agent (mean over fresh episodes, `mpeds eval`) as \
         the mean over training seeds ± the half-width of its 95 % Student-t interval over \
         seeds ({}; a cell with one seed shows its number alone), the paper's in brackets. \
         Δ is the change from keeping all data (1.0) to the best 40 %, paired by seed (the \
         mean and interval of each seed's difference). IL = behaviour cloning on the data \
         filtered by the learned reward (greedy; sampled actions in the last table per \
         env); VDN = offline VDN fine-tuned on the learned reward with that IL model as the \
         KL reference and as its action support (BCQ). Every cell is also in cells.csv \
         (columns {CELLS_HEADER}). Written by `mpeds report`.\n",
        seeds_phrase(&[&bc, &bc_sample, &vdn])
    );
    let mut plots = Vec::new();
    for e in envs.iter() {
        let (env, p) = (ENVS[e].dir, ENVS[e].paper);
        let _ = writeln!(out, "## {}\n", envs.title(e));
        table(
            &mut out,
            &format!("Table {}: IL agents (BC, greedy)", p + 2),
            &bc,
            Some(&PAPER_IL),
            e,
        );
        table(
            &mut out,
            &format!("Table {}: VDN agents with IL as reference", p + 5),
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
        if !rm_rows[e].is_empty() {
            out.push_str("**Reward models (held-out episodes)**\n\n| dataset | pair accuracy | vs noiseless | Pearson | Spearman | seeds |\n|---|---|---|---|---|---|\n");
            for r in &rm_rows[e] {
                let _ = writeln!(out, "{r}");
            }
            out.push('\n');
        }
        for (g, paper, title) in [(&bc, &PAPER_IL, "BC"), (&vdn, &PAPER_VDN, "VDN")] {
            let path = plot(results, title, g, paper, e)?;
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
    against_the_paper(&mut out, &bc, &vdn, &envs);
    let (section, rows) = aggregate(&bc, &vdn, &anchors, &envs);
    out.push_str(&section);
    atomic_write(
        &results.join("cells.csv"),
        cells_csv(&[&bc, &bc_sample, &vdn]).as_bytes(),
    )?;
    atomic_write(
        &results.join("aggregate.csv"),
        aggregate_csv(&rows).as_bytes(),
    )?;
    let tables = results.join("tables.md");
    let text = format!("{}\n", out.trim_end());
    atomic_write(&tables, text.as_bytes())?;
    Ok(Written { tables, plots })
}

// ================================================================================
// make active: labels chosen by ensemble disagreement against uniform ones
// ================================================================================

/// The strategies of `make active`, in column order.
pub const ACTIVE_STRATEGIES: [&str; 3] = ["uniform", "disagreement", "entropy"];

/// One round of an active-learning run: its reward model's held-out numbers and the
/// filtered BC's test return.
#[derive(Clone, Debug, PartialEq)]
pub struct ActiveRow {
    pub env: String,
    pub strategy: String,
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
    for env in ENVS.map(|e| e.dir) {
        for strategy in ACTIVE_STRATEGIES {
            let dir = results.join(env).join(strategy);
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
                let Some(rm) = read_json(&rm_path)? else {
                    continue;
                };
                let labels = rm["data"]["pairs"].as_u64().ok_or_else(|| {
                    DataError::new(&rm_path, "no data.pairs (not a reward model's card?)")
                })?;
                let m = &rm["metrics"];
                let bc = read_json(&at.join("bc.json"))?;
                let bc_f = |k: &str| bc.as_ref().and_then(|v| v[k].as_f64());
                rows.push(ActiveRow {
                    env: env.to_string(),
                    strategy: strategy.to_string(),
                    labels,
                    val_spearman: m["val_spearman"].as_f64(),
                    val_pearson: m["val_pearson"].as_f64(),
                    val_true_order_accuracy: m["val_true_order_accuracy"].as_f64(),
                    bc_return_mean: bc_f("return_mean"),
                    bc_return_std: bc_f("return_std"),
                });
            }
        }
    }
    Ok(rows)
}

/// The fewest labels at which `strategy` reaches `target` Spearman in `rows` of one env.
fn labels_to_reach(rows: &[&ActiveRow], strategy: &str, target: f64) -> Option<u64> {
    rows.iter()
        .filter(|r| r.strategy == strategy && r.val_spearman.is_some_and(|s| s >= target))
        .map(|r| r.labels)
        .min()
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
    let opt = |x: Option<f64>, d: usize| x.map_or("–".to_string(), |v| format!("{v:.d$}"));
    let csv_opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let mut csv = String::from(
        "env,strategy,labels,val_spearman,val_pearson,val_true_order_accuracy,bc_return_mean,bc_return_std\n",
    );
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            r.env,
            r.strategy,
            r.labels,
            csv_opt(r.val_spearman),
            csv_opt(r.val_pearson),
            csv_opt(r.val_true_order_accuracy),
            csv_opt(r.bc_return_mean),
            csv_opt(r.bc_return_std)
        );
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
    let mut plots = Vec::new();
    let mut spearman_series = Vec::new();
    let sets = EnvSets::new(std::array::from_fn(|e| {
        rows.iter().any(|r| r.env == ENVS[e].dir)
    }));
    for (e, env) in ENVS.iter().enumerate() {
        let (env, name) = (env.dir, sets.title(e));
        let env_rows: Vec<&ActiveRow> = rows.iter().filter(|r| r.env == env).collect();
        if env_rows.is_empty() {
            continue;
        }
        let strategies: Vec<&str> = ACTIVE_STRATEGIES
            .iter()
            .copied()
            .filter(|s| env_rows.iter().any(|r| r.strategy == *s))
            .collect();
        let mut budgets: Vec<u64> = env_rows.iter().map(|r| r.labels).collect();
        budgets.sort_unstable();
        budgets.dedup();
        let _ = writeln!(out, "## {name}\n");
        let header: Vec<String> = ["Spearman", "vs noiseless", "BC return"]
            .iter()
            .flat_map(|m| strategies.iter().map(move |s| format!("{m}, {s}")))
            .collect();
        let _ = writeln!(out, "| labels | {} |", header.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(header.len()));
        for &b in &budgets {
            let find = |s: &str| env_rows.iter().find(|r| r.strategy == s && r.labels == b);
            let mut cells = Vec::new();
            for s in &strategies {
                cells.push(opt(find(s).and_then(|r| r.val_spearman), 3));
            }
            for s in &strategies {
                cells.push(opt(find(s).and_then(|r| r.val_true_order_accuracy), 3));
            }
            for s in &strategies {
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
        // The issue's target: reach uniform's full-budget Spearman with ≤ 50 % of its labels.
        let full = env_rows
            .iter()
            .filter(|r| r.strategy == "uniform")
            .max_by_key(|r| r.labels);
        if let Some(Some((full_labels, target))) =
            full.map(|r| r.val_spearman.map(|s| (r.labels, s)))
        {
            for s in strategies.iter().filter(|s| **s != "uniform") {
                let line = match labels_to_reach(&env_rows, s, target) {
                    Some(n) => format!(
                        "{s} reaches uniform's Spearman at {full_labels} labels ({target:.3}) with {n} labels ({:.0} % of them){}.",
                        100.0 * n as f64 / full_labels as f64,
                        if 2 * n <= full_labels { ": the target (≤ 50 %) is met" } else { ": not within 50 %" }
                    ),
                    None => format!(
                        "{s} does not reach uniform's Spearman at {full_labels} labels ({target:.3}) within its budget."
                    ),
                };
                let _ = writeln!(out, "{line}\n");
            }
        }
        for s in &strategies {
            spearman_series.push(Series {
                name: format!("{env} {s}"),
                points: env_rows
                    .iter()
                    .filter(|r| r.strategy == *s)
                    .filter_map(|r| r.val_spearman.map(|v| (r.labels as f64, v)))
                    .collect(),
                dashed: *s == "uniform",
            });
        }
        let bc_series: Vec<Series> = strategies
            .iter()
            .map(|s| Series {
                name: s.to_string(),
                points: env_rows
                    .iter()
                    .filter(|r| r.strategy == *s)
                    .filter_map(|r| r.bc_return_mean.map(|v| (r.labels as f64, v)))
                    .collect(),
                dashed: *s == "uniform",
            })
            .collect();
        let path = results.join(format!("{env}-bc.svg"));
        line_chart(
            &path,
            &format!("{env}: BC on the best 60 % by the learned reward"),
            "labelled pairs",
            "test return per agent",
            &bc_series,
        )
        .map_err(|e| DataError::new(&path, e))?;
        let _ = writeln!(out, "![{env} BC]({env}-bc.svg)\n");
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
    atomic_write(&results.join("active.csv"), csv.as_bytes())?;
    let tables = results.join("active.md");
    atomic_write(&tables, out.as_bytes())?;
    Ok(Written { tables, plots })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seeds(values: &[f64]) -> Seeds {
        values
            .iter()
            .enumerate()
            .map(|(k, &v)| (k as u64, v))
            .collect()
    }

    #[test]
    fn cells_show_ours_then_the_papers() {
        let one = summary(&seeds(&[-10.94]));
        assert_eq!(cell(one.as_ref(), Some(-11.0)), "-10.9 (-11.0)");
        assert_eq!(cell(None, Some(37.6)), "– (37.6)");
        assert_eq!(cell(summary(&seeds(&[35.15])).as_ref(), None), "35.1");
        assert_eq!(cell(None, None), "–");
        // 4.303 / √3 = 2.484
        let three = summary(&seeds(&[-20.0, -21.0, -22.0]));
        assert_eq!(cell(three.as_ref(), Some(-19.5)), "-21.0 ± 2.5 (-19.5)");
        assert_eq!(cell(three.as_ref(), None), "-21.0 ± 2.5");
    }

    #[test]
    fn a_table_has_a_row_per_mix_and_the_filtering_effect() {
        let mut g = Grid::default();
        g[1][0] = [
            seeds(&[-20.0]),
            seeds(&[-15.0]),
            Vec::new(),
            seeds(&[-12.5]),
        ];
        g[1][2][0] = seeds(&[-11.0]);
        // paired by seed: seeds 1 and 2 are at both ratios, 0 and 3 are not
        g[1][1][0] = vec![(0, -30.0), (1, -20.0), (2, -22.0)];
        g[1][1][3] = vec![(1, -10.0), (2, -11.0), (3, 50.0)];
        let mut out = String::new();
        table(&mut out, "T", &g, Some(&PAPER_IL), 1);
        let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| ")).collect();
        assert_eq!(rows.len(), 4, "header + 3 mixes:\n{out}");
        assert_eq!(
            rows[1],
            "| Diversified | -20.0 (-23.6) | -15.0 (-17.7) | – (-13.0) | -12.5 (-11.7) | +7.5 |"
        );
        // d = 10, 11: mean 10.5, s = √0.5, t(1) = 12.706: ± 12.706 · 0.5 = 6.4
        assert!(
            rows[2].ends_with("| +10.5 ± 6.4 |") && rows[2].contains("| -24.0 ± 13.1 (-21.7) |"),
            "{}",
            rows[2]
        );
        assert!(rows[3].ends_with("| – |"), "no 0.4 cell, no Δ: {}", rows[3]);
        let d = delta(&g[1][1]).unwrap();
        assert_eq!((d.n, d.mean), (2, 10.5));
        assert!((d.half_width.unwrap() - crate::stats::t_975(1) * 0.5).abs() < 1e-12);
    }

    fn put(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn grids_read_eval_output_and_name_a_bad_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("tag/mix-expert/0.8");
        put(&dir.join("bc.json"), r#"{"return_mean": 31.25}"#);
        let g = read_grid(tmp.path(), "bc.json").unwrap();
        assert_eq!(g[TAG][1][1], vec![(0, 31.25)], "one seed, the old layout");
        let filled = g
            .iter()
            .flatten()
            .flatten()
            .filter(|c| !c.is_empty())
            .count();
        assert_eq!(filled, 1);
        put(&dir.join("vdn.json"), r#"{"mean": 1}"#);
        let err = read_grid(tmp.path(), "vdn.json").unwrap_err().to_string();
        assert!(
            err.contains("vdn.json") && err.contains("return_mean"),
            "{err}"
        );
    }

    #[test]
    fn seed_directories_are_the_seeds_of_a_cell() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("spread/diversified/1.0");
        for (k, v) in [(10, -22.0), (2, -21.0), (0, -20.0)] {
            put(
                &dir.join(format!("seed-{k}/bc.json")),
                &format!(r#"{{"return_mean": {v}}}"#),
            );
        }
        // no bc.json in seed 5; a file beside the seed dirs and other entries do not count
        std::fs::create_dir_all(dir.join("seed-5")).unwrap();
        put(&dir.join("bc.json"), r#"{"return_mean": 99}"#);
        put(&dir.join("notes/bc.json"), r#"{"return_mean": 98}"#);
        put(&dir.join("seed-file"), "a file, not a seed directory");
        let g = read_grid(tmp.path(), "bc.json").unwrap();
        assert_eq!(g[0][0][0], vec![(0, -20.0), (2, -21.0), (10, -22.0)]);
        let ci = summary(&g[0][0][0]).unwrap();
        assert_eq!((ci.n, ci.mean), (3, -21.0));

        std::fs::create_dir_all(dir.join("seed-01")).unwrap();
        put(&dir.join("seed-01/bc.json"), r#"{"return_mean": 1}"#);
        std::fs::create_dir_all(dir.join("seed-1")).unwrap();
        let err = read_grid(tmp.path(), "bc.json").unwrap_err().to_string();
        assert!(err.contains("seed-1") && err.contains("seed 1"), "{err}");
        std::fs::remove_dir_all(dir.join("seed-01")).unwrap();

        for bad in ["seed-x", "seed-", "seed-+3", "seed--1"] {
            std::fs::create_dir_all(dir.join(bad)).unwrap();
            let err = read_grid(tmp.path(), "bc.json").unwrap_err().to_string();
            assert!(
                err.contains(&format!("1.0/{bad}")) && err.contains("seed-<k>"),
                "{bad}: {err}"
            );
            assert_eq!(err.lines().count(), 1);
            std::fs::remove_dir(dir.join(bad)).unwrap();
        }
    }

    #[test]
    fn cells_csv_has_a_row_per_cell_with_results() {
        let mut bc = Grid::default();
        let mut sample = Grid::default();
        let vdn = Grid::default();
        bc[0][0][0] = seeds(&[-20.0, -21.0, -22.0]);
        sample[0][0][0] = seeds(&[-20.5]);
        bc[TAG][2][3] = seeds(&[36.0, 37.0]);
        let csv = cells_csv(&[&bc, &sample, &vdn]);
        let h = crate::stats::t_975(2) / 3f64.sqrt();
        let h2 = crate::stats::t_975(1) * 0.5;
        assert_eq!(
            csv,
            format!(
                "{CELLS_HEADER}\n\
                 spread,diversified,1.0,bc,-21,{},{},3,-19.5\n\
                 spread,diversified,1.0,bc-sample,-20.5,,,1,\n\
                 tag,pure-expert,0.4,bc,36.5,{},{},2,36.3\n",
                -21.0 - h,
                -21.0 + h,
                36.5 - h2,
                36.5 + h2
            )
        );
    }

    #[test]
    fn the_aggregate_normalises_by_the_anchors() {
        let mut bc = Grid::default();
        let vdn = Grid::default();
        // anchors -30 and -10: scores 0.5, 0.45, 0.4 and 1.0, 0.9, 0.8, 0.7, 0.6
        bc[0][0][0] = seeds(&[-20.0, -21.0, -22.0]);
        bc[0][0][3] = seeds(&[-10.0, -12.0, -14.0, -16.0, -18.0]);
        let mut anchors = [(None, None); ENVS.len()];
        anchors[0] = (Some(-30.0), Some(-10.0));
        let tag_counts = EnvSets::new([false; ENVS.len()]);
        let (md, rows) = aggregate(&bc, &vdn, &anchors, &tag_counts);
        let find = |what: &str, env: &str| {
            rows.iter()
                .find(|r| r.what == what && r.env == env)
                .unwrap_or_else(|| panic!("{what} {env} in {rows:?}"))
                .clone()
        };
        // 8 pooled scores: 2 cut at each end, the mean of 0.5, 0.6, 0.7, 0.8
        let ours = find("iqm_ours", "all");
        assert!(
            (ours.value - 0.65).abs() < 1e-12 && ours.cells == 2,
            "{ours:?}"
        );
        let (lo, hi) = ours.ci.unwrap();
        assert!(
            (0.4..0.65).contains(&lo) && 0.65 < hi && hi <= 1.0,
            "{lo} {hi}"
        );
        assert_eq!(find("iqm_ours", "spread").value, ours.value);
        // the paper's -19.5 and -11.0: 0.525 and 0.95, nothing cut from two
        let paper = find("iqm_paper", "all");
        assert!((paper.value - 0.7375).abs() < 1e-12 && paper.ci.is_none());
        // seeds above the paper's: none of 3 at 1.0, 1 of 5 at 0.4
        assert!((find("prob_improvement", "all").value - 0.1).abs() < 1e-12);
        // Δ paired by seed 0–2: 10, 9, 8 over the span 20
        let d = find("bc_delta", "all");
        assert!((d.value - 0.45).abs() < 1e-12 && d.cells == 1, "{d:?}");
        assert!(rows.iter().all(|r| r.env != "tag"), "no results, no row");
        assert!(md.contains("| all envs | 2 |  |  | 0.650 ["), "{md}");
        assert!(
            md.contains("| Simple Spread | 2 | -30.0 | -10.0 | 0.650 ["),
            "{md}"
        );
        // the same bytes every time
        let again = aggregate(&bc, &vdn, &anchors, &tag_counts);
        assert_eq!(aggregate_csv(&rows), aggregate_csv(&again.1));
        assert_eq!(md, again.0);

        // results of tag, no anchors of tag: skipped, the files named
        let mut with_tag = bc.clone();
        with_tag[TAG][1][1] = seeds(&[30.0]);
        let (md, rows) = aggregate(&with_tag, &vdn, &anchors, &tag_counts);
        assert!(rows.is_empty());
        assert!(
            md.contains(
                "Skipped: no anchors file `tag/anchors/random.json`, `tag/anchors/expert.json`"
            ),
            "{md}"
        );
        anchors[TAG] = (Some(5.0), Some(5.0));
        let (md, rows) = aggregate(&with_tag, &vdn, &anchors, &tag_counts);
        assert!(
            rows.is_empty() && md.contains("`tag/anchors/expert.json`"),
            "{md}"
        );
        assert_eq!(aggregate_csv(&rows), format!("{AGGREGATE_HEADER}\n"));
    }

    #[test]
    fn the_seed_count_is_stated() {
        let mut g = Grid::default();
        assert_eq!(seeds_phrase(&[&g]), "no results yet");
        g[0][0][0] = seeds(&[1.0]);
        assert_eq!(seeds_phrase(&[&g]), "1 seed");
        g[0][0][1] = seeds(&[1.0, 2.0, 3.0]);
        assert_eq!(seeds_phrase(&[&g]), "1–3 seeds");
        g[0][0][0] = seeds(&[1.0, 2.0, 3.0]);
        assert_eq!(seeds_phrase(&[&g, &Grid::default()]), "3 seeds");
    }

    #[test]
    fn tag_paper_is_the_tag_that_counts_once_it_has_results() {
        assert_eq!((ENVS[TAG_PAPER].dir, ENVS[TAG].dir), ("tag-paper", "tag"));
        assert_eq!((ENVS[TAG_PAPER].paper, ENVS[TAG].paper), (2, 2));
        // the IQM streams: apart from each other and from all (0), prob_improvement and bc_delta
        let mut streams: Vec<u64> = ENVS.iter().map(|e| e.stream).collect();
        streams.extend([0, PROB_IMPROVEMENT_STREAM, BC_DELTA_STREAM]);
        streams.sort_unstable();
        streams.dedup();
        assert_eq!(streams.len(), ENVS.len() + 3);

        let before = EnvSets::new([false; ENVS.len()]);
        assert_eq!(before.tag, TAG);
        assert_eq!(before.iter().collect::<Vec<_>>(), [0, 1, TAG]);
        assert_eq!(before.title(TAG), "Simple Tag", "as before tag-paper");
        assert!((0..ENVS.len()).all(|e| before.counts(e) == (e != TAG_PAPER)));

        let both = EnvSets::new([false, false, true, true]);
        assert_eq!(both.tag, TAG_PAPER);
        assert_eq!(both.iter().count(), 4);
        assert!(!both.counts(TAG) && both.counts(TAG_PAPER) && both.counts(0));
        assert_eq!(both.title(TAG), "Simple Tag (scripted evader)");
        assert_eq!(both.title(TAG_PAPER), "Simple Tag (the paper's prey)");
        assert_eq!(both.title(0), "Simple Spread");

        // tag without results is not shown once tag-paper counts
        let alone = EnvSets::new([false, false, true, false]);
        assert_eq!(alone.iter().collect::<Vec<_>>(), [0, 1, TAG_PAPER]);
    }

    #[test]
    fn against_the_paper_counts_tag_paper_and_names_tag_a_second_set() {
        let mut bc = Grid::default();
        let vdn = Grid::default();
        bc[0][0][0] = seeds(&[-21.0, -21.1, -21.2]); // clearly below the paper's -19.5
        bc[TAG_PAPER][0][0] = seeds(&[30.0, 31.0, 32.0]); // above its 26.6
        bc[TAG][0][0] = seeds(&[20.0, 20.2]); // clearly below it
        bc[TAG][1][0] = seeds(&[40.0]); // above its 30.5, no interval
        let mut md = String::new();
        against_the_paper(&mut md, &bc, &vdn, &EnvSets::new([true, false, true, true]));
        assert!(
            md.contains("tag is tag-paper, against the paper's prey): 2 have results"),
            "{md}"
        );
        assert!(md.contains("matches or beats the paper's (both to one decimal): 1 of 2"));
        assert!(md.contains("(clearly better): 1 of 2") && md.contains("(clearly worse): 1 of 2"));
        assert!(!md.contains("- tag"), "tag's misses are not listed: {md}");
        assert!(
            md.contains(
                "Simple Tag (scripted evader), `tag`, is a second set, not counted against the \
                 paper (neither above nor in the aggregate's all-envs rows): our mean matches or \
                 beats the paper's in 1 of its 2 cells with results; the interval is above the \
                 paper's in 0 and below it in 1 of 1.\n"
            ),
            "{md}"
        );

        // without tag-paper's results tag counts, and the section reads as before it
        bc[TAG_PAPER] = Default::default();
        let mut md = String::new();
        against_the_paper(
            &mut md,
            &bc,
            &vdn,
            &EnvSets::new([true, false, false, true]),
        );
        assert!(
            md.contains("higher is better in every env, tag included): 3 have results"),
            "{md}"
        );
        assert!(
            md.contains("- tag / diversified / 1.0 / bc: 20.1 ± 1.3 vs 26.6"),
            "{md}"
        );
        assert!(
            !md.contains("second set") && !md.contains("tag-paper"),
            "{md}"
        );
    }

    #[test]
    fn the_aggregate_over_all_envs_leaves_tag_out_once_tag_paper_counts() {
        let mut bc = Grid::default();
        let vdn = Grid::default();
        bc[0][0][0] = seeds(&[-20.0, -21.0, -22.0]);
        bc[0][0][3] = seeds(&[-10.0, -12.0, -14.0, -16.0, -18.0]);
        bc[TAG_PAPER][0][0] = seeds(&[30.0, 32.0]);
        let mut anchors = [(None, None); ENVS.len()];
        anchors[0] = (Some(-30.0), Some(-10.0));
        anchors[TAG_PAPER] = (Some(0.0), Some(40.0));
        anchors[TAG] = (Some(0.0), Some(40.0));
        let both = EnvSets::new([true, false, true, true]);
        let (_, without_tag) = aggregate(&bc, &vdn, &anchors, &both);
        let mut with_tag = bc.clone();
        with_tag[TAG][0][0] = seeds(&[10.0, 12.0]);
        with_tag[TAG][0][3] = seeds(&[20.0, 22.0]);
        let (md, rows) = aggregate(&with_tag, &vdn, &anchors, &both);
        let of = |rows: &[AggregateRow], env: &str| -> Vec<AggregateRow> {
            rows.iter().filter(|r| r.env == env).cloned().collect()
        };
        // tag's cells change nothing over all envs: the same cells, numbers and intervals
        assert_eq!(of(&rows, "all"), of(&without_tag, "all"));
        let cells = |what: &str| rows.iter().find(|r| r.what == what).unwrap().cells;
        assert_eq!(
            (
                cells("iqm_ours"),
                cells("prob_improvement"),
                cells("bc_delta")
            ),
            (3, 3, 1)
        );
        // and it has its own row, beside tag-paper's
        let tag = of(&rows, "tag");
        assert_eq!((tag.len(), tag[0].cells), (2, 2), "{tag:?}");
        assert_eq!(of(&rows, "tag-paper")[0].cells, 1);
        assert!(
            md.contains("| Simple Tag (scripted evader) | 2 | 0.0 | 40.0 |"),
            "{md}"
        );
        assert!(
            md.contains("| Simple Tag (the paper's prey) | 1 | 0.0 | 40.0 |"),
            "{md}"
        );

        // without tag-paper's results tag counts
        with_tag[TAG_PAPER] = Default::default();
        let tag_counts = EnvSets::new([true, false, false, true]);
        let (md, rows) = aggregate(&with_tag, &vdn, &anchors, &tag_counts);
        let cells = |what: &str| rows.iter().find(|r| r.what == what).unwrap().cells;
        assert_eq!(
            (
                cells("iqm_ours"),
                cells("prob_improvement"),
                cells("bc_delta")
            ),
            (4, 4, 2)
        );
        assert!(md.contains("| Simple Tag | 2 | 0.0 | 40.0 |"), "{md}");
    }

    #[test]
    fn cells_csv_gives_tag_paper_the_papers_tag() {
        let mut bc = Grid::default();
        bc[TAG_PAPER][1][2] = seeds(&[36.0]);
        bc[TAG][1][2] = seeds(&[35.0]);
        let empty = Grid::default();
        assert_eq!(
            cells_csv(&[&bc, &empty, &empty]),
            format!(
                "{CELLS_HEADER}\n\
                 tag-paper,mix-expert,0.6,bc,36,,,1,37\n\
                 tag,mix-expert,0.6,bc,35,,,1,37\n"
            )
        );
    }
}
