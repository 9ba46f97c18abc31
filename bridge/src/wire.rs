//! A payload's bytes on the link: exactly its `#[repr(C)]` image (`docs/bus.md`), so that the
//! far side's copy is the near side's sample, sequence numbers and run ids included. Both ends
//! must have the same layout: the schema's type name is part of every key ([`crate::link`]).

use bus::payload::{CandidateSample, EpisodeSample, FitnessSample, GainsSample, JobSample};
use bus::{CommandSample, Payload, StateSample, Topic};

/// A payload that crosses the link.
///
/// # Safety
/// The type has no padding (its bytes are all initialised) and every bit pattern of its size is
/// a valid value (integers, floats and byte arrays only).
pub unsafe trait Wire: Payload {
    /// Where a newer sample makes older ones worthless (the job): a repeated sample is not
    /// published again.
    const LATEST_VALUE: bool = false;

    /// Whether a proxy standing in for worker `worker` relays this sample (candidates go to
    /// their own worker only).
    fn for_worker(&self, _worker: Option<u32>) -> bool {
        true
    }
}

// SAFETY (all seven): every field is a u32, u64, f64 or an array of them or of u8, laid out
// without gaps: the sizes `bus::payload`'s layout tests fix are the sums of the field sizes,
// checked again here at compile time.
const _: () = {
    assert!(size_of::<StateSample>() == 280);
    assert!(size_of::<CommandSample>() == 320);
    assert!(size_of::<GainsSample>() == 8 + 4 + 4 + 32 * 8);
    assert!(size_of::<EpisodeSample>() == 16);
    assert!(size_of::<JobSample>() == 8 + 4 + 4 + 8 + 32 * 8 + 256);
    assert!(size_of::<CandidateSample>() == 8 + 8 + 4 * 4 + 16 * 8);
    assert!(size_of::<FitnessSample>() == 8 + 8 + 4 + 4 + 8);
};
unsafe impl Wire for StateSample {}
unsafe impl Wire for CommandSample {}
unsafe impl Wire for GainsSample {}
unsafe impl Wire for EpisodeSample {}
unsafe impl Wire for JobSample {
    const LATEST_VALUE: bool = true;
}
unsafe impl Wire for CandidateSample {
    fn for_worker(&self, worker: Option<u32>) -> bool {
        worker.is_none_or(|w| w == self.worker)
    }
}
unsafe impl Wire for FitnessSample {}

/// The largest payload (the job).
pub const MAX_BYTES: usize = size_of::<JobSample>();

/// Every topic, in a fixed order (an index for per-topic tables).
pub const TOPICS: [Topic; 7] = [
    Topic::State,
    Topic::Command,
    Topic::Gains,
    Topic::Episode,
    Topic::Job,
    Topic::Candidates,
    Topic::Fitness,
];

pub fn topic_index(topic: Topic) -> usize {
    TOPICS
        .iter()
        .position(|t| *t == topic)
        .expect("every topic is listed")
}

/// The sample's bytes.
pub fn bytes<T: Wire>(sample: &T) -> &[u8] {
    // SAFETY: `Wire` types have no padding, so all `size_of::<T>()` bytes are initialised; the
    // slice borrows `sample`.
    unsafe { std::slice::from_raw_parts((sample as *const T).cast::<u8>(), size_of::<T>()) }
}

/// The sample whose bytes these are, if they are as many as a `T` has.
pub fn from_bytes<T: Wire>(bytes: &[u8]) -> Option<T> {
    (bytes.len() == size_of::<T>()).then(|| {
        // SAFETY: the length is checked, every bit pattern is a valid `T` (`Wire`), and the read
        // does not assume the buffer's alignment.
        unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
    })
}

/// A sample's size on `topic`.
pub fn size_of_topic(topic: Topic) -> usize {
    match topic {
        Topic::State => size_of::<StateSample>(),
        Topic::Command => size_of::<CommandSample>(),
        Topic::Gains => size_of::<GainsSample>(),
        Topic::Episode => size_of::<EpisodeSample>(),
        Topic::Job => size_of::<JobSample>(),
        Topic::Candidates => size_of::<CandidateSample>(),
        Topic::Fitness => size_of::<FitnessSample>(),
    }
}

/// Whether `topic` carries a latest value ([`Wire::LATEST_VALUE`]).
pub fn is_latest_value(topic: Topic) -> bool {
    match topic {
        Topic::State => StateSample::LATEST_VALUE,
        Topic::Command => CommandSample::LATEST_VALUE,
        Topic::Gains => GainsSample::LATEST_VALUE,
        Topic::Episode => EpisodeSample::LATEST_VALUE,
        Topic::Job => JobSample::LATEST_VALUE,
        Topic::Candidates => CandidateSample::LATEST_VALUE,
        Topic::Fitness => FitnessSample::LATEST_VALUE,
    }
}

/// The schema's type name of `topic`'s payload.
pub fn type_name(topic: Topic) -> &'static str {
    match topic {
        Topic::State => StateSample::TYPE_NAME,
        Topic::Command => CommandSample::TYPE_NAME,
        Topic::Gains => GainsSample::TYPE_NAME,
        Topic::Episode => EpisodeSample::TYPE_NAME,
        Topic::Job => JobSample::TYPE_NAME,
        Topic::Candidates => CandidateSample::TYPE_NAME,
        Topic::Fitness => FitnessSample::TYPE_NAME,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Wire + PartialEq>(sample: T) {
        let image = bytes(&sample).to_vec();
        assert_eq!(image.len(), size_of_topic(T::TOPIC));
        assert_eq!(from_bytes::<T>(&image), Some(sample));
        // From an unaligned buffer too (Zenoh's buffers promise no alignment).
        let mut shifted = vec![0u8; image.len() + 1];
        shifted[1..].copy_from_slice(&image);
        assert_eq!(from_bytes::<T>(&shifted[1..]), Some(sample));
        assert_eq!(
            from_bytes::<T>(&image[1..]),
            None,
            "a short image is refused"
        );
    }

    #[test]
    fn samples_cross_bit_for_bit() {
        let mut s = StateSample::default();
        s.header.seq = 41;
        s.header.run_id = 0xdead_beef_0123_4567;
        s.header.loop_figures.round_trip_ns = 123_456;
        s.body.position_m = [1.0, -2.5, f64::MIN_POSITIVE];
        round_trip(s);
        let mut c = CommandSample::default();
        c.header.state_seq = 41;
        c.header.run_id = s.header.run_id;
        c.body.u = [9.81, 0.1, -0.2, 1e-300];
        round_trip(c);
        round_trip(GainsSample {
            id: 7,
            controller: 1,
            reserved: 0,
            values: [0.5; 32],
        });
        round_trip(EpisodeSample { id: 3, gains_id: 2 });
        let mut scenario = [0u8; 256];
        scenario[..7].copy_from_slice(b"nominal");
        round_trip(JobSample {
            job_id: 11,
            target: 1,
            scenario_len: 7,
            effort_weight: 0.01,
            base_gains: [1.5; 32],
            scenario,
        });
        round_trip(CandidateSample {
            job_id: 11,
            batch: 4,
            index: 14,
            worker: 2,
            dims: 6,
            reserved: 0,
            values: [0.25; 16],
        });
        round_trip(FitnessSample {
            job_id: 11,
            batch: 4,
            index: 14,
            worker: 2,
            fitness: 0.125,
        });
    }

    #[test]
    fn a_nan_keeps_its_bits() {
        let mut c = CommandSample::default();
        c.body.u[0] = f64::from_bits(0x7ff8_0000_dead_beef);
        let back = from_bytes::<CommandSample>(bytes(&c)).unwrap();
        assert_eq!(back.body.u[0].to_bits(), 0x7ff8_0000_dead_beef);
    }

    #[test]
    fn candidates_go_to_their_own_worker() {
        let c = CandidateSample {
            worker: 3,
            ..Default::default()
        };
        assert!(c.for_worker(Some(3)));
        assert!(!c.for_worker(Some(2)));
        assert!(c.for_worker(None));
        assert!(FitnessSample::default().for_worker(Some(2)));
    }

    #[test]
    fn topics_are_indexed_once() {
        for (i, t) in TOPICS.iter().enumerate() {
            assert_eq!(topic_index(*t), i);
            assert!(size_of_topic(*t) <= MAX_BYTES);
            assert!(type_name(*t).starts_with("quadloop."));
        }
    }
}
