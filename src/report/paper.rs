//! The paper's numbers: its Tables 2–4 (IL, greedy BC) and 5–7 (VDN with IL as
//! reference), one row per cell in paper.csv beside this file.
//!
//! The tag tables are garbled in the paper's text (the 0.4 column is printed after
//! the Diversified row); paper.csv's tag 0.4 values are that run of three numbers in
//! row order.

use std::collections::BTreeMap;
use std::sync::LazyLock;

use super::keys::{Agent, Cell, Mix, PaperEnv, Ratio};

const CSV: &str = include_str!("paper.csv");
const HEADER: &str = "env,mix,ratio,agent,value";

/// A cell of the paper's tables: its env is one of the paper's three.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct PaperCell {
    pub env: PaperEnv,
    pub mix: Mix,
    pub ratio: Ratio,
    pub agent: Agent,
}

/// Every cell of the paper's six tables.
pub type PaperNumbers = BTreeMap<PaperCell, f64>;

// paper.csv is compiled in, so a broken file is a bug of the build: the unit tests
// parse it, and a panic here names the line.
static PAPER: LazyLock<PaperNumbers> =
    LazyLock::new(|| parse(CSV).unwrap_or_else(|e| panic!("src/report/paper.csv: {e}")));

/// The paper's number for `cell` (either tag's is the paper's tag); `None` for
/// bc-sample, which the paper does not report, and for envs beyond the paper.
pub fn number(cell: Cell) -> Option<f64> {
    PAPER
        .get(&PaperCell {
            env: cell.env.paper()?,
            mix: cell.mix,
            ratio: cell.ratio,
            agent: cell.agent,
        })
        .copied()
}

fn find<T: Copy>(all: &[T], name: impl Fn(T) -> &'static str, s: &str) -> Option<T> {
    all.iter().copied().find(|&x| name(x) == s)
}

/// paper.csv's text as numbers: every (env, mix, ratio) of bc and vdn exactly once.
pub fn parse(text: &str) -> Result<PaperNumbers, String> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    match lines.next() {
        Some((_, HEADER)) => {}
        other => return Err(format!("line 1: {other:?} is not the header {HEADER}")),
    }
    let mut numbers = PaperNumbers::new();
    for (n, line) in lines {
        let bad = |what: &str| format!("line {n}: {what}: {line}");
        let f: Vec<&str> = line.split(',').collect();
        let [env, mix, ratio, agent, value] = f[..] else {
            return Err(bad("not 5 columns"));
        };
        let cell = PaperCell {
            env: find(&PaperEnv::ALL, PaperEnv::name, env).ok_or_else(|| bad("env"))?,
            mix: find(&Mix::ALL, Mix::dir, mix).ok_or_else(|| bad("mix"))?,
            ratio: find(&Ratio::ALL, Ratio::dir, ratio).ok_or_else(|| bad("ratio"))?,
            agent: find(&Agent::PAPER, Agent::name, agent).ok_or_else(|| bad("agent"))?,
        };
        let value: f64 = value.parse().map_err(|_| bad("value"))?;
        if numbers.insert(cell, value).is_some() {
            return Err(bad("a second row for this cell"));
        }
    }
    let expected = PaperEnv::ALL.len() * Mix::ALL.len() * Ratio::ALL.len() * Agent::PAPER.len();
    if numbers.len() != expected {
        return Err(format!("{} cells, not {expected}", numbers.len()));
    }
    Ok(numbers)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::keys::Env;

    /// `[env][mix][ratio]`, as report.rs held them before paper.csv.
    type Grid = [[[f64; 4]; 3]; 3];
    const IL: Grid = [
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
    const VDN: Grid = [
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

    #[test]
    fn paper_csv_is_the_papers_tables() {
        let parsed = parse(CSV).unwrap();
        let mut expected = PaperNumbers::new();
        for (agent, grid) in [(Agent::Bc, &IL), (Agent::Vdn, &VDN)] {
            for (e, env) in PaperEnv::ALL.into_iter().enumerate() {
                for (m, mix) in Mix::ALL.into_iter().enumerate() {
                    for (r, ratio) in Ratio::ALL.into_iter().enumerate() {
                        let cell = PaperCell {
                            env,
                            mix,
                            ratio,
                            agent,
                        };
                        expected.insert(cell, grid[e][m][r]);
                    }
                }
            }
        }
        // bitwise: the text -19.5 and the literal are the same f64
        let bits = |n: &PaperNumbers| n.iter().map(|(c, v)| (*c, v.to_bits())).collect::<Vec<_>>();
        assert_eq!(bits(&parsed), bits(&expected));
    }

    #[test]
    fn both_tags_read_the_papers_tag_and_bc_sample_has_none() {
        let cell = |env, agent| Cell::new(env, Mix::MixExpert, Ratio::Keep60, agent);
        assert_eq!(number(cell(Env::TagPaper, Agent::Bc)), Some(37.0));
        assert_eq!(number(cell(Env::Tag, Agent::Bc)), Some(37.0));
        assert_eq!(number(cell(Env::Reference, Agent::Vdn)), Some(-18.6));
        assert_eq!(number(cell(Env::Spread, Agent::BcSample)), None);
    }

    #[test]
    fn a_broken_table_is_refused() {
        let mut lines: Vec<&str> = CSV.lines().collect();
        let last = lines.pop().unwrap();
        assert!(parse(&lines.join("\n")).unwrap_err().contains("71 cells"));
        lines.push(lines[1]);
        assert!(parse(&lines.join("\n")).unwrap_err().contains("second row"));
        lines.pop();
        lines.push("tag,pure-expert,0.4,bc-sample,1");
        assert!(parse(&lines.join("\n")).unwrap_err().contains("agent"));
        lines.pop();
        lines.push(last);
        assert!(parse(&lines.join("\n")).is_ok());
        assert!(parse(&CSV.replacen("value", "v", 1)).is_err());
    }
}
