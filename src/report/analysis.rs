//! What the paper's tables say, before any text: every cell's mean and interval over
//! seeds, each row's filtering effect, the reward models' held-out numbers, the
//! comparison with the paper and the rliable-style aggregate.

use std::collections::BTreeMap;

use super::keys::{Agent, Cell, Env, Mix, PaperEnv, Ratio, Row};
use super::paper;
use super::read::Results;
use crate::rng::Rng;
use crate::stats::{iqm, mean_ci95, paired_differences, stratified_bootstrap_ci, MeanCi};

/// Resamples of the aggregate's bootstrap intervals (rliable's default is 2000 too).
pub const BOOTSTRAP_RESAMPLES: usize = 2000;
/// Fixed so that a report is the same bytes every time it is written.
const BOOTSTRAP_SEED: u64 = 2021;
/// The bootstrap streams of the aggregate: each statistic its own (the per-env IQMs
/// take [`Env::stream`]), so that adding one leaves the others' bytes alone.
const ALL_ENVS_STREAM: u64 = 0;
const PROB_IMPROVEMENT_STREAM: u64 = 4;
const BC_DELTA_STREAM: u64 = 5;

/// Mean and 95 % Student-t interval over a cell's seeds; `None` without seeds.
pub fn summary(seeds: &[(u64, f64)]) -> Option<MeanCi> {
    let values: Vec<f64> = seeds.iter().map(|s| s.1).collect();
    mean_ci95(&values)
}

/// The Δ 1.0 → 0.4 of a row: R(0.4, k) − R(1.0, k) for every seed k at both ratios,
/// summarised like a cell.
pub fn delta(results: &Results, row: Row) -> Option<MeanCi> {
    mean_ci95(&paired_differences(
        results.seeds(row.at(Ratio::Keep100)),
        results.seeds(row.at(Ratio::Keep40)),
    ))
}

/// `x` as tables.md shows it (one decimal), back as a number: "matches" means the
/// same printed number.
fn shown(x: f64) -> f64 {
    format!("{x:.1}").parse().unwrap_or(x)
}

/// Which envs a report shows and which of them count against the paper.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSets {
    /// In table order.
    shown: Vec<Env>,
    /// The tag that counts: tag-paper or tag.
    tag: Env,
}

impl EnvSets {
    /// tag-paper counts when it has results (the paper's tag tables were measured
    /// against its prey), tag otherwise. An env that counts is shown without results
    /// too (the paper's numbers are there before ours); any other only with results,
    /// the envs beyond the paper after the paper's.
    pub fn new(has_results: impl Fn(Env) -> bool) -> Self {
        let tag = if has_results(Env::TagPaper) {
            Env::TagPaper
        } else {
            Env::Tag
        };
        let mut sets = EnvSets {
            shown: Vec::new(),
            tag,
        };
        sets.shown = Env::all()
            .filter(|&e| has_results(e) || sets.counts(e))
            .collect();
        sets
    }

    /// The tag that counts against the paper.
    pub fn tag(&self) -> Env {
        self.tag
    }

    /// Whether `env`'s cells are among the paper's 72 (counted against the paper).
    pub fn counts(&self, env: Env) -> bool {
        match env.paper() {
            Some(PaperEnv::Tag) => env == self.tag,
            Some(_) => true,
            None => false,
        }
    }

    /// Whether `env` plays one of the paper's envs without counting (tag beside
    /// tag-paper): a second set, compared on its own.
    pub fn second(&self, env: Env) -> bool {
        env.paper().is_some() && !self.counts(env)
    }

    /// The shown envs, in table order.
    pub fn shown(&self) -> impl Iterator<Item = Env> + '_ {
        self.shown.iter().copied()
    }

    /// The title of `env`'s section: tag alone is the paper's Simple Tag, as reports
    /// said before tag-paper.
    pub fn title(&self, env: Env) -> &'static str {
        if env == Env::Tag && self.tag == Env::Tag {
            "Simple Tag"
        } else {
            env.name()
        }
    }
}

/// The held-out numbers of one (env, mix)'s reward models: each the mean over the
/// cards that have it, with an interval from two.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardModels {
    pub cards: usize,
    pub pair_accuracy: Option<MeanCi>,
    pub true_order_accuracy: Option<MeanCi>,
    pub pearson: Option<MeanCi>,
    pub spearman: Option<MeanCi>,
}

/// A cell whose mean is below the paper's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Miss {
    pub cell: Cell,
    pub ours: MeanCi,
    pub paper: f64,
}

/// Our BC and VDN cells with results in some envs against the paper's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Cells with results.
    pub with: usize,
    /// Cells with two or more seeds (an interval).
    pub multi: usize,
    /// Cells whose mean matches or beats the paper's.
    pub matched: usize,
    /// Cells whose interval is above the paper's number.
    pub above: usize,
    /// Cells whose interval is below it.
    pub below: usize,
    /// Every cell whose mean is below the paper's, in table order.
    pub misses: Vec<Miss>,
}

fn compare(cells: &BTreeMap<Cell, MeanCi>, envs: impl Fn(Env) -> bool) -> Comparison {
    let mut c = Comparison::default();
    let compared = cells
        .iter()
        .filter(|(cell, _)| envs(cell.env) && Agent::PAPER.contains(&cell.agent));
    for (&cell, &ci) in compared {
        let Some(p) = paper::number(cell) else {
            continue;
        };
        c.with += 1;
        if shown(ci.mean) >= p {
            c.matched += 1;
        } else {
            c.misses.push(Miss {
                cell,
                ours: ci,
                paper: p,
            });
        }
        if let (Some(lo), Some(hi)) = (ci.low(), ci.high()) {
            c.multi += 1;
            c.above += usize::from(lo > p);
            c.below += usize::from(hi < p);
        }
    }
    c
}

/// The normalisation anchors of an env: the `return_mean` of the uniform-random
/// policy and of the shipped expert.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchors {
    pub random: f64,
    pub expert: f64,
}

/// One of an env's two anchor files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    Random,
    Expert,
}

impl Anchor {
    pub fn name(self) -> &'static str {
        match self {
            Anchor::Random => "random",
            Anchor::Expert => "expert",
        }
    }
}

/// Why there is no aggregate.
#[derive(Clone, Debug, PartialEq)]
pub enum Skip {
    /// Anchor files missing for envs with BC or VDN results.
    MissingAnchors(Vec<(Env, Anchor)>),
    /// Envs whose expert does not score above the random policy.
    FlatAnchors(Vec<Env>),
    /// No env that counts has BC or VDN results.
    NoResults,
}

/// What an IQM is over: the paper's 72 cells, or one env's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    All,
    Env(Env),
}

/// The IQM of a scope's normalised scores, ours with its bootstrap interval and the
/// paper's of the same cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iqm {
    pub scope: Scope,
    /// The env's anchors (`None` for all envs).
    pub anchors: Option<Anchors>,
    pub cells: usize,
    pub ours: f64,
    pub ci: (f64, f64),
    pub paper: f64,
}

/// A statistic over cells (or rows) with its bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub ci: (f64, f64),
    /// The cells it is over (for the filtering effect: the (env, mix) rows).
    pub cells: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Scores {
    /// All envs first, then every env with results in table order.
    pub iqms: Vec<Iqm>,
    /// Per cell the share of our seeds above the paper's value, averaged over cells.
    pub prob_improvement: Estimate,
    /// BC's Δ 1.0 → 0.4 paired by seed in normalised units, mean over (env, mix)
    /// rows; `None` without a row at both ratios.
    pub bc_delta: Option<Estimate>,
}

/// The rliable-style aggregate over the paper's 72 cells (the envs that count), with
/// an IQM for every env with results.
#[derive(Clone, Debug, PartialEq)]
pub enum Aggregate {
    Skipped(Skip),
    Scored(Scores),
}

/// One of the paper's cells with results: normalised scores of its seeds, its raw
/// returns, and the paper's value normalised.
struct ScoredCell {
    env: Env,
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

/// The anchors of every env with BC or VDN results, or why not all have usable ones.
fn anchors(results: &Results) -> Result<BTreeMap<Env, Anchors>, Skip> {
    let mut missing = Vec::new();
    let mut flat = Vec::new();
    let mut norm = BTreeMap::new();
    // Envs beyond the paper have no paper cells to score: their anchors cannot skip it.
    for env in Env::PAPERS {
        if !results.has_returns(env, &Agent::PAPER) {
            continue;
        }
        let a = results.anchors(env);
        match (a.random, a.expert) {
            (Some(random), Some(expert)) if expert > random => {
                norm.insert(env, Anchors { random, expert });
            }
            (Some(_), Some(_)) => flat.push(env),
            (random, expert) => {
                for (which, v) in [(Anchor::Random, random), (Anchor::Expert, expert)] {
                    if v.is_none() {
                        missing.push((env, which));
                    }
                }
            }
        }
    }
    if !missing.is_empty() {
        Err(Skip::MissingAnchors(missing))
    } else if !flat.is_empty() {
        Err(Skip::FlatAnchors(flat))
    } else {
        Ok(norm)
    }
}

/// The aggregate of `results`, the envs counted against the paper as `envs` says.
pub fn aggregate(results: &Results, envs: &EnvSets) -> Aggregate {
    let norm = match anchors(results) {
        Ok(norm) => norm,
        Err(skip) => return Aggregate::Skipped(skip),
    };
    if !norm.keys().any(|&e| envs.counts(e)) {
        return Aggregate::Skipped(Skip::NoResults);
    }
    // In table order: the bootstrap draws stratum by stratum, so the order is part
    // of the bytes.
    let cells: Vec<ScoredCell> = results
        .returns
        .iter()
        .filter(|(c, _)| Agent::PAPER.contains(&c.agent))
        .filter_map(|(&cell, seeds)| {
            let a = norm.get(&cell.env)?;
            let paper = paper::number(cell)?;
            let score = |x: f64| (x - a.random) / (a.expert - a.random);
            let raw: Vec<f64> = seeds.iter().map(|s| s.1).collect();
            Some(ScoredCell {
                env: cell.env,
                scores: raw.iter().map(|&x| score(x)).collect(),
                raw,
                paper,
                paper_score: score(paper),
            })
        })
        .collect();
    let scopes = std::iter::once((Scope::All, ALL_ENVS_STREAM))
        .chain(Env::PAPERS.map(|e| (Scope::Env(e), e.stream())));
    let mut iqms = Vec::new();
    for (scope, stream) in scopes {
        let these: Vec<&ScoredCell> = cells
            .iter()
            .filter(|c| match scope {
                Scope::All => envs.counts(c.env),
                Scope::Env(e) => c.env == e,
            })
            .collect();
        if these.is_empty() {
            continue;
        }
        let strata: Vec<Vec<f64>> = these.iter().map(|c| c.scores.clone()).collect();
        let mut rng = Rng::stream(BOOTSTRAP_SEED, stream);
        let paper: Vec<f64> = these.iter().map(|c| c.paper_score).collect();
        iqms.push(Iqm {
            scope,
            anchors: match scope {
                Scope::All => None,
                Scope::Env(e) => norm.get(&e).copied(),
            },
            cells: these.len(),
            ours: pooled_iqm(&strata),
            ci: stratified_bootstrap_ci(&strata, BOOTSTRAP_RESAMPLES, &mut rng, pooled_iqm),
            paper: iqm(&paper),
        });
    }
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
    let prob_improvement = Estimate {
        value: mean_of_means(&wins),
        ci: stratified_bootstrap_ci(&wins, BOOTSTRAP_RESAMPLES, &mut rng, mean_of_means),
        cells: wins.len(),
    };
    // The filtering effect in expert-random units (the random offset cancels).
    let deltas: Vec<Vec<f64>> = Env::PAPERS
        .into_iter()
        .filter(|&e| envs.counts(e))
        .flat_map(|env| {
            Mix::ALL.map(|mix| Row {
                env,
                mix,
                agent: Agent::Bc,
            })
        })
        .filter_map(|row| {
            let a = norm.get(&row.env)?;
            let d = paired_differences(
                results.seeds(row.at(Ratio::Keep100)),
                results.seeds(row.at(Ratio::Keep40)),
            );
            (!d.is_empty()).then(|| d.iter().map(|x| x / (a.expert - a.random)).collect())
        })
        .collect();
    let bc_delta = (!deltas.is_empty()).then(|| {
        let mut rng = Rng::stream(BOOTSTRAP_SEED, BC_DELTA_STREAM);
        Estimate {
            value: mean_of_means(&deltas),
            ci: stratified_bootstrap_ci(&deltas, BOOTSTRAP_RESAMPLES, &mut rng, mean_of_means),
            cells: deltas.len(),
        }
    });
    Aggregate::Scored(Scores {
        iqms,
        prob_improvement,
        bc_delta,
    })
}

/// Everything tables.md, cells.csv, aggregate.csv and the plots show.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    pub envs: EnvSets,
    /// The fewest and the most seeds of a cell with results (any env, any agent).
    pub seed_range: Option<(usize, usize)>,
    /// Every cell with results.
    pub cells: BTreeMap<Cell, MeanCi>,
    /// Every row with a seed at both 1.0 and 0.4.
    pub deltas: BTreeMap<Row, MeanCi>,
    /// Every (env, mix) with a reward model's card.
    pub reward_models: BTreeMap<(Env, Mix), RewardModels>,
    /// The paper's 72 cells: the envs that count.
    pub against_the_paper: Comparison,
    /// Every shown env that plays a paper's env without counting, on its own.
    pub second_sets: Vec<(Env, Comparison)>,
    pub aggregate: Aggregate,
    /// Every env's anchors files, for the sections of envs beyond the paper.
    pub anchors: BTreeMap<Env, super::read::AnchorFiles>,
}

impl Analysis {
    pub fn new(results: &Results) -> Analysis {
        let envs = EnvSets::new(|e| results.has_results(e));
        let cells: BTreeMap<Cell, MeanCi> = results
            .returns
            .iter()
            .filter_map(|(&c, seeds)| Some((c, summary(seeds)?)))
            .collect();
        let lens = results.returns.values().map(Vec::len);
        let seed_range = lens.clone().min().zip(lens.max());
        let deltas = results
            .returns
            .keys()
            .filter(|c| c.ratio == Ratio::Keep100)
            .filter_map(|c| Some((c.row(), delta(results, c.row())?)))
            .collect();
        let reward_models = results
            .cards
            .iter()
            .map(|(&key, cards)| {
                let f = |metric: fn(&super::read::CardMetrics) -> Option<f64>| {
                    mean_ci95(&cards.iter().filter_map(metric).collect::<Vec<_>>())
                };
                let rm = RewardModels {
                    cards: cards.len(),
                    pair_accuracy: f(|m| m.val_pair_accuracy),
                    true_order_accuracy: f(|m| m.val_true_order_accuracy),
                    pearson: f(|m| m.val_pearson),
                    spearman: f(|m| m.val_spearman),
                };
                (key, rm)
            })
            .collect();
        let against_the_paper = compare(&cells, |e| envs.counts(e));
        let second_sets = envs
            .shown()
            .filter(|&e| envs.second(e))
            .map(|e| (e, compare(&cells, |x| x == e)))
            .collect();
        let aggregate = aggregate(results, &envs);
        Analysis {
            envs,
            seed_range,
            cells,
            deltas,
            reward_models,
            against_the_paper,
            second_sets,
            aggregate,
            anchors: results.anchors.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::keys::Agent::{Bc, Vdn};
    use crate::report::keys::Env::{Reference, Spread, Tag, TagPaper};
    use crate::report::keys::Mix::{Diversified, MixExpert};
    use crate::report::keys::Ratio::{Keep100, Keep40};
    use crate::report::render::{aggregate_csv, aggregate_rows, aggregate_section, AggregateRow};
    use crate::report::AGGREGATE_HEADER;

    fn scores(a: &Aggregate) -> &Scores {
        match a {
            Aggregate::Scored(s) => s,
            Aggregate::Skipped(why) => panic!("skipped: {why:?}"),
        }
    }

    fn iqm_of(s: &Scores, scope: Scope) -> Iqm {
        *s.iqms
            .iter()
            .find(|q| q.scope == scope)
            .unwrap_or_else(|| panic!("{scope:?} in {s:?}"))
    }

    /// BC in spread's Diversified row at 1.0 (3 seeds) and 0.4 (5), spread's anchors
    /// -30 and -10: scores 0.5, 0.45, 0.4 and 1.0, 0.9, 0.8, 0.7, 0.6.
    fn spread_fixture() -> Results {
        Results::default()
            .with(
                Cell::new(Spread, Diversified, Keep100, Bc),
                &[-20.0, -21.0, -22.0],
            )
            .with(
                Cell::new(Spread, Diversified, Keep40, Bc),
                &[-10.0, -12.0, -14.0, -16.0, -18.0],
            )
            .with_anchors(Spread, -30.0, -10.0)
    }

    #[test]
    fn the_aggregate_normalises_by_the_anchors() {
        let results = spread_fixture();
        let tag_counts = EnvSets::new(|_| false);
        let agg = aggregate(&results, &tag_counts);
        let s = scores(&agg);
        // 8 pooled scores: 2 cut at each end, the mean of 0.5, 0.6, 0.7, 0.8
        let ours = iqm_of(s, Scope::All);
        assert!(
            (ours.ours - 0.65).abs() < 1e-12 && ours.cells == 2,
            "{ours:?}"
        );
        let (lo, hi) = ours.ci;
        assert!(
            (0.4..0.65).contains(&lo) && 0.65 < hi && hi <= 1.0,
            "{lo} {hi}"
        );
        assert_eq!(iqm_of(s, Scope::Env(Spread)).ours, ours.ours);
        // the paper's -19.5 and -11.0: 0.525 and 0.95, nothing cut from two
        assert!((ours.paper - 0.7375).abs() < 1e-12);
        let rows = aggregate_rows(&agg);
        let paper = rows
            .iter()
            .find(|r| r.what == "iqm_paper" && r.env == "all")
            .unwrap();
        assert!(paper.ci.is_none() && paper.value == ours.paper);
        // seeds above the paper's: none of 3 at 1.0, 1 of 5 at 0.4
        assert!((s.prob_improvement.value - 0.1).abs() < 1e-12);
        // Δ paired by seed 0–2: 10, 9, 8 over the span 20
        let d = s.bc_delta.unwrap();
        assert!((d.value - 0.45).abs() < 1e-12 && d.cells == 1, "{d:?}");
        assert!(rows.iter().all(|r| r.env != "tag"), "no results, no row");
        let md = aggregate_section(&agg, &tag_counts);
        assert!(md.contains("| all envs | 2 |  |  | 0.650 ["), "{md}");
        assert!(
            md.contains("| Simple Spread | 2 | -30.0 | -10.0 | 0.650 ["),
            "{md}"
        );
        // the same bytes every time
        let again = aggregate(&results, &tag_counts);
        assert_eq!(aggregate_csv(&agg), aggregate_csv(&again));
        assert_eq!(md, aggregate_section(&again, &tag_counts));

        // results of tag, no anchors of tag: skipped, the files named
        let with_tag = results.with(Cell::new(Tag, MixExpert, Ratio::Keep80, Bc), &[30.0]);
        let agg = aggregate(&with_tag, &tag_counts);
        assert!(aggregate_rows(&agg).is_empty());
        let md = aggregate_section(&agg, &tag_counts);
        assert!(
            md.contains(
                "Skipped: no anchors file `tag/anchors/random.json`, `tag/anchors/expert.json`"
            ),
            "{md}"
        );
        let flat = with_tag.with_anchors(Tag, 5.0, 5.0);
        let agg = aggregate(&flat, &tag_counts);
        let md = aggregate_section(&agg, &tag_counts);
        assert!(
            agg == Aggregate::Skipped(Skip::FlatAnchors(vec![Tag]))
                && md.contains("`tag/anchors/expert.json`"),
            "{md}"
        );
        assert_eq!(aggregate_csv(&agg), format!("{AGGREGATE_HEADER}\n"));
    }

    #[test]
    fn tag_paper_is_the_tag_that_counts_once_it_has_results() {
        assert_eq!(
            (TagPaper.paper(), Tag.paper()),
            (Some(PaperEnv::Tag), Some(PaperEnv::Tag))
        );
        // the IQM streams: apart from each other and from all, prob_improvement and bc_delta
        let mut streams: Vec<u64> = Env::all().map(|e| e.stream()).collect();
        streams.extend([ALL_ENVS_STREAM, PROB_IMPROVEMENT_STREAM, BC_DELTA_STREAM]);
        streams.sort_unstable();
        streams.dedup();
        assert_eq!(streams.len(), Env::all().count() + 3);

        let before = EnvSets::new(|_| false);
        assert_eq!(before.tag(), Tag);
        assert_eq!(before.shown().collect::<Vec<_>>(), [Spread, Reference, Tag]);
        assert_eq!(before.title(Tag), "Simple Tag", "as before tag-paper");
        assert!(Env::PAPERS
            .iter()
            .all(|&e| before.counts(e) == (e != TagPaper)));

        let both = EnvSets::new(|e| e == TagPaper || e == Tag);
        assert_eq!(both.tag(), TagPaper);
        assert_eq!(both.shown().count(), 4);
        assert!(!both.counts(Tag) && both.counts(TagPaper) && both.counts(Spread));
        assert_eq!(both.title(Tag), "Simple Tag (scripted evader)");
        assert_eq!(both.title(TagPaper), "Simple Tag (the paper's prey)");
        assert_eq!(both.title(Spread), "Simple Spread");

        // tag without results is not shown once tag-paper counts
        let alone = EnvSets::new(|e| e == TagPaper);
        assert_eq!(
            alone.shown().collect::<Vec<_>>(),
            [Spread, Reference, TagPaper]
        );
    }

    #[test]
    fn the_aggregate_over_all_envs_leaves_tag_out_once_tag_paper_counts() {
        let results = spread_fixture()
            .with(Cell::new(TagPaper, Diversified, Keep100, Bc), &[30.0, 32.0])
            .with_anchors(TagPaper, 0.0, 40.0)
            .with_anchors(Tag, 0.0, 40.0);
        let both = EnvSets::new(|e| [Spread, TagPaper, Tag].contains(&e));
        let without_tag = aggregate_rows(&aggregate(&results, &both));
        let mut with_tag = results
            .with(Cell::new(Tag, Diversified, Keep100, Bc), &[10.0, 12.0])
            .with(Cell::new(Tag, Diversified, Keep40, Bc), &[20.0, 22.0]);
        let agg = aggregate(&with_tag, &both);
        let rows = aggregate_rows(&agg);
        let of = |rows: &[AggregateRow], env: &str| -> Vec<AggregateRow> {
            rows.iter().filter(|r| r.env == env).cloned().collect()
        };
        // tag's cells change nothing over all envs: the same cells, numbers and intervals
        assert_eq!(of(&rows, "all"), of(&without_tag, "all"));
        let s = scores(&agg);
        let cells = |s: &Scores| {
            (
                iqm_of(s, Scope::All).cells,
                s.prob_improvement.cells,
                s.bc_delta.unwrap().cells,
            )
        };
        assert_eq!(cells(s), (3, 3, 1));
        // and it has its own row, beside tag-paper's
        let tag = of(&rows, "tag");
        assert_eq!((tag.len(), tag[0].cells), (2, 2), "{tag:?}");
        assert_eq!(of(&rows, "tag-paper")[0].cells, 1);
        let md = aggregate_section(&agg, &both);
        assert!(
            md.contains("| Simple Tag (scripted evader) | 2 | 0.0 | 40.0 |"),
            "{md}"
        );
        assert!(
            md.contains("| Simple Tag (the paper's prey) | 1 | 0.0 | 40.0 |"),
            "{md}"
        );

        // without tag-paper's results tag counts
        with_tag.returns.retain(|c, _| c.env != TagPaper);
        let tag_counts = EnvSets::new(|e| e == Spread || e == Tag);
        let agg = aggregate(&with_tag, &tag_counts);
        assert_eq!(cells(scores(&agg)), (4, 4, 2));
        let md = aggregate_section(&agg, &tag_counts);
        assert!(md.contains("| Simple Tag | 2 | 0.0 | 40.0 |"), "{md}");
    }

    #[test]
    fn deltas_pair_seeds_and_cards_give_their_metrics() {
        // seeds 1 and 2 are at both ratios, 0 and 3 are not
        let mut results = Results::default();
        let row = Row {
            env: Reference,
            mix: MixExpert,
            agent: Vdn,
        };
        results
            .returns
            .insert(row.at(Keep100), vec![(0, -30.0), (1, -20.0), (2, -22.0)]);
        results
            .returns
            .insert(row.at(Keep40), vec![(1, -10.0), (2, -11.0), (3, 50.0)]);
        let card = |s| crate::report::read::CardMetrics {
            val_spearman: s,
            ..Default::default()
        };
        results.cards.insert(
            (Reference, MixExpert),
            vec![card(Some(0.5)), card(None), card(Some(0.7))],
        );
        let a = Analysis::new(&results);
        let d = a.deltas[&row];
        assert_eq!((d.n, d.mean), (2, 10.5));
        assert!((d.half_width.unwrap() - crate::stats::t_975(1) * 0.5).abs() < 1e-12);
        assert_eq!(a.deltas.len(), 1);
        let rm = a.reward_models[&(Reference, MixExpert)];
        assert_eq!(rm.cards, 3);
        assert_eq!(
            rm.spearman.map(|c| c.n),
            Some(2),
            "the cards with the metric"
        );
        assert!((rm.spearman.unwrap().mean - 0.6).abs() < 1e-12);
        assert_eq!(rm.pearson, None);
        assert_eq!(a.seed_range, Some((3, 3)));
        assert_eq!(a.envs.shown().collect::<Vec<_>>(), [Spread, Reference, Tag]);
    }
}
