//! Curves of several seeds summarised as a mean line with a ±std band.

use super::chart::Series;

impl Series {
    /// The mean of `runs` (one curve per seed) with a band of ± one standard
    /// deviation, on the x range every run covers.
    ///
    /// The x grid is every x of any run inside that common range; a run without
    /// a point at some x is linearly interpolated between its neighbours, so
    /// runs logged at the same x (iterations) are averaged exactly and runs at
    /// different x (env steps) are compared at equal x. The deviation is the
    /// population one (divided by the number of runs, as `maple bench
    /// learning`'s table). Points with a non-finite x are dropped; a non-finite
    /// y makes the mean non-finite wherever it is used, so the figure shows a
    /// gap there instead of a mean over fewer seeds. No runs, an empty run or
    /// runs with no common x range give an empty series.
    pub fn mean_std(name: impl Into<String>, runs: &[Vec<(f64, f64)>]) -> Series {
        let stats = mean_std(runs);
        Series::line(name, stats.iter().map(|&(x, m, _)| (x, m)).collect())
            .with_band(stats.iter().map(|&(x, m, s)| (x, m - s, m + s)).collect())
    }
}

/// (x, mean, std) over `runs`; see [`Series::mean_std`].
pub(super) fn mean_std(runs: &[Vec<(f64, f64)>]) -> Vec<(f64, f64, f64)> {
    let runs: Vec<Vec<(f64, f64)>> = runs
        .iter()
        .map(|r| {
            let mut r: Vec<(f64, f64)> = r.iter().copied().filter(|p| p.0.is_finite()).collect();
            r.sort_by(|a, b| a.0.total_cmp(&b.0));
            r
        })
        .collect();
    if runs.is_empty() || runs.iter().any(Vec::is_empty) {
        return Vec::new();
    }
    let lo = runs.iter().map(|r| r[0].0).fold(f64::MIN, f64::max);
    let hi = runs
        .iter()
        .map(|r| r[r.len() - 1].0)
        .fold(f64::MAX, f64::min);
    let mut grid: Vec<f64> = runs
        .iter()
        .flatten()
        .map(|p| p.0)
        .filter(|x| (lo..=hi).contains(x))
        .collect();
    grid.sort_by(f64::total_cmp);
    grid.dedup();
    let n = runs.len() as f64;
    grid.into_iter()
        .map(|x| {
            let ys: Vec<f64> = runs.iter().map(|r| at(r, x)).collect();
            let mean = ys.iter().sum::<f64>() / n;
            let var = ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / n;
            (x, mean, var.sqrt())
        })
        .collect()
}

/// The run's y at `x` (inside its x range), interpolated linearly between neighbours.
fn at(run: &[(f64, f64)], x: f64) -> f64 {
    let i = run.partition_point(|p| p.0 < x);
    let (x1, y1) = run[i];
    if x1 == x || i == 0 {
        return y1;
    }
    let (x0, y0) = run[i - 1];
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}
