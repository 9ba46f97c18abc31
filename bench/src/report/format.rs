//! Figures as the reports print them: the digits that mean something at each size.

use crate::cyclictest;

/// Nanoseconds as microseconds, with the digits that mean something at that size.
pub(super) fn us(ns: u64) -> String {
    let v = ns as f64 / 1e3;
    match v {
        v if v < 10.0 => format!("{v:.2} µs"),
        v if v < 1000.0 => format!("{v:.1} µs"),
        v => format!("{v:.0} µs"),
    }
}

/// A cyclictest figure (whole µs); at the histogram's end it is a lower bound.
pub(super) fn floor_us(v: u64) -> String {
    if v >= cyclictest::HISTOGRAM_US {
        format!("≥ {v} µs")
    } else {
        format!("{v} µs")
    }
}

pub(super) fn percent(share: f64) -> String {
    match 100.0 * share {
        0.0 => "0 %".into(),
        v if v < 0.01 => format!("{v:.3} %"),
        v if v < 1.0 => format!("{v:.2} %"),
        v if v < 10.0 => format!("{v:.1} %"),
        v => format!("{v:.0} %"),
    }
}

pub(super) fn times(r: Option<f64>) -> String {
    match r {
        Some(r) if r < 10.0 => format!("{r:.2}×"),
        Some(r) => format!("{r:.1}×"),
        None => "n/a".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_keep_their_meaningful_digits() {
        assert_eq!(us(1_023), "1.02 µs");
        assert_eq!(us(27_135), "27.1 µs");
        assert_eq!(us(2_200_000), "2200 µs");
        assert_eq!(percent(0.0021), "0.21 %");
        assert_eq!(percent(0.041), "4.1 %");
        assert_eq!(percent(0.0), "0 %");
        assert_eq!(times(Some(23.456)), "23.5×");
        assert_eq!(times(None), "n/a");
    }

    #[test]
    fn a_lower_bound_is_marked() {
        assert_eq!(floor_us(cyclictest::HISTOGRAM_US), "≥ 10000 µs");
        assert_eq!(floor_us(74), "74 µs");
    }
}
