//! tables.md, cells.csv and aggregate.csv as text, from an [`Analysis`] (and the
//! paper's numbers, shown beside ours even where we have none).

use std::fmt::Write as _;

use super::analysis::{Aggregate, Analysis, Comparison, EnvSets, Scope, Skip};
use super::keys::{Agent, Cell, Env, Mix, Ratio, Row};
use super::paper;
use super::plots;
use super::{AGGREGATE_HEADER, BOOTSTRAP_RESAMPLES, CELLS_HEADER};
use crate::stats::MeanCi;

/// `mean ± half-width` at `d` decimals, the mean alone for one seed; `sign` forces a
/// leading + on the mean.
pub fn mean_pm(ci: &MeanCi, d: usize, sign: bool) -> String {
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

/// "3 seeds", "1–3 seeds": how many seeds the cells with results have.
pub fn seeds_phrase(range: Option<(usize, usize)>) -> String {
    match range {
        Some((1, 1)) => "1 seed".into(),
        Some((a, b)) if a == b => format!("{a} seeds"),
        Some((a, b)) => format!("{a}–{b} seeds"),
        None => "no results yet".into(),
    }
}

/// The bold title of `agent`'s table in `env`.
fn table_title(env: Env, agent: Agent) -> String {
    match (agent, env.paper().and_then(|p| p.table(agent))) {
        (Agent::Bc, Some(n)) => format!("Table {n}: IL agents (BC, greedy)"),
        (Agent::Vdn, Some(n)) => format!("Table {n}: VDN agents with IL as reference"),
        (Agent::Bc, None) => "IL agents (BC, greedy)".to_string(),
        (Agent::Vdn, None) => "VDN agents with IL as reference".to_string(),
        (Agent::BcSample, _) => {
            "IL agents, sampled actions (the reference code's protocol)".to_string()
        }
    }
}

/// `agent`'s table in `env`: a row per mix, a column per ratio, and Δ 1.0 → 0.4.
pub fn table(out: &mut String, a: &Analysis, env: Env, agent: Agent) {
    let _ = writeln!(out, "**{}**\n", table_title(env, agent));
    let _ = writeln!(out, "| filter ratio | 1.0 | 0.8 | 0.6 | 0.4 | Δ 1.0→0.4 |");
    let _ = writeln!(out, "|---|---|---|---|---|---|");
    for mix in Mix::ALL {
        let row = Row { env, mix, agent };
        let cells: Vec<String> = Ratio::ALL
            .into_iter()
            .map(|r| cell(a.cells.get(&row.at(r)), paper::number(row.at(r))))
            .collect();
        let delta = a
            .deltas
            .get(&row)
            .map_or("–".to_string(), |d| mean_pm(d, 1, true));
        let _ = writeln!(out, "| {} | {} | {delta} |", mix.label(), cells.join(" | "));
    }
    let _ = writeln!(out);
}

/// What an env the paper did not run has instead of the paper's numbers.
fn beyond(out: &mut String, a: &Analysis, env: Env) {
    let anchors = a.anchors.get(&env).copied().unwrap_or_default();
    let f = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:.1}"));
    let _ = writeln!(
        out,
        "The paper did not run this env: no numbers in brackets, and its cells are not \
         counted against the paper or in the aggregate. Its anchors: uniform random {}, \
         the shipped expert {} (`{}/anchors/`).\n",
        f(anchors.random),
        f(anchors.expert),
        env.dir()
    );
}

/// `env`'s reward models, one row per mix with a card (nothing without).
fn reward_models(out: &mut String, a: &Analysis, env: Env) {
    let rows: Vec<_> = a
        .reward_models
        .iter()
        .filter(|((e, _), _)| *e == env)
        .collect();
    if rows.is_empty() {
        return;
    }
    out.push_str("**Reward models (held-out episodes)**\n\n| dataset | pair accuracy | vs noiseless | Pearson | Spearman | seeds |\n|---|---|---|---|---|---|\n");
    let f = |c: &Option<MeanCi>| c.map_or("–".to_string(), |c| mean_pm(&c, 3, false));
    for ((_, mix), rm) in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} |",
            mix.label(),
            f(&rm.pair_accuracy),
            f(&rm.true_order_accuracy),
            f(&rm.pearson),
            f(&rm.spearman),
            rm.cards
        );
    }
    out.push('\n');
}

/// The "Against the paper" section: our means and intervals against the paper's
/// numbers over its 72 cells, and a sentence for each shown env that does not count.
pub fn against_the_paper(out: &mut String, a: &Analysis) {
    let Comparison {
        with,
        multi,
        matched,
        above,
        below,
        misses,
    } = &a.against_the_paper;
    let tag = if a.envs.tag() == Env::TagPaper {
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
        for m in misses {
            let Cell {
                env,
                mix,
                ratio,
                agent,
            } = m.cell;
            let _ = writeln!(
                out,
                "- {} / {} / {} / {}: {} vs {:.1}",
                env.dir(),
                mix.dir(),
                ratio.dir(),
                agent.name(),
                mean_pm(&m.ours, 1, false),
                m.paper
            );
        }
        out.push('\n');
    }
    for (e, c) in &a.second_sets {
        let _ = writeln!(
            out,
            "{}, `{}`, is a second set, not counted against the paper (neither above nor \
             in the aggregate's all-envs rows): our mean matches or beats the paper's in {} of its \
             {} cells with results; the interval is above the paper's in {} and below it in {} \
             of {}.\n",
            a.envs.title(*e),
            e.dir(),
            c.matched,
            c.with,
            c.above,
            c.below,
            c.multi
        );
    }
}

/// The aggregate's section of tables.md (with why, when it is skipped).
pub fn aggregate_section(aggregate: &Aggregate, envs: &EnvSets) -> String {
    let mut out = String::from("## Aggregate (rliable)\n\n");
    let scores = match aggregate {
        Aggregate::Scored(scores) => scores,
        Aggregate::Skipped(skip) => {
            let why = match skip {
                Skip::MissingAnchors(files) => format!(
                    "no anchors file {} (`mpeds eval --json` of the uniform-random policy and \
                     of the shipped expert, on the eval protocol of the cells)",
                    files
                        .iter()
                        .map(|(e, which)| format!("`{}/anchors/{}.json`", e.dir(), which.name()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                Skip::FlatAnchors(flat) => format!(
                    "the expert does not score above the random policy in {}: nothing to \
                     normalise by",
                    flat.iter()
                        .map(|e| format!("`{}/anchors/expert.json`", e.dir()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                Skip::NoResults => "no BC or VDN results".to_string(),
            };
            let _ = writeln!(out, "Skipped: {why}.\n");
            return out;
        }
    };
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
    for q in &scores.iqms {
        let (label, random, expert) = match (q.scope, q.anchors) {
            (Scope::Env(e), Some(a)) => (
                envs.title(e),
                format!("{:.1}", a.random),
                format!("{:.1}", a.expert),
            ),
            _ => ("all envs", String::new(), String::new()),
        };
        let _ = writeln!(
            out,
            "| {label} | {} | {random} | {expert} | {} | {:.3} |",
            q.cells,
            interval(q.ours, q.ci),
            q.paper
        );
    }
    out.push('\n');
    let p = &scores.prob_improvement;
    let _ = writeln!(
        out,
        "P(ours > paper): per cell the share of our seeds above the paper's value, averaged \
         over the {} cells: {}.\n",
        p.cells,
        interval(p.value, p.ci)
    );
    if let Some(d) = &scores.bc_delta {
        let (value, (lo, hi)) = (d.value, d.ci);
        let _ = writeln!(
            out,
            "The filtering effect, BC's Δ 1.0→0.4 paired by seed in normalised units, mean \
             over the {} (env, mix) rows: {value:+.3} [{lo:+.3}, {hi:+.3}].\n",
            d.cells
        );
    }
    out
}

/// tables.md's text (`note` as its first line of context), the plots linked by the
/// names [`plots::file_name`] gives them.
pub fn tables_md(a: &Analysis, note: Option<&str>) -> String {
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
        seeds_phrase(a.seed_range)
    );
    for env in a.envs.shown() {
        let _ = writeln!(out, "## {}\n", a.envs.title(env));
        if env.paper().is_none() {
            beyond(&mut out, a, env);
        }
        for agent in [Agent::Bc, Agent::Vdn, Agent::BcSample] {
            table(&mut out, a, env, agent);
        }
        reward_models(&mut out, a, env);
        for agent in plots::AGENTS {
            let (name, title) = (plots::file_name(env, agent), plots::title(agent));
            let _ = writeln!(out, "![{} {title}]({name})", env.dir());
        }
        out.push('\n');
    }
    against_the_paper(&mut out, a);
    out.push_str(&aggregate_section(&a.aggregate, &a.envs));
    format!("{}\n", out.trim_end())
}

/// cells.csv's text: a row per cell with at least one seed, in table order.
pub fn cells_csv(a: &Analysis) -> String {
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v}"));
    let mut csv = format!("{CELLS_HEADER}\n");
    for (&c, ci) in &a.cells {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            c.env.dir(),
            c.mix.dir(),
            c.ratio.dir(),
            c.agent.name(),
            ci.mean,
            opt(ci.low()),
            opt(ci.high()),
            ci.n,
            opt(paper::number(c))
        );
    }
    csv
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

/// aggregate.csv's lines: each IQM ours then the paper's, then P(ours > paper) and
/// the filtering effect; none when the aggregate is skipped.
pub fn aggregate_rows(aggregate: &Aggregate) -> Vec<AggregateRow> {
    let Aggregate::Scored(s) = aggregate else {
        return Vec::new();
    };
    let mut rows = Vec::new();
    for q in &s.iqms {
        let env = match q.scope {
            Scope::All => "all",
            Scope::Env(e) => e.dir(),
        };
        rows.push(AggregateRow {
            what: "iqm_ours",
            env,
            value: q.ours,
            ci: Some(q.ci),
            cells: q.cells,
        });
        rows.push(AggregateRow {
            what: "iqm_paper",
            env,
            value: q.paper,
            ci: None,
            cells: q.cells,
        });
    }
    let p = &s.prob_improvement;
    rows.push(AggregateRow {
        what: "prob_improvement",
        env: "all",
        value: p.value,
        ci: Some(p.ci),
        cells: p.cells,
    });
    if let Some(d) = &s.bc_delta {
        rows.push(AggregateRow {
            what: "bc_delta",
            env: "all",
            value: d.value,
            ci: Some(d.ci),
            cells: d.cells,
        });
    }
    rows
}

/// aggregate.csv's text.
pub fn aggregate_csv(aggregate: &Aggregate) -> String {
    let mut csv = format!("{AGGREGATE_HEADER}\n");
    for r in aggregate_rows(aggregate) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::analysis::summary;
    use crate::report::keys::Agent::{Bc, BcSample};
    use crate::report::keys::Env::{Reference, Spread, Tag, TagPaper};
    use crate::report::keys::Mix::{Diversified, MixExpert, PureExpert};
    use crate::report::keys::Ratio::{Keep100, Keep40, Keep60, Keep80};
    use crate::report::read::Results;

    fn seeds(values: &[f64]) -> Vec<(u64, f64)> {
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
        let c = |mix, ratio| Cell::new(Reference, mix, ratio, Bc);
        let mut results = Results::default()
            .with(c(Diversified, Keep100), &[-20.0])
            .with(c(Diversified, Keep80), &[-15.0])
            .with(c(Diversified, Keep40), &[-12.5])
            .with(c(PureExpert, Keep100), &[-11.0]);
        // paired by seed: seeds 1 and 2 are at both ratios, 0 and 3 are not
        let r = &mut results.returns;
        r.insert(
            c(MixExpert, Keep100),
            vec![(0, -30.0), (1, -20.0), (2, -22.0)],
        );
        r.insert(
            c(MixExpert, Keep40),
            vec![(1, -10.0), (2, -11.0), (3, 50.0)],
        );
        let a = Analysis::new(&results);
        let mut out = String::new();
        table(&mut out, &a, Reference, Bc);
        assert!(
            out.starts_with("**Table 3: IL agents (BC, greedy)**\n\n"),
            "{out}"
        );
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
        // bc-sample's table has no paper numbers
        let mut out = String::new();
        table(&mut out, &a, Reference, BcSample);
        assert!(out.contains("| Diversified | – | – | – | – | – |"), "{out}");
    }

    #[test]
    fn cells_csv_has_a_row_per_cell_with_results() {
        let results = Results::default()
            .with(
                Cell::new(Spread, Diversified, Keep100, Bc),
                &[-20.0, -21.0, -22.0],
            )
            .with(Cell::new(Spread, Diversified, Keep100, BcSample), &[-20.5])
            .with(Cell::new(Tag, PureExpert, Keep40, Bc), &[36.0, 37.0]);
        let csv = cells_csv(&Analysis::new(&results));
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
    fn cells_csv_gives_tag_paper_the_papers_tag() {
        let results = Results::default()
            .with(Cell::new(TagPaper, MixExpert, Keep60, Bc), &[36.0])
            .with(Cell::new(Tag, MixExpert, Keep60, Bc), &[35.0]);
        assert_eq!(
            cells_csv(&Analysis::new(&results)),
            format!(
                "{CELLS_HEADER}\n\
                 tag-paper,mix-expert,0.6,bc,36,,,1,37\n\
                 tag,mix-expert,0.6,bc,35,,,1,37\n"
            )
        );
    }

    #[test]
    fn the_seed_count_is_stated() {
        let c = |ratio| Cell::new(Spread, Diversified, ratio, Bc);
        let phrase = |r: &Results| seeds_phrase(Analysis::new(r).seed_range);
        let mut r = Results::default();
        assert_eq!(phrase(&r), "no results yet");
        r = r.with(c(Keep100), &[1.0]);
        assert_eq!(phrase(&r), "1 seed");
        r = r.with(c(Keep80), &[1.0, 2.0, 3.0]);
        assert_eq!(phrase(&r), "1–3 seeds");
        r = r.with(c(Keep100), &[1.0, 2.0, 3.0]);
        assert_eq!(phrase(&r), "3 seeds");
    }

    #[test]
    fn against_the_paper_counts_tag_paper_and_names_tag_a_second_set() {
        let c = |env, mix| Cell::new(env, mix, Keep100, Bc);
        let mut results = Results::default()
            .with(c(Spread, Diversified), &[-21.0, -21.1, -21.2]) // clearly below the paper's -19.5
            .with(c(TagPaper, Diversified), &[30.0, 31.0, 32.0]) // above its 26.6
            .with(c(Tag, Diversified), &[20.0, 20.2]) // clearly below it
            .with(c(Tag, MixExpert), &[40.0]); // above its 30.5, no interval
        let mut md = String::new();
        against_the_paper(&mut md, &Analysis::new(&results));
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
        results.returns.retain(|c, _| c.env != TagPaper);
        let mut md = String::new();
        against_the_paper(&mut md, &Analysis::new(&results));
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
    fn an_env_beyond_the_paper_has_its_tables_without_the_papers_numbers() {
        let spread4 = Env::of(crate::env::EnvKind::SpreadN(4));
        let paper_only = Results::default()
            .with(Cell::new(Spread, Diversified, Keep100, Bc), &[-20.0, -21.0])
            .with(Cell::new(Spread, Diversified, Keep40, Bc), &[-15.0, -16.0])
            .with_anchors(Spread, -27.5, -9.9);
        let both = paper_only
            .clone()
            .with(
                Cell::new(spread4, Diversified, Keep100, Bc),
                &[-30.0, -31.0],
            )
            .with(Cell::new(spread4, Diversified, Keep40, Bc), &[-25.0, -27.0])
            .with_anchors(spread4, -38.0, -19.3);
        let (before, after) = (Analysis::new(&paper_only), Analysis::new(&both));
        assert_eq!(
            after.envs.shown().collect::<Vec<_>>(),
            [Spread, Reference, Tag, spread4]
        );
        assert!(!after.envs.counts(spread4) && !after.envs.second(spread4));
        // nothing of the paper's changes: the comparison, its second sets, the aggregate
        assert_eq!(after.against_the_paper, before.against_the_paper);
        assert!(after.second_sets.is_empty());
        assert_eq!(after.aggregate, before.aggregate);

        let md = tables_md(&after, None);
        let section = &md[md
            .find("## Simple Spread with 4 agents (beyond the paper)")
            .unwrap()..];
        let section = &section[..section.find("## Against the paper").unwrap()];
        assert!(section.contains("**IL agents (BC, greedy)**"), "{section}");
        assert!(
            section.contains("**VDN agents with IL as reference**"),
            "{section}"
        );
        assert!(!section.contains("Table "), "{section}");
        assert!(section.contains("uniform random -38.0, the shipped expert -19.3"));
        assert!(
            section.contains("| Diversified | -30.5 ± 6.4 | – | – | -26.0 ± 12.7 | +4.5 ± 6.4 |"),
            "no brackets: {section}"
        );
        assert!(
            section.contains("![spread-4 BC](spread-4-bc.svg)"),
            "{section}"
        );
        assert!(cells_csv(&after).contains("\nspread-4,diversified,0.4,bc,-26,"));
        // its plot has our lines alone
        let lines = plots::lines(&after, spread4, Bc);
        assert_eq!(lines.len(), Mix::ALL.len());
        assert!(lines.iter().all(|l| !l.dashed));
    }
}
