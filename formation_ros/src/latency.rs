//! A latency histogram in constant memory, for the plant's loop latency (plant_sim's
//! `command_latency` in `summary.json`).
//!
//! The real-time loop latency of step k is measured where the loop closes, at the plant: from
//! the tick that publishes the measurements of step k (plant_sim's step clock) to the arrival
//! of an agent's command stamped t_k (the same clock, so no clock offset enters). One sample per
//! command received; a long run records millions, so samples are not kept: each goes into one of
//! [`BUCKETS`] log-spaced buckets, [`SUB_OCTAVE`] per octave from [`LOWEST`] up (each bucket
//! about 4.4 % wide), and a quantile is reported as the upper edge of the bucket that holds it:
//! never below the true quantile and at most one bucket width above it (also never above the
//! largest sample, which is kept exactly).

use serde::{Deserialize, Serialize};

/// Buckets per octave.
pub const SUB_OCTAVE: usize = 16;
/// Octaves covered above [`LOWEST`]: 2^30 us, about 18 minutes.
pub const OCTAVES: usize = 30;
/// Upper edge of the first bucket, s (1 us): every sample below lands in it.
pub const LOWEST: f64 = 1e-6;
/// Number of buckets (the last one is open above).
pub const BUCKETS: usize = SUB_OCTAVE * OCTAVES + 1;

/// Log-spaced latency histogram (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    samples: u64,
    max: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// A histogram's figures, microseconds (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatencySummary {
    /// Samples recorded.
    pub samples: u64,
    /// Median, us (upper edge of its bucket).
    pub p50_us: f64,
    /// 90th percentile, us.
    pub p90_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// Largest sample, us (exact).
    pub max_us: f64,
}

impl LatencyHistogram {
    /// An empty histogram (its memory is allocated once, here).
    pub fn new() -> Self {
        LatencyHistogram {
            counts: vec![0; BUCKETS],
            samples: 0,
            max: 0.0,
        }
    }

    /// The bucket of a latency of `s` seconds: 0 for anything up to [`LOWEST`] (and for a
    /// negative or NaN value), else 1 + the number of sub-octaves above it, capped at the last.
    pub fn bucket(s: f64) -> usize {
        if s.is_nan() || s <= LOWEST {
            return 0;
        }
        let b = ((s / LOWEST).log2() * SUB_OCTAVE as f64).ceil();
        if b >= (BUCKETS - 1) as f64 {
            BUCKETS - 1
        } else {
            b as usize
        }
    }

    /// The upper edge of bucket `b`, s (infinite for the last one).
    pub fn upper_edge(b: usize) -> f64 {
        if b >= BUCKETS - 1 {
            f64::INFINITY
        } else {
            LOWEST * 2f64.powf(b as f64 / SUB_OCTAVE as f64)
        }
    }

    /// Records one latency of `s` seconds.
    pub fn record(&mut self, s: f64) {
        self.counts[Self::bucket(s)] += 1;
        self.samples += 1;
        if s > self.max {
            self.max = s;
        }
    }

    /// Samples recorded.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The largest sample, s (0 when empty).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The `q`-quantile (0 < q <= 1), s: the upper edge of the bucket holding the
    /// ceil(q n)-th smallest sample, or the largest sample if that is lower. `None` when empty.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        if self.samples == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.samples as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(Self::upper_edge(b).min(self.max));
            }
        }
        Some(self.max)
    }

    /// The figures of `summary.json`, or `None` when nothing was recorded.
    pub fn summary(&self) -> Option<LatencySummary> {
        let us = |q: f64| self.quantile(q).map(|s| s * 1e6);
        Some(LatencySummary {
            samples: self.samples,
            p50_us: us(0.5)?,
            p90_us: us(0.9)?,
            p99_us: us(0.99)?,
            max_us: self.max * 1e6,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The exact q-quantile of `v` by the same rank rule (the ceil(q n)-th smallest).
    fn exact(v: &[f64], q: f64) -> f64 {
        let mut s = v.to_vec();
        s.sort_by(|a, b| a.total_cmp(b));
        let rank = ((q * s.len() as f64).ceil() as usize).max(1);
        s[rank - 1]
    }

    #[test]
    fn an_empty_histogram_has_no_figures() {
        let h = LatencyHistogram::new();
        assert_eq!(h.quantile(0.5), None);
        assert_eq!(h.summary(), None);
    }

    #[test]
    fn buckets_are_log_spaced_and_cover_their_samples() {
        assert_eq!(LatencyHistogram::bucket(0.0), 0);
        assert_eq!(LatencyHistogram::bucket(-1.0), 0);
        assert_eq!(LatencyHistogram::bucket(f64::NAN), 0);
        assert_eq!(LatencyHistogram::bucket(LOWEST), 0);
        // one octave above the lowest edge is SUB_OCTAVE buckets up
        assert_eq!(LatencyHistogram::bucket(2.0 * LOWEST), SUB_OCTAVE);
        assert_eq!(LatencyHistogram::bucket(1e9), BUCKETS - 1);
        for s in [3e-6, 1e-4, 4.99e-3, 5e-3, 0.0123, 2.5, 1000.0] {
            let b = LatencyHistogram::bucket(s);
            assert!(
                LatencyHistogram::upper_edge(b) >= s,
                "{s} above its bucket {b}"
            );
            assert!(
                LatencyHistogram::upper_edge(b - 1) < s,
                "{s} not in its bucket {b}"
            );
        }
    }

    #[test]
    fn quantiles_of_a_known_sample() {
        // 1 ms to 100 ms in 1 ms steps: p50 = 50 ms, p90 = 90 ms, p99 = 99 ms
        let mut h = LatencyHistogram::new();
        for i in 1..=100 {
            h.record(i as f64 * 1e-3);
        }
        let s = h.summary().unwrap();
        assert_eq!(s.samples, 100);
        for (got, want) in [(s.p50_us, 50e3), (s.p90_us, 90e3), (s.p99_us, 99e3)] {
            assert!(
                got >= want && got <= want * 2f64.powf(1.0 / 16.0),
                "{got} for {want}"
            );
        }
        assert_eq!(s.max_us, 100e3);
    }

    #[test]
    fn a_quantile_is_never_above_the_largest_sample() {
        let mut h = LatencyHistogram::new();
        h.record(0.0042);
        assert_eq!(h.quantile(0.99), Some(0.0042));
    }

    proptest! {
        /// Every reported quantile is at or above the exact one and less than one bucket
        /// width (2^(1/16)) above it.
        #[test]
        fn quantiles_bound_the_exact_ones(v in prop::collection::vec(2e-6f64..10.0, 1..400),
                                          q in 0.01f64..1.0) {
            let mut h = LatencyHistogram::new();
            for &x in &v {
                h.record(x);
            }
            let want = exact(&v, q);
            let got = h.quantile(q).unwrap();
            prop_assert!(got >= want, "{got} below the exact {want}");
            prop_assert!(got <= want * 2f64.powf(1.0 / SUB_OCTAVE as f64) * (1.0 + 1e-12),
                "{got} more than a bucket above {want}");
        }
    }
}
