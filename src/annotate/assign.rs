//! Who is asked which pair, when several people label one query list.
//!
//! Each pair goes to `overlap` (K) different people, and nobody gets a fresh pair
//! while an earlier one still needs someone who has not seen it: a person's next
//! pair is the first in list order that they have not answered and that is not
//! full, where full counts the answers stored, the answers being stored (reserved
//! before the journal's fsync, so that no interleaving takes a pair past K) and the
//! pairs handed out and not yet answered (leases, which lapse after a while, so a
//! person who walks away does not hold a pair forever). One person with K = 1 is
//! the single-annotator order: the first pair not yet answered.
//!
//! Nothing here is stored: a restart rebuilds the state from the journals
//! ([`Assigner::record`] every answer), which loses only the leases. An answer to a
//! pair whose lease was lost (or lapsed) is still taken while the pair has room.
//!
//! Pairs are unordered episode pairs: an answer to (b, a) is an answer to (a, b),
//! and answers recorded from an earlier query list count for the same pairs in
//! this one.
//!
//! Time is the caller's: milliseconds on any monotonic clock.

use std::collections::{HashMap, HashSet};

/// One pair to ask: `id` is what the page is sent, `a` and `b` the episodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    pub id: u32,
    pub a: u32,
    pub b: u32,
}

impl Item {
    fn pair(&self) -> (u32, u32) {
        (self.a.min(self.b), self.a.max(self.b))
    }
}

/// What a person is to do next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Next {
    /// Answer the item at this index (leased to them).
    Ask(usize),
    /// Nothing now, but pairs others hold may come free: ask again later.
    Wait,
    /// Nothing left for this person: every pair is answered by them or full.
    Done,
}

/// Why an answer is not taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// No item has this index.
    Unknown,
    /// This person has answered (or is storing an answer to) this pair.
    Seen,
    /// K others have answered it, are storing answers, or hold it.
    Full,
}

/// An answer being stored: [`Assigner::commit`] once the journal has it,
/// [`Assigner::fail`] if it could not be written.
#[derive(Debug, PartialEq, Eq)]
#[must_use = "commit or fail it"]
pub struct Reservation {
    person: usize,
    item: usize,
}

impl Reservation {
    pub fn item(&self) -> usize {
        self.item
    }
}

#[derive(Default)]
struct Person {
    /// Unordered pairs answered or being stored.
    seen: HashSet<(u32, u32)>,
    /// The item handed out and when the lease lapses.
    lease: Option<(usize, u64)>,
}

pub struct Assigner {
    overlap: u32,
    lease_ms: u64,
    items: Vec<Item>,
    by_pair: HashMap<(u32, u32), usize>,
    /// Per item: answers stored, answers being stored, and the people holding it
    /// with when their leases lapse.
    answered: Vec<u32>,
    storing: Vec<u32>,
    leases: Vec<Vec<(usize, u64)>>,
    /// The first item with fewer than K answers stored: everything before it is
    /// full for good (answers are never taken back).
    frontier: usize,
    people: Vec<Person>,
    by_name: HashMap<String, usize>,
}

impl Assigner {
    /// `items` in the order to ask; each pair answered by `overlap` people; a pair
    /// handed out is held for `lease_ms`.
    pub fn new(items: Vec<Item>, overlap: usize, lease_ms: u64) -> Assigner {
        let mut by_pair = HashMap::new();
        for (i, it) in items.iter().enumerate() {
            by_pair.entry(it.pair()).or_insert(i);
        }
        let n = items.len();
        Assigner {
            overlap: overlap.max(1) as u32,
            lease_ms,
            items,
            by_pair,
            answered: vec![0; n],
            storing: vec![0; n],
            leases: vec![Vec::new(); n],
            frontier: 0,
            people: Vec::new(),
            by_name: HashMap::new(),
        }
    }

    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Answers stored for the item at `i`.
    pub fn answered(&self, i: usize) -> u32 {
        self.answered[i]
    }

    /// Answers stored in all (each item's count, up to K).
    pub fn total_answered(&self) -> u64 {
        self.answered.iter().map(|&n| n as u64).sum()
    }

    /// Pairs of the list `name` has answered or is storing an answer to.
    pub fn answered_by(&self, name: &str) -> usize {
        self.by_name.get(name).map_or(0, |&p| {
            self.people[p]
                .seen
                .iter()
                .filter(|pair| self.by_pair.contains_key(pair))
                .count()
        })
    }

    fn person(&mut self, name: &str) -> usize {
        if let Some(&p) = self.by_name.get(name) {
            return p;
        }
        self.people.push(Person::default());
        self.by_name.insert(name.to_string(), self.people.len() - 1);
        self.people.len() - 1
    }

    /// A stored answer, read back from a journal at start: `name` has seen the
    /// pair (a, b), and it counts towards that pair's K when it is in the list.
    pub fn record(&mut self, name: &str, a: u32, b: u32) {
        let p = self.person(name);
        let pair = (a.min(b), a.max(b));
        if self.people[p].seen.insert(pair) {
            if let Some(&i) = self.by_pair.get(&pair) {
                self.answered[i] += 1;
                self.advance();
            }
        }
    }

    fn advance(&mut self) {
        while self.frontier < self.items.len() && self.answered[self.frontier] >= self.overlap {
            self.frontier += 1;
        }
    }

    /// Drop the item's lapsed leases; how many people still hold it.
    fn live_leases(&mut self, i: usize, now: u64) -> u32 {
        let people = &mut self.people;
        self.leases[i].retain(|&(p, until)| {
            let live = until > now;
            if !live && people[p].lease.is_some_and(|(li, _)| li == i) {
                people[p].lease = None;
            }
            live
        });
        self.leases[i].len() as u32
    }

    /// Answers stored, being stored and leases: what the item has promised away.
    fn taken(&mut self, i: usize, now: u64) -> u32 {
        self.answered[i] + self.storing[i] + self.live_leases(i, now)
    }

    fn release_lease(&mut self, p: usize) {
        if let Some((i, _)) = self.people[p].lease.take() {
            self.leases[i].retain(|&(q, _)| q != p);
        }
    }

    /// The next pair for `name`: the one they hold if their lease is live (a reload
    /// shows the same pair), else the first they have not seen that has room.
    pub fn next(&mut self, name: &str, now: u64) -> Next {
        let p = self.person(name);
        if let Some((i, until)) = self.people[p].lease {
            if until > now {
                return Next::Ask(i);
            }
            self.release_lease(p);
        }
        let mut may_free = false;
        for i in self.frontier..self.items.len() {
            if self.people[p].seen.contains(&self.items[i].pair()) {
                continue;
            }
            if self.taken(i, now) < self.overlap {
                let until = now + self.lease_ms;
                self.leases[i].push((p, until));
                self.people[p].lease = Some((i, until));
                return Next::Ask(i);
            }
            may_free |= self.answered[i] < self.overlap;
        }
        if may_free {
            Next::Wait
        } else {
            Next::Done
        }
    }

    /// `name` answers the item at `i`: taken if they have not seen its pair and
    /// either hold it or it still has room. Until [`Assigner::commit`] or
    /// [`Assigner::fail`], the answer holds the pair's place and marks it seen.
    pub fn reserve(&mut self, name: &str, i: usize, now: u64) -> Result<Reservation, Refusal> {
        if i >= self.items.len() {
            return Err(Refusal::Unknown);
        }
        let p = self.person(name);
        let pair = self.items[i].pair();
        if self.people[p].seen.contains(&pair) {
            return Err(Refusal::Seen);
        }
        let holds = self.people[p]
            .lease
            .is_some_and(|(li, until)| li == i && until > now);
        if holds {
            self.release_lease(p);
        } else if self.taken(i, now) >= self.overlap {
            return Err(Refusal::Full);
        }
        self.people[p].seen.insert(pair);
        self.storing[i] += 1;
        Ok(Reservation { person: p, item: i })
    }

    /// The answer is in the journal.
    pub fn commit(&mut self, r: Reservation) {
        self.storing[r.item] -= 1;
        self.answered[r.item] += 1;
        self.advance();
    }

    /// The answer could not be stored: the pair is unseen again and its place free.
    pub fn fail(&mut self, r: Reservation) {
        self.storing[r.item] -= 1;
        let pair = self.items[r.item].pair();
        self.people[r.person].seen.remove(&pair);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn items(n: u32) -> Vec<Item> {
        (0..n)
            .map(|i| Item {
                id: 1000 + i,
                a: 2 * i,
                b: 2 * i + 1,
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
}
