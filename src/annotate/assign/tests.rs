//! The assigner's invariants: the single-annotator order, K people per pair,
//! gold shares, refills, and a seeded simulation of a team coming and going.

use super::*;
use crate::rng::Rng;

fn items(n: u32) -> Vec<Item> {
    (0..n)
        .map(|i| Item {
            id: 1000 + i,
            a: 2 * i,
            b: 2 * i + 1,
            gold: false,
        })
        .collect()
}

#[test]
fn one_person_with_k_1_is_the_single_annotator_order() {
    let mut s = Assigner::new(items(5), 1, 60_000);
    // Resumed: the journal already holds item 1 (in the other order) and 3.
    s.record("ann", 3, 2);
    s.record("ann", 6, 7);
    let mut order = Vec::new();
    let mut now = 0;
    loop {
        match s.next("ann", now) {
            Next::Ask(i) => {
                // A reload before answering shows the same pair.
                assert_eq!(s.next("ann", now + 1), Next::Ask(i));
                let r = s.reserve("ann", i, now + 2).unwrap();
                assert_eq!(s.reserve("ann", i, now + 2), Err(Refusal::Seen));
                s.commit(r);
                order.push(i);
            }
            Next::Wait => panic!("nobody else holds anything"),
            Next::Done => break,
        }
        now += 10;
    }
    assert_eq!(order, vec![0, 2, 4]);
    assert_eq!(s.reserve("ann", 0, now), Err(Refusal::Seen));
    assert_eq!(s.reserve("ann", 9, now), Err(Refusal::Unknown));
    // Answering out of order is taken, as the single server always has.
    let mut s = Assigner::new(items(3), 1, 60_000);
    assert_eq!(s.next("ann", 0), Next::Ask(0));
    let r = s.reserve("ann", 2, 1).unwrap();
    s.commit(r);
    assert_eq!(s.next("ann", 2), Next::Ask(0));
    let r = s.reserve("ann", 0, 3).unwrap();
    // A failed write gives the pair back.
    s.fail(r);
    assert_eq!(s.next("ann", 4), Next::Ask(0));
}

#[test]
fn each_pair_goes_to_k_people_before_anyone_gets_a_fresh_one() {
    let mut s = Assigner::new(items(4), 2, 1_000);
    assert_eq!(s.next("a", 0), Next::Ask(0));
    assert_eq!(s.next("b", 0), Next::Ask(0));
    // Item 0 is held by two: the next people get item 1, then a fresh one.
    assert_eq!(s.next("c", 0), Next::Ask(1));
    assert_eq!(s.next("d", 500), Next::Ask(1));
    assert_eq!(s.next("e", 500), Next::Ask(2));
    let r = s.reserve("a", 0, 600).unwrap();
    s.commit(r);
    // b walked away: once its lease lapses, item 0 has room again.
    assert_eq!(s.next("f", 1_200), Next::Ask(0));
    // c's lease lapsed too, but its late answer is taken while item 1 has room
    // (d holds one of its two places) ...
    let late = s.reserve("c", 1, 1_300).unwrap();
    // ... and then nobody else's: c's answer being stored and d's lease fill it.
    assert_eq!(s.reserve("g", 1, 1_300), Err(Refusal::Full));
    s.commit(late);
    let r = s.reserve("d", 1, 1_400).unwrap();
    s.commit(r);
    assert_eq!(s.answered(1), 2);
    assert_eq!(s.next("g", 1_400), Next::Ask(2), "0 and 1 are full");
    // A person who answered everything with room left waits while others hold
    // pairs, and is done when nothing can come free.
    let mut t = Assigner::new(items(1), 2, 1_000);
    assert_eq!(t.next("x", 0), Next::Ask(0));
    assert_eq!(t.next("y", 0), Next::Ask(0));
    assert_eq!(t.next("z", 0), Next::Wait);
    let r = t.reserve("x", 0, 10).unwrap();
    t.commit(r);
    let r = t.reserve("y", 0, 10).unwrap();
    t.commit(r);
    assert_eq!(t.next("z", 20), Next::Done);
    assert_eq!(t.next("x", 20), Next::Done);
}

#[test]
fn gold_pairs_are_a_share_of_each_persons_pairs_and_never_bound_by_k() {
    let mut list = items(40);
    let gold: Vec<Item> = (0..3)
        .map(|g| Item {
            id: g,
            a: 500 + 2 * g,
            b: 501 + 2 * g,
            gold: true,
        })
        .collect();
    list.extend(&gold);
    let mut s = Assigner::new(list, 1, 60_000).with_gold_share(0.1);
    let mut seq = vec![Vec::new(), Vec::new()];
    let mut done = [false; 2];
    while done != [true; 2] {
        for (p, who) in ["a", "b"].into_iter().enumerate() {
            match s.next(who, 0) {
                Next::Ask(i) => {
                    let r = s.reserve(who, i, 0).unwrap();
                    s.commit(r);
                    seq[p].push(i >= 40);
                }
                _ => done[p] = true,
            }
        }
    }
    // Each gets 20 of the list's pairs with K = 1, and two or three gold ones ten
    // pairs apart, the first among their first ten (round(0.1 · n + shift)).
    let mut golds = 0;
    for mine in &seq {
        let at: Vec<usize> = mine
            .iter()
            .enumerate()
            .filter(|(_, g)| **g)
            .map(|(n, _)| n + 1)
            .collect();
        assert!(
            (2..=3).contains(&at.len()) && mine.len() == 20 + at.len(),
            "{mine:?}"
        );
        assert!(
            (1..=10).contains(&at[0]) && (9..=11).contains(&(at[1] - at[0])),
            "{at:?}"
        );
        golds += at.len() as u64;
    }
    assert_eq!(s.total_answered(), 40, "gold is not the list's");
    let c = s.counts(0);
    assert_eq!(
        (c.pairs, c.full, c.answers, c.gold_answers),
        (40, 40, 40, golds)
    );
    // Without a list pair left, no gold is handed out.
    assert_eq!(s.next("c", 0), Next::Done);

    // Alone, a person's total counts the gold to come from the start: every
    // answer, gold or not, moves only the answered count. A gold pair is taken
    // only from whom it was handed to.
    let mut list = items(40);
    list.extend(&gold);
    let mut s = Assigner::new(list, 1, 60_000).with_gold_share(0.1);
    let total = s.progress("a").1;
    assert_eq!(total, 43, "40 pairs and 3 gold");
    // Someone new whose first pair is not gold yet (a gold pair at once is due to
    // one name in ten at this share).
    let outsider = (0..)
        .map(|i| format!("x{i}"))
        .find(|n| Person::new(n, 0).shift < 0.3)
        .unwrap();
    let mut n = 0;
    while let Next::Ask(i) = s.next("a", 0) {
        if i < 40 {
            assert_eq!(
                s.reserve(&outsider, 40, 0),
                Err(Refusal::Full),
                "gold by ticket"
            );
        }
        let r = s.reserve("a", i, 0).unwrap();
        s.commit(r);
        n += 1;
        assert_eq!(s.progress("a"), (n, total), "after answer {n} ({i})");
    }
    assert_eq!(n, total);

    // A gold pair on show when the server restarted (its hold forgotten) is
    // still taken from the person it is due to, and from nobody else.
    let mut list = items(40);
    list.extend(&gold);
    let mut s = Assigner::new(list.clone(), 1, 60_000).with_gold_share(0.1);
    let g = loop {
        match s.next("a", 0) {
            Next::Ask(i) if i >= 40 => break i,
            Next::Ask(i) => {
                let r = s.reserve("a", i, 0).unwrap();
                s.commit(r);
            }
            other => panic!("{other:?}"),
        }
    };
    let answered: Vec<(u32, u32)> = (0..40)
        .filter(|&i| s.answered(i) > 0)
        .map(|i| (list[i].a, list[i].b))
        .collect();
    let mut t = Assigner::new(list, 1, 60_000).with_gold_share(0.1);
    for (a, b) in answered {
        t.record("a", a, b);
    }
    assert_eq!(t.reserve(&outsider, g, 0), Err(Refusal::Full));
    let r = t.reserve("a", g, 0).expect("the gold pair a was shown");
    t.commit(r);
}

#[test]
fn a_refill_retires_the_pairs_nobody_started() {
    let mut s = Assigner::new(items(6), 2, 1_000);
    assert_eq!(s.next("a", 0), Next::Ask(0));
    let r = s.reserve("a", 0, 0).unwrap();
    s.commit(r);
    assert_eq!(s.next("b", 0), Next::Ask(0));
    assert_eq!(s.next("c", 0), Next::Ask(1));
    let fresh: Vec<Item> = (0..3)
        .map(|i| Item {
            id: 90 + i,
            a: 100 + i,
            b: 200 + i,
            gold: false,
        })
        // 0's pair again: passed over.
        .chain([Item {
            id: 99,
            a: 1,
            b: 0,
            gold: false,
        }])
        .collect();
    assert_eq!(s.refill(&fresh, 10), 3);
    // 0 and 1 were started (an answer, leases) and stay; 2..6 are retired.
    let c = s.counts(10);
    assert_eq!((c.pairs, c.retired, c.started), (5, 4, 2));
    // 1 still has room (c holds one of its two places); then the new pairs.
    assert_eq!(s.next("d", 10), Next::Ask(1));
    assert_eq!(s.next("e", 10), Next::Ask(6));
    assert_eq!(s.reserve("f", 3, 10), Err(Refusal::Full), "retired");
    // A later round choosing a retired pair again asks it again, where it stands.
    let again = [Item {
        id: 77,
        a: 7,
        b: 6,
        gold: false,
    }];
    assert_eq!(s.refill(&again, 20), 0);
    assert_eq!(s.next("f", 20), Next::Ask(3));
    // A restart rebuilds the same list from the answers.
    let mut t = Assigner::new(items(6), 2, 1_000);
    t.record("a", 0, 1);
    assert_eq!(t.refill(&fresh, 0), 3);
    assert_eq!(t.counts(0).retired, 5, "1 had no answer, only a lease");
    assert_eq!(t.next("d", 0), Next::Ask(0));
    assert_eq!(t.next("e", 0), Next::Ask(6));
}

/// A seeded simulation: 30 people come and go, answer what they are given or
/// stale pairs, writes fail now and then, leases lapse, and the server restarts
/// (rebuilt from the answers stored so far; leases and writes in flight lost).
/// After every step: no item over K stored answers, nobody with a pair twice; at
/// every hand-out, every earlier item is full or seen by that person.
#[test]
fn a_team_never_takes_a_pair_past_k_nor_gives_one_twice() {
    // 600 pairs outlast the steps; 150 are all answered early, so that people
    // wait and finish mid-way.
    for seed in 0..4u64 {
        simulate(seed, 30, 3, 600);
        simulate(seed + 10, 30, 3, 150);
    }
    // K larger than the team's share of some pairs, and K = 1.
    simulate(100, 5, 5, 40);
    simulate(101, 12, 1, 80);
}

/// What the test knows apart from the assigner: the journals, each person's
/// lease as handed out, the writes in flight.
struct World {
    k: usize,
    stored: Vec<(usize, usize)>,
    count: Vec<usize>,
    mine: HashSet<(usize, usize)>,
    lease: Vec<Option<(usize, u64)>>,
    flight: Vec<(usize, Reservation)>,
}

impl World {
    fn store(&mut self, p: usize, i: usize) {
        assert!(self.mine.insert((p, i)), "person {p} answered {i} twice");
        self.stored.push((p, i));
        self.count[i] += 1;
    }

    fn seen(&self, p: usize, i: usize) -> bool {
        self.mine.contains(&(p, i)) || self.flight.iter().any(|(q, r)| *q == p && r.item == i)
    }

    fn full(&self, i: usize, now: u64) -> bool {
        let storing = self.flight.iter().filter(|(_, r)| r.item == i).count();
        let held = self
            .lease
            .iter()
            .filter(|l| l.is_some_and(|(j, until)| j == i && until > now))
            .count();
        self.count[i] + storing + held >= self.k
    }
}

fn simulate(seed: u64, people: usize, k: usize, n: u32) {
    const LEASE: u64 = 5_000;
    let list = items(n);
    let mut rng = Rng::new(seed);
    let names: Vec<String> = (0..people).map(|p| format!("p{p:02}")).collect();
    let mut s = Assigner::new(list.clone(), k, LEASE);
    let mut w = World {
        k,
        stored: Vec::new(),
        count: vec![0; n as usize],
        mine: HashSet::new(),
        lease: vec![None; people],
        flight: Vec::new(),
    };
    let mut away = vec![false; people];
    let mut now = 0u64;
    for _ in 0..20_000 {
        now += rng.below(400) as u64;
        let p = rng.below(people as u32) as usize;
        let action = rng.below(100);
        if action < 3 {
            away[p] = !away[p];
        } else if action == 3 {
            if rng.below(20) > 0 {
                continue;
            }
            // Restart: each write in flight made it to disk or not.
            for (q, r) in std::mem::take(&mut w.flight) {
                if rng.below(2) == 0 {
                    w.store(q, r.item);
                }
            }
            s = Assigner::new(list.clone(), k, LEASE);
            for &(q, i) in &w.stored {
                s.record(&names[q], list[i].b, list[i].a);
            }
            w.lease = vec![None; people];
        } else if away[p] {
            continue;
        } else if action < 45 {
            let held = w.lease[p].filter(|&(_, until)| until > now);
            match s.next(&names[p], now) {
                Next::Ask(i) => {
                    if let Some((h, _)) = held {
                        assert_eq!(i, h, "a live lease is returned");
                    } else {
                        for j in 0..i {
                            assert!(
                                w.seen(p, j) || w.full(j, now),
                                "seed {seed}: item {i} handed out while {j} had room"
                            );
                        }
                        assert!(!w.seen(p, i));
                        w.lease[p] = Some((i, now + LEASE));
                    }
                }
                Next::Wait => {
                    assert!(held.is_none());
                    w.lease[p] = None;
                    assert!((0..list.len()).any(|j| !w.seen(p, j) && w.count[j] < k));
                }
                Next::Done => {
                    assert!(held.is_none());
                    w.lease[p] = None;
                    assert!((0..list.len()).all(|j| w.seen(p, j) || w.count[j] >= k));
                }
            }
        } else if action < 85 {
            // Answer the pair held, or (one time in five) any pair.
            let i = match w.lease[p] {
                Some((i, _)) if rng.below(5) > 0 => i,
                _ => rng.below(n) as usize,
            };
            let seen = w.seen(p, i);
            let holds = w.lease[p].is_some_and(|(j, until)| j == i && until > now);
            let room = !w.full(i, now);
            match s.reserve(&names[p], i, now) {
                Ok(r) => {
                    assert!(!seen && (holds || room), "seed {seed}: taken without room");
                    if holds {
                        w.lease[p] = None;
                    }
                    w.flight.push((p, r));
                }
                Err(Refusal::Seen) => assert!(seen),
                Err(Refusal::Full) => assert!(!seen && !holds && !room),
                Err(Refusal::Unknown) => unreachable!(),
            }
        } else if !w.flight.is_empty() {
            let (q, r) = w
                .flight
                .swap_remove(rng.below(w.flight.len() as u32) as usize);
            if rng.below(10) == 0 {
                s.fail(r);
            } else {
                let i = r.item;
                s.commit(r);
                w.store(q, i);
            }
        }
        for j in 0..list.len() {
            assert!(
                w.count[j] <= k,
                "seed {seed}: item {j} has {} > {k}",
                w.count[j]
            );
            assert_eq!(s.answered(j) as usize, w.count[j]);
        }
    }
    // Then everyone stays and works until done: every pair reaches K (or the
    // whole team, if smaller).
    for (q, r) in std::mem::take(&mut w.flight) {
        let i = r.item;
        s.commit(r);
        w.store(q, i);
    }
    now += 2 * LEASE;
    let mut done = vec![false; people];
    while done.iter().any(|d| !d) {
        for p in 0..people {
            match s.next(&names[p], now) {
                Next::Ask(i) => {
                    let r = s.reserve(&names[p], i, now).unwrap();
                    s.commit(r);
                    w.store(p, i);
                }
                Next::Wait => panic!("seed {seed}: nobody holds anything now"),
                Next::Done => done[p] = true,
            }
        }
        now += 1;
    }
    for j in 0..list.len() {
        assert_eq!(
            s.answered(j) as usize,
            k.min(people),
            "seed {seed}: item {j}"
        );
    }
}
