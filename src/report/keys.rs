//! The typed keys of a report: which env, mix, filter ratio and agent a number is
//! for. Each enum's `ALL` is in table order, and the derived `Ord` agrees with it, so
//! a `BTreeMap<Cell, _>` walks the cells in the order the tables and CSVs list them.

use crate::env::EnvKind;

/// An env of the report: a directory of a results directory. The paper's envs come
/// first; any other simulated env (speaker-listener, spread:4, …) is `Beyond`: its
/// tables have no paper numbers and it is not counted against the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Env {
    Spread,
    Reference,
    /// Simple Tag against the paper's own learned prey.
    TagPaper,
    /// Simple Tag against mpeds' scripted evader.
    Tag,
    /// An env the paper did not run.
    Beyond(EnvKind),
}

impl Env {
    /// The envs that play one of the paper's envs, in table order.
    pub const PAPERS: [Env; 4] = [Env::Spread, Env::Reference, Env::TagPaper, Env::Tag];

    /// Every env a results directory can hold, in table order: the paper's, then the
    /// others in `env list`'s order.
    pub fn all() -> impl Iterator<Item = Env> {
        Env::PAPERS.into_iter().chain(
            EnvKind::ALL
                .into_iter()
                .map(Env::of)
                .filter(|e| e.paper().is_none()),
        )
    }

    /// The report's env of a simulated env.
    pub fn of(kind: EnvKind) -> Env {
        match kind {
            EnvKind::Spread => Env::Spread,
            EnvKind::Reference => Env::Reference,
            EnvKind::TagPaper => Env::TagPaper,
            EnvKind::Tag => Env::Tag,
            other => Env::Beyond(other),
        }
    }

    /// Its directory in a results directory, and cells.csv's `env`.
    pub fn dir(self) -> &'static str {
        match self {
            Env::Spread => "spread",
            Env::Reference => "reference",
            Env::TagPaper => "tag-paper",
            Env::Tag => "tag",
            Env::Beyond(kind) => kind.dir(),
        }
    }

    /// The title of its section once both tags can be shown (see `EnvSets::title`).
    pub fn name(self) -> &'static str {
        match self {
            Env::Spread => "Simple Spread",
            Env::Reference => "Simple Reference",
            Env::TagPaper => "Simple Tag (the paper's prey)",
            Env::Tag => "Simple Tag (scripted evader)",
            Env::Beyond(EnvKind::SpeakerListener) => "Simple Speaker Listener (beyond the paper)",
            Env::Beyond(EnvKind::SpreadN(n)) => SPREAD_TITLES
                .get(n as usize)
                .copied()
                .unwrap_or("Simple Spread"),
            Env::Beyond(kind) => kind.name(),
        }
    }

    /// The env of the paper it is compared with: both tags play the paper's tag.
    pub fn paper(self) -> Option<PaperEnv> {
        match self {
            Env::Spread => Some(PaperEnv::Spread),
            Env::Reference => Some(PaperEnv::Reference),
            Env::TagPaper | Env::Tag => Some(PaperEnv::Tag),
            Env::Beyond(_) => None,
        }
    }

    /// The bootstrap stream of its IQM in the aggregate. Fixed per env rather than by
    /// position, so that tag-paper's arrival left the other envs' intervals the same
    /// bytes; apart from the aggregate's other streams (0, 4, 5). An env beyond the
    /// paper has no IQM (no paper cells); its stream is past theirs all the same.
    pub fn stream(self) -> u64 {
        match self {
            Env::Spread => 1,
            Env::Reference => 2,
            Env::TagPaper => 6,
            Env::Tag => 3,
            Env::Beyond(kind) => {
                100 + EnvKind::ALL.iter().position(|&k| k == kind).unwrap_or(0) as u64
            }
        }
    }
}

/// The section titles of spread:N, by N.
const SPREAD_TITLES: [&str; 9] = [
    "",
    "",
    "Simple Spread with 2 agents (beyond the paper)",
    "Simple Spread",
    "Simple Spread with 4 agents (beyond the paper)",
    "Simple Spread with 5 agents (beyond the paper)",
    "Simple Spread with 6 agents (beyond the paper)",
    "Simple Spread with 7 agents (beyond the paper)",
    "Simple Spread with 8 agents (beyond the paper)",
];

/// An env of the paper (its Tables 2–7 have three).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PaperEnv {
    Spread,
    Reference,
    Tag,
}

impl PaperEnv {
    pub const ALL: [PaperEnv; 3] = [PaperEnv::Spread, PaperEnv::Reference, PaperEnv::Tag];

    /// Its name in paper.csv.
    pub fn name(self) -> &'static str {
        match self {
            PaperEnv::Spread => "spread",
            PaperEnv::Reference => "reference",
            PaperEnv::Tag => "tag",
        }
    }

    /// The number of the paper's table of `agent` in this env (bc-sample has none:
    /// the paper reports greedy IL only).
    pub fn table(self, agent: Agent) -> Option<u32> {
        let first = match agent {
            Agent::Bc => 2,
            Agent::Vdn => 5,
            Agent::BcSample => return None,
        };
        Some(
            first
                + match self {
                    PaperEnv::Spread => 0,
                    PaperEnv::Reference => 1,
                    PaperEnv::Tag => 2,
                },
        )
    }
}

/// A data mix (the paper's Table 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Mix {
    Diversified,
    MixExpert,
    PureExpert,
}

impl Mix {
    pub const ALL: [Mix; 3] = [Mix::Diversified, Mix::MixExpert, Mix::PureExpert];

    /// Its directory, and its name in cells.csv and paper.csv.
    pub fn dir(self) -> &'static str {
        match self {
            Mix::Diversified => "diversified",
            Mix::MixExpert => "mix-expert",
            Mix::PureExpert => "pure-expert",
        }
    }

    /// Its row label in tables.md and its name in the plots' legends.
    pub fn label(self) -> &'static str {
        match self {
            Mix::Diversified => "Diversified",
            Mix::MixExpert => "Mix-Expert",
            Mix::PureExpert => "Pure-Expert",
        }
    }

    /// Its colour in the plots: ours and the paper's line of a mix share it.
    pub fn colour(self) -> usize {
        self as usize
    }
}

/// A filter ratio: the share of the data, best first by the learned reward, that the
/// agents were trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Ratio {
    Keep100,
    Keep80,
    Keep60,
    Keep40,
}

impl Ratio {
    pub const ALL: [Ratio; 4] = [Ratio::Keep100, Ratio::Keep80, Ratio::Keep60, Ratio::Keep40];

    /// Its directory, and its name in cells.csv and paper.csv.
    pub fn dir(self) -> &'static str {
        match self {
            Ratio::Keep100 => "1.0",
            Ratio::Keep80 => "0.8",
            Ratio::Keep60 => "0.6",
            Ratio::Keep40 => "0.4",
        }
    }

    /// The plots' x.
    pub fn value(self) -> f64 {
        match self {
            Ratio::Keep100 => 1.0,
            Ratio::Keep80 => 0.8,
            Ratio::Keep60 => 0.6,
            Ratio::Keep40 => 0.4,
        }
    }
}

/// An agent evaluated in every cell: its result file is `<name>.json`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Agent {
    /// Behaviour cloning on the filtered data, acting greedily (the paper's IL).
    Bc,
    /// The same BC model, sampling its actions (the reference code's protocol).
    BcSample,
    /// Offline VDN fine-tuned with that BC model as its reference (the paper's VDN).
    Vdn,
}

impl Agent {
    pub const ALL: [Agent; 3] = [Agent::Bc, Agent::BcSample, Agent::Vdn];
    /// The agents the paper reports, and so the ones compared with it.
    pub const PAPER: [Agent; 2] = [Agent::Bc, Agent::Vdn];

    /// Its name in cells.csv and paper.csv.
    pub fn name(self) -> &'static str {
        match self {
            Agent::Bc => "bc",
            Agent::BcSample => "bc-sample",
            Agent::Vdn => "vdn",
        }
    }

    /// Its result file in a seed directory.
    pub fn file(self) -> String {
        format!("{}.json", self.name())
    }
}

/// One cell of the tables: an agent's result in an env, on a mix filtered at a ratio.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Cell {
    pub env: Env,
    pub mix: Mix,
    pub ratio: Ratio,
    pub agent: Agent,
}

impl Cell {
    pub fn new(env: Env, mix: Mix, ratio: Ratio, agent: Agent) -> Cell {
        Cell {
            env,
            mix,
            ratio,
            agent,
        }
    }

    /// Every cell of the envs that play the paper's, in table order.
    pub fn all() -> impl Iterator<Item = Cell> {
        Env::PAPERS.into_iter().flat_map(|env| {
            Mix::ALL.into_iter().flat_map(move |mix| {
                Ratio::ALL.into_iter().flat_map(move |ratio| {
                    Agent::ALL
                        .into_iter()
                        .map(move |agent| Cell::new(env, mix, ratio, agent))
                })
            })
        })
    }

    /// Its row of a table (the cell without its ratio).
    pub fn row(self) -> Row {
        Row {
            env: self.env,
            mix: self.mix,
            agent: self.agent,
        }
    }
}

/// A row of a table: one agent in one env on one mix, over the ratios.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Row {
    pub env: Env,
    pub mix: Mix,
    pub agent: Agent,
}

impl Row {
    pub fn at(self, ratio: Ratio) -> Cell {
        Cell::new(self.env, self.mix, ratio, self.agent)
    }
}

/// One cell's results: (seed, value) for every seed with a file, by seed.
pub type Seeds = Vec<(u64, f64)>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_derived_order_is_the_table_order() {
        let all: Vec<Cell> = Cell::all().collect();
        assert_eq!(all.len(), 4 * 3 * 4 * 3);
        assert!(all.windows(2).all(|w| w[0] < w[1]));
        let envs: Vec<Env> = Env::all().collect();
        assert!(envs.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(&envs[..4], &Env::PAPERS);
        assert_eq!(
            Env::PAPERS.map(Env::dir),
            ["spread", "reference", "tag-paper", "tag"]
        );
        // Each env once, the paper's by their own variant; spread:4 in spread-4.
        assert_eq!(envs.len(), EnvKind::ALL.len());
        assert_eq!(Env::of(EnvKind::Spread), Env::Spread);
        assert_eq!(Env::of(EnvKind::SpreadN(4)).dir(), "spread-4");
        assert_eq!(Env::of(EnvKind::SpreadN(4)).paper(), None);
        assert!(envs
            .iter()
            .all(|e| !e.dir().is_empty() && !e.dir().contains(':')));
        let mut streams: Vec<u64> = envs.iter().map(|e| e.stream()).collect();
        streams.sort_unstable();
        streams.dedup();
        assert_eq!(streams.len(), envs.len());
        assert_eq!(Ratio::ALL.map(Ratio::dir), ["1.0", "0.8", "0.6", "0.4"]);
        assert!(Ratio::ALL
            .iter()
            .all(|r| r.dir().parse::<f64>() == Ok(r.value())));
        assert_eq!(Mix::ALL.map(Mix::colour), [0, 1, 2]);
    }

    #[test]
    fn table_numbers_are_the_papers() {
        let n = |e: PaperEnv, a| e.table(a);
        assert_eq!(
            PaperEnv::ALL.map(|e| n(e, Agent::Bc)),
            [Some(2), Some(3), Some(4)]
        );
        assert_eq!(
            PaperEnv::ALL.map(|e| n(e, Agent::Vdn)),
            [Some(5), Some(6), Some(7)]
        );
        assert_eq!(n(PaperEnv::Tag, Agent::BcSample), None);
        assert_eq!(
            (Env::TagPaper.paper(), Env::Tag.paper()),
            (Some(PaperEnv::Tag), Some(PaperEnv::Tag))
        );
    }
}
