use std::io::{self, Write};

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Lowest discernible and highest trackable values, ns. The figures of interest run from a 2 µs
/// round trip to 10 s stalls; a lowest discernible value of 1 ns keeps three significant digits
/// all the way down (with 1 µs HdrHistogram's buckets would be 512 ns wide below 1 ms, coarse
/// for a 2 µs round trip). Every figure of the monitor and the bench goes through this type.
const LOW_NS: u64 = 1;
const HIGH_NS: u64 = 10_000_000_000;
const SIGFIG: u8 = 3;

/// A latency distribution in nanoseconds. Recording never allocates; values outside the range
/// are clamped to it.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    histogram: Histogram<u64>,
}

/// The figures `summary.json` reports for each histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    pub count: u64,
    pub min: u64,
    pub mean: f64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            histogram: Histogram::new_with_bounds(LOW_NS, HIGH_NS, SIGFIG).expect("valid bounds"),
        }
    }
}

impl LatencyHistogram {
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.histogram.saturating_record(ns.clamp(1, HIGH_NS));
    }

    pub fn len(&self) -> u64 {
        self.histogram.len()
    }

    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    pub fn value_at_quantile(&self, q: f64) -> u64 {
        self.histogram.value_at_quantile(q)
    }

    /// Share of the recorded values above `ns`.
    pub fn fraction_above(&self, ns: u64) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        1.0 - self.histogram.quantile_below(ns)
    }

    pub fn percentiles(&self) -> Percentiles {
        let h = &self.histogram;
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            min: h.min(),
            mean: h.mean(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }

    /// `(1 / (1 - q), value in µs)` points of the percentile distribution, for log-log plots.
    pub fn percentile_curve(&self) -> Vec<(f64, f64)> {
        self.histogram
            .iter_quantiles(5)
            .filter(|v| v.quantile_iterated_to() < 1.0)
            .map(|v| {
                (
                    1.0 / (1.0 - v.quantile_iterated_to()),
                    v.value_iterated_to() as f64 / 1000.0,
                )
            })
            .collect()
    }

    /// The percentile distribution in the text format of HdrHistogram's
    /// `outputPercentileDistribution` (values in µs), readable by its plotting tools.
    pub fn write_hgrm(&self, w: &mut impl Write) -> io::Result<()> {
        let h = &self.histogram;
        writeln!(
            w,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        )?;
        let mut total = 0u64;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / 1000.0;
            if q < 1.0 {
                writeln!(
                    w,
                    "{value:>12.3} {q:>14.12} {total:>10} {:>14.2}",
                    1.0 / (1.0 - q)
                )?;
            } else {
                writeln!(w, "{value:>12.3} {q:>14.12} {total:>10}")?;
            }
        }
        writeln!(
            w,
            "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
            h.mean() / 1000.0,
            h.stdev() / 1000.0
        )?;
        writeln!(
            w,
            "#[Max     = {:>12.3}, Total count    = {:>12}]",
            h.max() as f64 / 1000.0,
            h.len()
        )?;
        // HdrHistogram's sub-bucket count: the power of two that holds 2 * 10^sigfig values.
        let sub_buckets = (2.0 * 10f64.powi(i32::from(h.sigfig())))
            .log2()
            .ceil()
            .exp2() as u64;
        writeln!(
            w,
            "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
            h.buckets(),
            sub_buckets
        )
    }
}

/// Every histogram the monitor keeps.
#[derive(Debug, Clone, Default)]
pub struct Histograms {
    pub latency: LatencyHistogram,
    pub period: LatencyHistogram,
    pub period_jitter: LatencyHistogram,
    pub wake_latency: LatencyHistogram,
    pub compute: LatencyHistogram,
    pub response: LatencyHistogram,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_uniform_spread() {
        let mut h = LatencyHistogram::default();
        for us in 1..=1000 {
            h.record(us * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        assert!((p.p50 as f64 - 500_000.0).abs() / 500_000.0 < 0.002);
        assert!((p.p99 as f64 - 990_000.0).abs() / 990_000.0 < 0.002);
        assert!(p.max >= 999_000 && p.max <= 1_001_000);
        assert!((h.fraction_above(900_000) - 0.1).abs() < 0.002);
    }

    #[test]
    fn hgrm_text_has_the_tools_layout() {
        let mut h = LatencyHistogram::default();
        for ns in [2_000, 3_000, 50_000, 1_000_000] {
            h.record(ns);
        }
        let mut out = Vec::new();
        h.write_hgrm(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"));
        assert!(
            text.contains("#[Max     =     1000.4")
                && text.contains("Total count    =            4]"),
            "{text}"
        );
        assert!(text.contains("SubBuckets     =         2048]"), "{text}");
        let last_row = text
            .lines()
            .rfind(|l| !l.starts_with('#') && !l.trim().is_empty())
            .unwrap();
        assert!(last_row.contains("1.000000000000"), "{last_row}");
    }

    #[test]
    fn every_value_keeps_three_significant_digits_down_to_nanoseconds() {
        for ns in [
            1,
            7,
            999,
            1_000,
            1_001,
            2_345,
            20_047,
            437_123,
            1_234_567,
            9_876_543_210,
        ] {
            let mut h = LatencyHistogram::default();
            h.record(ns);
            let p = h.percentiles();
            for v in [p.p50, p.min, p.max] {
                let error = v.abs_diff(ns) as f64 / ns as f64;
                assert!(error <= 0.001, "{ns} ns came back as {v} ns");
            }
        }
        // Neighbours a nanosecond apart below 2048 ns stay apart.
        let mut h = LatencyHistogram::default();
        h.record(1_000);
        h.record(1_001);
        assert_eq!((h.percentiles().min, h.percentiles().max), (1_000, 1_001));
    }

    #[test]
    fn out_of_range_values_are_clamped_not_lost() {
        let mut h = LatencyHistogram::default();
        h.record(0);
        h.record(u64::MAX);
        assert_eq!(h.len(), 2);
    }
}
