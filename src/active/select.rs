//! The strategies of `mpeds query` as pure functions of the members' returns: the
//! candidate pool, each strategy's score of a pair, and the choice of the best.

use std::collections::HashSet;

use super::Strategy;
use crate::prefs::{draw_pairs, sigmoid};
use crate::rng::Rng;

/// The unordered key of a pair.
pub(super) fn key(a: u32, b: u32) -> (u32, u32) {
    crate::prefs::unordered(a, b)
}

/// How many pairs of distinct episodes (of `episodes`) are not in `exclude`.
pub fn available(episodes: usize, exclude: &HashSet<(u32, u32)>) -> u128 {
    let all = episodes as u128 * episodes.saturating_sub(1) as u128 / 2;
    let excluded = exclude
        .iter()
        .filter(|&&(a, b)| a != b && (b as usize) < episodes)
        .count() as u128;
    all - excluded.min(all)
}

/// `size` distinct unordered pairs of distinct indices in `0..episodes`, none in
/// `exclude` (unordered keys), drawn uniformly from `seed` in the order drawn.
pub fn candidate_pool(
    episodes: usize,
    size: usize,
    exclude: &HashSet<(u32, u32)>,
    seed: u64,
) -> Result<Vec<(u32, u32)>, String> {
    let available = available(episodes, exclude);
    if (size as u128) > available {
        return Err(format!(
            "--pool {size} is more than the {available} unlabelled pairs of distinct episodes"
        ));
    }
    let mut rng = Rng::stream(seed, 0);
    let mut seen = HashSet::with_capacity(size);
    let mut pool = Vec::with_capacity(size);
    while pool.len() < size {
        for (a, b) in draw_pairs(episodes, size - pool.len(), &mut rng) {
            let k = key(a, b);
            if !exclude.contains(&k) && seen.insert(k) {
                pool.push((a, b));
            }
        }
    }
    Ok(pool)
}

/// Which members keep which episodes, for `cut` and `info-gain`: bit k of `bits[e]`
/// is set when member k's top `ratio` of the episodes (the filter's count) holds e.
struct Membership {
    bits: Vec<u32>,
    /// Episodes per membership pattern the members disagree on (not none, not all).
    uncertain: Vec<(u32, f64)>,
    all: u32,
}

impl Membership {
    fn new(members: &[Vec<f32>], ratio: f64) -> Membership {
        let episodes = members[0].len();
        let keep = ((ratio * episodes as f64).round() as usize).clamp(1, episodes);
        let mut bits = vec![0u32; episodes];
        for (k, r) in members.iter().enumerate() {
            let mut order: Vec<usize> = (0..episodes).collect();
            order.sort_by(|&i, &j| r[j].total_cmp(&r[i]).then(i.cmp(&j)));
            for &e in &order[..keep] {
                bits[e] |= 1 << k;
            }
        }
        let all = (1u32 << members.len()) - 1;
        let mut counts: std::collections::BTreeMap<u32, f64> = Default::default();
        for &b in bits.iter().filter(|&&b| b != 0 && b != all) {
            *counts.entry(b).or_default() += 1.0;
        }
        Membership {
            bits,
            uncertain: counts.into_iter().collect(),
            all,
        }
    }

    /// The share of members keeping episode e.
    fn share(&self, e: usize) -> f64 {
        self.bits[e].count_ones() as f64 / self.all.count_ones() as f64
    }

    /// Σ_e H(membership of e) under member weights `w` (summing to 1), in nats.
    fn entropy(&self, w: &[f64]) -> f64 {
        self.uncertain
            .iter()
            .map(|&(pattern, count)| {
                let p: f64 = (0..w.len())
                    .filter(|&k| pattern >> k & 1 == 1)
                    .map(|k| w[k])
                    .sum();
                count * (binary_entropy(p))
            })
            .sum()
    }
}

fn binary_entropy(p: f64) -> f64 {
    let h = |x: f64| if x > 0.0 { -x * x.ln() } else { 0.0 };
    h(p) + h(1.0 - p)
}

/// A strategy's scores of pairs, with what it needs of all the episodes computed once.
pub struct Scorer<'m> {
    strategy: Strategy,
    members: &'m [Vec<f32>],
    membership: Option<Membership>,
}

impl<'m> Scorer<'m> {
    /// `members`: each member's return per episode; `ratio`: the kept share `cut` and
    /// `info-gain` aim at.
    pub fn new(strategy: Strategy, members: &'m [Vec<f32>], ratio: f64) -> Scorer<'m> {
        let membership = (matches!(strategy, Strategy::Cut | Strategy::InfoGain)
            && !members.is_empty())
        .then(|| Membership::new(members, ratio));
        Scorer {
            strategy,
            members,
            membership,
        }
    }

    /// The criterion of pair (a, b) (episode positions).
    pub fn score(&self, a: usize, b: usize) -> f64 {
        let Some(m) = &self.membership else {
            return pairwise(self.strategy, self.members, a, b);
        };
        let k = self.members.len();
        match self.strategy {
            Strategy::Cut => {
                let straddle = (m.bits[a] ^ m.bits[b]).count_ones() as f64 / k as f64;
                let u = |e: usize| {
                    let p = m.share(e);
                    p * (1.0 - p)
                };
                straddle * (u(a) + u(b))
            }
            _ => {
                // Members as equally likely hypotheses; the answer "a ≻ b" has
                // likelihood P_k under member k.
                let p: Vec<f64> = self
                    .members
                    .iter()
                    .map(|r| sigmoid(r[a] as f64 - r[b] as f64))
                    .collect();
                let prior = vec![1.0 / k as f64; k];
                let before = m.entropy(&prior);
                let mut after = 0.0;
                for yes in [true, false] {
                    let like: Vec<f64> = p.iter().map(|&q| if yes { q } else { 1.0 - q }).collect();
                    let evidence = like.iter().sum::<f64>() / k as f64;
                    if evidence <= 0.0 {
                        continue;
                    }
                    let w: Vec<f64> = like.iter().map(|l| l / (k as f64 * evidence)).collect();
                    after += evidence * m.entropy(&w);
                }
                (before - after).max(0.0)
            }
        }
    }
}

/// The criterion of one pair (a, b) (indices into each member's returns), with
/// `ratio` 0.6 for the strategies aimed at the filter; to score many pairs, build one
/// [`Scorer`].
pub fn criterion(strategy: Strategy, members: &[Vec<f32>], a: usize, b: usize) -> f64 {
    Scorer::new(strategy, members, 0.6).score(a, b)
}

/// The strategies that look at the pair alone.
fn pairwise(strategy: Strategy, members: &[Vec<f32>], a: usize, b: usize) -> f64 {
    let p = || {
        members
            .iter()
            .map(move |r| sigmoid(r[a] as f64 - r[b] as f64))
    };
    let k = members.len() as f64;
    match strategy {
        Strategy::Uniform => 0.0,
        Strategy::Disagreement => {
            let mean = p().sum::<f64>() / k;
            (p().map(|x| (x - mean).powi(2)).sum::<f64>() / k).sqrt()
        }
        Strategy::Entropy => binary_entropy(p().sum::<f64>() / k),
        // Scored by `Scorer` from the memberships, before this is reached; without
        // members there is nothing to compare.
        Strategy::Cut | Strategy::InfoGain => 0.0,
    }
}

/// The `n` best candidates of `pool` by the criterion on `members`' returns (one
/// vector per member, indexed by episode position), as (pool index, score), best
/// first; ties keep pool order. `uniform` takes the first `n` and needs no members.
pub fn select(
    strategy: Strategy,
    members: &[Vec<f32>],
    pool: &[(u32, u32)],
    n: usize,
    ratio: f64,
) -> Result<Vec<(usize, f64)>, String> {
    if n > pool.len() {
        return Err(format!(
            "--n {n} is more than the pool of {} candidates",
            pool.len()
        ));
    }
    if strategy == Strategy::Uniform {
        return Ok((0..n).map(|i| (i, 0.0)).collect());
    }
    if members.is_empty() {
        return Err(format!(
            "--strategy {strategy} needs a reward model (--reward-model)"
        ));
    }
    if strategy.needs_ensemble() && members.len() < 2 {
        return Err(needs_ensemble(strategy, "the model"));
    }
    if members.len() > 31 {
        return Err(format!(
            "{} members: the strategies compare at most 31",
            members.len()
        ));
    }
    let episodes = members[0].len();
    if members.iter().any(|m| m.len() != episodes) {
        return Err("the members' returns cover different episodes".into());
    }
    for &(a, b) in pool {
        for e in [a, b] {
            if e as usize >= episodes {
                return Err(format!(
                    "candidate pair ({a}, {b}) refers to episode {e}, which is not in the dataset"
                ));
            }
        }
        if a == b {
            return Err(format!(
                "candidate pair ({a}, {b}) compares an episode with itself"
            ));
        }
    }
    for (k, m) in members.iter().enumerate() {
        if let Some(e) = m.iter().position(|r| !r.is_finite()) {
            return Err(format!(
                "member {k} predicts a non-finite return for episode {e}"
            ));
        }
    }
    let scorer = Scorer::new(strategy, members, ratio);
    let scores: Vec<f64> = pool
        .iter()
        .map(|&(a, b)| scorer.score(a as usize, b as usize))
        .collect();
    let mut order: Vec<usize> = (0..pool.len()).collect();
    order.sort_by(|&i, &j| scores[j].total_cmp(&scores[i]).then(i.cmp(&j)));
    order.truncate(n);
    Ok(order.into_iter().map(|i| (i, scores[i])).collect())
}

pub(super) fn needs_ensemble(strategy: Strategy, model: &str) -> String {
    format!(
        "--strategy {strategy} needs an ensemble, but {model} has one member: train it with `mpeds reward train --ensemble K` (K ≥ 2), or use --strategy entropy"
    )
}

#[cfg(test)]
mod tests {
    use super::super::QueryConfig;
    use super::*;

    /// Three members' returns over six episodes: they agree on 0–2 and disagree on 3–5.
    fn members() -> Vec<Vec<f32>> {
        vec![
            vec![0.0, 1.0, 2.0, 5.0, -5.0, 0.0],
            vec![0.0, 1.0, 2.0, -5.0, 5.0, 0.5],
            vec![0.0, 1.0, 2.0, 0.0, 0.0, -0.5],
        ]
    }

    #[test]
    fn disagreement_picks_the_pairs_the_members_disagree_on() {
        let pool = vec![(0, 1), (3, 4), (1, 2), (0, 5), (2, 0), (4, 3)];
        let chosen = select(Strategy::Disagreement, &members(), &pool, 4, 0.6).unwrap();
        let scores: Vec<f64> = pool
            .iter()
            .map(|&(a, b)| criterion(Strategy::Disagreement, &members(), a as usize, b as usize))
            .collect();
        // (3, 4) and (4, 3) at the top, then (0, 5), then the first of the pairs the
        // members agree on (all three score 0: the earliest in the pool wins the tie).
        let picked: Vec<usize> = chosen.iter().map(|c| c.0).collect();
        assert_eq!(
            picked[..2].iter().collect::<HashSet<_>>(),
            [1, 5].iter().collect()
        );
        assert_eq!(picked[2..], [3, 0]);
        assert!((scores[1] - scores[5]).abs() < 1e-12);
        let mut sorted = scores.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        for (k, &(i, s)) in chosen.iter().enumerate() {
            assert_eq!(s, scores[i]);
            assert_eq!(s, sorted[k], "the k-th highest");
        }
        // Pairs the members agree on have zero spread.
        assert_eq!(scores[0], 0.0);
        assert_eq!(scores[2], 0.0);
        // Entropy is highest where the mean P is nearest ½.
        let e = |a, b| criterion(Strategy::Entropy, &members(), a, b);
        assert!(e(3, 4) > e(0, 1) && e(0, 1) > e(0, 2));
        assert!((e(0, 0) - std::f64::consts::LN_2).abs() < 1e-12);
        // Uniform takes the pool's first n, whatever the members say.
        let uniform = select(Strategy::Uniform, &[], &pool, 2, 0.6).unwrap();
        assert_eq!(uniform, vec![(0, 0.0), (1, 0.0)]);
    }

    /// Five members over eight episodes: they agree that 0–2 are the best and 6–7 the
    /// worst, and disagree about 3–5, which sit around the top-half cut.
    fn around_the_cut() -> Vec<Vec<f32>> {
        let m = |mid: [f32; 3]| vec![9.0, 8.0, 7.0, mid[0], mid[1], mid[2], -8.0, -9.0];
        vec![
            m([1.0, 0.0, -1.0]),
            m([0.0, 1.0, -1.0]),
            m([-1.0, 0.0, 1.0]),
            m([1.0, -1.0, 0.0]),
            m([0.5, 0.0, -0.5]),
        ]
    }

    #[test]
    fn cut_and_info_gain_ask_about_the_episodes_near_the_cut() {
        let members = around_the_cut();
        let mut pool = Vec::new();
        for a in 0..8u32 {
            for b in a + 1..8 {
                pool.push((a, b));
            }
        }
        let near = |e: u32| (3..6).contains(&e);
        for strategy in [Strategy::Cut, Strategy::InfoGain] {
            let chosen = select(strategy, &members, &pool, 6, 0.5).unwrap();
            for &(i, score) in &chosen {
                let (a, b) = pool[i];
                assert!(score > 0.0, "{strategy}");
                assert!(near(a) || near(b), "{strategy} chose ({a}, {b})");
            }
            let scorer = Scorer::new(strategy, &members, 0.5);
            // Pairs whose memberships every member agrees on teach nothing about the
            // kept set: 0 vs 7 (kept vs dropped by all), 0 vs 1 (both kept by all).
            assert_eq!(scorer.score(0, 7), 0.0, "{strategy}");
            assert_eq!(scorer.score(0, 1), 0.0, "{strategy}");
            // Deterministic: the same members, the same scores and order.
            assert_eq!(chosen, select(strategy, &members, &pool, 6, 0.5).unwrap());
        }
        // info-gain is highest for the pair of the two most contested episodes.
        let ig = Scorer::new(Strategy::InfoGain, &members, 0.5);
        let best = pool
            .iter()
            .max_by(|x, y| {
                ig.score(x.0 as usize, x.1 as usize)
                    .total_cmp(&ig.score(y.0 as usize, y.1 as usize))
            })
            .unwrap();
        assert!(near(best.0) && near(best.1), "{best:?}");
        // Both need an ensemble.
        let one = &members[..1];
        assert!(select(Strategy::Cut, one, &pool, 1, 0.5)
            .unwrap_err()
            .contains("--strategy cut needs an ensemble"));
        assert!(select(Strategy::InfoGain, one, &pool, 1, 0.5)
            .unwrap_err()
            .contains("--strategy info-gain needs an ensemble"));
    }

    #[test]
    fn bad_selections_are_refused() {
        let pool = vec![(0, 1), (3, 4)];
        let err = |r: Result<Vec<(usize, f64)>, String>| r.unwrap_err();
        assert!(err(select(Strategy::Disagreement, &members(), &pool, 3, 0.6)).contains("--n 3"));
        assert!(err(select(
            Strategy::Disagreement,
            &members()[..1],
            &pool,
            1,
            0.6
        ))
        .contains("--ensemble"));
        assert!(err(select(Strategy::Entropy, &[], &pool, 1, 0.6)).contains("--reward-model"));
        assert!(
            err(select(Strategy::Entropy, &members(), &[(0, 9)], 1, 0.6)).contains("episode 9")
        );
        assert!(err(select(Strategy::Entropy, &members(), &[(2, 2)], 1, 0.6)).contains("itself"));
        let mut nan = members();
        nan[1][4] = f32::NAN;
        assert!(err(select(Strategy::Entropy, &nan, &pool, 1, 0.6)).contains("non-finite"));
        // Entropy works with one member.
        assert_eq!(
            select(Strategy::Entropy, &members()[..1], &pool, 1, 0.6)
                .unwrap()
                .len(),
            1
        );
        assert!(QueryConfig {
            strategy: Strategy::Uniform,
            n: 5,
            pool: Some(4),
            seed: 0,
            include_labelled: false,
            ratio: 0.6,
            exclude: Vec::new(),
        }
        .validate()
        .unwrap_err()
        .contains("--pool"));
    }

    #[test]
    fn the_pool_has_no_repeats_and_no_labelled_pair() {
        let labelled: HashSet<(u32, u32)> = [(0, 1), (2, 3), (1, 4)].into_iter().collect();
        let pool = candidate_pool(6, 12, &labelled, 7).unwrap();
        assert_eq!(pool.len(), 12, "15 pairs of 6 episodes, 3 labelled");
        let keys: HashSet<(u32, u32)> = pool.iter().map(|&(a, b)| key(a, b)).collect();
        assert_eq!(keys.len(), 12, "no pair twice, in either order");
        assert!(pool.iter().all(|&(a, b)| a != b && a < 6 && b < 6));
        assert!(keys.is_disjoint(&labelled));
        // Same seed, same pool; another seed, another order.
        assert_eq!(pool, candidate_pool(6, 12, &labelled, 7).unwrap());
        assert_ne!(pool, candidate_pool(6, 12, &labelled, 8).unwrap());
        // More than there are: refused.
        assert!(candidate_pool(6, 13, &labelled, 7)
            .unwrap_err()
            .contains("12 unlabelled pairs"));
    }
}
