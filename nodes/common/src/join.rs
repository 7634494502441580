//! Joins messages that belong to the same control step (episode, step) and arrive on
//! different topics in any order.

use std::collections::BTreeMap;

/// Identifies a control step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct StepKey {
    pub episode: u32,
    pub step: u32,
}

/// Collects the parts of a step until all are present; keeps at most `capacity` incomplete
/// steps (the oldest are evicted and counted).
#[derive(Debug)]
pub struct Joiner<P> {
    pending: BTreeMap<StepKey, P>,
    capacity: usize,
    evicted: u64,
    done_upto: Option<StepKey>,
    dedup: bool,
}

impl<P: Default> Joiner<P> {
    pub fn new(capacity: usize) -> Self {
        Joiner {
            pending: BTreeMap::new(),
            capacity: capacity.max(1),
            evicted: 0,
            done_upto: None,
            dedup: true,
        }
    }

    /// A joiner that completes a step again when all its parts arrive again (a re-sent state
    /// must be answered again).
    pub fn without_dedup(capacity: usize) -> Self {
        Joiner {
            dedup: false,
            ..Self::new(capacity)
        }
    }

    /// Updates the parts of `key` with `f`; returns the parts once `complete` holds (and forgets
    /// the key). Steps at or before the newest completed one are ignored (duplicates, e.g. a
    /// re-sent state), so each step completes at most once (unless built `without_dedup`).
    pub fn offer(
        &mut self,
        key: StepKey,
        f: impl FnOnce(&mut P),
        complete: impl Fn(&P) -> bool,
    ) -> Option<P> {
        if self.dedup && self.done_upto.is_some_and(|d| key <= d) {
            return None;
        }
        let parts = self.pending.entry(key).or_default();
        f(parts);
        if complete(parts) {
            let p = self.pending.remove(&key);
            self.done_upto = Some(key);
            // Older incomplete steps can no longer complete in order.
            let stale: Vec<StepKey> = self.pending.range(..key).map(|(k, _)| *k).collect();
            for k in stale {
                self.pending.remove(&k);
                self.evicted += 1;
            }
            return p;
        }
        while self.pending.len() > self.capacity {
            if let Some((&k, _)) = self.pending.iter().next() {
                self.pending.remove(&k);
                self.evicted += 1;
            }
        }
        None
    }

    /// Forgets the completion history (e.g. when a new run starts with episode 0 again).
    pub fn reset(&mut self) {
        self.pending.clear();
        self.done_upto = None;
    }

    /// Incomplete steps dropped so far.
    pub fn evicted(&self) -> u64 {
        self.evicted
    }

    pub fn pending(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default, Debug, PartialEq)]
    struct Two {
        a: Option<u32>,
        b: Option<u32>,
    }

    fn k(step: u32) -> StepKey {
        StepKey { episode: 0, step }
    }

    #[test]
    fn joins_in_any_order_once() {
        let mut j: Joiner<Two> = Joiner::new(8);
        let done = |p: &Two| p.a.is_some() && p.b.is_some();
        assert_eq!(j.offer(k(0), |p| p.b = Some(2), done), None);
        assert_eq!(
            j.offer(k(0), |p| p.a = Some(1), done),
            Some(Two {
                a: Some(1),
                b: Some(2)
            })
        );
        // A duplicate of a completed step is ignored.
        assert_eq!(j.offer(k(0), |p| p.a = Some(1), done), None);
        assert_eq!(j.offer(k(0), |p| p.b = Some(1), done), None);
        assert_eq!(j.pending(), 0);
    }

    #[test]
    fn without_dedup_completes_again() {
        let mut j: Joiner<Two> = Joiner::without_dedup(8);
        let done = |p: &Two| p.a.is_some() && p.b.is_some();
        for _ in 0..2 {
            assert!(j.offer(k(3), |p| p.a = Some(1), done).is_none());
            assert!(j.offer(k(3), |p| p.b = Some(1), done).is_some());
        }
    }

    #[test]
    fn bounded_and_stale_steps_evicted() {
        let mut j: Joiner<Two> = Joiner::new(2);
        let done = |p: &Two| p.a.is_some() && p.b.is_some();
        for s in 1..=4 {
            j.offer(k(s), |p| p.a = Some(s), done);
        }
        assert_eq!(j.pending(), 2);
        assert_eq!(j.evicted(), 2);
        assert!(j.offer(k(4), |p| p.b = Some(0), done).is_some());
        assert_eq!(j.pending(), 0); // step 3 can no longer complete
        assert_eq!(j.evicted(), 3);
    }
}
