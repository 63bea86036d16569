//! How well people label, from their journals alone: per annotator the answers,
//! tie and skip rates, median answer time, agreement and Cohen's κ with the others
//! on the pairs both answered, and accuracy on gold pairs when the dataset has a
//! gold set; for the team, Fleiss' κ over the pairs answered by two or more.
//!
//! An answer counts for a pair in one of three categories, seen from the pair's
//! smaller episode id (so `a`/`b` order on the page does not matter): the first is
//! better, the second is better, a tie. Skips are no category. Gold answers are left
//! out of agreement and κ (everyone sees the same gold pairs; they would inflate
//! both); they count only towards gold accuracy. A person who answered one pair
//! twice (journals of earlier query sets) counts with the last answer.
//!
//! Ground truth is not read here: gold accuracy compares with gold.json.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use serde::Serialize;

use super::annotations::{read_journals, Answer, Choice};
use super::gold::GoldSet;
use super::Result;
use crate::prefs::unordered;
use crate::stats::{cohen_kappa, fleiss_kappa, median};

/// Two annotators need this many shared pairs for their κ to enter each one's
/// mean κ (fewer: too noisy to rank a person by; the pairwise row still shows it).
pub const MIN_SHARED_FOR_KAPPA: u64 = 10;

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct AnnotatorQuality {
    pub annotator: String,
    /// Every line of the journal, gold and skips included.
    pub answers: u64,
    pub ties: u64,
    pub skips: u64,
    /// ties / answers and skips / answers.
    pub tie_rate: f64,
    pub skip_rate: f64,
    /// Gold answers that chose (a, b or tie; skips left out), and how many of them
    /// chose the better episode (a tie on a gold pair is wrong).
    pub gold_answered: u64,
    pub gold_correct: u64,
    /// gold_correct / gold_answered; null without a gold set or a gold answer.
    pub gold_accuracy: Option<f64>,
    /// Median of answered_at_ms − shown_at_ms over every answer.
    pub median_answer_ms: Option<f64>,
    /// Mean of Cohen's κ with each other annotator sharing at least
    /// [`MIN_SHARED_FOR_KAPPA`] pairs, weighted by the pairs shared.
    pub kappa: Option<f64>,
    /// Share of the answers on pairs shared with anyone that agree with the other's.
    pub agreement: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairQuality {
    pub first: String,
    pub second: String,
    /// Pairs both answered (ties count, skips and gold do not).
    pub shared: u64,
    pub agreement: f64,
    pub cohen_kappa: Option<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TeamQuality {
    /// Fleiss' κ over the pairs answered by two or more annotators.
    pub fleiss_kappa: Option<f64>,
    pub pairs_rated_twice: u64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct QualityReport {
    pub annotators: Vec<AnnotatorQuality>,
    pub pairwise: Vec<PairQuality>,
    pub team: TeamQuality,
}

/// 0: the smaller id is better, 1: the larger, 2: a tie; None for a skip.
fn category(a: &Answer) -> Option<usize> {
    let first_is_a = a.a < a.b;
    match (a.choice, first_is_a) {
        (Choice::A, true) | (Choice::B, false) => Some(0),
        (Choice::B, true) | (Choice::A, false) => Some(1),
        (Choice::Tie, _) => Some(2),
        (Choice::Skip, _) => None,
    }
}

impl QualityReport {
    /// The report of a dataset's journals and gold set; None without journals.
    pub fn of_dataset(dataset: &Path) -> Result<Option<QualityReport>> {
        let by = read_journals(dataset)?;
        if by.is_empty() {
            return Ok(None);
        }
        let gold = GoldSet::read(dataset)?;
        Ok(Some(QualityReport::of_answers(&by, gold.as_ref())))
    }

    /// The report of each annotator's answers (in the order given); gold accuracy
    /// only with `gold`.
    pub fn of_answers(by: &[(String, Vec<Answer>)], gold: Option<&GoldSet>) -> QualityReport {
        // Per annotator (sorted by name): unordered pair → category, non-gold only.
        let mut said: BTreeMap<&str, HashMap<(u32, u32), usize>> = BTreeMap::new();
        let mut rows: BTreeMap<&str, AnnotatorQuality> = BTreeMap::new();
        for (name, answers) in by {
            let row = rows.entry(name).or_insert_with(|| AnnotatorQuality {
                annotator: name.clone(),
                ..Default::default()
            });
            let mine = said.entry(name).or_default();
            let mut times = Vec::with_capacity(answers.len());
            for a in answers {
                row.answers += 1;
                row.ties += (a.choice == Choice::Tie) as u64;
                row.skips += (a.choice == Choice::Skip) as u64;
                times.push((a.answered_at_ms - a.shown_at_ms) as f64);
                let Some(c) = category(a) else { continue };
                if a.gold {
                    row.gold_answered += 1;
                    let right = gold
                        .and_then(|g| g.get(a.a, a.b))
                        .and_then(|g| g.correct(a.a, a.b, a.choice));
                    row.gold_correct += (right == Some(true)) as u64;
                } else {
                    mine.insert(unordered(a.a, a.b), c);
                }
            }
            row.median_answer_ms = median(times);
        }
        let names: Vec<&str> = said.keys().copied().collect();
        let mut pairwise = Vec::new();
        // Per annotator: (agreeing, shared) over everyone, and (κ·shared, shared)
        // over partners with enough shared pairs.
        let mut agree: HashMap<&str, (u64, u64)> = HashMap::new();
        let mut kappas: HashMap<&str, (f64, u64)> = HashMap::new();
        for (i, x) in names.iter().enumerate() {
            for y in &names[i + 1..] {
                let (sx, sy) = (&said[x], &said[y]);
                let mut table = [[0u64; 3]; 3];
                for (pair, &cx) in sx {
                    if let Some(&cy) = sy.get(pair) {
                        table[cx][cy] += 1;
                    }
                }
                let shared: u64 = table.iter().flatten().sum();
                if shared == 0 {
                    continue;
                }
                let same: u64 = (0..3).map(|c| table[c][c]).sum();
                let kappa = cohen_kappa(&table);
                for who in [*x, *y] {
                    let e = agree.entry(who).or_default();
                    e.0 += same;
                    e.1 += shared;
                    if let (Some(k), true) = (kappa, shared >= MIN_SHARED_FOR_KAPPA) {
                        let e = kappas.entry(who).or_default();
                        e.0 += k * shared as f64;
                        e.1 += shared;
                    }
                }
                pairwise.push(PairQuality {
                    first: x.to_string(),
                    second: y.to_string(),
                    shared,
                    agreement: same as f64 / shared as f64,
                    cohen_kappa: kappa,
                });
            }
        }
        let mut items: HashMap<(u32, u32), [u64; 3]> = HashMap::new();
        for answers in said.values() {
            for (pair, &c) in answers {
                items.entry(*pair).or_default()[c] += 1;
            }
        }
        let mut counts: Vec<((u32, u32), [u64; 3])> = items.into_iter().collect();
        // Summation order fixed, so the report is the same bits every time.
        counts.sort_unstable_by_key(|(pair, _)| *pair);
        let counts: Vec<[u64; 3]> = counts.into_iter().map(|(_, c)| c).collect();
        let team = TeamQuality {
            fleiss_kappa: fleiss_kappa(&counts),
            pairs_rated_twice: counts.iter().filter(|c| c.iter().sum::<u64>() >= 2).count() as u64,
        };
        let annotators = rows
            .into_values()
            .map(|mut r| {
                let n = r.answers.max(1) as f64;
                r.tie_rate = r.ties as f64 / n;
                r.skip_rate = r.skips as f64 / n;
                r.gold_accuracy = (gold.is_some() && r.gold_answered > 0)
                    .then(|| r.gold_correct as f64 / r.gold_answered as f64);
                if gold.is_none() {
                    r.gold_correct = 0;
                }
                let name = r.annotator.as_str();
                r.agreement = agree.get(name).map(|&(s, n)| s as f64 / n as f64);
                r.kappa = kappas.get(name).map(|&(k, n)| k / n as f64);
                r
            })
            .collect();
        QualityReport {
            annotators,
            pairwise,
            team,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::gold::{Better, GoldPair};

    fn ans(who: &str, a: u32, b: u32, choice: Choice, secs: i64, gold: bool) -> Answer {
        Answer {
            query: 0,
            a,
            b,
            choice,
            annotator: who.into(),
            shown_at_ms: 1_000,
            answered_at_ms: 1_000 + secs * 1000,
            gold,
        }
    }

    #[test]
    fn two_annotators_on_shared_pairs() {
        use Choice::*;
        // Ten pairs both answered; bob sees half of them the other way round.
        // As (alice, bob) in categories first/second/tie: 4× (0,0), 2× (1,1),
        // 1× (2,2), 2× (0,1), 1× (1,0): p_o = 0.7, margins alice (6,3,1), bob
        // (5,4,1), p_e = (30 + 12 + 1)/100 = 0.43, κ = 0.27/0.57.
        let plan: [(usize, usize); 10] = [
            (0, 0),
            (0, 0),
            (0, 0),
            (0, 0),
            (1, 1),
            (1, 1),
            (2, 2),
            (0, 1),
            (0, 1),
            (1, 0),
        ];
        let pick = |c: usize, flip: bool| match (c, flip) {
            (0, false) | (1, true) => A,
            (1, false) | (0, true) => B,
            _ => Tie,
        };
        let mut alice = Vec::new();
        let mut bob = Vec::new();
        for (i, &(ca, cb)) in plan.iter().enumerate() {
            let (x, y) = (2 * i as u32, 2 * i as u32 + 1);
            alice.push(ans("alice", x, y, pick(ca, false), i as i64 + 1, false));
            if i % 2 == 0 {
                bob.push(ans("bob", x, y, pick(cb, false), 3, false));
            } else {
                bob.push(ans("bob", y, x, pick(cb, true), 3, false));
            }
        }
        // Skips and gold answers stay out of agreement.
        alice.push(ans("alice", 100, 101, Skip, 20, false));
        bob.push(ans("bob", 100, 101, A, 4, false));
        alice.push(ans("alice", 200, 201, B, 2, true));
        alice.push(ans("alice", 202, 203, Tie, 2, true));
        bob.push(ans("bob", 201, 200, A, 2, true));
        let gold = GoldSet {
            seed: 0,
            margin: 1.0,
            pairs: vec![
                GoldPair {
                    id: 0,
                    a: 200,
                    b: 201,
                    better: Better::B,
                },
                GoldPair {
                    id: 1,
                    a: 202,
                    b: 203,
                    better: Better::A,
                },
            ],
        };
        let by = vec![("alice".to_string(), alice), ("bob".to_string(), bob)];
        let r = QualityReport::of_answers(&by, Some(&gold));
        let k = 0.27 / 0.57;
        assert_eq!(r.pairwise.len(), 1);
        let p = &r.pairwise[0];
        assert_eq!(
            (p.first.as_str(), p.second.as_str(), p.shared),
            ("alice", "bob", 10)
        );
        assert!((p.agreement - 0.7).abs() < 1e-12);
        assert!((p.cohen_kappa.unwrap() - k).abs() < 1e-12);
        let (a, b) = (&r.annotators[0], &r.annotators[1]);
        assert_eq!((a.answers, a.ties, a.skips), (13, 2, 1));
        assert!((a.tie_rate - 2.0 / 13.0).abs() < 1e-12);
        assert!((a.skip_rate - 1.0 / 13.0).abs() < 1e-12);
        assert_eq!(
            (a.gold_answered, a.gold_correct, a.gold_accuracy),
            (2, 1, Some(0.5))
        );
        assert_eq!(
            (b.gold_answered, b.gold_correct, b.gold_accuracy),
            (1, 1, Some(1.0))
        );
        // alice took 1..10, 20, 2 and 2 s: the median of the 13 is the 7th, 5 s.
        assert_eq!(a.median_answer_ms, Some(5_000.0));
        assert_eq!(b.median_answer_ms, Some(3_000.0));
        assert!((a.kappa.unwrap() - k).abs() < 1e-12 && a.kappa == b.kappa);
        assert_eq!(a.agreement, Some(0.7));
        // Two raters: Fleiss' κ over the ten shared pairs (pooled margins).
        assert_eq!(r.team.pairs_rated_twice, 10);
        let fleiss = r.team.fleiss_kappa.unwrap();
        // P̄ = 0.7; pooled (11, 7, 2)/20: P_e = (121 + 49 + 4)/400.
        let pe = 174.0 / 400.0;
        assert!((fleiss - (0.7 - pe) / (1.0 - pe)).abs() < 1e-12, "{fleiss}");

        // Without a gold set: gold answers are counted, never scored.
        let r = QualityReport::of_answers(&by, None);
        assert_eq!(r.annotators[0].gold_answered, 2);
        assert_eq!(r.annotators[0].gold_accuracy, None);
    }

    #[test]
    fn few_shared_pairs_give_no_personal_kappa_and_nobody_shared_none_at_all() {
        let by = vec![
            (
                "x".to_string(),
                vec![
                    ans("x", 1, 2, Choice::A, 1, false),
                    ans("x", 3, 4, Choice::B, 1, false),
                ],
            ),
            (
                "y".to_string(),
                vec![
                    ans("y", 1, 2, Choice::A, 1, false),
                    ans("y", 3, 4, Choice::A, 1, false),
                ],
            ),
            (
                "z".to_string(),
                vec![ans("z", 5, 6, Choice::Skip, 1, false)],
            ),
        ];
        let r = QualityReport::of_answers(&by, None);
        assert_eq!(r.pairwise.len(), 1, "z shares nothing");
        assert_eq!(r.annotators[0].kappa, None, "2 shared pairs < 10");
        assert_eq!(r.annotators[0].agreement, Some(0.5));
        assert_eq!(r.annotators[2].agreement, None);
        assert_eq!(r.annotators[2].skip_rate, 1.0);
    }
}
