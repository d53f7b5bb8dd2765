//! Data ranges and "nice" axis ticks (the policy in the crate docs).

use crate::numbers::num;

/// Padding of an axis range on each side, as a fraction of the data's span (5 %, matplotlib's
/// default margin).
pub const PADDING: f64 = 0.05;

/// The most ticks [`nice_ticks`] returns, whatever the input.
pub const MAX_TICKS: usize = 100;

/// Finite minimum and maximum of `vals`, or `None` when there is no finite value.
pub fn finite_range(vals: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    vals.into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `[lo, hi]` of the finite `vals` padded by [`PADDING`] of the span on each side; a single
/// value `v` (or values equal to 1e-12 relative) gets `v ± max(0.1 |v|, 0.05)`, no finite
/// value `[0, 1]`.
pub fn padded_range(vals: impl IntoIterator<Item = f64>) -> (f64, f64) {
    match finite_range(vals) {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi - lo <= 1e-12 * (1.0 + lo.abs()) => {
            let d = (0.1 * lo.abs()).max(0.05);
            (lo - d, hi + d)
        }
        Some((lo, hi)) => {
            let pad = PADDING * (hi - lo);
            (lo - pad, hi + pad)
        }
    }
}

/// The "nice" step (1, 2 or 5 times a power of ten) nearest to `raw` (Heckbert's rounding of
/// the mantissa: below 1.5 to 1, below 3 to 2, below 7 to 5, else 10), so `step / raw` lies in
/// `(2/3, 5/3]`. `1` for a non-positive or non-finite `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let base = 10f64.powf(raw.log10().floor());
    let m = raw / base;
    let n = if m < 1.5 {
        1.0
    } else if m < 3.0 {
        2.0
    } else if m < 7.0 {
        5.0
    } else {
        10.0
    };
    n * base
}

/// Ticks of an axis: the step and the multiples of it inside the axis range, ascending.
#[derive(Debug, Clone, PartialEq)]
pub struct Ticks {
    /// Distance between ticks.
    pub step: f64,
    /// Tick positions (data units); `0` is written `0.0`, never `-0.0`.
    pub values: Vec<f64>,
}

/// About `target` nice ticks inside `[lo, hi]` (between `0.6 target` and `1.5 target`
/// intervals, at most [`MAX_TICKS`] ticks); empty for an empty or non-finite interval. With
/// `integer`, the step is a whole number at least 1 (iteration axes).
pub fn nice_ticks(lo: f64, hi: f64, target: usize, integer: bool) -> Ticks {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return Ticks {
            step: 1.0,
            values: Vec::new(),
        };
    }
    let mut step = nice_step((hi - lo) / target.max(1) as f64);
    if integer {
        step = step.max(1.0).round();
    }
    let eps = 1e-9 * step;
    let k0 = ((lo - eps) / step).ceil();
    let k1 = ((hi + eps) / step).floor();
    let mut values = Vec::new();
    let mut k = k0;
    while k <= k1 && values.len() < MAX_TICKS {
        let v = k * step;
        values.push(if v == 0.0 { 0.0 } else { v });
        k += 1.0;
    }
    Ticks { step, values }
}

/// Label of tick `v` on an axis of step `step`: as many decimals as the step needs (0 to 6).
pub fn tick_label(v: f64, step: f64) -> String {
    let d = if step.is_finite() && step > 0.0 {
        (-(step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize
    } else {
        2
    };
    num(v, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `step = m 10^k` with `m` in {1, 2, 5}.
    fn is_nice(step: f64) -> bool {
        let base = 10f64.powf(step.log10().floor());
        let m = step / base;
        [1.0, 2.0, 5.0, 10.0]
            .iter()
            .any(|n| (m - n).abs() < 1e-9 * n)
    }

    #[test]
    fn examples() {
        let t = nice_ticks(-62.0, 30.0, 6, false);
        assert_eq!(t.step, 20.0);
        assert_eq!(t.values, vec![-60.0, -40.0, -20.0, 0.0, 20.0]);
        let t = nice_ticks(-1.1, 0.12, 8, false);
        assert!((t.step - 0.2).abs() < 1e-12);
        assert_eq!(t.values.len(), 6);
        assert_eq!(tick_label(t.values[0], t.step), "-1.0");
        assert_eq!(tick_label(t.values[5], t.step), "0.0");
        assert!(t.values.iter().all(|v| v.to_bits() != (-0.0f64).to_bits()));
        // the ends are inside within 1e-9 step: 0.1 * 3 is not exactly 0.3
        let t = nice_ticks(0.1, 0.3, 2, false);
        assert_eq!(t.values.len(), 3, "{t:?}");
        let t = nice_ticks(0.0, 3.0, 10, true);
        assert_eq!(t.values, vec![0.0, 1.0, 2.0, 3.0]);
        assert_eq!(tick_label(2.0, 1.0), "2");
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert!(nice_ticks(1.0, 1.0, 5, false).values.is_empty());
        assert!(nice_ticks(f64::NAN, 1.0, 5, false).values.is_empty());
        assert!(nice_ticks(0.0, f64::INFINITY, 5, false).values.is_empty());
        assert_eq!(nice_ticks(0.0, 1e6, 100_000, false).values.len(), MAX_TICKS);
        assert_eq!(nice_step(0.0), 1.0);
        assert_eq!(nice_step(7.0), 10.0);
        assert_eq!(nice_step(0.029), 0.02);
    }

    #[test]
    fn ranges() {
        let (lo, hi) = padded_range([0.3]);
        assert!(
            (lo - 0.25).abs() < 1e-12 && (hi - 0.35).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(padded_range([f64::NAN]), (0.0, 1.0));
        assert_eq!(padded_range([]), (0.0, 1.0));
        let (lo, hi) = padded_range([-1.0, 1.0, f64::INFINITY]);
        assert!(
            (lo + 1.1).abs() < 1e-12 && (hi - 1.1).abs() < 1e-12,
            "{lo} {hi}"
        );
        let (lo, hi) = padded_range([-20.0, f64::NAN]);
        assert!(
            (lo + 22.0).abs() < 1e-12 && (hi + 18.0).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(finite_range([2.0, f64::NAN, -1.0]), Some((-1.0, 2.0)));
        assert_eq!(finite_range([f64::NAN]), None);
    }

    proptest! {
        /// The ticks are nice multiples of a nice step, inside the range, cover it to within
        /// one step at each end, and their number is between 0.6 and 1.5 times the target.
        #[test]
        fn ticks_are_nice_and_cover_the_range(
            offset in -50.0f64..50.0,
            span in 1e-6f64..1e6,
            target in 2usize..20,
        ) {
            let lo = offset * span;
            let hi = lo + span;
            prop_assume!(hi > lo);
            let t = nice_ticks(lo, hi, target, false);
            prop_assert!(is_nice(t.step), "step {}", t.step);
            let tol = 1e-9 * t.step + 1e-12 * lo.abs().max(hi.abs());
            let first = *t.values.first().unwrap();
            let last = *t.values.last().unwrap();
            prop_assert!(first >= lo - tol && last <= hi + tol, "{:?} in [{}, {}]", t.values, lo, hi);
            prop_assert!(first - lo < t.step + tol && hi - last < t.step + tol);
            for w in t.values.windows(2) {
                prop_assert!((w[1] - w[0] - t.step).abs() <= 1e-6 * t.step);
            }
            for v in &t.values {
                let k = v / t.step;
                prop_assert!((k - k.round()).abs() < 1e-6, "{} is not a multiple of {}", v, t.step);
            }
            let intervals = span / t.step;
            prop_assert!(
                intervals >= 0.6 * target as f64 - 1e-9 && intervals <= 1.5 * target as f64 + 1e-9,
                "{} intervals for target {}", intervals, target
            );
            prop_assert!(t.values.len() <= MAX_TICKS);
        }

        /// An integer axis has whole, increasing ticks.
        #[test]
        fn integer_ticks_are_whole(hi in 1.0f64..500.0, target in 1usize..12) {
            let t = nice_ticks(0.0, hi, target, true);
            prop_assert!(t.step >= 1.0 && t.step.fract() == 0.0);
            prop_assert!(t.values.iter().all(|v| v.fract() == 0.0));
            prop_assert_eq!(t.values[0], 0.0);
        }

        /// The padded range holds every finite value with the padding on both sides.
        #[test]
        fn padded_range_holds_the_data(vals in proptest::collection::vec(-1e3f64..1e3, 2..20)) {
            let (lo, hi) = padded_range(vals.iter().copied());
            let (a, b) = finite_range(vals.iter().copied()).unwrap();
            prop_assert!(lo < a && hi > b);
            if b - a > 1e-9 {
                prop_assert!((a - lo - PADDING * (b - a)).abs() < 1e-9 * (1.0 + a.abs()));
                prop_assert!((hi - b - PADDING * (b - a)).abs() < 1e-9 * (1.0 + b.abs()));
            }
        }
    }
}
