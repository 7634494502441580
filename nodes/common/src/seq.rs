//! Step-sequence checks on a subscription: the suite's messages carry `(episode, step)`, so a
//! subscriber can tell when samples never arrived (a gap), came twice or out of order, which
//! RustDDS itself does not report (no SAMPLE_LOST status). Nodes put these counters into
//! `/diagnostics`, so a subscriber that cannot keep up is never silent.

use crate::join::StepKey;

/// What one received step means for the sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// The next step (or the first one).
    Next,
    /// The same step again (lockstep re-sends the state while it waits for a command).
    Repeat,
    /// Steps were skipped: this many never arrived.
    Gap(u64),
    /// Older than the last one.
    OutOfOrder,
}

/// Counters of one topic's step sequence.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StepSeq {
    last: Option<StepKey>,
    /// Whether the first step received must be step 0 of episode 0 (a subscriber that was up
    /// before the run started); otherwise any first step is fine (one joining a run).
    from_start: bool,
    /// Steps that never arrived (gaps within an episode, or a new episode not starting at 0).
    pub missed: u64,
    /// Steps received again.
    pub repeated: u64,
    /// Steps older than one received before.
    pub out_of_order: u64,
    /// Steps received.
    pub received: u64,
}

impl StepSeq {
    pub fn new() -> StepSeq {
        StepSeq::default()
    }

    /// A sequence that must begin at episode 0, step 0: the steps before the first one
    /// received count as missed (a subscriber that was up before the run but learnt of the
    /// publisher late, which on a lossy network can take seconds).
    pub fn from_start() -> StepSeq {
        StepSeq {
            from_start: true,
            ..StepSeq::default()
        }
    }

    /// Records one received step.
    pub fn observe(&mut self, key: StepKey) -> Seen {
        self.received += 1;
        let seen = match self.last {
            None if self.from_start && (key.episode, key.step) != (0, 0) => {
                Seen::Gap(u64::from(key.episode) + u64::from(key.step))
            }
            None => Seen::Next,
            Some(l) if key == l => Seen::Repeat,
            Some(l) if key < l => Seen::OutOfOrder,
            Some(l) if key.episode == l.episode => match key.step - l.step {
                1 => Seen::Next,
                d => Seen::Gap(u64::from(d - 1)),
            },
            // A later episode: its steps before this one are missing; so are whole episodes
            // in between (counted as one step each, their length being unknown).
            Some(l) => {
                let skipped = u64::from(key.episode - l.episode - 1) + u64::from(key.step);
                if skipped == 0 {
                    Seen::Next
                } else {
                    Seen::Gap(skipped)
                }
            }
        };
        match seen {
            Seen::Next => self.last = Some(key),
            Seen::Gap(n) => {
                self.missed += n;
                self.last = Some(key);
            }
            Seen::Repeat => self.repeated += 1,
            Seen::OutOfOrder => self.out_of_order += 1,
        }
        seen
    }

    /// Whether anything went wrong (repeats are normal in lockstep).
    pub fn faulty(&self) -> bool {
        self.missed > 0 || self.out_of_order > 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(episode: u32, step: u32) -> StepKey {
        StepKey { episode, step }
    }

    #[test]
    fn gaps_repeats_and_reordering_are_counted() {
        let mut s = StepSeq::new();
        assert_eq!(s.observe(k(0, 0)), Seen::Next);
        assert_eq!(s.observe(k(0, 1)), Seen::Next);
        assert_eq!(s.observe(k(0, 1)), Seen::Repeat);
        assert_eq!(s.observe(k(0, 4)), Seen::Gap(2));
        assert_eq!(s.observe(k(0, 3)), Seen::OutOfOrder);
        assert_eq!(s.observe(k(1, 0)), Seen::Next);
        assert_eq!(s.observe(k(1, 1)), Seen::Next);
        assert_eq!(s.observe(k(3, 2)), Seen::Gap(3));
        assert_eq!(
            (s.missed, s.repeated, s.out_of_order, s.received),
            (5, 1, 1, 8)
        );
        assert!(s.faulty());
        let mut clean = StepSeq::new();
        for step in 0..5 {
            clean.observe(k(0, step));
            clean.observe(k(0, step));
        }
        assert!(!clean.faulty());
    }

    #[test]
    fn a_subscriber_joining_late_starts_anywhere() {
        let mut s = StepSeq::new();
        assert_eq!(s.observe(k(2, 130)), Seen::Next);
        assert_eq!(s.observe(k(2, 131)), Seen::Next);
        assert_eq!(s.missed, 0);
        let mut s = StepSeq::from_start();
        assert_eq!(s.observe(k(0, 130)), Seen::Gap(130));
        assert_eq!(s.missed, 130);
        let mut s = StepSeq::from_start();
        assert_eq!(s.observe(k(0, 0)), Seen::Next);
        assert_eq!(s.missed, 0);
    }
}
