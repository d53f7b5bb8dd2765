//! Number formatting with a fixed precision, and XML escaping.
//!
//! Every number written into a figure or a report goes through these functions, so the output
//! is deterministic and `-0` never appears.

/// `v` with `prec` decimals; `-0.000` is written `0.000`, non-finite values as `NaN`, `inf`
/// and `-inf`.
pub fn num(v: f64, prec: usize) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    let s = format!("{v:.prec$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// Like [`num`], but `–` (an en dash) for a non-finite value: figure texts.
pub fn num_d(v: f64, prec: usize) -> String {
    if v.is_finite() {
        num(v, prec)
    } else {
        "–".into()
    }
}

/// `v` with at most 6 decimals and no trailing zeros (`0.5`, `1`, `0`).
pub fn short(v: f64) -> String {
    let s = num(v, 6);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Scientific notation with `prec` decimals (`1.234e-7`); non-finite values as [`num`].
pub fn sci(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$e}")
    } else {
        num(v, prec)
    }
}

/// An SVG coordinate (pixels): 2 decimals, the precision of every figure (crate docs).
pub fn coord(v: f64) -> String {
    num(v, 2)
}

/// Escapes `&`, `<`, `>` and `"` for SVG text and attribute values.
pub fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            _ => o.push(ch),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn fixed_precision_and_no_negative_zero() {
        assert_eq!(num(-0.0001, 3), "0.000");
        assert_eq!(num(-0.0, 0), "0");
        assert_eq!(num(-1.23456, 2), "-1.23");
        assert_eq!(num(2.5, 0), "2");
        assert_eq!(num(f64::NAN, 2), "NaN");
        assert_eq!(num(f64::INFINITY, 2), "inf");
        assert_eq!(num(f64::NEG_INFINITY, 2), "-inf");
        assert_eq!(num_d(f64::NAN, 2), "–");
        assert_eq!(num_d(0.125, 2), "0.12");
        assert_eq!(short(0.5), "0.5");
        assert_eq!(short(1.0), "1");
        assert_eq!(short(0.0), "0");
        assert_eq!(short(-0.0000001), "0");
        assert_eq!(short(100.0), "100");
        assert_eq!(sci(1.23456e-7, 3), "1.235e-7");
        assert_eq!(sci(f64::NAN, 3), "NaN");
        assert_eq!(coord(12.345_678), "12.35");
        assert_eq!(coord(-0.004), "0.00");
    }

    #[test]
    fn escaping() {
        assert_eq!(xml_escape("a<b&\"c\">"), "a&lt;b&amp;&quot;c&quot;&gt;");
        assert_eq!(xml_escape("ρ = 0.5 ζ"), "ρ = 0.5 ζ");
    }

    proptest! {
        /// What is written reads back within half a unit of the last decimal.
        #[test]
        fn num_round_trips(v in -1e6f64..1e6, prec in 0usize..8) {
            let back: f64 = num(v, prec).parse().unwrap();
            prop_assert!((back - v).abs() <= 0.5 * 10f64.powi(-(prec as i32)) * (1.0 + 1e-9) + 1e-9 * v.abs());
        }

        /// `short` is exact for values with at most 6 decimals and never ends in 0 after a point.
        #[test]
        fn short_round_trips(k in -10_000_000i64..10_000_000) {
            let v = k as f64 / 1e6;
            let s = short(v);
            prop_assert_eq!(s.parse::<f64>().unwrap(), v);
            prop_assert!(!(s.contains('.') && (s.ends_with('0') || s.ends_with('.'))), "{}", s);
            prop_assert!(s != "-0");
        }

        /// Scientific notation keeps `prec + 1` significant digits.
        #[test]
        fn sci_round_trips(v in -1e12f64..1e12, prec in 1usize..8) {
            let back: f64 = sci(v, prec).parse().unwrap();
            prop_assert!((back - v).abs() <= 0.5 * 10f64.powi(-(prec as i32)) * v.abs() * (1.0 + 1e-9) + 1e-300);
        }
    }
}
