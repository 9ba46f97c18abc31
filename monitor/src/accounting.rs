use crate::TopicCounts;

/// Accounts for a topic's samples from two independent sources: what the publisher says it sent
/// (its own counter, carried in each sample) and what this reader saw (the samples it received,
/// and the gaps in their sequence numbers, which are losses). A clean topic has
/// `published = received + lost`; [`TopicCounts::unaccounted`] is what is not.
///
/// `seq` counts from 0 per publisher run; when it goes backwards (or [`SequenceAccount::new_run`]
/// says so) a new run has started and the previous run's figures are closed. The account starts
/// with the first sample the reader sees: a reader attached to a flight under way (restarted,
/// say) counts the publisher's samples from that one on; runs that start while it watches count
/// from their first sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequenceAccount {
    closed: TopicCounts,
    current: Option<Run>,
    runs: u64,
    /// A run was closed: the next one counts from its start.
    watching: bool,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Run {
    /// The publisher's count at the first sample counted (samples before it are not ours).
    published_at_start: u64,
    /// The publisher's count including the newest sample.
    published: u64,
    /// The next `seq` expected.
    next: u64,
    received: u64,
    lost: u64,
}

impl SequenceAccount {
    /// Counts a sample numbered `seq`, sent when its publisher had sent `published_before`
    /// samples of this run (its own counter, modulo 2^32); returns how many were lost just
    /// before it (the gap in `seq`).
    #[inline]
    pub fn see(&mut self, seq: u64, published_before: u32) -> u64 {
        match &mut self.current {
            Some(run) if seq >= run.next => {
                let gap = seq - run.next;
                run.next = seq + 1;
                run.received += 1;
                run.lost += gap;
                run.published = widen(published_before, run.published) + 1;
                gap
            }
            Some(_) => {
                self.new_run();
                self.see_first(seq, published_before)
            }
            None => self.see_first(seq, published_before),
        }
    }

    fn see_first(&mut self, seq: u64, published_before: u32) -> u64 {
        self.runs += 1;
        // A run that started while we watched counts from its start; otherwise from here.
        let (gap, at_start) = if self.watching {
            (seq, 0)
        } else {
            (0, u64::from(published_before))
        };
        self.current = Some(Run {
            published_at_start: at_start,
            published: u64::from(published_before) + 1,
            next: seq + 1,
            received: 1,
            lost: gap,
        });
        gap
    }

    /// Closes the current run (its publisher restarted).
    pub fn new_run(&mut self) {
        if let Some(run) = self.current.take() {
            let c = run.counts();
            self.closed.published += c.published;
            self.closed.received += c.received;
            self.closed.lost += c.lost;
            self.watching = true;
        }
    }

    pub fn counts(&self) -> TopicCounts {
        let c = self.current.map(|r| r.counts()).unwrap_or_default();
        TopicCounts {
            published: self.closed.published + c.published,
            received: self.closed.received + c.received,
            lost: self.closed.lost + c.lost,
        }
    }

    pub fn runs(&self) -> u64 {
        self.runs
    }
}

impl Run {
    fn counts(&self) -> TopicCounts {
        TopicCounts {
            published: self.published - self.published_at_start,
            received: self.received,
            lost: self.lost,
        }
    }
}

/// The full count a 32-bit counter stands for, given the last full count (it only grows).
fn widen(low: u32, last: u64) -> u64 {
    let candidate = (last & !0xffff_ffff) | u64::from(low);
    if candidate + (1 << 31) < last {
        candidate + (1 << 32)
    } else {
        candidate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples as a publisher sends them: seq and its own count agree.
    fn send(a: &mut SequenceAccount, seqs: &[u64]) -> u64 {
        seqs.iter().map(|&s| a.see(s, s as u32)).sum()
    }

    #[test]
    fn gaps_are_losses_and_restarts_close_a_run() {
        let mut a = SequenceAccount::default();
        assert_eq!(send(&mut a, &[0, 1, 2, 5, 6]), 2);
        let c = a.counts();
        assert_eq!((c.published, c.received, c.lost), (7, 5, 2));
        assert_eq!(c.unaccounted(), 0);
        // A restarted publisher: seq 1 is the second sample of a new run, seq 0 was lost.
        assert_eq!(send(&mut a, &[1, 2]), 1);
        let c = a.counts();
        assert_eq!((c.published, c.received, c.lost), (10, 7, 3));
        assert_eq!(a.runs(), 2);
    }

    #[test]
    fn a_reader_attached_mid_run_counts_from_what_it_sees() {
        let mut a = SequenceAccount::default();
        assert_eq!(send(&mut a, &[100, 101, 103]), 1);
        let c = a.counts();
        assert_eq!((c.published, c.received, c.lost), (4, 3, 1));
    }

    #[test]
    fn a_publisher_whose_count_disagrees_with_what_arrived_is_unaccounted() {
        // The publisher says it sent 10 before seq 3: 7 samples went missing without a gap
        // (a publisher that skipped numbers, or a second one).
        let mut a = SequenceAccount::default();
        a.see(0, 0);
        a.see(1, 1);
        a.see(2, 2);
        a.see(3, 10);
        let c = a.counts();
        assert_eq!((c.published, c.received, c.lost), (11, 4, 0));
        assert_eq!(c.unaccounted(), 7);
    }

    #[test]
    fn the_publishers_32_bit_count_is_widened_across_its_wrap() {
        assert_eq!(widen(5, (1 << 32) - 3), (1 << 32) + 5);
        assert_eq!(widen(7, 6), 7);
        assert_eq!(widen(u32::MAX, (1 << 32) + 1), (1 << 32) - 1 + (1 << 32));
    }
}
