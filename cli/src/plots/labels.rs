//! The texts of a panel: tick labels and captions.

/// A tick label on an axis spanning `span`: large or tiny magnitudes in
/// exponent form, others with up to four decimals, trailing zeros dropped.
/// Either form carries the digits a tenth of the span needs (plotters puts
/// at most about ten labels on an axis), so neighbouring labels never read
/// the same (3.2e5 and 3.25e5, not 3.2e5 twice).
pub(super) fn fmt_tick(v: f64, span: f64) -> String {
    // Ticks computed as k·step can land on -0.0; print it as 0.
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let step = span.abs() / 10.0;
    let step_exp = if step.is_finite() && step > 0.0 {
        step.log10().floor() as i32
    } else {
        0
    };
    let trim = |s: &str| s.trim_end_matches('0').trim_end_matches('.').to_string();
    if v.abs() >= 1e5 || (v != 0.0 && v.abs() < 1e-3) {
        let exp = v.abs().log10().floor() as i32;
        let digits = (exp - step_exp).clamp(1, 6) as usize;
        let s = format!("{v:.digits$e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{exponent}", trim(mantissa))
    } else {
        let decimals = (-step_exp).clamp(4, 8) as usize;
        trim(&format!("{v:.decimals$}"))
    }
}

/// The caption of a panel: its title and, if any, how many values were left out.
pub(super) fn caption(title: &str, left_out: usize, noun: &str) -> String {
    let note = match left_out {
        0 => String::new(),
        1 => format!("1 non-finite {noun} not drawn"),
        n => format!("{n} non-finite {noun}s not drawn"),
    };
    match (title.is_empty(), note.is_empty()) {
        (_, true) => title.to_string(),
        (true, false) => note,
        (false, false) => format!("{title} ({note})"),
    }
}

#[cfg(test)]
mod tick_tests {
    #[test]
    fn ticks_read_as_numbers() {
        let t: Vec<String> = [0.0, -0.0, 1.0, 2.5, -0.25, 1e-13, 0.1 + 0.2, 2e6, 2e-4]
            .into_iter()
            .map(|v| super::fmt_tick(v, 10.0))
            .collect();
        assert_eq!(
            t,
            ["0", "0", "1", "2.5", "-0.25", "0", "0.3", "2e6", "2e-4"]
        );
    }

    #[test]
    fn neighbouring_ticks_never_read_the_same() {
        for (lo, step) in [
            (3.2e5, 5e3),
            (1.0e6, 2.5e4),
            (0.0, 1e-5),
            (1.5e-4, 1e-6),
            (-2e5, 1e3),
        ] {
            let span = 10.0 * step;
            let labels: Vec<String> = (0..=10)
                .map(|k| super::fmt_tick(lo + k as f64 * step, span))
                .collect();
            for w in labels.windows(2) {
                assert_ne!(w[0], w[1], "{labels:?}");
            }
        }
        assert_eq!(super::fmt_tick(3.25e5, 5e4), "3.25e5");
        assert_eq!(super::fmt_tick(3.2e5, 5e4), "3.2e5");
    }
}
