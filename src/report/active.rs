//! `make active`'s report: per env, teacher, label-selection strategy and label
//! budget, the mean and 95 % Student-t interval over seeds of (1) the precision of
//! the episodes `filter --ratio 0.6` keeps against the true top 60 %, (2) the reward
//! model's held-out Spearman and (3) the filtered BC's test return normalised by the
//! env's random and expert anchors (as results/quick's aggregate normalises), and
//! whether a strategy reaches uniform's full-budget precision with half its labels.
//!
//! A results directory holds
//! `<env>/<teacher>/<strategy>/<labels>/seed-<k>/{precision,rm,bc}.json` (`mpeds
//! inspect --precision 0.6 --json`, the reward model's card, `mpeds eval --json`) and
//! `<env>/anchors/{random,expert}.json`; a round directory without `seed-*`
//! directories holds one seed's files directly (seed 0).

use std::cmp::Ordering;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::analysis::EnvSets;
use super::keys::Env;
use super::read::{read_card, read_file, read_return, read_seeds, AnchorFiles};
use super::Written;
use crate::data::returns::KeptPrecision;
use crate::data::{atomic_write, DataError};
use crate::plot::{band_chart_svg, Line};
use crate::stats::{mean_ci95, paired_differences, MeanCi};

/// How `make active` chose the pairs to label (`mpeds query --strategy`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Strategy {
    Uniform,
    Disagreement,
    Entropy,
    Cut,
    InfoGain,
}

impl Strategy {
    /// In table order.
    pub const ALL: [Strategy; 5] = [
        Strategy::Uniform,
        Strategy::Disagreement,
        Strategy::Entropy,
        Strategy::Cut,
        Strategy::InfoGain,
    ];

    /// Its directory, and its name in active.csv and active.md.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Uniform => "uniform",
            Strategy::Disagreement => "disagreement",
            Strategy::Entropy => "entropy",
            Strategy::Cut => "cut",
            Strategy::InfoGain => "info-gain",
        }
    }

    fn parse(name: &str) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// Who answered the queries (`mpeds label`'s teacher flags), by directory name:
/// `exact` (no flag), `mistake-<share>` (`--mistake`), `equal-<margin>`
/// (`--equal-margin`). Ordered exact, mistakes, equal margins, each by its number.
#[derive(Clone, Copy, Debug)]
pub enum Teacher {
    Exact,
    Mistake(f64),
    EqualMargin(f64),
}

impl Teacher {
    /// Its directory name, and active.csv's `teacher`.
    pub fn dir(self) -> String {
        match self {
            Teacher::Exact => "exact".into(),
            Teacher::Mistake(e) => format!("mistake-{e}"),
            Teacher::EqualMargin(m) => format!("equal-{m}"),
        }
    }

    /// The directory name `name` as a teacher, if it is one.
    pub fn parse(name: &str) -> Option<Teacher> {
        let number = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0);
        if name == "exact" {
            Some(Teacher::Exact)
        } else if let Some(e) = name.strip_prefix("mistake-") {
            number(e).map(Teacher::Mistake)
        } else {
            name.strip_prefix("equal-")
                .and_then(number)
                .map(Teacher::EqualMargin)
        }
    }

    fn title(self) -> String {
        match self {
            Teacher::Exact => "exact teacher (`label` without mistakes or ties)".into(),
            Teacher::Mistake(e) => format!("teacher flipping {e} of its labels (`--mistake {e}`)"),
            Teacher::EqualMargin(m) => format!(
                "teacher calling pairs within {m} of normalised return a tie (`--equal-margin {m}`)"
            ),
        }
    }

    fn rank(self) -> (u8, f64) {
        match self {
            Teacher::Exact => (0, 0.0),
            Teacher::Mistake(e) => (1, e),
            Teacher::EqualMargin(m) => (2, m),
        }
    }
}

impl PartialEq for Teacher {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Teacher {}
impl PartialOrd for Teacher {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Teacher {
    fn cmp(&self, other: &Self) -> Ordering {
        let (a, x) = self.rank();
        let (b, y) = other.rank();
        a.cmp(&b).then(x.total_cmp(&y))
    }
}

/// What is measured of every round, in active.csv's column order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// |kept ∩ true top| / |kept| of `filter --ratio 0.6` (precision.json).
    Precision,
    /// The reward model's held-out Spearman (rm.json's metrics).
    Spearman,
    /// The filtered BC's test return, (R − random) / (expert − random).
    BcNormalised,
}

impl Measure {
    pub const ALL: [Measure; 3] = [Measure::Precision, Measure::Spearman, Measure::BcNormalised];

    /// The prefix of its active.csv columns and its plots' file names.
    pub fn name(self) -> &'static str {
        match self {
            Measure::Precision => "precision",
            Measure::Spearman => "spearman",
            Measure::BcNormalised => "bc_normalised",
        }
    }

    fn title(self) -> &'static str {
        match self {
            Measure::Precision => "precision of the kept 60 %",
            Measure::Spearman => "held-out Spearman",
            Measure::BcNormalised => "filtered BC, normalised",
        }
    }
}

/// A round of the grid: which env, teacher and strategy, at how many labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct RoundKey {
    pub env: Env,
    pub teacher: Teacher,
    pub strategy: Strategy,
    pub labels: u64,
}

/// One seed's numbers of a round, `None` where its file is missing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SeedValues {
    pub precision: Option<f64>,
    pub spearman: Option<f64>,
    /// The BC's raw `return_mean`.
    pub bc_return: Option<f64>,
}

/// Everything a `make active` results directory holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActiveResults {
    pub rounds: BTreeMap<RoundKey, BTreeMap<u64, SeedValues>>,
    pub anchors: BTreeMap<Env, AnchorFiles>,
}

impl ActiveResults {
    /// `(random, expert)` of `env` when both are there and expert > random.
    fn anchors(&self, env: Env) -> Option<(f64, f64)> {
        let a = self.anchors.get(&env)?;
        let (r, e) = (a.random?, a.expert?);
        (e > r).then_some((r, e))
    }

    /// The (seed, value) of `measure` of every seed of `key` that has it.
    pub fn seeds(&self, key: &RoundKey, measure: Measure) -> Vec<(u64, f64)> {
        let anchors = self.anchors(key.env);
        let Some(seeds) = self.rounds.get(key) else {
            return Vec::new();
        };
        seeds
            .iter()
            .filter_map(|(&k, v)| {
                let x = match measure {
                    Measure::Precision => v.precision,
                    Measure::Spearman => v.spearman,
                    Measure::BcNormalised => {
                        let (r, e) = anchors?;
                        v.bc_return.map(|x| (x - r) / (e - r))
                    }
                };
                x.map(|x| (k, x))
            })
            .collect()
    }

    /// `measure`'s mean and interval over the seeds of `key`.
    pub fn summary(&self, key: &RoundKey, measure: Measure) -> Option<MeanCi> {
        let values: Vec<f64> = self.seeds(key, measure).iter().map(|s| s.1).collect();
        mean_ci95(&values)
    }
}

/// The entries of `dir` that are directories, by name (none when `dir` is missing).
fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>, DataError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(DataError::new(dir, format!("cannot read: {e}"))),
    };
    let mut out = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DataError::new(dir, format!("cannot read: {e}")))?;
        let path = entry.path();
        if path.is_dir() {
            out.push((entry.file_name().to_string_lossy().into_owned(), path));
        }
    }
    out.sort();
    Ok(out)
}

const LAYOUT: &str = "<env>/<teacher>/<strategy>/<labels>/seed-<k>/";

/// Reads `results`: every round's seeds and every env's anchors. A directory where
/// the layout expects a teacher, strategy or label count and that is none stops the
/// report with one line naming it.
pub fn read_active(results: &Path) -> Result<ActiveResults, DataError> {
    let mut out = ActiveResults::default();
    for env in Env::all() {
        let env_dir = results.join(env.dir());
        for (name, teacher_dir) in subdirs(&env_dir)? {
            if name == "anchors" {
                continue;
            }
            let teacher = Teacher::parse(&name).ok_or_else(|| {
                DataError::new(
                    &teacher_dir,
                    format!("not a teacher (exact, mistake-<share>, equal-<margin>); the layout is {LAYOUT}"),
                )
            })?;
            for (name, strategy_dir) in subdirs(&teacher_dir)? {
                let strategy = Strategy::parse(&name).ok_or_else(|| {
                    DataError::new(
                        &strategy_dir,
                        "not a strategy (uniform, disagreement, entropy, cut, info-gain)",
                    )
                })?;
                for (name, round_dir) in subdirs(&strategy_dir)? {
                    let labels = Some(name.as_str())
                        .filter(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
                        .and_then(|n| n.parse::<u64>().ok())
                        .ok_or_else(|| {
                            DataError::new(&round_dir, "not a label budget (a whole number)")
                        })?;
                    let seeds = read_round(&round_dir)?;
                    if !seeds.is_empty() {
                        let key = RoundKey {
                            env,
                            teacher,
                            strategy,
                            labels,
                        };
                        out.rounds.insert(key, seeds);
                    }
                }
            }
        }
        let anchor =
            |which: &str| read_return(&env_dir.join("anchors").join(format!("{which}.json")));
        let files = AnchorFiles {
            random: anchor("random")?,
            expert: anchor("expert")?,
        };
        if files != AnchorFiles::default() {
            out.anchors.insert(env, files);
        }
    }
    Ok(out)
}

/// A round directory's seeds, each with the files it has.
fn read_round(dir: &Path) -> Result<BTreeMap<u64, SeedValues>, DataError> {
    let mut seeds: BTreeMap<u64, SeedValues> = BTreeMap::new();
    let precision = read_seeds(dir, "precision.json", |p| {
        read_file::<KeptPrecision>(p, |why| {
            format!("not `mpeds inspect --precision R --json` output: {why}")
        })
    })?;
    for (k, p) in precision {
        seeds.entry(k).or_default().precision = Some(p.precision);
    }
    for (k, card) in read_seeds(dir, "rm.json", read_card)? {
        seeds.entry(k).or_default().spearman = card.metrics().val_spearman;
    }
    for (k, r) in read_seeds(dir, "bc.json", read_return)? {
        seeds.entry(k).or_default().bc_return = Some(r);
    }
    Ok(seeds)
}

/// The header of active.csv.
pub fn active_csv_header() -> String {
    let mut h = String::from("env,strategy,teacher,labels");
    for m in Measure::ALL {
        let n = m.name();
        let _ = write!(h, ",{n}_mean,{n}_ci_low,{n}_ci_high");
    }
    h.push_str(",seeds");
    h
}

/// active.csv's text: a row per round, in [`RoundKey`] order; an interval needs two
/// seeds (empty otherwise), `seeds` counts the seeds with any file.
pub fn active_csv(res: &ActiveResults) -> String {
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let mut csv = active_csv_header();
    csv.push('\n');
    for (key, seeds) in &res.rounds {
        let _ = write!(
            csv,
            "{},{},{},{}",
            key.env.dir(),
            key.strategy.name(),
            key.teacher.dir(),
            key.labels
        );
        for m in Measure::ALL {
            let s = res.summary(key, m);
            let _ = write!(
                csv,
                ",{},{},{}",
                opt(s.map(|s| s.mean)),
                opt(s.and_then(|s| s.low())),
                opt(s.and_then(|s| s.high()))
            );
        }
        let _ = writeln!(csv, ",{}", seeds.len());
    }
    csv
}

/// "0.812 [0.800, 0.824]", the mean alone for one seed, "–" for none.
fn cell(s: Option<MeanCi>) -> String {
    match s {
        None => "–".into(),
        Some(s) => match (s.low(), s.high()) {
            (Some(lo), Some(hi)) => format!("{:.3} [{lo:.3}, {hi:.3}]", s.mean),
            _ => format!("{:.3}", s.mean),
        },
    }
}

/// Whether (and with how few labels) a strategy reaches uniform's full-budget
/// precision with at most half of its labels, paired by seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reach {
    pub strategy: Strategy,
    /// Uniform's largest budget, the one to reach.
    pub full: u64,
    /// The fewest labels (≤ full / 2) where the 95 % interval of the paired
    /// difference (strategy − uniform at `full`) reaches 0 (its mean, for one seed).
    pub labels: Option<u64>,
    /// That difference where reached, else at the largest budget ≤ full / 2.
    pub diff: Option<MeanCi>,
}

/// [`Reach`] of every strategy (uniform too: whether the measure still rises from
/// half the budget to all of it) in `env` at `teacher`; empty without uniform.
pub fn reach(res: &ActiveResults, env: Env, teacher: Teacher) -> Vec<Reach> {
    let key = |strategy, labels| RoundKey {
        env,
        teacher,
        strategy,
        labels,
    };
    let Some(full) = res
        .rounds
        .keys()
        .filter(|k| k.env == env && k.teacher == teacher && k.strategy == Strategy::Uniform)
        .filter(|k| !res.seeds(k, Measure::Precision).is_empty())
        .map(|k| k.labels)
        .max()
    else {
        return Vec::new();
    };
    let base = res.seeds(&key(Strategy::Uniform, full), Measure::Precision);
    let mut out = Vec::new();
    for strategy in Strategy::ALL {
        let budgets: Vec<u64> = res
            .rounds
            .keys()
            .filter(|k| k.env == env && k.teacher == teacher && k.strategy == strategy)
            .map(|k| k.labels)
            .filter(|&b| 2 * b <= full)
            .collect();
        if budgets.is_empty() {
            continue;
        }
        let diff_at = |b: u64| {
            mean_ci95(&paired_differences(
                &base,
                &res.seeds(&key(strategy, b), Measure::Precision),
            ))
        };
        let reached = budgets.iter().find_map(|&b| {
            let d = diff_at(b)?;
            (d.high().unwrap_or(d.mean) >= 0.0).then_some((b, d))
        });
        out.push(Reach {
            strategy,
            full,
            labels: reached.map(|r| r.0),
            diff: reached.map(|r| r.1).or_else(|| diff_at(*budgets.last()?)),
        });
    }
    out
}

/// The target: strategies other than uniform that reach uniform's
/// full-budget precision with half its labels on at least two envs, at the exact
/// teacher and at every teacher with mistakes measured. `None` when either teacher
/// has no results.
fn target(res: &ActiveResults, envs: &[Env], teachers: &[Teacher]) -> Option<Vec<Strategy>> {
    let mistakes: Vec<Teacher> = teachers
        .iter()
        .copied()
        .filter(|t| matches!(t, Teacher::Mistake(_)))
        .collect();
    if !teachers.contains(&Teacher::Exact) || mistakes.is_empty() {
        return None;
    }
    let on_two = |s: Strategy, t: Teacher| {
        envs.iter()
            .filter(|&&e| {
                reach(res, e, t)
                    .iter()
                    .any(|r| r.strategy == s && r.labels.is_some())
            })
            .count()
            >= 2
    };
    Some(
        Strategy::ALL[1..]
            .iter()
            .copied()
            .filter(|&s| on_two(s, Teacher::Exact) && mistakes.iter().all(|&t| on_two(s, t)))
            .collect(),
    )
}

/// The section of `teacher`: the target's table over envs, then a table per env.
fn teacher_section(
    out: &mut String,
    res: &ActiveResults,
    teacher: Teacher,
    envs: &[Env],
    sets: &EnvSets,
) {
    let _ = writeln!(out, "## The {}\n", teacher.title());
    let _ = writeln!(
        out,
        "Reaching uniform's full-budget precision with at most half its labels (paired \
         by seed: the 95 % interval of strategy − uniform reaches 0; Δ is that \
         difference where reached, else at the largest budget within half):\n"
    );
    let _ = writeln!(
        out,
        "| strategy | {} |",
        envs.iter().map(|e| e.dir()).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(out, "|---|{}", "---|".repeat(envs.len()));
    let reaches: Vec<Vec<Reach>> = envs.iter().map(|&e| reach(res, e, teacher)).collect();
    for s in Strategy::ALL {
        if !reaches.iter().flatten().any(|r| r.strategy == s) {
            continue;
        }
        let cells: Vec<String> = reaches
            .iter()
            .map(|rs| match rs.iter().find(|r| r.strategy == s) {
                None => "–".into(),
                Some(r) => {
                    let d = cell(r.diff);
                    match r.labels {
                        Some(n) => format!("**{n}** of {} (Δ {d})", r.full),
                        None => format!("no (Δ {d})"),
                    }
                }
            })
            .collect();
        let _ = writeln!(out, "| {} | {} |", s.name(), cells.join(" | "));
    }
    out.push('\n');
    for &env in envs {
        let keys: Vec<&RoundKey> = res
            .rounds
            .keys()
            .filter(|k| k.env == env && k.teacher == teacher)
            .collect();
        if keys.is_empty() {
            continue;
        }
        let _ = writeln!(out, "### {}, {}\n", sets.title(env), teacher.dir());
        let _ = writeln!(
            out,
            "| strategy | labels | {} | seeds |",
            Measure::ALL.map(Measure::title).join(" | ")
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|");
        for key in keys {
            let cells = Measure::ALL.map(|m| cell(res.summary(key, m)));
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} |",
                key.strategy.name(),
                key.labels,
                cells.join(" | "),
                res.rounds[key].len()
            );
        }
        out.push('\n');
        let _ = writeln!(
            out,
            "![{d} precision]({d}-{t}-precision.svg) · [Spearman]({d}-{t}-spearman.svg) · \
             [BC]({d}-{t}-bc_normalised.svg)\n",
            d = env.dir(),
            t = teacher.dir()
        );
    }
}

/// The plot of `measure` in `env` at `teacher`: a line per strategy with its band.
fn plot(
    res: &ActiveResults,
    env: Env,
    teacher: Teacher,
    measure: Measure,
    path: &Path,
) -> Result<String, String> {
    let mut lines = Vec::new();
    for (i, s) in Strategy::ALL.into_iter().enumerate() {
        let points: Vec<(u64, MeanCi)> = res
            .rounds
            .keys()
            .filter(|k| k.env == env && k.teacher == teacher && k.strategy == s)
            .filter_map(|k| Some((k.labels, res.summary(k, measure)?)))
            .collect();
        if points.is_empty() {
            continue;
        }
        lines.push(Line {
            name: s.name().to_string(),
            points: points.iter().map(|(b, m)| (*b as f64, m.mean)).collect(),
            colour: i,
            dashed: s == Strategy::Uniform,
            markers: true,
            band: points
                .iter()
                .map(|(b, m)| {
                    let lo = m.low().unwrap_or(f64::NAN);
                    (*b as f64, lo, m.high().unwrap_or(f64::NAN))
                })
                .collect(),
        });
    }
    band_chart_svg(
        path,
        &format!("{}, {}: {}", env.dir(), teacher.dir(), measure.title()),
        "labelled pairs",
        measure.title(),
        &lines,
        "95 % interval over seeds",
    )
}

/// Writes `results/active.md`, `results/active.csv` and
/// `results/<env>-<teacher>-<measure>.svg` from [`read_active`] (`note` as the first
/// line of context).
pub fn write_active(results: &Path, note: Option<&str>) -> Result<Written, DataError> {
    if !results.is_dir() {
        return Err(DataError::new(
            results,
            "no results directory here (run `make active` first)",
        ));
    }
    let res = read_active(results)?;
    if res.rounds.is_empty() {
        return Err(DataError::new(
            results,
            format!("no {LAYOUT}{{precision,rm,bc}}.json here (run `make active` first)"),
        ));
    }
    let envs: Vec<Env> = Env::all()
        .filter(|e| res.rounds.keys().any(|k| k.env == *e))
        .collect();
    let mut teachers: Vec<Teacher> = res.rounds.keys().map(|k| k.teacher).collect();
    teachers.sort();
    teachers.dedup();
    let sets = EnvSets::new(|e| envs.contains(&e));
    let mut out = String::from("# Active query selection: which pairs to label\n\n");
    if let Some(note) = note {
        let _ = writeln!(out, "{note}\n");
    }
    out.push_str(
        "Per env, teacher, strategy and label budget, the mean over seeds with its 95 % \
         Student-t interval of: the precision of the episodes `filter --ratio 0.6` keeps \
         by the reward model's predicted return against the true top 60 % (`mpeds \
         inspect --precision 0.6`; 0.6 is a random filter's), the reward model's \
         Spearman with true returns on its held-out episodes, and the test return of BC \
         on the kept episodes normalised by the env's anchors, (R − random) / (expert − \
         random). Written by `mpeds report --active` (also as active.csv).\n\n",
    );
    let missing: Vec<&str> = envs
        .iter()
        .filter(|e| res.anchors(**e).is_none())
        .map(|e| e.dir())
        .collect();
    if !missing.is_empty() {
        let _ = writeln!(
            out,
            "No usable anchors (`<env>/anchors/{{random,expert}}.json`, expert above random) \
             for {}: their BC column is empty.\n",
            missing.join(", ")
        );
    }
    match target(&res, &envs, &teachers) {
        None => out.push_str(
            "The target (a strategy reaching uniform's full-budget precision with ≤ half \
             its labels on two envs, at the exact teacher and with mistakes) needs both \
             teachers' results.\n\n",
        ),
        Some(met) if met.is_empty() => out.push_str(
            "**Target not met**: no strategy reaches uniform's full-budget precision with \
             ≤ half its labels on two envs at both the exact teacher and with mistakes.\n\n",
        ),
        Some(met) => {
            let names: Vec<&str> = met.iter().map(|s| s.name()).collect();
            let _ = writeln!(
                out,
                "**Target met** by {}: uniform's full-budget precision with ≤ half its \
                 labels on two envs or more, at the exact teacher and with mistakes.\n",
                names.join(", ")
            );
        }
    }
    let mut plots = Vec::new();
    for &teacher in &teachers {
        teacher_section(&mut out, &res, teacher, &envs, &sets);
        for &env in &envs {
            if !res
                .rounds
                .keys()
                .any(|k| k.env == env && k.teacher == teacher)
            {
                continue;
            }
            for m in Measure::ALL {
                let path =
                    results.join(format!("{}-{}-{}.svg", env.dir(), teacher.dir(), m.name()));
                let svg =
                    plot(&res, env, teacher, m, &path).map_err(|e| DataError::new(&path, e))?;
                atomic_write(&path, svg.as_bytes())?;
                plots.push(path);
            }
        }
    }
    atomic_write(&results.join("active.csv"), active_csv(&res).as_bytes())?;
    let tables = results.join("active.md");
    atomic_write(&tables, out.as_bytes())?;
    Ok(Written { tables, plots })
}
