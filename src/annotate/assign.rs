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
//! Gold pairs (quality control) ride beside the list: a share of each person's
//! pairs, given when that person's share falls behind, each at most once to a
//! person, never bounded by K and never counted as the list's answers.
//!
//! The active loop refills the list ([`Assigner::refill`]): the new pairs go at its
//! end, and pairs nobody has started yet are retired, so everyone moves on to the
//! new ones once the pairs already started have their K answers.
//!
//! Time is the caller's: milliseconds on any monotonic clock.

use std::collections::{HashMap, HashSet};

/// One pair to ask: `id` is what its journal line names, `a` and `b` the episodes;
/// a `gold` pair is quality control, not a query.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    pub id: u32,
    pub a: u32,
    pub b: u32,
    pub gold: bool,
}

impl Item {
    fn pair(&self) -> (u32, u32) {
        crate::prefs::unordered(self.a, self.b)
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

#[derive(Default)]
struct Person {
    /// Unordered pairs answered or being stored.
    seen: HashSet<(u32, u32)>,
    /// The item handed out and when the lease lapses.
    lease: Option<(usize, u64)>,
    /// Answers to the list's items (gold included), and to gold items.
    answers: u32,
    gold: u32,
    /// From the name: where this person's gold pairs fall, and in which order.
    key: u64,
    shift: f64,
}

impl Person {
    /// `secret` keys the hash, so nobody can work out (or pick a name for) where
    /// their gold pairs fall.
    fn new(name: &str, secret: u64) -> Person {
        let key = mix(name_key(name) ^ secret);
        Person {
            key,
            // In [-0.5, 0.5): a gold pair up to half a share early or late.
            shift: (key >> 11) as f64 / (1u64 << 53) as f64 - 0.5,
            ..Person::default()
        }
    }
}

/// A well-spread hash of a u64: one SplitMix64 step from it.
pub(crate) fn mix(mut x: u64) -> u64 {
    crate::rng::splitmix64(&mut x)
}

/// A name's hash (FNV-1a, then mixed): stable across runs and builds.
fn name_key(name: &str) -> u64 {
    mix(name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    }))
}

/// How the list stands, for the status page.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    /// Pairs of the list (gold and retired ones left out).
    pub pairs: usize,
    /// With K answers.
    pub full: usize,
    /// Started: some answers, or held, but not full.
    pub started: usize,
    /// Pairs a refill retired before anyone started them.
    pub retired: usize,
    /// Answers to the list's pairs, and to gold pairs.
    pub answers: u64,
    pub gold_answers: u64,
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
    /// The gold items' indices, and the share of each person's pairs that are gold.
    gold: Vec<usize>,
    gold_share: f64,
    retired: Vec<bool>,
    /// Keys where each person's gold pairs fall ([`Assigner::with_secret`]).
    secret: u64,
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
        let gold = (0..n).filter(|&i| items[i].gold).collect();
        let mut s = Assigner {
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
            gold,
            gold_share: 0.0,
            retired: vec![false; n],
            secret: 0,
        };
        s.advance();
        s
    }

    /// Gold items (those marked `gold`) make up this share (0–1) of each person's
    /// pairs.
    pub fn with_gold_share(mut self, share: f64) -> Assigner {
        self.gold_share = share.clamp(0.0, 1.0);
        self
    }

    /// A secret that keys where and in which order each person's gold pairs come
    /// (set before anyone is recorded).
    pub fn with_secret(mut self, secret: u64) -> Assigner {
        self.secret = secret;
        self
    }

    /// Whether the item counts as the list's: not gold, not retired.
    fn listed(&self, i: usize) -> bool {
        !self.items[i].gold && !self.retired[i]
    }

    /// A gold pair is due when the person's gold answers fall behind their share of
    /// the pairs they will have answered with the next one, shifted by up to half a
    /// gold pair either way per person, so that people's gold pairs do not come at
    /// the same places in their queues.
    fn gold_due(&self, p: usize) -> bool {
        let person = &self.people[p];
        let due = (self.gold_share * (person.answers + 1) as f64 + person.shift).round();
        (person.gold as f64) < due
    }

    /// The person's next gold pair: the gold items in an order of their own.
    fn next_gold(&self, p: usize) -> Option<usize> {
        let person = &self.people[p];
        self.gold
            .iter()
            .copied()
            .filter(|&g| !person.seen.contains(&self.items[g].pair()))
            .min_by_key(|&g| mix(person.key ^ g as u64))
    }

    /// Appends `items` (pairs already in the list are passed over) and retires the
    /// list's pairs nobody has started: no answer, none being stored, no live lease.
    /// Returns how many were added.
    pub fn refill(&mut self, items: &[Item], now: u64) -> usize {
        let chosen: HashSet<(u32, u32)> = items.iter().map(Item::pair).collect();
        for i in 0..self.items.len() {
            // A pair the new round chose again stays where it is.
            if self.listed(i)
                && !chosen.contains(&self.items[i].pair())
                && self.answered[i] == 0
                && self.storing[i] == 0
                && self.live_leases(i, now) == 0
            {
                self.retired[i] = true;
            }
        }
        self.append(items)
    }

    fn append(&mut self, items: &[Item]) -> usize {
        let before = self.items.len();
        for it in items {
            let it = Item { gold: false, ..*it };
            if let Some(&i) = self.by_pair.get(&it.pair()) {
                // Retired earlier and chosen again: asked again, where it stands.
                if self.retired[i] && !self.items[i].gold {
                    self.retired[i] = false;
                    self.frontier = self.frontier.min(i);
                }
                continue;
            }
            if it.a == it.b {
                continue;
            }
            self.by_pair.insert(it.pair(), self.items.len());
            self.items.push(it);
            self.answered.push(0);
            self.storing.push(0);
            self.leases.push(Vec::new());
            self.retired.push(false);
        }
        // Answers recorded earlier to the new pairs (another query set, or a restart
        // that recorded the journals before the rounds) count, for the pair and for
        // the person's gold share.
        for person in &mut self.people {
            for pair in &person.seen {
                if let Some(&i) = self.by_pair.get(pair) {
                    if i >= before {
                        self.answered[i] += 1;
                        person.answers += 1;
                    }
                }
            }
        }
        self.advance();
        self.items.len() - before
    }

    /// How the list stands now.
    pub fn counts(&mut self, now: u64) -> Counts {
        let mut c = Counts::default();
        for i in 0..self.items.len() {
            if self.items[i].gold {
                c.gold_answers += self.answered[i] as u64;
                continue;
            }
            c.answers += self.answered[i] as u64;
            if self.retired[i] {
                c.retired += 1;
                continue;
            }
            c.pairs += 1;
            if self.answered[i] >= self.overlap {
                c.full += 1;
            } else if self.answered[i] + self.storing[i] + self.live_leases(i, now) > 0 {
                c.started += 1;
            }
        }
        c
    }

    /// Whether `name` holds a pair now.
    pub fn holding(&self, name: &str, now: u64) -> bool {
        self.by_name
            .get(name)
            .is_some_and(|&p| self.people[p].lease.is_some_and(|(_, until)| until > now))
    }

    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Answers stored for the item at `i`.
    #[cfg(test)]
    pub fn answered(&self, i: usize) -> u32 {
        self.answered[i]
    }

    /// Answers stored to the list's pairs (each item's count, up to K; gold left
    /// out).
    pub fn total_answered(&self) -> u64 {
        (0..self.items.len())
            .filter(|&i| !self.items[i].gold)
            .map(|i| self.answered[i] as u64)
            .sum()
    }

    /// Pairs `name` has answered or is storing an answer to (gold included), and
    /// how many they would answer in all: the list's pairs still open and those
    /// they answered, gold included, so that a gold answer moves the count like any
    /// other.
    pub fn progress(&self, name: &str) -> (usize, usize) {
        let open = (0..self.items.len())
            .filter(|&i| self.listed(i) && self.answered[i] < self.overlap)
            .count();
        let fresh;
        let person = match self.by_name.get(name) {
            Some(&p) => &self.people[p],
            None => {
                fresh = Person::new(name, self.secret);
                &fresh
            }
        };
        let mut answered = 0;
        let mut open_and_seen = 0;
        for pair in &person.seen {
            if let Some(&i) = self.by_pair.get(pair) {
                answered += 1;
                if self.listed(i) && self.answered[i] < self.overlap {
                    open_and_seen += 1;
                }
            }
        }
        let open_unseen = open - open_and_seen;
        // The gold pairs still to come are in the total from the start, so that a
        // gold answer moves the count exactly as any other answer does.
        let gold_left = self
            .gold
            .iter()
            .filter(|&&g| !person.seen.contains(&self.items[g].pair()))
            .count();
        // Gold answers count among the answers the share is taken of: over L list
        // pairs, about s·L / (1 − s) gold ones come.
        let list = person.answers.saturating_sub(person.gold) as usize + open_unseen;
        let s = self.gold_share;
        let due = if s > 0.0 {
            (s / (1.0 - s) * list as f64 + person.shift)
                .round()
                .max(0.0) as usize
        } else {
            0
        };
        let gold_to_come = due.saturating_sub(person.gold as usize).min(gold_left);
        (answered, answered + open_unseen + gold_to_come)
    }

    fn person(&mut self, name: &str) -> usize {
        if let Some(&p) = self.by_name.get(name) {
            return p;
        }
        self.people.push(Person::new(name, self.secret));
        self.by_name.insert(name.to_string(), self.people.len() - 1);
        self.people.len() - 1
    }

    /// A stored answer, read back from a journal at start: `name` has seen the
    /// pair (a, b), and it counts towards that pair's K when it is in the list.
    pub fn record(&mut self, name: &str, a: u32, b: u32) {
        let p = self.person(name);
        let pair = crate::prefs::unordered(a, b);
        if self.people[p].seen.insert(pair) {
            if let Some(&i) = self.by_pair.get(&pair) {
                self.answered[i] += 1;
                self.people[p].answers += 1;
                self.people[p].gold += self.items[i].gold as u32;
                self.advance();
            }
        }
    }

    fn advance(&mut self) {
        while self.frontier < self.items.len()
            && (!self.listed(self.frontier) || self.answered[self.frontier] >= self.overlap)
        {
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
        let mut found = None;
        for i in self.frontier..self.items.len() {
            if !self.listed(i) || self.people[p].seen.contains(&self.items[i].pair()) {
                continue;
            }
            if self.taken(i, now) < self.overlap {
                found = Some(i);
                break;
            }
            may_free |= self.answered[i] < self.overlap;
        }
        let Some(mut i) = found else {
            return if may_free { Next::Wait } else { Next::Done };
        };
        // Gold only while there is a pair to hide it among.
        if self.gold_due(p) {
            if let Some(g) = self.next_gold(p) {
                i = g;
            }
        }
        let until = now + self.lease_ms;
        self.leases[i].push((p, until));
        self.people[p].lease = Some((i, until));
        Next::Ask(i)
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
        } else if self.items[i].gold {
            // A gold pair is answered only by whom it was (or now would be) handed
            // to: its ticket alone must not be a way to score on it. A lapsed hold,
            // or one a restart forgot, still counts.
            let was_held = self.people[p].lease.is_some_and(|(li, _)| li == i);
            if !(was_held || (self.gold_due(p) && self.next_gold(p) == Some(i))) {
                return Err(Refusal::Full);
            }
            self.release_lease(p);
        } else if self.retired[i] || self.taken(i, now) >= self.overlap {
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
        self.people[r.person].answers += 1;
        self.people[r.person].gold += self.items[r.item].gold as u32;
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
mod tests;
