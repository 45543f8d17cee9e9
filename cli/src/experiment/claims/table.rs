//! The claims table: its rows ([`Row`]), its columns ([`TABLE_HEADER`]) and
//! how a row reads in them ([`table_cells`]), the legend of its measures and
//! the claims without data; claims.md and report.html write the same texts.

use super::list::Side;
use super::rule::{Interval, Verdict};
use serde::Serialize;

/// One row of the claims table.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Row {
    pub source: String,
    pub question: String,
    pub claim: String,
    pub env: String,
    pub optimizer: String,
    pub scale: String,
    /// The measure of A (and of B, unless `measure_b` says otherwise).
    pub measure: String,
    pub measure_b: Option<String>,
    /// Their short names (the markdown table's).
    #[serde(skip)]
    pub short: String,
    #[serde(skip)]
    pub short_b: Option<String>,
    pub a: String,
    pub b: String,
    pub a_mean: Option<f64>,
    pub a_std: Option<f64>,
    pub b_mean: Option<f64>,
    pub b_std: Option<f64>,
    /// K of each paired seed, A and B (None: not recorded).
    pub a_k: Vec<Option<usize>>,
    pub b_k: Vec<Option<usize>>,
    /// The paired seeds.
    pub seeds: Vec<u64>,
    /// Seeds on which the claim holds (d > 0, or |d| within the margin).
    pub wins: Option<usize>,
    /// Tasks per seed of A and B (None: seed-level only).
    pub tasks: Option<(usize, usize)>,
    /// "per task" or "seed-level only".
    pub data: String,
    pub diff: Option<Interval>,
    /// The half-width of "about equal" (A ≈ B claims).
    pub margin: Option<f64>,
    pub verdict: Verdict,
    pub reason: String,
    /// The cells of A and B (their run folders are linked in report.html);
    /// None for rows about no single pair of cells.
    #[serde(skip)]
    pub cells: Option<[CellSide; 2]>,
}

/// The cells of one side of a row, one per seed of the row.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CellSide {
    pub method: &'static str,
    pub depth: u64,
    pub train_tasks: u64,
}

impl CellSide {
    pub(crate) fn of(s: &Side) -> Self {
        Self {
            method: s.method,
            depth: s.depth,
            train_tasks: s.train_tasks,
        }
    }
}

/// `mean ± std` over seeds (the mean alone for one seed).
pub(crate) fn pm(m: Option<f64>, s: Option<f64>, n: usize) -> String {
    crate::experiment::report::mean_pm_std(m, s, n)
}

/// The claims table's columns (claims.md and report.html).
pub(crate) const TABLE_HEADER: [&str; 13] = [
    "Q",
    "claim (A < B)",
    "env",
    "optimizer",
    "scale",
    "measure",
    "A: mean ± std over seeds (K)",
    "B",
    "d = B − A [95 % CI]",
    "seeds (holds on)",
    "data",
    "verdict",
    "reason",
];

/// The measures named in `rows`, (short name, full name), in order of first appearance.
pub(crate) fn legend(rows: &[&Row]) -> Vec<(String, String)> {
    let mut legend: Vec<(String, String)> = Vec::new();
    for r in rows {
        for (s, n) in [(&r.short, &r.measure)]
            .into_iter()
            .chain(r.short_b.iter().zip(r.measure_b.iter()))
        {
            if !s.is_empty() && !legend.iter().any(|l| &l.0 == s && &l.1 == n) {
                legend.push((s.clone(), n.clone()));
            }
        }
    }
    legend
}

/// A row with data as the claims table writes it, one text per [`TABLE_HEADER`] column.
pub(crate) fn table_cells(r: &Row) -> [String; 13] {
    let n = r.seeds.len();
    let side = |label: &str, m: Option<f64>, s: Option<f64>, k: &[Option<usize>]| {
        let k = if k.iter().any(Option::is_some) {
            format!(" (K {})", ks(k))
        } else {
            String::new()
        };
        if m.is_none() {
            label.to_string()
        } else {
            format!("{label} {}{k}", pm(m, s, n))
        }
    };
    let measure = match &r.short_b {
        Some(b) => format!("A: {}; B: {b}", r.short),
        None => r.short.clone(),
    };
    let d = r.diff.map_or("—".into(), |d| {
        let margin = r
            .margin
            .map_or(String::new(), |m| format!(", margin ±{m:.2}"));
        format!("{:.2} [{:.2}, {:.2}]{margin}", d.mean, d.low, d.high)
    });
    let seeds = match r.wins {
        Some(w) => format!("{} ({w} of {n})", seed_list(&r.seeds)),
        None => "—".into(),
    };
    let data = match r.tasks {
        Some((ta, tb)) if ta == tb => format!("{} ({ta} tasks)", r.data),
        Some((ta, tb)) => format!("{} ({ta} / {tb} tasks)", r.data),
        None => r.data.clone(),
    };
    [
        r.question.clone(),
        r.claim.clone(),
        r.env.clone(),
        r.optimizer.clone(),
        r.scale.clone(),
        measure,
        side(&r.a, r.a_mean, r.a_std, &r.a_k),
        side(&r.b, r.b_mean, r.b_std, &r.b_k),
        d,
        seeds,
        data,
        r.verdict.as_str().into(),
        r.reason.clone(),
    ]
}

/// The claims without data, one phrase each (the "No data:" line).
pub(crate) fn missing(rows: &[&Row]) -> Vec<String> {
    rows.iter()
        .filter(|r| r.verdict == Verdict::NoData)
        .map(|r| {
            format!(
                "{} {} ({} / {}{})",
                r.question,
                r.claim,
                r.env,
                r.optimizer,
                if r.scale.is_empty() {
                    String::new()
                } else {
                    format!(", {}", r.scale)
                }
            )
        })
        .collect()
}

pub(crate) fn ks(v: &[Option<usize>]) -> String {
    v.iter()
        .map(|k| k.map_or("?".into(), |k| k.to_string()))
        .collect::<Vec<_>>()
        .join("/")
}

pub(crate) fn seed_list(seeds: &[u64]) -> String {
    seeds
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}
